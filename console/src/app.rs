//! The console window: the paper's steps down the left (Machine, Load, Scan, Plan,
//! Validate, Simulate, Start), the block view in the middle, the log and the worker's
//! progress at the bottom. Every step is a request handed to the worker; the window only
//! asks and shows.

use crate::session::{JobState, LoadedBlock, Session};
use crate::view::{self, colour, Camera2, Lines};
use crate::worker::{self, Event, Outcome, Running, Task};

mod canvas;
mod machine_bar;
mod steps;
use eframe::egui::{self, Color32, Pos2, RichText, Shape, Stroke};
use scenes::generate::Preset;
use scenes::geom::Vec2;
use std::collections::BTreeSet;
use std::path::PathBuf;
use workflows::generate::GenerateRequest;
use workflows::machine::{RecordRequest, RunRequest, Target};
use workflows::plan::PlanRequest;
use workflows::risk::PlanRiskRequest;
use workflows::scan::{ScanCamera, ScanRequest};
use workflows::simulate::SimulateRequest;

/// How the console starts.
#[derive(Clone, Debug)]
pub struct ConsoleOptions {
    /// The session folder: every file the console writes (blocks, plans, programs,
    /// journals, recordings, the overrides log).
    pub dir: PathBuf,
    /// Seed of the first generated block.
    pub seed: u64,
    /// A block map to load at start instead of generating one.
    pub block: Option<PathBuf>,
    /// The pattern to load at start (a file or `builtin:NAME`).
    pub pattern: String,
    /// Go through Load, Plan, Validate and Simulate by itself, then play the simulation
    /// (a demonstration, and what the window test photographs).
    pub auto: bool,
    /// Close the window this many seconds after it is ready (tests, screenshots).
    pub quit_after_s: Option<f64>,
    /// A file written once the window is ready: its first frames drawn and, with `auto`,
    /// the walk-through done (the simulation playing).
    pub ready_file: Option<PathBuf>,
}

impl Default for ConsoleOptions {
    fn default() -> Self {
        ConsoleOptions {
            dir: std::env::temp_dir().join("honeycut-console"),
            seed: 1,
            block: None,
            pattern: format!("builtin:{}", scenes::shapes::DEFAULT_SHAPE),
            auto: false,
            quit_after_s: None,
            ready_file: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
    Error,
}

/// Which machine Start runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetChoice {
    /// The machine twin, in this process.
    Twin,
    /// A GRBL/grblHAL controller (or a `twin-serve` link) on a serial port.
    Port,
}

/// The session's folder of the twin camera's last scan, frame by frame.
pub const SCAN_FRAMES: &str = "scan-frames";

/// Why Start is off while the connected machine is locked.
pub const LOCKED: &str = "the machine is in alarm; press Home above, or tick Home before Start";

/// Which camera Scan takes its frames from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraChoice {
    /// The twin camera over the loaded block (its frames kept in the session's
    /// `scan-frames` folder).
    Twin,
    /// A real camera (V4L2 device), carried by the controller on the held port link.
    Device,
    /// Frames saved earlier (a folder with its manifest), recognised again without a
    /// machine.
    Frames,
}

/// The simulation being played back.
#[derive(Clone, Copy, Debug)]
pub struct Playback {
    pub t_s: f64,
    pub speed: f64,
    pub playing: bool,
}

/// What the operator clicked in a list: the view went there.
#[derive(Clone, Debug)]
pub struct Selected {
    pub at: Vec2,
    pub what: String,
}

/// The console's whole state. [`Console::ui`] draws it; the window and the tests both
/// call it.
pub struct Console {
    pub session: Session,
    pub running: Option<Running>,
    /// The connection to the machine, held between steps.
    pub link: worker::SharedLink,
    /// The held jog running while its button is held down: (axis, toward +).
    pub held_jog: Option<(usize, bool)>,
    /// Jog while a button is held (continuous), not a step a click.
    pub jog_hold: bool,
    pub log: Vec<(Level, String)>,
    pub options: ConsoleOptions,
    // Machine
    pub target: TargetChoice,
    pub port: String,
    pub baud: u32,
    pub twin_speed: f64,
    pub home_first: bool,
    /// Run the program through the controller's check mode (`$C`) before cutting.
    pub check_first: bool,
    pub record_rerun: bool,
    /// What the controller said the last time the console talked to it (Connect).
    pub controller: Option<workflows::controller::ControllerReport>,
    /// The machine's latest report while a job runs or a jog moves (state, position, line).
    pub reading: Option<workflows::progress::MachineReading>,
    // Load
    pub preset: Preset,
    pub seed: u64,
    pub size_mm: [f64; 2],
    pub block_path: String,
    pub pattern_spec: String,
    /// Gaps in the pattern's contours bridged when it loads, mm (0: none).
    pub close_gaps_mm: f64,
    // Plan
    pub knife_angle_limit_deg: f64,
    pub node_clearance_mm: f64,
    pub max_deviation_mm: f64,
    pub physics_scorer: bool,
    // Scan: which camera, what the twin camera looks at, and how frames are recognised.
    pub camera: CameraChoice,
    pub camera_device: String,
    pub frames_dir: String,
    pub scan_light: workflows::scan::Light,
    pub scan_surface: workflows::scan::Surface,
    /// The matte-foil recognition (narrower top-hats) for aramid under the dome.
    pub matte_recognition: bool,
    // Start
    pub override_text: String,
    pub playback: Option<Playback>,
    pub show_map: bool,
    /// The jog step, mm (degrees for A).
    pub jog_step_mm: f64,
    /// The scan's latest frame as it was taken, and how many frames came so far.
    pub live_frame: Option<crate::worker::LiveFrame>,
    pub frames_seen: usize,
    live_texture: Option<egui::TextureHandle>,
    pub selected: Option<Selected>,
    /// Deviation of the reported position from where the twin says the head should be,
    /// over the job's clock: (s, mm).
    pub deviation: Vec<(f64, f64)>,
    pub deviation_warn_mm: f64,
    /// The running job's reports against the twin (`workflows::live`).
    pub live: Option<workflows::live::LiveView>,
    cam: Camera2,
    fit_pending: bool,
    ctx: Option<egui::Context>,
    frames: u64,
    ready_at: Option<std::time::Instant>,
    auto_done: bool,
}

/// What the log says when the console opens: the steps in order, by the controls' names.
pub const FIRST_STEPS: &str = "To begin: Generate block (or give a map and Load block), Load pattern, then Plan, Validate, Simulate and Start, top to bottom on the left; to drive a machine, choose Serial port and Connect first";

impl Console {
    pub fn new(options: ConsoleOptions) -> Self {
        let defaults = planner::Settings::default();
        Console {
            session: Session::new(options.dir.clone()),
            running: None,
            link: worker::SharedLink::default(),
            held_jog: None,
            jog_hold: false,
            log: vec![(Level::Info, FIRST_STEPS.to_string())],
            target: TargetChoice::Twin,
            port: String::from("/dev/ttyUSB0"),
            baud: 115_200,
            twin_speed: 20.0,
            home_first: false,
            check_first: false,
            record_rerun: false,
            controller: None,
            reading: None,
            preset: Preset::Typical,
            seed: options.seed,
            size_mm: [700.0, 560.0],
            block_path: options
                .block
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            pattern_spec: options.pattern.clone(),
            close_gaps_mm: 0.0,
            knife_angle_limit_deg: defaults.cut.knife_angle_limit_deg,
            node_clearance_mm: defaults.cut.node_clearance_mm,
            max_deviation_mm: defaults.cut.max_deviation_mm,
            physics_scorer: false,
            camera: CameraChoice::Twin,
            camera_device: String::from("/dev/video0"),
            frames_dir: options.dir.join(SCAN_FRAMES).display().to_string(),
            scan_light: Default::default(),
            scan_surface: Default::default(),
            matte_recognition: false,
            override_text: String::new(),
            playback: None,
            show_map: false,
            jog_step_mm: 1.0,
            live_frame: None,
            frames_seen: 0,
            live_texture: None,
            selected: None,
            deviation: Vec::new(),
            deviation_warn_mm: 0.5,
            live: None,
            cam: Camera2::default(),
            fit_pending: true,
            ctx: None,
            frames: 0,
            ready_at: None,
            auto_done: false,
            options,
        }
    }

    pub fn busy(&self) -> bool {
        self.running.is_some()
    }

    fn say(&mut self, level: Level, text: impl Into<String>) {
        let text = text.into();
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            self.log.push((level, line.to_string()));
        }
        if self.log.len() > 2000 {
            self.log.drain(..self.log.len() - 2000);
        }
    }

    /// Hands `task` to the worker (one at a time: the buttons are off while one runs).
    pub fn submit(&mut self, task: Task) {
        if self.busy() {
            return;
        }
        if let Err(e) = std::fs::create_dir_all(&self.session.dir) {
            self.say(
                Level::Error,
                format!(
                    "cannot create the session folder {}: {e}",
                    self.session.dir.display()
                ),
            );
            return;
        }
        let ctx = self.ctx.clone();
        self.running = Some(worker::spawn_on(task, self.link.clone(), move || {
            if let Some(c) = &ctx {
                c.request_repaint();
            }
        }));
    }

    fn path(&self, name: &str) -> PathBuf {
        self.session.dir.join(name)
    }

    // ---- requests -------------------------------------------------------------------

    pub fn generate_task(&self) -> Task {
        Task::Generate(GenerateRequest {
            preset: self.preset,
            params: None,
            seed: self.seed,
            size_mm: self.size_mm,
            output: self.path(&format!("block-{}.json", self.seed)),
        })
    }

    pub fn plan_task(&self) -> Option<Task> {
        let map = self.session.map.as_ref().or(self.session.block.as_ref())?;
        let (spec, _) = self.session.pattern.as_ref()?;
        let n = self.session.generation().unwrap_or(0) + 1;
        Some(Task::Plan(Box::new(PlanRequest {
            block: map.input(),
            pattern: spec.clone(),
            knife_angle_limit_deg: Some(self.knife_angle_limit_deg),
            node_clearance_mm: Some(self.node_clearance_mm),
            max_deviation_mm: Some(self.max_deviation_mm),
            scorer: if self.physics_scorer {
                workflows::plan::Scorer::Physics
            } else {
                workflows::plan::Scorer::Geometric
            },
            output: Some(self.path(&format!("plan-{n}.json"))),
            gcode: Some(self.path(&format!("plan-{n}.nc"))),
            ..PlanRequest::default()
        })))
    }

    pub fn scan_task(&self) -> Option<Task> {
        let block = self.session.block.as_ref();
        // The region the part needs, whichever way it turns: its diagonal plus 60 mm from
        // the block's lower-left corner (where the planner places it), within the block.
        let region = || -> Option<[f64; 4]> {
            let (lo, hi) = scenes::geom::bounding_box(block?.block.outline.iter().copied())?;
            let need = self
                .session
                .pattern
                .as_ref()
                .and_then(|(_, p)| {
                    scenes::geom::bounding_box(
                        p.contours.iter().flat_map(|c| c.points.iter().copied()),
                    )
                })
                .map_or(f64::INFINITY, |(a, b)| a.dist(b) + 60.0);
            Some([lo.x, lo.y, (lo.x + need).min(hi.x), (lo.y + need).min(hi.y)])
        };
        let (camera, region_mm, save_frames) = match self.camera {
            CameraChoice::Twin => (
                ScanCamera::Twin,
                Some(region()?),
                Some(self.path(SCAN_FRAMES)),
            ),
            CameraChoice::Device => (
                ScanCamera::Device(self.camera_device.trim().to_string()),
                Some(region()?),
                None,
            ),
            // The saved frames say where the scan is; the block, when one is loaded, is
            // the truth they are compared with.
            CameraChoice::Frames => (
                ScanCamera::Frames(PathBuf::from(self.frames_dir.trim())),
                None,
                None,
            ),
        };
        Some(Task::Scan(Box::new(ScanRequest {
            camera,
            save_frames,
            block: block.map(|b| b.path.clone()),
            region_mm,
            output: Some(self.path("scanned.json")),
            block_frame: true,
            report: block.is_some(),
            picture: Some(self.path("scan.png")),
            seed: self.seed,
            position_error_mm: 0.05,
            twin: workflows::scan::TwinScene {
                light: self.scan_light,
                surface: self.scan_surface,
                ..Default::default()
            },
            vision: if self.matte_recognition {
                workflows::scan::VisionOptions::matte()
            } else {
                Default::default()
            },
            ..ScanRequest::default()
        })))
    }

    pub fn validate_task(&self) -> Option<Task> {
        let plan = self.session.plan.as_ref()?;
        let map = self.session.map.as_ref().or(self.session.block.as_ref())?;
        Some(Task::Validate(PlanRiskRequest {
            plan: plan.input(),
            block: map.input(),
            picture: Some(self.path(&format!("risk-{}.svg", plan.generation))),
            ..PlanRiskRequest::default()
        }))
    }

    pub fn simulate_task(&self) -> Option<Task> {
        let plan = self.session.plan.as_ref()?;
        let block = self.session.block.as_ref()?;
        Some(Task::Simulate(Box::new(SimulateRequest {
            gcode: plan.gcode_path.clone(),
            plan: Some(plan.input()),
            block: Some(block.input()),
            ..SimulateRequest::default()
        })))
    }

    /// The machine chosen in the Machine step.
    fn machine_target(&self) -> Target {
        match self.target {
            TargetChoice::Twin => Target::Twin {
                speed: self.twin_speed,
                faults: Default::default(),
            },
            TargetChoice::Port => Target::Port {
                port: self.port.clone(),
                baud: self.baud,
            },
        }
    }

    /// Connect to the chosen machine (with an action first) and read what it is.
    pub(crate) fn connect_task(
        &self,
        action: Option<workflows::controller::MachineAction>,
    ) -> Task {
        Task::Connect(Box::new(workflows::controller::ConnectRequest {
            target: self.machine_target(),
            action,
            ..Default::default()
        }))
    }

    fn run_request(&self, resume: Option<PathBuf>) -> Option<RunRequest> {
        // A resume finishes a job that started (checked or not): nothing to check then.
        let check = self.check_first && resume.is_none();
        let plan = self.session.plan.as_ref()?;
        let block = self.session.block.as_ref()?;
        let target = self.machine_target();
        Some(RunRequest {
            target,
            gcode: Some(plan.gcode_path.clone()),
            journal: Some(self.path(&format!("plan-{}.journal.json", plan.generation))),
            resume,
            home: self.home_first,
            check,
            block: Some(block.input()),
            plan: Some(plan.input()),
            record: RecordRequest {
                save: self
                    .record_rerun
                    .then(|| self.path(&format!("run-{}.rrd", plan.generation))),
                ..RecordRequest::default()
            },
            ..RunRequest::default()
        })
    }

    /// Starts the job (when the rule allows it).
    pub fn start(&mut self) {
        if let Some(why) = self.session.start_blocked() {
            self.say(Level::Warn, format!("Start: {why}"));
            return;
        }
        if self.locked_without_home() {
            self.say(Level::Warn, format!("Start: {LOCKED}"));
            return;
        }
        self.launch(None);
    }

    /// The connected machine is in alarm and Home before Start is not ticked: the runner
    /// would refuse the job (homing moves the machine: only the operator asks for it).
    pub fn locked_without_home(&self) -> bool {
        !self.home_first && self.controller.as_ref().is_some_and(|c| c.locked())
    }

    /// Finishes a stopped job from its journal.
    pub fn resume(&mut self) {
        let Some(journal) = self.session.job.as_ref().map(|j| j.journal.clone()) else {
            return;
        };
        if !journal.exists() {
            self.say(Level::Error, format!("no journal at {}", journal.display()));
            return;
        }
        self.launch(Some(journal));
    }

    fn launch(&mut self, resume: Option<PathBuf>) {
        let Some(r) = self.run_request(resume.clone()) else {
            return;
        };
        let cuts_total = self
            .session
            .plan
            .as_ref()
            .map_or(0, |p| p.report.plan.cuts.len() as u64);
        let previous = self.session.job.take();
        self.session.job = Some(JobState {
            cuts_total,
            started: Some(std::time::Instant::now()),
            journal: r.journal.clone().unwrap_or_default(),
            trail: if resume.is_some() {
                previous.map(|p| p.trail).unwrap_or_default()
            } else {
                Vec::new()
            },
            ..JobState::default()
        });
        self.deviation.clear();
        self.live = match (&resume, self.session.current_simulation()) {
            (None, Some(sim)) => Some(workflows::live::LiveView::new(
                sim.run.clone(),
                &self.machine(),
            )),
            _ => None,
        };
        self.playback = None;
        self.say(
            Level::Info,
            if resume.is_some() {
                "resuming the job from its journal"
            } else {
                "job started"
            },
        );
        self.submit(Task::Run(Box::new(r)));
    }

    /// Records an override of the validation for the current plan, with its reason, in
    /// the session's overrides log.
    pub fn override_validation(&mut self) {
        let Some(g) = self.session.generation() else {
            return;
        };
        let reason = self.override_text.trim().to_string();
        if reason.is_empty() {
            self.say(Level::Warn, "an override needs a reason");
            return;
        }
        let line = format!(
            "{} plan {} override: {}\n",
            chrono::Utc::now().format("%Y-%m-%d %H:%M:%S UTC"),
            self.session
                .plan
                .as_ref()
                .map(|p| p.plan_path.display().to_string())
                .unwrap_or_default(),
            reason
        );
        let log = self.path("overrides.log");
        // Appending a line is quick but is still file I/O: off the UI thread.
        std::thread::spawn(move || {
            use std::io::Write;
            if let Ok(mut f) = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log)
            {
                let _ = f.write_all(line.as_bytes());
            }
        });
        self.say(Level::Warn, format!("validation overridden: {reason}"));
        self.session.override_reason = Some((g, reason));
    }

    // ---- the worker's news ----------------------------------------------------------

    /// Takes in everything the worker said since the last frame.
    pub fn poll(&mut self) {
        let Some(mut running) = self.running.take() else {
            return;
        };
        let mut done = None;
        while let Ok(e) = running.rx.try_recv() {
            match e {
                Event::Begin(step, total) => {
                    running.step = Some((step, total, 0));
                    running.step_began = Some(std::time::Instant::now());
                }
                Event::Set(n) => {
                    if let Some(s) = &mut running.step {
                        s.2 = n;
                        if s.0 == "cutting" {
                            if let Some(j) = &mut self.session.job {
                                j.cuts_done = n;
                            }
                        }
                    }
                }
                Event::End => running.step = None,
                Event::Warn(w) => self.say(Level::Warn, w),
                Event::Status(r) => self.status(r),
                Event::Frame(f) => {
                    self.frames_seen += 1;
                    self.live_frame = Some(f);
                    self.live_texture = None;
                }
                Event::Done(r) => done = Some(r),
            }
        }
        match done {
            None => self.running = Some(running),
            Some(Ok(outcome)) => self.apply(*outcome),
            Some(Err(e)) => {
                if running.what == "running the job" {
                    if let Some(j) = &mut self.session.job {
                        j.fault = Some(e.clone());
                    }
                }
                self.say(Level::Error, format!("{}: {e}", running.what));
            }
        }
    }

    fn machine(&self) -> scenes::machine::MachineSettings {
        self.session.plan.as_ref().map_or_else(
            || planner::Settings::default().machine,
            |p| p.settings.machine.clone(),
        )
    }

    fn status(&mut self, r: workflows::progress::MachineReading) {
        let (t, work_mm) = (r.time_s, r.work_mm);
        self.reading = Some(r);
        // The readout follows the machine (a jog, a job) between the Connect reports.
        if let Some(c) = &mut self.controller {
            c.state = r.state;
            c.work_mm = work_mm;
            c.work_offset_mm = r.work_offset_mm;
            c.machine_mm = std::array::from_fn(|i| work_mm[i] + c.work_offset_mm[i]);
        }
        let m = self.machine();
        let mut knife = m.knife_for_head(Vec2::new(work_mm[0], work_mm[1]), work_mm[3])
            - m.machine_from_block();
        // Against where the twin's simulation of the same program has the head at this
        // moment of the job (a fresh job: a resume starts part way through it).
        if let Some(live) = &mut self.live {
            let o = live.observe(t, work_mm);
            knife = o.knife_in_block;
            self.deviation.push((o.job_time_s, o.deviation_mm));
            if self.deviation.len() > 20_000 {
                self.deviation.drain(..10_000);
            }
        }
        if let Some(j) = &mut self.session.job {
            j.position = Some((t, work_mm));
            if j.trail.len() < 100_000 {
                j.trail.push([knife.x, knife.y]);
            }
        }
    }

    fn apply(&mut self, outcome: Outcome) {
        match outcome {
            Outcome::Block(block, path, source) => {
                self.say(
                    Level::Info,
                    format!(
                        "block: {source}: {} walls, {} nodes",
                        block.walls.len(),
                        block.nodes.len()
                    ),
                );
                self.session.block = Some(LoadedBlock {
                    block: std::sync::Arc::new(block),
                    path,
                    source,
                });
                self.session.map = None;
                self.session.forget_plan();
                self.session.job = None;
                self.playback = None;
                self.fit_pending = true;
            }
            Outcome::Pattern(spec, pattern) => {
                self.say(
                    Level::Info,
                    format!(
                        "pattern {spec}: {} contour(s), {} issue(s)",
                        pattern.contours.len(),
                        pattern.issues.len()
                    ),
                );
                for i in &pattern.issues {
                    self.say(Level::Warn, format!("pattern issue: {i}"));
                }
                self.session.pattern = Some((spec, pattern));
                self.session.forget_plan();
            }
            Outcome::Scanned(report, block, path) => {
                self.say(Level::Info, report.to_string());
                self.session.map = Some(LoadedBlock {
                    block: std::sync::Arc::new(block),
                    path,
                    source: format!("scanned (twin camera, carried by {})", report.moved_by),
                });
                self.session.forget_plan();
            }
            Outcome::Planned(report, settings, plan_path, gcode_path) => {
                self.say(Level::Info, report.to_string());
                self.session
                    .new_plan(*report, *settings, plan_path, gcode_path);
                self.playback = None;
            }
            Outcome::Validated(v) => {
                self.say(
                    Level::Info,
                    format!(
                        "validation: {} — {}",
                        if v.go { "GO" } else { "NO-GO" },
                        v.verdict
                    ),
                );
                if let Some(g) = self.session.generation() {
                    self.session.validation = Some((g, v));
                }
            }
            Outcome::Simulated(s) => {
                self.say(Level::Info, s.to_string());
                if let Some(g) = self.session.generation() {
                    self.session.simulation = Some((g, *s));
                    self.playback = Some(Playback {
                        t_s: 0.0,
                        speed: self.twin_speed,
                        playing: true,
                    });
                }
            }
            Outcome::Controller(report) => {
                self.say(Level::Info, report.to_string());
                self.controller = Some(*report);
            }
            Outcome::Disconnected { was_open } => {
                self.say(
                    Level::Info,
                    if was_open {
                        "link closed: the port is free"
                    } else {
                        "no link was open"
                    },
                );
                self.controller = None;
            }
            Outcome::Ran(summary) => {
                self.say(Level::Info, summary.to_string());
                if let Some(j) = &mut self.session.job {
                    j.cuts_done = summary.report.cuts_done as u64;
                    j.summary = Some(*summary);
                }
            }
        }
    }

    /// The next step of the automatic walk-through, if it has one.
    fn auto_step(&mut self) {
        if !self.options.auto || self.busy() || self.auto_done {
            return;
        }
        let s = &self.session;
        let task = if s.block.is_none() {
            Some(self.load_block_task())
        } else if s.pattern.is_none() {
            Some(Task::LoadPattern(
                self.pattern_spec.clone(),
                self.close_gaps_mm,
            ))
        } else if s.plan.is_none() {
            self.plan_task()
        } else if s.current_validation().is_none() {
            self.validate_task()
        } else if s.current_simulation().is_none() {
            self.simulate_task()
        } else {
            self.auto_done = true;
            None
        };
        match task {
            Some(t) => self.submit(t),
            None => self.auto_done = true,
        }
    }

    fn load_block_task(&self) -> Task {
        if self.block_path.trim().is_empty() {
            self.generate_task()
        } else {
            Task::LoadBlock(PathBuf::from(self.block_path.trim()))
        }
    }

    // ---- drawing --------------------------------------------------------------------

    /// The whole window.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        if self.ctx.is_none() {
            self.ctx = Some(ui.ctx().clone());
        }
        self.poll();
        self.auto_step();
        let dt = ui.input(|i| i.stable_dt).min(0.1) as f64;
        if let (Some(p), Some(sim)) = (&mut self.playback, self.session.current_simulation()) {
            if p.playing {
                p.t_s = (p.t_s + dt * p.speed).min(sim.run.cycle_time_s);
                if p.t_s >= sim.run.cycle_time_s {
                    p.playing = false;
                }
            }
        }
        self.job_keys(ui.ctx());
        egui::Panel::top("machine").show(ui, |ui| self.machine_bar(ui));
        egui::Panel::bottom("log")
            .resizable(true)
            .default_size(110.0)
            .show(ui, |ui| self.log_panel(ui));
        egui::Panel::left("steps")
            .resizable(true)
            .default_size(330.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.steps_panel(ui));
            });
        egui::CentralPanel::no_frame().show(ui, |ui| self.view_panel(ui));
        if self.busy() || self.playback.is_some_and(|p| p.playing) {
            ui.ctx().request_repaint();
        }
        self.frames += 1;
        self.housekeeping(ui.ctx());
    }

    fn housekeeping(&mut self, ctx: &egui::Context) {
        // Ready: the first frames drawn, and with `auto` the walk-through done.
        if self.ready_at.is_none() && self.frames >= 30 && (!self.options.auto || self.auto_done) {
            self.ready_at = Some(std::time::Instant::now());
            if let Some(p) = self.options.ready_file.clone() {
                std::thread::spawn(move || {
                    let _ = std::fs::write(p, b"ready\n");
                });
            }
        }
        if let Some(q) = self.options.quit_after_s {
            match self.ready_at {
                Some(t) if t.elapsed().as_secs_f64() >= q => {
                    if let Some(r) = &self.running {
                        r.cancel.set();
                    }
                    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                }
                _ => ctx.request_repaint_after(std::time::Duration::from_millis(100)),
            }
        }
    }

    fn log_panel(&mut self, ui: &mut egui::Ui) {
        if self.running.as_ref().is_some_and(|r| r.step.is_some()) {
            // The time left counts down between the worker's news.
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(500));
        }
        ui.horizontal(|ui| {
            match &self.running {
                Some(r) => {
                    ui.spinner();
                    let elapsed_s = r.step_began.map_or(0.0, |t| t.elapsed().as_secs_f64());
                    let text = progress_text(r.what, r.step.as_ref(), elapsed_s);
                    let frac = match &r.step {
                        Some((_, Some(total), done)) if *total > 0 => *done as f32 / *total as f32,
                        _ => 0.0,
                    };
                    ui.add(egui::ProgressBar::new(frac).text(text).desired_width(420.0));
                    if ui.button("Cancel").clicked() {
                        r.cancel.set();
                    }
                }
                None => {
                    ui.label("idle");
                }
            }
            ui.separator();
            ui.label(format!("session folder {}", self.session.dir.display()));
        });
        ui.separator();
        egui::ScrollArea::vertical()
            .stick_to_bottom(true)
            .auto_shrink([false, false])
            .show(ui, |ui| {
                for (level, line) in &self.log {
                    let c = match level {
                        Level::Info => ui.visuals().text_color(),
                        Level::Warn => Color32::from_rgb(230, 190, 70),
                        Level::Error => Color32::from_rgb(240, 90, 90),
                    };
                    ui.label(RichText::new(line).color(c).monospace());
                }
            });
    }
}

/// The console as an eframe application.
pub struct ConsoleApp(pub Console);

impl eframe::App for ConsoleApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.0.ui(ui)
    }
}

/// The progress bar's words: what runs, its step (unless it says the same), done of
/// total, and the time left at the pace so far once a tenth is done or five seconds have
/// passed ("scanning 52/360, 1 min 40 s left"); not for a job's cutting, whose time left
/// the machine bar says (holds left out, which a pace so far would count).
pub(crate) fn progress_text(
    what: &str,
    step: Option<&(String, Option<u64>, u64)>,
    elapsed_s: f64,
) -> String {
    let Some((name, total, done)) = step else {
        return what.to_string();
    };
    let label = if name == what {
        what.to_string()
    } else {
        format!("{what}: {name}")
    };
    match total {
        Some(total) if *total > 0 => {
            let left = if name != "cutting"
                && *done > 0
                && *done < *total
                && (10 * done >= *total || elapsed_s >= 5.0)
            {
                let s = elapsed_s / *done as f64 * (*total - *done) as f64;
                format!(", {} left", machine_bar::clock(s))
            } else {
                String::new()
            };
            format!("{label} {done}/{total}{left}")
        }
        _ => label,
    }
}

#[cfg(test)]
mod progress_tests {
    use super::progress_text;

    #[test]
    fn the_progress_bar_says_the_step_once_and_the_time_left() {
        let step = |name: &str, total, done| Some((name.to_string(), total, done));
        assert_eq!(progress_text("scanning", None, 0.0), "scanning");
        assert_eq!(
            progress_text("scanning", step("scanning", Some(360), 0).as_ref(), 0.0),
            "scanning 0/360"
        );
        // 52 frames in 20 s: 308 more at that pace.
        assert_eq!(
            progress_text("scanning", step("scanning", Some(360), 52).as_ref(), 20.0),
            "scanning 52/360, 1 min 58 s left"
        );
        assert_eq!(
            progress_text("planning", step("searching", None, 0).as_ref(), 3.0),
            "planning: searching"
        );
        // Too early to tell; and nothing left once done.
        assert_eq!(
            progress_text("validating", step("runs", Some(100), 2).as_ref(), 1.0),
            "validating: runs 2/100"
        );
        assert_eq!(
            progress_text("validating", step("runs", Some(100), 100).as_ref(), 60.0),
            "validating: runs 100/100"
        );
        // A job's time left is the machine bar's.
        assert_eq!(
            progress_text(
                "running the job",
                step("cutting", Some(200), 50).as_ref(),
                60.0
            ),
            "running the job: cutting 50/200"
        );
    }
}
