//! The driver: one job, the same cases on the in-process twin and on the serial
//! controller (the real serialport code path) talking to the twin behind a pty.

use crate::util::{honeycut, scratch};
use driver::emulator::{Controller, ControllerConfig, ExecutedPlunge, Faults};
use driver::job::Job;
use driver::journal::{JobState, Journal};
use driver::machine::{Machine, StreamEvent};
use driver::pty::{ServeConfig, TwinServer};
use driver::runner::{resume_job, run_job, RunError, RunOptions};
use driver::serial::{SerialConfig, SerialMachine};
use driver::twin::TwinMachine;
use scenes::machine::MachineSettings;
use std::path::{Path, PathBuf};
use std::time::Duration;
use twin::MotionSettings;

/// A job of `cuts` cuts on a grid, every knife angle different.
pub fn program(cuts: usize) -> String {
    let mut s = String::from("(test job)\nG21 G90 G17 G94\nG0 Z5.000 A0.000\n");
    for i in 0..cuts {
        let x = 100.0 + (i % 20) as f64 * 30.0 + 0.37 * (i / 20) as f64;
        let y = 100.0 + (i / 20) as f64 * 25.0;
        let a = ((i * 37) % 180) as f64 - 90.0;
        s += &format!(
            "(cut {i})\nG0 X{x:.4} Y{y:.4} A{a:.3}\nG1 Z-12.000 A{a:.3} F90000\nG0 Z5.000 A{a:.3}\n"
        );
    }
    s + "M2\n"
}

fn job(cuts: usize) -> Job {
    let m = MachineSettings::default();
    Job::parse(
        "test.nc",
        &program(cuts),
        &MotionSettings::for_machine(&m),
        [0.0; 4],
    )
    .expect("job")
}

#[allow(clippy::large_enum_variant)] // two rigs per test
enum Rig {
    Twin(TwinMachine),
    Serial(Option<SerialMachine>, TwinServer, PathBuf),
}

fn controller(faults: Faults, rx: usize) -> Controller {
    controller_shifted(faults, rx, [0.0; 4])
}

/// A controller whose status reports carry `status_mask` (`$10`); `grbl_1_1`: stock GRBL
/// 1.1 (an Arduino's): 15 planner blocks, a 128-byte receive buffer, and no error latch
/// (after an `error:N` the lines after it run). For GRBL 1.1, 3 is `MPos` and `Bf` only (a
/// build without line numbers), 7 with `Ln` too.
fn controller_reporting_as(faults: Faults, status_mask: u32, grbl_1_1: bool) -> Controller {
    let mut cfg = ControllerConfig::new(
        &MachineSettings::default(),
        scenes::machine::Knife::default(),
    );
    if grbl_1_1 {
        cfg.flavour = driver::grbl::Flavour::Grbl;
        cfg.planner_blocks = 15;
        cfg.rx_buffer_bytes = 128;
    }
    cfg.status_mask = status_mask;
    Controller::new(cfg, faults)
}

fn controller_grbl(faults: Faults, status_mask: u32) -> Controller {
    controller_reporting_as(faults, status_mask, true)
}

fn controller_reporting(faults: Faults, status_mask: u32) -> Controller {
    controller_reporting_as(faults, status_mask, false)
}

/// A controller whose stored G54 puts the work origin `shift` away from the table's
/// corner (as an operator sets it).
fn controller_shifted(faults: Faults, rx: usize, shift: [f64; 4]) -> Controller {
    let mut cfg = ControllerConfig::new(
        &MachineSettings::default(),
        scenes::machine::Knife::default(),
    );
    cfg.rx_buffer_bytes = rx;
    let o = cfg.default_work_offset_mm();
    cfg.work_offset_mm = Some(std::array::from_fn(|i| o[i] + shift[i]));
    Controller::new(cfg, faults)
}

fn serial(link: &Path) -> SerialMachine {
    let mut cfg = SerialConfig::new(&link.to_string_lossy());
    // 2 s: with the real core's CPU-bound simulator beside the suite on 2 cores, 0.5 s
    // fired on a healthy pty (seen: a status reply later than that, 6 runs in 6).
    cfg.watchdog_s = 2.0;
    cfg.progress_timeout_s = 5.0;
    SerialMachine::new(cfg)
}

/// Faults: `error:20` (latched on grblHAL) to the `line`-th line received.
fn refuse_line(line: usize) -> Faults {
    Faults {
        error_on_line: Some((line, 20)),
        ..Faults::default()
    }
}

/// The same controller on both machines: in process, and behind a pty in `dir`.
fn both_rigs(dir: &Path, make: impl Fn() -> Controller) -> [Rig; 2] {
    [Rig::twin_on(make()), Rig::serial_on(make(), dir)]
}

impl Rig {
    fn twin(faults: Faults) -> Rig {
        Rig::twin_on(controller(faults, 1024))
    }

    fn twin_on(ctl: Controller) -> Rig {
        let mut t = TwinMachine::new(ctl);
        t.watchdog_s = 0.5;
        Rig::Twin(t)
    }

    fn serial(faults: Faults, dir: &Path, rx: usize) -> Rig {
        Rig::serial_on(controller(faults, rx), dir)
    }

    fn serial_on(ctl: Controller, dir: &Path) -> Rig {
        Rig::serial_paced(ctl, dir, f64::INFINITY)
    }

    /// Behind a pty whose motion takes `speed` × less than real time.
    fn serial_paced(ctl: Controller, dir: &Path, speed: f64) -> Rig {
        let link = dir.join("tty");
        let server = TwinServer::start(
            ServeConfig {
                link: link.clone(),
                baud: 0,
                speed,
                replug_after_s: 0.2,
            },
            ctl,
        )
        .expect("serve");
        Rig::Serial(Some(serial(&link)), server, link)
    }

    fn name(&self) -> &'static str {
        match self {
            Rig::Twin(_) => "twin",
            Rig::Serial(..) => "serial",
        }
    }

    fn machine(&mut self) -> &mut dyn Machine {
        match self {
            Rig::Twin(t) => t,
            Rig::Serial(m, _, _) => m.as_mut().expect("serial machine"),
        }
    }

    /// A new connection (the old port closed), as a resuming sender makes.
    fn reopen(&mut self) {
        if let Rig::Serial(m, _, link) = self {
            *m = None;
            *m = Some(serial(link));
        }
    }

    fn plunges(&self) -> Vec<ExecutedPlunge> {
        match self {
            Rig::Twin(t) => t.controller().plunges().to_vec(),
            Rig::Serial(_, s, _) => {
                std::thread::sleep(Duration::from_millis(60));
                s.state().plunges
            }
        }
    }

    /// Where the head is, in work coordinates.
    fn position(&self) -> [f64; 4] {
        match self {
            Rig::Twin(t) => t.controller().work_position(),
            Rig::Serial(_, s, _) => {
                std::thread::sleep(Duration::from_millis(60));
                s.state().position
            }
        }
    }
}

/// Which cut each plunge was (by the head position), in order.
fn cut_indices(job: &Job, plunges: &[ExecutedPlunge]) -> Vec<usize> {
    plunges
        .iter()
        .map(|p| {
            job.cuts
                .iter()
                .position(|c| {
                    let e = job.end[c.plunge];
                    (e[0] - p.head[0]).abs() < 1e-6 && (e[1] - p.head[1]).abs() < 1e-6
                })
                .expect("a plunge at no cut of the job")
        })
        .collect()
}

fn options(dir: &Path) -> RunOptions {
    RunOptions {
        journal: dir.join("job.journal.json"),
        machine: MachineSettings::default(),
        // The tests' controllers are locked at power-on; refusing without it is tested
        // on its own (`a_locked_controller_is_not_homed_unless_asked`).
        home_first: true,
        stop: None,
        check_first: false,
        hold: None,
    }
}

#[test]
fn a_300_cut_job_is_acknowledged_in_order_and_every_cut_runs_once() {
    let j = job(300);
    assert_eq!(j.cuts.len(), 300);
    let dir = scratch("driver-full");
    // GRBL's 128-byte buffer on the serial side: character counting must hold it full
    // without overflowing.
    for mut rig in [
        Rig::twin(Faults::default()),
        Rig::serial(Faults::default(), &dir, 128),
    ] {
        let m = rig.machine();
        let info = m.connect().expect("connect");
        assert_eq!(info.settings.max_travel(0), Some(1500.0));
        m.home().expect("home");
        let mut acks = Vec::new();
        m.stream(&j, &mut |ev| {
            if let StreamEvent::Acked { line } = ev {
                acks.push(line);
            }
            driver::machine::Flow::Go
        })
        .expect("stream");
        assert_eq!(
            acks,
            (0..j.lines.len()).collect::<Vec<_>>(),
            "{}",
            rig.name()
        );
        let cuts = cut_indices(&j, &rig.plunges());
        assert_eq!(cuts, (0..300).collect::<Vec<_>>(), "{}", rig.name());
        if let Rig::Serial(_, s, _) = &rig {
            let st = s.state();
            assert_eq!(st.overflows, 0, "the receive buffer overflowed");
            // $I, $$, $H and the job.
            assert_eq!(st.lines, 3 + j.lines.len());
        }
    }
}

/// What a fault must leave.
#[derive(Clone, Copy, Debug)]
struct Expect {
    /// The knife raised after the stop.
    knife_up: bool,
    /// The resume homes first (the position is lost, or treated as lost).
    homing: bool,
    /// The journal knows exactly what ran (else: at most what ran, and the resume may
    /// repeat the cuts after its count — a controller that restarted cannot say).
    exact: bool,
}

/// The knife up, the position kept, the count exact.
const KNIFE_UP: Expect = Expect {
    knife_up: true,
    homing: false,
    exact: true,
};

/// Runs a job that `faults` interrupts, checks the safe stop and the journal against what
/// the machine really did, resumes, and checks that every cut ran exactly once.
fn fault_then_resume(rig: &mut Rig, dir: &Path, expect_knife_up: bool) {
    let expect = if expect_knife_up {
        KNIFE_UP
    } else {
        Expect {
            knife_up: false,
            homing: true,
            exact: true,
        }
    };
    fault_then_resume_expecting(rig, dir, expect)
}

fn fault_then_resume_expecting(rig: &mut Rig, dir: &Path, expect: Expect) {
    let j = job(300);
    let opts = options(dir);
    let _ = std::fs::remove_file(&opts.journal);
    let err = run_job(rig.machine(), &j, &opts, &mut |_| {}).expect_err("the fault stops the job");
    let RunError::Stopped {
        knife_up,
        cuts_done,
        ..
    } = &err
    else {
        panic!("{}: {err}", rig.name())
    };
    let name = rig.name();
    assert_eq!(*knife_up, expect.knife_up, "{name}: {err}");
    let journal = Journal::load(&opts.journal).expect("journal");
    assert_eq!(journal.state, JobState::Stopped);
    assert_eq!(journal.cuts_done, *cuts_done);
    assert!(journal.fault.is_some());
    let done = rig.plunges();
    // The journal names exactly the cuts the machine carried out (in order, and any that
    // ran past a refused line on a controller without an error latch).
    if expect.exact {
        assert_eq!(
            journal.cuts_done + journal.cuts_done_beyond.len(),
            done.len(),
            "{name}: {err}; beyond {:?}",
            journal.cuts_done_beyond
        );
    } else {
        assert!(journal.cuts_done <= done.len(), "{name}: {err}");
    }
    assert!(
        journal.cuts_done > 0 && journal.cuts_done < 300,
        "{name}: {}",
        journal.cuts_done
    );
    if expect.knife_up {
        assert!(
            rig.position()[2] >= 5.0 - 1e-6,
            "{name}: knife at {:?}",
            rig.position()
        );
    }
    assert_eq!(journal.needs_homing, expect.homing, "{name}: {err}");
    rig.reopen();
    if expect.homing {
        // Homing moves the machine: a resume that needs it is refused unless asked.
        let at = rig.position();
        let unasked = RunOptions {
            home_first: false,
            ..opts.clone()
        };
        let e = resume_job(rig.machine(), &j, &opts.journal, &unasked, &mut |_| {})
            .expect_err("a resume that must home, not asked to");
        assert!(
            matches!(
                &e,
                RunError::MustHome {
                    again: "resume",
                    ..
                }
            ),
            "{name}: {e}"
        );
        assert_eq!(rig.position(), at, "{name}: nothing moved");
        assert_eq!(
            Journal::load(&opts.journal).expect("journal"),
            journal,
            "{name}"
        );
    }
    let report = resume_job(rig.machine(), &j, &opts.journal, &opts, &mut |_| {})
        .unwrap_or_else(|e| panic!("{name}: resume: {e}"));
    assert_eq!(report.cuts_done, 300);
    assert_eq!(report.resumed_after, Some(journal.cuts_done));
    assert_eq!(report.homed, expect.homing);
    let mut cuts = cut_indices(&j, &rig.plunges());
    if !expect.exact {
        // Repeated: only cuts after the journal's count that ran before the stop.
        let again: Vec<usize> = cuts[done.len()..]
            .iter()
            .copied()
            .filter(|c| cuts[..done.len()].contains(c))
            .collect();
        assert!(
            again.iter().all(|&c| c >= journal.cuts_done),
            "{name}: {again:?} before {}",
            journal.cuts_done
        );
        cuts.sort_unstable();
        cuts.dedup();
    } else if !journal.cuts_done_beyond.is_empty() {
        // Cuts that ran past a refused line came before it; the resume made the refused
        // one after them.
        cuts.sort_unstable();
    }
    assert_eq!(
        cuts,
        (0..300).collect::<Vec<_>>(),
        "{name}: a cut repeated or lost"
    );
    let journal = Journal::load(&opts.journal).expect("journal");
    assert_eq!(journal.state, JobState::Completed);
    assert_eq!(journal.starts, 2);
}

fn each_rig(faults: Faults, expect_knife_up: bool) {
    let dir = scratch("driver-fault");
    for mut rig in [
        Rig::twin(faults.clone()),
        Rig::serial(faults.clone(), &dir, 1024),
    ] {
        fault_then_resume(&mut rig, &dir, expect_knife_up);
    }
}

#[test]
fn a_locked_controller_is_not_homed_unless_asked() {
    // Homing moves the machine: a job on a controller in alarm, or one that check mode
    // left locked, is refused with what to do, and nothing moves.
    let dir = scratch("driver-locked");
    let j = job(5);
    for mut rig in both_rigs(&dir, || controller(Faults::default(), 1024)) {
        let name = rig.name();
        let opts = RunOptions {
            home_first: false,
            ..options(&dir)
        };
        let _ = std::fs::remove_file(&opts.journal);
        rig.machine().connect().expect("connect");
        let at = rig.position();
        let e = run_job(rig.machine(), &j, &opts, &mut |_| {}).expect_err("locked");
        assert!(
            matches!(&e, RunError::MustHome { again: "start", .. }),
            "{name}: {e}"
        );
        let text = e.to_string();
        assert!(
            text.contains("in alarm")
                && text.contains("nothing has moved")
                && text.contains("--home"),
            "{name}: {text}"
        );
        assert_eq!(rig.position(), at, "{name}: nothing moved");
        assert!(rig.plunges().is_empty() && !opts.journal.exists(), "{name}");
        // Homed by the operator, the job (checked first in `$C`) runs without homing
        // again: leaving check mode resets the controller as GRBL does, keeping the
        // state it had (a controller that locks then is refused as above).
        rig.machine().home().expect("home");
        let checked = RunOptions {
            check_first: true,
            ..opts.clone()
        };
        let r = run_job(rig.machine(), &j, &checked, &mut |_| {}).expect("run");
        assert_eq!((r.cuts_done, r.homed), (5, false), "{name}");
    }
}

#[test]
fn an_error_reply_stops_with_the_knife_up_and_resume_finishes() {
    each_rig(refuse_line(400), true);
}

#[test]
fn an_alarm_that_keeps_the_position_stops_with_the_knife_up() {
    each_rig(
        Faults {
            alarm_on_line: Some((500, 2)),
            ..Faults::default()
        },
        true,
    );
}

#[test]
fn an_alarm_that_loses_the_position_leaves_the_knife_and_resume_homes() {
    each_rig(
        Faults {
            alarm_on_line: Some((500, 1)),
            ..Faults::default()
        },
        false,
    );
}

#[test]
fn a_raise_whose_answer_is_lost_still_counts_the_knife_up_where_the_controller_says_it_is() {
    // The safe stop's `G0 Z…` runs but its `ok` never comes (lost on the wire, or later
    // than the watchdog on a loaded controller): the knife is up where the controller's
    // report says it stands, whatever the raise's own answer (it used to read "knife NOT
    // confirmed up" with the head at safe Z).
    let j = job(300);
    let raise = format!(
        "G0 Z{:.3}",
        j.safe_z_mm.max(MachineSettings::default().safe_z_mm)
    );
    let faults = Faults {
        lose_reply_to: Some(raise),
        ..refuse_line(400)
    };
    each_rig(faults.clone(), true);
    // The raise's answer was indeed lost (the fault is used up).
    let mut rig = Rig::twin(faults);
    let _ = run_job(
        rig.machine(),
        &j,
        &options(&scratch("driver-lost-raise")),
        &mut |_| {},
    );
    let Rig::Twin(t) = &rig else { unreachable!() };
    assert_eq!(t.controller().faults().lose_reply_to, None);
}

#[test]
fn a_garbled_reply_stops_the_job() {
    each_rig(
        Faults {
            garble_reply_to_line: Some(450),
            ..Faults::default()
        },
        true,
    );
}

#[test]
fn a_stalled_controller_trips_the_watchdog() {
    each_rig(
        Faults {
            stall_after_lines: Some(350),
            ..Faults::default()
        },
        true,
    );
}

#[test]
fn a_status_request_the_controller_loses_is_asked_again_not_taken_for_a_hung_link() {
    // The grblHAL Simulator leaves a `?` unanswered now and then (one that arrives as a jog
    // ends: no reply until the next `?`), and a line can lose a byte. Asked once, that
    // tripped the watchdog.
    let dir = scratch("driver-lost-status");
    let faults = Faults {
        lose_status_request: Some(12),
        ..Faults::default()
    };
    for mut rig in [
        Rig::twin(faults.clone()),
        Rig::serial(faults.clone(), &dir, 1024),
    ] {
        let name = rig.name();
        let m = rig.machine();
        m.connect().expect("connect");
        for k in 0..24 {
            m.status()
                .unwrap_or_else(|e| panic!("{name}: status {k}: {e}"));
        }
    }
}

/// The link drops after 420 lines (and comes back); `restart`: the board restarts when it
/// is opened again.
fn drop_then_resume(name: &str, restart: bool, expect: Expect) {
    let dir = scratch(name);
    let faults = Faults {
        drop_after_lines: Some(420),
        restart_on_reopen: restart,
        ..Faults::default()
    };
    for mut rig in [
        Rig::twin(faults.clone()),
        Rig::serial(faults.clone(), &dir, 1024),
    ] {
        fault_then_resume_expecting(&mut rig, &dir, expect);
    }
}

#[test]
fn a_dropped_link_stops_the_job_and_the_position_tells_what_ran() {
    // Re-opened, the link raises the knife and the position says what ran; but a position
    // across a dropped link is not trusted for the rest: the resume homes first.
    let expect = Expect {
        knife_up: true,
        homing: true,
        exact: true,
    };
    drop_then_resume("driver-drop", false, expect);
}

#[test]
fn a_controller_that_restarted_while_the_link_was_down_is_not_moved_until_homed() {
    // An Arduino resets when its port opens: the re-opened link meets a banner and a
    // controller that believes a position it never measured. Nothing is sent to move it;
    // the resume homes and finishes the job, no cut skipped.
    let expect = Expect {
        knife_up: false,
        homing: true,
        exact: false,
    };
    drop_then_resume("driver-restart", true, expect);
}

#[test]
fn a_program_outside_the_travel_is_refused_before_anything_moves() {
    let m = MachineSettings::default();
    let text = "G21 G90\nG0 Z5\nG0 X1400 Y100\nG1 Z-12 F9000\nG0 Z5\n";
    // The twin's interpreter knows only its own travel; make the job with a wider one,
    // as a program for another machine would be.
    let mut wide = MotionSettings::for_machine(&m);
    wide.axes[0].max = 5000.0;
    let text = text.replace("X1400", "X1600");
    let j = Job::parse("far.nc", &text, &wide, [0.0; 4]).expect("job");
    let dir = scratch("driver-travel");
    let mut rig = Rig::twin(Faults::default());
    let e = run_job(rig.machine(), &j, &options(&dir), &mut |_| {}).expect_err("refused");
    assert!(
        e.to_string().contains("far.nc: line 3 moves X to 1600.000"),
        "{e}"
    );
    assert!(rig.plunges().is_empty());
}

#[test]
fn a_stop_and_resume_under_an_operators_work_offset_cut_every_cut_once() {
    // The operator's G54 puts the program 7.5 mm along X, 4 mm back along Y and 2 mm up
    // from the table's corner: the positions the journal keeps, the knife-up check and
    // the resume's place in the job are all in work coordinates.
    let dir = scratch("driver-offset-fault");
    let faults = refuse_line(400);
    let shift = [7.5, -4.0, 2.0, 0.0];
    for mut rig in both_rigs(&dir, || controller_shifted(faults.clone(), 1024, shift)) {
        fault_then_resume(&mut rig, &dir, true);
    }
}

#[test]
fn an_error_on_grbl_1_1_which_runs_on_past_it_stops_with_the_cuts_it_made() {
    // GRBL 1.1 does not latch an error: the lines after the refused one run until the
    // driver's feed hold. The journal must count what ran, not what was acknowledged
    // before the error.
    let dir = scratch("driver-grbl11");
    let faults = refuse_line(400);
    // Counted from the line numbers (`Ln:`), and from the planner queue alone (`Bf:`: the
    // refused line made no block).
    for mask in [7, 3] {
        for mut rig in both_rigs(&dir, || controller_grbl(faults.clone(), mask)) {
            fault_then_resume(&mut rig, &dir, true);
        }
    }
}

#[test]
fn a_controller_without_bf_counts_what_ran_from_the_line_numbers() {
    // `$10=5`: MPos and Ln, no Bf. Every line goes out numbered, and the report's `Ln:`
    // says which runs: the stop and the resume are as exact as with Bf.
    let dir = scratch("driver-ln");
    let faults = refuse_line(400);
    for mut rig in both_rigs(&dir, || controller_reporting(faults.clone(), 5)) {
        fault_then_resume(&mut rig, &dir, true);
        let journal = Journal::load(&dir.join("job.journal.json")).expect("journal");
        assert_eq!(
            journal.executed_from,
            Some(driver::journal::ExecutedFrom::LineNumbers)
        );
    }
}

#[test]
fn a_controller_reporting_neither_bf_nor_ln_is_refused_with_the_setting_to_change() {
    let dir = scratch("driver-thin");
    for mut rig in both_rigs(&dir, || controller_reporting(Faults::default(), 1)) {
        let name = rig.name();
        let j = job(5);
        let e = run_job(rig.machine(), &j, &options(&dir), &mut |_| {}).expect_err("refused");
        assert!(
            matches!(e, RunError::StatusReportsTooThin { .. }),
            "{name}: {e}"
        );
        assert!(e.to_string().contains("set $10=7"), "{name}: {e}");
        assert!(rig.plunges().is_empty(), "{name}: nothing moved");
        // Locked at power-on (the refused job did not home it): home, then set it.
        rig.machine().home().expect("home");
        rig.machine().command("$10=3").expect("$10");
        let r = run_job(rig.machine(), &j, &options(&dir), &mut |_| {}).expect("run");
        assert_eq!(r.cuts_done, 5);
        let journal = Journal::load(&options(&dir).journal).expect("journal");
        assert_eq!(
            journal.executed_from,
            Some(driver::journal::ExecutedFrom::PlannerBuffer)
        );
    }
}

#[test]
fn a_resume_under_another_work_offset_is_refused_until_it_is_set_back() {
    let dir = scratch("driver-offset-changed");
    for mut rig in [
        Rig::twin(refuse_line(200)),
        Rig::serial(refuse_line(200), &dir, 1024),
    ] {
        let name = rig.name();
        let j = job(100);
        let opts = options(&dir);
        let _ = std::fs::remove_file(&opts.journal);
        run_job(rig.machine(), &j, &opts, &mut |_| {}).expect_err("stopped");
        let journal = Journal::load(&opts.journal).expect("journal");
        let was = journal
            .work_offset_mm
            .expect("the journal keeps the offset");
        let done = rig.plunges().len();
        // The operator touches off again, 1 mm away.
        let m = rig.machine();
        m.set_work_origin([was[0] + 1.0, was[1], was[2], was[3]])
            .expect("G10");
        let e = resume_job(rig.machine(), &j, &opts.journal, &opts, &mut |_| {})
            .expect_err("another offset");
        assert!(
            matches!(e, RunError::WorkOffsetChanged { .. }),
            "{name}: {e}"
        );
        assert!(e.to_string().contains("set the offset back"), "{name}: {e}");
        assert_eq!(rig.plunges().len(), done, "{name}: nothing moved");
        rig.machine().set_work_origin(was).expect("G10 back");
        let r = resume_job(rig.machine(), &j, &opts.journal, &opts, &mut |_| {})
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(r.cuts_done, 100);
        assert_eq!(
            cut_indices(&j, &rig.plunges()),
            (0..100).collect::<Vec<_>>()
        );
    }
}

#[test]
fn the_travel_check_follows_the_work_offset_into_machine_space() {
    // X1480 fits the 1500 mm travel from the table's corner, but not with the work origin
    // 30 mm along X: the machine would have to go 10 mm past its end.
    let text = "G21 G90\nG0 Z5\nG0 X1480 Y100\nG1 Z-12 F9000\nG0 Z5\n";
    let j = Job::parse(
        "edge.nc",
        text,
        &MotionSettings::for_machine(&MachineSettings::default()),
        [0.0; 4],
    )
    .expect("job");
    let dir = scratch("driver-travel-offset");
    let mut rig = Rig::twin(Faults::default());
    run_job(rig.machine(), &j, &options(&dir), &mut |_| {}).expect("fits");
    let mut rig = Rig::twin_on(controller_shifted(
        Faults::default(),
        1024,
        [30.0, 0.0, 0.0, 0.0],
    ));
    let e = run_job(rig.machine(), &j, &options(&dir), &mut |_| {}).expect_err("refused");
    let text = e.to_string();
    assert!(
        text.contains("edge.nc: line 3 moves X to 1480.000"),
        "{text}"
    );
    assert!(text.contains("-30.000..1470.000"), "{text}");
    assert!(text.contains("work offset -1470.000"), "{text}");
    assert!(rig.plunges().is_empty());
}

#[test]
fn a_feed_hold_mid_job_stops_the_motion_until_resumed_and_every_cut_runs_once() {
    // The operator holds after 5 cuts for 0.8 s: nothing moves and nothing is
    // counted meanwhile (the status still comes), then the job goes on to the end.
    let dir = scratch("driver-hold");
    // Paced (twice real time): a hold needs motion in time to hold.
    let mut twin = TwinMachine::new(controller(Faults::default(), 1024));
    twin.speed = 2.0;
    for mut rig in [
        Rig::Twin(twin),
        Rig::serial_paced(controller(Faults::default(), 1024), &dir, 2.0),
    ] {
        let name = rig.name();
        let j = job(20);
        let hold = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut opts = options(&dir);
        opts.hold = Some(hold.clone());
        let mut held_since: Option<std::time::Instant> = None;
        let mut seen_held: Vec<(usize, [f64; 4])> = Vec::new();
        let report = run_job(rig.machine(), &j, &opts, &mut |p| {
            use std::sync::atomic::Ordering::Relaxed;
            if p.cuts_done >= 5 && held_since.is_none() {
                hold.store(true, Relaxed);
                held_since = Some(std::time::Instant::now());
            }
            if let (Some(t), true) = (held_since, hold.load(Relaxed)) {
                // Past the first 0.1 s (the hold decelerating), everything stands still.
                if t.elapsed() > Duration::from_millis(100) {
                    if let Some(s) = &p.status {
                        seen_held.push((p.cuts_done, s.work()));
                    }
                }
                if t.elapsed() > Duration::from_millis(800) {
                    hold.store(false, Relaxed);
                }
            }
        })
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(report.cuts_done, 20, "{name}");
        assert!(
            seen_held.len() >= 2,
            "{name}: {} reports while held",
            seen_held.len()
        );
        assert!(
            seen_held.windows(2).all(|w| w[0] == w[1]),
            "{name}: moved while held: {seen_held:?}"
        );
        assert_eq!(cut_indices(&j, &rig.plunges()), (0..20).collect::<Vec<_>>());
    }
}

#[test]
fn a_controller_left_idle_with_motion_queued_behind_the_programs_end_is_started_again() {
    // The real grblHAL core at `-t 0` ran its stepper dry mid-job: `Idle` with blocks
    // queued (`Bf:`, `Ln:`), and the program's `M2` waiting for the motion to end, which
    // never started again. Here the stepper runs dry once the last motion line is in.
    let dir = scratch("driver-starved");
    let j = job(20);
    let starved = Faults {
        starve_after_lines: Some(j.lines.len() - 1),
        ..Faults::default()
    };
    let mut twin = TwinMachine::new(controller(starved.clone(), 1024));
    twin.speed = 20.0;
    // A link of its own for each served controller.
    let sub = |name: &str| {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).expect("dir");
        d
    };
    for (mut rig, what) in [
        (Rig::Twin(twin), "twin"),
        (
            Rig::serial_paced(controller(starved.clone(), 1024), &sub("bf"), 20.0),
            "serial, Bf",
        ),
        (
            // `$10=5`: no `Bf:`; `Ln:` alone says that blocks wait.
            Rig::serial_paced(controller_reporting(starved.clone(), 5), &sub("ln"), 20.0),
            "serial, Ln only",
        ),
    ] {
        let mut idle_with_queue = 0;
        let report = run_job(rig.machine(), &j, &options(&dir), &mut |p| {
            if let Some(s) = &p.status {
                if s.state == driver::grbl::State::Idle && p.lines_acked < j.lines.len() {
                    idle_with_queue += 1;
                }
            }
        })
        .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(report.cuts_done, 20, "{what}");
        assert_eq!(report.cycle_restarts, 1, "{what}");
        assert_eq!(
            cut_indices(&j, &rig.plunges()),
            (0..20).collect::<Vec<_>>(),
            "{what}"
        );
        if what != "twin" {
            assert!(
                idle_with_queue >= 2,
                "{what}: {idle_with_queue} idle reports"
            );
        }
    }
}

#[test]
fn a_journal_for_another_program_is_refused() {
    let dir = scratch("driver-wrong-journal");
    let mut rig = Rig::twin(Faults::default());
    let opts = options(&dir);
    run_job(rig.machine(), &job(5), &opts, &mut |_| {}).expect("run");
    let e = resume_job(rig.machine(), &job(6), &opts.journal, &opts, &mut |_| {})
        .expect_err("wrong program");
    assert!(e.to_string().contains("belongs to"), "{e}");
}

#[test]
fn the_cli_runs_stops_and_resumes_on_the_twin() {
    let dir = scratch("driver-cli");
    let g = dir.join("part.nc");
    std::fs::write(&g, program(40)).expect("write");
    let gs = g.to_string_lossy().to_string();
    let (code, stdout, stderr) = honeycut(&[
        "run",
        "--twin",
        "--gcode",
        &gs,
        "--speed",
        "0",
        "--home",
        "--error-on-line",
        "60:20",
    ]);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("error:20") && stderr.contains("knife up"),
        "{stdout}{stderr}"
    );
    let journal = format!("{gs}.journal.json");
    assert!(stderr.contains(&journal), "{stderr}");
    // A fresh twin powers on locked: without --home the resume is refused, and says so.
    let (code, _, stderr) = honeycut(&["run", "--twin", "--resume", &journal, "--speed", "0"]);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("in alarm") && stderr.contains("--home") && stderr.contains("resume again"),
        "{stderr}"
    );
    let (code, stdout, stderr) = honeycut(&[
        "--json", "run", "--twin", "--resume", &journal, "--speed", "0", "--home",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    assert_eq!(v["cuts_done"], 40);
    assert!(
        v["resumed_after"].as_u64().is_some_and(|k| k > 0 && k < 40),
        "{v}"
    );
    // A fresh twin powers on locked: the resume homed it.
    assert_eq!(v["homed"], true);
    let (code, _, stderr) = honeycut(&["run", "--twin", "--gcode", "/nonexistent.nc"]);
    assert_ne!(code, 0);
    assert!(stderr.contains("/nonexistent.nc"), "{stderr}");
}

#[test]
fn any_sender_can_drive_twin_serve() {
    let dir = scratch("driver-serve");
    let g = dir.join("part.nc");
    std::fs::write(&g, program(30)).expect("write");
    let link = dir.join("tty");
    let server = crate::util::twin_serve(&link, 20);
    let (code, stdout, stderr) = honeycut(&[
        "--json",
        "run",
        "--port",
        &link.to_string_lossy(),
        "--gcode",
        &g.to_string_lossy(),
        "--home",
    ]);
    let s = crate::util::stop_twin_serve(server);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    assert_eq!(v["cuts_done"], 30);
    assert_eq!(s["plunges"], 30);
    assert_eq!(s["overflows"], 0);
    assert!(!link.exists(), "twin-serve removes its link");
}

#[test]
fn connect_says_what_the_controller_is_and_where_it_stands() {
    // The twin at power-on: locked, at home (the table's corner, Z at the top).
    let (code, stdout, stderr) = honeycut(&["--json", "connect", "--twin"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    assert_eq!(v["flavour"], "GrblHal", "{v}");
    assert_eq!(v["axes"], "XYZA");
    assert_eq!(v["state"], "Alarm", "{v}");
    assert!(
        v["advice"].as_str().is_some_and(|a| a.contains("$H")),
        "{v}"
    );
    let num = |k: &str, i: usize| v[k][i].as_f64().expect("number");
    assert_eq!(
        (num("work_mm", 0), num("work_mm", 1), num("work_mm", 2)),
        (0.0, 0.0, 100.0)
    );
    assert!(
        num("machine_mm", 0) < 0.0 && num("machine_mm", 1) < 0.0,
        "{v}"
    );
    assert_eq!(num("travel_max_mm", 0), 1500.0);
    // Over a link, homed: idle, the same positions; the text says it all.
    let dir = scratch("driver-connect");
    let link = dir.join("tty");
    let server = crate::util::twin_serve(&link, 20);
    let (code, stdout, stderr) =
        honeycut(&["connect", "--port", &link.to_string_lossy(), "--home"]);
    crate::util::stop_twin_serve(server);
    assert_eq!(code, 0, "{stderr}");
    for want in [
        "GrblHal",
        "axes XYZA",
        "homed ($H)",
        "state Idle",
        "work    X0.000 Y0.000 Z100.000",
        "status reports ($10=511): MPos, Bf yes, Ln yes",
        "machine space after homing X-1500.000 Y-1200.000 Z-150.000",
    ] {
        assert!(stdout.contains(want), "{want:?} not in\n{stdout}");
    }
}

#[test]
fn a_jog_moves_one_axis_with_the_knife_up_and_is_refused_otherwise() {
    let dir = scratch("driver-jog");
    for mut rig in both_rigs(&dir, || controller(Faults::default(), 1024)) {
        let name = rig.name();
        let machine = MachineSettings::default();
        let m = rig.machine();
        let info = m.connect().expect("connect");
        let refused = |r: Result<driver::machine::MachineStatus, RunError>| match r {
            Err(RunError::JogRefused { why }) => why,
            other => panic!("{name}: {other:?}"),
        };
        // Locked at power-on.
        let why = refused(driver::runner::jog(m, &info, &machine, 0, 10.0, 2000.0));
        assert!(why.contains("alarm"), "{name}: {why}");
        m.home().expect("home");
        let st = driver::runner::jog(m, &info, &machine, 0, 25.0, 2000.0).expect("jog X");
        assert!(
            (st.work()[0] - 25.0).abs() < 1e-6,
            "{name}: {:?}",
            st.work()
        );
        // Past the table's corner: outside the travel.
        let why = refused(driver::runner::jog(m, &info, &machine, 1, -5.0, 2000.0));
        assert!(why.contains("outside the travel"), "{name}: {why}");
        // Not below safe Z, and nothing sideways with the knife down.
        let why = refused(driver::runner::jog(m, &info, &machine, 2, -200.0, 2000.0));
        assert!(why.contains("below safe Z"), "{name}: {why}");
        m.command("G0 Z-5").expect("knife down");
        let why = refused(driver::runner::jog(m, &info, &machine, 0, 5.0, 2000.0));
        assert!(why.contains("the knife is down"), "{name}: {why}");
        let st = driver::runner::jog(m, &info, &machine, 2, 15.0, 2000.0).expect("jog Z up");
        assert!(
            (st.work()[2] - 10.0).abs() < 1e-6,
            "{name}: {:?}",
            st.work()
        );
        // A jog leaves the program's modes alone: its own G91 does not stay, the next
        // line is still absolute.
        m.command("G0 X40").expect("absolute move");
        assert!(
            (m.status().expect("status").work()[0] - 40.0).abs() < 1e-6,
            "{name}"
        );
    }
    // The CLI over a link: home, then jog.
    let link = dir.join("tty-cli");
    let server = crate::util::twin_serve(&link, 20);
    let l = link.to_string_lossy().to_string();
    let (code, _, stderr) = honeycut(&["connect", "--port", &l, "--home"]);
    assert_eq!(code, 0, "{stderr}");
    let (code, stdout, stderr) = honeycut(&["--json", "connect", "--port", &l, "--jog", "X+12.5"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    assert_eq!(v["work_mm"][0], 12.5, "{v}");
    assert_eq!(v["action"], "jogged X +12.500");
    let (code, _, stderr) = honeycut(&["connect", "--port", &l, "--jog", "Q5"]);
    assert_ne!(code, 0);
    assert!(stderr.contains("start with the axis"), "{stderr}");
    crate::util::stop_twin_serve(server);
}

#[test]
fn work_offsets_shift_the_program_in_negative_machine_space_on_both_machines() {
    let dir = scratch("driver-offset");
    for mut rig in [
        Rig::twin(Faults::default()),
        Rig::serial(Faults::default(), &dir, 1024),
    ] {
        let name = rig.name();
        let m = rig.machine();
        m.connect().expect("connect");
        // Locked at power-on: motion is refused until homed.
        assert!(m.command("G0 X5").is_err(), "{name}");
        m.home().expect("home");
        // Stock GRBL's machine space: negative after homing, the program's frame through
        // the stored G54 (work X0 Y0 on the table's corner).
        let st = m.status().expect("status");
        assert!(st.wco_known, "{name}: the offset is read on connecting");
        assert!(
            st.mpos[..3].iter().all(|&x| x <= 1e-9),
            "{name}: {:?}",
            st.mpos
        );
        for (got, want) in st.work().iter().zip([0.0, 0.0, 100.0, 0.0]) {
            assert!((got - want).abs() < 1e-3, "{name}: {:?}", st.work());
        }
        // The operator moves the work origin 10 mm along X and 20 mm along Y.
        let g54 = st.wco;
        m.set_work_origin([g54[0] + 10.0, g54[1] + 20.0, g54[2], 0.0])
            .expect("G10");
        m.command("G0 X5 Y5 Z5 A30").expect("move");
        let st = m.status().expect("status");
        assert_eq!(st.state, driver::grbl::State::Idle, "{name}");
        for (got, want) in st.work().iter().zip([5.0, 5.0, 5.0, 30.0]) {
            assert!((got - want).abs() < 1e-3, "{name}: {:?}", st.work());
        }
        let want = [g54[0] + 15.0, g54[1] + 25.0, g54[2] + 5.0, 30.0];
        for (got, want) in st.mpos.iter().zip(want) {
            assert!((got - want).abs() < 1e-3, "{name}: {:?}", st.mpos);
        }
        // Real-time commands when idle change nothing; a reset leaves it idle.
        m.feed_hold().expect("hold");
        m.resume().expect("resume");
        m.reset().expect("reset");
        assert_eq!(m.status().expect("status").state, driver::grbl::State::Idle);
    }
}

#[test]
fn a_long_slow_move_is_progress_not_a_stall() {
    // One line that takes 2 s with the planner holding it: no ok and no new executed
    // line come for as long as it moves. The progress watchdog (0.6 s here) must count
    // the reported motion, or it stops a healthy machine in the middle of a slow line.
    let dir = scratch("driver-slow-line");
    let link = dir.join("tty");
    let _server = TwinServer::start(
        ServeConfig {
            link: link.clone(),
            baud: 0,
            speed: 1.0,
            replug_after_s: 0.2,
        },
        controller(Faults::default(), 1024),
    )
    .expect("serve");
    let mut cfg = SerialConfig::new(&link.to_string_lossy());
    cfg.watchdog_s = 0.5;
    cfg.progress_timeout_s = 0.6;
    let mut m = SerialMachine::new(cfg);
    m.connect().expect("connect");
    let program = "G21 G90 G17 G94\nG0 Z5.000\nG1 X40.000 F1200\nM2\n";
    let settings = MachineSettings::default();
    let j = Job::parse(
        "slow.nc",
        program,
        &MotionSettings::for_machine(&settings),
        [0.0; 4],
    )
    .expect("job");
    let t0 = std::time::Instant::now();
    run_job(&mut m, &j, &options(&dir), &mut |_| {}).expect("a slow line is not a stall");
    assert!(
        t0.elapsed().as_secs_f64() > 1.5,
        "the line took {:.2} s: it should take 2 s in real time",
        t0.elapsed().as_secs_f64()
    );
}

#[test]
fn a_checked_run_stops_at_a_line_the_controller_refuses_before_anything_moves() {
    let j = job(20);
    let dir = scratch("driver-check");
    let refusing = Faults {
        error_on_line: Some((30, 33)),
        ..Faults::default()
    };
    for mut rig in [
        Rig::twin(refusing.clone()),
        Rig::serial(refusing, &dir, 1024),
    ] {
        let name = rig.name();
        let mut opts = options(&dir);
        opts.check_first = true;
        let _ = std::fs::remove_file(&opts.journal);
        let err =
            run_job(rig.machine(), &j, &opts, &mut |_| {}).expect_err("refused in check mode");
        let RunError::CheckFailed {
            source_line,
            text,
            message,
            ..
        } = &err
        else {
            panic!("{name}: {err}")
        };
        // The 30th line the controller received in check mode is the job's 30th.
        assert_eq!(
            (text, *source_line),
            (&j.lines[29], j.source_line[29]),
            "{name}"
        );
        assert!(message.contains("error:33"), "{name}: {message}");
        assert!(err.to_string().contains("nothing moved"), "{err}");
        assert!(
            rig.plunges().is_empty(),
            "{name}: check mode moved the knife"
        );
        assert!(!opts.journal.exists(), "{name}: no job was started");
        // The controller left check mode: the same job, checked again, passes and cuts
        // every cut once.
        let report = run_job(rig.machine(), &j, &opts, &mut |_| {}).expect("checked run");
        assert_eq!(report.cuts_done, 20, "{name}");
        assert_eq!(
            cut_indices(&j, &rig.plunges()),
            (0..20).collect::<Vec<_>>(),
            "{name}"
        );
    }
}

#[test]
fn a_port_another_sender_holds_is_named_and_one_just_closed_is_waited_for() {
    let dir = scratch("port-held");
    let link = dir.join("tty");
    let _server = TwinServer::start(
        ServeConfig {
            link: link.clone(),
            baud: 0,
            speed: f64::INFINITY,
            replug_after_s: 0.2,
        },
        controller(Faults::default(), 1024),
    )
    .expect("serve");
    let mut first = serial(&link);
    first.connect().expect("the first sender connects");
    // A second sender on the same port is told who is in the way and what to do.
    let t0 = std::time::Instant::now();
    let err = serial(&link).connect().expect_err("the port is held");
    let text = err.to_string();
    assert!(
        text.contains(&*link.to_string_lossy()) && text.contains("another program holds it open"),
        "{text}"
    );
    assert!(t0.elapsed() >= Duration::from_secs(2), "{:?}", t0.elapsed());
    // One that opens while the first is closing waits for it and connects.
    let closing = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(400));
        drop(first);
    });
    let mut second = serial(&link);
    let info = second
        .connect()
        .expect("connects once the first has closed");
    assert_eq!(info.axes.as_deref(), Some("XYZA"));
    closing.join().expect("closing thread");
}

#[test]
fn a_held_jog_moves_until_let_go_and_stops_where_it_stands_with_the_knife_up() {
    // The continuous jog of a held button: sent to the end of the travel, stopped by a jog
    // cancel (0x85) when let go; on the in-process twin (its clock advanced by the polls)
    // and on the twin behind a pty in real time.
    let dir = scratch("driver-jog-held");
    let rigs = [
        Rig::twin_on(controller(Faults::default(), 1024)),
        Rig::serial_paced(controller(Faults::default(), 1024), &dir, 1.0),
    ];
    for mut rig in rigs {
        let name = rig.name();
        let machine = MachineSettings::default();
        let m = rig.machine();
        let info = m.connect().expect("connect");
        m.home().expect("home");
        let before = m.status().expect("status").work();
        // Let go after five polls (half a second of jogging at 2000 mm/min: 16.7 mm).
        let polls = std::cell::Cell::new(0usize);
        let mut seen = Vec::new();
        let stop = || {
            polls.set(polls.get() + 1);
            polls.get() > 5
        };
        let st = driver::runner::jog_until(m, &info, &machine, 0, true, 2000.0, &stop, &mut |s| {
            seen.push((s.state, s.work()[0]))
        })
        .expect("held jog");
        let x = st.work()[0] - before[0];
        assert_eq!(st.state, driver::grbl::State::Idle, "{name}");
        assert!(x > 5.0 && x < 40.0, "{name}: moved {x} mm");
        assert!(
            seen.iter().any(|s| s.0 == driver::grbl::State::Jog),
            "{name}: {seen:?}"
        );
        assert!(
            seen.windows(2).all(|w| w[1].1 >= w[0].1 - 1e-9),
            "{name}: {seen:?}"
        );
        let w = st.work();
        assert!((w[1] - before[1]).abs() < 1e-9 && (w[2] - before[2]).abs() < 1e-9);
        // It stands there: nothing queued ran on after the cancel.
        m.dwell(0.3);
        let later = m.status().expect("status").work();
        assert!(
            (later[0] - w[0]).abs() < 1e-9,
            "{name}: {later:?} after {w:?}"
        );
        // The same rules as a step: not toward the table's corner from it, not sideways
        // with the knife down, and Z down no lower than safe Z.
        let refused =
            |m: &mut dyn Machine, axis: usize, positive: bool| match driver::runner::jog_until(
                m,
                &info,
                &machine,
                axis,
                positive,
                2000.0,
                &|| true,
                &mut |_| {},
            ) {
                Err(RunError::JogRefused { why }) => why,
                other => panic!("{name}: {other:?}"),
            };
        m.command("G0 X0").expect("back to X0");
        let why = refused(m, 0, false);
        assert!(why.contains("end of its travel"), "{name}: {why}");
        let st =
            driver::runner::jog_until(m, &info, &machine, 2, false, 2000.0, &|| false, &mut |_| {})
                .expect("Z down to safe Z");
        assert!(
            (st.work()[2] - machine.safe_z_mm).abs() < 1e-6,
            "{name}: {:?}",
            st.work()
        );
        m.command("G0 Z-5").expect("knife down");
        let why = refused(m, 1, true);
        assert!(why.contains("the knife is down"), "{name}: {why}");
    }
}

/// Stock GRBL 1.1 as an Arduino runs it: no `[AXS:` in reply to `$I`, its status
/// reports carrying the positions of the axes it drives (`axes`).
fn controller_grbl_unlisted(axes: &str) -> Controller {
    let mut cfg = ControllerConfig::new(
        &MachineSettings::default(),
        scenes::machine::Knife::default(),
    );
    cfg.flavour = driver::grbl::Flavour::Grbl;
    cfg.planner_blocks = 15;
    cfg.rx_buffer_bytes = 128;
    cfg.status_mask = 3;
    cfg.axes = axes.into();
    cfg.lists_axes = false;
    Controller::new(cfg, Faults::default())
}

#[test]
fn a_controller_that_does_not_list_its_axes_is_read_from_its_status_reports() {
    let dir = scratch("driver-unlisted-axes");
    let j = job(5);
    assert!(
        j.end.iter().any(|e| e[3].abs() > 1e-9),
        "the job turns the knife"
    );
    // Three axes: the job that turns the knife is refused before its first line.
    for mut rig in both_rigs(&dir, || controller_grbl_unlisted("XYZ")) {
        let name = rig.name();
        let info = rig.machine().connect().expect("connect");
        assert_eq!(info.axes, None, "{name}: GRBL 1.1 does not list them");
        let st = rig.machine().status().expect("status");
        assert_eq!(st.axes_reported, 3, "{name}");
        let e = run_job(rig.machine(), &j, &options(&dir), &mut |_| {}).expect_err("refused");
        assert!(
            matches!(&e, RunError::MissingAxis { axes, axis: 'A', .. } if axes == "XYZ"),
            "{name}: {e}"
        );
        let text = e.to_string();
        assert!(
            text.contains("3 positions") && text.contains("nothing was sent"),
            "{name}: {text}"
        );
        assert!(rig.plunges().is_empty(), "{name}: nothing moved");
    }
    // Four axes, unlisted: read from the reports, the job runs.
    for mut rig in both_rigs(&dir, || controller_grbl_unlisted("XYZA")) {
        let name = rig.name();
        rig.machine().connect().expect("connect");
        assert_eq!(rig.machine().status().expect("status").axes_reported, 4);
        let mut opts = options(&dir);
        opts.home_first = true;
        let r = run_job(rig.machine(), &j, &opts, &mut |_| {}).expect("run");
        assert_eq!(r.cuts_done, 5, "{name}");
    }
}

/// A job's reports set against the twin's run of its program (`workflows::live`), as the
/// console and `run --save` do: (executing line, deviation mm) a report.
fn live_deviations(rig: &mut Rig, cuts: usize, hold: bool, dir: &Path) -> Vec<(Option<u32>, f64)> {
    let m = MachineSettings::default();
    let text = program(cuts);
    let twin = twin::run(&text, &MotionSettings::for_machine(&m), &m).expect("twin run");
    let mut live = workflows::live::LiveView::new(twin, &m);
    let mut seen = Vec::new();
    let held = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let opts = RunOptions {
        hold: Some(held.clone()),
        ..options(dir)
    };
    // The operator's hold: 0.6 s in, for 0.8 s.
    let holder = hold.then(|| {
        let held = held.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(600));
            held.store(true, std::sync::atomic::Ordering::SeqCst);
            std::thread::sleep(Duration::from_millis(800));
            held.store(false, std::sync::atomic::Ordering::SeqCst);
        })
    });
    let report = run_job(rig.machine(), &job(cuts), &opts, &mut |p| {
        if let Some(s) = &p.status {
            seen.push((s.line, live.observe(s.time_s, s.work()).deviation_mm));
        }
    })
    .expect("run");
    if let Some(h) = holder {
        h.join().expect("holder");
    }
    assert_eq!(report.cuts_done, cuts);
    seen
}

#[test]
fn the_live_comparison_warns_of_a_positioning_fault_and_never_of_a_clean_job_or_a_hold() {
    // The console warns at 0.5 mm off the twin's path. A clean job must stay well under it
    // (0.15 mm: a head just past a plunge is matched to the plunge, 0.1 mm), in process
    // held mid-way or not, and through a pty as `twin-serve --speed 8` serves it (it read
    // 36 to 419 mm there: the twin's run was matched only within a report's interval of
    // wall time). Not tested: a hold through the pty at 8x, which still reads tens of mm
    // now and then (about one run in eight while this was written; issue 37). A head set
    // 2 mm off mid-job (each axis) must warn at the first report after the first move that
    // landed off, and say about how far.
    const WARN_MM: f64 = 0.5;
    let cuts = 24;
    let dir = scratch("driver-live");
    let twin = |faults: Faults| {
        let mut t = TwinMachine::new(controller(faults, 1024));
        t.speed = 8.0;
        Rig::Twin(t)
    };
    for (served, hold) in [(false, false), (false, true), (true, false)] {
        // One rig at a time: each served twin links the same path.
        let mut rig = match served {
            true => Rig::serial_paced(controller(Faults::default(), 1024), &dir, 8.0),
            false => twin(Faults::default()),
        };
        let name = rig.name();
        let seen = live_deviations(&mut rig, cuts, hold, &dir);
        let worst = seen.iter().map(|s| s.1).fold(0.0, f64::max);
        assert!(seen.len() > 20, "{name}: {} reports", seen.len());
        eprintln!("{name}, hold {hold}: worst {worst:.4} mm off the twin");
        assert!(
            worst < 0.15,
            "{name} (hold {hold}): {worst} mm off a clean job: {:?}",
            seen.iter().filter(|s| s.1 > 0.01).collect::<Vec<_>>()
        );
    }
    let mut rig = twin(Faults {
        shift_after_lines: Some((40, [2.0, 2.0])),
        ..Faults::default()
    });
    let seen = live_deviations(&mut rig, cuts, false, &dir);
    let Rig::Twin(t) = &rig else { unreachable!() };
    let n = t
        .controller()
        .shifted_from_line()
        .expect("the fault set a move off");
    // No warning before the move that landed off began, one at the first report after it.
    let before = seen.iter().take_while(|s| s.0.is_some_and(|l| l < n));
    assert!(
        before.clone().count() > 3 && before.clone().all(|s| s.1 < WARN_MM),
        "warned before the fault: {seen:?}"
    );
    let after = seen
        .iter()
        .find(|s| s.0.is_some_and(|l| l > n))
        .unwrap_or_else(|| panic!("no report after line {n}"));
    assert!(
        after.1 > WARN_MM,
        "{} mm at the first report after line {n}",
        after.1
    );
    let worst = seen.iter().map(|s| s.1).fold(0.0, f64::max);
    eprintln!(
        "shifted 2 mm, 2 mm: {} mm at the first report after it, worst {worst:.3} mm",
        after.1
    );
    assert!(
        (2.0..3.0).contains(&worst),
        "worst {worst} mm for a 2 mm, 2 mm shift"
    );
}
