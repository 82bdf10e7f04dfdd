//! `connect`: what a controller is and where it stands — firmware, axes, buffers, what its
//! status reports carry (`$10`), its state, the position in machine and work coordinates,
//! its machine space after homing and the travel that leaves in work coordinates, and how
//! its motion settings differ from the machine's — with one operator action first
//! (unlock, home, soft reset, a jog with the knife up). The console's Machine buttons and
//! `honeycut connect` both ask this.

use crate::link::Link;
use crate::machine::Target;
use crate::progress::{Progress, Quiet};
use crate::settings::SettingsSource;
use crate::Result;
use driver::grbl::{self, Flavour, State};
use driver::machine::{Machine, StatusFields};
use driver::runner;
use serde::{Deserialize, Serialize};

/// One thing for the operator to do on connecting.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MachineAction {
    /// `$X`: clear an alarm without homing (the position is then trusted as it is).
    Unlock,
    /// `$H`: the homing cycle (raises Z first).
    Home,
    /// Ctrl-X: stop everything and flush the buffers.
    Reset,
    /// Move one axis by `distance` (mm; degrees for A) with the knife up
    /// ([`driver::runner::jog`]): `axis` 0..4 = X Y Z A.
    Jog { axis: usize, distance: f64 },
    /// Move one axis that way with the knife up until the step is cancelled (a held jog
    /// button), then stop it with a jog cancel ([`driver::runner::jog_until`]); the
    /// position goes to the progress as it moves. The twin jogs no faster than real time.
    JogHeld { axis: usize, positive: bool },
}

impl MachineAction {
    fn describe(self) -> String {
        match self {
            MachineAction::Unlock => "unlocked ($X)".into(),
            MachineAction::Home => "homed ($H)".into(),
            MachineAction::Reset => "soft reset (Ctrl-X)".into(),
            MachineAction::Jog { axis, distance } => format!(
                "jogged {} {distance:+.3}",
                ['X', 'Y', 'Z', 'A'].get(axis).copied().unwrap_or('?')
            ),
            MachineAction::JogHeld { axis, positive } => format!(
                "jogged {}{} while held, stopped by a jog cancel",
                ['X', 'Y', 'Z', 'A'].get(axis).copied().unwrap_or('?'),
                if positive { '+' } else { '-' }
            ),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConnectRequest {
    pub target: Target,
    /// The machine settings (its motion and travel, compared with the controller's).
    pub settings: SettingsSource,
    pub action: Option<MachineAction>,
    /// Feed of a jog, mm/min (degrees/min for A).
    pub jog_feed: f64,
    /// Seconds without a status reply before giving up.
    pub watchdog_s: f64,
}

impl Default for ConnectRequest {
    fn default() -> Self {
        ConnectRequest {
            target: Target::Twin {
                speed: 0.0,
                faults: Default::default(),
            },
            settings: SettingsSource::default(),
            action: None,
            jog_feed: 2000.0,
            watchdog_s: 2.0,
        }
    }
}

/// What the controller said, and where it stands.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerReport {
    pub machine: String,
    pub flavour: Flavour,
    pub version: String,
    /// The axes it drives (`[AXS:]`; None when it does not say).
    pub axes: Option<String>,
    /// How many axes its status reports carry positions for (3 or 4): the positions
    /// below hold 0 for an axis not read.
    pub axes_reported: usize,
    pub planner_blocks: u32,
    pub rx_buffer_bytes: u32,
    /// What its status reports carry (`$10`).
    pub status_fields: Option<StatusFields>,
    pub state: State,
    /// What the state asks of the operator, when anything.
    pub advice: Option<String>,
    /// The position in the controller's own frame, X Y Z A (negative after homing on a
    /// stock machine).
    pub machine_mm: [f64; 4],
    /// The work coordinate offset (machine = work + offset) and the position in work
    /// coordinates, the program's frame.
    pub work_offset_mm: [f64; 4],
    pub work_mm: [f64; 4],
    /// Where a homed controller lets X, Y and Z go (machine coordinates); None when homing
    /// is off.
    pub machine_space_mm: Option<([f64; 3], [f64; 3])>,
    /// The travel a job must keep to in work coordinates, and where it comes from.
    pub travel_min_mm: [f64; 3],
    pub travel_max_mm: [f64; 3],
    pub travel_basis: String,
    /// `(setting, the machine's, the controller's)` where they differ.
    pub settings_differ: Vec<(u16, f64, Option<f64>)>,
    /// The action carried out, when one was asked.
    pub action: Option<String>,
}

/// Opens the machine, carries out the action, reads what it is and its status.
pub fn connect(r: &ConnectRequest) -> Result<ControllerReport> {
    connect_on(&mut Link::default(), r, &Quiet::default())
}

/// [`connect`] over `link`: on the machine it holds when that is the one `r` names (not
/// re-opened, not reset: the twin keeps where it stands), else on one it opens and keeps.
/// A held jog reports the position to `progress` and ends when it is cancelled.
pub fn connect_on(
    link: &mut Link,
    r: &ConnectRequest,
    progress: &dyn Progress,
) -> Result<ControllerReport> {
    let result = connect_held(link, r, progress);
    if result.is_err() {
        crate::link::settle(link);
    }
    result
}

fn connect_held(
    link: &mut Link,
    r: &ConnectRequest,
    progress: &dyn Progress,
) -> Result<ControllerReport> {
    let settings = r.settings.load()?;
    let m = settings.machine.clone();
    let held = link.machine_for(&r.target, &m, settings.knife(), None, r.watchdog_s);
    if matches!(r.action, Some(MachineAction::JogHeld { .. })) {
        // A held jog on the twin moves no faster than real time, or it would reach the end
        // of the travel before the button is let go (the next step sets the pace back).
        held.opened.no_faster_than_real_time();
    }
    let mut lent = held.connected()?;
    let info = lent.info.clone();
    let machine: &mut dyn Machine = &mut lent;
    if let Some(a) = r.action {
        match a {
            MachineAction::Unlock => machine.unlock()?,
            MachineAction::Home => machine.home()?,
            MachineAction::Reset => machine.reset()?,
            MachineAction::Jog { axis, distance } => {
                runner::jog(machine, &info, &m, axis, distance, r.jog_feed)?;
            }
            MachineAction::JogHeld { axis, positive } => {
                let stop = || progress.cancelled();
                let mut seen = |s: &driver::machine::MachineStatus| {
                    progress.machine_status(&crate::progress::MachineReading::of(s))
                };
                runner::jog_until(
                    machine, &info, &m, axis, positive, r.jog_feed, &stop, &mut seen,
                )?;
            }
        }
    }
    let st = machine.status()?;
    let travel = runner::travel_limits(&info, &m, st.wco);
    let planned = twin::MotionSettings::for_machine(&m);
    let settings_differ =
        grbl::settings_differences(&info.settings, &grbl::motion_settings(&planned));
    let three = |v: [f64; 4]| [v[0], v[1], v[2]];
    Ok(ControllerReport {
        machine: machine.name(),
        flavour: info.flavour,
        version: info.version.clone(),
        axes: info.axes.clone(),
        axes_reported: st.axes_reported,
        planner_blocks: info.planner_blocks,
        rx_buffer_bytes: info.rx_buffer_bytes,
        status_fields: info.status_fields(),
        state: st.state,
        advice: advice(st.state),
        machine_mm: st.mpos,
        work_offset_mm: st.wco,
        work_mm: st.work(),
        machine_space_mm: info
            .settings
            .machine_envelope(info.flavour)
            .map(|(lo, hi)| (three(lo), three(hi))),
        travel_min_mm: three(travel.min),
        travel_max_mm: three(travel.max),
        travel_basis: travel.basis,
        settings_differ,
        action: r.action.map(MachineAction::describe),
    })
}

fn advice(state: State) -> Option<String> {
    match state {
        State::Alarm => Some(
            "in alarm: nothing moves until it is homed ($H; raises Z first) or unlocked ($X, only when you know the position is right)".into(),
        ),
        State::Hold { .. } => Some("held: resume (~) or reset".into()),
        State::Door => Some("the safety door is open: close it, then resume".into()),
        State::Check => Some("in check mode ($C): lines are read, nothing moves".into()),
        _ => None,
    }
}

impl ControllerReport {
    /// The axes it drives, and how that is known: as it lists them, or (GRBL 1.1 lists
    /// none) by the positions its status reports carry.
    pub fn axes_said(&self) -> String {
        self.axes.clone().unwrap_or_else(|| {
            format!(
                "{} (not listed: its status reports carry {} positions)",
                "XYZA".chars().take(self.axes_reported).collect::<String>(),
                self.axes_reported
            )
        })
    }

    /// A position as `X… Y… Z…`, with `A…` only where the controller reported A.
    pub fn position_text(&self, v: &[f64], decimals: usize) -> String {
        let a = v
            .get(3)
            .filter(|_| self.axes_reported >= 4)
            .map(|a| format!(" A{a:.decimals$}"))
            .unwrap_or_default();
        format!(
            "X{:.decimals$} Y{:.decimals$} Z{:.decimals$}{a}",
            v[0], v[1], v[2]
        )
    }

    /// In alarm: locked until homed (or unlocked), so a job would be refused.
    pub fn locked(&self) -> bool {
        self.state == State::Alarm
    }
}

impl std::fmt::Display for ControllerReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let xyz = |v: &[f64]| self.position_text(v, 3);
        writeln!(
            f,
            "{}: {:?} {} — axes {}, {} planner blocks, {}-byte receive buffer",
            self.machine,
            self.flavour,
            self.version,
            self.axes_said(),
            self.planner_blocks,
            self.rx_buffer_bytes
        )?;
        if let Some(a) = &self.action {
            writeln!(f, "  {a}")?;
        }
        writeln!(f, "  state {}", self.state.format())?;
        if let Some(a) = &self.advice {
            writeln!(f, "  {a}")?;
        }
        writeln!(f, "  machine {}", xyz(&self.machine_mm))?;
        writeln!(
            f,
            "  work    {}  (offset {})",
            xyz(&self.work_mm),
            xyz(&self.work_offset_mm)
        )?;
        if let Some(s) = &self.status_fields {
            writeln!(
                f,
                "  status reports ($10={}): {}, Bf {}, Ln {}",
                s.mask,
                if s.machine_position { "MPos" } else { "WPos" },
                if s.buffer { "yes" } else { "no" },
                if s.line_numbers { "yes" } else { "no" }
            )?;
        }
        if let Some((lo, hi)) = &self.machine_space_mm {
            writeln!(f, "  machine space after homing {} .. {}", xyz(lo), xyz(hi))?;
        }
        writeln!(
            f,
            "  a job must keep to {} .. {} in work coordinates ({})",
            xyz(&self.travel_min_mm),
            xyz(&self.travel_max_mm),
            self.travel_basis
        )?;
        for (k, want, got) in &self.settings_differ {
            match got {
                Some(g) => writeln!(f, "  ${k}={g} (the machine's is {want})")?,
                None => writeln!(f, "  ${k} not listed (the machine's is {want})")?,
            }
        }
        Ok(())
    }
}
