//! The one interface every machine offers: the in-process twin ([`crate::twin`]) and a
//! GRBL-family controller over a serial port ([`crate::serial`]). Code above this trait
//! (the job runner, the CLI) cannot tell them apart.

use crate::grbl::{self, Flavour, State};
use crate::job::Job;
use serde::Serialize;

/// What the controller said about itself on connecting.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerInfo {
    pub flavour: Flavour,
    pub version: String,
    /// Planner blocks and receive-buffer bytes (`[OPT:]`, else GRBL's 15 and 128).
    pub planner_blocks: u32,
    pub rx_buffer_bytes: u32,
    /// The axes the firmware drives, by letter (`[AXS:4:XYZA]`; None when it does not
    /// say: GRBL 1.1 is XYZ unless built otherwise).
    pub axes: Option<String>,
    pub settings: grbl::Settings,
}

impl ControllerInfo {
    /// From the banner and the replies to `$I` (planner and buffer sizes in `[OPT:]`;
    /// GRBL's 15 blocks and 128 bytes when absent) and `$$` (the settings).
    pub fn from_replies(
        banner: grbl::Banner,
        replies: impl IntoIterator<Item = grbl::Reply>,
    ) -> Self {
        let mut info = ControllerInfo {
            flavour: banner.flavour,
            version: banner.version,
            planner_blocks: 15,
            rx_buffer_bytes: 128,
            axes: None,
            settings: grbl::Settings::default(),
        };
        for r in replies {
            match r {
                grbl::Reply::Feedback(k, v) if k == "OPT" => {
                    if let Some((b, rx)) = grbl::parse_opt(&v) {
                        info.planner_blocks = b;
                        info.rx_buffer_bytes = rx;
                    }
                }
                grbl::Reply::Feedback(k, v) if k == "AXS" => {
                    info.axes = v.split(':').nth(1).map(|a| a.trim().to_ascii_uppercase());
                }
                grbl::Reply::Setting(k, v) => info.settings.raw.push((k, v)),
                _ => {}
            }
        }
        info
    }
}

/// What the controller's status reports carry, from its `$10`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct StatusFields {
    /// `$10` as read.
    pub mask: u32,
    /// `MPos:` (else `WPos:`, the machine position then from `WCO:`).
    pub machine_position: bool,
    /// `Bf:`, the planner blocks and receive bytes free: the count of lines carried out.
    pub buffer: bool,
    /// `Ln:` for numbered lines: which line runs (grblHAL's bit 2; GRBL 1.1 sends it when
    /// built with it, as by default, whatever `$10` says).
    pub line_numbers: bool,
}

impl ControllerInfo {
    /// The status report's fields from `$10` (GRBL 1.1: bit 0 MPos, bit 1 Bf; grblHAL adds
    /// bit 2 Ln and more). None when the controller did not list `$10`.
    pub fn status_fields(&self) -> Option<StatusFields> {
        let mask = self.settings.get(10)?.max(0.0) as u32;
        Some(StatusFields {
            mask,
            machine_position: mask & 1 != 0,
            buffer: mask & 2 != 0,
            line_numbers: match self.flavour {
                Flavour::GrblHal => mask & 4 != 0,
                Flavour::Grbl => true,
            },
        })
    }
}

/// A snapshot of the machine.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MachineStatus {
    pub state: State,
    /// Machine position X, Y, Z, A (mm, degrees): the controller's own frame (after
    /// homing, stock GRBL's machine space is negative).
    pub mpos: [f64; 4],
    /// The work coordinate offset (`WCO:`, machine = work + offset) last reported; the
    /// program's coordinates are work coordinates. Zero until the controller reports one
    /// (every machine reads it on connecting).
    pub wco: [f64; 4],
    /// Whether the controller has reported its work offset (else `wco` is zero).
    pub wco_known: bool,
    /// Planner blocks free, when reported (`Bf:`).
    pub planner_free: Option<u32>,
    /// The number of the line whose block runs, when reported (`Ln:`, for numbered lines).
    pub line: Option<u32>,
    /// Current feed, units/min.
    pub feed: f64,
    /// Machine time (twin) or wall time since connecting (serial), s.
    pub time_s: f64,
    /// How many axes the report carried positions for (3 for a three-axis GRBL, 4 with
    /// A); the rest of `mpos` is 0, not read.
    pub axes_reported: usize,
}

impl MachineStatus {
    /// The position in work coordinates (the program's frame): machine − offset.
    pub fn work(&self) -> [f64; 4] {
        std::array::from_fn(|i| self.mpos[i] - self.wco[i])
    }
}

/// What the caller of [`Machine::stream`] wants after each event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Go on (after a hold: resume, `~`).
    Go,
    /// Feed hold (`!`): motion decelerates to a stop, the buffer is kept, the stream waits
    /// (its watchdogs too) until `Go`.
    Hold,
    /// End the stream ([`MachineError::Stopped`]; the caller stops safely).
    Stop,
}

/// Progress while streaming.
#[derive(Clone, Debug, PartialEq)]
pub enum StreamEvent {
    /// The controller accepted the job's line `line` (0-based).
    Acked { line: usize },
    /// Lines `0..lines` have been carried out (their motion is done).
    Executed { lines: usize },
    /// Lines `0..lines` have been sent.
    Sent { lines: usize },
    /// After a fault: motion is held and lines `0..lines` were carried out (exact: from
    /// the acknowledgements and the planner queue the held controller reports).
    Held { lines: usize },
    /// A status report arrived.
    Status(MachineStatus),
    /// The controller stood idle with motion still queued (`queued_blocks` when its
    /// reports say: `Bf:`), not held, and a cycle start (`~`) set it going. A stepper that
    /// runs dry stops the cycle, and a line that waits for the motion to end (the
    /// program's `M2`) does not start it again: without this the job stands still for good.
    CycleRestarted { queued_blocks: Option<usize> },
}

/// Every way talking to a machine goes wrong, with what it means.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum MachineError {
    #[error("job line {line} ({text:?}) was refused: error:{code}: {message}")]
    Rejected {
        line: usize,
        text: String,
        code: u16,
        message: &'static str,
    },
    #[error("the controller raised ALARM:{code}: {message}")]
    Alarm { code: u16, message: &'static str },
    #[error("the controller sent a garbled reply {reply:?}: the line it answers is in doubt")]
    Garbled { reply: String },
    #[error("watchdog: {what} for {secs:.1} s; the link or the controller has hung")]
    Watchdog { what: &'static str, secs: f64 },
    #[error(
        "the connection to {port} was lost ({why}); check the cable and the controller's power"
    )]
    Disconnected { port: String, why: String },
    #[error("no GRBL or grblHAL banner from {port} within {secs:.1} s (is it the controller's port and baud rate?)")]
    NoController { port: String, secs: f64 },
    #[error("cannot open {port}: {why}")]
    Open { port: String, why: String },
    #[error("{what} refused: {message}")]
    Refused { what: String, message: String },
    #[error("stopped: {why}")]
    Stopped { why: String },
}

impl MachineError {
    /// The fault an `error:N` or `ALARM:N` reply to a command `line` means, if it is one.
    pub fn from_reply(line: &str, reply: &grbl::Reply) -> Option<MachineError> {
        match reply {
            grbl::Reply::Error(code) => Some(MachineError::Refused {
                what: line.to_string(),
                message: format!("error:{code}: {}", grbl::error_message(*code)),
            }),
            grbl::Reply::Alarm(code) => Some(MachineError::Alarm {
                code: *code,
                message: grbl::alarm_message(*code),
            }),
            _ => None,
        }
    }

    /// For a fault met while streaming with the controller still answering, how many
    /// lines its own reply answered (a garbled reply: one, taken as accepted; a refusal:
    /// none accepted; a stop asked for by the operator: none). None when the held
    /// controller's queue cannot tell what ran (an alarm flushed it; the link or the
    /// controller is gone).
    ///
    /// An operator's stop must be counted from the held queue, not from where the head
    /// stands: at a cut's place with the knife up the head is both before the plunge and
    /// after its retract (found on the real grblHAL core, whose whole short job sits in
    /// its 100-block planner, so every line is acknowledged long before it runs).
    pub fn lines_answered(&self) -> Option<usize> {
        match self {
            // The refused line is answered (by its error) and made no block: count it
            // with `blocks_without`.
            MachineError::Garbled { .. } | MachineError::Rejected { .. } => Some(1),
            MachineError::Refused { .. } | MachineError::Stopped { .. } => Some(0),
            _ => None,
        }
    }

    /// Can the controller still take commands (to raise the knife)?
    pub fn link_alive(&self) -> bool {
        !matches!(
            self,
            MachineError::Disconnected { .. } | MachineError::Open { .. }
        )
    }
}

/// How long [`Machine::status`] waits for a reply before it sends `?` again, s (on a
/// link, wall-clock time; on the twin, its own): a line can lose a byte, and the grblHAL
/// Simulator now and then loses a `?` that arrives as a jog ends.
pub const STATUS_ASK_AGAIN_S: f64 = 0.25;

/// A machine the job runner drives.
pub trait Machine {
    /// A name for messages ("twin", the port path).
    fn name(&self) -> String;
    /// Opens the link and reads what the controller is (banner, `$I`, `$$`).
    fn connect(&mut self) -> Result<ControllerInfo, MachineError>;
    /// Runs the homing cycle (`$H`).
    fn home(&mut self) -> Result<(), MachineError>;
    /// Clears an alarm without homing (`$X`).
    fn unlock(&mut self) -> Result<(), MachineError>;
    /// Sets work coordinates so that machine = work + `offset` (`G10 L2 P1`).
    fn set_work_origin(&mut self, offset: [f64; 4]) -> Result<(), MachineError>;
    /// Asks for a status report.
    fn status(&mut self) -> Result<MachineStatus, MachineError>;
    /// Sends one line and waits for its `ok`, then until the motion is done.
    fn command(&mut self, line: &str) -> Result<(), MachineError>;
    /// Sends one line and waits for its answer only, not for any motion: the fault for an
    /// `error:N` or `ALARM:N` (check mode: the controller parses lines without moving).
    fn send(&mut self, line: &str) -> Result<(), MachineError>;
    /// Streams the job, keeping the controller's buffers full, until every line is
    /// acknowledged and carried out; any fault returns at once (the caller stops safely).
    /// What `events` returns holds, resumes or stops the stream ([`Flow`]); while held the
    /// status is still polled and reported.
    fn stream(
        &mut self,
        job: &Job,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
    ) -> Result<(), MachineError>;
    /// Feed hold (`!`): motion decelerates to a stop, the buffer is kept.
    fn feed_hold(&mut self) -> Result<(), MachineError>;
    /// Resume after a hold (`~`).
    fn resume(&mut self) -> Result<(), MachineError>;
    /// Soft reset (Ctrl-X): stops everything and flushes the buffers.
    fn reset(&mut self) -> Result<(), MachineError>;
    /// Jog cancel (0x85): a jog in progress stops and the queued jog moves are dropped.
    fn jog_cancel(&mut self) -> Result<(), MachineError>;
    /// Lets `secs` pass between status polls: the wall clock on a real link, the twin's
    /// own clock (paced to its speed) in process.
    fn dwell(&mut self, secs: f64);
    /// Closes the link and opens it again (after a disconnect), without resetting the
    /// controller (it may be moving).
    fn reconnect(&mut self) -> Result<Reconnected, MachineError>;
}

/// A link opened again.
#[derive(Clone, Debug, PartialEq)]
pub struct Reconnected {
    pub info: ControllerInfo,
    /// The controller greeted us (a banner): it restarted while the link was down (an
    /// Arduino resets when its port opens), and its position is gone.
    pub restarted: bool,
}

/// Reads one reply while streaming: `Ok(true)` for an `ok`, `Ok(false)` for lines that
/// need nothing (messages, settings), a fault otherwise. Status reports and banners are
/// the caller's.
pub fn classify(reply: &grbl::Reply, job: &Job, acked: usize) -> Result<bool, MachineError> {
    use grbl::Reply;
    match reply {
        Reply::Ok => Ok(true),
        Reply::Error(code) => Err(MachineError::Rejected {
            line: job.source_line.get(acked).copied().unwrap_or(0),
            text: job.lines.get(acked).cloned().unwrap_or_default(),
            code: *code,
            message: grbl::error_message(*code),
        }),
        Reply::Alarm(code) => Err(MachineError::Alarm {
            code: *code,
            message: grbl::alarm_message(*code),
        }),
        Reply::Banner(_) => Err(MachineError::Refused {
            what: "the job".into(),
            message: "the controller restarted (banner) in the middle of the job".into(),
        }),
        Reply::Other(text) => Err(MachineError::Garbled {
            reply: text.clone(),
        }),
        Reply::Status(_) | Reply::Setting(..) | Reply::Feedback(..) => Ok(false),
    }
}

/// A status report as [`MachineStatus`] (missing axes are 0; WPos + WCO when no MPos).
pub fn machine_status(
    r: &grbl::StatusReport,
    last_wco: Option<&[f64]>,
    time_s: f64,
) -> Option<MachineStatus> {
    let p = r.machine_position(last_wco)?;
    let wco = r.wco.as_deref().or(last_wco).unwrap_or(&[]);
    Some(MachineStatus {
        state: r.state?,
        mpos: std::array::from_fn(|i| p.get(i).copied().unwrap_or(0.0)),
        wco: std::array::from_fn(|i| wco.get(i).copied().unwrap_or(0.0)),
        wco_known: r.wco.is_some() || last_wco.is_some(),
        planner_free: r.buffer.map(|b| b.0),
        line: r.line,
        feed: r.feed_speed.map_or(0.0, |f| f.0),
        time_s,
        axes_reported: p.len().min(4),
    })
}

/// `blocks_prefix` with line `refused` making no block: the controller refused it. The
/// count of lines carried out after an error needs it: GRBL 1.1 has no error latch and
/// runs the lines after the refused one.
pub fn blocks_without(blocks_prefix: &[usize], refused: Option<usize>) -> Vec<usize> {
    let Some(r) = refused.filter(|&r| r + 1 < blocks_prefix.len()) else {
        return blocks_prefix.to_vec();
    };
    let made = blocks_prefix[r + 1] - blocks_prefix[r];
    blocks_prefix
        .iter()
        .enumerate()
        .map(|(i, &b)| if i > r { b - made } else { b })
        .collect()
}

/// Lines of a job carried out, from the count of planner blocks acknowledged and those
/// still queued: `blocks_prefix[i]` = blocks made by lines `0..i`.
pub fn executed_lines(
    blocks_prefix: &[usize],
    acked_lines: usize,
    blocks_in_queue: usize,
) -> usize {
    let acked_blocks = blocks_prefix.get(acked_lines).copied().unwrap_or(0);
    let done_blocks = acked_blocks.saturating_sub(blocks_in_queue);
    // The most lines 0..k, among those acknowledged, whose blocks are all done.
    let Some(last) = blocks_prefix.len().checked_sub(1) else {
        return 0;
    };
    blocks_prefix[..=acked_lines.min(last)]
        .partition_point(|&b| b <= done_blocks)
        .saturating_sub(1)
}

/// A machine already connected, lent to the runner or to a jog: its `connect` resets
/// nothing and re-opens nothing — it asks for a status to see the controller still
/// answers and gives back what the first connection read. A held link (the console's
/// connection between steps) stays as it was: on a board that restarts when its port
/// opens (an Arduino's GRBL) a re-opened port would lose the homed position.
pub struct AlreadyConnected<'a> {
    pub machine: &'a mut dyn Machine,
    pub info: ControllerInfo,
}

impl Machine for AlreadyConnected<'_> {
    fn name(&self) -> String {
        self.machine.name()
    }
    fn connect(&mut self) -> Result<ControllerInfo, MachineError> {
        self.machine.status()?;
        Ok(self.info.clone())
    }
    fn home(&mut self) -> Result<(), MachineError> {
        self.machine.home()
    }
    fn unlock(&mut self) -> Result<(), MachineError> {
        self.machine.unlock()
    }
    fn set_work_origin(&mut self, offset: [f64; 4]) -> Result<(), MachineError> {
        self.machine.set_work_origin(offset)
    }
    fn status(&mut self) -> Result<MachineStatus, MachineError> {
        self.machine.status()
    }
    fn command(&mut self, line: &str) -> Result<(), MachineError> {
        self.machine.command(line)
    }
    fn send(&mut self, line: &str) -> Result<(), MachineError> {
        self.machine.send(line)
    }
    fn stream(
        &mut self,
        job: &Job,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
    ) -> Result<(), MachineError> {
        self.machine.stream(job, events)
    }
    fn feed_hold(&mut self) -> Result<(), MachineError> {
        self.machine.feed_hold()
    }
    fn resume(&mut self) -> Result<(), MachineError> {
        self.machine.resume()
    }
    fn reset(&mut self) -> Result<(), MachineError> {
        self.machine.reset()
    }
    fn jog_cancel(&mut self) -> Result<(), MachineError> {
        self.machine.jog_cancel()
    }
    fn dwell(&mut self, secs: f64) {
        self.machine.dwell(secs)
    }
    fn reconnect(&mut self) -> Result<Reconnected, MachineError> {
        self.machine.reconnect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn executed_lines_follow_the_queue() {
        // Lines: 0 no block, 1 block, 2 block, 3 no block, 4 block.
        let prefix = [0, 0, 1, 2, 2, 3];
        // Nothing acked.
        assert_eq!(executed_lines(&prefix, 0, 0), 0);
        // Line 0 acked (no block): done.
        assert_eq!(executed_lines(&prefix, 1, 0), 1);
        // Lines 0..3 acked, both blocks queued: only line 0 done.
        assert_eq!(executed_lines(&prefix, 3, 2), 1);
        // One block done: lines 0, 1.
        assert_eq!(executed_lines(&prefix, 3, 1), 2);
        // All four acked, none queued: 0..4 done.
        assert_eq!(executed_lines(&prefix, 4, 0), 4);
        assert_eq!(executed_lines(&prefix, 5, 1), 4);
        assert_eq!(executed_lines(&prefix, 5, 0), 5);
    }
}
