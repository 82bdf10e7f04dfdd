//! The machine subcommands: `run` (the twin or a serial controller, with journal and
//! resume), `twin-serve` (the twin behind a pty) and the recording side of `simulate`.

use crate::output::Output;
use anyhow::{bail, Context, Result};
use clap::Args;
use driver::emulator::{Controller, ControllerConfig, Faults};
use driver::job::Job;
use driver::journal::Journal;
use driver::machine::Machine;
use driver::record::{Recorder, Sink};
use driver::runner::{self, Progress, RunError, RunOptions};
use driver::serial::{SerialConfig, SerialMachine};
use driver::twin::TwinMachine;
use scenes::Block;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

fn parse_pair(s: &str) -> Result<(usize, u16), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("{s:?}: give LINE:CODE, e.g. 120:20"))?;
    Ok((
        a.trim()
            .parse()
            .map_err(|_| format!("{a:?} is not a line number"))?,
        b.trim()
            .parse()
            .map_err(|_| format!("{b:?} is not a code"))?,
    ))
}

/// Faults to inject into the twin (each once; lines count G-code lines received).
#[derive(Args, Clone, Default)]
pub struct FaultArgs {
    /// Drop the connection after this many lines.
    #[arg(long, value_name = "N")]
    drop_after: Option<usize>,
    /// Answer error:CODE to line LINE (grblHAL then fails every later line until reset).
    #[arg(long, value_name = "LINE:CODE", value_parser = parse_pair)]
    error_on_line: Option<(usize, u16)>,
    /// Raise ALARM:CODE on line LINE.
    #[arg(long, value_name = "LINE:CODE", value_parser = parse_pair)]
    alarm_on_line: Option<(usize, u16)>,
    /// Garble the reply to this line.
    #[arg(long, value_name = "LINE")]
    garble_line: Option<usize>,
    /// Hang after this many lines (until a soft reset).
    #[arg(long, value_name = "N")]
    stall_after: Option<usize>,
}

impl FaultArgs {
    fn faults(&self) -> Faults {
        Faults {
            drop_after_lines: self.drop_after,
            error_on_line: self.error_on_line,
            alarm_on_line: self.alarm_on_line,
            garble_reply_to_line: self.garble_line,
            stall_after_lines: self.stall_after,
        }
    }
}

/// Where results stream.
#[derive(Args, Clone, Default)]
pub struct RecordArgs {
    /// Stream to a Rerun viewer (spawns `rerun` from PATH, or uses the one running).
    #[arg(long)]
    pub rerun: bool,
    /// Stream to the Rerun viewer at this gRPC URL instead of spawning one.
    #[arg(long, value_name = "URL")]
    pub rerun_url: Option<String>,
    /// Save a Rerun recording (.rrd); view with `rerun FILE` (pip install rerun-sdk==0.36.3).
    #[arg(long, value_name = "FILE")]
    pub save: Option<PathBuf>,
}

impl RecordArgs {
    fn recorder(&self, m: &planner::settings::MachineSettings) -> Result<Option<Recorder>> {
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

#[derive(Args)]
pub struct RunArgs {
    /// Run on the machine twin, in process.
    #[arg(long, conflicts_with = "port", required_unless_present_any = ["port"])]
    twin: bool,
    /// Run on a GRBL/grblHAL controller on this serial port (or a `twin-serve` link).
    #[arg(long, value_name = "DEVICE")]
    port: Option<String>,
    /// Baud rate of the serial port.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// The program (from `honeycut plan --gcode`); with --resume, defaults to the
    /// journal's.
    #[arg(long, required_unless_present = "resume")]
    gcode: Option<PathBuf>,
    /// Finish a stopped job from its journal.
    #[arg(long, value_name = "JOURNAL")]
    resume: Option<PathBuf>,
    /// Where the journal goes (default: beside the program, PROGRAM.journal.json).
    #[arg(long)]
    journal: Option<PathBuf>,
    /// Planner settings (TOML) for the machine section (knife offset, block origin, Z).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Home before starting even when the controller is not locked.
    #[arg(long)]
    home: bool,
    /// Twin: machine seconds per wall second (1 = real time; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Twin: the block being cut (its walls are severed by the plunges; drawn in Rerun).
    #[arg(long)]
    block: Option<PathBuf>,
    /// The plan the program came from (drawn in Rerun).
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

fn machine_settings(p: &Option<PathBuf>) -> Result<planner::settings::MachineSettings> {
    Ok(match p {
        Some(p) => planner::Settings::load(p)?.machine,
        None => planner::Settings::default().machine,
    })
}

fn load_block(p: &Option<PathBuf>) -> Result<Option<Block>> {
    p.as_ref()
        .map(|p| Block::load(p).with_context(|| format!("{}: cannot load the block", p.display())))
        .transpose()
}

fn twin_controller(
    m: &planner::settings::MachineSettings,
    block: Option<Block>,
    faults: Faults,
) -> Controller {
    let mut cfg = ControllerConfig::new(m);
    cfg.block = block;
    Controller::new(cfg, faults)
}

#[derive(Serialize)]
struct RunSummary {
    #[serde(flatten)]
    report: runner::RunReport,
    plunges_on_twin: Option<usize>,
    severed_walls: Option<usize>,
    machine_time_s: Option<f64>,
    recording: Option<PathBuf>,
}

pub fn run(a: &RunArgs, out: &Output) -> Result<()> {
    let m = machine_settings(&a.settings)?;
    let journal_in = a.resume.as_ref().map(|p| Journal::load(p)).transpose()?;
    let gcode = match (&a.gcode, &journal_in) {
        (Some(g), _) => g.clone(),
        (None, Some(j)) => PathBuf::from(&j.program),
        (None, None) => bail!("give --gcode (or --resume JOURNAL)"),
    };
    let text = std::fs::read_to_string(&gcode)
        .with_context(|| format!("{}: cannot read the program", gcode.display()))?;
    let motion = sim::machine::MotionSettings::for_machine(&m);
    let job = Job::parse(&gcode.to_string_lossy(), &text, &motion, [0.0; 4])?;
    let journal_path = a
        .journal
        .clone()
        .or_else(|| a.resume.clone())
        .unwrap_or_else(|| {
            let mut p = gcode.clone().into_os_string();
            p.push(".journal.json");
            PathBuf::from(p)
        });
    let opts = RunOptions {
        journal: journal_path,
        machine: m.clone(),
        home_first: a.home,
    };
    let block = load_block(&a.block)?;
    let rec = a.record.recorder(&m)?;
    if let Some(r) = &rec {
        if let Some(b) = &block {
            r.block(b)?;
        }
        if let Some(p) = &a.plan {
            r.plan(&planner::plan::Plan::load(p)?)?;
        }
    }
    let mut twin = None;
    let mut serial;
    let machine: &mut dyn Machine = if a.twin {
        let mut t = TwinMachine::new(twin_controller(&m, block, a.faults.faults()));
        t.speed = if a.speed > 0.0 {
            a.speed
        } else {
            f64::INFINITY
        };
        t.watchdog_s = a.watchdog;
        twin.insert(t)
    } else {
        if a.faults.faults().any() {
            bail!("faults are injected into the twin: give them to `honeycut twin-serve`");
        }
        let mut cfg = SerialConfig::new(a.port.as_deref().unwrap_or_default());
        cfg.baud = a.baud;
        cfg.watchdog_s = a.watchdog;
        serial = SerialMachine::new(cfg);
        &mut serial
    };
    let bar = out.bar(job.cuts.len() as u64, "cutting");
    let mut on_progress = |p: &Progress| {
        bar.set_position(p.cuts_done as u64);
        if let (Some(r), Some(s)) = (&rec, &p.status) {
            let _ = r.head(s.time_s, s.mpos, s.feed);
            let _ = r.cuts_done(s.time_s, p.cuts_done);
        }
    };
    let result = match &a.resume {
        Some(j) => runner::resume_job(machine, &job, j, &opts, &mut on_progress),
        None => runner::run_job(machine, &job, &opts, &mut on_progress),
    };
    bar.finish_and_clear();
    let twin_state = twin.as_ref().map(|t| {
        let c = t.controller();
        (c.plunges().to_vec(), c.severed_walls().len(), c.time_s())
    });
    if let (Some(r), Some((plunges, _, t))) = (&rec, &twin_state) {
        let pts: Vec<_> = plunges.iter().map(|p| p.knife_in_block).collect();
        let _ = r.plunges(*t, &pts);
    }
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            if let Some(r) = &rec {
                let _ = r.text(0.0, "ERROR", &e.to_string());
                r.flush();
            }
            return Err(stop_error(e));
        }
    };
    if let Some(r) = &rec {
        r.flush();
    }
    let summary = RunSummary {
        plunges_on_twin: twin_state.as_ref().map(|t| t.0.len()),
        severed_walls: twin_state.as_ref().map(|t| t.1),
        machine_time_s: twin_state.as_ref().map(|t| t.2),
        recording: a.record.save.clone(),
        report,
    };
    out.report(&summary, || {
        let r = &summary.report;
        let mut t = format!(
            "{}: {} of {} cuts done{} in {:.1} s{}\n  journal {}\n",
            r.machine,
            r.cuts_done,
            r.cuts_total,
            r.resumed_after
                .map(|k| format!(" (resumed after cut {k})"))
                .unwrap_or_default(),
            r.wall_s,
            if r.homed { ", homed first" } else { "" },
            r.journal.display()
        );
        if let (Some(p), Some(tm)) = (summary.plunges_on_twin, summary.machine_time_s) {
            t += &format!("  twin: {p} plunges in {tm:.1} s of machine time");
            if let Some(s) = summary.severed_walls {
                t += &format!(", {s} walls severed");
            }
            t.push('\n');
        }
        if let Some(p) = &summary.recording {
            t += &format!(
                "  recording {} (view: rerun {})\n",
                p.display(),
                p.display()
            );
        }
        t
    })
}

fn stop_error(e: RunError) -> anyhow::Error {
    anyhow::Error::new(e)
}

#[derive(Args)]
pub struct TwinServeArgs {
    /// The path senders open (a symbolic link to the pty device), e.g. /tmp/honeycut-tty.
    #[arg(long)]
    link: PathBuf,
    /// Emulated baud rate (0: no limit).
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Machine seconds per wall second (1 = real time; 0 = motion takes no time).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Planner settings (TOML) for the machine section.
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
    /// Stop serving after this many seconds (default: until interrupted).
    #[arg(long, value_name = "SECONDS")]
    serve_for: Option<f64>,
    #[command(flatten)]
    faults: FaultArgs,
}

pub fn twin_serve(a: &TwinServeArgs, out: &Output) -> Result<()> {
    let m = machine_settings(&a.settings)?;
    let mut cfg = ControllerConfig::new(&m);
    cfg.block = load_block(&a.block)?;
    cfg.rx_buffer_bytes = a.rx_buffer.max(16);
    cfg.homing_required = !a.no_homing_lock;
    let ctl = Controller::new(cfg, a.faults.faults());
    let stop = Arc::new(AtomicBool::new(false));
    let state = Arc::new(Mutex::new(driver::pty::ServeState::default()));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot catch Ctrl-C")?;
    }
    if let Some(s) = a.serve_for {
        let stop = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs_f64(s.max(0.0)));
            stop.store(true, Ordering::Relaxed);
        });
    }
    let serve = driver::pty::ServeConfig {
        link: a.link.clone(),
        baud: a.baud,
        speed: if a.speed > 0.0 {
            a.speed
        } else {
            f64::INFINITY
        },
        replug_after_s: 1.0,
    };
    if !out.json {
        eprintln!(
            "twin-serve: grblHAL twin on {} ({} baud, {}× real time); Ctrl-C stops",
            a.link.display(),
            a.baud,
            if a.speed > 0.0 {
                a.speed.to_string()
            } else {
                "∞".into()
            }
        );
    }
    driver::pty::TwinServer::run_until(serve, ctl, stop, state.clone())?;
    let s = state.lock().map(|s| s.clone()).unwrap_or_default();
    #[derive(Serialize)]
    struct R {
        lines: usize,
        bytes_in: usize,
        bytes_out: usize,
        overflows: usize,
        plunges: usize,
        severed_walls: usize,
        drops: usize,
        machine_time_s: f64,
    }
    let r = R {
        lines: s.lines,
        bytes_in: s.bytes_in,
        bytes_out: s.bytes_out,
        overflows: s.overflows,
        plunges: s.plunges.len(),
        severed_walls: s.severed_walls.len(),
        drops: s.drops,
        machine_time_s: s.machine_time_s,
    };
    out.report(&r, || {
        format!(
            "twin-serve: {} lines ({} bytes in, {} out), {} plunges, {} walls severed, {:.1} s of machine time{}\n",
            r.lines,
            r.bytes_in,
            r.bytes_out,
            r.plunges,
            r.severed_walls,
            r.machine_time_s,
            if r.overflows > 0 {
                format!(", {} receive-buffer OVERFLOWS", r.overflows)
            } else {
                String::new()
            }
        )
    })
}

/// What `simulate` records.
pub struct Recording<'a> {
    pub gcode: &'a Path,
    pub text: &'a str,
    pub machine: &'a planner::settings::MachineSettings,
    pub block: Option<Block>,
    pub plan: Option<&'a planner::plan::Plan>,
    /// Damage scores (`honeycut score --csv`).
    pub scores: Option<&'a Path>,
    /// The twin run's journal.
    pub journal: &'a Path,
}

/// `simulate --save/--rerun`: the program through the job runner on the twin, as fast
/// as possible, recorded on the machine-time timeline. Returns (cuts done, the walls of
/// the block severed).
pub fn record_simulation(
    r: Recording<'_>,
    record: &RecordArgs,
) -> Result<Option<(usize, std::collections::BTreeSet<usize>)>> {
    let Recording {
        gcode,
        text,
        machine: m,
        block,
        plan,
        scores,
        journal,
    } = r;
    let Some(rec) = record.recorder(m)? else {
        return Ok(None);
    };
    if let Some(p) = scores {
        for (cut, damage) in read_damage(p)? {
            rec.damage(cut, damage)?;
        }
    }
    if let Some(b) = &block {
        rec.block(b)?;
    }
    if let Some(p) = plan {
        rec.plan(p)?;
    }
    let motion = sim::machine::MotionSettings::for_machine(m);
    let job = Job::parse(&gcode.to_string_lossy(), text, &motion, [0.0; 4])?;
    let mut twin = TwinMachine::new(twin_controller(m, block, Faults::default()));
    let opts = RunOptions {
        journal: journal.to_path_buf(),
        machine: m.clone(),
        home_first: false,
    };
    let mut on_progress = |p: &Progress| {
        if let Some(s) = &p.status {
            let _ = rec.head(s.time_s, s.mpos, s.feed);
            let _ = rec.cuts_done(s.time_s, p.cuts_done);
        }
    };
    let report = runner::run_job(&mut twin, &job, &opts, &mut on_progress)?;
    let c = twin.controller();
    let pts: Vec<_> = c.plunges().iter().map(|p| p.knife_in_block).collect();
    rec.plunges(c.time_s(), &pts)?;
    rec.text(
        c.time_s(),
        "INFO",
        &format!("{} cuts done", report.cuts_done),
    )?;
    rec.flush();
    Ok(Some((report.cuts_done, c.severed_walls().clone())))
}

/// The damage column of a `honeycut score --csv` file: (cut, damage) where simulated.
fn read_damage(path: &Path) -> Result<Vec<(usize, f64)>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the scores", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header.iter().position(|h| h.trim() == name).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: no {name:?} column (expected the CSV of `honeycut score --csv`)",
                path.display()
            )
        })
    };
    let (c_cut, c_damage) = (col("cut")?, col("damage")?);
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let cut = f
            .get(c_cut)
            .and_then(|v| v.trim().parse::<usize>().ok())
            .ok_or_else(|| anyhow::anyhow!("{}: line {}: no cut number", path.display(), i + 2))?;
        if let Some(d) = f.get(c_damage).and_then(|v| v.trim().parse::<f64>().ok()) {
            if d.is_finite() {
                out.push((cut, d));
            }
        }
    }
    Ok(out)
}

#[derive(clap::Args)]
pub struct ScanArgs {
    /// Scan with the twin camera (it sees --block, placed at the machine's block origin).
    #[arg(long, conflicts_with = "device", required_unless_present = "device")]
    pub twin: bool,
    /// Scan with a real camera: a V4L2 device (/dev/video0, or its number), moved by the
    /// controller on --port.
    #[arg(long, value_name = "DEVICE")]
    pub device: Option<String>,
    /// Move the camera with a GRBL-family controller on this serial port (default: the
    /// machine twin in process).
    #[arg(long)]
    pub port: Option<String>,
    /// Baud rate of --port.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// The block the twin camera looks at (and the truth for --report).
    #[arg(long)]
    pub block: Option<PathBuf>,
    /// Region to scan, block frame, mm: X0,Y0,X1,Y1 (default: the whole block).
    #[arg(long, value_name = "X0,Y0,X1,Y1")]
    pub region: Option<String>,
    /// Where to write the recognised block map (JSON, machine coordinates unless --block-frame).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Write the map in the block frame (machine coordinates less machine.block_origin_mm),
    /// the frame `honeycut plan` works in with the same settings.
    #[arg(long)]
    pub block_frame: bool,
    /// Compare with the block (node error, wall recall and precision, double walls).
    #[arg(long)]
    pub report: bool,
    /// A picture (.png) of the panorama with what was recognised drawn over it (with
    /// --report also the walls missed, magenta, and the walls that are not there, orange).
    #[arg(long, value_name = "FILE.png")]
    pub picture: Option<PathBuf>,
    /// Sensor noise of the twin camera, grey levels.
    #[arg(long, default_value_t = 4.0)]
    pub noise: f64,
    /// Seed of the twin camera's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The twin machine's positioning error at each frame, mm (standard deviation per
    /// axis): the registration of the frames absorbs it.
    #[arg(long, default_value_t = 0.0, value_name = "MM")]
    pub position_error: f64,
    /// Place the frames by the commanded positions alone (no registration).
    #[arg(long)]
    pub no_registration: bool,
    /// The camera (JSON from `honeycut calibrate`): the twin camera is one like it.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Planner settings (TOML) for the machine section (camera offset, block origin).
    #[arg(long)]
    pub settings: Option<PathBuf>,
    #[command(flatten)]
    pub record: RecordArgs,
}

/// What `honeycut scan` found (printed, or as JSON).
#[derive(Serialize)]
pub struct ScanReport {
    pub frames: usize,
    pub seconds: f64,
    pub area_mm2: f64,
    pub nodes: usize,
    pub walls: usize,
    pub double_walls: usize,
    pub unknown_regions: usize,
    /// Frames left out as out of focus.
    pub out_of_focus_frames: Vec<usize>,
    /// Frame pairs registered by phase correlation, the largest correction and what the
    /// fit leaves, mm.
    pub registered_pairs: usize,
    pub largest_correction_mm: f64,
    pub registration_residual_mm: f64,
    pub accuracy: Option<driver::scan::Accuracy>,
    pub output: Option<PathBuf>,
    pub frame: &'static str,
    pub picture: Option<PathBuf>,
}

impl ScanReport {
    pub fn text(&self, what: &str) -> String {
        let mut t = format!(
            "scanned {:.0} mm² of {what}: {} frames in {:.1} s; {} nodes, {} walls ({} double), {} unknown region(s)\n",
            self.area_mm2,
            self.frames,
            self.seconds,
            self.nodes,
            self.walls,
            self.double_walls,
            self.unknown_regions
        );
        if self.registered_pairs > 0 {
            t += &format!(
                "  frames registered: {} overlapping pairs by phase correlation, corrections up to {:.4} mm, residual {:.4} mm\n",
                self.registered_pairs, self.largest_correction_mm, self.registration_residual_mm
            );
        }
        if !self.out_of_focus_frames.is_empty() {
            t += &format!(
                "  out of focus, left out: frame(s) {:?} (their area is unknown unless a neighbour saw it)\n",
                self.out_of_focus_frames
            );
        }
        if let Some(acc) = &self.accuracy {
            t += &format!(
                "  against the block: node error RMS {:.4} mm, p99 {:.4} mm, max {:.4} mm ({} of {} junctions found)\n  walls: recall {:.2} %, precision {:.2} %; single/double right {:.2} %\n",
                acc.node_rms_mm,
                acc.node_p99_mm,
                acc.node_max_mm,
                acc.matched_nodes,
                acc.truth_nodes,
                100.0 * acc.wall_recall,
                100.0 * acc.wall_precision,
                100.0 * acc.double_accuracy
            );
        }
        if let Some(p) = &self.output {
            t += &format!("wrote {} ({})\n", p.display(), self.frame);
        }
        if let Some(p) = &self.picture {
            t += &format!("wrote {} (panorama and detections)\n", p.display());
        }
        t
    }
}

pub fn scan(a: &ScanArgs, out: &Output) -> Result<()> {
    let r = run_scan(a, out)?;
    let what = match (&a.device, &a.block) {
        (Some(d), _) => format!("the block under camera {d}"),
        (None, Some(b)) => format!("{} with the twin camera", b.display()),
        (None, None) => "the block".into(),
    };
    out.report(&r, || r.text(&what))
}

/// The scan of `honeycut scan` (also the demo's).
pub fn run_scan(a: &ScanArgs, out: &Output) -> Result<ScanReport> {
    use driver::scan::camera::{CameraModel, Imaging, TwinCamera};
    use driver::scan::{accuracy, positions_covering, to_block, ScanOptions};
    use scenes::geom::Vec2;
    let m = machine_settings(&a.settings)?;
    let block = a.block.as_ref().map(|p| Block::load(p)).transpose()?;
    if a.twin && block.is_none() {
        bail!("--twin: give the block the twin camera looks at (--block block.json)");
    }
    if a.report && block.is_none() {
        bail!("--report compares with the block: give it (--block block.json)");
    }
    if a.device.is_some() && a.port.is_none() {
        bail!(
            "--device: a real camera is carried by the real machine; give its controller's --port"
        );
    }
    let origin = Vec2::new(m.block_origin_mm[0], m.block_origin_mm[1]);
    let (lo, hi) = match &a.region {
        Some(r) => {
            let v: Vec<f64> = r
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--region {r:?}: give X0,Y0,X1,Y1 in mm"))?;
            if v.len() != 4 || v[2] <= v[0] || v[3] <= v[1] {
                bail!("--region {r:?}: give X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0");
            }
            (Vec2::new(v[0], v[1]), Vec2::new(v[2], v[3]))
        }
        None => match &block {
            Some(b) => scenes::geom::bounding_box(b.outline.iter().copied())
                .ok_or_else(|| anyhow::anyhow!("the block has no outline"))?,
            None => bail!("--region X0,Y0,X1,Y1: where to scan (block frame, mm)"),
        },
    };
    if let Some(p) = &a.picture {
        if p.extension().and_then(|e| e.to_str()) != Some("png") {
            bail!(
                "--picture {}: the panorama is written as PNG; name it .png",
                p.display()
            );
        }
    }
    let imaging = Imaging {
        noise: a.noise,
        seed: a.seed,
        ..Imaging::default()
    };
    let model = match &a.camera {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?;
            let m: CameraModel = serde_json::from_str(&text).with_context(|| {
                format!(
                    "{}: not a camera (JSON from `honeycut calibrate`)",
                    p.display()
                )
            })?;
            if !(m.px_per_mm > 0.0 && m.focal_px > 0.0 && m.width_px >= 64 && m.height_px >= 64) {
                bail!(
                    "{}: the camera needs px_per_mm and focal_px > 0 and at least 64 × 64 px",
                    p.display()
                );
            }
            m
        }
        None => CameraModel::default(),
    };
    if !(a.position_error >= 0.0 && a.position_error <= 1.0) {
        bail!(
            "--position-error {}: give a standard deviation from 0 to 1 mm",
            a.position_error
        );
    }
    let mut camera: Box<dyn driver::scan::camera::Camera> = match (&a.device, &block) {
        (Some(device), _) => Box::new(driver::scan::camera::RealCamera::open(device, model)?),
        (None, Some(b)) => {
            let mut c = TwinCamera::new(b, origin, model, imaging);
            c.position_error_mm = a.position_error;
            Box::new(c)
        }
        (None, None) => bail!("give --twin --block block.json, or --device and --port"),
    };
    let opts = ScanOptions {
        ribbon_deg: block.as_ref().map_or(0.0, |b| b.ribbon_deg),
        registration: (!a.no_registration).then(Default::default),
        ..ScanOptions::default()
    };
    let positions = positions_covering(lo + origin, hi + origin, camera.model(), &opts);
    // The head carries the camera over each position through the Machine trait: the
    // machine twin in process, or the controller on --port.
    let mut twin;
    let mut serial;
    let machine: &mut dyn Machine = match &a.port {
        Some(port) => {
            let mut cfg = SerialConfig::new(port);
            cfg.baud = a.baud;
            serial = SerialMachine::new(cfg);
            &mut serial
        }
        None => {
            twin = TwinMachine::new(twin_controller(&m, None, Faults::default()));
            &mut twin
        }
    };
    machine.connect()?;
    machine.home()?;
    let mut mover = |centre: Vec2| -> Result<(), driver::MachineError> {
        let head = planner::gcode::head_for_camera(centre, 0.0, &m);
        machine.command(&format!(
            "G0 X{:.4} Y{:.4} Z{:.3} A0",
            head.x, head.y, m.safe_z_mm
        ))
    };
    let rec = a.record.recorder(&m)?;
    if let (Some(r), Some(b)) = (&rec, &block) {
        r.block(b)?;
    }
    let model = camera.model().clone();
    let mut panorama = match &a.picture {
        Some(_) => {
            let half = model.view_mm() * 0.5;
            let (plo, phi) = (
                positions
                    .iter()
                    .fold(Vec2::new(f64::INFINITY, f64::INFINITY), |l, p| {
                        Vec2::new(l.x.min(p.x), l.y.min(p.y))
                    })
                    - half,
                positions
                    .iter()
                    .fold(Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY), |l, p| {
                        Vec2::new(l.x.max(p.x), l.y.max(p.y))
                    })
                    + half,
            );
            // At most ~3000 px across (a large scan's picture stays a few MB).
            let ppm = (3000.0 / (phi.x - plo.x).max(phi.y - plo.y)).clamp(1.0, 10.0);
            Some(driver::scan::panorama::Panorama::new(plo, phi, ppm)?)
        }
        None => None,
    };
    let mut picture_error = None;
    let bar = out.bar(positions.len() as u64, "scanning");
    let t = std::time::Instant::now();
    let map = driver::scan::scan_watched(
        camera.as_mut(),
        &positions,
        &opts,
        Some(&mut mover),
        &mut |done, _| bar.set_position(done as u64),
        &mut |f, centre, image, det| {
            if let Some(r) = &rec {
                let px: Vec<Vec2> = det.nodes.iter().map(|n| model.distort(n.px)).collect();
                let _ = r.camera_frame(f, image.width, image.height, &image.data, &px);
            }
            if let Some(p) = panorama.as_mut() {
                if let Err(e) = p.add(image, &model, centre) {
                    picture_error.get_or_insert(e);
                }
            }
        },
    )?;
    if let Some(e) = picture_error {
        return Err(e.into());
    }
    if let Some(r) = &rec {
        let walls: Vec<(usize, usize, bool)> = map.walls.iter().map(|w| (w.0, w.1, w.3)).collect();
        r.scanned(&map.nodes, &walls)?;
        r.flush();
    }
    bar.finish_and_clear();
    let seconds = t.elapsed().as_secs_f64();
    let frame_origin = if a.block_frame { origin } else { Vec2::ZERO };
    let defaults = Block::empty(Vec::new());
    let (height_mm, foil_mm) = block
        .as_ref()
        .map_or((defaults.height_mm, defaults.foil_mm), |b| {
            (b.height_mm, b.foil_mm)
        });
    let scanned = to_block(&map, height_mm, foil_mm, frame_origin)?;
    if let Some(p) = &a.output {
        scanned.save(p)?;
    }
    let acc = block
        .as_ref()
        .filter(|_| a.report)
        .map(|b| accuracy(&map, b, origin, 5.0));
    if let (Some(p), Some(path)) = (&panorama, &a.picture) {
        let (missed, false_walls) = match &acc {
            Some(acc) => (acc.missed_walls.clone(), acc.false_walls.clone()),
            None => (Vec::new(), Vec::new()),
        };
        p.save_with(&map, &missed, &false_walls, path)?;
    }
    Ok(ScanReport {
        frames: map.frames,
        seconds,
        area_mm2: (hi.x - lo.x) * (hi.y - lo.y),
        nodes: scanned.nodes.len(),
        walls: scanned.walls.len(),
        double_walls: scanned.walls.iter().filter(|w| w.double).count(),
        unknown_regions: scanned.unknown.len(),
        out_of_focus_frames: map.out_of_focus.clone(),
        registered_pairs: map.registration.pairs,
        largest_correction_mm: map
            .registration
            .corrections
            .iter()
            .map(|c| c.norm())
            .fold(0.0, f64::max),
        registration_residual_mm: map.registration.residual_rms_mm,
        accuracy: acc,
        output: a.output.clone(),
        frame: if a.block_frame {
            "block frame"
        } else {
            "machine coordinates"
        },
        picture: a.picture.clone(),
    })
}

#[derive(Args)]
pub struct CalibrateArgs {
    /// Pictures of the checkerboard taken by the camera (PNG, JPEG, …), at least 3, the
    /// board at different places and angles, reaching the corners of the view.
    #[arg(value_name = "PICTURE")]
    pub images: Vec<PathBuf>,
    /// Calibrate the twin camera from six views of the board it renders itself (a check
    /// of the procedure: the lens it recovers is compared with the twin's own).
    #[arg(long, conflicts_with = "images")]
    pub twin: bool,
    /// The twin's lens for --twin: radial distortion k1, k2.
    #[arg(long, default_value_t = -0.08, allow_negative_numbers = true)]
    pub twin_k1: f64,
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    pub twin_k2: f64,
    /// Squares of the board, columns × rows (its inner corners are one fewer each way).
    #[arg(long, default_value = "9x7", value_name = "COLSxROWS")]
    pub board: String,
    /// Side of a square, mm.
    #[arg(long, default_value_t = 4.0)]
    pub square_mm: f64,
    /// The camera's known intrinsics (JSON: width_px, height_px, px_per_mm, focal_px);
    /// default: honeycut's default camera. Its k1, k2 are what is measured.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Where to write the calibrated camera (JSON, the same fields).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

pub fn calibrate(a: &CalibrateArgs, out: &Output) -> Result<()> {
    use driver::scan::calibrate::calibrate as run_calibration;
    use driver::scan::camera::{read_image, CameraModel, Imaging, TwinCamera};
    use scenes::geom::Vec2;
    let (cols, rows) = a
        .board
        .split_once(['x', 'X', '×'])
        .and_then(|(c, r)| Some((c.trim().parse::<i32>().ok()?, r.trim().parse::<i32>().ok()?)))
        .filter(|&(c, r)| c >= 3 && r >= 3)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--board {:?}: give the squares as COLSxROWS, each at least 3 (e.g. 9x7)",
                a.board
            )
        })?;
    if !(a.square_mm > 0.0 && a.square_mm.is_finite()) {
        bail!(
            "--square-mm {}: give the side of a square in mm",
            a.square_mm
        );
    }
    let guess: CameraModel = match &a.camera {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?;
            serde_json::from_str(&text).with_context(|| {
                format!(
                    "{}: not a camera (JSON with width_px, height_px, px_per_mm, k1, k2, focal_px)",
                    p.display()
                )
            })?
        }
        None => CameraModel::default(),
    };
    let guess = CameraModel {
        k1: 0.0,
        k2: 0.0,
        ..guess
    };
    let (views, truth) = if a.twin {
        let lens = CameraModel {
            k1: a.twin_k1,
            k2: a.twin_k2,
            ..guess.clone()
        };
        let cam = TwinCamera::without_block(lens.clone(), Imaging::default());
        let size = Vec2::new(cols as f64, rows as f64) * a.square_mm;
        let half = lens.view_mm() * 0.5;
        let views: Vec<_> = [
            (0.5, 0.5, 0.0),
            (0.05, 0.05, 3.0),
            (0.95, 0.05, -4.0),
            (0.05, 0.95, 5.0),
            (0.95, 0.95, -2.0),
            (0.5, 0.5, 25.0),
        ]
        .iter()
        .enumerate()
        .map(|(i, &(fx, fy, angle))| {
            let corner = Vec2::new(
                -half.x + fx * (2.0 * half.x - size.x),
                -half.y + fy * (2.0 * half.y - size.y),
            );
            cam.render_checkerboard(
                cols as usize,
                rows as usize,
                a.square_mm,
                corner,
                angle,
                i as u64,
            )
        })
        .collect();
        (views, Some(lens))
    } else {
        if a.images.len() < 3 {
            bail!(
                "give at least 3 pictures of the checkerboard (or --twin); got {}",
                a.images.len()
            );
        }
        let mut views = Vec::new();
        for p in &a.images {
            let v = read_image(p)?;
            if (v.width, v.height) != (guess.width_px, guess.height_px) {
                bail!(
                    "{}: the picture is {} × {} px but the camera is {} × {} (give its intrinsics with --camera)",
                    p.display(), v.width, v.height, guess.width_px, guess.height_px
                );
            }
            views.push(v);
        }
        (views, None)
    };
    let c = run_calibration(&views, (cols - 1, rows - 1), a.square_mm, &guess).map_err(
        |e| match e {
            driver::scan::calibrate::CalibrationError::NoBoard { view, .. } if !a.twin => {
                anyhow::anyhow!("{}: {e}", a.images[view].display())
            }
            e => e.into(),
        },
    )?;
    let model = CameraModel {
        k1: c.k1,
        k2: c.k2,
        ..guess.clone()
    };
    // How far the measured lens moves the image corner, and how far off that is from the
    // twin's own lens (with --twin).
    let corner = Vec2::new(0.0, 0.0);
    let corner_shift = model.distort(corner).dist(corner);
    let corner_error = truth
        .as_ref()
        .map(|t| model.distort(corner).dist(t.distort(corner)));
    if let Some(p) = &a.output {
        let text = serde_json::to_string_pretty(&model)?;
        std::fs::write(p, text + "\n").with_context(|| format!("{}: cannot write", p.display()))?;
    }
    #[derive(Serialize)]
    struct R {
        views: usize,
        k1: f64,
        k2: f64,
        reprojection_rms_px: f64,
        corner_shift_px: f64,
        corner_error_px: Option<f64>,
        output: Option<PathBuf>,
    }
    let r = R {
        views: c.views,
        k1: c.k1,
        k2: c.k2,
        reprojection_rms_px: c.rms_px,
        corner_shift_px: corner_shift,
        corner_error_px: corner_error,
        output: a.output.clone(),
    };
    out.report(&r, || {
        let mut t = format!(
            "calibrated from {} views of a {cols} × {rows} board of {} mm squares: k1 {:.5}, k2 {:.5}, reprojection {:.3} px RMS\n  the lens moves the image corner by {:.2} px\n",
            r.views, a.square_mm, r.k1, r.k2, r.reprojection_rms_px, r.corner_shift_px
        );
        if let (Some(e), Some(tr)) = (r.corner_error_px, &truth) {
            t += &format!(
                "  the twin's own lens: k1 {:.5}, k2 {:.5}; the calibrated one is {:.2} px off it at the corner\n",
                tr.k1, tr.k2, e
            );
        }
        if let Some(p) = &r.output {
            t += &format!("wrote {} (camera intrinsics and lens)\n", p.display());
        }
        t
    })
}
