//! The driver against the real grblHAL core: the public grblHAL Simulator, built from the
//! core's own sources (`third_party/grblhal`, four axes X Y Z A), served on a
//! pseudo-terminal through socat as a controller on a serial port. Nothing here is
//! honeycut's model of a controller: what the core does is the truth the driver meets.
//!
//! What ran is read from the core's own step report (`-s step.out`: the simulated time
//! and the step counts of X, Y, Z at every 10 ms and at the end of every planner block),
//! not from anything the driver says.

use crate::util::scratch;
use driver::journal::{JobState, Journal};
use driver::machine::Machine;
use driver::runner::{resume_job, run_job, RunError, RunOptions};
use driver::serial::{SerialConfig, SerialMachine};
use scenes::machine::MachineSettings;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use twin::MotionSettings;

/// Steps per mm of the core's factory settings (`$100…$102`).
const STEPS_PER_MM: f64 = 250.0;

/// The folder holding `grblhal/build.sh` and `grblhal/serve.sh`: the repository's pinned
/// third-party copy (`third_party/grblhal`, see its README), else the shared peers folder
/// beside the project it was taken from.
fn peers_dir() -> PathBuf {
    let here = crate::util::repo_dir();
    for cand in [here.join("third_party"), here.join("../shared/peers")] {
        if cand.join("grblhal/build.sh").exists() {
            return cand;
        }
    }
    panic!("third_party/grblhal/build.sh not found in the checkout");
}

/// The simulator, built once into a cache outside the repository (about 20 s; later
/// calls reuse it).
fn simulator() -> &'static Path {
    static SIM: OnceLock<PathBuf> = OnceLock::new();
    SIM.get_or_init(|| {
        let cache = std::env::var_os("HONEYCUT_PEERS_CACHE")
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                PathBuf::from(std::env::var_os("HOME").unwrap_or_else(|| "/tmp".into()))
                    .join(".cache/honeycut-grblhal")
            });
        let out = std::process::Command::new("sh")
            .arg(peers_dir().join("grblhal/build.sh"))
            .arg(&cache)
            .output()
            .expect("run build.sh (needs sh, cc, cmake, make: `make deps` installs them)");
        assert!(
            out.status.success(),
            "building the grblHAL simulator failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
    })
}

/// One real core served on a pty; stopped (killed) when dropped. One at a time: the
/// simulator is a CPU-bound loop, and two of them beside the rest of the test suite on a
/// 2-core machine starve each other past any sensible watchdog.
pub struct RealCore {
    pub link: PathBuf,
    pub run: PathBuf,
    socat_pid: String,
    sim_pid: String,
    _one_at_a_time: std::sync::MutexGuard<'static, ()>,
}

/// Held while a real core runs, and by the other tests that load every core (the console's
/// window, the scanning and planning studies): the simulator is a CPU-bound loop, and
/// starved it stalls past the watchdog (seen in CI: no status reply for 5 s beside the
/// perspective scanning study). `make test` also runs the real-core tests in a pass of
/// their own; this keeps a plain `cargo test` sound.
static ONE_CORE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Takes [`ONE_CORE`] until the guard is dropped.
pub fn loads_every_core() -> std::sync::MutexGuard<'static, ()> {
    ONE_CORE.lock().unwrap_or_else(|e| e.into_inner())
}

impl RealCore {
    /// Serves a fresh core (its own EEPROM) in `dir`. `time_factor` 1 runs in real time
    /// (its timings mean something), 0 as fast as the host allows.
    pub fn start(dir: &Path, time_factor: u32) -> RealCore {
        let guard = loads_every_core();
        let link = dir.join("grblhal.tty");
        let run = dir.join("grblhal");
        let out = std::process::Command::new("sh")
            .arg(peers_dir().join("grblhal/serve.sh"))
            .arg(simulator())
            .arg(&link)
            .arg(&run)
            .arg(time_factor.to_string())
            .output()
            .expect("run serve.sh (needs socat)");
        assert!(
            out.status.success(),
            "serving the grblHAL simulator failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let mut pids = text.split_whitespace();
        let (socat_pid, sim_pid) = (
            pids.next().expect("socat pid").to_string(),
            pids.next().expect("simulator pid").to_string(),
        );
        RealCore {
            link,
            run,
            socat_pid,
            sim_pid,
            _one_at_a_time: guard,
        }
    }

    /// A serial machine on the core's link. The simulator is a CPU-bound loop whose
    /// replies come late when the host is busy (the whole test suite runs beside it):
    /// the watchdog allows 5 s (measured in `the_real_core_says_what_it_is_…`).
    pub fn machine(&self) -> SerialMachine {
        machine_on(&self.link)
    }

    /// What the core carried out, from its own step report, as far as it has written it.
    /// The simulator flushes the report at each 10 ms sample; the line it writes at a
    /// block's end waits in its buffer for the next sample, so a core standing still has
    /// not yet said where its last move ended (its last sample may be mid-move).
    pub fn steps(&self) -> Vec<StepSample> {
        read_steps(&self.run.join("step.out"))
    }

    /// Ends the core as its own program ends, then reads its whole step report: byte
    /// 0x06 asks the simulator to exit once idle, and on the way out it writes its final
    /// position and closes the report. For the last word on where the core stopped.
    pub fn finish(self) -> Vec<StepSample> {
        use std::io::Write as _;
        let mut pty = std::fs::OpenOptions::new()
            .write(true)
            .open(&self.link)
            .expect("open the core's pty");
        pty.write_all(&[0x06]).expect("ask the core to exit");
        drop(pty);
        // It waits a second of real time to be sure it is idle, then exits.
        let t0 = std::time::Instant::now();
        let proc_stat = PathBuf::from(format!("/proc/{}/stat", self.sim_pid));
        let gone = || {
            std::fs::read_to_string(&proc_stat)
                .map(|s| s.contains(") Z "))
                .unwrap_or(true)
        };
        while !gone() {
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "the core did not exit within 20 s of 0x06 (not idle?)"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        self.steps()
    }
}

/// A serial machine on `link` with the real core's timeouts ([`RealCore::machine`]).
fn machine_on(link: &Path) -> SerialMachine {
    {
        let mut cfg = SerialConfig::new(&link.to_string_lossy());
        cfg.watchdog_s = 5.0;
        cfg.connect_timeout_s = 10.0;
        cfg.progress_timeout_s = 60.0;
        SerialMachine::new(cfg)
    }
}

/// A cable between the driver and a running core: socat from a pty of its own (`outer`,
/// the link the driver opens) to the core's pty. Dropped, it is a cable pulled out (the
/// driver's side hangs up); started again on the same path, the cable put back. The core
/// runs on meanwhile, not restarted (the caller holds the core's pty open, so socat
/// serving the core never sees it hang up).
struct Relay {
    child: std::process::Child,
}

impl Relay {
    fn start(core_link: &Path, outer: &Path) -> Relay {
        let _ = std::fs::remove_file(outer);
        let child = std::process::Command::new("socat")
            .arg("-d")
            .arg(format!("PTY,raw,echo=0,link={}", outer.display()))
            .arg(format!("OPEN:{},raw,echo=0", core_link.display()))
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("socat (make deps installs it)");
        let t = std::time::Instant::now();
        while !outer.exists() {
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "the relay did not start"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Relay { child }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for RealCore {
    fn drop(&mut self) {
        // The simulator ignores SIGTERM.
        let _ = std::process::Command::new("kill")
            .args(["-9", &self.sim_pid])
            .status();
        let _ = std::process::Command::new("kill")
            .arg(&self.socat_pid)
            .status();
    }
}

/// One line of the step report: simulated time and position, mm.
#[derive(Clone, Copy, Debug)]
pub struct StepSample {
    pub t_s: f64,
    pub xyz_mm: [f64; 3],
}

fn read_steps(path: &Path) -> Vec<StepSample> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let mut parts = l.split_whitespace();
            let t: f64 = parts.next()?.parse().ok()?;
            let rest: String = parts.collect::<Vec<_>>().join(" ");
            let v: Vec<f64> = rest
                .split(',')
                .filter_map(|x| x.trim().parse::<f64>().ok())
                .collect();
            (v.len() >= 3).then(|| StepSample {
                t_s: t,
                xyz_mm: [
                    v[0] / STEPS_PER_MM,
                    v[1] / STEPS_PER_MM,
                    v[2] / STEPS_PER_MM,
                ],
            })
        })
        .collect()
}

/// Where the core's knife reached the bottom, in order: XY each time Z comes down to
/// within 1 mm of `z_bottom` from above. The report samples every 10 ms of simulated
/// time and rarely at a block's end, so the bottom itself is seldom in it; at the
/// machine's Z acceleration (10,000 mm/s²) the knife spends about 28 ms in that last
/// millimetre of each plunge: two samples or more, and the knife is through the block.
fn plunges(steps: &[StepSample], z_bottom: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    let mut down = false;
    for s in steps {
        let at_bottom = s.xyz_mm[2] <= z_bottom + 1.0;
        if at_bottom && !down {
            out.push([s.xyz_mm[0], s.xyz_mm[1]]);
        }
        down = at_bottom;
    }
    out
}

/// The core's step report in work coordinates: machine − `offset`.
fn in_work(steps: Vec<StepSample>, offset: [f64; 4]) -> Vec<StepSample> {
    steps
        .into_iter()
        .map(|s| StepSample {
            t_s: s.t_s,
            xyz_mm: std::array::from_fn(|i| s.xyz_mm[i] - offset[i]),
        })
        .collect()
}

/// The core's own last position, from its step report, has the knife at safe Z or above.
fn assert_knife_up_in(steps: &[StepSample], machine: &MachineSettings) {
    let last = steps.last().copied().expect("steps");
    assert!(
        last.xyz_mm[2] >= machine.safe_z_mm - 0.01,
        "knife at {last:?}"
    );
}

/// The settings the machine moves with, written to the core (each sent and its `ok`
/// waited for), as an operator configures a new controller.
/// A core started at `time_factor` (0: as fast as it goes), connected and given the
/// default machine's motion settings.
fn configured_core(dir: &Path, time_factor: u32) -> (RealCore, MachineSettings, SerialMachine) {
    let core = RealCore::start(dir, time_factor);
    let machine = MachineSettings::default();
    let mut m = core.machine();
    m.connect().expect("connect");
    configure(&mut m, &machine);
    (core, machine, m)
}

fn configure(m: &mut dyn Machine, machine: &MachineSettings) {
    for (k, v) in driver::grbl::motion_settings(&MotionSettings::for_machine(machine)) {
        m.command(&format!("${k}={v:.3}"))
            .unwrap_or_else(|e| panic!("${k}={v}: {e}"));
    }
}

/// A planned part: the 90 × 60 mm plate on a small typical block, its program and job.
fn planned_job(machine: &MachineSettings) -> (String, driver::job::Job, f64, usize) {
    planned_plate(machine, [90.0, 60.0])
}

/// A plate of `size_mm` planned on a typical block 110 mm larger each way.
fn planned_plate(
    machine: &MachineSettings,
    size_mm: [f64; 2],
) -> (String, driver::job::Job, f64, usize) {
    let g = scenes::generate::generate(
        &scenes::generate::Preset::Typical.params(),
        size_mm[0] + 110.0,
        size_mm[1] + 100.0,
        7,
    )
    .expect("block");
    let [w, h] = size_mm;
    let pattern = scenes::pattern::from_json_str(
        &format!(
            r#"{{"format": "honeycut-pattern", "version": 1, "contours": [{{"points": [[0,0],[{w},0],[{w},{h}],[0,{h}]]}}]}}"#
        ),
        "plate",
        &Default::default(),
    )
    .expect("pattern");
    let settings = planner::Settings {
        machine: machine.clone(),
        ..Default::default()
    };
    let geometric = planner::scorer::GeometricScorer {
        optimal_node_distance_mm: settings.cut.optimal_node_distance_mm(),
    };
    let plan = planner::plan(&g.block, &pattern, &settings, &geometric).expect("plan");
    let (program, _) = planner::gcode::write(&plan, machine).expect("gcode");
    let job = driver::job::Job::parse(
        "plate.nc",
        &program,
        &MotionSettings::for_machine(machine),
        [0.0; 4],
    )
    .expect("job");
    let z_bottom = -(plan.block_height_mm + machine.backing_depth_mm);
    let cuts = plan.cuts.len();
    (program, job, z_bottom, cuts)
}

/// The XY of each cut's plunge in the job, in order.
fn job_plunges(job: &driver::job::Job) -> Vec<[f64; 2]> {
    job.cuts
        .iter()
        .map(|c| {
            let e = job.end[c.plunge];
            [e[0], e[1]]
        })
        .collect()
}

fn same_places(core: &[[f64; 2]], job: &[[f64; 2]]) -> bool {
    core.len() == job.len()
        && core
            .iter()
            .zip(job)
            .all(|(a, b)| (a[0] - b[0]).abs() < 0.01 && (a[1] - b[1]).abs() < 0.01)
}

fn options(dir: &Path, machine: &MachineSettings) -> RunOptions {
    RunOptions {
        journal: dir.join("plate.journal.json"),
        machine: machine.clone(),
        home_first: false,
        stop: None,
        check_first: false,
        hold: None,
    }
}

#[test]
fn the_real_core_says_what_it_is_and_keeps_the_settings_written_to_it() {
    let dir = scratch("grblhal-identify");
    let core = RealCore::start(&dir, 0);
    let mut m = core.machine();
    let info = m.connect().expect("connect");
    assert_eq!(info.flavour, driver::grbl::Flavour::GrblHal);
    assert_eq!(
        (info.planner_blocks, info.rx_buffer_bytes),
        (100, 1024),
        "{info:?}"
    );
    assert_eq!(info.axes.as_deref(), Some("XYZA"));
    // How late its status replies come under whatever else the test run is doing (2.7 ms
    // at worst with the real-core tests alone here; the whole suite beside them passes with
    // the 5 s watchdog of `RealCore::machine`, which must stay well past the worst).
    let mut worst = Duration::ZERO;
    for _ in 0..50 {
        let t = std::time::Instant::now();
        m.status().expect("status");
        worst = worst.max(t.elapsed());
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("real core: worst of 50 status replies {worst:?}");
    assert!(worst < Duration::from_millis(2500), "{worst:?}");
    let machine = MachineSettings::default();
    let wanted = driver::grbl::motion_settings(&MotionSettings::for_machine(&machine));
    // Factory settings: 500 mm/min, 10 mm/s², 200 mm travel — not the machine's.
    let before = driver::grbl::settings_differences(&info.settings, &wanted);
    assert!(
        before
            .iter()
            .any(|&(k, _, got)| k == 110 && got == Some(500.0)),
        "{before:?}"
    );
    configure(&mut m, &machine);
    // Read back on a new connection: the core stored them.
    drop(m);
    let mut m = core.machine();
    let info = m.connect().expect("reconnect");
    let after = driver::grbl::settings_differences(&info.settings, &wanted);
    assert!(after.is_empty(), "{after:?}");
}

#[test]
fn connect_reads_the_real_core_and_its_work_offset() {
    // `honeycut connect` on the real core: what it is, its state, the position in both
    // frames after the operator sets a G54, and (homing off) no machine space.
    let dir = scratch("grblhal-connect");
    let (core, _, mut m) = configured_core(&dir, 0);
    m.set_work_origin([-10.0, -20.0, -30.0, 0.0]).expect("G10");
    drop(m);
    // `honeycut --json connect --port LINK ARGS…`, its JSON.
    let connect = |more: &[&str]| -> serde_json::Value {
        let link = core.link.to_string_lossy().to_string();
        let mut args = vec!["--json", "connect", "--port", &link, "--watchdog", "5"];
        args.extend_from_slice(more);
        let (code, stdout, stderr) = crate::util::honeycut(&args);
        assert_eq!(code, 0, "{stderr}");
        serde_json::from_str(&stdout).expect("json")
    };
    let v = connect(&[]);
    assert_eq!(v["flavour"], "GrblHal", "{v}");
    assert_eq!(v["axes"], "XYZA");
    assert_eq!(v["planner_blocks"], 100);
    assert_eq!(v["state"], "Idle", "{v}");
    assert_eq!(v["status_fields"]["mask"], 511);
    assert_eq!(
        v["work_offset_mm"],
        serde_json::json!([-10.0, -20.0, -30.0, 0.0])
    );
    assert_eq!(v["work_mm"], serde_json::json!([10.0, 20.0, 30.0, 0.0]));
    assert!(v["machine_space_mm"].is_null(), "homing is off: {v}");
    // The motion settings were written to it: none differ from the machine's.
    assert_eq!(v["settings_differ"], serde_json::json!([]), "{v}");
    // A jog (`$J=`) on the real core, with the knife up (Z 30 in work coordinates).
    let v = connect(&["--jog", "X+12.5"]);
    assert_eq!(
        v["work_mm"],
        serde_json::json!([22.5, 20.0, 30.0, 0.0]),
        "{v}"
    );
}

#[test]
fn a_planned_job_runs_on_the_real_core_every_cut_once_at_its_place() {
    let dir = scratch("grblhal-job");
    // As fast as the host allows (-t 0): there the core's stepper now and then runs dry
    // mid-job and stands idle with blocks queued behind the program's `M2` until the
    // driver's cycle start (before the driver sent one, the checked run below stopped 5
    // runs in 5 after this one).
    let (core, machine, mut m) = configured_core(&dir, 0);
    let (_, job, z_bottom, cuts) = planned_job(&machine);
    assert!(cuts > 15, "{cuts}");
    let report = run_job(&mut m, &job, &options(&dir, &machine), &mut |_| {}).expect("run");
    eprintln!(
        "planned job: {} cycle start(s) sent to a core idle with motion queued",
        report.cycle_restarts
    );
    assert_eq!(report.cuts_done, cuts);
    let journal = Journal::load(&dir.join("plate.journal.json")).expect("journal");
    assert_eq!(journal.state, JobState::Completed);
    // The core's own record: one plunge per cut, at the cut's place, in order.
    let done = plunges(&core.steps(), z_bottom);
    assert!(
        same_places(&done, &job_plunges(&job)),
        "the core plunged at {done:?}"
    );
}

#[test]
fn a_stop_mid_job_on_the_real_core_ends_knife_up_and_the_resume_cuts_the_rest_once() {
    stop_and_resume_on_the_real_core("grblhal-stop", None);
}

#[test]
fn without_bf_the_real_core_counts_what_ran_from_its_line_numbers() {
    // `$10=509`: the factory 511 without bit 1, so no `Bf:` in the reports; the numbered
    // lines' `Ln:` alone says what ran.
    stop_and_resume_on_the_real_core("grblhal-stop-ln", Some(509));
}

/// Real time, so that the stop lands in the middle of the motion. Under a work offset
/// that puts the whole job in negative machine space (as on a homed stock machine): the
/// core moves in machine coordinates, the program, the journal and the knife-up check are
/// in work coordinates. `status_mask`: a `$10` to write first.
fn stop_and_resume_on_the_real_core(name: &str, status_mask: Option<u32>) {
    let dir = scratch(name);
    let (core, machine, mut m) = configured_core(&dir, 1);
    if let Some(mask) = status_mask {
        m.command(&format!("$10={mask}")).expect("$10");
        let st = m.status().expect("status");
        assert_eq!(st.planner_free, None, "Bf still reported");
    }
    const G54: [f64; 4] = [-400.0, -300.0, -80.0, 0.0];
    m.set_work_origin(G54).expect("G10 L2 P1");
    let st = m.status().expect("status");
    assert_eq!(st.wco, G54, "the core reports the offset set");
    let steps = || in_work(core.steps(), G54);
    let (_, job, z_bottom, cuts) = planned_job(&machine);
    let stop = Arc::new(AtomicBool::new(false));
    let mut opts = options(&dir, &machine);
    opts.stop = Some(stop.clone());
    let err = run_job(&mut m, &job, &opts, &mut |p| {
        if p.cuts_done >= 5 {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .expect_err("the operator stops the job");
    let RunError::Stopped {
        knife_up,
        cuts_done,
        ..
    } = &err
    else {
        panic!("{err}")
    };
    assert!(*knife_up, "{err}");
    assert!(*cuts_done >= 5 && *cuts_done < cuts, "{err}");
    // The journal names exactly the cuts the core carried out, and the knife is up.
    let done = plunges(&steps(), z_bottom);
    let journal = Journal::load(&opts.journal).expect("journal");
    assert_eq!(
        journal.cuts_done,
        done.len(),
        "{err}; the core plunged {done:?}"
    );
    assert_eq!(journal.work_offset_mm, Some(G54));
    assert_eq!(
        journal.executed_from,
        Some(driver::journal::ExecutedFrom::LineNumbers)
    );
    assert!(
        core.steps()
            .iter()
            .all(|s| s.xyz_mm.iter().all(|&x| x <= 1e-9)),
        "the core moved in negative machine space"
    );
    assert_knife_up_in(&steps(), &machine);
    // The resume (a new connection) cuts the rest, none twice.
    drop(m);
    let mut m = core.machine();
    opts.stop = None;
    let report = resume_job(&mut m, &job, &opts.journal, &opts, &mut |_| {}).expect("resume");
    assert_eq!(report.cuts_done, cuts);
    let done = plunges(&steps(), z_bottom);
    assert!(
        same_places(&done, &job_plunges(&job)),
        "the core plunged at {done:?}"
    );
}

#[test]
fn a_feed_hold_on_the_real_core_stops_its_motion_and_the_resume_finishes_every_cut_once() {
    // Real time. The operator holds after 3 cuts for 1.5 s: the core decelerates and stands
    // (its own step report shows it still for over a second, which a running job never
    // is), then resumes; every cut once, at its place.
    let dir = scratch("grblhal-hold");
    let (core, machine, mut m) = configured_core(&dir, 1);
    let (_, job, z_bottom, cuts) = planned_job(&machine);
    let hold = Arc::new(AtomicBool::new(false));
    let mut opts = options(&dir, &machine);
    opts.hold = Some(hold.clone());
    let mut since: Option<std::time::Instant> = None;
    let mut states = Vec::new();
    let report = run_job(&mut m, &job, &opts, &mut |p| {
        if p.cuts_done >= 3 && since.is_none() {
            hold.store(true, Ordering::Relaxed);
            since = Some(std::time::Instant::now());
        }
        if let Some(t) = since.filter(|_| hold.load(Ordering::Relaxed)) {
            if let Some(s) = &p.status {
                states.push(s.state);
            }
            if t.elapsed() > Duration::from_millis(1500) {
                hold.store(false, Ordering::Relaxed);
            }
        }
    })
    .expect("run");
    assert_eq!(report.cuts_done, cuts);
    assert!(
        states.contains(&driver::grbl::State::Hold { complete: true }),
        "the core never said it was held: {states:?}"
    );
    // Inside the job only (the core stands before it and after it too): from its first
    // move to its last.
    let steps = core.steps();
    let moving: Vec<usize> = (1..steps.len())
        .filter(|&i| steps[i].xyz_mm != steps[i - 1].xyz_mm)
        .collect();
    let (first, last) = (moving[0], moving[moving.len() - 1]);
    let still_s = steps[first..=last]
        .windows(2)
        .fold((0.0_f64, 0.0_f64), |(best, run), w| {
            let run = if w[0].xyz_mm == w[1].xyz_mm {
                run + (w[1].t_s - w[0].t_s)
            } else {
                0.0
            };
            (best.max(run), run)
        })
        .0;
    eprintln!("feed hold on the real core: held 1.5 s, the core stood still {still_s:.2} s inside the job");
    assert!(still_s > 1.0, "the longest standstill was {still_s:.2} s");
    let done = plunges(&steps, z_bottom);
    assert!(
        same_places(&done, &job_plunges(&job)),
        "the core plunged at {done:?}"
    );
}

#[test]
fn the_twin_times_a_planned_job_as_the_real_core_runs_it() {
    // The core in real time with the machine's settings: its own simulated motion time
    // for the program against the twin's estimate (the machine twin, the twin crate) for the same program
    // and settings.
    let dir = scratch("grblhal-time");
    let (core, machine, mut m) = configured_core(&dir, 1);
    let (program, job, _, _) = planned_job(&machine);
    let t_start = core.steps().last().map_or(0.0, |s| s.t_s);
    run_job(&mut m, &job, &options(&dir, &machine), &mut |_| {}).expect("run");
    std::thread::sleep(Duration::from_millis(200));
    let steps = core.steps();
    let moving: Vec<&StepSample> = steps.iter().filter(|s| s.t_s > t_start).collect();
    let (first, last) = (
        moving.first().expect("motion"),
        moving.last().expect("motion"),
    );
    let core_s = last.t_s - first.t_s;
    let twin_s = twin::run(&program, &MotionSettings::for_machine(&machine), &machine)
        .expect("twin")
        .cycle_time_s;
    let ratio = twin_s / core_s;
    eprintln!("planned job: the real core moved for {core_s:.2} s, the twin estimates {twin_s:.2} s (ratio {ratio:.3})");
    assert!(
        (ratio - 1.0).abs() < 0.05,
        "core {core_s:.2} s, twin {twin_s:.2} s"
    );
}

#[test]
fn homing_on_the_real_core_without_switches_is_an_alarm_explained_and_unlock_clears_it() {
    // The simulator has no limit switches: `$H` runs the seek and raises ALARM:9 (no
    // switch found).
    let dir = scratch("grblhal-home");
    let core = RealCore::start(&dir, 0);
    let mut m = core.machine();
    m.connect().expect("connect");
    m.command("$22=1").expect("enable homing");
    let e = m.home().expect_err("no switches");
    assert!(
        matches!(e, driver::MachineError::Alarm { code: 9, .. })
            && e.to_string().contains("ALARM:9"),
        "{e}"
    );
    // The core resets itself after the homing alarm (its banner follows ALARM:9); an
    // `$X` sent into that reset is lost, so the unlock is tried again until it holds.
    let t0 = std::time::Instant::now();
    loop {
        let _ = m.unlock();
        let st = m.status().expect("status");
        if st.state == driver::grbl::State::Idle {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "still {st:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
    // With homing on, the core's machine space is -200..0 (its factory travel): the plate's
    // program, all positive, fits only through a work offset, and without one it is
    // refused before anything moves, the offset named.
    let machine = MachineSettings::default();
    let (_, job, _, _) = planned_job(&machine);
    let err = run_job(&mut m, &job, &options(&dir, &machine), &mut |_| {})
        .expect_err("outside the machine space");
    assert!(
        err.to_string().contains("machine space after homing")
            && err.to_string().contains("work offset 0.000,0.000,0.000"),
        "{err}"
    );
    m.set_work_origin([-200.0, -200.0, -10.0, 0.0])
        .expect("G10 L2 P1");
    // With the start-up lock on as well (`$22=5`: bits 0 and 2 of grblHAL's homing
    // flags) the core starts locked: a job is refused unless homing is asked for (it
    // moves the machine), and asked, it homes first and says why it cannot.
    m.command("$22=5").expect("start-up lock");
    m.reset().expect("reset");
    let st = m.status().expect("status");
    assert_eq!(st.state, driver::grbl::State::Alarm, "locked at start");
    let err = run_job(&mut m, &job, &options(&dir, &machine), &mut |_| {}).expect_err("locked");
    assert!(matches!(err, RunError::MustHome { .. }), "{err}");
    let asked = RunOptions {
        home_first: true,
        ..options(&dir, &machine)
    };
    let err = run_job(&mut m, &job, &asked, &mut |_| {}).expect_err("homing fails");
    assert!(err.to_string().contains("ALARM:9"), "{err}");
    // grblHAL with the lock refuses `$X` until homed (ALARM:11 again, or error:46;
    // stock GRBL and honeycut's emulator let `$X` through): the error says so.
    let refused = m.unlock().expect_err("locked until homed");
    let text = refused.to_string().to_lowercase();
    assert!(
        text.contains("homing") || text.contains("home machine"),
        "{refused}"
    );
}

#[test]
fn a_job_that_turns_the_knife_is_refused_by_a_controller_without_an_a_axis() {
    // GRBL 1.1 on an Arduino is a three-axis build.
    let info = driver::machine::ControllerInfo::from_replies(
        driver::grbl::Banner::parse("Grbl 1.1h ['$' for help]").expect("banner"),
        [driver::grbl::Reply::parse("[AXS:3:XYZ]")],
    );
    assert_eq!(info.axes.as_deref(), Some("XYZ"));
    let machine = MachineSettings::default();
    let (_, job, _, _) = planned_job(&machine);
    // The emulator told to say it is such a build.
    let mut cfg = driver::emulator::ControllerConfig::new(&machine, Default::default());
    cfg.axes = "XYZ".into();
    let mut twin =
        driver::twin::TwinMachine::new(driver::emulator::Controller::new(cfg, Default::default()));
    let dir = scratch("grblhal-axes");
    let err = run_job(&mut twin, &job, &options(&dir, &machine), &mut |_| {}).expect_err("refused");
    assert!(
        matches!(err, RunError::MissingAxis { axis: 'A', .. }) && err.to_string().contains("XYZ"),
        "{err}"
    );
    assert!(twin.controller().plunges().is_empty(), "nothing moved");
}

#[test]
fn a_run_on_factory_settings_says_how_much_slower_the_controller_will_cut() {
    // The core as it comes (500 mm/min, 10 mm/s²): the run says which settings differ
    // and what the twin makes of the job under the controller's own settings.
    let dir = scratch("grblhal-factory");
    let core = RealCore::start(&dir, 0);
    let machine = MachineSettings::default();
    let mut m = core.machine();
    let info = m.connect().expect("connect");
    let (_, job, _, _) = planned_job(&machine);
    let check = driver::runner::check_settings(&info, &job, &machine).expect("differences");
    assert!(
        check
            .differences
            .iter()
            .any(|&(k, _, got)| k == 112 && got == Some(500.0)),
        "{check:?}"
    );
    assert!(
        check.controller_cycle_s > 5.0 * check.planned_cycle_s,
        "{check}"
    );
    assert!(check.to_string().contains("$110=500"), "{check}");
}

#[test]
fn an_error_mid_job_on_the_real_core_stops_knife_up_with_the_cuts_it_made() {
    // A line the core refuses (a word twice: error:25) before the last plunge of a job
    // longer than the core's 100-block planner, so that the core parses it only once
    // motion has freed room: cuts have run when the error comes. grblHAL latches the
    // error (nothing after it runs until a reset).
    let dir = scratch("grblhal-error");
    let (core, machine, mut m) = configured_core(&dir, 0);
    let (program, _, z_bottom, cuts) = planned_plate(&machine, [200.0, 140.0]);
    assert!(cuts > 40, "{cuts} cuts: not past the planner");
    let mut lines: Vec<&str> = program.lines().collect();
    let last = lines
        .iter()
        .rposition(|l| l.starts_with("G1 Z"))
        .expect("a plunge");
    lines.insert(last, "G0 X10 X20");
    let bad = lines.join("\n") + "\n";
    let job = driver::job::Job::parse(
        "bad.nc",
        &bad,
        &MotionSettings::for_machine(&machine),
        [0.0; 4],
    )
    .expect("job");
    let err = run_job(&mut m, &job, &options(&dir, &machine), &mut |_| {})
        .expect_err("the core refuses the line");
    let RunError::Stopped {
        knife_up,
        cuts_done,
        fault,
        ..
    } = &err
    else {
        panic!("{err}")
    };
    assert!(*knife_up, "{err}");
    assert!(fault.to_string().contains("error:25"), "{fault}");
    // The journal's count is the core's: the plunges it really made.
    let done = plunges(&core.steps(), z_bottom);
    assert_eq!(*cuts_done, done.len(), "{err}; the core plunged {done:?}");
    assert!(*cuts_done > 0 && *cuts_done < cuts, "{err}");
    assert_knife_up_in(&core.finish(), &machine);
}

#[test]
fn a_checked_run_on_the_real_core_refuses_a_bad_line_unmoved_then_cuts_every_cut_once() {
    let dir = scratch("grblhal-check");
    // As fast as the host allows (-t 0), as the planned job.
    let (core, machine, mut m) = configured_core(&dir, 0);
    let (_, job, z_bottom, cuts) = planned_job(&machine);
    let mut opts = options(&dir, &machine);
    opts.check_first = true;
    // A line no GRBL takes, in the middle of the program: the core's parser refuses it in
    // check mode, and nothing has moved.
    let mut bad = job.clone();
    bad.lines.insert(10, "G999".into());
    bad.source_line.insert(10, 9999);
    let err = run_job(&mut m, &bad, &opts, &mut |_| {}).expect_err("G999 refused");
    let RunError::CheckFailed {
        source_line,
        message,
        ..
    } = &err
    else {
        panic!("{err}")
    };
    assert_eq!(*source_line, 9999, "{err}");
    assert!(message.contains("error:20"), "{message}");
    assert!(
        plunges(&core.steps(), z_bottom).is_empty(),
        "check mode moved the knife"
    );
    // Out of check mode (the core resets itself on leaving it): the good program, checked
    // first, runs to the end, one plunge per cut at its place.
    let report = run_job(&mut m, &job, &opts, &mut |_| {}).expect("checked run");
    eprintln!(
        "checked run: {} cycle start(s) sent to a core idle with motion queued",
        report.cycle_restarts
    );
    assert_eq!(report.cuts_done, cuts);
    let done = plunges(&core.steps(), z_bottom);
    assert!(
        same_places(&done, &job_plunges(&job)),
        "the core plunged at {done:?}"
    );
}

#[test]
fn a_link_lost_with_the_core_restarted_mid_job_keeps_the_journal_and_nothing_moves_until_homed() {
    // The controller goes away mid-job (the simulator and its pty killed, as a board
    // that loses power or a cable pulled out and a board that resets when it comes back)
    // and comes back on the same link, restarted: its settings kept (EEPROM), its
    // position not. The job stops; the journal keeps the cuts the core made; the resume
    // on the restarted core does not move it until it is homed.
    let dir = scratch("grblhal-link-lost");
    let (core, machine, mut m) = configured_core(&dir, 1);
    let (_, job, z_bottom, cuts) = planned_job(&machine);
    let opts = options(&dir, &machine);
    let mut core = Some(core);
    let mut before = Vec::new();
    let err = run_job(&mut m, &job, &opts, &mut |p| {
        if p.cuts_done >= 3 {
            if let Some(c) = core.take() {
                drop(c);
                before = read_steps(&dir.join("grblhal/step.out"));
                core = Some(RealCore::start(&dir, 1));
            }
        }
    })
    .expect_err("the link went away");
    eprintln!("{err}");
    let done_before = plunges(&before, z_bottom);
    let journal = Journal::load(&opts.journal).expect("journal");
    eprintln!(
        "journal: {} done, state {:?}; the core plunged {} times before it went",
        journal.cuts_done,
        journal.state,
        done_before.len()
    );
    assert!(
        journal.cuts_done <= done_before.len(),
        "the journal counts a cut that did not run"
    );
    assert!(
        journal.cuts_done >= 3 && journal.cuts_done < cuts,
        "{}",
        journal.cuts_done
    );
    assert!(
        journal.needs_homing,
        "a position across a lost link is not trusted"
    );
    assert_ne!(journal.knife_up, Some(true), "the knife cannot be known up");
    assert!(err.to_string().contains("NOT confirmed up"), "{err}");
    // The restarted core has not moved since it came back (it printed its banner before
    // the link was re-opened, so only its position off the program's path says it
    // restarted; before that check the driver raised its knife, moving a controller
    // that believed a position it never measured).
    let core = core.expect("the core came back");
    let still = |steps: &[StepSample]| {
        steps.iter().all(|s| {
            s.xyz_mm
                .iter()
                .zip(&steps[0].xyz_mm)
                .all(|(a, b)| (a - b).abs() < 1e-9)
        })
    };
    assert!(still(&core.steps()), "the restarted core moved");
    drop(m);
    let mut m = core.machine();
    let e = resume_job(&mut m, &job, &opts.journal, &opts, &mut |_| {}).expect_err("not homed");
    // The resume must home first, and homing was not asked for.
    assert!(
        matches!(
            e,
            RunError::MustHome {
                again: "resume",
                ..
            }
        ),
        "{e}"
    );
    assert!(still(&core.steps()), "the refused resume moved the core");
    // Asked, it homes first; this core has no homing cycle ($22=0), so it refuses.
    let asked = RunOptions {
        home_first: true,
        ..opts.clone()
    };
    let e = resume_job(&mut m, &job, &opts.journal, &asked, &mut |_| {}).expect_err("not homed");
    eprintln!("{e}");
    assert!(e.to_string().contains("$H refused"), "{e}");
    assert!(still(&core.steps()), "the resume moved the core");
}

#[test]
fn a_held_jog_on_the_real_core_stops_at_the_jog_cancel_where_it_stands() {
    // The console's held jog button on the real core (real time): the jog is sent to the
    // end of the travel, and grblHAL's own jog cancel (0x85) stops it, decelerating, with
    // nothing run on after.
    let dir = scratch("grblhal-jog-held");
    let (_core, machine, mut m) = configured_core(&dir, 1);
    m.set_work_origin([0.0, 0.0, -30.0, 0.0]).expect("G10");
    let info = m.connect().expect("reconnect");
    let before = m.status().expect("status").work();
    let polls = std::cell::Cell::new(0usize);
    let stop = || {
        polls.set(polls.get() + 1);
        polls.get() > 5
    };
    let mut states = Vec::new();
    let st = driver::runner::jog_until(&mut m, &info, &machine, 0, true, 2000.0, &stop, &mut |s| {
        states.push(s.state)
    })
    .expect("held jog");
    let x = st.work()[0] - before[0];
    eprintln!("real core: held jog moved {x:.3} mm; states {states:?}");
    assert_eq!(st.state, driver::grbl::State::Idle);
    assert!(states.contains(&driver::grbl::State::Jog), "{states:?}");
    // Half a second or so at 33 mm/s, far short of the travel's end.
    assert!(x > 5.0 && x < 60.0, "moved {x} mm");
    m.dwell(0.5);
    let later = m.status().expect("status").work();
    assert!(
        (later[0] - st.work()[0]).abs() < 1e-3,
        "{later:?} after {:?}",
        st.work()
    );
    assert!((later[2] - 30.0).abs() < 1e-3, "{later:?}");
}

#[test]
fn a_link_lost_and_put_back_with_the_core_running_on_stops_knife_up_with_the_cuts_it_made() {
    // The cable pulled out mid-job and put back a second later, the core not restarted:
    // it ran on through the lines in its buffer meanwhile. The driver re-opens the link,
    // finds the core where the program goes (not restarted), stops it with the knife up,
    // and the journal names exactly the cuts the core made; the position across the lost
    // link is not trusted for the rest (the resume homes first).
    let dir = scratch("grblhal-cable");
    let (core, machine, first) = configured_core(&dir, 1);
    drop(first);
    let _held_open = std::fs::File::open(&core.link).expect("hold the core's pty open");
    let outer = dir.join("cable.tty");
    let mut cable = Some(Relay::start(&core.link, &outer));
    let mut m = machine_on(&outer);
    let (_, job, z_bottom, cuts) = planned_job(&machine);
    let opts = options(&dir, &machine);
    let mut put_back: Option<std::thread::JoinHandle<Relay>> = None;
    let (core_link, outer_path) = (core.link.clone(), outer.clone());
    let err = run_job(&mut m, &job, &opts, &mut |p| {
        if p.cuts_done >= 3 && cable.is_some() {
            drop(cable.take());
            let (a, b) = (core_link.clone(), outer_path.clone());
            put_back = Some(std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(1000));
                Relay::start(&a, &b)
            }));
        }
    })
    .expect_err("the link went away");
    eprintln!("{err}");
    let _cable = put_back.expect("pulled out").join().expect("put back");
    let journal = Journal::load(&opts.journal).expect("journal");
    // Ended first: the core stood still since the stop, and its report's last line (where
    // that last move ended) is written only on the way out.
    let steps = core.finish();
    let done = plunges(&steps, z_bottom);
    eprintln!(
        "journal: {} done (+{} beyond), state {:?}; the core plunged {} times",
        journal.cuts_done,
        journal.cuts_done_beyond.len(),
        journal.state,
        done.len()
    );
    assert_eq!(journal.state, JobState::Stopped);
    assert!(
        journal.cuts_done > 3 && journal.cuts_done < cuts,
        "{}",
        journal.cuts_done
    );
    assert_eq!(
        journal.cuts_done + journal.cuts_done_beyond.len(),
        done.len(),
        "the journal names exactly the cuts the core made"
    );
    assert_eq!(journal.knife_up, Some(true), "{err}");
    assert_knife_up_in(&steps, &machine);
    assert!(
        journal.needs_homing,
        "a position across a lost link is not trusted"
    );
    // Not restarted: the core's clock ran on through the outage without a gap back to 0.
    assert!(
        steps.windows(2).all(|w| w[1].t_s >= w[0].t_s),
        "the core's clock went back: it restarted"
    );
}
