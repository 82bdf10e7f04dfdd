//! No panic on any input: seeded mutations of real files fed to every reader.

use crate::util::{real_patterns_dir, scratch};
use rand::{Rng, SeedableRng};

/// Byte-level mutations: flips, truncations, duplications, deletions.
fn mutate(rng: &mut rand_chacha::ChaCha8Rng, bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for _ in 0..rng.random_range(1..6) {
        if b.is_empty() {
            break;
        }
        let i = rng.random_range(0..b.len());
        match rng.random_range(0..5) {
            0 => b[i] = rng.random(),
            1 => b.truncate(i),
            2 => {
                let j = (i + rng.random_range(1..64)).min(b.len());
                let chunk = b[i..j].to_vec();
                b.splice(i..i, chunk);
            }
            3 => {
                let j = (i + rng.random_range(1..64)).min(b.len());
                b.drain(i..j);
            }
            _ => b[i] = b"0123456789-.eE,;:()[]{}\"\n "[rng.random_range(0..26)],
        }
    }
    b
}

#[test]
fn mutated_inputs_never_panic() {
    let dir = scratch("fuzz");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20261214);
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(real_patterns_dir())
        .expect("patterns")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("dxf" | "svg")))
        .collect();
    files.sort();
    let shape = scenes::shapes::SHAPES[0].1.as_bytes().to_vec();
    let block =
        scenes::generate::generate(&scenes::generate::Preset::Typical.params(), 120.0, 100.0, 1)
            .expect("generate")
            .block
            .to_json_string()
            .into_bytes();
    let program =
        b"G21 G90 G17 G94\nG0 Z5 A0\nG0 X100 Y100 A30\nG1 Z-42 A30 F90000\nG0 Z5 A30\nM2\n"
            .to_vec();
    let mut cases: Vec<(String, Vec<u8>)> = files
        .iter()
        .map(|p| {
            (
                p.extension()
                    .and_then(|e| e.to_str())
                    .unwrap_or("")
                    .to_string(),
                std::fs::read(p).expect("read"),
            )
        })
        .collect();
    cases.push(("json".into(), shape));
    cases.push(("block".into(), block));
    cases.push(("nc".into(), program));
    let m = scenes::machine::MachineSettings::default();
    let motion = twin::MotionSettings::for_machine(&m);
    let opts = scenes::pattern::LoadOptions::default();
    for (kind, original) in &cases {
        for k in 0..150 {
            let bytes = mutate(&mut rng, original);
            let outcome = std::panic::catch_unwind(|| match kind.as_str() {
                "block" => {
                    let _ = scenes::Block::from_json_str(
                        &String::from_utf8_lossy(&bytes),
                        std::path::Path::new("fuzz.json"),
                    );
                }
                "nc" => {
                    let text = String::from_utf8_lossy(&bytes);
                    let _ = twin::run(&text, &motion, &m);
                    // The driver's reading of a program, and the emulated controller (and
                    // the protocol parser) fed it line by line.
                    let _ = driver::job::Job::parse("fuzz.nc", &text, &motion, [0.0; 4]);
                    let mut cfg = driver::emulator::ControllerConfig::new(
                        &m,
                        scenes::machine::Knife::default(),
                    );
                    cfg.homing_required = false;
                    let mut c = driver::emulator::Controller::new(cfg, Default::default());
                    for line in text.lines() {
                        let _ = c.line(line);
                        c.advance(1.0);
                        for reply in c.take_output() {
                            let _ = driver::grbl::Reply::parse(&reply);
                        }
                        let _ = driver::grbl::Reply::parse(line);
                    }
                }
                ext => {
                    let path = dir.join(format!("case{k}.{ext}"));
                    std::fs::write(&path, &bytes).expect("write");
                    if let Ok(p) = scenes::pattern::load(&path, &opts) {
                        let _ = p.require_clean();
                    }
                }
            });
            assert!(outcome.is_ok(), "{kind} mutation {k} panicked");
        }
    }
}
