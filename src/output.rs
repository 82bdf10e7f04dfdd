//! Printing: text for people, JSON for scripts, progress bars on stderr.

use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Mutex;
use std::time::Duration;
use workflows::{Cancel, Progress};

/// How the CLI shows a workflow's report and its progress.
pub struct Output {
    pub json: bool,
    /// Set by Ctrl-C: a running job stops safely (knife up, journal kept).
    pub stop: Cancel,
    bar: Mutex<Option<ProgressBar>>,
}

impl Output {
    pub fn new(json: bool, stop: Cancel) -> Self {
        Output {
            json,
            stop,
            bar: Mutex::new(None),
        }
    }

    /// Prints the report as JSON when asked, else its text.
    pub fn report<T: serde::Serialize + std::fmt::Display>(&self, value: &T) -> anyhow::Result<()> {
        if self.json {
            self.print(&format!("{}\n", serde_json::to_string_pretty(value)?))
        } else {
            self.print(&value.to_string())
        }
    }

    /// Writes `text` to stdout; a reader that went away (`| head`) ends the output
    /// quietly instead of a panic.
    pub fn print(&self, text: &str) -> anyhow::Result<()> {
        use std::io::Write as _;
        let mut out = std::io::stdout().lock();
        match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            r => Ok(r?),
        }
    }
}

impl Progress for Output {
    /// A bar (or a spinner for a step without a count) on stderr, hidden in JSON mode.
    fn begin(&self, step: &str, total: Option<u64>) {
        let pb = match (self.json, total) {
            (true, _) => ProgressBar::hidden(),
            (false, Some(n)) => {
                let pb = ProgressBar::new(n);
                pb.set_style(
                    ProgressStyle::with_template(
                        "{msg} [{bar:30}] {pos}/{len} {elapsed} (eta {eta})",
                    )
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
                );
                pb
            }
            (false, None) => {
                let pb = ProgressBar::new_spinner();
                pb.set_style(
                    ProgressStyle::with_template("{spinner} {msg} {elapsed}")
                        .unwrap_or_else(|_| ProgressStyle::default_spinner()),
                );
                pb.enable_steady_tick(Duration::from_millis(100));
                pb
            }
        };
        pb.set_message(step.to_string());
        if let Ok(mut b) = self.bar.lock() {
            if let Some(old) = b.replace(pb) {
                old.finish_and_clear();
            }
        }
    }
    fn set(&self, done: u64) {
        if let Ok(b) = self.bar.lock() {
            if let Some(pb) = b.as_ref() {
                pb.set_position(done);
            }
        }
    }
    fn end(&self) {
        if let Ok(mut b) = self.bar.lock() {
            if let Some(pb) = b.take() {
                pb.finish_and_clear();
            }
        }
    }
    fn warn(&self, message: &str) {
        eprintln!("warning: {message}");
    }
    fn cancelled(&self) -> bool {
        self.stop.is_set()
    }
}
