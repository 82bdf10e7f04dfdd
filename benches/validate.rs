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
        r.study_runs = 10_000;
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

/// One full run's cost against the walls the part's contour crosses: squares of growing
/// side on the same 1 m × 0.8 m block (generating the block is the same work for each;
/// planning, the check, the physics and the twin grow with the cuts). Prints a
/// least-squares line through the timings and its R².
fn bench_cost_per_wall(c: &mut Criterion) {
    let dir = scratch("per-wall");
    let sides = [100.0, 200.0, 400.0, 700.0];
    let study = |side: f64| {
        let part = dir.join(format!("square-{side}.json"));
        std::fs::write(
            &part,
            format!(
                r#"{{"format": "honeycut-pattern", "version": 1, "contours": [{{"points": [[0,0],[{side},0],[{side},{side}],[0,{side}]]}}]}}"#
            ),
        )
        .expect("pattern");
        StudyRequest {
            patterns: vec![part.display().to_string()],
            seeds: 1,
            block_seed: Some(42),
            size_mm: [1000.0, 800.0],
            out: dir.join(format!("study-{side}")),
            ..Default::default()
        }
    };
    let mut g = c.benchmark_group("validate_one_run");
    g.sample_size(10);
    let mut points = Vec::new();
    for side in sides {
        let r = study(side);
        let cuts = validate(&r, &workflows::Quiet::default())
            .expect("run")
            .cuts
            .p50;
        g.bench_function(format!("square_{side}_mm_{cuts:.0}_cuts"), |b| {
            b.iter(|| black_box(validate(&r, &workflows::Quiet::default()).expect("run")))
        });
        let mut t: Vec<f64> = (0..3)
            .map(|_| {
                let t0 = std::time::Instant::now();
                validate(&r, &workflows::Quiet::default()).expect("run");
                t0.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        points.push((cuts, t[1]));
    }
    g.finish();
    let n = points.len() as f64;
    let (mx, my) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let syy: f64 = points.iter().map(|p| (p.1 - my).powi(2)).sum();
    let slope = sxy / sxx;
    let r2 = sxy * sxy / (sxx * syy);
    println!(
        "validate: one run = {:.0} ms + {:.2} ms per cut (walls the contour crosses), R² {r2:.4}; points (cuts, s): {points:?}",
        1e3 * (my - slope * mx),
        1e3 * slope
    );
}

criterion_group!(benches, bench_validate, bench_cost_per_wall);
criterion_main!(benches);
