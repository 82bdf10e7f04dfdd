//! How a workflow tells its caller how far it is, and how the caller stops it.
//!
//! The CLI shows indicatif bars; the console sends the same calls down a channel to its
//! window. A workflow asks [`Progress::cancelled`] between its steps (frames, cuts, load
//! increments, program lines) and stops cleanly when told: a running machine stops safely
//! (feed hold, knife up) and keeps its journal.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pub use driver::grbl::State as MachineState;

/// What a running machine says of itself at one status report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MachineReading {
    /// Its clock (twin: machine time; serial: since connecting), s.
    pub time_s: f64,
    /// Idle, Run, Hold, Alarm, Door, …
    pub state: MachineState,
    /// The head in work coordinates (the program's frame: X, Y, Z mm, A degrees).
    pub work_mm: [f64; 4],
    /// The work coordinate offset (machine = work + offset).
    pub work_offset_mm: [f64; 4],
    /// The program line it is carrying out (`Ln:`), where it says.
    pub line: Option<u32>,
}

impl MachineReading {
    pub fn of(s: &driver::machine::MachineStatus) -> Self {
        MachineReading {
            time_s: s.time_s,
            state: s.state,
            work_mm: s.work(),
            work_offset_mm: s.wco,
            line: s.line,
        }
    }
}

/// What a workflow reports while it runs. Every method has a default that ignores it.
pub trait Progress: Send + Sync {
    /// A step begins: `total` items to do, or `None` for a step without a count.
    fn begin(&self, _step: &str, _total: Option<u64>) {}
    /// `done` items of the current step are done.
    fn set(&self, _done: u64) {}
    /// The current step is over.
    fn end(&self) {}
    /// Something went wrong that does not stop the workflow (a Rerun viewer that went
    /// away, say): said once, the work goes on.
    fn warn(&self, _message: &str) {}
    /// What a running machine says of itself: its state, where its head is and the line it
    /// runs; the console draws it live. Sent at the rate the controller is polled.
    fn machine_status(&self, _reading: &MachineReading) {}
    /// A camera frame as a scan takes it: frame `frame` (from 1) of `total`, where its
    /// optical axis met the block (machine frame, mm), what it covers there (mm), and its
    /// grey picture, `width` × `height` pixels row by row: the console shows it live.
    fn camera_frame(&self, _frame: &CameraFrame<'_>) {}
    /// Whether the caller asked the workflow to stop.
    fn cancelled(&self) -> bool {
        false
    }
    /// Whether the caller asks a running job to hold (feed hold) now; it resumes when this
    /// turns false again. Polled while a job runs.
    fn held(&self) -> bool {
        false
    }
}

/// Which frame of a scan, and where: frame `frame` (from 1) of `total`, where its optical
/// axis met the block (machine frame) and what it covers there, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameInfo {
    pub frame: usize,
    pub total: usize,
    pub axis_at_mm: [f64; 2],
    pub view_mm: [f64; 2],
}

/// A camera frame as a scan takes it ([`Progress::camera_frame`]).
#[derive(Clone, Copy, Debug)]
pub struct CameraFrame<'a> {
    pub info: FrameInfo,
    pub width: usize,
    pub height: usize,
    pub grey: &'a [u8],
}

/// Progress nobody watches, with a stop flag.
#[derive(Clone, Default)]
pub struct Quiet {
    pub stop: Cancel,
}

impl Progress for Quiet {
    fn cancelled(&self) -> bool {
        self.stop.is_set()
    }
}

/// A stop request shared between the caller and a running workflow.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn new() -> Self {
        Cancel::default()
    }
    /// Asks the workflow to stop.
    pub fn set(&self) {
        self.0.store(true, Ordering::Relaxed)
    }
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
    /// Takes the request back (a hold let go).
    pub fn clear(&self) {
        self.0.store(false, Ordering::Relaxed)
    }
    /// The flag itself, for the layers below that take one (the job runner).
    pub fn flag(&self) -> Arc<AtomicBool> {
        self.0.clone()
    }
}

/// A step that ends when dropped (so an early return ends it too).
pub(crate) struct Step<'p> {
    progress: &'p dyn Progress,
}

impl<'p> Step<'p> {
    pub(crate) fn new(progress: &'p dyn Progress, step: &str, total: Option<u64>) -> Self {
        progress.begin(step, total);
        Step { progress }
    }
    pub(crate) fn set(&self, done: u64) {
        self.progress.set(done)
    }
}

impl Drop for Step<'_> {
    fn drop(&mut self) {
        self.progress.end()
    }
}

/// Says the first of a series of errors of the same kind once, through
/// [`Progress::warn`], and counts the rest (a recording that fails every frame is one
/// warning, not thousands).
pub(crate) struct WarnOnce<'p> {
    progress: &'p dyn Progress,
    said: std::sync::atomic::AtomicUsize,
    what: &'static str,
}

impl<'p> WarnOnce<'p> {
    pub(crate) fn new(progress: &'p dyn Progress, what: &'static str) -> Self {
        WarnOnce {
            progress,
            said: Default::default(),
            what,
        }
    }
    /// Reports `r`'s error the first time one comes.
    pub(crate) fn check<E: std::fmt::Display>(&self, r: Result<(), E>) {
        if let Err(e) = r {
            if self.said.fetch_add(1, Ordering::Relaxed) == 0 {
                self.progress
                    .warn(&format!("{}: {e} (the work goes on without it)", self.what));
            }
        }
    }
    /// How many errors there were.
    pub(crate) fn count(&self) -> usize {
        self.said.load(Ordering::Relaxed)
    }
}
