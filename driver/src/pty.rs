//! The twin behind a pseudo-terminal: `honeycut twin-serve --link PATH` opens a pty,
//! links PATH to its device and answers the GRBL protocol there as grblHAL with an A
//! axis would ([`crate::emulator::Controller`]), at an emulated baud rate, in real time
//! or faster. Any G-code sender can drive the twin; the tests drive [`crate::serial`]
//! through the real serialport code path against it.

use crate::emulator::{Accept, Controller, ExecutedPlunge, LinkFault};
use crate::grbl;
use serialport::{SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    #[error("cannot open a pseudo-terminal: {0}")]
    Open(String),
    #[error("{path}: {why}")]
    Link { path: PathBuf, why: String },
}

#[derive(Clone, Debug)]
pub struct ServeConfig {
    /// The path senders open (a symbolic link to the pty's device).
    pub link: PathBuf,
    /// Emulated line rate, bits per second (10 bits a byte); 0: as fast as the pty goes.
    pub baud: u32,
    /// Machine seconds per wall second; infinite: motion takes no time.
    pub speed: f64,
    /// After an injected drop, the link comes back after this long (a re-plug).
    pub replug_after_s: f64,
}

/// What the server has seen, shared with whoever started it.
#[derive(Clone, Debug, Default)]
pub struct ServeState {
    /// Lines received (all, `$` commands included).
    pub lines: usize,
    pub bytes_in: usize,
    pub bytes_out: usize,
    /// Times the sender overfilled the receive buffer (a real controller loses bytes).
    pub overflows: usize,
    pub plunges: Vec<ExecutedPlunge>,
    pub severed_walls: Vec<usize>,
    /// The head in work coordinates (the program's frame).
    pub position: [f64; 4],
    pub machine_time_s: f64,
    /// The pty device now behind the link.
    pub device: Option<String>,
    pub drops: usize,
}

/// A running server; stops when dropped.
pub struct TwinServer {
    stop: Arc<AtomicBool>,
    state: Arc<Mutex<ServeState>>,
    thread: Option<std::thread::JoinHandle<Result<(), PtyError>>>,
    link: PathBuf,
}

impl TwinServer {
    /// Opens the pty and serves `controller` on a thread.
    pub fn start(cfg: ServeConfig, controller: Controller) -> Result<TwinServer, PtyError> {
        let stop = Arc::new(AtomicBool::new(false));
        let state = Arc::new(Mutex::new(ServeState::default()));
        let pty = open_pty(&cfg.link)?;
        if let Ok(mut s) = state.lock() {
            s.device = Some(pty.device.clone());
        }
        let (stop2, state2, cfg2) = (stop.clone(), state.clone(), cfg.clone());
        let thread = std::thread::spawn(move || serve(cfg2, controller, pty, &stop2, &state2));
        Ok(TwinServer {
            stop,
            state,
            thread: Some(thread),
            link: cfg.link,
        })
    }

    pub fn state(&self) -> ServeState {
        self.state.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Stops serving and removes the link.
    pub fn stop(mut self) -> Result<ServeState, PtyError> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Result<ServeState, PtyError> {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            match t.join() {
                Ok(r) => r?,
                Err(_) => {
                    return Err(PtyError::Open("the server thread panicked".into()));
                }
            }
        }
        let _ = std::fs::remove_file(&self.link);
        Ok(self.state())
    }

    /// Serves until `stop` is set (the CLI's loop), on the calling thread.
    pub fn run_until(
        cfg: ServeConfig,
        controller: Controller,
        stop: Arc<AtomicBool>,
        state: Arc<Mutex<ServeState>>,
    ) -> Result<(), PtyError> {
        let pty = open_pty(&cfg.link)?;
        if let Ok(mut s) = state.lock() {
            s.device = Some(pty.device.clone());
        }
        let r = serve(cfg.clone(), controller, pty, &stop, &state);
        let _ = std::fs::remove_file(&cfg.link);
        r
    }
}

impl Drop for TwinServer {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}

struct Pty {
    master: TTYPort,
    /// Held open so that the master never sees a hang-up between senders.
    _slave: TTYPort,
    device: String,
}

fn open_pty(link: &Path) -> Result<Pty, PtyError> {
    let (mut master, slave) = TTYPort::pair().map_err(|e| PtyError::Open(e.to_string()))?;
    // serialport opens both sides without close-on-exec: a program this process starts
    // would inherit them and hold the pty open after the twin has dropped it.
    for fd in [master.as_raw_fd(), slave.as_raw_fd()] {
        nix::fcntl::fcntl(
            fd,
            nix::fcntl::FcntlArg::F_SETFD(nix::fcntl::FdFlag::FD_CLOEXEC),
        )
        .map_err(|e| PtyError::Open(format!("cannot set close-on-exec: {e}")))?;
    }
    master
        .set_timeout(Duration::from_micros(500))
        .map_err(|e| PtyError::Open(e.to_string()))?;
    let device = slave
        .name()
        .ok_or_else(|| PtyError::Open("the pty has no device name".into()))?;
    let bad = |why: String| PtyError::Link {
        path: link.to_path_buf(),
        why,
    };
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(link)
            .map_err(|e| bad(format!("cannot replace the old link: {e}")))?,
        Ok(_) => {
            return Err(bad(
                "exists and is not a link; choose another path or remove it".into(),
            ))
        }
        Err(_) => {}
    }
    std::os::unix::fs::symlink(&device, link)
        .map_err(|e| bad(format!("cannot link to {device}: {e}")))?;
    Ok(Pty {
        master,
        _slave: slave,
        device,
    })
}

fn serve(
    cfg: ServeConfig,
    mut ctl: Controller,
    pty: Pty,
    stop: &AtomicBool,
    state: &Mutex<ServeState>,
) -> Result<(), PtyError> {
    let mut pty = Some(pty);
    let byte_s = if cfg.baud > 0 {
        10.0 / cfg.baud as f64
    } else {
        0.0
    };
    let rx_cap = ctl.config().rx_buffer_bytes;
    let mut partial: Vec<u8> = Vec::new();
    let mut lines: VecDeque<String> = VecDeque::new();
    let mut rx_used = 0usize;
    let mut out: VecDeque<u8> = VecDeque::new();
    let (mut credit_in, mut credit_out) = (0.0f64, 0.0f64);
    let mut last = Instant::now();
    let mut replug_at: Option<Instant> = None;
    let mut buf = [0u8; 256];
    let mut local = ServeState::default();
    let mut last_publish = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        let dt = now.duration_since(last).as_secs_f64();
        last = now;
        // The line rate: one byte per 10 bits, each way; at most a few bytes of burst.
        let (max_in, max_out) = if byte_s > 0.0 {
            credit_in = (credit_in + dt / byte_s).min(16.0);
            credit_out = (credit_out + dt / byte_s).min(16.0);
            (credit_in.floor() as usize, credit_out.floor() as usize)
        } else {
            (buf.len(), usize::MAX)
        };
        if let Some(p) = pty.as_mut() {
            let want = max_in.min(buf.len());
            if want > 0 {
                match p.master.read(&mut buf[..want]) {
                    Ok(k) => {
                        credit_in -= k as f64;
                        local.bytes_in += k;
                        for &b in &buf[..k] {
                            match b {
                                grbl::realtime::STATUS
                                | grbl::realtime::FEED_HOLD
                                | grbl::realtime::CYCLE_START
                                | grbl::realtime::SOFT_RESET
                                | grbl::realtime::JOG_CANCEL => {
                                    if b == grbl::realtime::SOFT_RESET {
                                        lines.clear();
                                        partial.clear();
                                        rx_used = 0;
                                    }
                                    ctl.realtime(b, rx_cap.saturating_sub(rx_used));
                                }
                                b'\n' => {
                                    lines.push_back(String::from_utf8_lossy(&partial).into_owned());
                                    partial.clear();
                                    rx_used += 1;
                                    local.lines += 1;
                                }
                                b'\r' => {}
                                _ => {
                                    partial.push(b);
                                    rx_used += 1;
                                }
                            }
                            if rx_used > rx_cap {
                                local.overflows += 1;
                            }
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                    Err(_) => {}
                }
            } else {
                std::thread::sleep(Duration::from_micros(200));
            }
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
        // Lines from the receive buffer, while the planner takes them.
        while let Some(l) = lines.front() {
            let len = l.len() + 1;
            if ctl.line(l) == Accept::Busy {
                break;
            }
            rx_used = rx_used.saturating_sub(len);
            lines.pop_front();
            if !cfg.speed.is_finite() {
                // Motion takes no time: carry the line out before reading the next.
                let t = ctl.time_to_idle_s();
                ctl.advance(t);
            }
            if ctl.take_link_fault() == Some(LinkFault::Drop) {
                // Say what was said, then pull the plug.
                for l in ctl.take_output() {
                    out.extend(l.bytes());
                    out.extend(b"\r\n");
                }
                if let Some(p) = pty.as_mut() {
                    let bytes: Vec<u8> = out.drain(..).collect();
                    let _ = p.master.write_all(&bytes);
                }
                pty = None;
                let _ = std::fs::remove_file(&cfg.link);
                lines.clear();
                partial.clear();
                rx_used = 0;
                local.drops += 1;
                replug_at = Some(Instant::now() + Duration::from_secs_f64(cfg.replug_after_s));
                break;
            }
        }
        if let Some(t) = replug_at {
            if Instant::now() >= t {
                let p = open_pty(&cfg.link)?;
                local.device = Some(p.device.clone());
                pty = Some(p);
                replug_at = None;
                out.clear();
                ctl.link_opened();
            }
        }
        // Motion.
        if cfg.speed.is_finite() {
            ctl.advance(dt * cfg.speed);
        } else {
            ctl.advance(ctl.time_to_idle_s());
        }
        // Replies.
        for l in ctl.take_output() {
            out.extend(l.bytes());
            out.extend(b"\r\n");
        }
        if let Some(p) = pty.as_mut() {
            let k = max_out.min(out.len());
            if k > 0 {
                let bytes: Vec<u8> = out.drain(..k).collect();
                if p.master.write_all(&bytes).is_ok() {
                    credit_out -= k as f64;
                    local.bytes_out += k;
                }
            }
        }
        if last_publish.elapsed() > Duration::from_millis(20) || stop.load(Ordering::Relaxed) {
            publish(&mut local, &ctl, state);
            last_publish = Instant::now();
        }
    }
    publish(&mut local, &ctl, state);
    Ok(())
}

fn publish(local: &mut ServeState, ctl: &Controller, state: &Mutex<ServeState>) {
    local.plunges = ctl.plunges().to_vec();
    local.severed_walls = ctl.severed_walls().iter().copied().collect();
    local.position = ctl.work_position();
    local.machine_time_s = ctl.time_s();
    if let Ok(mut s) = state.lock() {
        let device = local.device.clone().or_else(|| s.device.clone());
        *s = local.clone();
        s.device = device;
    }
}
