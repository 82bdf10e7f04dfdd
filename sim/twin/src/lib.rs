//! # twin — the machine twin
//!
//! Executes G-code as a GRBL-family controller does. Depends on `scenes` only.
//!
//! Model (GRBL 1.1 / grblHAL planner): every line is a straight move in (X, Y, Z, A) with
//! the rotary axis counted like a linear one (degrees as millimetres), as GRBL does for
//! its block length. A move's nominal rate is its feed (or the rapid rate), capped so no
//! axis exceeds its `$11x` maximum rate; its acceleration is the largest that keeps every
//! axis within its `$12x`. At each junction the speed is limited by the junction deviation
//! (`$11`): `v² = a·δ·sin(θ/2)/(1 − sin(θ/2))`, θ the angle between the moves (a reversal
//! stops). A backward and a forward pass over the *whole* program give every move its
//! entry and exit speed; each move then runs a trapezoidal (or triangular) profile.
//!
//! Known differences from a real controller: GRBL plans over a buffer of 16 (grblHAL: up
//! to 32) moves rather than the whole program, so on very long runs of tiny moves it is a
//! little slower than this estimate; acceleration is not jerk-limited; no override,
//! feed-hold or dwell timing; arcs (`G2`/`G3`) are refused (honeycut writes straight moves).

use scenes::geom::Vec2;
use scenes::machine::MachineSettings;
use serde::Serialize;

/// One axis' limits, GRBL `$110…` (rate), `$120…` (acceleration), `$130…` (travel).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Axis {
    /// Units per minute (mm or degrees).
    pub max_rate: f64,
    /// Units per second squared.
    pub accel: f64,
    pub min: f64,
    pub max: f64,
}

/// The controller's motion settings.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MotionSettings {
    /// X, Y, Z, A.
    pub axes: [Axis; 4],
    /// `$11`, mm.
    pub junction_deviation_mm: f64,
}

impl MotionSettings {
    /// Defaults for the paper's gantry: a fast knife drive (1500 mm/s) and a rotary head,
    /// with X/Y travel from the planner's machine settings.
    pub fn for_machine(m: &MachineSettings) -> Self {
        MotionSettings {
            axes: [
                Axis {
                    max_rate: 20_000.0,
                    accel: 1_000.0,
                    min: 0.0,
                    max: m.travel_mm[0],
                },
                Axis {
                    max_rate: 20_000.0,
                    accel: 1_000.0,
                    min: 0.0,
                    max: m.travel_mm[1],
                },
                Axis {
                    max_rate: 90_000.0,
                    accel: 10_000.0,
                    min: m.z_min_mm,
                    max: 100.0,
                },
                Axis {
                    max_rate: 36_000.0,
                    accel: 3_600.0,
                    min: -1.0e7,
                    max: 1.0e7,
                },
            ],
            junction_deviation_mm: 0.01,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TwinError {
    #[error("line {line}: {axis} {value:.3} is outside the machine's travel {min}..{max}")]
    OutOfTravel {
        line: usize,
        axis: char,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("line {line}: G{code} is not supported by the machine twin ({why})")]
    Unsupported {
        line: usize,
        code: String,
        why: &'static str,
    },
    #[error("line {line}: a feed move without a feed rate (give F)")]
    NoFeed { line: usize },
    #[error("line {line}: {ch:?} is not G-code (G-code is ASCII; only comments may hold other characters)")]
    NotAscii { line: usize, ch: char },
    #[error("line {line}: {message}")]
    Syntax { line: usize, message: String },
    #[error("the G-code parser failed on this program: {0}")]
    Parser(String),
}

/// One planned move.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Move {
    /// 1-based program line.
    pub line: usize,
    pub from: [f64; 4],
    pub to: [f64; 4],
    pub rapid: bool,
    /// Length in (X, Y, Z, A) units.
    pub length: f64,
    /// Nominal, entry and exit speeds, units/s.
    pub nominal: f64,
    pub entry: f64,
    pub exit: f64,
    pub accel: f64,
    /// Start and duration, s.
    pub start_s: f64,
    pub duration_s: f64,
}

/// A plunge: the knife at the bottom of a downward feed move.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plunge {
    pub line: usize,
    /// Time the knife reaches the bottom, s.
    pub time_s: f64,
    /// Head position and angle.
    pub head: [f64; 2],
    pub a_deg: f64,
    pub z_mm: f64,
    /// Where the knife is, in the block frame.
    pub knife_in_block: Vec2,
}

/// The result of running a program.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Run {
    pub moves: Vec<Move>,
    pub plunges: Vec<Plunge>,
    pub cycle_time_s: f64,
    /// X/Y travel of the head, mm, and rotation, degrees.
    pub xy_travel_mm: f64,
    pub rotation_deg: f64,
}

/// Nominal speed (units/s) and acceleration of a move along `unit`: every axis within its
/// `$11x` rate and `$12x` acceleration, and the feed (units/min) if given.
pub fn nominal_and_accel(
    unit: [f64; 4],
    feed_per_min: Option<f64>,
    s: &MotionSettings,
) -> (f64, f64) {
    let mut rate = f64::INFINITY;
    let mut accel = f64::INFINITY;
    for (i, u) in unit.iter().enumerate() {
        if u.abs() > 1e-12 {
            rate = rate.min(s.axes[i].max_rate / u.abs());
            accel = accel.min(s.axes[i].accel / u.abs());
        }
    }
    if let Some(f) = feed_per_min {
        rate = rate.min(f);
    }
    (rate / 60.0, accel)
}

/// Time of a move of length `l` from `v0` to `v1` with nominal `v` and acceleration `a`.
pub fn profile_time(l: f64, v0: f64, v1: f64, v: f64, a: f64) -> f64 {
    let d_acc = (v * v - v0 * v0) / (2.0 * a);
    let d_dec = (v * v - v1 * v1) / (2.0 * a);
    if d_acc + d_dec <= l {
        (v - v0) / a + (v - v1) / a + (l - d_acc - d_dec) / v
    } else {
        let vp = ((2.0 * a * l + v0 * v0 + v1 * v1) / 2.0).sqrt();
        (vp - v0) / a + (vp - v1) / a
    }
}

/// Distance covered `t` seconds into a move's profile.
pub fn profile_distance(t: f64, l: f64, v0: f64, v1: f64, v: f64, a: f64) -> f64 {
    let d_acc = (v * v - v0 * v0) / (2.0 * a);
    let d_dec = (v * v - v1 * v1) / (2.0 * a);
    let (vp, t_acc, t_cruise) = if d_acc + d_dec <= l {
        (v, (v - v0) / a, (l - d_acc - d_dec) / v)
    } else {
        let vp = ((2.0 * a * l + v0 * v0 + v1 * v1) / 2.0).sqrt();
        (vp, (vp - v0) / a, 0.0)
    };
    let t = t.max(0.0);
    if t <= t_acc {
        return v0 * t + 0.5 * a * t * t;
    }
    let s_acc = v0 * t_acc + 0.5 * a * t_acc * t_acc;
    if t <= t_acc + t_cruise {
        return s_acc + vp * (t - t_acc);
    }
    let td = t - t_acc - t_cruise;
    let t_dec = (vp - v1) / a;
    let td = td.min(t_dec);
    (s_acc + vp * t_cruise + vp * td - 0.5 * a * td * td).min(l)
}

impl Run {
    /// Where the axes (X, Y, Z, A) are `t` seconds into the run.
    pub fn state_at(&self, t: f64) -> [f64; 4] {
        let Some(first) = self.moves.first() else {
            return [0.0; 4];
        };
        if t <= first.start_s {
            return first.from;
        }
        // The move running at t (moves are in time order).
        let k = self.moves.partition_point(|m| m.start_s + m.duration_s < t);
        let Some(m) = self.moves.get(k) else {
            return self.moves.last().map_or([0.0; 4], |m| m.to);
        };
        let s = profile_distance(t - m.start_s, m.length, m.entry, m.exit, m.nominal, m.accel);
        let f = (s / m.length).clamp(0.0, 1.0);
        std::array::from_fn(|i| m.from[i] + (m.to[i] - m.from[i]) * f)
    }

    /// Plays the run back paced to the wall clock (`speed` × real time), calling `frame`
    /// with (machine time, axes) `fps` times a second and once at the end. For live display.
    pub fn play(&self, speed: f64, fps: f64, mut frame: impl FnMut(f64, [f64; 4])) {
        let speed = if speed.is_finite() && speed > 0.0 {
            speed
        } else {
            1.0
        };
        let dt = 1.0
            / if fps.is_finite() && fps > 0.0 {
                fps
            } else {
                30.0
            };
        let start = std::time::Instant::now();
        let mut wall = 0.0;
        loop {
            let t = (wall * speed).min(self.cycle_time_s);
            frame(t, self.state_at(t));
            if t >= self.cycle_time_s {
                break;
            }
            wall += dt;
            let ahead = wall - start.elapsed().as_secs_f64();
            if ahead > 0.0 {
                std::thread::sleep(std::time::Duration::from_secs_f64(ahead));
            }
        }
    }
}

/// Checks the program before the parser sees it (the `gcode` crate assumes well-formed
/// ASCII and panics on some malformed numbers): outside comments only words (a letter and
/// a number), blanks and `%` lines; characters other than ASCII inside comments become
/// `?`. Anything else is an error naming the line.
fn check_program(program: &str) -> Result<std::borrow::Cow<'_, str>, TwinError> {
    let mut out = String::with_capacity(program.len());
    let mut changed = false;
    for (i, line) in program.split('\n').enumerate() {
        let n = i + 1;
        if i > 0 {
            out.push('\n');
        }
        let trimmed = line.trim();
        if trimmed == "%" {
            out.push_str(line);
            continue;
        }
        let bad = |message: String| TwinError::Syntax { line: n, message };
        let chars: Vec<char> = line.chars().collect();
        let mut k = 0;
        while k < chars.len() {
            let ch = chars[k];
            if ch == '(' {
                // Comment to the closing parenthesis.
                let end = chars[k..]
                    .iter()
                    .position(|&c| c == ')')
                    .map(|e| k + e)
                    .ok_or_else(|| bad("a comment '(' is not closed on its line".into()))?;
                for &c in &chars[k..=end] {
                    if c.is_ascii() {
                        out.push(c);
                    } else {
                        out.push('?');
                        changed = true;
                    }
                }
                k = end + 1;
                continue;
            }
            if ch == ';' {
                for &c in &chars[k..] {
                    out.push(if c.is_ascii() { c } else { '?' });
                }
                changed |= !chars[k..].iter().all(char::is_ascii);
                break;
            }
            if ch.is_ascii_whitespace() {
                out.push(ch);
                k += 1;
                continue;
            }
            if !ch.is_ascii_alphabetic() {
                return Err(if ch.is_ascii() {
                    bad(format!("{ch:?} is not G-code here"))
                } else {
                    TwinError::NotAscii { line: n, ch }
                });
            }
            // A word: letter, optional blanks, a number.
            out.push(ch);
            k += 1;
            let start = k;
            while k < chars.len()
                && (chars[k].is_ascii_digit() || matches!(chars[k], '.' | '+' | '-' | ' '))
            {
                k += 1;
            }
            let number: String = chars[start..k].iter().filter(|c| **c != ' ').collect();
            if number.parse::<f64>().map_or(true, |v| !v.is_finite()) {
                return Err(bad(format!("the word {ch}{number} needs a number")));
            }
            out.push_str(&chars[start..k].iter().collect::<String>());
        }
    }
    Ok(if changed {
        std::borrow::Cow::Owned(out)
    } else {
        std::borrow::Cow::Borrowed(program)
    })
}

/// A straight move read from one line, before planning.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LineMove {
    /// 1-based program line.
    pub line: usize,
    pub from: [f64; 4],
    pub to: [f64; 4],
    pub rapid: bool,
    /// Feed rate of a G1 move, units per minute.
    pub feed_per_min: Option<f64>,
}

impl LineMove {
    /// Length in (X, Y, Z, A) units, as GRBL counts a block.
    pub fn length(&self) -> f64 {
        (0..4)
            .map(|i| (self.to[i] - self.from[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// A knife plunge: a feed move straight down (no X, Y or A motion).
    pub fn is_plunge(&self) -> bool {
        !self.rapid
            && self.to[2] < self.from[2]
            && (0..2).all(|i| (self.to[i] - self.from[i]).abs() < 1e-9)
            && (self.to[3] - self.from[3]).abs() < 1e-9
    }

    /// A move that raises the knife.
    pub fn raises(&self) -> bool {
        self.to[2] > self.from[2] + 1e-9
    }

    /// Too short to become a planner block (GRBL drops moves without steps).
    pub fn is_empty(&self) -> bool {
        self.length() < 1e-9
    }
}

/// The G-code modal state (units, distance mode, motion mode, feed) and position, read
/// line by line: the twin's program runner and the emulated controller share it.
#[derive(Clone, Debug, PartialEq)]
pub struct Interpreter {
    pub pos: [f64; 4],
    absolute: bool,
    inches: bool,
    rapid: bool,
    feed: Option<f64>,
}

impl Interpreter {
    /// Power-on state (G21 G90 G0, no feed) at `pos`.
    pub fn new(pos: [f64; 4]) -> Self {
        Interpreter {
            pos,
            absolute: true,
            inches: false,
            rapid: true,
            feed: None,
        }
    }

    /// Reads one line (`line_no` 1-based, for errors). Returns the move it makes, if any
    /// (zero-length moves included: see [`LineMove::is_empty`]). A refused line leaves
    /// the state as it was.
    pub fn line(
        &mut self,
        text: &str,
        line_no: usize,
        motion: &MotionSettings,
    ) -> Result<Option<LineMove>, TwinError> {
        let fix = |e: TwinError| renumber(e, line_no);
        if text.contains('\n') {
            return Err(TwinError::Syntax {
                line: line_no,
                message: "one line at a time".into(),
            });
        }
        let checked = check_program(text).map_err(fix)?;
        let checked: &str = &checked;
        // The check keeps the parser on safe ground; should it still panic, say so.
        let codes: Vec<gcode::GCode> = std::panic::catch_unwind(|| gcode::parse(checked).collect())
            .map_err(|e| {
                TwinError::Parser(
                    e.downcast_ref::<String>()
                        .cloned()
                        .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default(),
                )
            })?;
        let mut next = self.clone();
        let mut made = None;
        for code in codes {
            let line = line_no;
            if code.mnemonic() != gcode::Mnemonic::General {
                continue;
            }
            let major = code.major_number();
            match major {
                0 | 1 => next.rapid = major == 0,
                2 | 3 => {
                    return Err(TwinError::Unsupported {
                        line,
                        code: major.to_string(),
                        why: "arcs; write straight moves",
                    })
                }
                20 => next.inches = true,
                21 => next.inches = false,
                90 => next.absolute = true,
                91 => next.absolute = false,
                17 | 94 => {}
                other => {
                    return Err(TwinError::Unsupported {
                        line,
                        code: other.to_string(),
                        why: "only G0 G1 G17 G20 G21 G90 G91 G94",
                    })
                }
            }
            if code.arguments().is_empty() {
                continue;
            }
            let scale = if next.inches { 25.4 } else { 1.0 };
            if let Some(f) = code.value_for('F') {
                next.feed = Some(f as f64 * scale);
            }
            let mut target = next.pos;
            for (i, letter) in ['X', 'Y', 'Z', 'A'].into_iter().enumerate() {
                if let Some(v) = code.value_for(letter) {
                    let v = v as f64 * if i < 3 { scale } else { 1.0 };
                    target[i] = if next.absolute { v } else { next.pos[i] + v };
                    let ax = motion.axes[i];
                    if target[i] < ax.min - 1e-9 || target[i] > ax.max + 1e-9 {
                        return Err(TwinError::OutOfTravel {
                            line,
                            axis: letter,
                            value: target[i],
                            min: ax.min,
                            max: ax.max,
                        });
                    }
                }
            }
            if !(major == 0 || major == 1) {
                continue;
            }
            if !next.rapid && next.feed.is_none() {
                return Err(TwinError::NoFeed { line });
            }
            made = Some(LineMove {
                line,
                from: next.pos,
                to: target,
                rapid: next.rapid,
                feed_per_min: if next.rapid { None } else { next.feed },
            });
            next.pos = target;
        }
        *self = next;
        Ok(made)
    }
}

fn renumber(e: TwinError, line: usize) -> TwinError {
    match e {
        TwinError::Syntax { message, .. } => TwinError::Syntax { line, message },
        TwinError::NotAscii { ch, .. } => TwinError::NotAscii { line, ch },
        other => other,
    }
}

/// Runs a program on the twin.
pub fn run(
    program: &str,
    motion: &MotionSettings,
    machine: &MachineSettings,
) -> Result<Run, TwinError> {
    let mut interp = Interpreter::new([0.0; 4]);
    let mut raw: Vec<LineMove> = Vec::new();
    for (i, text) in program.split('\n').enumerate() {
        if let Some(m) = interp.line(text, i + 1, motion)? {
            raw.push(m);
        }
    }
    // Plan: geometry and limits of each move.
    let mut moves: Vec<Move> = Vec::with_capacity(raw.len());
    let mut units: Vec<[f64; 4]> = Vec::with_capacity(raw.len());
    for LineMove {
        line,
        from,
        to,
        rapid,
        feed_per_min: feed,
    } in raw
    {
        let d = [
            to[0] - from[0],
            to[1] - from[1],
            to[2] - from[2],
            to[3] - from[3],
        ];
        let length = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        if length < 1e-9 {
            continue;
        }
        let unit = d.map(|x| x / length);
        let (nominal, accel) = nominal_and_accel(unit, feed, motion);
        moves.push(Move {
            line,
            from,
            to,
            rapid,
            length,
            nominal,
            entry: 0.0,
            exit: 0.0,
            accel,
            start_s: 0.0,
            duration_s: 0.0,
        });
        units.push(unit);
    }
    let n = moves.len();
    // Junction limits.
    let mut junction = vec![0.0f64; n];
    for k in 1..n {
        let (p, u) = (units[k - 1], units[k]);
        let cos = -(p[0] * u[0] + p[1] * u[1] + p[2] * u[2] + p[3] * u[3]);
        let cap = moves[k - 1].nominal.min(moves[k].nominal);
        junction[k] = if cos > 0.999_999 {
            0.0
        } else if cos < -0.999_999 {
            cap
        } else {
            let sin_half = (0.5 * (1.0 - cos)).sqrt();
            let a = moves[k].accel.min(moves[k - 1].accel);
            (a * motion.junction_deviation_mm * sin_half / (1.0 - sin_half))
                .sqrt()
                .min(cap)
        };
    }
    // Backward pass: each move must be able to slow to the next one's entry.
    let mut entry = junction.clone();
    let mut next_entry = 0.0;
    for k in (0..n).rev() {
        let reach = (next_entry * next_entry + 2.0 * moves[k].accel * moves[k].length).sqrt();
        entry[k] = entry[k].min(reach);
        next_entry = entry[k];
    }
    // Forward pass: and able to speed up from its own entry.
    let mut v = 0.0;
    for k in 0..n {
        let e = entry[k].min(v);
        moves[k].entry = e;
        let reach = (e * e + 2.0 * moves[k].accel * moves[k].length).sqrt();
        let exit = if k + 1 < n {
            entry[k + 1].min(reach)
        } else {
            0.0
        };
        moves[k].exit = exit;
        v = exit;
    }
    // Times, plunges, totals.
    let origin = Vec2::new(machine.block_origin_mm[0], machine.block_origin_mm[1]);
    let mut t = 0.0;
    let mut plunges = Vec::new();
    let (mut xy, mut rot) = (0.0, 0.0);
    for m in &mut moves {
        m.start_s = t;
        m.duration_s = profile_time(m.length, m.entry, m.exit, m.nominal, m.accel);
        t += m.duration_s;
        xy += (m.to[0] - m.from[0]).hypot(m.to[1] - m.from[1]);
        rot += (m.to[3] - m.from[3]).abs();
        let as_read = LineMove {
            line: m.line,
            from: m.from,
            to: m.to,
            rapid: m.rapid,
            feed_per_min: None,
        };
        if as_read.is_plunge() {
            let head = Vec2::new(m.to[0], m.to[1]);
            let knife = machine.knife_for_head(head, m.to[3]) - origin;
            plunges.push(Plunge {
                line: m.line,
                time_s: t,
                head: [m.to[0], m.to[1]],
                a_deg: m.to[3],
                z_mm: m.to[2],
                knife_in_block: knife,
            });
        }
    }
    Ok(Run {
        moves,
        plunges,
        cycle_time_s: t,
        xy_travel_mm: xy,
        rotation_deg: rot,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> (MotionSettings, MachineSettings) {
        let m = MachineSettings::default();
        (MotionSettings::for_machine(&m), m)
    }

    #[test]
    fn a_long_move_is_a_trapezoid_and_a_short_one_a_triangle() {
        let (s, m) = settings();
        // X only: 20 000 mm/min = 333.3 mm/s, 1000 mm/s².
        let r = run("G21 G90\nG1 X500 F20000\n", &s, &m).expect("run");
        let v = 20_000.0 / 60.0;
        let exact = 500.0 / v + v / 1000.0;
        assert!(
            (r.cycle_time_s - exact).abs() < 1e-9,
            "{} vs {exact}",
            r.cycle_time_s
        );
        let r = run("G1 X10 F20000\n", &s, &m).expect("run");
        let exact = 2.0 * (10.0 / 1000.0f64).sqrt();
        assert!((r.cycle_time_s - exact).abs() < 1e-9);
    }

    #[test]
    fn collinear_moves_do_not_slow_and_a_reversal_stops() {
        let (s, m) = settings();
        let one = run("G1 X400 F20000\n", &s, &m).expect("run").cycle_time_s;
        let two = run("G1 X100 F20000\nG1 X400\n", &s, &m)
            .expect("run")
            .cycle_time_s;
        assert!((one - two).abs() < 1e-9, "{one} vs {two}");
        let back = run("G1 X200 F20000\nG1 X0\n", &s, &m).expect("run");
        assert_eq!(back.moves[0].exit, 0.0);
        let each = profile_time(200.0, 0.0, 0.0, 20_000.0 / 60.0, 1000.0);
        assert!((back.cycle_time_s - 2.0 * each).abs() < 1e-9);
    }

    #[test]
    fn a_right_angle_corner_follows_the_junction_deviation_formula() {
        let (s, m) = settings();
        let r = run("G1 X300 F20000\nG1 Y300\n", &s, &m).expect("run");
        // θ = 90°: sin(θ/2) = √½; v² = a δ s/(1 − s).
        let sh = 0.5f64.sqrt();
        let vj = (1000.0 * 0.01 * sh / (1.0 - sh)).sqrt();
        assert!((r.moves[0].exit - vj).abs() < 1e-9 && (r.moves[1].entry - vj).abs() < 1e-9);
        let v = 20_000.0 / 60.0;
        let exact = 2.0 * profile_time(300.0, 0.0, vj, v, 1000.0);
        assert!((r.cycle_time_s - exact).abs() < 1e-9);
    }

    #[test]
    fn axis_limits_shape_diagonal_moves_and_rapids() {
        let (s, m) = settings();
        // A rapid in Z alone runs at Z's own rate (1500 mm/s) and acceleration.
        let r = run("G0 Z-40\n", &s, &m).expect("run");
        assert!(
            (r.moves[0].nominal - 1500.0).abs() < 1e-9
                && (r.moves[0].accel - 10_000.0).abs() < 1e-9
        );
        // A move turning the head only is limited by A.
        let r = run("G0 A90\n", &s, &m).expect("run");
        assert!((r.moves[0].nominal - 600.0).abs() < 1e-9);
        // Diagonal X/Y: each axis at its limit, so the path runs √2 faster.
        let r = run("G0 X100 Y100\n", &s, &m).expect("run");
        assert!((r.moves[0].nominal - 20_000.0 / 60.0 * 2f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn state_follows_the_profile_and_playback_keeps_time() {
        let (s, m) = settings();
        let r = run("G1 X500 F20000\nG0 Y100\n", &s, &m).expect("run");
        assert_eq!(r.state_at(0.0), [0.0; 4]);
        let end = r.state_at(r.cycle_time_s + 1.0);
        assert!((end[0] - 500.0).abs() < 1e-9 && (end[1] - 100.0).abs() < 1e-9);
        // A lone move is a symmetric trapezoid from rest to rest: at half its time it is
        // half way; after the acceleration time t = v/a it has covered v²/(2a).
        let r1 = run("G1 X500 F20000\n", &s, &m).expect("run");
        let m0 = &r1.moves[0];
        let half = r1.state_at(0.5 * m0.duration_s);
        assert!((half[0] - 250.0).abs() < 1e-6, "{half:?}");
        let v = 20_000.0 / 60.0;
        let acc = r1.state_at(v / 1000.0);
        assert!((acc[0] - v * v / 2000.0).abs() < 1e-6, "{acc:?}");
        // Monotone progress.
        let mut last = -1.0;
        for i in 0..=100 {
            let x = r.state_at(r.cycle_time_s * i as f64 / 100.0)[0];
            assert!(x >= last - 1e-12);
            last = x;
        }
        // Playback at 20× real time takes about cycle / 20 of wall time.
        let t0 = std::time::Instant::now();
        let mut frames = 0;
        let mut last_t = -1.0;
        r.play(20.0, 50.0, |t, _| {
            assert!(t >= last_t);
            last_t = t;
            frames += 1;
        });
        let wall = t0.elapsed().as_secs_f64();
        let want = r.cycle_time_s / 20.0;
        assert!(
            wall >= 0.9 * want && wall < want + 0.5,
            "{wall} s for {want} s"
        );
        assert_eq!(last_t, r.cycle_time_s);
        assert!(frames > 3);
    }

    #[test]
    #[allow(clippy::unwrap_used)]
    fn bad_programs_are_refused_with_the_line() {
        let (s, m) = settings();
        assert_eq!(
            run("G21\nG1 X5000 F100\n", &s, &m).unwrap_err(),
            TwinError::OutOfTravel {
                line: 2,
                axis: 'X',
                value: 5000.0,
                min: 0.0,
                max: 1500.0
            }
        );
        assert!(matches!(
            run("G2 X10 Y10 I5 J0 F100\n", &s, &m),
            Err(TwinError::Unsupported { line: 1, .. })
        ));
        assert_eq!(
            run("G1 X10\n", &s, &m).unwrap_err(),
            TwinError::NoFeed { line: 1 }
        );
        assert_eq!(
            run("G21\nG1 X1Ø F100\n", &s, &m).unwrap_err(),
            TwinError::NotAscii { line: 2, ch: 'Ø' }
        );
        // Other characters are fine in comments.
        assert!(run("(part Ø40 — ok)\nG1 X10 F100 ; naïve\n", &s, &m).is_ok());
        for bad in [
            "G1 X- F100\n",
            "G1 X1.2.3 F100\n",
            "G1 X10 F\n",
            "G1 X10 # F100\n",
            "G1 (open comment\n",
        ] {
            assert!(
                matches!(run(bad, &s, &m), Err(TwinError::Syntax { line: 1, .. })),
                "{bad:?}"
            );
        }
    }
}
