//! The GRBL 1.1 / grblHAL line protocol: what the controller says and what it means.
//!
//! Parsing only (no I/O): banners, `[VER:]`/`[OPT:]`, `$$` settings, status reports,
//! `ok` / `error:N` / `ALARM:N`, and the messages of every error and alarm code. The
//! emulated controller writes its replies with [`StatusReport::format`]; the tests check
//! the parser against replies quoted from the GRBL documentation, not only against that.

use serde::Serialize;

/// Real-time commands: single bytes, acted on at once, never buffered.
pub mod realtime {
    pub const STATUS: u8 = b'?';
    pub const FEED_HOLD: u8 = b'!';
    pub const CYCLE_START: u8 = b'~';
    pub const SOFT_RESET: u8 = 0x18;
    /// Jog cancel (GRBL 1.1 and grblHAL): a jog in progress stops (decelerating) and
    /// the jog moves still queued are dropped; outside a jog it is ignored.
    pub const JOG_CANCEL: u8 = 0x85;
}

/// Which controller answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Flavour {
    Grbl,
    GrblHal,
}

/// The start-up banner, e.g. `Grbl 1.1h ['$' for help]` or `GrblHAL 1.1f ['$' or '$HELP' for help]`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Banner {
    pub flavour: Flavour,
    pub version: String,
}

impl Banner {
    pub fn parse(line: &str) -> Option<Banner> {
        let line = line.trim();
        let (flavour, rest) = if let Some(r) = line.strip_prefix("GrblHAL ") {
            (Flavour::GrblHal, r)
        } else if let Some(r) = line.strip_prefix("Grbl ") {
            (Flavour::Grbl, r)
        } else {
            return None;
        };
        let version = rest.split_whitespace().next()?.to_string();
        version
            .starts_with(|c: char| c.is_ascii_digit())
            .then_some(Banner { flavour, version })
    }
}

/// Machine state, the first field of a status report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum State {
    Idle,
    Run,
    /// `Hold:0` complete, `Hold:1` still decelerating.
    Hold {
        complete: bool,
    },
    Jog,
    Alarm,
    Door,
    Check,
    Home,
    Sleep,
    Tool,
}

impl State {
    fn parse(s: &str) -> Option<State> {
        let (name, sub) = match s.split_once(':') {
            Some((n, sub)) => (n, Some(sub)),
            None => (s, None),
        };
        Some(match name {
            "Idle" => State::Idle,
            "Run" => State::Run,
            "Hold" => State::Hold {
                complete: sub.is_none_or(|v| v == "0"),
            },
            "Jog" => State::Jog,
            "Alarm" => State::Alarm,
            "Door" => State::Door,
            "Check" => State::Check,
            "Home" => State::Home,
            "Sleep" => State::Sleep,
            "Tool" => State::Tool,
            _ => return None,
        })
    }

    /// The state as a report writes it (`Idle`, `Hold:0`, …).
    pub fn format(self) -> &'static str {
        match self {
            State::Idle => "Idle",
            State::Run => "Run",
            State::Hold { complete: true } => "Hold:0",
            State::Hold { complete: false } => "Hold:1",
            State::Jog => "Jog",
            State::Alarm => "Alarm",
            State::Door => "Door",
            State::Check => "Check",
            State::Home => "Home",
            State::Sleep => "Sleep",
            State::Tool => "Tool",
        }
    }
}

/// A status report `<Idle|MPos:…|Bf:…|FS:…|…>`, every field GRBL 1.1 and grblHAL send.
/// Positions hold as many axes as the controller reports (3 for GRBL, 4 with A).
#[derive(Clone, Debug, PartialEq, Serialize, Default)]
pub struct StatusReport {
    pub state: Option<State>,
    pub mpos: Option<Vec<f64>>,
    pub wpos: Option<Vec<f64>>,
    /// Work coordinate offset (sent now and then; MPos = WPos + WCO).
    pub wco: Option<Vec<f64>>,
    /// Planner blocks free, receive-buffer bytes free.
    pub buffer: Option<(u32, u32)>,
    /// Feed (units/min) and spindle speed.
    pub feed_speed: Option<(f64, f64)>,
    /// Input pins: letters such as `XYZPDHRS`.
    pub pins: Option<String>,
    /// Feed, rapid and spindle overrides, percent.
    pub overrides: Option<(u32, u32, u32)>,
    /// Line number being executed (`N` words).
    pub line: Option<u32>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("not a status report ({why}): {text:?}")]
pub struct StatusParseError {
    pub text: String,
    pub why: String,
}

fn numbers(s: &str) -> Option<Vec<f64>> {
    s.split(',')
        .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect()
}

impl StatusReport {
    pub fn parse(text: &str) -> Result<StatusReport, StatusParseError> {
        let bad = |why: &str| StatusParseError {
            text: text.to_string(),
            why: why.to_string(),
        };
        let inner = text
            .trim()
            .strip_prefix('<')
            .and_then(|t| t.strip_suffix('>'))
            .ok_or_else(|| bad("not enclosed in < >"))?;
        let mut fields = inner.split('|');
        let state = fields.next().unwrap_or_default();
        let mut r = StatusReport {
            state: Some(State::parse(state).ok_or_else(|| bad("unknown state"))?),
            ..StatusReport::default()
        };
        for f in fields {
            let (key, value) = f
                .split_once(':')
                .ok_or_else(|| bad("a field without ':'"))?;
            let nums = || numbers(value).ok_or_else(|| bad(&format!("bad numbers in {key}")));
            match key {
                "MPos" => r.mpos = Some(nums()?),
                "WPos" => r.wpos = Some(nums()?),
                "WCO" => r.wco = Some(nums()?),
                "Bf" => {
                    let v = nums()?;
                    if v.len() != 2 || v.iter().any(|x| *x < 0.0) {
                        return Err(bad("Bf needs two counts"));
                    }
                    r.buffer = Some((v[0] as u32, v[1] as u32));
                }
                "FS" | "F" => {
                    let v = nums()?;
                    r.feed_speed = Some((v[0], v.get(1).copied().unwrap_or(0.0)));
                }
                "Pn" => r.pins = Some(value.to_string()),
                "Ov" => {
                    let v = nums()?;
                    if v.len() != 3 {
                        return Err(bad("Ov needs three percentages"));
                    }
                    r.overrides = Some((v[0] as u32, v[1] as u32, v[2] as u32));
                }
                "Ln" => {
                    r.line = Some(
                        value
                            .trim()
                            .parse()
                            .map_err(|_| bad("Ln needs a line number"))?,
                    )
                }
                // Fields this driver does not use (accessory state, grblHAL extras).
                _ => {}
            }
        }
        if r.mpos.is_none() && r.wpos.is_none() {
            return Err(bad("no MPos or WPos"));
        }
        Ok(r)
    }

    /// The machine position, from MPos or from WPos + WCO (`last_wco` when this report
    /// carries none).
    pub fn machine_position(&self, last_wco: Option<&[f64]>) -> Option<Vec<f64>> {
        if let Some(m) = &self.mpos {
            return Some(m.clone());
        }
        let w = self.wpos.as_ref()?;
        let o = self.wco.as_deref().or(last_wco)?;
        Some(w.iter().zip(o).map(|(a, b)| a + b).collect())
    }

    /// The report as a controller sends it (without the line end).
    pub fn format(&self) -> String {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.3}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        let mut s = String::from("<");
        s.push_str(self.state.unwrap_or(State::Idle).format());
        if let Some(m) = &self.mpos {
            s.push_str(&format!("|MPos:{}", list(m)));
        }
        if let Some(w) = &self.wpos {
            s.push_str(&format!("|WPos:{}", list(w)));
        }
        if let Some((b, r)) = self.buffer {
            s.push_str(&format!("|Bf:{b},{r}"));
        }
        if let Some(l) = self.line {
            s.push_str(&format!("|Ln:{l}"));
        }
        if let Some((f, sp)) = self.feed_speed {
            s.push_str(&format!("|FS:{f:.0},{sp:.0}"));
        }
        if let Some(p) = &self.pins {
            s.push_str(&format!("|Pn:{p}"));
        }
        if let Some(o) = &self.wco {
            s.push_str(&format!("|WCO:{}", list(o)));
        }
        if let Some((a, b, c)) = self.overrides {
            s.push_str(&format!("|Ov:{a},{b},{c}"));
        }
        s.push('>');
        s
    }
}

/// One line from the controller.
#[derive(Clone, Debug, PartialEq)]
pub enum Reply {
    Ok,
    Error(u16),
    Alarm(u16),
    Status(StatusReport),
    Banner(Banner),
    /// `$N=value`.
    Setting(u16, String),
    /// `[KEY:value]` feedback (`VER`, `OPT`, `MSG`, `GC`, …).
    Feedback(String, String),
    /// Anything else, kept as it came (a garbled line is this, or a status that failed).
    Other(String),
}

impl Reply {
    pub fn parse(line: &str) -> Reply {
        let t = line.trim();
        if t == "ok" {
            return Reply::Ok;
        }
        if let Some(n) = t.strip_prefix("error:") {
            if let Ok(n) = n.trim().parse() {
                return Reply::Error(n);
            }
        }
        if let Some(n) = t.strip_prefix("ALARM:") {
            if let Ok(n) = n.trim().parse() {
                return Reply::Alarm(n);
            }
        }
        if t.starts_with('<') {
            return match StatusReport::parse(t) {
                Ok(s) => Reply::Status(s),
                Err(_) => Reply::Other(t.to_string()),
            };
        }
        if let Some(b) = Banner::parse(t) {
            return Reply::Banner(b);
        }
        if let Some(rest) = t.strip_prefix('$') {
            if let Some((k, v)) = rest.split_once('=') {
                if let Ok(k) = k.parse() {
                    return Reply::Setting(k, v.trim().to_string());
                }
            }
        }
        if let Some(inner) = t.strip_prefix('[').and_then(|x| x.strip_suffix(']')) {
            if let Some((k, v)) = inner.split_once(':') {
                return Reply::Feedback(k.to_string(), v.to_string());
            }
        }
        Reply::Other(t.to_string())
    }
}

/// `[OPT:options,blocks,rx…]`: planner blocks and receive-buffer bytes.
pub fn parse_opt(value: &str) -> Option<(u32, u32)> {
    let mut it = value.split(',');
    let _options = it.next()?;
    let blocks = it.next()?.trim().parse().ok()?;
    let rx = it.next()?.trim().parse().ok()?;
    Some((blocks, rx))
}

/// What `error:N` means (GRBL 1.1 codes 1–38, grblHAL's additions to 53).
pub fn error_message(code: u16) -> &'static str {
    match code {
        1 => "G-code words consist of a letter and a value. Letter was not found.",
        2 => "Numeric value format is not valid or missing an expected value.",
        3 => "Grbl '$' system command was not recognized or supported.",
        4 => "Negative value received for an expected positive value.",
        5 => "Homing cycle is not enabled via settings.",
        6 => "Minimum step pulse time must be greater than 3usec.",
        7 => "EEPROM read failed. Reset and restored to default values.",
        8 => "Grbl '$' command cannot be used unless Grbl is IDLE.",
        9 => "G-code locked out during alarm or jog state.",
        10 => "Soft limits cannot be enabled without homing also enabled.",
        11 => "Max characters per line exceeded. Line was not processed and executed.",
        12 => "Grbl '$' setting value exceeds the maximum step rate supported.",
        13 => "Safety door detected as opened and door state initiated.",
        14 => "Build info or startup line exceeded EEPROM line length limit.",
        15 => "Jog target exceeds machine travel. Command ignored.",
        16 => "Jog command with no '=' or contains prohibited g-code.",
        17 => "Laser mode requires PWM output.",
        20 => "Unsupported or invalid g-code command found in block.",
        21 => "More than one g-code command from same modal group found in block.",
        22 => "Feed rate has not yet been set or is undefined.",
        23 => "G-code command in block requires an integer value.",
        24 => "Two G-code commands that both require the use of the XYZ axis words were detected in the block.",
        25 => "A G-code word was repeated in the block.",
        26 => "A G-code command implicitly or explicitly requires XYZ axis words in the block, but none were detected.",
        27 => "N line number value is not within the valid range of 1 - 9,999,999.",
        28 => "A G-code command was sent, but is missing some required P or L value words in the line.",
        29 => "Grbl supports six work coordinate systems G54-G59. G59.1, G59.2, and G59.3 are not supported.",
        30 => "The G53 G-code command requires either a G0 seek or G1 feed motion mode to be active.",
        31 => "There are unused axis words in the block and G80 motion mode cancel is active.",
        32 => "A G2 or G3 arc was commanded but there are no XYZ axis words in the selected plane to trace the arc.",
        33 => "The motion command has an invalid target.",
        34 => "A G2 or G3 arc, traced with the radius definition, had a mathematical error when computing the arc geometry.",
        35 => "A G2 or G3 arc, traced with the offset definition, is missing the IJK offset word in the selected plane.",
        36 => "There are unused, leftover G-code words that aren't used by any command in the block.",
        37 => "The G43.1 dynamic tool length offset command cannot apply an offset to an axis other than its configured axis.",
        38 => "Tool number greater than max supported value.",
        39 => "Value out of range.",
        40 => "G-code command not allowed when tool change is pending.",
        41 => "Spindle not running when motion commanded in CSS or spindle sync mode.",
        42 => "Plane must be ZX for threading.",
        43 => "Max. feed rate exceeded.",
        44 => "RPM out of range.",
        45 => "Only homing is allowed when a limit switch is engaged.",
        46 => "Home machine to continue.",
        _ => "not in honeycut's table of GRBL/grblHAL errors; see the controller's documentation",
    }
}

/// What `ALARM:N` means.
pub fn alarm_message(code: u16) -> &'static str {
    match code {
        1 => "Hard limit triggered. Machine position is likely lost due to sudden and immediate halt. Re-homing is highly recommended.",
        2 => "Soft limit alarm. G-code motion target exceeds machine travel. Machine position retained. Alarm may be safely unlocked.",
        3 => "Reset while in motion. Machine position is likely lost due to sudden and immediate halt. Re-homing is highly recommended.",
        4 => "Probe fail. Probe is not in the expected initial state before starting probe cycle.",
        5 => "Probe fail. Probe did not contact the workpiece within the programmed travel.",
        6 => "Homing fail. The active homing cycle was reset.",
        7 => "Homing fail. Safety door was opened during homing cycle.",
        8 => "Homing fail. Pull off travel failed to clear limit switch.",
        9 => "Homing fail. Could not find limit switch within search distances.",
        10 => "Emergency stop asserted. Clear and reset.",
        11 => "Homing required. Execute homing command ($H) to continue.",
        12 => "Limit switch engaged. Clear before continuing.",
        13 => "Probe protection triggered. Clear before continuing.",
        14 => "Spindle at speed timeout. Clear before continuing.",
        15 => "Homing fail. Could not find second limit switch for auto squared axis.",
        _ => "not in honeycut's table of GRBL/grblHAL alarms; see the controller's documentation",
    }
}

/// Does this alarm mean the machine position can no longer be trusted?
pub fn alarm_loses_position(code: u16) -> bool {
    matches!(code, 1 | 3 | 6..=10 | 11 | 15)
}

/// The controller's `$$` settings this driver uses.
#[derive(Clone, Debug, PartialEq, Serialize, Default)]
pub struct Settings {
    /// All settings as read, `$N` → value.
    pub raw: Vec<(u16, String)>,
}

impl Settings {
    pub fn get(&self, n: u16) -> Option<f64> {
        self.raw
            .iter()
            .find(|(k, _)| *k == n)
            .and_then(|(_, v)| v.parse().ok())
    }

    /// Max travel of axis `i` (X, Y, Z, A = 0..4): `$130 + i`, in mm or degrees.
    pub fn max_travel(&self, axis: usize) -> Option<f64> {
        self.get(130 + axis as u16)
    }

    /// Max rate of axis `i`: `$110 + i`, units/min.
    pub fn max_rate(&self, axis: usize) -> Option<f64> {
        self.get(110 + axis as u16)
    }

    /// Acceleration of axis `i`: `$120 + i`, units/s².
    pub fn accel(&self, axis: usize) -> Option<f64> {
        self.get(120 + axis as u16)
    }

    fn bits(&self, n: u16) -> u32 {
        self.get(n).map_or(0, |v| v.max(0.0) as u32)
    }

    /// Where a homed controller lets X, Y and Z go, in machine coordinates (A is rotary:
    /// unlimited). None when homing is off (`$22` bit 0): the machine position is then
    /// wherever power-on left it and means nothing. The firmware's rule, as in grblHAL's
    /// `limits_set_work_envelope` and GRBL 1.1's soft limits: machine space is
    /// `-travel..0` after homing (`$130…$132`); grblHAL with "set machine origin" (`$22`
    /// bit 3) makes it `0..travel` for an axis that homes towards its minimum (`$23`);
    /// with hard limits on (`$21`) the pull-off (`$27`) is kept clear of the switches.
    pub fn machine_envelope(&self, flavour: Flavour) -> Option<([f64; 4], [f64; 4])> {
        let homing = self.bits(22);
        if homing & 1 == 0 {
            return None;
        }
        let force_origin = flavour == Flavour::GrblHal && homing & 8 != 0;
        let towards_min = self.bits(23);
        let pulloff = if self.bits(21) & 1 != 0 {
            self.get(27).unwrap_or(0.0).max(0.0)
        } else {
            0.0
        };
        let mut min = [f64::NEG_INFINITY; 4];
        let mut max = [f64::INFINITY; 4];
        for i in 0..3 {
            let t = self.max_travel(i)?;
            (min[i], max[i]) = if force_origin && towards_min & (1 << i) != 0 {
                (0.0, t - pulloff)
            } else if force_origin {
                (-t + pulloff, 0.0)
            } else {
                // `0.0 - p`, not `-p`: no negative zero in the messages.
                (-t + pulloff, 0.0 - pulloff)
            };
        }
        Some((min, max))
    }
}

/// The offsets `$#` reports (`[G54:x,y,z,a]` … `[G59:…]`, `[G92:…]`, `[TLO:z]`) and the
/// active coordinate system `$G` reports (`[GC:… G54 …]`) as the work coordinate offset:
/// machine = work + G5x + G92 + tool length (on Z). None without the active system's line.
pub fn work_offset_from(replies: &[Reply]) -> Option<[f64; 4]> {
    let values = |v: &str| -> Vec<f64> {
        v.split(':')
            .next()
            .unwrap_or("")
            .split(',')
            .map(|x| x.trim().parse().unwrap_or(0.0))
            .collect()
    };
    let find = |key: &str| {
        replies.iter().find_map(|r| match r {
            Reply::Feedback(k, v) if k == key => Some(values(v)),
            _ => None,
        })
    };
    let system = replies
        .iter()
        .find_map(|r| match r {
            Reply::Feedback(k, v) if k == "GC" => v
                .split_whitespace()
                .find(|w| w.starts_with("G5") && w.len() == 3)
                .map(str::to_string),
            _ => None,
        })
        .unwrap_or_else(|| "G54".into());
    let g5x = find(&system)?;
    let g92 = find("G92").unwrap_or_default();
    // GRBL's tool length offset is one number, on Z; grblHAL's one per axis.
    let tlo = match find("TLO").unwrap_or_default() {
        v if v.len() == 1 => vec![0.0, 0.0, v[0]],
        v => v,
    };
    let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
    Some(std::array::from_fn(|i| {
        at(&g5x, i) + at(&g92, i) + at(&tlo, i)
    }))
}

/// The `$` settings a GRBL-family controller needs to move as `motion` says: max rates
/// `$110…$113` (units/min), accelerations `$120…$123` (units/s²), travel `$130…$132` (mm;
/// a rotary A has none) and the junction deviation `$11` (mm). What the emulator reports
/// and what `honeycut` writes to a real controller so that it moves as the twin plans.
pub fn motion_settings(motion: &twin::MotionSettings) -> Vec<(u16, f64)> {
    let mut v = vec![(11, motion.junction_deviation_mm)];
    for (i, a) in motion.axes.iter().enumerate() {
        v.push((110 + i as u16, a.max_rate));
    }
    for (i, a) in motion.axes.iter().enumerate() {
        v.push((120 + i as u16, a.accel));
    }
    for (i, a) in motion.axes.iter().enumerate().take(3) {
        v.push((130 + i as u16, a.max - a.min));
    }
    v
}

/// Where `settings` (as read with `$$`) differ from `wanted` (relative 1e-6, the
/// controller prints three decimals): `(key, wanted, read)`, read `None` when missing.
pub fn settings_differences(
    settings: &Settings,
    wanted: &[(u16, f64)],
) -> Vec<(u16, f64, Option<f64>)> {
    wanted
        .iter()
        .filter_map(|&(k, w)| {
            let got = settings.get(k);
            let same = got.is_some_and(|g| (g - w).abs() <= 1e-3_f64.max(1e-6 * w.abs()));
            (!same).then_some((k, w, got))
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    // Replies quoted from the GRBL 1.1 interface documentation and grblHAL's.
    #[test]
    fn documented_status_reports_parse() {
        let r = StatusReport::parse("<Idle|MPos:0.000,0.000,0.000|FS:0,0|WCO:0.000,0.000,0.000>")
            .unwrap();
        assert_eq!(r.state, Some(State::Idle));
        assert_eq!(r.mpos, Some(vec![0.0, 0.0, 0.0]));
        assert_eq!(r.wco, Some(vec![0.0, 0.0, 0.0]));
        let r = StatusReport::parse(
            "<Run|MPos:23.036,1.620,0.000|Bf:15,128|FS:500,8000|Pn:XYZ|Ov:100,100,100|Ln:99999>",
        )
        .unwrap();
        assert_eq!(r.state, Some(State::Run));
        assert_eq!(r.buffer, Some((15, 128)));
        assert_eq!(r.feed_speed, Some((500.0, 8000.0)));
        assert_eq!(r.pins.as_deref(), Some("XYZ"));
        assert_eq!(r.overrides, Some((100, 100, 100)));
        assert_eq!(r.line, Some(99999));
        let r = StatusReport::parse("<Hold:1|WPos:-10.000,5.000,2.000|F:300>").unwrap();
        assert_eq!(r.state, Some(State::Hold { complete: false }));
        assert_eq!(
            r.machine_position(Some(&[10.0, 0.0, 0.0])),
            Some(vec![0.0, 5.0, 2.0])
        );
        assert_eq!(r.feed_speed, Some((300.0, 0.0)));
        // grblHAL with an A axis.
        let r = StatusReport::parse("<Hold:0|MPos:1.000,2.000,3.000,45.000|Bf:35,1023|FS:0,0>")
            .unwrap();
        assert_eq!(r.mpos.as_ref().map(Vec::len), Some(4));
        assert_eq!(r.state, Some(State::Hold { complete: true }));
        for bad in [
            "<Idle|MPos:0,0>x",
            "<Spin|MPos:0,0,0>",
            "<Idle|MPos:a,0,0>",
            "<Idle|Bf:1>",
            "<Idle|FS:0,0>",
            "<Idle|MPos:nan,0,0>",
            "",
        ] {
            assert!(StatusReport::parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn formatted_reports_read_back() {
        let r = StatusReport {
            state: Some(State::Hold { complete: false }),
            mpos: Some(vec![1.5, -2.25, 3.0, 90.0]),
            buffer: Some((34, 1000)),
            feed_speed: Some((1200.0, 0.0)),
            wco: Some(vec![0.0; 4]),
            overrides: Some((100, 100, 100)),
            line: Some(12),
            ..StatusReport::default()
        };
        assert_eq!(StatusReport::parse(&r.format()).unwrap(), r);
    }

    #[test]
    fn replies_banners_and_options() {
        assert_eq!(Reply::parse("ok\r"), Reply::Ok);
        assert_eq!(Reply::parse("error:22"), Reply::Error(22));
        assert_eq!(Reply::parse("ALARM:3"), Reply::Alarm(3));
        assert_eq!(
            Reply::parse("Grbl 1.1h ['$' for help]"),
            Reply::Banner(Banner {
                flavour: Flavour::Grbl,
                version: "1.1h".into()
            })
        );
        assert_eq!(
            Reply::parse("GrblHAL 1.1f ['$' or '$HELP' for help]"),
            Reply::Banner(Banner {
                flavour: Flavour::GrblHal,
                version: "1.1f".into()
            })
        );
        assert_eq!(
            Reply::parse("$130=1500.000"),
            Reply::Setting(130, "1500.000".into())
        );
        assert_eq!(
            Reply::parse("[OPT:VNMHTSL,35,1024,4,0]"),
            Reply::Feedback("OPT".into(), "VNMHTSL,35,1024,4,0".into())
        );
        assert_eq!(parse_opt("V,15,128"), Some((15, 128)));
        assert_eq!(parse_opt("VNMHTSL,35,1024,4,0"), Some((35, 1024)));
        assert_eq!(parse_opt("V"), None);
        assert!(matches!(Reply::parse("<Idle|MPo"), Reply::Other(_)));
        assert!(matches!(Reply::parse("oj"), Reply::Other(_)));
        assert!(error_message(22).starts_with("Feed rate"));
        assert!(alarm_message(2).starts_with("Soft limit"));
        assert!(error_message(999).contains("not in"));
        assert!(alarm_loses_position(3) && !alarm_loses_position(2));
    }

    fn settings(list: &[(u16, &str)]) -> Settings {
        Settings {
            raw: list.iter().map(|(k, v)| (*k, v.to_string())).collect(),
        }
    }

    #[test]
    fn the_machine_envelope_follows_the_firmware_homing_rule() {
        let travel = [(130, "1000"), (131, "800"), (132, "150")];
        let with = |more: &[(u16, &str)]| {
            let mut l = travel.to_vec();
            l.extend_from_slice(more);
            settings(&l)
        };
        // Homing off: the machine position means nothing.
        assert_eq!(with(&[(22, "0")]).machine_envelope(Flavour::GrblHal), None);
        // Stock: negative machine space on every axis, whichever way it homes.
        let (min, max) = with(&[(22, "1"), (23, "3")])
            .machine_envelope(Flavour::Grbl)
            .expect("homed");
        assert_eq!(&min[..3], &[-1000.0, -800.0, -150.0]);
        assert_eq!(&max[..3], &[0.0, 0.0, 0.0]);
        assert!(min[3].is_infinite() && max[3].is_infinite());
        // Hard limits keep the pull-off clear at both ends.
        let (min, max) = with(&[(21, "1"), (22, "1"), (27, "2")])
            .machine_envelope(Flavour::GrblHal)
            .expect("homed");
        assert_eq!((min[0], max[0]), (-998.0, -2.0));
        // grblHAL's "set machine origin": positive for the axes that home to their minimum.
        let (min, max) = with(&[(22, "9"), (23, "3")])
            .machine_envelope(Flavour::GrblHal)
            .expect("homed");
        assert_eq!((min[0], max[0], min[1], max[1]), (0.0, 1000.0, 0.0, 800.0));
        assert_eq!((min[2], max[2]), (-150.0, 0.0));
        // GRBL 1.1 has no such setting (bit 3 of its $22 is something else).
        let (min, _) = with(&[(22, "9"), (23, "3")])
            .machine_envelope(Flavour::Grbl)
            .expect("homed");
        assert_eq!(min[0], -1000.0);
    }

    #[test]
    fn the_work_offset_is_the_active_system_plus_g92_and_the_tool_length() {
        let replies: Vec<Reply> = [
            "[G54:-1000.000,-800.000,-100.000,0.000]",
            "[G55:5.000,6.000,7.000,0.000]",
            "[G92:1.000,2.000,0.000,0.000]",
            "[TLO:0.500]",
            "[PRB:0.000,0.000,0.000,0.000:0]",
            "[GC:G0 G55 G17 G21 G90 G94 M5 M9 T0 F0 S0]",
        ]
        .iter()
        .map(|l| Reply::parse(l))
        .collect();
        assert_eq!(work_offset_from(&replies), Some([6.0, 8.0, 7.5, 0.0]));
        // Without `$G`'s answer: G54.
        assert_eq!(
            work_offset_from(&replies[..5]),
            Some([-999.0, -798.0, -99.5, 0.0])
        );
        assert_eq!(work_offset_from(&replies[5..]), None);
        // grblHAL's tool length offset, one per axis (as its `$#` says it).
        let hal: Vec<Reply> = [
            "[G54:-10.000,-20.000,-30.000,0.000]",
            "[TLO:0.000,0.000,1.250,0.000]",
        ]
        .iter()
        .map(|l| Reply::parse(l))
        .collect();
        assert_eq!(work_offset_from(&hal), Some([-10.0, -20.0, -28.75, 0.0]));
    }
}
