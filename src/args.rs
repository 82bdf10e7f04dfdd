//! The command line's arguments (clap) and their conversion into the workflows' typed
//! requests. Nothing here does work: `main` hands each request to its workflow.

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use workflows::inspect::PatternOptions;
use workflows::machine::{RecordRequest, RunRequest, Target, TwinServeRequest};
use workflows::settings::{HoldDownRequest, SettingsSource};

fn pair(s: &str, seps: &[char], what: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(seps)
        .ok_or_else(|| format!("{s:?}: give {what}"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{v:?} is not a number of mm"))
    };
    Ok((num(a)?, num(b)?))
}

fn parse_size(s: &str) -> Result<[f64; 2], String> {
    let (w, h) = pair(
        s,
        &['x', 'X', '×'],
        "the size as WIDTHxHEIGHT in mm, e.g. 1000x800",
    )?;
    if w > 0.0 && h > 0.0 {
        Ok([w, h])
    } else {
        Err(format!("{s:?}: both sides must be positive"))
    }
}

fn parse_point(s: &str) -> Result<[f64; 2], String> {
    pair(s, &[','], "a point as X,Y in mm, e.g. 20,30").map(|(x, y)| [x, y])
}

fn parse_tilt(s: &str) -> Result<[f64; 2], String> {
    pair(
        s,
        &[','],
        "the tilts toward X and Y in degrees, e.g. 0.5,-0.3",
    )
    .map(|(x, y)| [x, y])
}

fn parse_region(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{s:?}: give X0,Y0,X1,Y1 in mm"))?;
    match v[..] {
        [x0, y0, x1, y1] if x1 > x0 && y1 > y0 => Ok([x0, y0, x1, y1]),
        _ => Err(format!("{s:?}: give X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0")),
    }
}

fn parse_board(s: &str) -> Result<[i32; 2], String> {
    s.split_once(['x', 'X', '×'])
        .and_then(|(c, r)| Some([c.trim().parse().ok()?, r.trim().parse().ok()?]))
        .filter(|&[c, r]: &[i32; 2]| c >= 3 && r >= 3)
        .ok_or_else(|| format!("{s:?}: give the squares as COLSxROWS, each at least 3 (e.g. 9x7)"))
}

fn parse_line_code(s: &str) -> Result<(usize, u16), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("{s:?}: give LINE:CODE, e.g. 120:20"))?;
    let line = a
        .trim()
        .parse()
        .map_err(|_| format!("{a:?} is not a line number"))?;
    let code = b
        .trim()
        .parse()
        .map_err(|_| format!("{b:?} is not a code"))?;
    Ok((line, code))
}

#[derive(Args)]
pub struct GenerateArgs {
    /// Parameter preset: regular, typical or harsh.
    #[arg(long, default_value = "typical")]
    pub preset: scenes::generate::Preset,
    /// Random seed: the same seed gives the same block, byte for byte.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Block size WIDTHxHEIGHT in mm.
    #[arg(long, default_value = "1000x800", value_parser = parse_size)]
    pub size: [f64; 2],
    /// JSON file of generator parameters that replace the preset's (every field; see
    /// `honeycut generate --print-params`).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Print the preset's parameters as JSON and exit.
    #[arg(long)]
    pub print_params: bool,
    /// Where to write the block map.
    #[arg(short, long, required_unless_present = "print_params")]
    pub output: Option<PathBuf>,
}

impl From<&GenerateArgs> for workflows::generate::GenerateRequest {
    fn from(a: &GenerateArgs) -> Self {
        workflows::generate::GenerateRequest {
            preset: a.preset,
            params: a.params.clone(),
            seed: a.seed,
            size_mm: a.size,
            output: a.output.clone().unwrap_or_default(),
        }
    }
}

#[derive(Args)]
pub struct PatternArgs {
    /// End points closer than this chain together, mm.
    #[arg(long, default_value_t = 0.01)]
    chain_tol: f64,
    /// Bridge gaps in contours up to this size, mm.
    #[arg(long, default_value_t = 0.0)]
    close_gaps: f64,
    /// SVG user units per inch (96 by the SVG rule; 90 for old Inkscape files, 72 for
    /// Illustrator's points).
    #[arg(long, default_value_t = 96.0)]
    svg_dpi: f64,
    /// Read a DXF in these units whatever its header says: mm, cm, m, inch or ft.
    #[arg(long)]
    units: Option<String>,
}

impl From<&PatternArgs> for PatternOptions {
    fn from(a: &PatternArgs) -> Self {
        PatternOptions {
            chain_tolerance_mm: a.chain_tol,
            close_gaps_mm: a.close_gaps,
            svg_dpi: a.svg_dpi,
            units: a.units.clone(),
        }
    }
}

#[derive(Args)]
pub struct InspectArgs {
    /// A block map or plan (.json), or a pattern (.dxf, .svg, .json, or builtin:NAME).
    pub file: String,
    #[command(flatten)]
    pub pattern: PatternArgs,
}

#[derive(Args)]
pub struct RenderArgs {
    /// Block map to draw.
    #[arg(long)]
    block: Option<PathBuf>,
    /// Pattern to draw over it (.dxf, .svg, .json or builtin:NAME).
    #[arg(long)]
    pattern: Option<String>,
    /// A plan to draw over the block (from `honeycut plan -o`).
    #[arg(long, conflicts_with = "pattern")]
    plan: Option<PathBuf>,
    /// Where the pattern's lower-left bounding-box corner goes in the block frame, X,Y
    /// in mm (default: centred on the block).
    #[arg(long, value_parser = parse_point)]
    at: Option<[f64; 2]>,
    /// Turn the pattern by this angle (degrees, counter-clockwise) before placing it.
    #[arg(long, default_value_t = 0.0)]
    rotate: f64,
    #[command(flatten)]
    pattern_opts: PatternArgs,
    /// Picture resolution, pixels per mm.
    #[arg(long, default_value_t = 2.0)]
    px_per_mm: f64,
    /// Output file: .svg or .png (repeat for both).
    #[arg(short, long, required = true)]
    output: Vec<PathBuf>,
}

impl From<&RenderArgs> for workflows::picture::RenderRequest {
    fn from(a: &RenderArgs) -> Self {
        workflows::picture::RenderRequest {
            block: a.block.clone(),
            pattern: a.pattern.clone(),
            pattern_options: (&a.pattern_opts).into(),
            plan: a.plan.clone(),
            at_mm: a.at,
            rotate_deg: a.rotate,
            px_per_mm: a.px_per_mm,
            outputs: a.output.clone(),
        }
    }
}

/// The spring-loaded hold-down the physics simulates (a friction foundation under every
/// wall; see `physics::fast::HoldDown`).
#[derive(Args, Clone, Debug)]
pub struct HoldDownArgs {
    /// Hold-down pressure on the block, kPa (0: no hold-down; the block is then held
    /// against rigid motion only).
    #[arg(long, default_value_t = 20.0)]
    hold_down_kpa: f64,
    /// Friction coefficient of the table and of the hold-down plate.
    #[arg(long, default_value_t = 0.4)]
    friction: f64,
    /// Displacement at which a wall's edges start to slide on the table, mm.
    #[arg(long, default_value_t = 0.3)]
    presliding_mm: f64,
    /// Friction of the blade's faces on the foil (0: frictionless; both models). It holds a
    /// cut end back as it slides along a turned blade, and adds to the knife's force.
    #[arg(long, default_value_t = 0.0)]
    blade_friction: f64,
    /// Each blade face's bevel to the blade's mid-plane, degrees: the face opens the cut
    /// over (thickness / 2) / tan(bevel) of its plunge.
    #[arg(long, default_value_t = 15.0)]
    blade_bevel_deg: f64,
}

impl From<&HoldDownArgs> for HoldDownRequest {
    fn from(a: &HoldDownArgs) -> Self {
        HoldDownRequest {
            pressure_kpa: a.hold_down_kpa,
            friction: a.friction,
            presliding_mm: a.presliding_mm,
            blade_friction: a.blade_friction,
            blade_bevel_deg: a.blade_bevel_deg,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum DialectArg {
    Grblhal,
    Linuxcnc,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ScorerArg {
    /// Fast: distance from the optimal node distance and the contour.
    Geometric,
    /// Each place's plunge simulated on the final placement (slower).
    Physics,
}

#[derive(Args)]
pub struct PlanArgs {
    /// Block map (.json).
    #[arg(long, required_unless_present = "print_settings")]
    block: Option<PathBuf>,
    /// Part pattern (.dxf, .svg, .json or builtin:NAME).
    #[arg(long, required_unless_present = "print_settings")]
    pattern: Option<String>,
    #[command(flatten)]
    pattern_opts: PatternArgs,
    /// Planner settings (TOML); see `honeycut plan --print-settings`.
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Print the settings in force as TOML and exit.
    #[arg(long)]
    pub print_settings: bool,
    /// Override any setting: `--set cut.knife_width_mm=4 --set machine.dialect=linuxcnc`.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// Override the knife angle limit, degrees.
    #[arg(long)]
    knife_angle_limit: Option<f64>,
    /// Override the node clearance, mm.
    #[arg(long)]
    node_clearance: Option<f64>,
    /// Override the maximum deviation, mm.
    #[arg(long)]
    max_deviation: Option<f64>,
    /// Keep the drawing's orientation (no rotation search).
    #[arg(long)]
    no_rotate: bool,
    /// G-code dialect.
    #[arg(long, value_enum)]
    dialect: Option<DialectArg>,
    /// Where to write the plan (JSON).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Where to write the G-code.
    #[arg(long)]
    gcode: Option<PathBuf>,
    /// Pictures of the plan (.svg or .png, repeatable).
    #[arg(long)]
    picture: Vec<PathBuf>,
    /// Write the plan and exit 0 even when problem points remain.
    #[arg(long)]
    pub allow_problems: bool,
    /// How candidate cut places are ranked.
    #[arg(long, value_enum, default_value = "geometric")]
    scorer: ScorerArg,
    /// With `--scorer physics`: the model each candidate is simulated on (`fast`, or
    /// `held`: rapier on the hold-down, seconds a cut).
    #[arg(long, value_enum, default_value = "fast")]
    model: ModelArg,
    /// With `--scorer physics`: the relative difference of damage it does not act on;
    /// places within it of the least damage go to the one nearest the optimal node
    /// distance (0: every difference counts).
    #[arg(long, default_value_t = physics::scorer::RESOLUTION)]
    damage_resolution: f64,
    #[command(flatten)]
    hold_down: HoldDownArgs,
}

impl From<&PlanArgs> for workflows::plan::PlanRequest {
    fn from(a: &PlanArgs) -> Self {
        use workflows::plan::Scorer;
        workflows::plan::PlanRequest {
            // Both are required unless only the settings are printed, which reads neither.
            block: a.block.clone().unwrap_or_default().into(),
            pattern: a.pattern.clone().unwrap_or_default(),
            pattern_options: (&a.pattern_opts).into(),
            settings: SettingsSource {
                file: a.settings.clone(),
                set: a.set.clone(),
            },
            knife_angle_limit_deg: a.knife_angle_limit,
            node_clearance_mm: a.node_clearance,
            max_deviation_mm: a.max_deviation,
            no_rotate: a.no_rotate,
            dialect: a.dialect.map(|d| match d {
                DialectArg::Grblhal => planner::settings::Dialect::Grblhal,
                DialectArg::Linuxcnc => planner::settings::Dialect::Linuxcnc,
            }),
            scorer: match a.scorer {
                ScorerArg::Geometric => Scorer::Geometric,
                ScorerArg::Physics => Scorer::Physics,
            },
            model: a.model.into(),
            damage_resolution: a.damage_resolution,
            hold_down: (&a.hold_down).into(),
            output: a.output.clone(),
            gcode: a.gcode.clone(),
            pictures: a.picture.clone(),
        }
    }
}

/// Where results stream.
#[derive(Args, Clone, Default)]
pub struct RecordArgs {
    /// Stream to a Rerun viewer (spawns `rerun` from PATH, or uses the one running).
    #[arg(long)]
    rerun: bool,
    /// Stream to the Rerun viewer at this gRPC URL instead of spawning one.
    #[arg(long, value_name = "URL")]
    rerun_url: Option<String>,
    /// Save a Rerun recording (.rrd); view with `rerun FILE` (pip install rerun-sdk==0.36.3).
    #[arg(long, value_name = "FILE")]
    save: Option<PathBuf>,
}

impl From<&RecordArgs> for RecordRequest {
    fn from(a: &RecordArgs) -> Self {
        RecordRequest {
            rerun: a.rerun,
            rerun_url: a.rerun_url.clone(),
            save: a.save.clone(),
        }
    }
}

#[derive(Args)]
pub struct SimulateArgs {
    /// The program to run.
    #[arg(long)]
    gcode: PathBuf,
    /// A plan to compare the plunges with (from `honeycut plan -o`).
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Machine settings (the `[machine]` part of a planner settings file).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// The block being cut (its walls severed by the plunges; drawn in the recording).
    #[arg(long)]
    block: Option<PathBuf>,
    /// Damage scores to add to the recording (the CSV of `honeycut score --csv`).
    #[arg(long, value_name = "CSV")]
    scores: Option<PathBuf>,
    #[command(flatten)]
    record: RecordArgs,
    #[command(flatten)]
    hold_down: HoldDownArgs,
}

impl From<&SimulateArgs> for workflows::simulate::SimulateRequest {
    fn from(a: &SimulateArgs) -> Self {
        workflows::simulate::SimulateRequest {
            gcode: a.gcode.clone(),
            plan: a.plan.clone().map(Into::into),
            settings: SettingsSource::file(a.settings.clone()),
            block: a.block.clone().map(Into::into),
            scores: a.scores.clone(),
            record: (&a.record).into(),
            hold_down: (&a.hold_down).into(),
        }
    }
}

/// `X+10`, `y-2.5`, `A90`: an axis and a signed distance.
fn parse_jog(s: &str) -> std::result::Result<(usize, f64), String> {
    let mut chars = s.trim().chars();
    let axis = match chars.next().map(|c| c.to_ascii_uppercase()) {
        Some('X') => 0,
        Some('Y') => 1,
        Some('Z') => 2,
        Some('A') => 3,
        _ => {
            return Err(format!(
                "{s:?}: start with the axis, X Y Z or A (as in X+10)"
            ))
        }
    };
    let d: f64 = chars
        .as_str()
        .parse()
        .map_err(|_| format!("{s:?}: the axis then a distance, as in X+10 or Y-2.5"))?;
    if !d.is_finite() {
        return Err(format!("{s:?}: the distance must be a number"));
    }
    Ok((axis, d))
}

/// Faults to inject into the twin (each once; lines count G-code lines received).
#[derive(Args, Clone, Default)]
pub struct FaultArgs {
    /// Drop the connection after this many lines.
    #[arg(long, value_name = "N")]
    drop_after: Option<usize>,
    /// Answer error:CODE to line LINE (grblHAL then fails every later line until reset).
    #[arg(long, value_name = "LINE:CODE", value_parser = parse_line_code)]
    error_on_line: Option<(usize, u16)>,
    /// Raise ALARM:CODE on line LINE.
    #[arg(long, value_name = "LINE:CODE", value_parser = parse_line_code)]
    alarm_on_line: Option<(usize, u16)>,
    /// Garble the reply to this line.
    #[arg(long, value_name = "LINE")]
    garble_line: Option<usize>,
    /// Hang after this many lines (until a soft reset).
    #[arg(long, value_name = "N")]
    stall_after: Option<usize>,
    /// With --drop-after: the board restarts when the link is opened again (as an
    /// Arduino's does), locked until homed.
    #[arg(long, requires = "drop_after")]
    restart_on_reopen: bool,
    /// Leave the N-th status request (`?`) unanswered, as a line that loses a byte does
    /// (and the grblHAL Simulator, now and then, one that arrives as a jog ends).
    #[arg(long, value_name = "N")]
    lose_status: Option<usize>,
    /// Once N lines are in, the stepper runs dry at the next block's end with more
    /// queued: idle, the queue kept, until a cycle start or another line (the program's
    /// end waits for good), as the grblHAL Simulator at `-t 0` does.
    #[arg(long, value_name = "N")]
    starve_after: Option<usize>,
    /// Leave unanswered the first line that reads exactly LINE (it runs all the same), as
    /// a reply lost on the wire.
    #[arg(long, value_name = "LINE")]
    lose_reply_to: Option<String>,
    /// From line LINE on, every move lands DX, DY mm off where the program sends it, and
    /// the reports say so: a positioning fault for the live comparison with the twin.
    #[arg(long, value_name = "LINE:DX,DY", value_parser = parse_shift)]
    shift_after: Option<(usize, [f64; 2])>,
}

fn parse_shift(s: &str) -> Result<(usize, [f64; 2]), String> {
    let bad = || format!("{s:?}: give LINE:DX,DY in mm, e.g. 60:2,0");
    let (line, d) = s.split_once(':').ok_or_else(bad)?;
    let (dx, dy) = d.split_once(',').ok_or_else(bad)?;
    let num = |t: &str| t.trim().parse::<f64>().ok().filter(|v| v.is_finite());
    match (line.trim().parse::<usize>(), num(dx), num(dy)) {
        (Ok(l), Some(x), Some(y)) => Ok((l, [x, y])),
        _ => Err(bad()),
    }
}

impl From<&FaultArgs> for driver::emulator::Faults {
    fn from(a: &FaultArgs) -> Self {
        driver::emulator::Faults {
            drop_after_lines: a.drop_after,
            error_on_line: a.error_on_line,
            alarm_on_line: a.alarm_on_line,
            garble_reply_to_line: a.garble_line,
            stall_after_lines: a.stall_after,
            restart_on_reopen: a.restart_on_reopen,
            lose_status_request: a.lose_status,
            starve_after_lines: a.starve_after,
            lose_reply_to: a.lose_reply_to.clone(),
            shift_after_lines: a.shift_after,
        }
    }
}

/// The machine: the twin in process, or a controller on a serial port.
#[derive(Args)]
pub struct MachineArgs {
    /// The machine twin, in process.
    #[arg(long, conflicts_with = "port", required_unless_present_any = ["port"])]
    twin: bool,
    /// A GRBL/grblHAL controller on this serial port (or a `twin-serve` link).
    #[arg(long, value_name = "DEVICE")]
    port: Option<String>,
    /// Baud rate of the serial port.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
}

impl MachineArgs {
    /// The target; the twin's with `speed` and `faults`.
    fn target(&self, speed: f64, faults: driver::emulator::Faults) -> Target {
        match &self.port {
            Some(port) => Target::Port {
                port: port.clone(),
                baud: self.baud,
            },
            None => Target::Twin { speed, faults },
        }
    }
}

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    machine: MachineArgs,
    /// The program (from `honeycut plan --gcode`); with --resume, defaults to the journal's.
    #[arg(long, required_unless_present = "resume")]
    gcode: Option<PathBuf>,
    /// Finish a stopped job from its journal.
    #[arg(long, value_name = "JOURNAL")]
    resume: Option<PathBuf>,
    /// Where the journal goes (default: beside the program, PROGRAM.journal.json).
    #[arg(long)]
    journal: Option<PathBuf>,
    /// Planner settings (TOML): the machine section (knife offset, block origin, Z), the knife.
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Home before starting (and, resuming, where the position was lost). Without it a
    /// controller in alarm is refused, nothing moved: homing moves the machine.
    #[arg(long)]
    home: bool,
    /// Run the program through the controller's check mode (`$C`) first: its own parser
    /// reads every line without moving, and a line it refuses stops the job before it
    /// starts.
    #[arg(long, conflicts_with = "resume")]
    check: bool,
    /// Twin: machine seconds per wall second (1 = real time; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Twin: the block being cut (its walls are severed by the plunges; drawn in Rerun).
    #[arg(long)]
    block: Option<PathBuf>,
    /// The plan the program came from (drawn in Rerun; the twin cuts with its knife).
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Seconds without a status reply before the watchdog stops the job.
    #[arg(long, default_value_t = 2.0)]
    watchdog: f64,
    #[command(flatten)]
    faults: FaultArgs,
    #[command(flatten)]
    record: RecordArgs,
}

impl TryFrom<&RunArgs> for RunRequest {
    type Error = anyhow::Error;
    fn try_from(a: &RunArgs) -> Result<Self> {
        let faults: driver::emulator::Faults = (&a.faults).into();
        if a.machine.port.is_some() && faults.any() {
            bail!("faults are injected into the twin: give them to `honeycut twin-serve`");
        }
        let target = a.machine.target(a.speed, faults);
        Ok(RunRequest {
            target,
            gcode: a.gcode.clone(),
            resume: a.resume.clone(),
            journal: a.journal.clone(),
            settings: SettingsSource::file(a.settings.clone()),
            home: a.home,
            check: a.check,
            block: a.block.clone().map(Into::into),
            plan: a.plan.clone().map(Into::into),
            watchdog_s: a.watchdog,
            record: (&a.record).into(),
        })
    }
}

#[derive(Args)]
pub struct ConnectArgs {
    #[command(flatten)]
    machine: MachineArgs,
    /// Planner settings (TOML): the machine section, compared with the controller's.
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Clear an alarm without homing (`$X`): only when the position is known to be right.
    #[arg(long, conflicts_with_all = ["home", "reset"])]
    unlock: bool,
    /// Run the homing cycle (`$H`) first.
    #[arg(long, conflicts_with = "reset")]
    home: bool,
    /// Soft reset (Ctrl-X) first.
    #[arg(long, conflicts_with = "jog")]
    reset: bool,
    /// Jog one axis with the knife up: `X+10`, `Y-2.5`, `Z+5`, `A+90` (mm, degrees).
    #[arg(long, value_name = "AXIS±DIST", value_parser = parse_jog, conflicts_with_all = ["home", "unlock"])]
    jog: Option<(usize, f64)>,
    /// Feed of the jog, mm/min.
    #[arg(long, default_value_t = 2000.0)]
    jog_feed: f64,
    /// Seconds without a status reply before giving up.
    #[arg(long, default_value_t = 2.0)]
    watchdog: f64,
}

impl From<&ConnectArgs> for workflows::controller::ConnectRequest {
    fn from(a: &ConnectArgs) -> Self {
        use workflows::controller::MachineAction;
        workflows::controller::ConnectRequest {
            target: a.machine.target(0.0, Default::default()),
            settings: SettingsSource::file(a.settings.clone()),
            action: if a.unlock {
                Some(MachineAction::Unlock)
            } else if a.home {
                Some(MachineAction::Home)
            } else if a.reset {
                Some(MachineAction::Reset)
            } else {
                a.jog
                    .map(|(axis, distance)| MachineAction::Jog { axis, distance })
            },
            jog_feed: a.jog_feed,
            watchdog_s: a.watchdog,
        }
    }
}

#[derive(Args)]
pub struct TwinServeArgs {
    /// The path senders open (a symbolic link to the pty device), e.g. /tmp/honeycut-tty.
    #[arg(long)]
    link: PathBuf,
    /// Emulated baud rate (0: no limit).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Machine seconds per wall second (1 = real time; 0 = motion takes no time).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Planner settings (TOML): the machine section and the knife.
    #[arg(long)]
    settings: Option<PathBuf>,
    /// The block being cut: plunges sever its walls.
    #[arg(long)]
    block: Option<PathBuf>,
    /// Receive buffer, bytes (reported in [OPT:]).
    #[arg(long, default_value_t = 1024)]
    rx_buffer: usize,
    /// Start unlocked (no homing needed).
    #[arg(long)]
    no_homing_lock: bool,
    /// Answer as stock GRBL 1.1 on an Arduino: three axes (X Y Z), not listed in `$I`
    /// (only the status reports' positions say them), 15 planner blocks.
    #[arg(long)]
    grbl11: bool,
    /// Stop serving after this many seconds (default: until interrupted).
    #[arg(long, value_name = "SECONDS")]
    serve_for: Option<f64>,
    #[command(flatten)]
    faults: FaultArgs,
}

impl From<&TwinServeArgs> for TwinServeRequest {
    fn from(a: &TwinServeArgs) -> Self {
        TwinServeRequest {
            link: a.link.clone(),
            baud: a.baud,
            speed: a.speed,
            settings: SettingsSource::file(a.settings.clone()),
            block: a.block.clone(),
            rx_buffer: a.rx_buffer,
            no_homing_lock: a.no_homing_lock,
            grbl11: a.grbl11,
            serve_for_s: a.serve_for,
            faults: (&a.faults).into(),
        }
    }
}

#[derive(Args)]
pub struct ScanArgs {
    /// Scan with the twin camera (it sees --block, placed at the machine's block origin).
    #[arg(long, conflicts_with_all = ["device", "frames"], required_unless_present_any = ["device", "frames"])]
    twin: bool,
    /// Scan with a real camera: a V4L2 device (/dev/video0, or its number), moved by the
    /// controller on --port.
    #[arg(long, value_name = "DEVICE", conflicts_with = "frames")]
    device: Option<String>,
    /// Recognise frames saved earlier (`--save-frames DIR`, here or on the machine) without
    /// a machine: the pictures and the positions in DIR/manifest.json.
    #[arg(long, value_name = "DIR")]
    frames: Option<PathBuf>,
    /// Save every frame as it is taken: a PNG each and DIR/manifest.json (where each was
    /// taken, the camera), for `--frames DIR` later.
    #[arg(long, value_name = "DIR")]
    save_frames: Option<PathBuf>,
    /// Move the camera with a GRBL-family controller on this serial port (default: the
    /// machine twin in process).
    #[arg(long)]
    port: Option<String>,
    /// Baud rate of --port.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Home the controller on --port before the scan. Without it one in alarm is refused,
    /// nothing moved; one that is not carries the camera from where it stands.
    #[arg(long, requires = "port")]
    home: bool,
    /// The block the twin camera looks at (and the truth for --report).
    #[arg(long)]
    block: Option<PathBuf>,
    /// Region to scan, block frame, mm: X0,Y0,X1,Y1 (default: the whole block).
    #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_region)]
    region: Option<[f64; 4]>,
    /// Where to write the recognised block map (JSON, machine coordinates unless --block-frame).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Write the map in the block frame (machine coordinates less machine.block_origin_mm),
    /// the frame `honeycut plan` works in with the same settings.
    #[arg(long)]
    block_frame: bool,
    /// Compare with the block (node error, wall recall and precision, double walls).
    #[arg(long)]
    report: bool,
    /// A picture (.png) of the panorama with what was recognised drawn over it (with
    /// --report also the walls missed, magenta, and the walls that are not there, orange).
    #[arg(long, value_name = "FILE.png")]
    picture: Option<PathBuf>,
    /// Sensor noise of the twin camera, grey levels.
    #[arg(long, default_value_t = 4.0)]
    noise: f64,
    /// Seed of the twin camera's noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The twin machine's positioning error at each frame, mm (standard deviation per
    /// axis): the registration of the frames absorbs it.
    #[arg(long, default_value_t = 0.0, value_name = "MM")]
    position_error: f64,
    /// Place the frames by the commanded positions alone (no registration).
    #[arg(long)]
    no_registration: bool,
    /// The camera (JSON from `honeycut calibrate`): the twin camera is one like it. Its
    /// `walls_scale` (from --save-camera) stands where this scan cannot measure its own.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Write the camera with the walls' scale this scan measured from the machine's
    /// moves (JSON), for later scans too small to measure it (--camera).
    #[arg(long, value_name = "FILE")]
    save_camera: Option<PathBuf>,
    /// How the twin camera sees the block: the walls of the block's height in
    /// perspective, lit, or the first twin's flat bands (top edges only), for comparison.
    #[arg(long, value_enum, default_value_t = OpticsArg::Perspective)]
    optics: OpticsArg,
    /// The twin's light: a ring round the lens, or a diffuse dome.
    #[arg(long, value_enum, default_value_t = LightArg::Ring)]
    light: LightArg,
    /// The foil the twin camera sees: aluminium (top edges glint) or aramid (matte).
    #[arg(long, value_enum, default_value_t = SurfaceArg::Aluminium)]
    surface: SurfaceArg,
    #[command(flatten)]
    pose: TwinPoseArgs,
    /// Planner settings (TOML) for the machine section (camera offset, block origin).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Recognition's white top-hat, mm: what is narrower than it stays (walls, double
    /// walls, glue fillets), what is wider (uneven light, the walls' faces) goes. A
    /// narrower one finds matte walls whose faces glow nearly as bright as their edges.
    #[arg(
        long,
        default_value_t = 0.8,
        value_name = "MM",
        allow_negative_numbers = true
    )]
    tophat_mm: f64,
    /// The top-hat whose walls' widths tell double walls from single ones, mm (default:
    /// --tophat-mm).
    #[arg(long, value_name = "MM", allow_negative_numbers = true)]
    width_tophat_mm: Option<f64>,
    #[command(flatten)]
    record: RecordArgs,
}

/// How the twin camera really sits on the head (what a calibration must find; a camera
/// model without that pose maps the block off).
#[derive(Args, Clone, Debug)]
pub struct TwinPoseArgs {
    /// The twin camera's optical axis tilted toward +X and +Y, degrees.
    #[arg(long, value_name = "X,Y", value_parser = parse_tilt, default_value = "0,0", allow_hyphen_values = true)]
    tilt: [f64; 2],
    /// The twin camera's image turned about its axis, degrees (counter-clockwise).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "DEG",
        allow_negative_numbers = true
    )]
    roll: f64,
}

impl From<&TwinPoseArgs> for vision::optics::Pose {
    fn from(a: &TwinPoseArgs) -> Self {
        vision::optics::Pose {
            tilt_x_deg: a.tilt[0],
            tilt_y_deg: a.tilt[1],
            roll_deg: a.roll,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum OpticsArg {
    Perspective,
    Flat,
}

#[derive(Clone, Copy, ValueEnum)]
enum LightArg {
    Ring,
    Diffuse,
}

#[derive(Clone, Copy, ValueEnum)]
enum SurfaceArg {
    Aluminium,
    Aramid,
}

impl From<&ScanArgs> for workflows::scan::ScanRequest {
    fn from(a: &ScanArgs) -> Self {
        use workflows::scan::ScanCamera;
        workflows::scan::ScanRequest {
            camera: match (&a.device, &a.frames) {
                (Some(d), _) => ScanCamera::Device(d.clone()),
                (None, Some(dir)) => ScanCamera::Frames(dir.clone()),
                (None, None) => ScanCamera::Twin,
            },
            port: a.port.clone(),
            baud: a.baud,
            home: a.home,
            block: a.block.clone(),
            region_mm: a.region,
            output: a.output.clone(),
            block_frame: a.block_frame,
            report: a.report,
            picture: a.picture.clone(),
            noise: a.noise,
            seed: a.seed,
            position_error_mm: a.position_error,
            registration: !a.no_registration,
            camera_model: a.camera.clone(),
            save_camera: a.save_camera.clone(),
            twin: {
                use vision::twin::scene::{Light, Optics, Surface};
                workflows::scan::TwinScene {
                    optics: match a.optics {
                        OpticsArg::Perspective => Optics::Perspective,
                        OpticsArg::Flat => Optics::Flat,
                    },
                    light: match a.light {
                        LightArg::Ring => Light::Ring,
                        LightArg::Diffuse => Light::Diffuse,
                    },
                    surface: match a.surface {
                        SurfaceArg::Aluminium => Surface::Aluminium,
                        SurfaceArg::Aramid => Surface::Aramid,
                    },
                    pose: (&a.pose).into(),
                }
            },
            save_frames: a.save_frames.clone(),
            settings: SettingsSource::file(a.settings.clone()),
            record: (&a.record).into(),
            vision: vision::recognise::VisionOptions {
                tophat_mm: a.tophat_mm,
                width_tophat_mm: a.width_tophat_mm,
                ..Default::default()
            },
        }
    }
}

#[derive(Args)]
pub struct CalibrateArgs {
    /// Pictures of the checkerboard taken by the camera (PNG, JPEG, …), at least 3, the
    /// board at different places and angles, reaching the corners of the view.
    #[arg(value_name = "PICTURE")]
    images: Vec<PathBuf>,
    /// Calibrate the twin camera from six views of the board it renders itself (a check
    /// of the procedure: the lens it recovers is compared with the twin's own).
    #[arg(long, conflicts_with = "images")]
    twin: bool,
    /// The twin's lens for --twin: radial distortion k1, k2.
    #[arg(long, default_value_t = -0.08, allow_negative_numbers = true)]
    twin_k1: f64,
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    twin_k2: f64,
    /// Squares of the board, columns × rows (its inner corners are one fewer each way).
    #[arg(long, default_value = "9x7", value_name = "COLSxROWS", value_parser = parse_board)]
    board: [i32; 2],
    /// Side of a square, mm.
    #[arg(long, default_value_t = 4.0)]
    square_mm: f64,
    /// The camera's known intrinsics (JSON: width_px, height_px, px_per_mm, focal_px);
    /// default: honeycut's default camera. Its k1, k2 are what is measured.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Where to write the calibrated camera (JSON, the same fields).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// How far below the block's top face the board lay, mm: 0 on the top face, the
    /// block's height on the table (the camera's scale at the top face follows).
    #[arg(long, default_value_t = 0.0, value_name = "MM")]
    board_depth: f64,
    #[command(flatten)]
    twin_pose: TwinPoseArgs,
}

impl From<&CalibrateArgs> for workflows::scan::CalibrateRequest {
    fn from(a: &CalibrateArgs) -> Self {
        workflows::scan::CalibrateRequest {
            images: a.images.clone(),
            twin_lens: a.twin.then_some([a.twin_k1, a.twin_k2]),
            board: a.board,
            square_mm: a.square_mm,
            camera: a.camera.clone(),
            output: a.output.clone(),
            board_depth_mm: a.board_depth,
            twin_pose: (&a.twin_pose).into(),
        }
    }
}

impl From<ModelArg> for physics::scorer::PlungeModel {
    fn from(m: ModelArg) -> Self {
        use physics::scorer::PlungeModel;
        match m {
            ModelArg::Fast => PlungeModel::Fast,
            ModelArg::Local => PlungeModel::Local,
            ModelArg::Patch => PlungeModel::Patch,
            ModelArg::Held => PlungeModel::Held,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ModelArg {
    /// The scorer's: a linear frame of twelve rings on the hold-down.
    Fast,
    /// Rapier, three rings, coarse (free edge, no hold-down).
    Local,
    /// Rapier, three rings, fine; seconds a cut (free edge, no hold-down).
    Patch,
    /// Rapier in the scorer's conditions: three rings on the hold-down, the far field to
    /// twelve rings condensed onto its edge; seconds a cut.
    Held,
}

#[derive(Args)]
pub struct ScoreArgs {
    /// Block map (.json) the plan was made on.
    #[arg(long)]
    block: PathBuf,
    /// Plan (.json) from `honeycut plan -o`.
    #[arg(long)]
    plan: PathBuf,
    /// How many of the worst cuts to list.
    #[arg(long, default_value_t = 10)]
    worst: usize,
    /// The model each plunge is simulated on.
    #[arg(long, value_enum, default_value = "fast")]
    model: ModelArg,
    /// Also run this many cuts (spread over the plan) on the fast model and on the rapier
    /// patch (on the region both can model), on rapier on the hold-down (its region), and
    /// with twice the rings; report how far apart.
    #[arg(long, default_value_t = 0)]
    compare: usize,
    #[command(flatten)]
    hold_down: HoldDownArgs,
    /// Write every cut's result as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Simulate every cut on the intact block (default: in cutting order, each on the
    /// block as the earlier plunges left it, their walls severed).
    #[arg(long)]
    independent: bool,
    /// Draw one plunge on the fast model (.svg or .png): the walls around it at rest and
    /// displaced, magnified, and the blade. The worst cut unless --picture-cut says which.
    #[arg(long)]
    picture: Option<PathBuf>,
    /// The cut (number in cutting order, from 1) to draw with --picture.
    #[arg(long)]
    picture_cut: Option<usize>,
}

impl From<&ScoreArgs> for workflows::score::ScoreRequest {
    fn from(a: &ScoreArgs) -> Self {
        workflows::score::ScoreRequest {
            block: a.block.clone(),
            plan: a.plan.clone(),
            worst: a.worst,
            model: a.model.into(),
            compare: a.compare,
            hold_down: (&a.hold_down).into(),
            csv: a.csv.clone(),
            independent: a.independent,
            picture: a.picture.clone(),
            picture_cut: a.picture_cut,
        }
    }
}

#[derive(Args)]
pub struct NodeDistanceArgs {
    /// Preset of the generated block.
    #[arg(long, default_value = "regular")]
    preset: scenes::generate::Preset,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Nearest distance from the node, mm.
    #[arg(long, default_value_t = 0.5)]
    from_mm: f64,
    /// Farthest distance, mm.
    #[arg(long, default_value_t = 5.0)]
    to_mm: f64,
    #[arg(long, default_value_t = 0.25)]
    step_mm: f64,
    /// The blade turned from square to the wall, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    turn_deg: f64,
    /// Also run each plunge on rapier on the hold-down (the scorer's conditions, the same
    /// blade faces).
    #[arg(long)]
    rapier: bool,
    #[command(flatten)]
    hold_down: HoldDownArgs,
    /// Write the rows as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write the plot (.svg or .png).
    #[arg(long)]
    plot: Option<PathBuf>,
}

impl From<&NodeDistanceArgs> for workflows::node_distance::NodeDistanceRequest {
    fn from(a: &NodeDistanceArgs) -> Self {
        workflows::node_distance::NodeDistanceRequest {
            preset: a.preset,
            seed: a.seed,
            from_mm: a.from_mm,
            to_mm: a.to_mm,
            step_mm: a.step_mm,
            turn_deg: a.turn_deg,
            rapier: a.rapier,
            hold_down: (&a.hold_down).into(),
            csv: a.csv.clone(),
            plot: a.plot.clone(),
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum CompressModelArg {
    Rapier,
    Linear,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum HingeArg {
    Midpoint,
    Gauss,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum MaterialArg {
    Aluminium,
    Aramid,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum AxisArg {
    /// Along the ribbon.
    L,
    /// Across the ribbon.
    W,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum SidesArg {
    Auto,
    Periodic,
    Free,
}

#[derive(Args)]
pub struct CompressArgs {
    /// Block map (.json); without it, a block generated from --preset (regular: 10 mm
    /// cells of 0.1 mm aluminium).
    #[arg(long)]
    block: Option<PathBuf>,
    /// Preset of the generated block: regular, typical or harsh.
    #[arg(long, default_value = "regular", conflicts_with = "block")]
    preset: scenes::generate::Preset,
    /// Seed of the generated block.
    #[arg(long, default_value_t = 1, conflicts_with = "block")]
    seed: u64,
    /// Foil of the generated block, replacing the preset's.
    #[arg(long, value_enum, conflicts_with = "block")]
    material: Option<MaterialArg>,
    /// Cell size of the generated block (the side of its hexagon), mm.
    #[arg(long, conflicts_with = "block")]
    cell_mm: Option<f64>,
    /// Foil thickness of the generated block, mm.
    #[arg(long, conflicts_with = "block")]
    foil_mm: Option<f64>,
    /// Loading direction: L (along the ribbon) or W (across it).
    #[arg(long, value_enum, ignore_case = true, default_value = "W")]
    axis: AxisArg,
    /// Patch size in cells across the loading axis (with periodic sides, whole periods:
    /// an even number across W loading, whose rows alternate).
    #[arg(long, default_value_t = 2)]
    cells_across: usize,
    /// Patch size in cells along the loading axis.
    #[arg(long, default_value_t = 7)]
    cells_along: usize,
    /// How the patch's sides are held: auto (periodic where the block repeats across the
    /// patch, as a regular block does; else free), periodic (one period of an endless
    /// strip) or free (a test piece cut from the block).
    #[arg(long, value_enum, default_value = "auto")]
    sides: SidesArg,
    /// Bending segments per wall.
    #[arg(long, default_value_t = 1)]
    segments: usize,
    /// Where the hinges sit in the segments: midpoint (one each) or gauss (two each, at
    /// the Gauss points: exact for walls loaded at their ends).
    #[arg(long, value_enum, default_value = "gauss")]
    hinges: HingeArg,
    /// The model: rapier (the multibody patch, its curve) or linear (the linear frame of
    /// the same patch only: fast, for patches far larger than rapier can take).
    #[arg(long, value_enum, default_value = "rapier")]
    model: CompressModelArg,
    /// Largest nominal strain.
    #[arg(long, default_value_t = 0.004)]
    max_strain: f64,
    /// Solver iterations a step (more close the cells' welds and ties better; each costs
    /// a step).
    #[arg(long, default_value_t = 4)]
    solver_iterations: usize,
    /// Steps allowed per load increment to settle.
    #[arg(long, default_value_t = 600)]
    max_steps: usize,
    /// Relative change of the displacement between steps that counts as settled.
    #[arg(long, default_value_t = 2e-5)]
    tolerance: f64,
    /// Write the force–displacement curve as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write the curve as a plot (.svg or .png).
    #[arg(long)]
    plot: Option<PathBuf>,
}

impl From<&CompressArgs> for workflows::compress::CompressRequest {
    fn from(a: &CompressArgs) -> Self {
        use physics::compress::Axis;
        workflows::compress::CompressRequest {
            block: a.block.clone(),
            preset: a.preset,
            seed: a.seed,
            material: a.material.map(|m| match m {
                MaterialArg::Aluminium => scenes::block::Material::Aluminium,
                MaterialArg::Aramid => scenes::block::Material::Aramid,
            }),
            cell_mm: a.cell_mm,
            foil_mm: a.foil_mm,
            axis: match a.axis {
                AxisArg::L => Axis::L,
                AxisArg::W => Axis::W,
            },
            cells_across: a.cells_across,
            cells_along: a.cells_along,
            sides: match a.sides {
                SidesArg::Auto => physics::compress::Sides::Auto,
                SidesArg::Periodic => physics::compress::Sides::Periodic,
                SidesArg::Free => physics::compress::Sides::Free,
            },
            segments: a.segments,
            hinges: match a.hinges {
                HingeArg::Midpoint => physics::network::HingeRule::Midpoint,
                HingeArg::Gauss => physics::network::HingeRule::Gauss,
            },
            max_strain: a.max_strain,
            solver_iterations: a.solver_iterations,
            max_steps: a.max_steps,
            tolerance: a.tolerance,
            model: match a.model {
                CompressModelArg::Rapier => physics::compress::CompressionModel::Rapier,
                CompressModelArg::Linear => physics::compress::CompressionModel::Linear,
            },
            csv: a.csv.clone(),
            plot: a.plot.clone(),
        }
    }
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("{s:?}: give the shard as I/N, e.g. 0/4"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("{v:?} is not a count"))
    };
    let (i, n) = (num(i)?, num(n)?);
    if n == 0 || i >= n {
        return Err(format!("{s:?}: give I/N with 0 ≤ I < N"));
    }
    Ok((i, n))
}

/// What a study runs (shared by `validate` and `sweep`).
#[derive(Args)]
pub struct StudyArgs {
    /// A part to plan (.dxf, .svg, .json or builtin:NAME); repeat for several.
    #[arg(long = "pattern")]
    patterns: Vec<String>,
    /// A block preset (regular, typical, harsh); repeat for several [default: typical, when
    /// no --params or --block is given]
    #[arg(long = "preset")]
    presets: Vec<scenes::generate::Preset>,
    /// The user's own core: a JSON file of generator parameters (as `generate --params`;
    /// `generate --print-params` shows every field), run like a preset; repeat for several.
    #[arg(long = "params", value_name = "FILE")]
    params: Vec<PathBuf>,
    /// A recorded block map (a scanned or generated block, .json), one run per pattern;
    /// repeat for several. With --plan: the map the plan was made on.
    #[arg(long = "block", value_name = "FILE")]
    blocks: Vec<PathBuf>,
    /// Blocks per pattern and preset (or parameter file).
    #[arg(long, default_value_t = 10)]
    seeds: usize,
    /// Trials of each plan's Monte Carlo over the error budget (0: none).
    #[arg(long, default_value_t = workflows::validate::DEFAULT_TRIALS)]
    trials: usize,
    /// The twin cuts where the machine's errors put each cut (position and knife angle
    /// drawn from the error budget, the run's seed): the checker, the physics and the twin
    /// meet the cuts where they land.
    #[arg(long)]
    machine_error: bool,
    /// The study's seed (every block's seed derives from it and the run's index).
    #[arg(long, default_value_t = 1)]
    study_seed: u64,
    /// Block size WIDTHxHEIGHT in mm.
    #[arg(long, default_value = "1000x800", value_parser = parse_size)]
    size: [f64; 2],
    /// Planner settings (TOML).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Override any setting (see `honeycut plan --set`); with `sweep`, one of them is a
    /// range FROM:TO:STEP or a list V1,V2,… of values to sweep.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// Folder for the rows (runs.jsonl) and the summary (summary.json).
    #[arg(long, default_value = "study")]
    out: PathBuf,
    /// Scan each block with the twin camera and plan on the recognised map (checked, scored
    /// and cut on the true block); slower: the scan is most of a run.
    #[arg(long)]
    scan: bool,
}

impl StudyArgs {
    fn request(&self, set: Vec<String>) -> workflows::validate::StudyRequest {
        let presets = if self.presets.is_empty() && self.params.is_empty() && self.blocks.is_empty()
        {
            vec![scenes::generate::Preset::Typical]
        } else {
            self.presets.clone()
        };
        workflows::validate::StudyRequest {
            patterns: self.patterns.clone(),
            presets,
            params: self.params.clone(),
            blocks: self.blocks.clone(),
            seeds: self.seeds,
            trials: self.trials,
            machine_error: self.machine_error,
            study_seed: self.study_seed,
            size_mm: self.size,
            settings: SettingsSource {
                file: self.settings.clone(),
                set,
            },
            out: self.out.clone(),
            scan: self.scan,
            ..Default::default()
        }
    }
}

#[derive(Args)]
pub struct ValidateArgs {
    #[command(flatten)]
    study: StudyArgs,
    /// Run the one block of this seed (a failing run's reproduction).
    #[arg(long)]
    block_seed: Option<u64>,
    /// Run only this share of the study, I/N (its own rows file; `honeycut merge` joins them).
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Finish a stopped study in --out, keeping its finished runs.
    #[arg(long)]
    resume: bool,
    /// Instead of a study: the Monte Carlo of this plan on --block (a scanned map).
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// The scan's node error RMS, mm, as `scan --report` prints it [default: the plan's
    /// budget.scan_node_rms_mm, 0.0102]
    #[arg(long)]
    node_error: Option<f64>,
    /// The share of walls the scan misses (1 − recall).
    #[arg(long, default_value_t = 0.0)]
    miss_rate: f64,
    /// The knife's width tolerance, ± mm [default: the plan's budget.knife_width_tolerance_mm, 0.05]
    #[arg(long)]
    width_tolerance: Option<f64>,
    /// Go only when no cut goes wrong in more than this share of trials … [default: the
    /// plan's budget.max_cut_risk, 0.01]
    #[arg(long)]
    max_cut_risk: Option<f64>,
    /// … and no more than this share of jobs has a cut that goes wrong [default: the
    /// plan's budget.max_job_risk, 0.05]
    #[arg(long)]
    max_job_risk: Option<f64>,
    /// The plan drawn with its cuts at risk ringed (.svg or .png).
    #[arg(long)]
    picture: Option<PathBuf>,
}

impl ValidateArgs {
    /// The plan's Monte Carlo this asks for (with --plan).
    pub fn plan_risk(&self) -> Result<workflows::risk::PlanRiskRequest> {
        let (Some(plan), [block]) = (&self.plan, &self.study.blocks[..]) else {
            bail!("--plan needs the one block map it was made on: --block scanned.json");
        };
        Ok(workflows::risk::PlanRiskRequest {
            plan: plan.clone().into(),
            block: block.clone().into(),
            trials: self.study.trials,
            seed: self.study.study_seed,
            node_error_mm: self.node_error,
            wall_miss_rate: self.miss_rate,
            knife_width_tolerance_mm: self.width_tolerance,
            max_cut_risk: self.max_cut_risk,
            max_job_risk: self.max_job_risk,
            picture: self.picture.clone(),
        })
    }
}

impl From<&ValidateArgs> for workflows::validate::StudyRequest {
    fn from(a: &ValidateArgs) -> Self {
        workflows::validate::StudyRequest {
            block_seed: a.block_seed,
            shard: a.shard,
            resume: a.resume,
            ..a.study.request(a.study.set.clone())
        }
    }
}

#[derive(Args)]
pub struct SweepArgs {
    #[command(flatten)]
    study: StudyArgs,
}

impl TryFrom<&SweepArgs> for workflows::sweep::SweepRequest {
    type Error = anyhow::Error;
    fn try_from(a: &SweepArgs) -> Result<Self> {
        let (swept, fixed): (Vec<&String>, Vec<&String>) = a.study.set.iter().partition(|s| {
            // A TOML array (`machine.travel_mm=[1500,1200]`) is a fixed value.
            s.split_once('=').is_some_and(|(_, v)| {
                !v.trim_start().starts_with('[') && (v.contains(':') || v.contains(','))
            })
        });
        if swept.is_empty() || swept.len() > 2 {
            bail!(
                "give one or two settings to sweep as --set section.key=FROM:TO:STEP (or =V1,V2,…); got {}",
                swept.len()
            );
        }
        let (setting, values) = workflows::sweep::parse_sweep(swept[0])?;
        let second = swept
            .get(1)
            .map(|s| workflows::sweep::parse_sweep(s).map_err(anyhow::Error::from))
            .transpose()?;
        Ok(workflows::sweep::SweepRequest {
            study: a.study.request(fixed.into_iter().cloned().collect()),
            setting,
            values,
            second,
        })
    }
}

#[derive(Args)]
pub struct MergeArgs {
    /// The shards' rows files (runs.shard-I-of-N.jsonl).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Folder for the merged study.
    #[arg(long, default_value = "study")]
    pub out: PathBuf,
}

/// `honeycut console`.
#[derive(Args)]
pub struct ConsoleArgs {
    /// Folder for the session's files (blocks, plans, programs, journals, recordings).
    #[arg(long, default_value = "console-session")]
    pub dir: PathBuf,
    /// A block map to load at start (default: a generated block).
    #[arg(long)]
    pub block: Option<PathBuf>,
    /// The part: a file (.dxf, .svg, .json) or builtin:NAME.
    #[arg(long, default_value = "builtin:panel_rounded")]
    pub pattern: String,
    /// Seed of the generated block.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Load, plan, validate and simulate by itself, then play the simulation.
    #[arg(long)]
    pub auto: bool,
    /// Close the window this many seconds after it is ready (see --ready-file).
    #[arg(long)]
    pub quit_after: Option<f64>,
    /// Write this file once the window is ready: drawn, and with --auto the simulation
    /// playing (for scripts that photograph it).
    #[arg(long)]
    pub ready_file: Option<PathBuf>,
}

impl From<&ConsoleArgs> for console::ConsoleOptions {
    fn from(a: &ConsoleArgs) -> Self {
        console::ConsoleOptions {
            dir: a.dir.clone(),
            seed: a.seed,
            block: a.block.clone(),
            pattern: a.pattern.clone(),
            auto: a.auto,
            quit_after_s: a.quit_after,
            ready_file: a.ready_file.clone(),
        }
    }
}
