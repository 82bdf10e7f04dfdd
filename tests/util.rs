//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh, empty scratch folder in the system's temporary directory, unique to this call.
pub fn scratch(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::SeqCst);
    let dir = std::env::temp_dir().join(format!("honeycut-test-{}-{name}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// The checkout under test: where cargo runs the tests from (`CARGO_MANIFEST_DIR` at run
/// time), else where they were compiled. Not the compile-time path alone: cargo reuses a
/// shared target directory's build for a clone of the same commit elsewhere, and the
/// baked path then names the other clone.
pub fn repo_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// The real CAD files the tests load: the repository's copy (`tests/data/patterns/real`,
/// each file's source and licence in its `SOURCES.md`), else the shared copy beside the
/// project it was taken from.
pub fn real_patterns_dir() -> PathBuf {
    let here = repo_dir();
    for cand in [
        here.join("tests/data/patterns/real"),
        here.join("../shared/patterns/real"),
    ] {
        if cand.join("MANIFEST.tsv").exists() {
            return cand;
        }
    }
    panic!("tests/data/patterns/real/MANIFEST.tsv not found in the checkout");
}

/// Runs the honeycut binary; returns (exit code, stdout, stderr).
pub fn honeycut(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_honeycut"))
        .args(args)
        .output()
        .expect("run honeycut");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Starts `honeycut twin-serve` (JSON figures on its stdout, no baud limit, machine time)
/// at `link` for at most `serve_for_s`, and waits for the link to appear. Stop it with
/// [`stop_twin_serve`].
pub fn twin_serve(link: &Path, serve_for_s: u32) -> std::process::Child {
    twin_serve_at(link, serve_for_s, 0.0)
}

/// [`twin_serve`] at `speed` × real time (0: motion takes no time).
pub fn twin_serve_at(link: &Path, serve_for_s: u32, speed: f64) -> std::process::Child {
    let server = std::process::Command::new(env!("CARGO_BIN_EXE_honeycut"))
        .args(["--json", "twin-serve", "--link", &link.to_string_lossy()])
        .args([
            "--baud",
            "0",
            "--speed",
            &speed.to_string(),
            "--serve-for",
            &serve_for_s.to_string(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn twin-serve");
    for _ in 0..100 {
        if link.exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    server
}

/// Stops a [`twin_serve`] (as Ctrl-C does) and returns the figures it printed.
pub fn stop_twin_serve(server: std::process::Child) -> serde_json::Value {
    let _ = std::process::Command::new("kill")
        .args(["-INT", &server.id().to_string()])
        .status();
    let out = server.wait_with_output().expect("twin-serve ends");
    serde_json::from_slice(&out.stdout).expect("twin-serve prints its figures")
}
