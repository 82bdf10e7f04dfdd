//! Physics figures (issue 4, part A): candidate cuts per second on the fast local model,
//! scoring a ~300-cut plan, and the compression test of a 6 × 7-cell patch.
//! Run with `make bench`.

use criterion::{criterion_group, criterion_main, Criterion};
use scenes::generate::{generate, params::Preset};
use scenes::geom::Vec2;
use sim::physics::compress::{compress, CompressionOptions};
use sim::physics::plunge::KnifeSpec;
use sim::physics::region::RegionOptions;
use sim::physics::scorer::PhysicsScorer;
use std::hint::black_box;
use std::time::Duration;

/// Cuts 0.75 mm from a node, square to the wall, on `n` walls spread over the block.
fn cuts(block: &scenes::Block, n: usize) -> Vec<(usize, Vec2, f64)> {
    let step = (block.walls.len() / n).max(1);
    (0..block.walls.len())
        .step_by(step)
        .filter(|&w| block.walls[w].length_mm() > 2.0)
        .take(n)
        .map(|w| {
            let (p, t) = sim::physics::network::point_at(&block.walls[w].points, 0.75);
            (w, p, t.perp().angle())
        })
        .collect()
}

/// Scores `cuts` on every core, as `honeycut score` does.
fn score_all(sc: &PhysicsScorer, cuts: &[(usize, Vec2, f64)]) -> usize {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let opts = RegionOptions::local();
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&(w, p, a)) = cuts.get(i) else { break };
                if sc.simulate(w, p, a, &opts).is_ok() {
                    done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            });
        }
    });
    done.into_inner()
}

fn bench_physics(c: &mut Criterion) {
    let block = generate(&Preset::Typical.params(), 400.0, 300.0, 7)
        .expect("generate")
        .block;
    let sc = PhysicsScorer::new(&block, KnifeSpec::default());
    let one = cuts(&block, 1)[0];
    c.bench_function("physics/one_candidate_local_model", |b| {
        b.iter(|| {
            black_box(
                sc.simulate(one.0, one.1, one.2, &RegionOptions::local())
                    .expect("simulate"),
            )
        })
    });
    let batch = cuts(&block, 100);
    let mut g = c.benchmark_group("physics/candidates");
    g.sample_size(10);
    g.throughput(criterion::Throughput::Elements(batch.len() as u64));
    g.bench_function("100_candidates_all_cores", |b| {
        b.iter(|| black_box(score_all(&sc, &batch)))
    });
    g.finish();
    let plan = cuts(&block, 300);
    let mut g = c.benchmark_group("physics/score_plan");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(30));
    g.bench_function("300_cuts_all_cores", |b| {
        b.iter(|| black_box(score_all(&sc, &plan)))
    });
    g.finish();
    if std::env::var_os("HONEYCUT_BENCH_COMPRESS").is_some() {
        let regular = generate(&Preset::Regular.params(), 200.0, 200.0, 1)
            .expect("generate")
            .block;
        let mut g = c.benchmark_group("physics/compress");
        g.sample_size(10);
        g.measurement_time(Duration::from_secs(60));
        g.bench_function("6x7_cells_2_segments", |b| {
            let opt = CompressionOptions {
                wall_segments: 2,
                ..Default::default()
            };
            b.iter(|| black_box(compress(&regular, &opt, |_, _| {}).expect("compress")))
        });
        g.finish();
    }
}

criterion_group!(benches, bench_physics);
criterion_main!(benches);
