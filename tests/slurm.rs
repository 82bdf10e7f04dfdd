//! A study on a real one-node Slurm (Debian's slurmctld and slurmd, `make deps` installs
//! them): brought up under a scratch folder, the study submitted as a job array of
//! `scripts/slurm/validate.sbatch`, the shards merged, and the result compared with the
//! same study run in one process. Slurm's ports are fixed, so this is the one test that
//! starts a cluster.

use crate::util::{honeycut, scratch};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The daemons of a one-node cluster; stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        let host = String::from_utf8(Command::new("hostname").output().expect("hostname").stdout)
            .expect("hostname")
            .trim()
            .to_string();
        let d = dir.display();
        for sub in ["state", "spool"] {
            std::fs::create_dir_all(dir.join(sub)).expect("slurm dirs");
        }
        let conf = dir.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=honeycut-test\nSlurmctldHost={host}(127.0.0.1)\nAuthType=auth/none\nCredType=cred/none\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
                 SelectTypeParameters=CR_Core\nSchedulerParameters=batch_sched_delay=0,sched_min_interval=0\n\
                 MinJobAge=4\nReturnToService=2\nSlurmUser=root\nStateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
                 SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
                 SlurmctldLogFile={d}/slurmctld.log\nSlurmdLogFile={d}/slurmd.log\n\
                 NodeName={host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n\
                 PartitionName=main Nodes={host} Default=YES MaxTime=INFINITE State=UP\n"
            ),
        )
        .expect("slurm.conf");
        let cluster = Cluster {
            dir: dir.to_path_buf(),
            conf,
        };
        for daemon in [vec!["slurmctld", "-i"], vec!["slurmd"]] {
            let st = Command::new(daemon[0])
                .args(&daemon[1..])
                .env("SLURM_CONF", &cluster.conf)
                .status()
                .unwrap_or_else(|e| {
                    panic!(
                        "{}: {e}; run `make deps` (installs slurmctld, slurmd, slurm-client)",
                        daemon[0]
                    )
                });
            assert!(st.success(), "{} did not start (see {d})", daemon[0]);
        }
        let t = Instant::now();
        while cluster.sinfo() != "idle" {
            assert!(
                t.elapsed() < Duration::from_secs(30),
                "the node never came up idle: {:?}",
                cluster.sinfo()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
        cluster
    }

    fn sinfo(&self) -> String {
        Command::new("sinfo")
            .args(["-h", "-o", "%T"])
            .env("SLURM_CONF", &self.conf)
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for pid in ["slurmd.pid", "slurmctld.pid"] {
            if let Ok(p) = std::fs::read_to_string(self.dir.join(pid)) {
                let _ = Command::new("kill").arg(p.trim()).status();
            }
        }
        // The ports are free again once the daemons are gone.
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(10)
            && ["slurmd.pid", "slurmctld.pid"].iter().any(|p| {
                std::fs::read_to_string(self.dir.join(p))
                    .is_ok_and(|pid| Path::new(&format!("/proc/{}", pid.trim())).exists())
            })
        {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

fn rows(path: &Path) -> Vec<serde_json::Value> {
    let mut rows: Vec<serde_json::Value> = std::fs::read_to_string(path)
        .expect("rows")
        .lines()
        .map(|l| serde_json::from_str(l).expect("row"))
        .collect();
    rows.sort_by_key(|r| r["index"].as_u64());
    rows
}

#[test]
fn a_study_run_as_a_slurm_job_array_equals_the_single_process_study() {
    let dir = scratch("slurm");
    let study = [
        "--pattern",
        "builtin:flange",
        "--preset",
        "typical",
        "--preset",
        "harsh",
        "--seeds",
        "1",
        "--size",
        "650x560",
        "--set",
        "search.shifts=2",
    ];
    let single = dir.join("single");
    let (code, _, err) = honeycut(
        &[
            &["validate", "--out", &single.to_string_lossy()][..],
            &study,
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{err}");
    let cluster = Cluster::start(&dir.join("cluster"));
    let sharded = dir.join("sharded");
    let script = crate::util::repo_dir().join("scripts/slurm/validate.sbatch");
    let out = Command::new("sbatch")
        .args(["--wait", "--array=0-1", "-o"])
        .arg(dir.join("task-%a.out"))
        .arg(&script)
        .args(["--out", &sharded.to_string_lossy()])
        .args(study)
        .env("SLURM_CONF", &cluster.conf)
        .env("HONEYCUT", env!("CARGO_BIN_EXE_honeycut"))
        .current_dir(&dir)
        .output()
        .expect("sbatch");
    assert!(
        out.status.success(),
        "sbatch: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    drop(cluster);
    let shards: Vec<String> = (0..2)
        .map(|i| {
            sharded
                .join(format!("runs.shard-{i}-of-2.jsonl"))
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    for (i, s) in shards.iter().enumerate() {
        assert!(
            Path::new(s).exists(),
            "task {i} wrote no shard: {}",
            std::fs::read_to_string(dir.join(format!("task-{i}.out"))).unwrap_or_default()
        );
    }
    let merged = dir.join("merged");
    let (code, _, err) = honeycut(&[
        "merge",
        &shards[0],
        &shards[1],
        "--out",
        &merged.to_string_lossy(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        rows(&merged.join("runs.jsonl")),
        rows(&single.join("runs.jsonl"))
    );
    let summary = |d: &Path| -> serde_json::Value {
        let mut v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join("summary.json")).expect("summary"),
        )
        .expect("json");
        for k in ["rows_file", "summary_file", "report_file", "resumed"] {
            v[k] = serde_json::Value::Null;
        }
        v
    };
    assert_eq!(summary(&merged), summary(&single));
}
