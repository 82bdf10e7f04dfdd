//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh, empty scratch folder under the target directory, unique to this call.
pub fn scratch(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::SeqCst);
    let dir = std::env::temp_dir().join(format!("honeycut-test-{}-{name}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// The real CAD files shipped beside the project.
pub fn real_patterns_dir() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    for cand in [
        here.join("../shared/patterns/real"),
        here.join("shared/patterns/real"),
    ] {
        if cand.join("MANIFEST.tsv").exists() {
            return cand;
        }
    }
    panic!("../shared/patterns/real/MANIFEST.tsv not found beside the project");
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
