//! Foundation figures (issue 2): generating a 1 m × 1 m typical block, loading each real
//! pattern file. Run with `make bench` (or `cargo bench --bench foundation`).

use criterion::{criterion_group, criterion_main, Criterion};
use scenes::generate::{generate, Preset};
use scenes::pattern::{load, LoadOptions};
use std::hint::black_box;
use std::path::PathBuf;

fn real_patterns() -> Vec<PathBuf> {
    // At run time first: a shared target directory reuses this build for other clones.
    let here = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    let dir = [
        here.join("tests/data/patterns/real"),
        here.join("../shared/patterns/real"),
    ]
    .into_iter()
    .find(|d| d.join("MANIFEST.tsv").exists())
    .expect("tests/data/patterns/real in the checkout");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("read patterns dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("dxf" | "svg")))
        .collect();
    files.sort();
    files
}

fn bench_generate(c: &mut Criterion) {
    let mut g = c.benchmark_group("generate");
    g.sample_size(30);
    for preset in Preset::ALL {
        let params = preset.params();
        g.bench_function(format!("{preset}_1000x1000"), |b| {
            let mut seed = 0;
            b.iter(|| {
                seed += 1;
                black_box(generate(&params, 1000.0, 1000.0, seed).expect("generate"))
            })
        });
    }
    g.finish();
    let block = generate(&Preset::Typical.params(), 1000.0, 1000.0, 1)
        .expect("generate")
        .block;
    let mut g = c.benchmark_group("block");
    g.sample_size(20);
    g.bench_function("validate_typical_1000x1000", |b| {
        b.iter(|| black_box(block.problems()))
    });
    g.bench_function("stats_typical_1000x1000", |b| {
        b.iter(|| black_box(scenes::stats::BlockStats::of(&block)))
    });
    g.finish();
}

fn bench_patterns(c: &mut Criterion) {
    let mut g = c.benchmark_group("load_pattern");
    g.sample_size(30);
    let opts = LoadOptions::default();
    for path in real_patterns() {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("?")
            .to_string();
        g.bench_function(name, |b| {
            b.iter(|| black_box(load(&path, &opts).expect("load")))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_generate, bench_patterns);
criterion_main!(benches);
