//! An emulated grblHAL controller with an A axis, backed by the machine twin's G-code
//! interpreter and move profiles: the line protocol (`ok`, `error:N`, `ALARM:N`, status
//! reports, `$` commands, real-time bytes), a planner buffer of limited size whose
//! fullness delays `ok` (as a real controller does), motion in machine time, and injected
//! faults. It has no I/O: the pty server ([`crate::pty`]) and the in-process twin
//! ([`crate::twin`]) feed it lines and time.
//!
//! Simplifications, all on the side of a slower or stricter controller: each planner block
//! runs from rest to rest (no look-ahead between blocks: [`twin::run`] gives the
//! honest cycle-time estimate); a feed hold stops at once; an error latches until a soft
//! reset, as grblHAL does.

use crate::grbl::{self, Flavour, State, StatusReport};
use scenes::geom::Vec2;
use scenes::index::WallIndex;
use scenes::machine::Knife;
use scenes::machine::MachineSettings;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeSet, VecDeque};
use twin::{
    nominal_and_accel, profile_distance, profile_time, Interpreter, LineMove, MotionSettings,
    TwinError,
};

/// What the emulated controller is.
///
/// Its machine space is stock GRBL's: homing (`$22=1`) sends X and Y towards the table's
/// corner and Z up (`$23=3`), and the machine position is negative, `-travel..0` on each
/// axis. The program's frame (honeycut's machine frame: the table's corner at X0 Y0) is
/// work coordinates, through the G54 offset the controller keeps: by default the one that
/// puts work X0 Y0 on the table's corner and work Z where `motion` says.
#[derive(Clone, Debug)]
pub struct ControllerConfig {
    /// Rates, accelerations and the travel in the program's frame with the default G54.
    pub motion: MotionSettings,
    /// The G54 offset stored at power-on (machine = work + offset); None for the default.
    pub work_offset_mm: Option<[f64; 4]>,
    pub machine: MachineSettings,
    pub flavour: Flavour,
    /// Planner blocks the sender can fill (`[OPT:…,blocks,…]`, `Bf:` counts them free).
    pub planner_blocks: usize,
    /// Receive buffer, bytes (`[OPT:…,…,rx]`).
    pub rx_buffer_bytes: usize,
    /// Power on locked (`ALARM:11`, home first), as with homing enabled.
    pub homing_required: bool,
    /// The block being cut: plunges sever the walls the blade crosses.
    pub block: Option<Block>,
    /// The knife: a plunge severs the walls its cutting edge crosses.
    pub knife: Knife,
    /// The axes it drives: their positions in its status reports (3 without A), and
    /// `[AXS:N:…]` in reply to `$I` when it lists them.
    pub axes: String,
    /// Whether `$I` lists the axes (grblHAL does; GRBL 1.1 does not).
    pub lists_axes: bool,
    /// `$10`, what the status reports carry (grblHAL's bits: 1 `Bf:`, 2 `Ln:`; the rest
    /// are always sent here). An operator can change it (`$10=…`).
    pub status_mask: u32,
}

impl ControllerConfig {
    /// A controller for `machine` cutting with `knife`.
    pub fn new(machine: &MachineSettings, knife: Knife) -> Self {
        ControllerConfig {
            motion: MotionSettings::for_machine(machine),
            work_offset_mm: None,
            machine: machine.clone(),
            flavour: Flavour::GrblHal,
            planner_blocks: 35,
            rx_buffer_bytes: 1024,
            homing_required: true,
            axes: "XYZA".into(),
            lists_axes: true,
            status_mask: 511,
            block: None,
            knife,
        }
    }

    /// The G54 offset that makes work coordinates the program's frame: machine space is
    /// `-travel..0`, so machine = work − (the travel's upper end).
    pub fn default_work_offset_mm(&self) -> [f64; 4] {
        let a = &self.motion.axes;
        [-a[0].max, -a[1].max, -a[2].max, 0.0]
    }

    /// The travel in the machine's own frame (negative space).
    fn machine_motion(&self) -> MotionSettings {
        let mut m = self.motion.clone();
        for (ax, o) in m.axes.iter_mut().zip(self.default_work_offset_mm()) {
            ax.min += o;
            ax.max += o;
        }
        m
    }
}

/// Faults to inject, each once. Lines count the G-code lines received (1-based; `$`
/// commands and real-time bytes do not count).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Faults {
    /// Close the link after answering this many lines.
    pub drop_after_lines: Option<usize>,
    /// Answer `error:N` to line M (M, N) and latch it.
    pub error_on_line: Option<(usize, u16)>,
    /// Raise `ALARM:N` on receiving line M (M, N).
    pub alarm_on_line: Option<(usize, u16)>,
    /// Garble the reply to this line.
    pub garble_reply_to_line: Option<usize>,
    /// Hang after answering this many lines: no replies, no status, no motion, until
    /// a soft reset (real-time bytes still reach the controller).
    pub stall_after_lines: Option<usize>,
    /// When the dropped link is opened again, the board restarts (as an Arduino's does
    /// when its port opens): queue gone, locked until homed, a banner.
    #[serde(default)]
    pub restart_on_reopen: bool,
    /// Leave the N-th status request (`?`, counted from 1) unanswered, as a line that
    /// loses a byte does (and the grblHAL Simulator, now and then, one that arrives as a
    /// jog ends).
    #[serde(default)]
    pub lose_status_request: Option<usize>,
    /// Once this many lines are in, the stepper runs dry at the next block's end while
    /// more blocks wait (its segment buffer starved, as the grblHAL Simulator's does when
    /// it runs as fast as the host allows): the cycle stops, the state reads `Idle` with
    /// the queue kept, until a cycle start (`~`) or a line that lets the controller start
    /// it itself. A synchronising line (`M2`, `M30`) waits for the queue to empty without
    /// starting it, so behind one the controller stands still for good (the real core did).
    #[serde(default)]
    pub starve_after_lines: Option<usize>,
    /// Leave unanswered the first line received that reads exactly this (it is carried
    /// out all the same), as a reply lost on the wire or one that comes too late.
    #[serde(default)]
    pub lose_reply_to: Option<String>,
    /// From this line on (counted from 1), every move lands `(dx, dy)` mm off where the
    /// program sends it, and the reports say so: a positioning fault (a head knocked
    /// aside, a zero set wrong mid-job) for the live comparison with the twin to catch.
    #[serde(default)]
    pub shift_after_lines: Option<(usize, [f64; 2])>,
}

impl Faults {
    pub fn any(&self) -> bool {
        *self != Faults::default()
    }
}

/// What the link (the transport) must do now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkFault {
    /// Close the connection (the controller keeps running).
    Drop,
}

/// A plunge the emulated machine carried out.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExecutedPlunge {
    /// Machine time at the bottom, s.
    pub time_s: f64,
    /// The head and the knife at the bottom, in work coordinates (the program's frame).
    pub head: [f64; 2],
    pub a_deg: f64,
    pub z_mm: f64,
    /// The knife point in the block frame.
    pub knife_in_block: Vec2,
    /// Walls of the block the blade crossed (empty without a block).
    pub severed_walls: Vec<usize>,
}

/// Accepting a line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Accept {
    /// Answered (its replies are in the output).
    Done,
    /// The planner buffer is full: offer the line again later.
    Busy,
}

struct Queued {
    mv: LineMove,
    /// The line's number (`N…`), reported as `Ln:` while its block runs.
    number: Option<u32>,
    nominal: f64,
    accel: f64,
    duration_s: f64,
    elapsed_s: f64,
}

/// The emulated controller.
pub struct Controller {
    cfg: ControllerConfig,
    faults: Faults,
    interp: Interpreter,
    queue: VecDeque<Queued>,
    pos: [f64; 4],
    hold: bool,
    /// The queue holds jog moves (`$J=`): reported as `Jog`, stopped by a jog cancel.
    jogging: bool,
    alarm: Option<u16>,
    latched_error: Option<u16>,
    check_mode: bool,
    /// Work coordinate offset (G10 L2 P1): machine = work + offset.
    wco: [f64; 4],
    /// The travel in machine coordinates.
    machine_motion: MotionSettings,
    /// The offset changed: the next status report carries it (as grblHAL does).
    wco_news: bool,
    /// The motion limits shifted into work coordinates.
    work_motion: MotionSettings,
    time_s: f64,
    lines: usize,
    reports: usize,
    /// Status requests (`?`) received, answered or not.
    status_requests: usize,
    output: VecDeque<String>,
    link_fault: Option<LinkFault>,
    stalled: bool,
    /// The stepper is to run dry at the next block's end ([`Faults::starve_after_lines`]).
    starve_pending: bool,
    /// It has: idle, the queue kept, until a cycle start.
    starved: bool,
    plunges: Vec<ExecutedPlunge>,
    severed: BTreeSet<usize>,
    /// The block's walls, indexed (empty without a block).
    walls: WallIndex,
    /// Where moves land off the program's (X, Y mm, [`Faults::shift_after_lines`]), and
    /// where the last queued move ends off it (the next one starts there).
    shift_mm: [f64; 2],
    queued_shift_mm: [f64; 2],
    /// The program line (`N…`) of the first move that landed off.
    shifted_from_line: Option<u32>,
}

/// `M2` or `M30` (after an optional line number): the program's end, which GRBL answers
/// only once the motion before it is done.
fn ends_program(line: &str) -> bool {
    let words = line
        .trim_start_matches(['N', 'n'])
        .trim_start_matches(|c: char| c.is_ascii_digit())
        .trim();
    let u = words.to_ascii_uppercase();
    let w = u.split_whitespace().next().unwrap_or("");
    matches!(w, "M2" | "M02" | "M30")
}

/// Whether a line gives a word for `axis` (`A5`, `a-1.5`), outside comments.
fn names_axis(line: &str, axis: char) -> bool {
    let words = std::panic::catch_unwind(|| {
        gcode::parse(line)
            .flat_map(|c| c.arguments().iter().map(|w| w.letter).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    });
    words.is_ok_and(|w| w.iter().any(|l| l.eq_ignore_ascii_case(&axis)))
}

fn twin_error_code(e: &TwinError) -> u16 {
    match e {
        TwinError::Unsupported { .. } => 20,
        TwinError::NoFeed { .. } => 22,
        TwinError::Syntax { .. } => 2,
        TwinError::NotAscii { .. } | TwinError::Parser(_) => 1,
        TwinError::OutOfTravel { .. } => 15,
    }
}

impl Controller {
    pub fn new(cfg: ControllerConfig, faults: Faults) -> Self {
        let machine_motion = cfg.machine_motion();
        let home = Self::home_position(&machine_motion);
        let wco = cfg.work_offset_mm.unwrap_or(cfg.default_work_offset_mm());
        let walls = WallIndex::new(cfg.block.as_ref().unwrap_or(&Block::empty(Vec::new())));
        let mut c = Controller {
            alarm: cfg.homing_required.then_some(11),
            cfg,
            faults,
            interp: Interpreter::new(home),
            queue: VecDeque::new(),
            pos: home,
            hold: false,
            jogging: false,
            latched_error: None,
            check_mode: false,
            wco,
            machine_motion,
            wco_news: false,
            work_motion: MotionSettings {
                axes: [twin::Axis {
                    max_rate: 0.0,
                    accel: 0.0,
                    min: 0.0,
                    max: 0.0,
                }; 4],
                junction_deviation_mm: 0.0,
            },
            time_s: 0.0,
            lines: 0,
            reports: 0,
            status_requests: 0,
            output: VecDeque::new(),
            link_fault: None,
            stalled: false,
            starve_pending: false,
            starved: false,
            plunges: Vec::new(),
            shift_mm: [0.0; 2],
            queued_shift_mm: [0.0; 2],
            shifted_from_line: None,
            severed: BTreeSet::new(),
            walls,
        };
        c.set_wco(wco);
        c.greet();
        c
    }

    fn set_wco(&mut self, wco: [f64; 4]) {
        self.wco = wco;
        self.work_motion = self.machine_motion.clone();
        for (ax, o) in self.work_motion.axes.iter_mut().zip(wco) {
            ax.min -= o;
            ax.max -= o;
        }
        self.interp.pos = std::array::from_fn(|i| self.pos[i] - wco[i]);
    }

    /// `G10 L2 P1 X… Y… Z… A…`: the work offset (axes not given keep theirs).
    fn work_offset_line(&mut self, t: &str) -> String {
        let words: Vec<String> = t.split_whitespace().map(str::to_ascii_uppercase).collect();
        if !(words.iter().any(|w| w == "L2") && words.iter().any(|w| w == "P1" || w == "P1.0")) {
            return "error:20".into();
        }
        let mut wco = self.wco;
        for w in &words[1..] {
            let mut chars = w.chars();
            let letter: String = chars.next().map(String::from).unwrap_or_default();
            let value = chars.as_str();
            let i = match letter.as_str() {
                "X" => 0,
                "Y" => 1,
                "Z" => 2,
                "A" => 3,
                "L" | "P" => continue,
                _ => return "error:20".into(),
            };
            match value.parse::<f64>() {
                Ok(v) if v.is_finite() => wco[i] = v,
                _ => return "error:2".into(),
            }
        }
        if !self.queue.is_empty() {
            return "error:8".into();
        }
        self.set_wco(wco);
        self.wco_news = true;
        "ok".into()
    }

    /// Where homing leaves the head (machine coordinates): X and Y at the table's corner
    /// (the low end of their travel), Z at the top (0), A at 0.
    fn home_position(machine: &MotionSettings) -> [f64; 4] {
        [
            machine.axes[0].min,
            machine.axes[1].min,
            machine.axes[2].max,
            0.0,
        ]
    }

    fn greet(&mut self) {
        self.say(match self.cfg.flavour {
            Flavour::GrblHal => "GrblHAL 1.1f ['$' or '$HELP' for help]",
            Flavour::Grbl => "Grbl 1.1h ['$' for help]",
        });
        if self.alarm.is_some() {
            self.say("[MSG:'$H'|'$X' to unlock]");
        }
    }

    fn say(&mut self, s: &str) {
        self.output.push_back(s.to_string());
    }

    /// Lines to send, in order (without line ends).
    pub fn take_output(&mut self) -> Vec<String> {
        self.output.drain(..).collect()
    }

    /// A fault the link must act on (drop or stall), once.
    pub fn take_link_fault(&mut self) -> Option<LinkFault> {
        self.link_fault.take()
    }

    /// The program line (`N…`) of the first move a positioning fault set off
    /// ([`Faults::shift_after_lines`]).
    pub fn shifted_from_line(&self) -> Option<u32> {
        self.shifted_from_line
    }

    pub fn plunges(&self) -> &[ExecutedPlunge] {
        &self.plunges
    }

    /// From now on the plunges cut `block` with `knife` (a held twin given the next job's
    /// block). A different block starts afresh: no walls severed, no plunges; the same
    /// one keeps what earlier plunges did to it (a resumed job).
    pub fn cut_into(&mut self, block: Option<Block>, knife: scenes::machine::Knife) {
        self.cfg.knife = knife;
        if self.cfg.block != block {
            self.walls = WallIndex::new(block.as_ref().unwrap_or(&Block::empty(Vec::new())));
            self.cfg.block = block;
            self.severed.clear();
            self.plunges.clear();
        }
    }

    /// Walls severed so far (with a block).
    pub fn severed_walls(&self) -> &BTreeSet<usize> {
        &self.severed
    }

    /// The machine position (the controller's own frame: negative after homing).
    pub fn position(&self) -> [f64; 4] {
        self.pos
    }

    /// The position in work coordinates (the program's frame).
    pub fn work_position(&self) -> [f64; 4] {
        std::array::from_fn(|i| self.pos[i] - self.wco[i])
    }

    /// The work coordinate offset (machine = work + offset).
    pub fn work_offset(&self) -> [f64; 4] {
        self.wco
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// Planner blocks queued (the executing one included).
    pub fn queued_blocks(&self) -> usize {
        self.queue.len()
    }

    fn usable_blocks(&self) -> usize {
        self.cfg.planner_blocks.max(1)
    }

    pub fn state(&self) -> State {
        if self.alarm.is_some() {
            State::Alarm
        } else if self.check_mode {
            State::Check
        } else if self.hold {
            State::Hold { complete: true }
        } else if self.queue.is_empty() || self.starved {
            State::Idle
        } else if self.jogging {
            State::Jog
        } else {
            State::Run
        }
    }

    /// The status report, with `rx_free` bytes free in the receive buffer.
    pub fn status_report(&mut self, rx_free: usize) -> StatusReport {
        let feed = match self.queue.front() {
            Some(q) if !self.hold && !self.starved => q.nominal * 60.0,
            _ => 0.0,
        };
        self.reports += 1;
        let mask = self.cfg.status_mask;
        // Positions for the axes it drives: a three-axis build reports X, Y, Z.
        let axes = if self.cfg.axes.contains('A') { 4 } else { 3 };
        StatusReport {
            state: Some(self.state()),
            mpos: Some(self.pos[..axes].to_vec()),
            buffer: (mask & 2 != 0).then_some((
                (self.usable_blocks() - self.queue.len().min(self.usable_blocks())) as u32,
                rx_free as u32,
            )),
            line: self
                .queue
                .front()
                .and_then(|q| q.number)
                .filter(|_| mask & 4 != 0),
            feed_speed: Some((feed, 0.0)),
            wco: (self.reports % 10 == 1 || std::mem::take(&mut self.wco_news))
                .then(|| self.wco[..axes].to_vec()),
            overrides: (self.reports % 10 == 1).then_some((100, 100, 100)),
            ..StatusReport::default()
        }
    }

    /// A real-time byte. Status reports need the receive buffer's free bytes.
    pub fn realtime(&mut self, byte: u8, rx_free: usize) {
        if self.stalled {
            if byte == grbl::realtime::SOFT_RESET {
                // The hang ends with a reset; motion was frozen, so the position holds.
                self.stalled = false;
                self.hold = true;
                self.soft_reset();
            }
            return;
        }
        match byte {
            grbl::realtime::STATUS => {
                self.status_requests += 1;
                if self.faults.lose_status_request == Some(self.status_requests) {
                    return;
                }
                let r = self.status_report(rx_free).format();
                self.say(&r);
            }
            // A hold in an idle controller does nothing (a starved one is idle).
            grbl::realtime::FEED_HOLD if !self.queue.is_empty() && !self.starved => {
                self.hold = true
            }
            grbl::realtime::CYCLE_START => {
                self.hold = false;
                self.starved = false;
            }
            grbl::realtime::SOFT_RESET => self.soft_reset(),
            grbl::realtime::JOG_CANCEL => self.cancel_jog(),
            _ => {}
        }
    }

    /// Jog cancel: the head stops where it is (at once: the twin's stops do not
    /// decelerate, as its feed hold does not) and the jog moves still queued are dropped;
    /// outside a jog nothing happens.
    fn cancel_jog(&mut self) {
        if !self.jogging || self.queue.is_empty() {
            return;
        }
        self.queue.clear();
        self.jogging = false;
        self.hold = false;
        self.interp.pos = self.work_position();
    }

    /// The link was opened again: a board that restarts on opening does (once).
    pub fn link_opened(&mut self) {
        if std::mem::take(&mut self.faults.restart_on_reopen) {
            // Power-on: nothing queued, nothing held; the position it reports now is
            // not measured (here: where the head is), so it stays locked until homed.
            self.queue.clear();
            self.hold = false;
            self.latched_error = None;
            self.check_mode = false;
            self.stalled = false;
            self.alarm = Some(11);
            self.interp = Interpreter::new(self.pos);
            self.set_wco(self.wco);
            self.greet();
        }
    }

    fn soft_reset(&mut self) {
        // A starved stepper stands idle: no motion to lose.
        let moving = !self.queue.is_empty() && !self.hold && !self.starved;
        if moving {
            // Reset while in motion: the position is lost.
            self.alarm = Some(3);
            self.say("ALARM:3");
        }
        self.queue.clear();
        self.hold = false;
        self.starve_pending = false;
        self.starved = false;
        self.latched_error = None;
        self.check_mode = false;
        self.interp = Interpreter::new(self.pos);
        self.set_wco(self.wco);
        self.greet();
    }

    fn raise_alarm(&mut self, code: u16) {
        self.alarm = Some(code);
        self.queue.clear();
        self.hold = false;
        self.starved = false;
        self.interp = Interpreter::new(self.pos);
        self.set_wco(self.wco);
        self.say(&format!("ALARM:{code}"));
    }

    fn settings_lines(&self) -> Vec<String> {
        let mut v = vec![
            "$0=10.0".to_string(),
            format!("$10={}", self.cfg.status_mask),
            "$12=0.002".to_string(),
            "$20=1".to_string(),
            "$21=0".to_string(),
            "$22=1".to_string(),
            "$23=3".to_string(),
        ];
        v.extend(
            grbl::motion_settings(&self.cfg.motion)
                .into_iter()
                .map(|(k, x)| format!("${k}={x:.3}")),
        );
        v
    }

    fn system_command(&mut self, cmd: &str) {
        let idle = self.queue.is_empty();
        match cmd.to_ascii_uppercase().as_str() {
            "$$" => {
                for l in self.settings_lines() {
                    self.say(&l);
                }
                self.say("ok");
            }
            "$I" => {
                self.say("[VER:1.1f.20251214:honeycut twin]");
                let opt = format!(
                    "[OPT:VNMSL,{},{},4,0]",
                    self.cfg.planner_blocks, self.cfg.rx_buffer_bytes
                );
                self.say(&opt);
                if self.cfg.lists_axes {
                    let axes = format!("[AXS:{}:{}]", self.cfg.axes.len(), self.cfg.axes);
                    self.say(&axes);
                }
                self.say("ok");
            }
            "$#" => {
                let list = |v: &[f64]| {
                    v.iter()
                        .map(|x| format!("{x:.3}"))
                        .collect::<Vec<_>>()
                        .join(",")
                };
                let g54 = format!("[G54:{}]", list(&self.wco));
                self.say(&g54);
                for g in ["G55", "G56", "G57", "G58", "G59", "G28", "G30", "G92"] {
                    self.say(&format!("[{g}:{}]", list(&[0.0; 4])));
                }
                self.say("[TLO:0.000]");
                self.say("[PRB:0.000,0.000,0.000,0.000:0]");
                self.say("ok");
            }
            "$G" => {
                self.say("[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]");
                self.say("ok");
            }
            "$H" if !idle => self.say("error:8"),
            "$H" => {
                let home = Self::home_position(&self.machine_motion);
                self.time_s += 2.0;
                self.pos = home;
                self.interp = Interpreter::new(home);
                self.set_wco(self.wco);
                self.alarm = None;
                self.say("ok");
            }
            "$X" => {
                if self.alarm.take().is_some() {
                    self.say("[MSG:Caution: Unlocked]");
                }
                self.say("ok");
            }
            "$C" if !idle => self.say("error:8"),
            "$C" if self.check_mode => {
                // GRBL and grblHAL reset themselves on leaving check mode.
                self.say("[MSG:Disabled]");
                self.say("ok");
                self.soft_reset();
            }
            // Entering check mode needs an idle controller, not one in alarm.
            "$C" if self.alarm.is_some() => self.say("error:8"),
            "$C" => {
                self.check_mode = true;
                self.say("[MSG:Enabled]");
                self.say("ok");
            }
            c if c.starts_with("$10=") => match c[4..].trim().parse::<u32>() {
                Ok(v) if v < 1 << 16 => {
                    self.cfg.status_mask = v;
                    self.say("ok");
                }
                _ => self.say("error:3"),
            },
            _ => self.say("error:3"),
        }
    }

    /// One line from the sender (without its line end).
    pub fn line(&mut self, text: &str) -> Accept {
        if self.stalled {
            return Accept::Busy;
        }
        let t = text.trim();
        if t.is_empty() {
            self.say("ok");
            return Accept::Done;
        }
        if let Some(words) = t.strip_prefix("$J=").or_else(|| t.strip_prefix("$j=")) {
            return self.jog(words);
        }
        if t.starts_with('$') {
            self.system_command(t);
            return Accept::Done;
        }
        // A line number first (`N123`), as senders that want `Ln:` reports write it.
        let number = t
            .strip_prefix(['N', 'n'])
            .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|d| d.parse::<u32>().ok());
        let g10 = t
            .trim_start_matches(|c: char| c == 'N' || c == 'n' || c.is_ascii_digit())
            .trim_start()
            .to_ascii_uppercase()
            .starts_with("G10");
        // Would this line queue a block, and is there room?
        let mut trial = self.interp.clone();
        let parsed = if g10 {
            Ok(None)
        } else if !self.cfg.axes.contains('A') && names_axis(t, 'A') {
            // A build without A has no such word: GRBL refuses the line (error:20).
            Err(TwinError::Unsupported {
                line: self.lines + 1,
                code: "0".into(),
                why: "an A word on a controller without an A axis",
            })
        } else {
            trial.line(t, self.lines + 1, &self.work_motion)
        };
        let makes_block = matches!(&parsed, Ok(Some(m)) if !m.is_empty());
        let running = !self.check_mode && self.alarm.is_none() && self.latched_error.is_none();
        if running && ends_program(t) && !self.queue.is_empty() {
            // `M2`/`M30` synchronise: answered once the motion before them is done. They
            // do not start a cycle that has stopped.
            return Accept::Busy;
        }
        // Any other line lets the controller start a stopped cycle itself (as GRBL's main
        // loop does when its input runs dry, or while it waits for room in the planner).
        self.starved = false;
        if makes_block && running && self.queue.len() >= self.usable_blocks() {
            return Accept::Busy;
        }
        self.lines += 1;
        let n = self.lines;
        if let Some((m, d)) = self.faults.shift_after_lines {
            if m == n {
                self.faults.shift_after_lines = None;
                self.shift_mm = d;
            }
        }
        if self.faults.starve_after_lines == Some(n) {
            self.faults.starve_after_lines = None;
            self.starve_pending = true;
        }
        let reply = if g10 && self.alarm.is_none() && self.latched_error.is_none() {
            self.work_offset_line(t)
        } else {
            self.answer(n, parsed, trial, makes_block, number)
        };
        let reply = if self.faults.garble_reply_to_line == Some(n) {
            self.faults.garble_reply_to_line = None;
            // Line noise: bits flipped in the reply.
            reply.bytes().map(|b| (b ^ 0x21) as char).collect()
        } else {
            reply
        };
        if self.faults.lose_reply_to.as_deref() == Some(t) {
            self.faults.lose_reply_to = None;
        } else {
            self.say(&reply);
        }
        if self.faults.drop_after_lines == Some(n) {
            self.faults.drop_after_lines = None;
            self.link_fault = Some(LinkFault::Drop);
        }
        if self.faults.stall_after_lines == Some(n) {
            self.faults.stall_after_lines = None;
            self.stalled = true;
        }
        Accept::Done
    }

    fn answer(
        &mut self,
        n: usize,
        parsed: Result<Option<LineMove>, TwinError>,
        trial: Interpreter,
        makes_block: bool,
        number: Option<u32>,
    ) -> String {
        if let Some((m, code)) = self.faults.alarm_on_line {
            if m == n {
                self.faults.alarm_on_line = None;
                self.raise_alarm(code);
                return "error:9".into();
            }
        }
        if self.alarm.is_some() {
            return "error:9".into();
        }
        if let Some(code) = self.latched_error {
            return format!("error:{code}");
        }
        if let Some((m, code)) = self.faults.error_on_line {
            if m == n {
                self.faults.error_on_line = None;
                self.latch(code);
                return format!("error:{code}");
            }
        }
        match parsed {
            Err(TwinError::OutOfTravel { .. }) if !self.check_mode => {
                // Soft limits: the target is outside the travel.
                self.raise_alarm(2);
                "ok".into()
            }
            Err(e) => {
                let code = twin_error_code(&e);
                self.latch(code);
                format!("error:{code}")
            }
            Ok(mv) => {
                self.interp = trial;
                if let (Some(mv), true, false) = (mv, makes_block, self.check_mode) {
                    self.enqueue(mv, number);
                }
                "ok".into()
            }
        }
    }

    /// Queues a move given in work coordinates.
    fn enqueue(&mut self, mut mv: LineMove, number: Option<u32>) {
        self.jogging = false;
        for i in 0..4 {
            mv.from[i] += self.wco[i];
            mv.to[i] += self.wco[i];
        }
        for i in 0..2 {
            mv.from[i] += self.queued_shift_mm[i];
            mv.to[i] += self.shift_mm[i];
        }
        if self.shift_mm != self.queued_shift_mm && self.shifted_from_line.is_none() {
            self.shifted_from_line = number;
        }
        self.queued_shift_mm = self.shift_mm;
        let d: Vec<f64> = (0..4).map(|i| mv.to[i] - mv.from[i]).collect();
        let l = mv.length();
        let unit = [d[0] / l, d[1] / l, d[2] / l, d[3] / l];
        let (nominal, accel) = nominal_and_accel(unit, mv.feed_per_min, &self.cfg.motion);
        self.queue.push_back(Queued {
            mv,
            number,
            nominal,
            accel,
            duration_s: profile_time(l, 0.0, 0.0, nominal, accel),
            elapsed_s: 0.0,
        });
    }

    /// `$J=…`: a jog, a feed move (`F` required) that leaves the modal state as it was;
    /// past the travel it is refused (`error:15`), no alarm, and an error does not latch.
    fn jog(&mut self, words: &str) -> Accept {
        let reply = if self.alarm.is_some() {
            "error:9".to_string()
        } else if !self.queue.is_empty() || self.check_mode {
            "error:8".to_string()
        } else if !words.to_ascii_uppercase().contains('F') {
            "error:22".to_string()
        } else {
            // A feed move: `G1` after the jog's own G words (the interpreter moves on the
            // G word that carries the axis words).
            let (g, rest): (Vec<&str>, Vec<&str>) = words
                .split_whitespace()
                .partition(|w| w.starts_with(['G', 'g']));
            let line = format!("{} G1 {}", g.join(" "), rest.join(" "));
            let mut trial = self.interp.clone();
            match trial.line(&line, self.lines + 1, &self.work_motion) {
                Err(TwinError::OutOfTravel { .. }) => "error:15".to_string(),
                Err(e) => format!("error:{}", twin_error_code(&e)),
                Ok(mv) => {
                    if let Some(mv) = mv.filter(|m| !m.is_empty()) {
                        if self.queue.len() >= self.usable_blocks() {
                            return Accept::Busy;
                        }
                        self.interp.pos = trial.pos;
                        self.enqueue(mv, None);
                        self.jogging = true;
                    }
                    "ok".to_string()
                }
            }
        };
        self.say(&reply);
        Accept::Done
    }

    fn latch(&mut self, code: u16) {
        if self.cfg.flavour == Flavour::GrblHal {
            self.latched_error = Some(code);
        }
    }

    /// The faults still to come (each is used up when it happens).
    pub fn faults(&self) -> &Faults {
        &self.faults
    }

    /// Hung by an injected stall.
    pub fn is_stalled(&self) -> bool {
        self.stalled
    }

    /// Machine time until the executing block is done (s); 0 when none runs.
    pub fn time_to_next_block_s(&self) -> f64 {
        match self.queue.front() {
            Some(q) if !self.hold && self.alarm.is_none() && !self.stalled && !self.starved => {
                (q.duration_s - q.elapsed_s).max(0.0)
            }
            _ => 0.0,
        }
    }

    /// Machine time until the queued motion is done (s).
    pub fn time_to_idle_s(&self) -> f64 {
        self.queue.iter().map(|q| q.duration_s - q.elapsed_s).sum()
    }

    /// Lets `dt_s` of machine time pass.
    pub fn advance(&mut self, mut dt_s: f64) {
        if dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        if self.hold || self.alarm.is_some() || self.stalled || self.starved {
            self.time_s += dt_s;
            return;
        }
        while dt_s > 0.0 {
            let Some(q) = self.queue.front_mut() else {
                self.time_s += dt_s;
                return;
            };
            let left = q.duration_s - q.elapsed_s;
            if dt_s >= left {
                dt_s -= left;
                self.time_s += left;
                let mv = q.mv;
                self.pos = mv.to;
                self.queue.pop_front();
                if mv.is_plunge() {
                    self.record_plunge(&mv);
                }
                if self.starve_pending && !self.queue.is_empty() {
                    self.starve_pending = false;
                    self.starved = true;
                    self.time_s += dt_s;
                    return;
                }
            } else {
                q.elapsed_s += dt_s;
                self.time_s += dt_s;
                let l = q.mv.length();
                let s = profile_distance(q.elapsed_s, l, 0.0, 0.0, q.nominal, q.accel);
                let f = (s / l).clamp(0.0, 1.0);
                self.pos = std::array::from_fn(|i| q.mv.from[i] + (q.mv.to[i] - q.mv.from[i]) * f);
                dt_s = 0.0;
            }
        }
    }

    fn record_plunge(&mut self, mv: &LineMove) {
        let m = &self.cfg.machine;
        // The program's frame: work coordinates.
        let to: [f64; 4] = std::array::from_fn(|i| mv.to[i] - self.wco[i]);
        let head = Vec2::new(to[0], to[1]);
        let knife =
            m.knife_for_head(head, to[3]) - Vec2::new(m.block_origin_mm[0], m.block_origin_mm[1]);
        let (p, q) = self.cfg.knife.edge(knife, to[3].to_radians());
        let severed = self.walls.walls_crossed(p, q);
        self.severed.extend(severed.iter().copied());
        self.plunges.push(ExecutedPlunge {
            time_s: self.time_s,
            head: [head.x, head.y],
            a_deg: to[3],
            z_mm: to[2],
            knife_in_block: knife,
            severed_walls: severed,
        });
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::grbl::Reply;

    fn controller(faults: Faults) -> Controller {
        let mut cfg = ControllerConfig::new(&MachineSettings::default(), Knife::default());
        cfg.planner_blocks = 3;
        let mut c = Controller::new(cfg, faults);
        c.take_output();
        c
    }

    fn replies(c: &mut Controller) -> Vec<Reply> {
        c.take_output().iter().map(|l| Reply::parse(l)).collect()
    }

    #[test]
    fn a_three_axis_build_refuses_a_words_and_reports_three_positions() {
        let mut cfg = ControllerConfig::new(&MachineSettings::default(), Knife::default());
        cfg.axes = "XYZ".into();
        cfg.lists_axes = false;
        cfg.homing_required = false;
        let mut c = Controller::new(cfg, Faults::default());
        c.take_output();
        c.line("$I");
        let info = c.take_output();
        assert!(!info.iter().any(|l| l.contains("AXS")), "{info:?}");
        c.line("G0 Z5 (turn A1 later)");
        assert_eq!(
            replies(&mut c),
            vec![Reply::Ok],
            "A in a comment is no word"
        );
        c.line("G0 Z5.000 A0.000");
        assert_eq!(replies(&mut c), vec![Reply::Error(20)]);
        c.realtime(0x18, 1024);
        c.take_output();
        c.realtime(b'?', 1024);
        let out = replies(&mut c);
        let Some(Reply::Status(s)) = out.last() else {
            panic!("{out:?}")
        };
        assert_eq!(s.mpos.as_ref().map(Vec::len), Some(3));
    }

    #[test]
    fn locked_until_homed_then_runs_and_reports() {
        let mut c = controller(Faults::default());
        assert_eq!(c.state(), State::Alarm);
        assert_eq!(c.line("G0 X10"), Accept::Done);
        assert_eq!(replies(&mut c), vec![Reply::Error(9)]);
        c.line("$H");
        assert_eq!(replies(&mut c), vec![Reply::Ok]);
        c.line("G0 X100 Y50 Z5");
        c.realtime(b'?', 1024);
        let out = replies(&mut c);
        let Reply::Status(s) = &out[1] else {
            panic!("{out:?}")
        };
        assert_eq!(s.state, Some(State::Run));
        assert_eq!(s.buffer, Some((2, 1024)));
        c.advance(100.0);
        assert_eq!(c.state(), State::Idle);
        assert_eq!(c.work_position(), [100.0, 50.0, 5.0, 0.0]);
        // Stock GRBL's machine space: negative, the program in work coordinates.
        let (m, o) = (c.position(), c.work_offset());
        assert!(m[..3].iter().all(|&x| x <= 0.0), "{m:?}");
        assert!((0..4).all(|i| (m[i] - (c.work_position()[i] + o[i])).abs() < 1e-9));
    }

    #[test]
    fn numbered_lines_run_and_the_report_names_the_line_running() {
        let mut c = controller(Faults::default());
        c.line("$H");
        c.line("N7 G0 X100 Y50 Z5");
        c.line("N8 G0 X10");
        c.take_output();
        c.realtime(b'?', 1024);
        let out = replies(&mut c);
        let Reply::Status(s) = &out[0] else {
            panic!("{out:?}")
        };
        assert_eq!(s.line, Some(7));
        c.advance(100.0);
        assert_eq!(c.work_position(), [10.0, 50.0, 5.0, 0.0]);
    }

    #[test]
    fn a_jog_moves_and_leaves_the_modes_alone() {
        let mut c = controller(Faults::default());
        c.line("$H");
        c.line("$J=G91 G21 X25.000 F2000");
        let out = replies(&mut c);
        assert_eq!(out.last(), Some(&Reply::Ok), "{out:?}");
        c.advance(100.0);
        assert_eq!(c.work_position()[0], 25.0);
        c.line("G0 X40");
        c.advance(100.0);
        assert_eq!(c.work_position()[0], 40.0, "the jog's G91 stayed");
    }

    #[test]
    fn a_full_planner_delays_the_line_and_hold_freezes_time() {
        let mut c = controller(Faults::default());
        c.line("$H");
        for i in 0..3 {
            assert_eq!(c.line(&format!("G0 X{}", 10 * (i + 1))), Accept::Done);
        }
        assert_eq!(c.line("G0 X40"), Accept::Busy);
        c.realtime(b'!', 0);
        let before = c.position();
        c.advance(10.0);
        assert_eq!(c.position(), before);
        c.realtime(b'~', 0);
        c.advance(10.0);
        assert_eq!(c.line("G0 X40"), Accept::Done);
    }

    #[test]
    fn a_starved_stepper_leaves_the_queue_idle_behind_the_programs_end_until_a_cycle_start() {
        // The controller's planner is 3 blocks here.
        let mut c = controller(Faults {
            starve_after_lines: Some(3),
            ..Faults::default()
        });
        c.line("$H");
        for i in 0..3 {
            assert_eq!(c.line(&format!("G0 X{}", 10 * (i + 1))), Accept::Done);
        }
        c.take_output();
        // The first block ends and the stepper runs dry: idle, two blocks kept, no motion.
        c.advance(100.0);
        assert_eq!(c.state(), State::Idle);
        assert_eq!(c.queued_blocks(), 2);
        assert_eq!(c.work_position()[0], 10.0);
        let st = c.status_report(0);
        assert_eq!(
            st.buffer.map(|b| b.0),
            Some(1),
            "Bf tells the queued blocks"
        );
        // The program's end waits for the queue to empty, and does not start it: for good.
        for _ in 0..3 {
            assert_eq!(c.line("M2"), Accept::Busy);
            c.advance(100.0);
        }
        assert_eq!(c.work_position()[0], 10.0);
        assert!(c.take_output().is_empty(), "M2 answered while motion waits");
        // A hold in an idle controller does nothing; a cycle start sets it going.
        c.realtime(b'!', 0);
        assert_eq!(c.state(), State::Idle);
        c.realtime(b'~', 0);
        assert_eq!(c.state(), State::Run);
        c.advance(100.0);
        assert_eq!(c.work_position()[0], 30.0);
        assert_eq!(c.line("M2"), Accept::Done);
        assert_eq!(replies(&mut c), vec![Reply::Ok]);
    }

    #[test]
    fn a_starved_stepper_starts_again_by_itself_on_the_next_line() {
        let mut c = controller(Faults {
            starve_after_lines: Some(2),
            ..Faults::default()
        });
        c.line("$H");
        c.line("G0 X10");
        c.line("G0 X20");
        c.advance(100.0);
        assert_eq!(c.state(), State::Idle);
        assert_eq!(c.queued_blocks(), 1);
        assert_eq!(c.line("G0 X30"), Accept::Done);
        assert_eq!(c.state(), State::Run);
        c.advance(100.0);
        assert_eq!(c.work_position()[0], 30.0);
    }

    #[test]
    fn errors_latch_until_reset_and_a_reset_in_motion_loses_position() {
        let mut c = controller(Faults {
            error_on_line: Some((2, 20)),
            ..Faults::default()
        });
        c.line("$H");
        c.take_output();
        c.line("G0 X10");
        c.line("G0 X20");
        c.line("G0 X30");
        assert_eq!(
            replies(&mut c),
            vec![Reply::Ok, Reply::Error(20), Reply::Error(20)]
        );
        // Reset while moving: ALARM:3.
        c.realtime(0x18, 0);
        let out = replies(&mut c);
        assert_eq!(out[0], Reply::Alarm(3));
        assert!(matches!(out[1], Reply::Banner(_)));
        assert_eq!(c.state(), State::Alarm);
    }

    #[test]
    fn work_offsets_and_odd_lines_answer_without_panicking() {
        let mut c = controller(Faults::default());
        c.line("$H");
        c.take_output();
        for line in [
            "G10 L2 P1 X10 Y5",
            "G10 L2 P1 É5",
            "G10 L2 P1 X",
            "G10 L20",
            "G1 Z-1 F",
            "\u{7f}",
            "$Z",
        ] {
            assert_eq!(c.line(line), Accept::Done, "{line:?}");
        }
        let out = replies(&mut c);
        assert_eq!(out[0], Reply::Ok);
        assert!(
            out[1..].iter().all(|r| matches!(r, Reply::Error(_))),
            "{out:?}"
        );
    }

    #[test]
    fn a_plunge_severs_the_walls_under_the_blade() {
        let params = scenes::generate::Preset::Regular.params();
        let block = scenes::generate::generate(&params, 100.0, 100.0, 3)
            .unwrap()
            .block;
        let machine = MachineSettings::default();
        let mut cfg = ControllerConfig::new(&machine, Knife::default());
        // The middle of wall 10, the blade across it.
        let w = &block.walls[10];
        let mid = w.points[0].lerp(w.points[w.points.len() - 1], 0.5);
        let along = (w.points[w.points.len() - 1] - w.points[0]).angle();
        let a_deg = (along + std::f64::consts::FRAC_PI_2).to_degrees();
        let knife = mid + Vec2::new(machine.block_origin_mm[0], machine.block_origin_mm[1]);
        let head = machine.head_for_knife(knife, a_deg);
        cfg.block = Some(block);
        let mut c = Controller::new(cfg, Faults::default());
        c.line("$H");
        c.line(&format!("G0 X{:.4} Y{:.4} Z5 A{a_deg:.4}", head.x, head.y));
        c.line("G1 Z-12 F9000");
        c.line("G0 Z5");
        c.advance(100.0);
        assert_eq!(c.plunges().len(), 1);
        assert_eq!(c.plunges()[0].severed_walls, vec![10]);
        assert!(c.plunges()[0].knife_in_block.dist(mid) < 1e-6);
    }
}
