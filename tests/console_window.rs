//! The console in a real window: `honeycut console --auto` under Xvfb (an X server in
//! memory), drawn by wgpu on mesa's lavapipe (software Vulkan), photographed from outside
//! with ImageMagick's `import`, and closed by itself. `make deps` installs xvfb,
//! mesa-vulkan-drivers and imagemagick.

use crate::util::scratch;
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// An X server on a display number it picks itself; killed on drop.
struct Xvfb {
    child: std::process::Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1400x900x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start Xvfb (make deps installs xvfb)");
        let mut out = child.stdout.take().expect("Xvfb's stdout");
        let mut number = String::new();
        let mut byte = [0u8; 1];
        while out.read(&mut byte).is_ok_and(|n| n == 1) && byte[0] != b'\n' {
            number.push(byte[0] as char);
        }
        assert!(!number.trim().is_empty(), "Xvfb said no display number");
        Xvfb {
            child,
            display: format!(":{}", number.trim()),
        }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// How many distinct colours an image has (ImageMagick).
fn colours(png: &std::path::Path) -> usize {
    let out = Command::new("convert")
        .arg(png)
        .args(["-format", "%k", "info:"])
        .output()
        .expect("run convert (make deps installs imagemagick)");
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .unwrap_or(0)
}

#[test]
fn the_console_opens_a_window_that_shows_the_simulation_and_closes_cleanly() {
    // Not beside a real grblHAL core: a software-rendered window playing back a
    // simulation takes both cores, and the core's CPU-bound loop then stalls.
    let _one_at_a_time = crate::grblhal::loads_every_core();
    let dir = scratch("console-window");
    let x = Xvfb::start();
    let ready = dir.join("ready");
    let runtime = dir.join("xdg");
    std::fs::create_dir_all(&runtime).expect("runtime dir");
    let mut console = Command::new(env!("CARGO_BIN_EXE_honeycut"))
        .args([
            "console",
            "--auto",
            "--quit-after",
            "4",
            "--seed",
            "3",
            "--dir",
        ])
        .arg(dir.join("session"))
        .arg("--ready-file")
        .arg(&ready)
        .env("DISPLAY", &x.display)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start honeycut console");
    let t = Instant::now();
    while !ready.exists() {
        if let Ok(Some(status)) = console.try_wait() {
            let mut err = String::new();
            let _ = console
                .stderr
                .take()
                .map(|mut e| e.read_to_string(&mut err));
            panic!("the console exited ({status}) before it was ready:\n{err}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(240),
            "the console was not ready (walk-through done) in 240 s"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let ready_s = t.elapsed().as_secs_f64();
    let shot = dir.join("console.png");
    let status = Command::new("import")
        .args(["-display", &x.display, "-window", "root"])
        .arg(&shot)
        .status()
        .expect("run import (make deps installs imagemagick)");
    assert!(status.success(), "import failed");
    // A window that drew its UI: a block of walls, text, a plan: thousands of colours
    // (anti-aliased), where a blank or black screen has one.
    let n = colours(&shot);
    assert!(
        n > 200,
        "the screenshot has {n} colours: the window did not draw its UI"
    );
    // It closes by itself (--quit-after 4) and exits 0.
    let t = Instant::now();
    let status = loop {
        if let Some(s) = console.try_wait().expect("wait") {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the console did not close"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut err = String::new();
    let _ = console
        .stderr
        .take()
        .map(|mut e| e.read_to_string(&mut err));
    assert!(status.success(), "the console exited with {status}:\n{err}");
    // The walk-through wrote what it planned and simulated into the session folder.
    assert!(dir.join("session/plan-1.json").exists() && dir.join("session/plan-1.nc").exists());
    if let Ok(keep) = std::env::var("HONEYCUT_CONSOLE_SHOT") {
        let _ = std::fs::copy(&shot, keep);
    }
    eprintln!("console ready (walk-through done) after {ready_s:.1} s; screenshot {n} colours");
}
