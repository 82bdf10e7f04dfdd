//! A GRBL 1.1 or grblHAL controller on a serial port (the `serialport` crate), as a
//! [`Machine`]: banner detection, `$I` and `$$`, character-counting streaming that keeps
//! the controller's receive buffer full, status polling, real-time commands, a watchdog
//! and disconnect detection. A reader thread turns bytes into lines; everything else runs
//! on the caller's thread.

use crate::grbl::{self, Reply};
use crate::job::Job;
use crate::machine::{
    blocks_without, classify, executed_lines, machine_status, ControllerInfo, Flow, Machine,
    MachineError, MachineStatus, Reconnected, StreamEvent,
};
use std::collections::VecDeque;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Clone, Debug)]
pub struct SerialConfig {
    pub port: String,
    pub baud: u32,
    /// Status polls per second while streaming (GRBL advises ≤ 5 Hz).
    pub status_hz: f64,
    /// No status reply for this long → stop.
    pub watchdog_s: f64,
    /// No `ok` and no motion for this long → stop.
    pub progress_timeout_s: f64,
    /// How long to wait for the banner.
    pub connect_timeout_s: f64,
    /// How long a dropped port may take to come back.
    pub reconnect_timeout_s: f64,
}

impl SerialConfig {
    pub fn new(port: &str) -> Self {
        SerialConfig {
            port: port.to_string(),
            baud: 115_200,
            status_hz: 5.0,
            watchdog_s: 2.0,
            progress_timeout_s: 30.0,
            connect_timeout_s: 3.0,
            reconnect_timeout_s: 5.0,
        }
    }
}

enum Incoming {
    Line(String),
    Closed(String),
}

struct Link {
    port: serialport::TTYPort,
    lines: Receiver<Incoming>,
    stop: Arc<AtomicBool>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Give the device back for the next opener (a pty stays a tty while its other
        // side is open, exclusive mode included).
        let _ = self.port.set_exclusive(false);
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
    }
}

/// How long an open waits for the port's lock to come free: a sender that has just
/// closed it can hold it a little longer (a child process it was starting holds its
/// descriptors until it runs its program).
const PORT_LOCK_WAIT: Duration = Duration::from_secs(2);

/// How long a controller may stand idle with motion queued before the driver starts the
/// cycle itself: past the moment GRBL starts one on its own (its input run dry, or the
/// planner full), and at least two status reports at the default 5 Hz.
const CYCLE_START_AFTER: Duration = Duration::from_millis(500);

/// Opens `port` for this sender alone (serialport's exclusive lock), waiting up to
/// [`PORT_LOCK_WAIT`] while another opener still holds it.
fn open_port(port: &str, baud: u32) -> Result<serialport::TTYPort, MachineError> {
    let t0 = Instant::now();
    loop {
        match serialport::new(port, baud)
            .timeout(Duration::from_millis(50))
            .open_native()
        {
            Ok(p) => return Ok(p),
            Err(e) if is_held(&e) && t0.elapsed() < PORT_LOCK_WAIT => {
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => {
                let why = if is_held(&e) {
                    format!(
                        "another program holds it open ({e}); close that program (a sender, \
                         a terminal, socat) or choose another port"
                    )
                } else {
                    e.to_string()
                };
                return Err(MachineError::Open {
                    port: port.to_string(),
                    why,
                });
            }
        }
    }
}

/// serialport's error when another opener holds the port's lock (`flock`).
fn is_held(e: &serialport::Error) -> bool {
    e.kind() == serialport::ErrorKind::NoDevice && e.description.contains("lock")
}

pub struct SerialMachine {
    cfg: SerialConfig,
    link: Option<Link>,
    info: Option<ControllerInfo>,
    opened: Instant,
    wco: Option<Vec<f64>>,
}

impl SerialMachine {
    pub fn new(cfg: SerialConfig) -> Self {
        SerialMachine {
            cfg,
            link: None,
            info: None,
            opened: Instant::now(),
            wco: None,
        }
    }

    fn disconnected(&self, why: impl ToString) -> MachineError {
        MachineError::Disconnected {
            port: self.cfg.port.clone(),
            why: why.to_string(),
        }
    }

    fn open(&mut self) -> Result<(), MachineError> {
        self.link = None;
        let port = open_port(&self.cfg.port, self.cfg.baud)?;
        let mut reader_port = port.try_clone_native().map_err(|e| MachineError::Open {
            port: self.cfg.port.clone(),
            why: e.to_string(),
        })?;
        let (tx, rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let reader = std::thread::spawn(move || {
            let mut buf = [0u8; 512];
            let mut line = Vec::new();
            while !stop2.load(Ordering::Relaxed) {
                match reader_port.read(&mut buf) {
                    Ok(0) => {
                        let _ = tx.send(Incoming::Closed("end of stream".into()));
                        return;
                    }
                    Ok(n) => {
                        for &b in &buf[..n] {
                            match b {
                                b'\n' => {
                                    let text = String::from_utf8_lossy(&line).trim().to_string();
                                    line.clear();
                                    if !text.is_empty() && tx.send(Incoming::Line(text)).is_err() {
                                        return;
                                    }
                                }
                                b'\r' => {}
                                _ => line.push(b),
                            }
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => {
                        let _ = tx.send(Incoming::Closed(e.to_string()));
                        return;
                    }
                }
            }
        });
        self.link = Some(Link {
            port,
            lines: rx,
            stop,
            reader: Some(reader),
        });
        self.opened = Instant::now();
        Ok(())
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), MachineError> {
        let Some(link) = self.link.as_mut() else {
            return Err(self.disconnected("not connected"));
        };
        let r = link.port.write_all(bytes).and_then(|_| link.port.flush());
        match r {
            Ok(()) => Ok(()),
            Err(e) => {
                self.link = None;
                Err(self.disconnected(e))
            }
        }
    }

    /// The next line within `timeout`; None on timeout.
    fn next_line(&mut self, timeout: Duration) -> Result<Option<String>, MachineError> {
        let Some(link) = self.link.as_ref() else {
            return Err(self.disconnected("not connected"));
        };
        match link.lines.recv_timeout(timeout) {
            Ok(Incoming::Line(l)) => Ok(Some(l)),
            Ok(Incoming::Closed(why)) => {
                self.link = None;
                Err(self.disconnected(why))
            }
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                self.link = None;
                Err(self.disconnected("the reader stopped"))
            }
        }
    }

    /// Sends a line and collects replies to its `ok` (or fails on `error`/`ALARM`).
    fn request(&mut self, line: &str, timeout_s: f64) -> Result<Vec<Reply>, MachineError> {
        self.request_with(line, timeout_s, &|_| false)
    }

    /// `request`, passing over the `ALARM:N` lines that `is_news(N)` says are not its
    /// answer: a controller locked at power-on announces `ALARM:11` after its banner,
    /// sometimes only after the next line was sent (the real grblHAL core does); `$I`
    /// and `$$` work in alarm, and `$H` never fails with 11.
    fn request_with(
        &mut self,
        line: &str,
        timeout_s: f64,
        is_news: &dyn Fn(u16) -> bool,
    ) -> Result<Vec<Reply>, MachineError> {
        self.write(format!("{line}\n").as_bytes())?;
        let t0 = Instant::now();
        let mut out = Vec::new();
        loop {
            let left = timeout_s - t0.elapsed().as_secs_f64();
            if left <= 0.0 {
                return Err(MachineError::Watchdog {
                    what: "no answer to a command",
                    secs: timeout_s,
                });
            }
            let Some(l) = self.next_line(Duration::from_secs_f64(left.min(0.1)))? else {
                continue;
            };
            let r = Reply::parse(&l);
            if matches!(r, Reply::Alarm(code) if is_news(code)) {
                continue;
            }
            if let Some(fault) = MachineError::from_reply(line, &r) {
                return Err(fault);
            }
            match &r {
                Reply::Ok => return Ok(out),
                Reply::Status(s) => {
                    if s.wco.is_some() {
                        self.wco = s.wco.clone();
                    }
                }
                _ => out.push(r),
            }
        }
    }

    /// The work offset (the program is in work coordinates): from the status reports,
    /// which carry `WCO:` in the first one or two after a reset (grblHAL puts the
    /// overrides first) and then every 10 to 30; else (`$10` without it) from `$#` and `$G`.
    fn read_work_offset(&mut self) -> Result<(), MachineError> {
        self.wco = None;
        for _ in 0..3 {
            if self.status()?.wco_known {
                return Ok(());
            }
        }
        let mut replies = self.request_with("$#", 2.0, &|_| true)?;
        replies.extend(self.request_with("$G", 2.0, &|_| true)?);
        self.wco = grbl::work_offset_from(&replies).map(|o| o.to_vec());
        Ok(())
    }

    fn parse_status(&mut self, s: &grbl::StatusReport) -> Option<MachineStatus> {
        if s.wco.is_some() {
            self.wco = s.wco.clone();
        }
        machine_status(s, self.wco.as_deref(), self.opened.elapsed().as_secs_f64())
    }

    fn wait_idle(&mut self, timeout_s: f64) -> Result<MachineStatus, MachineError> {
        let t0 = Instant::now();
        loop {
            let st = self.status()?;
            if st.state == grbl::State::Idle {
                return Ok(st);
            }
            if t0.elapsed().as_secs_f64() > timeout_s {
                return Err(MachineError::Watchdog {
                    what: "the motion did not finish",
                    secs: timeout_s,
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Machine for SerialMachine {
    fn name(&self) -> String {
        self.cfg.port.clone()
    }

    fn connect(&mut self) -> Result<ControllerInfo, MachineError> {
        self.open()?;
        // A board that resets on open greets us; one that does not gets a soft reset.
        let mut banner = None;
        let t0 = Instant::now();
        let mut reset_sent = false;
        while banner.is_none() {
            let waited = t0.elapsed().as_secs_f64();
            if waited > self.cfg.connect_timeout_s {
                return Err(MachineError::NoController {
                    port: self.cfg.port.clone(),
                    secs: waited,
                });
            }
            if !reset_sent && waited > 0.3 {
                self.write(&[grbl::realtime::SOFT_RESET])?;
                reset_sent = true;
            }
            if let Some(l) = self.next_line(Duration::from_millis(50))? {
                banner = grbl::Banner::parse(&l);
            }
        }
        let banner = banner.ok_or_else(|| self.disconnected("no banner"))?;
        // Let the start-up messages pass.
        while self.next_line(Duration::from_millis(30))?.is_some() {}
        let mut replies = self.request_with("$I", 2.0, &|_| true)?;
        replies.extend(self.request_with("$$", 2.0, &|_| true)?);
        let info = ControllerInfo::from_replies(banner, replies);
        self.info = Some(info.clone());
        self.read_work_offset()?;
        Ok(info)
    }

    fn home(&mut self) -> Result<(), MachineError> {
        self.request_with("$H", 120.0, &|code| code == 11)
            .map(|_| ())
    }

    fn unlock(&mut self) -> Result<(), MachineError> {
        self.request("$X", 2.0).map(|_| ())
    }

    fn set_work_origin(&mut self, offset: [f64; 4]) -> Result<(), MachineError> {
        self.request(
            &format!(
                "G10 L2 P1 X{:.4} Y{:.4} Z{:.4} A{:.4}",
                offset[0], offset[1], offset[2], offset[3]
            ),
            2.0,
        )?;
        // Read back what the controller now applies (G54 and any G92 or tool offset).
        self.read_work_offset()
    }

    /// One status report. A `?` left unanswered is asked again every
    /// [`crate::machine::STATUS_ASK_AGAIN_S`]: a line can lose a byte, and the grblHAL Simulator loses one
    /// that arrives as a jog ends now and then (seen in the traffic on its pty: no reply
    /// until the next `?`; its "atomic" flag set and clear are plain read-modify-writes
    /// across its threads, the interrupt lock commented out in its `driver.c`). The
    /// watchdog counts from the first.
    fn status(&mut self) -> Result<MachineStatus, MachineError> {
        self.write(&[grbl::realtime::STATUS])?;
        let t0 = Instant::now();
        let mut asked = t0;
        loop {
            let left = self.cfg.watchdog_s - t0.elapsed().as_secs_f64();
            if left <= 0.0 {
                return Err(MachineError::Watchdog {
                    what: "no status reply",
                    secs: self.cfg.watchdog_s,
                });
            }
            if asked.elapsed().as_secs_f64() >= crate::machine::STATUS_ASK_AGAIN_S {
                self.write(&[grbl::realtime::STATUS])?;
                asked = Instant::now();
            }
            if let Some(l) = self.next_line(Duration::from_secs_f64(left.min(0.1)))? {
                if let Reply::Status(s) = Reply::parse(&l) {
                    if let Some(st) = self.parse_status(&s) {
                        return Ok(st);
                    }
                }
            }
        }
    }

    fn command(&mut self, line: &str) -> Result<(), MachineError> {
        self.request(line, self.cfg.watchdog_s)?;
        self.wait_idle(self.cfg.progress_timeout_s).map(|_| ())
    }

    fn send(&mut self, line: &str) -> Result<(), MachineError> {
        self.request(line, self.cfg.watchdog_s).map(|_| ())
    }

    fn stream(
        &mut self,
        job: &Job,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
    ) -> Result<(), MachineError> {
        let mut acked = 0usize;
        let r = self.stream_counting(job, events, &mut acked);
        if let Err(fault) = &r {
            if let Some(extra) = fault.lines_answered() {
                let refused = matches!(fault, MachineError::Rejected { .. }).then_some(acked);
                acked += extra;
                if let Some(lines) = self.hold_and_count(job, &mut acked, refused, events) {
                    events(StreamEvent::Held { lines });
                }
            }
        }
        r
    }

    fn feed_hold(&mut self) -> Result<(), MachineError> {
        self.write(&[grbl::realtime::FEED_HOLD])
    }

    fn resume(&mut self) -> Result<(), MachineError> {
        self.write(&[grbl::realtime::CYCLE_START])
    }

    fn reset(&mut self) -> Result<(), MachineError> {
        self.reset_and_wait()
    }

    fn jog_cancel(&mut self) -> Result<(), MachineError> {
        self.write(&[grbl::realtime::JOG_CANCEL])
    }

    fn dwell(&mut self, secs: f64) {
        if secs > 0.0 && secs.is_finite() {
            std::thread::sleep(Duration::from_secs_f64(secs));
        }
    }

    fn reconnect(&mut self) -> Result<Reconnected, MachineError> {
        self.reconnect_port()
    }
}

impl SerialMachine {
    /// After a fault while the controller still answers: feed hold, then read the replies
    /// still coming (the controller keeps filling its planner while held) until it reports
    /// the hold complete; `ok`s before the first error count as acknowledged. Returns the
    /// lines carried out, from the acknowledgements and the queue left in the planner.
    fn hold_and_count(
        &mut self,
        job: &Job,
        acked: &mut usize,
        refused: Option<usize>,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
    ) -> Option<usize> {
        let planner_blocks = self.info.as_ref()?.planner_blocks;
        self.write(&[grbl::realtime::FEED_HOLD]).ok()?;
        let t0 = Instant::now();
        let mut counting = true;
        let mut last_reply = Instant::now();
        let mut last_poll = Instant::now() - Duration::from_secs(1);
        while t0.elapsed() < Duration::from_secs(2) {
            if last_poll.elapsed() > Duration::from_millis(30) {
                self.write(&[grbl::realtime::STATUS]).ok()?;
                last_poll = Instant::now();
            }
            let Ok(line) = self.next_line(Duration::from_millis(5)) else {
                return None;
            };
            let Some(l) = line else { continue };
            match Reply::parse(&l) {
                Reply::Status(s) => {
                    let st = self.parse_status(&s)?;
                    let settled = matches!(
                        st.state,
                        grbl::State::Hold { complete: true } | grbl::State::Idle
                    );
                    if settled && last_reply.elapsed() > Duration::from_millis(60) {
                        // Held in a line: those before it ran (its number says which).
                        let by_line = st
                            .line
                            .filter(|_| matches!(st.state, grbl::State::Hold { .. }))
                            .and_then(|n| job.executed_at_line_number(n));
                        if let Some(done) = by_line {
                            return Some(done.min(*acked));
                        }
                        let queued = planner_blocks.saturating_sub(st.planner_free?) as usize;
                        let prefix = blocks_without(&job.blocks_prefix, refused);
                        return Some(executed_lines(&prefix, *acked, queued));
                    }
                    if st.state == grbl::State::Alarm {
                        return None;
                    }
                }
                Reply::Ok if counting => {
                    *acked += 1;
                    last_reply = Instant::now();
                    events(StreamEvent::Acked { line: *acked - 1 });
                }
                Reply::Error(_) | Reply::Alarm(_) => {
                    counting = false;
                    last_reply = Instant::now();
                }
                _ => last_reply = Instant::now(),
            }
        }
        None
    }

    fn stream_counting(
        &mut self,
        job: &Job,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
        acked_out: &mut usize,
    ) -> Result<(), MachineError> {
        let info = self
            .info
            .clone()
            .ok_or_else(|| self.disconnected("not connected"))?;
        let rx_size = info.rx_buffer_bytes.max(16) as usize;
        let n = job.lines.len();
        let mut in_flight: VecDeque<usize> = VecDeque::new();
        let mut buffered = 0usize;
        let (mut sent, mut acked, mut executed) = (0usize, 0usize, 0usize);
        let poll = Duration::from_secs_f64(1.0 / self.cfg.status_hz.max(0.1));
        let mut last_poll = Instant::now() - poll;
        let mut last_status = Instant::now();
        let mut awaiting_status = false;
        let mut last_progress = Instant::now();
        // Motion counts as progress: one long slow line with the planner full sends no ok
        // and executes no new line for as long as it moves.
        let mut last_mpos: Option<[f64; 4]> = None;
        let mut idle_seen = false;
        // Since when the controller has stood idle with motion queued (none: it has not).
        let mut idle_queued_since: Option<Instant> = None;
        let mut last_restart = Instant::now() - Duration::from_secs(60);
        // The caller's feed hold: `!` once, `~` when it lets go.
        let mut held = false;
        loop {
            // Character counting: send while the controller's buffer has room (and not
            // while held: a hold that met an empty planner would not stop new lines).
            let mut batch = Vec::new();
            while sent < n && !held {
                let text = job.wire(sent);
                let len = text.len() + 1;
                if buffered + len > rx_size && !in_flight.is_empty() {
                    break;
                }
                batch.extend_from_slice(text.as_bytes());
                batch.push(b'\n');
                in_flight.push_back(len);
                buffered += len;
                sent += 1;
            }
            if !batch.is_empty() {
                self.write(&batch)?;
                idle_seen = false;
                self.follow(events(StreamEvent::Sent { lines: sent }), &mut held)?;
            }
            // Every line answered: only the motion is left; ask at once (then every 20 ms)
            // rather than at the polling rate.
            let due = if acked == n {
                poll.min(Duration::from_millis(20))
            } else {
                poll
            };
            if last_poll.elapsed() >= due {
                self.write(&[grbl::realtime::STATUS])?;
                if !awaiting_status {
                    last_status = Instant::now();
                }
                awaiting_status = true;
                last_poll = Instant::now();
            }
            if let Some(l) = self.next_line(Duration::from_millis(2))? {
                let r = Reply::parse(&l);
                if let Reply::Status(s) = &r {
                    awaiting_status = false;
                    last_status = Instant::now();
                    let Some(st) = self.parse_status(s) else {
                        return Err(MachineError::Garbled { reply: l });
                    };
                    let moved = last_mpos
                        .is_some_and(|p| p.iter().zip(&st.mpos).any(|(a, b)| (a - b).abs() > 1e-3));
                    if moved {
                        last_progress = Instant::now();
                    }
                    last_mpos = Some(st.mpos);
                    let running = matches!(st.state, grbl::State::Run | grbl::State::Hold { .. });
                    let by_line = st
                        .line
                        .filter(|_| running)
                        .and_then(|n| job.executed_at_line_number(n))
                        .map(|k| k.min(acked));
                    if let Some(done) = by_line {
                        // The line running, by its number: exact, Bf or not.
                        if done != executed {
                            executed = done;
                            last_progress = Instant::now();
                        }
                    } else if let Some(free) = st.planner_free {
                        let queued = info.planner_blocks.saturating_sub(free) as usize;
                        let done = executed_lines(&job.blocks_prefix, acked, queued);
                        if done != executed {
                            executed = done;
                            last_progress = Instant::now();
                        }
                    } else if st.state == grbl::State::Idle && acked == sent {
                        executed = acked;
                    }
                    idle_seen = st.state == grbl::State::Idle;
                    // Idle with blocks queued: by `Bf:`, or by `Ln:`, which names the
                    // queue's first block and so is reported only while there is one.
                    let queued = st
                        .planner_free
                        .map(|free| info.planner_blocks.saturating_sub(free) as usize);
                    let idle_queued =
                        idle_seen && !held && queued.map_or(st.line.is_some(), |q| q > 0);
                    if !idle_queued {
                        idle_queued_since = None;
                    } else if let Some(since) = idle_queued_since {
                        // For longer than a cycle takes to start by itself (two reports
                        // at least): set it going, at most once a second.
                        if since.elapsed() >= CYCLE_START_AFTER
                            && last_restart.elapsed() >= Duration::from_secs(1)
                        {
                            self.write(&[grbl::realtime::CYCLE_START])?;
                            last_restart = Instant::now();
                            idle_queued_since = None;
                            last_progress = Instant::now();
                            self.follow(
                                events(StreamEvent::CycleRestarted {
                                    queued_blocks: queued,
                                }),
                                &mut held,
                            )?;
                        }
                    } else {
                        idle_queued_since = Some(Instant::now());
                    }
                    if matches!(st.state, grbl::State::Hold { .. }) {
                        // Held (by the caller, or at the controller): waiting is not a
                        // stall.
                        last_progress = Instant::now();
                    }
                    self.follow(events(StreamEvent::Status(st)), &mut held)?;
                    self.follow(events(StreamEvent::Executed { lines: executed }), &mut held)?;
                } else if classify(&r, job, acked)? {
                    let len = in_flight.pop_front().ok_or_else(|| MachineError::Garbled {
                        reply: format!("{l} (an ok for no line sent)"),
                    })?;
                    buffered -= len;
                    acked += 1;
                    *acked_out = acked;
                    last_progress = Instant::now();
                    self.follow(events(StreamEvent::Acked { line: acked - 1 }), &mut held)?;
                }
            }
            if acked == n && executed == n && idle_seen {
                return Ok(());
            }
            if awaiting_status && last_status.elapsed().as_secs_f64() > self.cfg.watchdog_s {
                return Err(MachineError::Watchdog {
                    what: "no status reply",
                    secs: self.cfg.watchdog_s,
                });
            }
            if last_progress.elapsed().as_secs_f64() > self.cfg.progress_timeout_s {
                return Err(MachineError::Watchdog {
                    what: "no progress (no ok, no motion)",
                    secs: self.cfg.progress_timeout_s,
                });
            }
        }
    }

    /// What the streaming caller wants: hold (`!` once), resume (`~`), or stop.
    fn follow(&mut self, flow: Flow, held: &mut bool) -> Result<(), MachineError> {
        match flow {
            Flow::Stop => Err(MachineError::Stopped {
                why: "by the caller".into(),
            }),
            Flow::Hold if !*held => {
                *held = true;
                self.write(&[grbl::realtime::FEED_HOLD])
            }
            Flow::Go if *held => {
                *held = false;
                self.write(&[grbl::realtime::CYCLE_START])
            }
            _ => Ok(()),
        }
    }

    fn reset_and_wait(&mut self) -> Result<(), MachineError> {
        self.write(&[grbl::realtime::SOFT_RESET])?;
        // The banner follows a reset; wait for it so later replies are not mistaken.
        let t0 = Instant::now();
        while t0.elapsed().as_secs_f64() < self.cfg.connect_timeout_s {
            if let Some(l) = self.next_line(Duration::from_millis(50))? {
                if grbl::Banner::parse(&l).is_some() {
                    while self.next_line(Duration::from_millis(20))?.is_some() {}
                    return Ok(());
                }
            }
        }
        Err(MachineError::Watchdog {
            what: "no banner after a reset",
            secs: self.cfg.connect_timeout_s,
        })
    }

    fn reconnect_port(&mut self) -> Result<Reconnected, MachineError> {
        self.link = None;
        let t0 = Instant::now();
        loop {
            match self.open() {
                Ok(()) => break,
                Err(e) if t0.elapsed().as_secs_f64() > self.cfg.reconnect_timeout_s => {
                    return Err(e)
                }
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        }
        // Do not reset: the controller may be moving. Drop what is waiting, but see
        // whether it greeted us (it restarted when the port opened).
        let mut restarted = false;
        let t0 = Instant::now();
        while let Some(l) = self.next_line(Duration::from_millis(30))? {
            restarted |= grbl::Banner::parse(&l).is_some();
            if t0.elapsed() > Duration::from_secs(2) {
                break;
            }
        }
        let info = match &self.info {
            Some(i) => i.clone(),
            None => self.connect()?,
        };
        Ok(Reconnected { info, restarted })
    }
}
