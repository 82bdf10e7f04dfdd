//! Validation studies: full runs per minute (1 m × 0.8 m blocks, a bundled shape: plan,
//! independent check, physics, the twin), and the summary of a 10,000-run study.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::Duration;
use workflows::validate::{merge, read_rows, validate, StudyRequest};

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("honeycut-bench-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch");
    d
}

fn bench_validate(c: &mut Criterion) {
    let dir = scratch("validate");
    let study = StudyRequest {
        patterns: vec![format!("builtin:{}", scenes::shapes::DEFAULT_SHAPE)],
        presets: vec![
            scenes::generate::Preset::Typical,
            scenes::generate::Preset::Harsh,
        ],
        seeds: 2,
        size_mm: [1000.0, 800.0],
        out: dir.join("study"),
        ..Default::default()
    };
    let mut g = c.benchmark_group("validate");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(60));
    // Four full runs on both cores; runs per minute = 4 / time × 60 (printed below).
    g.bench_function("four_full_runs_1000x800_both_cores", |b| {
        b.iter(|| black_box(validate(&study, &workflows::Quiet::default()).expect("study")))
    });
    g.finish();
    let t = std::time::Instant::now();
    validate(&study, &workflows::Quiet::default()).expect("study");
    println!(
        "validate: {:.0} full runs per minute (one study of 4, timed once)",
        4.0 / t.elapsed().as_secs_f64() * 60.0
    );
    // A 10,000-run study's rows, merged and summarised.
    let row = read_rows(&dir.join("study/runs.jsonl"))
        .expect("rows")
        .remove(0);
    let mut text = String::new();
    for i in 0..10_000 {
        let mut r = row.clone();
        r.index = i;
        r.max_damage = (i % 97) as f64 / 97.0;
        text += &serde_json::to_string(&r).expect("row");
        text.push('\n');
    }
    let shard = dir.join("big.jsonl");
    std::fs::write(&shard, text).expect("write");
    let mut g = c.benchmark_group("validate");
    g.sample_size(10);
    g.bench_function("report_of_10000_runs", |b| {
        b.iter(|| {
            black_box(merge(std::slice::from_ref(&shard), &dir.join("merged")).expect("merge"))
        })
    });
    g.finish();
}

criterion_group!(benches, bench_validate);
criterion_main!(benches);
