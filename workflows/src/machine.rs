//! The machine workflows: `run` (a program on the twin or on a GRBL/grblHAL controller,
//! with the journal, the safe stop and resume), `twin-serve` (the twin behind a
//! pseudo-terminal) and the recorded twin run `simulate` makes.

use crate::error::{load_block, read_text, refuse};
use crate::input::Input;
use crate::link::Link;
use crate::progress::{Progress, Step, WarnOnce};
use crate::settings::SettingsSource;
pub use crate::target::{twin_controller, Target};
use crate::Result;
/// The faults the twin's controller can be given (the requests name them).
pub use driver::emulator::Faults;
use driver::emulator::{Controller, ControllerConfig};
use driver::job::Job;
use driver::journal::Journal;
use driver::machine::Machine;
use driver::record::{Recorder, Sink};
use driver::runner::{self, RunOptions};

use driver::twin::TwinMachine;
use scenes::machine::{Knife, MachineSettings};
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// Where results stream (Rerun).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordRequest {
    /// Stream to a Rerun viewer (spawns `rerun` from PATH, or uses the one running).
    pub rerun: bool,
    /// Stream to the Rerun viewer at this gRPC URL instead.
    pub rerun_url: Option<String>,
    /// Save a Rerun recording (.rrd).
    pub save: Option<PathBuf>,
}

impl RecordRequest {
    /// The recorder asked for, if any.
    pub fn recorder(&self, m: &MachineSettings) -> Result<Option<Recorder>> {
        let sink = if let Some(p) = &self.save {
            Sink::File(p)
        } else if let Some(u) = &self.rerun_url {
            Sink::Connect(u)
        } else if self.rerun {
            Sink::Spawn
        } else {
            return Ok(None);
        };
        Ok(Some(Recorder::new(sink, m)?))
    }
}

/// A job to run or resume.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunRequest {
    pub target: Target,
    /// The program; with `resume`, the journal's when not given.
    pub gcode: Option<PathBuf>,
    /// Finish the stopped job of this journal.
    pub resume: Option<PathBuf>,
    /// Where the journal goes (default: beside the program, PROGRAM.journal.json).
    pub journal: Option<PathBuf>,
    /// The settings: the machine section (knife offset, block origin, Z) and the knife.
    pub settings: SettingsSource,
    /// Home before starting (and, resuming, where the position was lost); without it a
    /// locked controller is refused (`RunError::MustHome`).
    pub home: bool,
    /// Run the program through the controller's check mode (`$C`) before cutting.
    pub check: bool,
    /// The block being cut (the twin's plunges sever its walls; drawn in Rerun).
    pub block: Option<Input<Block>>,
    /// The plan the program came from (drawn in Rerun; its knife is the twin's).
    pub plan: Option<Input<planner::plan::Plan>>,
    /// Seconds without a status reply before the watchdog stops the job.
    pub watchdog_s: f64,
    pub record: RecordRequest,
}

impl Default for RunRequest {
    fn default() -> Self {
        RunRequest {
            target: Target::Twin {
                speed: 1.0,
                faults: Faults::default(),
            },
            gcode: None,
            resume: None,
            journal: None,
            settings: SettingsSource::default(),
            home: false,
            check: false,
            block: None,
            plan: None,
            watchdog_s: 2.0,
            record: RecordRequest::default(),
        }
    }
}

/// How a job ended.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    #[serde(flatten)]
    pub report: runner::RunReport,
    /// The plunges the twin made in this run (a resume on the held twin: after the stop).
    pub plunges_on_twin: Option<usize>,
    /// The walls severed in the twin's block so far (every run on it).
    pub severed_walls: Option<usize>,
    /// The twin's machine time this run took.
    pub machine_time_s: Option<f64>,
    pub recording: Option<PathBuf>,
    /// With a recording: the largest distance of the reported head from where the twin
    /// had it at that moment of the job, mm, and the plunges seen in the reports.
    pub worst_deviation_mm: Option<f64>,
    pub reported_plunges: Option<usize>,
    /// Recording errors (the job went on without the recording).
    pub recording_errors: usize,
    /// The twin's plunges as it made them (knife point, angle, walls severed).
    #[serde(skip)]
    pub twin_plunges: Vec<driver::emulator::ExecutedPlunge>,
}

/// Runs `work` with a stop flag that follows `progress.cancelled()` (polled every 50 ms).
pub(crate) fn with_stop_flag<T>(
    progress: &dyn Progress,
    work: impl FnOnce(Arc<AtomicBool>) -> T,
) -> T {
    with_flags(progress, |stop, _| work(stop))
}

/// Runs `work` with a stop flag that follows `progress.cancelled()` and a hold flag that
/// follows `progress.held()` (both polled every 50 ms).
pub(crate) fn with_flags<T>(
    progress: &dyn Progress,
    work: impl FnOnce(Arc<AtomicBool>, Arc<AtomicBool>) -> T,
) -> T {
    let flag = Arc::new(AtomicBool::new(false));
    let hold = Arc::new(AtomicBool::new(false));
    let finished = AtomicBool::new(false);
    std::thread::scope(|s| {
        s.spawn(|| {
            while !finished.load(Ordering::Relaxed) {
                if progress.cancelled() {
                    flag.store(true, Ordering::Relaxed);
                    return;
                }
                hold.store(progress.held(), Ordering::Relaxed);
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        });
        let r = work(flag.clone(), hold.clone());
        finished.store(true, Ordering::Relaxed);
        r
    })
}

fn optional_block(p: &Option<PathBuf>) -> Result<Option<Block>> {
    p.as_deref().map(load_block).transpose()
}

/// The knife a job cuts with: the plan's when there is one, else the settings'.
fn knife_for(settings: &planner::Settings, plan: Option<&planner::plan::Plan>) -> Knife {
    plan.map_or(settings.knife(), |p| p.settings.cut.knife())
}

/// Runs (or resumes) a job on the twin or a controller, on a link of its own.
pub fn run(r: &RunRequest, progress: &dyn Progress) -> Result<RunSummary> {
    run_on(&mut Link::default(), r, progress)
}

/// Runs (or resumes) a job over `link`: on the machine it holds when that is the one `r`
/// names (as it stands: not re-opened, not reset), else on one it opens and keeps.
pub fn run_on(link: &mut Link, r: &RunRequest, progress: &dyn Progress) -> Result<RunSummary> {
    let result = run_held(link, r, progress);
    if result.is_err() {
        crate::link::settle(link);
    }
    result
}

fn run_held(link: &mut Link, r: &RunRequest, progress: &dyn Progress) -> Result<RunSummary> {
    let settings = r.settings.load()?;
    let m = settings.machine.clone();
    let journal_in = r.resume.as_deref().map(Journal::load).transpose()?;
    let gcode = match (&r.gcode, &journal_in) {
        (Some(g), _) => g.clone(),
        (None, Some(j)) => PathBuf::from(&j.program),
        (None, None) => refuse!("give --gcode (or --resume JOURNAL)"),
    };
    let text = read_text(&gcode, "cannot read the program")?;
    let motion = twin::MotionSettings::for_machine(&m);
    let job = Job::parse(&gcode.to_string_lossy(), &text, &motion, [0.0; 4])?;
    let journal_path = r
        .journal
        .clone()
        .or_else(|| r.resume.clone())
        .unwrap_or_else(|| {
            let mut p = gcode.clone().into_os_string();
            p.push(".journal.json");
            PathBuf::from(p)
        });
    let block = r.block.as_ref().map(Input::block).transpose()?;
    let plan = r.plan.as_ref().map(Input::plan).transpose()?;
    let rec = r.record.recorder(&m)?;
    let warn = WarnOnce::new(progress, "the recording");
    if let Some(rec) = &rec {
        if let Some(b) = &block {
            warn.check(rec.block(b));
        }
        if let Some(p) = &plan {
            warn.check(rec.plan(&plan_marks(p)));
        }
    }
    let held = link.machine_for(
        &r.target,
        &m,
        knife_for(&settings, plan.as_deref()),
        block.as_deref().cloned(),
        r.watchdog_s,
    );
    // A held twin has plunged before (a stopped job): this run's plunges come after those.
    let (plunged_before, clock_before) = held.opened.twin().map_or((0, 0.0), |t| {
        (t.controller().plunges().len(), t.controller().time_s())
    });
    // A link that has connected stays as it is; a new one connects in the runner.
    let mut lent;
    let machine: &mut dyn Machine = if held.is_connected() {
        lent = held.connected()?;
        &mut lent
    } else {
        held.opened.machine()
    };
    // The live view against the twin's run of the same program (a fresh job only: a
    // resume starts part way through it).
    let mut live = match (&r.resume, &rec) {
        (None, Some(_)) => twin::run(&text, &motion, &m)
            .ok()
            .map(|run| crate::live::LiveView::new(run, &m)),
        _ => None,
    };
    let step = Step::new(progress, "cutting", Some(job.cuts.len() as u64));
    let result = with_flags(progress, |stop, hold| {
        let opts = RunOptions {
            journal: journal_path,
            machine: m.clone(),
            home_first: r.home,
            stop: Some(stop),
            check_first: r.check,
            hold: Some(hold),
        };
        let mut on_progress = |p: &runner::Progress| {
            step.set(p.cuts_done as u64);
            if let Some(s) = &p.status {
                progress.machine_status(&crate::progress::MachineReading::of(s));
            }
            if let (Some(rec), Some(s)) = (&rec, &p.status) {
                warn.check(rec.head(s.time_s, s.work(), s.feed));
                warn.check(rec.cuts_done(s.time_s, p.cuts_done));
                if let Some(live) = &mut live {
                    let o = live.observe(s.time_s, s.work());
                    warn.check(rec.twin_head(s.time_s, o.expected, o.deviation_mm));
                    if o.plunge.is_some() {
                        warn.check(rec.reported_plunges(s.time_s, &live.plunges));
                    }
                }
            }
        };
        match &r.resume {
            Some(j) => runner::resume_job(machine, &job, j, &opts, &mut on_progress),
            None => runner::run_job(machine, &job, &opts, &mut on_progress),
        }
    });
    drop(step);
    // Where the job left the machine (the safe stop raised the knife, a hold ended): a
    // live readout must not keep the last report from inside the job.
    if let Ok(s) = machine.status() {
        progress.machine_status(&crate::progress::MachineReading::of(&s));
    }
    let twin_state = held.opened.twin().map(|t| {
        let c = t.controller();
        (
            c.plunges()
                .get(plunged_before..)
                .unwrap_or_default()
                .to_vec(),
            c.severed_walls().len(),
            c.time_s() - clock_before,
        )
    });
    if let (Some(rec), Some((plunges, _, t))) = (&rec, &twin_state) {
        let pts: Vec<_> = plunges.iter().map(|p| p.knife_in_block).collect();
        warn.check(rec.plunges(*t, &pts));
    }
    if let Some(rec) = &rec {
        if let Err(e) = &result {
            warn.check(rec.text(0.0, "ERROR", &e.to_string()));
        }
        rec.flush();
    }
    let report = result?;
    Ok(RunSummary {
        worst_deviation_mm: live.as_ref().map(|l| l.worst_deviation_mm),
        reported_plunges: live.as_ref().map(|l| l.plunges.len()),
        plunges_on_twin: twin_state.as_ref().map(|t| t.0.len()),
        severed_walls: twin_state.as_ref().map(|t| t.1),
        machine_time_s: twin_state.as_ref().map(|t| t.2),
        recording: r.record.save.clone(),
        recording_errors: warn.count(),
        twin_plunges: twin_state.map(|t| t.0).unwrap_or_default(),
        report,
    })
}

impl std::fmt::Display for RunSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.report;
        writeln!(
            f,
            "{}: {} of {} cuts done{} in {:.1} s{}\n  journal {}",
            r.machine,
            r.cuts_done,
            r.cuts_total,
            r.resumed_after
                .map(|k| format!(" (resumed after cut {k})"))
                .unwrap_or_default(),
            r.wall_s,
            if r.homed { ", homed first" } else { "" },
            r.journal.display()
        )?;
        if let Some(c) = &r.settings_check {
            writeln!(f, "  warning: {c}")?;
        }
        if let Some(from) = r.executed_from {
            writeln!(f, "  cuts counted from {from}")?;
        }
        if let Some(n) = r.checked_lines {
            writeln!(
                f,
                "  checked first: the controller's check mode ($C) took all {n} lines"
            )?;
        }
        if r.cycle_restarts > 0 {
            writeln!(
                f,
                "  note: the controller stood idle with motion queued {} time(s); a cycle start (~) set it going",
                r.cycle_restarts
            )?;
        }
        if let (Some(p), Some(tm)) = (self.plunges_on_twin, self.machine_time_s) {
            write!(f, "  twin: {p} plunges in {tm:.1} s of machine time")?;
            if let Some(s) = self.severed_walls {
                write!(f, ", {s} walls severed")?;
            }
            writeln!(f)?;
        }
        if let (Some(d), Some(n)) = (self.worst_deviation_mm, self.reported_plunges) {
            writeln!(
                f,
                "  reported head within {d:.3} mm of the twin's at every report; {n} plunges seen in the reports"
            )?;
        }
        if let Some(p) = &self.recording {
            writeln!(
                f,
                "  recording {} (view: rerun {})",
                p.display(),
                p.display()
            )?;
        }
        Ok(())
    }
}

/// The twin served on a pseudo-terminal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwinServeRequest {
    /// The path senders open (a symbolic link to the pty device).
    pub link: PathBuf,
    /// Emulated baud rate (0: no limit).
    pub baud: u32,
    /// Machine seconds per wall second (1 = real time; 0 = motion takes no time).
    pub speed: f64,
    pub settings: SettingsSource,
    /// The block being cut: plunges sever its walls.
    pub block: Option<PathBuf>,
    /// Receive buffer, bytes (reported in `[OPT:]`).
    pub rx_buffer: usize,
    /// Start unlocked (no homing needed).
    pub no_homing_lock: bool,
    /// As stock GRBL 1.1 on an Arduino: three axes (X Y Z), not listed in `$I`, 15
    /// planner blocks (the receive buffer stays `rx_buffer`).
    pub grbl11: bool,
    /// Stop serving after this many seconds (default: until stopped).
    pub serve_for_s: Option<f64>,
    pub faults: Faults,
}

impl Default for TwinServeRequest {
    fn default() -> Self {
        TwinServeRequest {
            link: PathBuf::from("/tmp/honeycut-tty"),
            baud: 115_200,
            speed: 1.0,
            settings: SettingsSource::default(),
            block: None,
            rx_buffer: 1024,
            no_homing_lock: false,
            grbl11: false,
            serve_for_s: None,
            faults: Faults::default(),
        }
    }
}

/// What the served twin saw.
#[derive(Clone, Debug, Serialize)]
pub struct TwinServeReport {
    pub lines: usize,
    pub bytes_in: usize,
    pub bytes_out: usize,
    pub overflows: usize,
    pub plunges: usize,
    pub severed_walls: usize,
    pub drops: usize,
    pub machine_time_s: f64,
}

/// Serves the twin until `progress` says stop or `serve_for_s` has passed.
pub fn twin_serve(r: &TwinServeRequest, progress: &dyn Progress) -> Result<TwinServeReport> {
    let settings = r.settings.load()?;
    let mut cfg = ControllerConfig::new(&settings.machine, settings.knife());
    cfg.block = optional_block(&r.block)?;
    cfg.rx_buffer_bytes = r.rx_buffer.max(16);
    cfg.homing_required = !r.no_homing_lock;
    if r.grbl11 {
        cfg.flavour = driver::grbl::Flavour::Grbl;
        cfg.axes = "XYZ".into();
        cfg.lists_axes = false;
        cfg.planner_blocks = 15;
    }
    let ctl = Controller::new(cfg, r.faults.clone());
    let state = Arc::new(Mutex::new(driver::pty::ServeState::default()));
    let serve = driver::pty::ServeConfig {
        link: r.link.clone(),
        baud: r.baud,
        speed: if r.speed > 0.0 {
            r.speed
        } else {
            f64::INFINITY
        },
        replug_after_s: 1.0,
    };
    let until = r
        .serve_for_s
        .map(|s| std::time::Instant::now() + std::time::Duration::from_secs_f64(s.max(0.0)));
    let timed = TimedStop { progress, until };
    with_stop_flag(&timed, |stop| {
        driver::pty::TwinServer::run_until(serve, ctl, stop, state.clone())
    })?;
    let s = state.lock().map(|s| s.clone()).unwrap_or_default();
    Ok(TwinServeReport {
        lines: s.lines,
        bytes_in: s.bytes_in,
        bytes_out: s.bytes_out,
        overflows: s.overflows,
        plunges: s.plunges.len(),
        severed_walls: s.severed_walls.len(),
        drops: s.drops,
        machine_time_s: s.machine_time_s,
    })
}

/// Cancelled when the caller says so or a deadline passes.
struct TimedStop<'p> {
    progress: &'p dyn Progress,
    until: Option<std::time::Instant>,
}

impl Progress for TimedStop<'_> {
    fn cancelled(&self) -> bool {
        self.progress.cancelled() || self.until.is_some_and(|t| std::time::Instant::now() >= t)
    }
}

impl std::fmt::Display for TwinServeReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "twin-serve: {} lines ({} bytes in, {} out), {} plunges, {} walls severed, {:.1} s of machine time{}",
            self.lines,
            self.bytes_in,
            self.bytes_out,
            self.plunges,
            self.severed_walls,
            self.machine_time_s,
            if self.overflows > 0 {
                format!(", {} receive-buffer OVERFLOWS", self.overflows)
            } else {
                String::new()
            }
        )
    }
}

/// What a recorded twin run of `simulate` records.
pub struct Recording<'a> {
    pub gcode: &'a Path,
    pub text: &'a str,
    pub machine: &'a MachineSettings,
    pub knife: Knife,
    pub block: Option<Block>,
    pub plan: Option<&'a planner::plan::Plan>,
    /// Damage scores (`score`'s CSV).
    pub scores: Option<&'a Path>,
    /// The twin run's journal.
    pub journal: &'a Path,
}

/// The program through the job runner on the twin, as fast as possible, recorded on the
/// machine-time timeline. Returns (cuts done, the walls of the block severed), or `None`
/// when no recording was asked for.
pub fn record_twin_run(
    r: Recording<'_>,
    record: &RecordRequest,
    progress: &dyn Progress,
) -> Result<Option<(usize, BTreeSet<usize>)>> {
    let Some(rec) = record.recorder(r.machine)? else {
        return Ok(None);
    };
    let warn = WarnOnce::new(progress, "the recording");
    if let Some(p) = r.scores {
        for (cut, damage) in crate::score::read_damage(p)? {
            warn.check(rec.damage(cut, damage));
        }
    }
    if let Some(b) = &r.block {
        warn.check(rec.block(b));
    }
    if let Some(p) = r.plan {
        warn.check(rec.plan(&plan_marks(p)));
    }
    let motion = twin::MotionSettings::for_machine(r.machine);
    let job = Job::parse(&r.gcode.to_string_lossy(), r.text, &motion, [0.0; 4])?;
    let mut twin = TwinMachine::new(twin_controller(
        r.machine,
        r.knife,
        r.block,
        Faults::default(),
    ));
    let report = with_stop_flag(progress, |stop| {
        let opts = RunOptions {
            journal: r.journal.to_path_buf(),
            machine: r.machine.clone(),
            home_first: true,
            stop: Some(stop),
            check_first: false,
            hold: None,
        };
        let mut on_progress = |p: &runner::Progress| {
            if let Some(s) = &p.status {
                warn.check(rec.head(s.time_s, s.work(), s.feed));
                warn.check(rec.cuts_done(s.time_s, p.cuts_done));
            }
        };
        runner::run_job(&mut twin, &job, &opts, &mut on_progress)
    })?;
    let c = twin.controller();
    let pts: Vec<_> = c.plunges().iter().map(|p| p.knife_in_block).collect();
    warn.check(rec.plunges(c.time_s(), &pts));
    warn.check(rec.text(
        c.time_s(),
        "INFO",
        &format!("{} cuts done", report.cuts_done),
    ));
    rec.flush();
    Ok(Some((report.cuts_done, c.severed_walls().clone())))
}

/// A plan as the recording draws it (scene-level geometry: the recorder knows no plans).
pub(crate) fn plan_marks(plan: &planner::plan::Plan) -> driver::record::PlanMarks {
    use driver::record::{CutMark, PlanMarks};
    use scenes::geom::Vec2;
    PlanMarks {
        contours_mm: plan.contours_mm.iter().map(|c| c.points.clone()).collect(),
        cuts: plan
            .cuts
            .iter()
            .map(|c| CutMark {
                at_mm: Vec2::new(c.x_mm, c.y_mm),
                knife_deg: c.knife_deg,
                wall: c.wall,
            })
            .collect(),
        knife: plan.settings.cut.knife(),
        problems: plan
            .problems
            .iter()
            .map(|p| (Vec2::new(p.x_mm, p.y_mm), p.message.clone()))
            .collect(),
    }
}
