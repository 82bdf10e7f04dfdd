//! Rerun recordings, read back with the official `rerun` CLI of the pinned version
//! (installed by `make deps`; `HONEYCUT_RERUN` points at it).

use crate::util::{honeycut, scratch};

pub fn rerun_cli() -> String {
    let cli = std::env::var("HONEYCUT_RERUN").unwrap_or_else(|_| "rerun".into());
    let v = std::process::Command::new(&cli)
        .arg("--version")
        .output()
        .unwrap_or_else(|e| panic!("{cli}: {e}; run `make deps` (installs rerun-sdk==0.36.3)"));
    let v = String::from_utf8_lossy(&v.stdout);
    assert!(
        v.contains(driver::record::RERUN_VERSION),
        "{cli} is {v}, the recordings are written with {}",
        driver::record::RERUN_VERSION
    );
    cli
}

#[test]
fn a_simulated_run_is_recorded_and_the_official_cli_reads_it() {
    let cli = rerun_cli();
    let dir = scratch("recording");
    let d = dir.to_string_lossy().to_string();
    let block = format!("{d}/block.json");
    let plan = format!("{d}/plan.json");
    let gcode = format!("{d}/part.nc");
    let rrd = format!("{d}/run.rrd");
    let (c, _, e) = honeycut(&[
        "generate", "--preset", "typical", "--seed", "7", "-o", &block,
    ]);
    assert_eq!(c, 0, "{e}");
    let (c, _, e) = honeycut(&[
        "plan",
        "--block",
        &block,
        "--pattern",
        "builtin:panel_rounded",
        "-o",
        &plan,
        "--gcode",
        &gcode,
        "--allow-problems",
    ]);
    assert_eq!(c, 0, "{e}");
    let scores = format!("{d}/scores.csv");
    let (c, _, e) = honeycut(&[
        "score", "--block", &block, "--plan", &plan, "--csv", &scores,
    ]);
    assert_eq!(c, 0, "{e}");
    let (c, out, e) = honeycut(&[
        "--json", "simulate", "--gcode", &gcode, "--plan", &plan, "--block", &block, "--scores",
        &scores, "--save", &rrd,
    ]);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["recorded_cuts"], v["plunges"]);
    let verify = std::process::Command::new(&cli)
        .args(["rrd", "verify", &rrd])
        .output()
        .expect("rerun rrd verify");
    assert!(
        verify.status.success(),
        "{}",
        String::from_utf8_lossy(&verify.stderr)
    );
    let print = std::process::Command::new(&cli)
        .args(["rrd", "print", "-vv", &rrd])
        .output()
        .expect("rerun rrd print");
    assert!(print.status.success());
    let text = String::from_utf8_lossy(&print.stdout);
    for entity in [
        "/block/walls/single",
        "/block/walls/double",
        "/block/outline",
        "/plan/contour",
        "/plan/cuts",
        "/plan/knife",
        "/machine/head",
        "/machine/knife",
        "/machine/plunges",
        "/scalars/z_mm",
        "/scalars/cuts_done",
        "/scalars/damage",
    ] {
        assert!(
            text.contains(entity),
            "{entity} missing from the recording:\n{}",
            &text[..text.len().min(2000)]
        );
    }
    assert!(text.contains("machine_time"), "no machine_time timeline");
    // The head is logged as the job runs, not once: a row per carried-out step. The SDK
    // batches rows into chunks by time as well as size, so a loaded machine splits them
    // into more chunks (seen in CI: 143 + 914 + 6 rows, against 690 + 373 here): count
    // the rows of every chunk of the head.
    let head_rows: usize = text
        .lines()
        .filter(|l| l.contains("- /machine/head -"))
        .filter_map(|l| {
            l.split(" with ")
                .nth(1)?
                .split(' ')
                .next()?
                .parse::<usize>()
                .ok()
        })
        .sum();
    assert!(
        head_rows as u64 >= v["plunges"].as_u64().unwrap_or(u64::MAX),
        "{head_rows} head rows"
    );
}

#[test]
fn a_run_streams_live_to_a_rerun_viewer() {
    let cli = rerun_cli();
    // A free port on loopback for the receiving viewer.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let dir = scratch("recording-live");
    let g = dir.join("part.nc");
    std::fs::write(&g, crate::machines::program(20)).expect("write");
    let viewer = std::process::Command::new(&cli)
        .args(["--test-receive", "--port", &port.to_string()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("rerun --test-receive");
    // Wait until it listens.
    let t0 = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t0.elapsed().as_secs() < 30, "the viewer never listened");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let (c, _, e) = honeycut(&[
        "run",
        "--twin",
        "--speed",
        "0",
        "--gcode",
        &g.to_string_lossy(),
        "--rerun-url",
        &url,
        "--home",
    ]);
    assert_eq!(c, 0, "{e}");
    let out = viewer.wait_with_output().expect("the viewer ends");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("Received first message"), "{log}");
}

#[test]
fn a_run_on_a_port_records_the_reported_head_against_the_twin_and_the_plunges_it_reported() {
    let cli = rerun_cli();
    let dir = scratch("recording-port");
    // Five cuts with slow plunges (300 mm/min at 2× real time: the lower half of each
    // takes 0.85 s, four reports at the driver's 5 Hz), so that status polling sees each
    // bottom. The program's `M2` is answered only once the motion is done (as on the real
    // core), so the polling stays at 5 Hz to the end; at 600 mm/min and 4× a loaded CI
    // machine once saw 4 of the 5.
    let mut program = String::from("G21 G90 G17 G94\nG0 Z5.000 A0.000\n");
    for i in 0..5 {
        let x = 100.0 + 40.0 * i as f64;
        program += &format!(
            "G0 X{x:.3} Y120.000 A{:.3}\nG1 Z-12.000 F300\nG0 Z5.000\n",
            30.0 * i as f64
        );
    }
    program += "M2\n";
    let g = dir.join("part.nc");
    std::fs::write(&g, program).expect("write");
    let link = dir.join("tty");
    // The twin behind a pty at 2× real time: the reports come from a running machine.
    let server = crate::util::twin_serve_at(&link, 60, 2.0);
    let rrd = dir.join("run.rrd");
    let (c, out, e) = honeycut(&[
        "--json",
        "run",
        "--port",
        &link.to_string_lossy(),
        "--gcode",
        &g.to_string_lossy(),
        "--save",
        &rrd.to_string_lossy(),
        "--home",
    ]);
    let _ = crate::util::stop_twin_serve(server);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["cuts_done"], 5);
    assert_eq!(v["reported_plunges"], 5, "{v}");
    let worst = v["worst_deviation_mm"]
        .as_f64()
        .expect("a deviation figure");
    assert!(worst.is_finite() && worst >= 0.0, "{worst}");
    let print = std::process::Command::new(&cli)
        .args(["rrd", "print", "-vv"])
        .arg(&rrd)
        .output()
        .expect("rerun rrd print");
    assert!(
        print.status.success(),
        "{}",
        String::from_utf8_lossy(&print.stderr)
    );
    let text = String::from_utf8_lossy(&print.stdout);
    for entity in [
        "/machine/head",
        "/twin/head",
        "/scalars/deviation_mm",
        "/machine/plunges_reported",
    ] {
        assert!(text.contains(entity), "{entity} missing from the recording");
    }
}
