//! The twin as a [`Machine`], in process: the emulated controller ([`Controller`]) driven
//! by method calls instead of bytes, in machine time (as fast as the computer allows, or
//! paced to a multiple of real time). Faults injected into the controller reach the job
//! runner exactly as they would over a serial link.

use crate::emulator::{Accept, Controller, LinkFault};
use crate::grbl::{self, Reply, State};
use crate::job::Job;
use crate::machine::{
    blocks_without, classify, executed_lines, machine_status, ControllerInfo, Flow, Machine,
    MachineError, MachineStatus, Reconnected, StreamEvent,
};
use std::time::Duration;

pub struct TwinMachine {
    ctl: Controller,
    /// Machine seconds per wall second; infinite: no pacing.
    pub speed: f64,
    /// Machine seconds without a status reply or progress before the watchdog stops.
    pub watchdog_s: f64,
    connected: bool,
    info: Option<ControllerInfo>,
    /// The work offset last reported (`WCO:`).
    wco: Option<Vec<f64>>,
}

impl TwinMachine {
    pub fn new(ctl: Controller) -> Self {
        TwinMachine {
            ctl,
            speed: f64::INFINITY,
            watchdog_s: 2.0,
            connected: false,
            wco: None,
            info: None,
        }
    }

    pub fn controller(&self) -> &Controller {
        &self.ctl
    }

    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.ctl
    }

    fn link(&self) -> Result<(), MachineError> {
        if self.connected {
            Ok(())
        } else {
            Err(MachineError::Disconnected {
                port: "twin".into(),
                why: "the link is down".into(),
            })
        }
    }

    /// Lets `dt` machine seconds pass, paced to the wall clock when `speed` is finite.
    fn pass(&mut self, dt: f64) {
        if self.speed.is_finite() && self.speed > 0.0 && dt > 0.0 {
            std::thread::sleep(Duration::from_secs_f64((dt / self.speed).min(1.0)));
        }
        self.ctl.advance(dt);
    }

    fn rx_free(&self) -> usize {
        self.ctl.config().rx_buffer_bytes
    }

    /// Sends one line, waiting (in machine time) while the planner is full, and returns
    /// the replies up to its `ok` or `error`.
    fn request(&mut self, line: &str) -> Result<Vec<Reply>, MachineError> {
        self.link()?;
        let t0 = self.ctl.time_s();
        loop {
            match self.ctl.line(line) {
                Accept::Done => break,
                Accept::Busy => {
                    if self.ctl.is_stalled() || self.ctl.time_s() - t0 > self.watchdog_s {
                        self.ctl.advance(self.watchdog_s);
                        return Err(MachineError::Watchdog {
                            what: "no answer to a line",
                            secs: self.watchdog_s,
                        });
                    }
                    let dt = self.ctl.time_to_next_block_s().max(1e-3);
                    self.pass(dt);
                }
            }
        }
        let out: Vec<Reply> = self
            .ctl
            .take_output()
            .iter()
            .map(|l| Reply::parse(l))
            .collect();
        if self.ctl.take_link_fault() == Some(LinkFault::Drop) {
            self.connected = false;
        }
        Ok(out)
    }

    fn expect_ok(&mut self, line: &str) -> Result<(), MachineError> {
        let replies = self.request(line)?;
        for r in &replies {
            if let Some(fault) = MachineError::from_reply(line, r) {
                return Err(fault);
            }
            if *r == Reply::Ok {
                return Ok(());
            }
        }
        Err(MachineError::Garbled {
            reply: format!("{replies:?}"),
        })
    }

    /// The work offset (the program is in work coordinates), as the serial machine reads
    /// it: from the status reports, else from `$#` and `$G`.
    fn read_work_offset(&mut self) -> Result<(), MachineError> {
        self.wco = None;
        for _ in 0..3 {
            if self.status()?.wco_known {
                return Ok(());
            }
        }
        let mut replies = self.request("$#")?;
        replies.extend(self.request("$G")?);
        self.wco = grbl::work_offset_from(&replies).map(|o| o.to_vec());
        Ok(())
    }

    fn run_to_idle(&mut self) {
        while self.ctl.time_to_next_block_s() > 0.0 {
            let dt = self.ctl.time_to_next_block_s();
            self.pass(dt);
        }
    }
}

impl Machine for TwinMachine {
    fn name(&self) -> String {
        "twin".into()
    }

    fn connect(&mut self) -> Result<ControllerInfo, MachineError> {
        self.connected = true;
        let banner = self
            .ctl
            .take_output()
            .iter()
            .find_map(|l| grbl::Banner::parse(l));
        let banner = match banner {
            Some(b) => b,
            None => {
                // Already running: a soft reset makes it introduce itself.
                self.reset()?;
                self.ctl
                    .take_output()
                    .iter()
                    .find_map(|l| grbl::Banner::parse(l))
                    .ok_or(MachineError::NoController {
                        port: "twin".into(),
                        secs: 0.0,
                    })?
            }
        };
        let mut replies = self.request("$I")?;
        replies.extend(self.request("$$")?);
        let info = ControllerInfo::from_replies(banner, replies);
        self.info = Some(info.clone());
        self.read_work_offset()?;
        Ok(info)
    }

    fn home(&mut self) -> Result<(), MachineError> {
        self.expect_ok("$H")
    }

    fn unlock(&mut self) -> Result<(), MachineError> {
        self.expect_ok("$X")
    }

    fn send(&mut self, line: &str) -> Result<(), MachineError> {
        self.expect_ok(line)
    }

    fn set_work_origin(&mut self, offset: [f64; 4]) -> Result<(), MachineError> {
        self.expect_ok(&format!(
            "G10 L2 P1 X{:.4} Y{:.4} Z{:.4} A{:.4}",
            offset[0], offset[1], offset[2], offset[3]
        ))?;
        self.read_work_offset()
    }

    /// One status report; a `?` left unanswered is asked again every
    /// [`crate::machine::STATUS_ASK_AGAIN_S`] of the twin's time, as [`crate::serial::SerialMachine`] does, until the watchdog.
    fn status(&mut self) -> Result<MachineStatus, MachineError> {
        let mut waited_s = 0.0;
        loop {
            self.link()?;
            let rx = self.rx_free();
            self.ctl.realtime(grbl::realtime::STATUS, rx);
            let out = self.ctl.take_output();
            let time = self.ctl.time_s();
            let report = out.iter().rev().find_map(|l| match Reply::parse(l) {
                Reply::Status(s) => Some(s),
                _ => None,
            });
            if let Some(o) = report.as_ref().and_then(|s| s.wco.clone()) {
                self.wco = Some(o);
            }
            if let Some(st) = report.and_then(|s| machine_status(&s, self.wco.as_deref(), time)) {
                return Ok(st);
            }
            let wait_s = crate::machine::STATUS_ASK_AGAIN_S
                .min(self.watchdog_s - waited_s)
                .max(0.0);
            self.ctl.advance(wait_s);
            waited_s += wait_s;
            if waited_s >= self.watchdog_s {
                return Err(MachineError::Watchdog {
                    what: "no status reply",
                    secs: self.watchdog_s,
                });
            }
        }
    }

    fn command(&mut self, line: &str) -> Result<(), MachineError> {
        self.expect_ok(line)?;
        self.run_to_idle();
        Ok(())
    }

    fn stream(
        &mut self,
        job: &Job,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
    ) -> Result<(), MachineError> {
        let mut acked = 0usize;
        let r = self.stream_counting(job, events, &mut acked);
        if let Err(fault) = &r {
            if let (Some(extra), true) = (fault.lines_answered(), self.connected) {
                // Feed hold; the held controller's queue tells what ran.
                self.ctl.realtime(grbl::realtime::FEED_HOLD, 0);
                let refused = matches!(fault, MachineError::Rejected { .. }).then_some(acked);
                let lines = executed_lines(
                    &blocks_without(&job.blocks_prefix, refused),
                    acked + extra,
                    self.ctl.queued_blocks(),
                );
                events(StreamEvent::Held { lines });
            }
        }
        r
    }

    fn feed_hold(&mut self) -> Result<(), MachineError> {
        self.link()?;
        self.ctl.realtime(grbl::realtime::FEED_HOLD, 0);
        Ok(())
    }

    fn resume(&mut self) -> Result<(), MachineError> {
        self.link()?;
        self.ctl.realtime(grbl::realtime::CYCLE_START, 0);
        Ok(())
    }

    fn reset(&mut self) -> Result<(), MachineError> {
        self.link()?;
        self.ctl.realtime(grbl::realtime::SOFT_RESET, 0);
        Ok(())
    }

    fn jog_cancel(&mut self) -> Result<(), MachineError> {
        self.link()?;
        self.ctl.realtime(grbl::realtime::JOG_CANCEL, 0);
        Ok(())
    }

    fn dwell(&mut self, secs: f64) {
        if secs > 0.0 && secs.is_finite() {
            self.pass(secs);
        }
    }

    fn reconnect(&mut self) -> Result<Reconnected, MachineError> {
        // While unplugged the controller ran on for a moment; what it said is lost.
        self.ctl.advance(1.0);
        self.ctl.take_output();
        self.ctl.link_opened();
        let restarted = self
            .ctl
            .take_output()
            .iter()
            .any(|l| grbl::Banner::parse(l).is_some());
        self.connected = true;
        let info = match &self.info {
            Some(info) => info.clone(),
            None => self.connect()?,
        };
        Ok(Reconnected { info, restarted })
    }
}

impl TwinMachine {
    /// Status and progress when more lines have been carried out.
    fn report(
        &mut self,
        job: &Job,
        acked: usize,
        executed: &mut usize,
        last_progress: &mut f64,
        held: &mut bool,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
    ) -> Result<(), MachineError> {
        let done = executed_lines(&job.blocks_prefix, acked, self.ctl.queued_blocks());
        if done != *executed {
            *executed = done;
            *last_progress = self.ctl.time_s();
            let st = self.status()?;
            self.follow(events(StreamEvent::Status(st)), held)?;
            self.follow(events(StreamEvent::Executed { lines: done }), held)?;
        }
        Ok(())
    }

    /// What the caller wants: hold (`!`), resume (`~`) or stop.
    fn follow(&mut self, flow: Flow, held: &mut bool) -> Result<(), MachineError> {
        match flow {
            Flow::Stop => {
                return Err(MachineError::Stopped {
                    why: "by the caller".into(),
                })
            }
            Flow::Hold if !*held => {
                *held = true;
                self.ctl.realtime(grbl::realtime::FEED_HOLD, 0);
            }
            Flow::Go if *held => {
                *held = false;
                self.ctl.realtime(grbl::realtime::CYCLE_START, 0);
            }
            _ => {}
        }
        Ok(())
    }

    fn stream_counting(
        &mut self,
        job: &Job,
        events: &mut dyn FnMut(StreamEvent) -> Flow,
        acked_out: &mut usize,
    ) -> Result<(), MachineError> {
        self.link()?;
        let n = job.lines.len();
        let (mut sent, mut acked, mut executed) = (0usize, 0usize, 0usize);
        let mut last_progress = self.ctl.time_s();
        let mut held = false;
        loop {
            if held {
                // Held by the caller: no new lines, the status reported (every 20 ms of
                // wall time) until it lets go; waiting is not a stall.
                let st = self.status()?;
                self.follow(events(StreamEvent::Status(st)), &mut held)?;
                last_progress = self.ctl.time_s();
                std::thread::sleep(Duration::from_millis(20));
                self.ctl.advance(
                    0.02 * if self.speed.is_finite() {
                        self.speed
                    } else {
                        1.0
                    },
                );
                continue;
            }
            // Offer lines while the controller takes them.
            while sent < n && !held {
                if self.ctl.line(&job.wire(sent)) == Accept::Busy {
                    break;
                }
                sent += 1;
                if !self.speed.is_finite() {
                    // Unpaced, motion takes no wall time: carry it out at once, as the
                    // pty server does.
                    let t = self.ctl.time_to_idle_s();
                    self.ctl.advance(t);
                }
                self.follow(events(StreamEvent::Sent { lines: sent }), &mut held)?;
                for l in self.ctl.take_output() {
                    let r = Reply::parse(&l);
                    if classify(&r, job, acked)? {
                        acked += 1;
                        *acked_out = acked;
                        last_progress = self.ctl.time_s();
                        self.follow(events(StreamEvent::Acked { line: acked - 1 }), &mut held)?;
                    }
                }
                if self.ctl.take_link_fault() == Some(LinkFault::Drop) {
                    self.connected = false;
                    return Err(MachineError::Disconnected {
                        port: "twin".into(),
                        why: "the link dropped".into(),
                    });
                }
                if !self.speed.is_finite() {
                    self.report(
                        job,
                        acked,
                        &mut executed,
                        &mut last_progress,
                        &mut held,
                        events,
                    )?;
                }
            }
            self.report(
                job,
                acked,
                &mut executed,
                &mut last_progress,
                &mut held,
                events,
            )?;
            if acked == n && self.ctl.queued_blocks() == 0 {
                return Ok(());
            }
            if self.ctl.is_stalled() || self.ctl.time_s() - last_progress > self.watchdog_s {
                self.ctl.advance(self.watchdog_s);
                return Err(MachineError::Watchdog {
                    what: "no status reply and no progress",
                    secs: self.watchdog_s,
                });
            }
            match self.ctl.state() {
                State::Alarm => {
                    return Err(MachineError::Alarm {
                        code: 0,
                        message: "the controller is in alarm",
                    })
                }
                State::Hold { .. } => self.pass(0.01),
                State::Idle if self.ctl.queued_blocks() > 0 => {
                    // Idle with motion queued: its stepper ran dry, and the program's end
                    // waits without starting it. A cycle start sets it going (as the
                    // serial driver does).
                    let queued = self.ctl.queued_blocks();
                    self.ctl.realtime(grbl::realtime::CYCLE_START, 0);
                    last_progress = self.ctl.time_s();
                    self.follow(
                        events(StreamEvent::CycleRestarted {
                            queued_blocks: Some(queued),
                        }),
                        &mut held,
                    )?;
                }
                _ => {
                    let mut dt = self.ctl.time_to_next_block_s().max(1e-4);
                    if self.speed.is_finite() {
                        dt = dt.min(0.02 * self.speed.max(1.0));
                    }
                    self.pass(dt);
                }
            }
        }
    }
}
