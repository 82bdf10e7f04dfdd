//! The console's one worker: a workflow at a time on its own thread, reporting back over
//! a channel. Nothing that can block (files, planning, physics, scanning, a serial
//! link) runs on the UI thread; the window keeps drawing while the worker runs.

use scenes::pattern::Pattern;
use scenes::Block;
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver, Sender};
use workflows::generate::GenerateRequest;
use workflows::machine::{RunRequest, RunSummary};
use workflows::plan::{PlanReport, PlanRequest};
use workflows::risk::{PlanRiskReport, PlanRiskRequest};
use workflows::scan::{ScanReport, ScanRequest};
use workflows::simulate::{SimulateReport, SimulateRequest};
use workflows::{Cancel, Progress};

/// A workflow to run, as the request its workflow takes.
#[derive(Clone, Debug)]
pub enum Task {
    Generate(GenerateRequest),
    LoadBlock(PathBuf),
    /// A pattern, and the gaps to bridge in its contours, mm.
    LoadPattern(String, f64),
    Scan(Box<ScanRequest>),
    Plan(Box<PlanRequest>),
    Validate(PlanRiskRequest),
    Simulate(Box<SimulateRequest>),
    Run(Box<RunRequest>),
    /// Connect, optionally unlock, home or reset, and read what the controller is.
    Connect(Box<workflows::controller::ConnectRequest>),
    /// Close the link the console holds (the port is free for another program).
    Disconnect,
}

impl Task {
    /// What the worker is doing, for the status line.
    pub fn describe(&self) -> &'static str {
        match self {
            Task::Generate(_) => "generating a block",
            Task::LoadBlock(_) => "loading the block map",
            Task::LoadPattern(..) => "loading the pattern",
            Task::Scan(_) => "scanning",
            Task::Plan(_) => "planning",
            Task::Validate(_) => "validating the plan",
            Task::Simulate(_) => "simulating on the twin",
            Task::Run(_) => "running the job",
            Task::Connect(_) => "talking to the controller",
            Task::Disconnect => "closing the link",
        }
    }
}

/// What a finished task gives back.
#[derive(Debug)]
pub enum Outcome {
    Block(Block, PathBuf, String),
    Pattern(String, Pattern),
    Scanned(Box<ScanReport>, Block, PathBuf),
    Planned(Box<PlanReport>, Box<planner::Settings>, PathBuf, PathBuf),
    Validated(PlanRiskReport),
    Simulated(Box<SimulateReport>),
    Ran(Box<RunSummary>),
    Controller(Box<workflows::controller::ControllerReport>),
    /// The link was closed (`was_open`: there was one).
    Disconnected {
        was_open: bool,
    },
}

/// What the worker says while it runs and when it is done.
#[derive(Debug)]
pub enum Event {
    Begin(String, Option<u64>),
    Set(u64),
    End,
    Warn(String),
    /// What the machine reported: its state, position (work coordinates) and line.
    Status(workflows::progress::MachineReading),
    /// A camera frame as the scan took it (scaled down).
    Frame(LiveFrame),
    /// The task ended: its outcome or the error's whole chain.
    Done(Result<Box<Outcome>, String>),
}

/// A scan's frame as it is taken, a quarter of its size each way (what the window shows;
/// the full frames are the scan's).
#[derive(Clone, Debug, PartialEq)]
pub struct LiveFrame {
    pub info: workflows::progress::FrameInfo,
    pub width: usize,
    pub height: usize,
    pub grey: Vec<u8>,
}

impl LiveFrame {
    /// Scaled down by `k` each way (the mean of each k × k block).
    pub fn of(f: &workflows::progress::CameraFrame<'_>, k: usize) -> LiveFrame {
        let k = k.max(1);
        let (w, h) = (f.width / k, f.height / k);
        let mut grey = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut sum = 0u32;
                for dy in 0..k {
                    let row = (y * k + dy) * f.width;
                    for dx in 0..k {
                        sum += u32::from(f.grey.get(row + x * k + dx).copied().unwrap_or(0));
                    }
                }
                grey[y * w + x] = (sum / (k * k) as u32) as u8;
            }
        }
        LiveFrame {
            info: f.info,
            width: w,
            height: h,
            grey,
        }
    }
}

/// [`Progress`] that sends everything down the channel and wakes the window.
struct ChannelProgress {
    tx: Sender<Event>,
    cancel: Cancel,
    /// Set while the operator holds the job (feed hold).
    hold: Cancel,
    wake: Box<dyn Fn() + Send + Sync>,
}

impl ChannelProgress {
    fn send(&self, e: Event) {
        // The window went away: nobody to tell; the workflow finishes or is stopped.
        let _ = self.tx.send(e);
        (self.wake)();
    }
}

impl Progress for ChannelProgress {
    fn begin(&self, step: &str, total: Option<u64>) {
        self.send(Event::Begin(step.to_string(), total))
    }
    fn set(&self, done: u64) {
        self.send(Event::Set(done))
    }
    fn end(&self) {
        self.send(Event::End)
    }
    fn warn(&self, message: &str) {
        self.send(Event::Warn(message.to_string()))
    }
    fn machine_status(&self, reading: &workflows::progress::MachineReading) {
        self.send(Event::Status(*reading))
    }
    fn camera_frame(&self, frame: &workflows::progress::CameraFrame<'_>) {
        self.send(Event::Frame(LiveFrame::of(frame, 4)))
    }
    fn cancelled(&self) -> bool {
        self.cancel.is_set()
    }
    fn held(&self) -> bool {
        self.hold.is_set()
    }
}

/// The task running now, if any.
pub struct Running {
    pub what: &'static str,
    pub rx: Receiver<Event>,
    pub cancel: Cancel,
    /// The operator's feed hold on a running job: set, it holds; cleared, it resumes.
    pub hold: Cancel,
    pub step: Option<(String, Option<u64>, u64)>,
    /// When the step began (for its time left).
    pub step_began: Option<std::time::Instant>,
}

/// Starts `task` on a new thread; `wake` asks the window for a repaint.
pub fn spawn(task: Task, wake: impl Fn() + Send + Sync + 'static) -> Running {
    spawn_on(task, SharedLink::default(), wake)
}

/// The console's connection to its machine, held between tasks (connect, home, jog and
/// the job go over one link): a machine task takes it for as long as it runs.
pub type SharedLink = std::sync::Arc<std::sync::Mutex<workflows::link::Link>>;

/// [`spawn`], the machine tasks going over `link`.
pub fn spawn_on(task: Task, link: SharedLink, wake: impl Fn() + Send + Sync + 'static) -> Running {
    let (tx, rx) = channel();
    let cancel = Cancel::new();
    let hold = Cancel::new();
    let what = task.describe();
    let progress = ChannelProgress {
        tx,
        cancel: cancel.clone(),
        hold: hold.clone(),
        wake: Box::new(wake),
    };
    std::thread::spawn(move || {
        let result = perform(task, &link, &progress)
            .map(Box::new)
            .map_err(|e| workflows::in_words(e.as_ref()));
        progress.send(Event::Done(result));
    });
    Running {
        what,
        rx,
        cancel,
        hold,
        step: None,
        step_began: None,
    }
}

fn perform(task: Task, link: &SharedLink, progress: &dyn Progress) -> anyhow::Result<Outcome> {
    // A task that panicked holding the link left it as it was; carry on with it.
    let held = || link.lock().unwrap_or_else(|e| e.into_inner());
    Ok(match task {
        Task::Generate(r) => {
            let report = workflows::generate::generate(&r, progress)?;
            let source = format!(
                "generated ({}, seed {}, {} walls)",
                format!("{:?}", r.preset).to_lowercase(),
                r.seed,
                report.stats.walls
            );
            Outcome::Block(report.block, r.output, source)
        }
        Task::LoadBlock(path) => {
            let block = Block::load(&path)?;
            let source = path.display().to_string();
            Outcome::Block(block, path, source)
        }
        Task::LoadPattern(spec, close_gaps_mm) => {
            let pattern = workflows::inspect::PatternOptions {
                close_gaps_mm,
                ..Default::default()
            }
            .load(&spec)?;
            // Nothing to cut: refused, so the pattern and plan on screen are kept.
            if pattern.contours.is_empty() {
                let why: Vec<String> = pattern.issues.iter().map(|i| i.to_string()).collect();
                let open = pattern
                    .issues
                    .iter()
                    .any(|i| matches!(i, scenes::pattern::ContourIssue::Open(_)));
                anyhow::bail!(
                    "{spec}: no closed contour to cut{}; the pattern and plan loaded before are kept{}",
                    if why.is_empty() {
                        String::new()
                    } else {
                        format!(" ({})", why.join("; "))
                    },
                    if open {
                        " (to bridge a small gap: close gaps in the console, above the gap's size, then Load pattern again)"
                    } else {
                        ""
                    }
                );
            }
            Outcome::Pattern(spec, pattern)
        }
        Task::Scan(r) => {
            // Over the link the console holds, when it has connected (the camera rides on
            // that machine); else on a twin of its own.
            let mut report = workflows::scan::scan_on(&mut held(), &r, progress)?;
            let path = r
                .output
                .clone()
                .ok_or_else(|| anyhow::anyhow!("the scan request names no output map"))?;
            // The map moves to the session; the report keeps its figures.
            let block = std::mem::replace(&mut report.map, Block::empty(Vec::new()));
            Outcome::Scanned(Box::new(report), block, path)
        }
        Task::Plan(r) => {
            let report = workflows::plan::plan(&r, progress)?;
            let settings = report.settings.clone();
            let plan = r.output.clone().unwrap_or_default();
            let gcode = r.gcode.clone().unwrap_or_default();
            Outcome::Planned(Box::new(report), Box::new(settings), plan, gcode)
        }
        Task::Validate(r) => Outcome::Validated(workflows::risk::plan_risk(&r, progress)?),
        Task::Simulate(r) => {
            Outcome::Simulated(Box::new(workflows::simulate::simulate(&r, progress)?))
        }
        Task::Run(r) => Outcome::Ran(Box::new(workflows::machine::run_on(
            &mut held(),
            &r,
            progress,
        )?)),
        Task::Connect(r) => Outcome::Controller(Box::new(workflows::controller::connect_on(
            &mut held(),
            &r,
            progress,
        )?)),
        Task::Disconnect => {
            let mut link = held();
            let was_open = link.target().is_some();
            link.close();
            Outcome::Disconnected { was_open }
        }
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn an_error_chain_is_said_once() {
        #[derive(Debug)]
        struct Inner;
        impl std::fmt::Display for Inner {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "no closed contour")
            }
        }
        impl std::error::Error for Inner {}
        #[derive(Debug)]
        struct Outer(Inner);
        impl std::fmt::Display for Outer {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "part.svg: {}", self.0)
            }
        }
        impl std::error::Error for Outer {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        // `{:#}` says the cause twice; in words, once.
        let e = anyhow::Error::new(Outer(Inner));
        assert_eq!(
            format!("{e:#}"),
            "part.svg: no closed contour: no closed contour"
        );
        assert_eq!(
            workflows::in_words(e.as_ref()),
            "part.svg: no closed contour"
        );
        // Context that adds words keeps them.
        let e = e.context("loading the pattern");
        assert_eq!(
            workflows::in_words(e.as_ref()),
            "loading the pattern: part.svg: no closed contour"
        );
    }

    fn finish(r: Running) -> (Vec<Event>, Result<Box<Outcome>, String>) {
        let mut seen = Vec::new();
        loop {
            match r
                .rx
                .recv_timeout(std::time::Duration::from_secs(60))
                .unwrap()
            {
                Event::Done(d) => return (seen, d),
                e => seen.push(e),
            }
        }
    }

    #[test]
    fn a_bad_file_comes_back_as_an_error_that_names_it() {
        let r = spawn(
            Task::LoadBlock(PathBuf::from("/nonexistent/block.json")),
            || {},
        );
        let (_, done) = finish(r);
        let e = done.unwrap_err();
        assert!(e.contains("/nonexistent/block.json"), "{e}");
        let r = spawn(
            Task::LoadPattern("builtin:no_such_shape".into(), 0.0),
            || {},
        );
        let e = finish(r).1.unwrap_err();
        assert!(e.contains("no_such_shape"), "{e}");
    }

    #[test]
    fn progress_and_the_outcome_come_down_the_channel_and_wake_the_window() {
        let dir =
            std::env::temp_dir().join(format!("honeycut-console-worker-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let woken = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let w = woken.clone();
        let r = spawn(
            Task::Generate(GenerateRequest {
                size_mm: [150.0, 120.0],
                output: dir.join("b.json"),
                ..GenerateRequest::default()
            }),
            move || {
                w.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            },
        );
        let (events, done) = finish(r);
        match *done.unwrap() {
            Outcome::Block(b, p, _) => {
                assert!(b.walls.len() > 100);
                assert_eq!(p, dir.join("b.json"));
            }
            o => panic!("{o:?}"),
        }
        assert!(
            events.iter().any(|e| matches!(e, Event::Begin(..))),
            "{events:?}"
        );
        // Each event wakes the window after it is sent (so a woken window finds it):
        // the last wake may come just after the outcome was received.
        let t = std::time::Instant::now();
        while woken.load(std::sync::atomic::Ordering::Relaxed) < events.len() + 1 {
            assert!(
                t.elapsed().as_secs() < 10,
                "{} wakes for {} events",
                woken.load(std::sync::atomic::Ordering::Relaxed),
                events.len() + 1
            );
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
}
