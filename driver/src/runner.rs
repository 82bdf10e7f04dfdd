//! Runs a job on any [`Machine`]: travel check against the controller's settings, homing
//! when it is locked, streaming with a journal, and on any fault the safe stop — feed
//! hold, reset, knife up if the controller still answers — with the journal naming the
//! last cut done. [`resume_job`] finishes a stopped job: knife to safe Z first, position
//! re-checked (or the machine re-homed), no cut done twice, none skipped.

use crate::grbl::{self, State};
use crate::job::{Job, JobError};
use crate::journal::{ExecutedFrom, JobState, Journal, JournalError, FORMAT};
use crate::machine::{ControllerInfo, Flow, Machine, MachineError, MachineStatus, StreamEvent};
use scenes::machine::MachineSettings;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Progress for displays and recordings.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    pub cuts_done: usize,
    pub cuts_total: usize,
    pub lines_acked: usize,
    pub lines_total: usize,
    pub status: Option<MachineStatus>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunReport {
    pub machine: String,
    pub cuts_total: usize,
    /// Cuts done in all (this run and before it).
    pub cuts_done: usize,
    pub cuts_this_run: usize,
    pub lines_sent: usize,
    pub homed: bool,
    pub resumed_after: Option<usize>,
    pub wall_s: f64,
    pub journal: PathBuf,
    /// When the controller's motion settings are not those the program was planned and
    /// simulated with: which, and what the twin makes of the program under each.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settings_check: Option<SettingsCheck>,
    /// Lines the controller's check mode read and took before the job (`check_first`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checked_lines: Option<usize>,
    /// How the lines carried out were counted (from `$10`; None when it was not listed).
    pub executed_from: Option<ExecutedFrom>,
    /// Times the controller stood idle with motion queued and a cycle start set it
    /// going ([`StreamEvent::CycleRestarted`]).
    #[serde(skip_serializing_if = "is_zero")]
    pub cycle_restarts: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The controller's `$11`, `$110…$113`, `$120…$123`, `$130…$132` against the machine's.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SettingsCheck {
    /// `(setting, planned, the controller's)`; the controller's is None when it has none.
    pub differences: Vec<(u16, f64, Option<f64>)>,
    /// The twin's cycle time for the program with the planned settings, s.
    pub planned_cycle_s: f64,
    /// ... and with the controller's own, s (a controller left on factory settings runs
    /// a job many times slower than planned).
    pub controller_cycle_s: f64,
}

impl std::fmt::Display for SettingsCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let list: Vec<String> = self
            .differences
            .iter()
            .map(|(k, want, got)| match got {
                Some(g) => format!("${k}={g} (planned {want})"),
                None => format!("${k} missing (planned {want})"),
            })
            .collect();
        write!(
            f,
            "the controller's settings are not the machine's: {}; the twin estimates {:.1} s with the controller's against {:.1} s planned (write the machine's settings to the controller, or plan with its own)",
            list.join(", "),
            self.controller_cycle_s,
            self.planned_cycle_s
        )
    }
}

/// Compares the controller's motion settings with the machine's, and times the job under
/// both on the twin. None when they agree.
pub fn check_settings(
    info: &ControllerInfo,
    job: &Job,
    m: &MachineSettings,
) -> Option<SettingsCheck> {
    let planned = twin::MotionSettings::for_machine(m);
    let differences = grbl::settings_differences(&info.settings, &grbl::motion_settings(&planned));
    if differences.is_empty() {
        return None;
    }
    let mut theirs = planned.clone();
    let s = &info.settings;
    for (i, a) in theirs.axes.iter_mut().enumerate() {
        let i = i as u16;
        a.max_rate = s.get(110 + i).filter(|v| *v > 0.0).unwrap_or(a.max_rate);
        a.accel = s.get(120 + i).filter(|v| *v > 0.0).unwrap_or(a.accel);
    }
    theirs.junction_deviation_mm = s.get(11).unwrap_or(theirs.junction_deviation_mm);
    let program = job.lines.join("\n");
    let time = |motion: &twin::MotionSettings| {
        twin::run(&program, motion, m).map_or(f64::NAN, |r| r.cycle_time_s)
    };
    Some(SettingsCheck {
        differences,
        planned_cycle_s: time(&planned),
        controller_cycle_s: time(&theirs),
    })
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Job(#[from] JobError),
    #[error(transparent)]
    Journal(#[from] JournalError),
    #[error("{0}")]
    Machine(#[from] MachineError),
    #[error("{machine}: the controller drives axes {axes} only ({basis}), and this program turns the knife on {axis}: nothing was sent; use a controller built with a rotary {axis} axis (grblHAL with N_AXIS=4)")]
    MissingAxis {
        machine: String,
        axes: String,
        /// How the axes were known.
        basis: String,
        axis: char,
    },
    /// Homing would move the machine, and the operator did not ask for it.
    #[error("{machine}: {why}; nothing has moved. Home it first (Home in the console, --home on the command line), then {again} again")]
    MustHome {
        machine: String,
        /// Why only homing lets the job go on.
        why: String,
        /// "start", "resume" or "scan".
        again: &'static str,
    },
    #[error("{journal}: the job ran with the work offset {was} and the controller now has {now}: the rest of the part would be cut somewhere else; set the offset back (G10 L2 P1 X… Y… Z…) and resume, or start the job again", journal = journal.display(), was = fmt_offset(was), now = fmt_offset(now))]
    WorkOffsetChanged {
        journal: PathBuf,
        was: [f64; 4],
        now: [f64; 4],
    },
    #[error("{machine}: its status reports carry neither the planner buffer (Bf:) nor line numbers (Ln:) ($10={mask}), so what ran cannot be counted and a stop could not be resumed exactly: set {fix} and run again")]
    StatusReportsTooThin {
        machine: String,
        mask: u32,
        fix: String,
    },
    #[error("jog refused: {why}")]
    JogRefused { why: String },
    #[error("{machine} refused line {source_line} of {program} in check mode (nothing moved; the lines after it were not checked): `{text}`: {message}")]
    CheckFailed {
        machine: String,
        program: String,
        source_line: usize,
        text: String,
        message: String,
    },
    #[error("the job stopped after {cuts_done} of {cuts_total} cuts: {fault}; knife {knife}; journal {journal} (resume with `honeycut run --resume {journal}`)", knife = if *knife_up { "up" } else { "NOT confirmed up: check the machine" }, journal = journal.display())]
    Stopped {
        fault: MachineError,
        cuts_done: usize,
        cuts_total: usize,
        knife_up: bool,
        journal: PathBuf,
    },
}

fn fmt_offset(o: &[f64; 4]) -> String {
    format!("X{:.3} Y{:.3} Z{:.3} A{:.3}", o[0], o[1], o[2], o[3])
}

/// The travel a job must keep to, in work coordinates (the program's frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Travel {
    pub min: [f64; 4],
    pub max: [f64; 4],
    /// Where the limits come from, for messages.
    pub basis: String,
}

/// The travel in work coordinates. A controller that homes (`$22`) knows its machine
/// space (the firmware's rule: [`grbl::Settings::machine_envelope`]), and the work offset
/// `wco` (machine = work + offset) carries it into the program's frame. One that does not
/// home has no machine frame to speak of: then the axis lengths `$130…$132` from
/// honeycut's machine settings (X and Y from the table's corner, Z from its lowest point).
/// A rotary A is unlimited.
pub fn travel_limits(info: &ControllerInfo, m: &MachineSettings, wco: [f64; 4]) -> Travel {
    if let Some((min, max)) = info.settings.machine_envelope(info.flavour) {
        let list = |v: [f64; 4]| {
            v[..3]
                .iter()
                .map(|x| format!("{:.3}", x + 0.0))
                .collect::<Vec<_>>()
                .join(",")
        };
        return Travel {
            min: std::array::from_fn(|i| min[i] - wco[i]),
            max: std::array::from_fn(|i| max[i] - wco[i]),
            basis: format!(
                "the controller's machine space after homing {}..{} ($130…$132, $22, $23) less its work offset {}",
                list(min),
                list(max),
                list(wco)
            ),
        };
    }
    let min = [0.0, 0.0, m.z_min_mm, f64::NEG_INFINITY];
    let mut max = [f64::INFINITY; 4];
    for i in 0..3 {
        if let Some(t) = info.settings.max_travel(i) {
            max[i] = min[i] + t;
        }
    }
    Travel {
        min,
        max,
        basis: "the controller's $130…$132 from the table's corner and machine.z_min_mm (homing is off: its machine position means nothing)".into(),
    }
}

fn check_travel(
    job: &Job,
    info: &ControllerInfo,
    st: &MachineStatus,
    m: &MachineSettings,
) -> Result<(), JobError> {
    let t = travel_limits(info, m, st.wco);
    job.check_travel(t.min, t.max, &t.basis)
}

/// Jogs one axis (`0..4` = X Y Z A) by `distance` (mm or degrees) at `feed` per minute, as
/// `$J=` (a jog leaves the program's modal state alone), and waits until it stands. With
/// the knife up only: X, Y and A move only with Z at safe Z or above, and Z never goes
/// below it; the target must lie in the travel (work coordinates, [`travel_limits`]).
pub fn jog(
    m: &mut dyn Machine,
    info: &ControllerInfo,
    machine: &MachineSettings,
    axis: usize,
    distance: f64,
    feed: f64,
) -> Result<MachineStatus, RunError> {
    let st = m.status()?;
    let line = jog_line(info, machine, &st, axis, distance, feed)?;
    m.command(&line)?;
    Ok(m.status()?)
}

/// How far a continuous jog goes at most where the travel has no end (mm; A: degrees).
const JOG_REACH_UNBOUNDED: [f64; 4] = [1000.0, 1000.0, 1000.0, 360.0];

/// The continuous jog of a held button: one axis toward `positive` (or negative) with
/// the knife up, until `stop()` says so; then a jog cancel (0x85) and a wait until the
/// controller stands. The move is sent to the end of the travel on that axis (Z downward
/// only to safe Z; where the travel has no end, [`JOG_REACH_UNBOUNDED`]), so a cancel
/// that never arrives stops at the travel, not past it. The status is polled every
/// 0.1 s (the controller's safe rate) and each poll goes to `on_status`. Returns where it
/// stood at the end.
#[allow(clippy::too_many_arguments)]
pub fn jog_until(
    m: &mut dyn Machine,
    info: &ControllerInfo,
    machine: &MachineSettings,
    axis: usize,
    positive: bool,
    feed: f64,
    stop: &dyn Fn() -> bool,
    on_status: &mut dyn FnMut(&MachineStatus),
) -> Result<MachineStatus, RunError> {
    if axis > 3 {
        return Err(RunError::JogRefused {
            why: format!("no axis {axis} (X Y Z A are 0 to 3)"),
        });
    }
    let st = m.status()?;
    let work = st.work();
    let t = travel_limits(info, machine, st.wco);
    let i = axis;
    let end = if positive { t.max[i] } else { t.min[i] };
    let mut target = if end.is_finite() {
        end
    } else {
        work[i] + JOG_REACH_UNBOUNDED[i].copysign(if positive { 1.0 } else { -1.0 })
    };
    if axis == 2 && !positive {
        target = target.max(machine.safe_z_mm);
    }
    let distance = target - work[i];
    if distance.abs() < 1e-3 || (distance > 0.0) != positive {
        return Err(RunError::JogRefused {
            why: format!(
                "{} stands at the end of its travel that way ({:.3}; {})",
                ['X', 'Y', 'Z', 'A'][i],
                work[i],
                if axis == 2 && !positive {
                    "the knife goes no lower than safe Z on a jog".to_string()
                } else {
                    t.basis.clone()
                }
            ),
        });
    }
    let line = jog_line(info, machine, &st, axis, distance, feed)?;
    m.send(&line)?;
    let mut cancelled: Option<Instant> = None;
    loop {
        m.dwell(0.1);
        let st = m.status()?;
        on_status(&st);
        if !matches!(st.state, State::Jog | State::Run) {
            return Ok(st);
        }
        match cancelled {
            None if stop() => {
                m.jog_cancel()?;
                cancelled = Some(Instant::now());
            }
            Some(t) if t.elapsed() > Duration::from_secs(10) => {
                // Knife up all along; stop it the hard way and say so.
                m.reset()?;
                return Err(RunError::JogRefused {
                    why: "the controller kept jogging 10 s after the jog cancel (0x85): \
                          soft reset sent; check the position before going on"
                        .into(),
                });
            }
            _ => {}
        }
    }
}

/// The `$J=` line for a jog of `distance` on `axis` from where `st` stands, or why not.
fn jog_line(
    info: &ControllerInfo,
    machine: &MachineSettings,
    st: &MachineStatus,
    axis: usize,
    distance: f64,
    feed: f64,
) -> Result<String, RunError> {
    let refuse = |why: String| Err(RunError::JogRefused { why });
    let letter = match ['X', 'Y', 'Z', 'A'].get(axis) {
        Some(&l) => l,
        None => return refuse(format!("no axis {axis} (X Y Z A are 0 to 3)")),
    };
    if !distance.is_finite() || !feed.is_finite() || feed <= 0.0 {
        return refuse(format!(
            "{letter}{distance} at F{feed}: give a finite distance and a positive feed"
        ));
    }
    if st.state == State::Alarm {
        return refuse("the controller is in alarm: home it ($H) or unlock it ($X) first".into());
    }
    let work = st.work();
    let safe = machine.safe_z_mm;
    if axis != 2 && work[2] < safe - 0.01 {
        return refuse(format!(
            "the knife is down (Z {:.3} below safe Z {safe:.3}): jog Z up first",
            work[2]
        ));
    }
    let mut target = work;
    target[axis] += distance;
    if axis == 2 && target[2] < safe - 0.01 && distance < 0.0 {
        return refuse(format!(
            "Z {:.3} is below safe Z {safe:.3}: honeycut jogs with the knife up only",
            target[2]
        ));
    }
    let t = travel_limits(info, machine, st.wco);
    if target[axis] < t.min[axis] - 1e-6 || target[axis] > t.max[axis] + 1e-6 {
        return refuse(format!(
            "{letter} {:.3} is outside the travel {:.3}..{:.3} in work coordinates ({})",
            target[axis], t.min[axis], t.max[axis], t.basis
        ));
    }
    Ok(format!("$J=G91 G21 {letter}{distance:.3} F{feed:.0}"))
}

/// What the controller reports to count the lines carried out (`$10`), and the job as it
/// is sent: every line numbered, so that `Ln:` says which runs where the firmware reports
/// it (N words are plain G-code to any controller). Refuses a controller whose reports
/// carry neither `Bf:` nor `Ln:`.
fn counting(
    m: &dyn Machine,
    info: &ControllerInfo,
    job: &Job,
) -> Result<(Job, Option<ExecutedFrom>), RunError> {
    let mut sent = job.clone();
    sent.numbered = true;
    let Some(f) = info.status_fields() else {
        return Ok((sent, None));
    };
    let from = match (f.line_numbers, f.buffer) {
        (true, _) => ExecutedFrom::LineNumbers,
        (false, true) => ExecutedFrom::PlannerBuffer,
        (false, false) => {
            let wanted = match info.flavour {
                grbl::Flavour::GrblHal => 2 | 4,
                grbl::Flavour::Grbl => 2,
            };
            return Err(RunError::StatusReportsTooThin {
                machine: m.name(),
                mask: f.mask,
                fix: format!("$10={}", f.mask | wanted),
            });
        }
    };
    Ok((sent, Some(from)))
}

/// Refuses a program that turns the knife (A) on a controller that says it has no A.
fn check_axes(m: &mut dyn Machine, info: &ControllerInfo, job: &Job) -> Result<(), RunError> {
    let turns = job.end.iter().any(|e| e[3].abs() > 1e-9);
    if !turns {
        return Ok(());
    }
    // A controller that does not list its axes (GRBL 1.1 has no `[AXS:`) says them by the
    // positions its status reports carry.
    let (axes, basis) = match &info.axes {
        Some(axes) => (axes.clone(), "as it lists them".to_string()),
        None => {
            let n = m.status()?.axes_reported;
            (
                "XYZA".chars().take(n).collect(),
                format!("its status reports carry {n} positions; it does not list its axes"),
            )
        }
    };
    if axes.contains('A') {
        return Ok(());
    }
    Err(RunError::MissingAxis {
        machine: m.name(),
        axes,
        basis,
        axis: 'A',
    })
}

/// Options of a run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub journal: PathBuf,
    pub machine: MachineSettings,
    /// Home at the start of a job (a resume homes only where it must). Without it, a
    /// controller that must be homed (in alarm, locked again by check mode, or a resume
    /// that lost its position) refuses the job with [`RunError::MustHome`]: homing moves
    /// the machine, and only the operator asks for motion.
    pub home_first: bool,
    /// Set by the operator (Stop, Ctrl-C) to end the job with the safe stop: feed hold,
    /// reset, knife up, the journal kept for a resume.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Run the program through the controller's check mode (`$C`) first: its own parser
    /// reads every line without moving, and a line it refuses stops the job before it
    /// starts.
    pub check_first: bool,
    /// Set by the operator to hold the job (feed hold: the motion decelerates to a stop,
    /// nothing more is sent); cleared, it resumes where it was.
    pub hold: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// Runs `job` through the controller's check mode (`$C`): the controller parses every line
/// as it would when cutting, and nothing moves. Stops at the first line it refuses (grblHAL
/// refuses every line after an error until a reset, so later answers would say nothing),
/// then leaves check mode (GRBL resets itself on leaving it). Returns the lines checked.
pub fn check_program(m: &mut dyn Machine, job: &Job) -> Result<usize, RunError> {
    m.send("$C")?;
    let mut refused = None;
    let mut fault = None;
    let mut checked = 0;
    for (i, line) in job.lines.iter().enumerate() {
        match m.send(line) {
            Ok(()) => checked += 1,
            Err(MachineError::Refused { message, .. }) => {
                refused = Some((i, message));
                break;
            }
            Err(e) => {
                fault = Some(e);
                break;
            }
        }
    }
    // Out of check mode whatever was found; then wait for the reset that follows.
    let left = m.send("$C");
    if let Some(e) = fault {
        return Err(e.into());
    }
    left?;
    let t0 = Instant::now();
    while !matches!(m.status()?.state, State::Idle | State::Alarm) {
        if t0.elapsed() > Duration::from_secs(5) {
            return Err(MachineError::Watchdog {
                what: "the controller did not leave check mode",
                secs: 5.0,
            }
            .into());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    match refused {
        Some((i, message)) => Err(RunError::CheckFailed {
            machine: m.name(),
            program: job.source.clone(),
            source_line: job.source_line[i],
            text: job.lines[i].clone(),
            message,
        }),
        None => Ok(checked),
    }
}

/// Starts a job from its first line.
pub fn run_job(
    m: &mut dyn Machine,
    job: &Job,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunReport, RunError> {
    let t0 = Instant::now();
    let info = m.connect()?;
    check_axes(m, &info, job)?;
    let (sent, executed_from) = counting(m, &info, job)?;
    let mut homed = false;
    let st = m.status()?;
    check_travel(job, &info, &st, &opts.machine)?;
    let name = m.name();
    let must_home = |why: &str| RunError::MustHome {
        machine: name.clone(),
        why: why.into(),
        again: "start",
    };
    if st.state == State::Alarm && !opts.home_first {
        return Err(must_home("the controller is in alarm (locked until homed)"));
    }
    if opts.home_first {
        m.home()?;
        homed = true;
    }
    let mut checked_lines = None;
    if opts.check_first {
        checked_lines = Some(check_program(m, job)?);
        // Leaving check mode resets the controller: one that homes at power-on may be
        // locked again.
        if m.status()?.state == State::Alarm {
            if !opts.home_first {
                return Err(must_home(
                    "leaving check mode reset the controller, and it is locked until homed",
                ));
            }
            m.home()?;
            homed = true;
        }
    }
    let journal = Journal {
        format: FORMAT.into(),
        program: job.source.clone(),
        program_hash: job.program_hash.clone(),
        machine: m.name(),
        cuts_total: job.cuts.len(),
        cuts_done: 0,
        cuts_acknowledged: 0,
        state: JobState::Running,
        fault: None,
        knife_up: None,
        position_mm: None,
        work_offset_mm: None,
        cuts_done_beyond: Vec::new(),
        executed_from: None,
        needs_homing: false,
        starts: 1,
    };
    let st = m.status()?;
    let journal = Journal {
        work_offset_mm: Some(st.wco),
        executed_from,
        ..journal
    };
    let start = st.work();
    let settings_check = check_settings(&info, job, &opts.machine);
    drive(
        m, &sent, &sent, 0, journal, start, opts, progress, homed, None, t0,
    )
    .map(|r| RunReport {
        settings_check,
        checked_lines,
        ..r
    })
}

/// Finishes a stopped job from its journal. `job` is the original program.
pub fn resume_job(
    m: &mut dyn Machine,
    job: &Job,
    journal_path: &Path,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunReport, RunError> {
    let t0 = Instant::now();
    let mut journal = Journal::load(journal_path)?;
    if journal.program_hash != job.program_hash {
        return Err(JournalError::WrongProgram {
            path: journal_path.to_path_buf(),
            journal_program: journal.program.clone(),
            journal_hash: journal.program_hash.clone(),
            program: job.source.clone(),
            hash: job.program_hash.clone(),
        }
        .into());
    }
    let info = m.connect()?;
    check_axes(m, &info, job)?;
    let (sent, executed_from) = counting(m, &info, job)?;
    let mut st = m.status()?;
    check_travel(job, &info, &st, &opts.machine)?;
    if let Some(was) = journal.work_offset_mm {
        if (0..4).any(|i| (st.wco[i] - was[i]).abs() > 1e-3) {
            return Err(RunError::WorkOffsetChanged {
                journal: journal_path.to_path_buf(),
                was,
                now: st.wco,
            });
        }
    }
    let mut homed = false;
    let must_home = |m: &dyn Machine, why: String| RunError::MustHome {
        machine: m.name(),
        why,
        again: "resume",
    };
    if (st.state == State::Alarm || journal.needs_homing) && !opts.home_first {
        let why = if st.state == State::Alarm {
            "the controller is in alarm (locked until homed)"
        } else {
            "the journal says the machine lost its position at the stop"
        };
        return Err(must_home(m, why.into()));
    }
    if st.state == State::Alarm || journal.needs_homing {
        m.home()?;
        homed = true;
        st = m.status()?;
    } else if let Some(p) = journal.position_mm {
        // Position re-check: has the machine moved since the stop (it runs on what it had
        // buffered when the link dropped)? Then find where in the job it stands.
        let moved = (0..4).any(|i| (st.work()[i] - p[i]).abs() > 0.01);
        if moved {
            let from = job
                .cuts
                .get(journal.cuts_done)
                .map_or(job.lines.len(), |c| c.approach);
            match job.locate(st.work(), from, job.lines.len(), p, 0.01) {
                Some(lines) => journal.cuts_done = journal.cuts_done.max(job.cuts_done(lines)),
                None => {
                    // Somewhere the job never goes: trust nothing but homing.
                    if !opts.home_first {
                        let at = st.work();
                        return Err(must_home(
                            m,
                            format!(
                                "the machine stands at X{:.3} Y{:.3} Z{:.3}, where this job never goes: only homing says where it is",
                                at[0], at[1], at[2]
                            ),
                        ));
                    }
                    m.home()?;
                    homed = true;
                    st = m.status()?;
                }
            }
        }
    }
    if journal.cuts_done >= job.cuts.len() {
        journal.state = JobState::Completed;
        journal.save(&opts.journal)?;
        return Ok(RunReport {
            machine: m.name(),
            cuts_total: job.cuts.len(),
            cuts_done: journal.cuts_done,
            cuts_this_run: 0,
            lines_sent: 0,
            homed,
            resumed_after: Some(journal.cuts_done),
            wall_s: t0.elapsed().as_secs_f64(),
            journal: opts.journal.clone(),
            settings_check: None,
            checked_lines: None,
            executed_from: journal.executed_from,
            cycle_restarts: 0,
        });
    }
    let done = journal.cuts_done;
    let feed = opts.machine.plunge_feed_mm_min;
    let resumed = sent.resume_after(done, feed, st.work(), &journal.cuts_done_beyond);
    journal.executed_from = executed_from;
    journal.work_offset_mm = Some(st.wco);
    journal.starts += 1;
    journal.fault = None;
    journal.knife_up = None;
    journal.needs_homing = false;
    drive(
        m,
        &resumed,
        &sent,
        done,
        journal,
        st.work(),
        opts,
        progress,
        homed,
        Some(done),
        t0,
    )
}

#[allow(clippy::too_many_arguments)]
fn drive(
    m: &mut dyn Machine,
    job: &Job,
    original: &Job,
    base: usize,
    mut journal: Journal,
    start: [f64; 4],
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
    homed: bool,
    resumed_after: Option<usize>,
    t0: Instant,
) -> Result<RunReport, RunError> {
    journal.state = JobState::Running;
    journal.cuts_acknowledged = journal.cuts_acknowledged.max(base);
    journal.save(&opts.journal)?;
    let (mut sent, mut acked, mut executed) = (0usize, 0usize, 0usize);
    let mut held: Option<usize> = None;
    let mut journal_error: Option<JournalError> = None;
    let mut last: Option<MachineStatus> = None;
    let mut cycle_restarts = 0usize;
    let total = original.cuts.len();
    let stop_asked = || {
        opts.stop
            .as_ref()
            .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
    };
    let hold_asked = || {
        opts.hold
            .as_ref()
            .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
    };
    let result = m.stream(job, &mut |ev| {
        // What the held controller says ran is recorded even after a stop was asked
        // (it comes after the stop, and it is the exact count).
        if let StreamEvent::Held { lines } = ev {
            held = Some(lines);
            return Flow::Stop;
        }
        if stop_asked() {
            return Flow::Stop;
        }
        match ev {
            StreamEvent::Sent { lines } => sent = lines,
            StreamEvent::Acked { line } => acked = line + 1,
            StreamEvent::Status(s) => {
                // Every report goes to the caller (the live view), not only those that
                // move the count of lines carried out.
                progress(&Progress {
                    cuts_done: journal.cuts_done,
                    cuts_total: total,
                    lines_acked: acked,
                    lines_total: job.lines.len(),
                    status: Some(s.clone()),
                });
                last = Some(s);
            }
            StreamEvent::Held { .. } => {}
            StreamEvent::CycleRestarted { .. } => cycle_restarts += 1,
            StreamEvent::Executed { lines } => {
                executed = lines;
                let done = job.program_cut(job.cuts_done(lines));
                if done != journal.cuts_done {
                    journal.cuts_done = done;
                    journal.cuts_done_beyond.retain(|&c| c > done);
                    journal.cuts_acknowledged = job.program_cut(job.cuts_through(acked));
                    journal.position_mm = last.as_ref().map(|s| s.work());
                    if let Err(e) = journal.save(&opts.journal) {
                        journal_error = Some(e);
                        return Flow::Stop;
                    }
                }
                progress(&Progress {
                    cuts_done: done,
                    cuts_total: total,
                    lines_acked: acked,
                    lines_total: job.lines.len(),
                    status: last.clone(),
                });
            }
        }
        if hold_asked() {
            Flow::Hold
        } else {
            Flow::Go
        }
    });
    if let Some(e) = journal_error {
        let fault = MachineError::Stopped {
            why: "the journal could not be written".into(),
        };
        let _ = safe_stop(m, &fault, job, (executed, held, acked, sent), start, opts);
        return Err(e.into());
    }
    match result {
        Ok(()) => {
            let st = m.status().ok();
            journal.cuts_done = job.cuts_in_program;
            journal.cuts_done_beyond.clear();
            journal.cuts_acknowledged = journal.cuts_done;
            journal.state = JobState::Completed;
            journal.position_mm = st.as_ref().map(|s| s.work());
            journal.knife_up = st.map(|s| s.work()[2] >= job.safe_z_mm - 0.01);
            journal.save(&opts.journal)?;
            progress(&Progress {
                cuts_done: journal.cuts_done,
                cuts_total: total,
                lines_acked: acked,
                lines_total: job.lines.len(),
                status: last,
            });
            Ok(RunReport {
                machine: m.name(),
                cuts_total: total,
                cuts_done: journal.cuts_done,
                cuts_this_run: job.cuts.len(),
                lines_sent: sent,
                homed,
                resumed_after,
                wall_s: t0.elapsed().as_secs_f64(),
                journal: opts.journal.clone(),
                settings_check: None,
                checked_lines: None,
                executed_from: journal.executed_from,
                cycle_restarts,
            })
        }
        Err(fault) => {
            let stop = safe_stop(m, &fault, job, (executed, held, acked, sent), start, opts);
            let ran = stop.executed.max(executed);
            let mut done = job.cuts_done(ran);
            if let MachineError::Rejected { line, .. } = &fault {
                // A refused line did not run, though the lines after it may have: GRBL 1.1
                // has no error latch. The count of lines carried out passes it, so the cuts
                // from the refused line on are not counted in order; those whose plunge
                // ran are kept apart, for the resume to skip.
                if let Some(k) = job.source_line.iter().position(|l| l == line) {
                    done = done.min(job.cuts_done(k));
                    for (c, cut) in job.cuts.iter().enumerate().skip(done) {
                        if cut.plunge > k && cut.plunge < ran {
                            journal.cuts_done_beyond.push(job.program_cut(c));
                        }
                    }
                }
            }
            journal.cuts_done = job.program_cut(done);
            journal.cuts_acknowledged = job
                .program_cut(job.cuts_through(acked))
                .max(journal.cuts_done);
            journal.state = JobState::Stopped;
            journal.fault = Some(fault.to_string());
            journal.knife_up = Some(stop.knife_up);
            journal.position_mm = stop.position.or(journal.position_mm);
            journal.needs_homing = stop.needs_homing;
            journal.save(&opts.journal)?;
            Err(RunError::Stopped {
                fault,
                cuts_done: journal.cuts_done,
                cuts_total: total,
                knife_up: stop.knife_up,
                journal: opts.journal.clone(),
            })
        }
    }
}

struct Stop {
    knife_up: bool,
    position: Option<[f64; 4]>,
    executed: usize,
    needs_homing: bool,
}

/// What a standing controller's report says of the lines it carried out, without
/// reading its position against the path (where a plunge and its retract share a slot,
/// the position alone cannot tell them apart).
#[derive(Clone, Copy, Debug, Default)]
struct LinesKnown {
    /// Held in a numbered line: the lines before it, exactly.
    exact: Option<usize>,
    /// After a lost link (every `ok` counted came before it), an idle controller has run
    /// every line it acknowledged (a line is acknowledged when planned, and idle the
    /// planner is empty), and maybe more: those it took after the link went.
    at_least: usize,
}

fn lines_known_standing(job: &Job, s: &MachineStatus, acked: usize, lost_link: bool) -> LinesKnown {
    match s.state {
        State::Hold { .. } => LinesKnown {
            exact: s.line.and_then(|n| job.executed_at_line_number(n)),
            at_least: 0,
        },
        State::Idle if lost_link => LinesKnown {
            exact: None,
            at_least: acked.min(job.lines.len()),
        },
        _ => LinesKnown::default(),
    }
}

/// Feed hold, reset, knife up. Every step is tried even when the one before failed.
/// `lines` = (carried out as last reported, carried out when held (exact), acknowledged,
/// sent).
fn safe_stop(
    m: &mut dyn Machine,
    fault: &MachineError,
    job: &Job,
    lines: (usize, Option<usize>, usize, usize),
    start: [f64; 4],
    opts: &RunOptions,
) -> Stop {
    let (executed, held, acked, sent) = lines;
    let executed = held.unwrap_or(executed);
    // What the controller's report says of the lines carried out, read once it stands.
    let mut known = LinesKnown::default();
    let mut lost_link = false;
    let mut stop = Stop {
        knife_up: false,
        position: None,
        executed,
        needs_homing: false,
    };
    // A dropped link may come back (a USB re-plug); without it nothing more can be done.
    // After one the position is treated as lost: the resume homes first. A controller
    // that restarted meanwhile (it greeted us) believes a position it never measured: it
    // is not moved at all, not even to raise the knife.
    if m.status().is_err_and(|e| !e.link_alive()) {
        stop.needs_homing = true;
        lost_link = true;
        match m.reconnect() {
            Ok(r) if !r.restarted => {}
            _ => return stop,
        }
        // A controller that restarted while nobody listened said so to no one (the real
        // grblHAL core prints its banner when it starts, before the link is re-opened):
        // where it stands must then be on the program's path among the lines sent, or
        // it is taken as restarted and left alone.
        let on_path = m.status().ok().and_then(|s| {
            job.locate(
                s.work(),
                executed.min(acked),
                sent.max(executed),
                start,
                0.05,
            )
        });
        if on_path.is_none() {
            return stop;
        }
    }
    let _ = m.feed_hold();
    // Wait for the hold to complete (the controller decelerates).
    let t0 = Instant::now();
    let mut st = None;
    while t0.elapsed() < Duration::from_secs(2) {
        match m.status() {
            Ok(s) => {
                let settled = matches!(
                    s.state,
                    State::Hold { complete: true } | State::Idle | State::Alarm
                );
                if settled {
                    known = lines_known_standing(job, &s, acked, lost_link);
                }
                st = Some(s);
                if settled {
                    break;
                }
            }
            Err(_) => break,
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = m.reset();
    if let Ok(s) = m.status() {
        st = Some(s);
    }
    let Some(st) = st else {
        return stop;
    };
    stop.position = Some(st.work());
    // What ran, when the held controller could not say (its queue was flushed by an
    // alarm or a reset, or the link dropped): where the machine stands among the lines
    // sent.
    if held.is_none() {
        let from = executed.max(known.at_least);
        if let Some(k) = known.exact {
            stop.executed = stop.executed.max(k);
        } else if let Some(k) = job.locate(st.work(), from, sent.max(from), start, 0.01) {
            stop.executed = stop.executed.max(k);
        } else {
            stop.executed = stop.executed.max(known.at_least);
        }
    }
    if st.state == State::Alarm {
        // Only an alarm known to keep the position (a soft limit, say) may be unlocked
        // for the knife to go up; after any other the machine waits for homing, which
        // raises Z first.
        let retained =
            matches!(fault, MachineError::Alarm { code, .. } if !grbl::alarm_loses_position(*code));
        if !retained || m.unlock().is_err() {
            stop.needs_homing = true;
            return stop;
        }
    }
    // The knife is up where the controller then says it stands, whatever the raise's own
    // answer: one that did not come in time (a loaded controller) is tried once more, and
    // a knife already up is up either way.
    let up = format!("G0 Z{:.3}", job.safe_z_mm.max(opts.machine.safe_z_mm));
    for _ in 0..2 {
        let raised = m.command(&up);
        if let Ok(s) = m.status() {
            stop.knife_up = s.work()[2] >= job.safe_z_mm - 0.01;
            stop.position = Some(s.work());
        }
        if stop.knife_up || raised.is_ok() {
            break;
        }
    }
    stop
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use twin::MotionSettings;

    const PROGRAM: &str = "G21 G90 G17 G94\nG0 Z5 A0\nG0 X100 Y100 A0\nG1 Z-12 A0 F9000\nG0 Z5 A0\nG0 X120 Y100 A0\nG1 Z-12 A0 F9000\nG0 Z5 A0\nM2\n";

    fn job() -> Job {
        let m = MachineSettings::default();
        Job::parse("t.nc", PROGRAM, &MotionSettings::for_machine(&m), [0.0; 4]).unwrap()
    }

    fn standing(state: State, at: [f64; 4], line: Option<u32>) -> MachineStatus {
        MachineStatus {
            state,
            mpos: at,
            wco: [0.0; 4],
            wco_known: true,
            planner_free: None,
            line,
            feed: 0.0,
            time_s: 0.0,
            axes_reported: 4,
        }
    }

    #[test]
    fn a_controller_held_in_a_retract_has_made_the_cut_its_position_alone_cannot_say() {
        let mut job = job();
        job.numbered = true;
        let cut = job.cuts[0];
        // Held 7 mm down, on the way up: the plunge passed the same point on the way down.
        let at = [100.0, 100.0, -7.0, 0.0];
        let by_position = job.locate(at, 0, job.lines.len(), [0.0; 4], 0.01).unwrap();
        assert_eq!(
            job.cuts_done(by_position),
            0,
            "the position reads the plunge"
        );
        let held = standing(
            State::Hold { complete: true },
            at,
            Some(cut.retract as u32 + 1),
        );
        let known = lines_known_standing(&job, &held, 3, true);
        assert_eq!(known.exact, Some(cut.retract));
        assert_eq!(
            job.cuts_done(known.exact.unwrap()),
            1,
            "held in its retract"
        );
        // Held in the plunge itself: not made.
        let held = standing(
            State::Hold { complete: true },
            at,
            Some(cut.plunge as u32 + 1),
        );
        let known = lines_known_standing(&job, &held, 3, true);
        assert_eq!(job.cuts_done(known.exact.unwrap()), 0);
        // Unnumbered, the report names no line.
        job.numbered = false;
        assert_eq!(lines_known_standing(&job, &held, 3, true).exact, None);
    }

    #[test]
    fn an_idle_controller_after_a_lost_link_ran_at_least_what_it_acknowledged() {
        let job = job();
        let idle = standing(State::Idle, [100.0, 100.0, 5.0, 0.0], None);
        let known = lines_known_standing(&job, &idle, 5, true);
        assert_eq!((known.exact, known.at_least), (None, 5));
        // Standing where cut 0's retract ends, which is where its plunge began: from the
        // acknowledged lines on, the position reads the cut made.
        let k = job
            .locate(idle.work(), known.at_least, job.lines.len(), [0.0; 4], 0.01)
            .unwrap();
        assert_eq!(job.cuts_done(k), 1);
        let k = job
            .locate(idle.work(), 0, job.lines.len(), [0.0; 4], 0.01)
            .unwrap();
        assert_eq!(
            job.cuts_done(k),
            0,
            "from the start it reads the plunge not made"
        );
        // Without a lost link the acknowledgements may include refused lines: no bound.
        assert_eq!(lines_known_standing(&job, &idle, 5, false).at_least, 0);
    }
}
