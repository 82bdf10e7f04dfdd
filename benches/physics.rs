//! Physics figures (issue 4, part A): candidate cuts per second on the fast model as the
//! planner asks for them, scoring a ~300-cut plan in cutting order, and the compression
//! test with its defaults (a periodic strip of 2 × 7 cells). Run with `make bench`.

use criterion::{criterion_group, criterion_main, Criterion};
use physics::compress::{compress, CompressionOptions};
use physics::plunge::Knife;
use physics::region::RegionOptions;
use physics::scorer::PhysicsScorer;
use physics::scorer::{PlungeAt, PlungeModel};
use scenes::generate::{generate, params::Preset};
use scenes::geom::Vec2;
use std::collections::BTreeSet;
use std::hint::black_box;
use std::time::Duration;

/// Walls spread over the block (longer than 2 mm).
fn walls(block: &scenes::Block, n: usize) -> Vec<usize> {
    let step = (block.walls.len() / n).max(1);
    (0..block.walls.len())
        .step_by(step)
        .filter(|&w| block.walls[w].length_mm() > 2.0)
        .take(n)
        .collect()
}

/// The places the planner tries on a wall with the physics scorer (`planner::cuts`):
/// from the optimum (0.75 mm from the node) outward in 0.25 mm steps, up to 16 places,
/// the blade square to the wall.
fn planner_candidates(block: &scenes::Block, n_walls: usize) -> Vec<(usize, Vec2, f64)> {
    let mut out = Vec::new();
    for w in walls(block, n_walls) {
        let pts = &block.walls[w].points;
        let half = 0.5 * block.walls[w].length_mm();
        let mut u = 0.75;
        while u < half && u <= 0.75 + 15.0 * 0.25 + 1e-9 {
            let (p, t) = physics::network::point_at(pts, u);
            out.push((w, p, t.perp().angle()));
            u += 0.25;
        }
    }
    out
}

/// Runs `f` over `items` on every core.
/// How many of `items` `f` says yes to, on rayon's pool.
fn on_all_cores<T: Sync>(items: &[T], f: impl Fn(usize, &T) -> bool + Sync) -> usize {
    use rayon::prelude::*;
    items
        .par_iter()
        .enumerate()
        .filter(|&(i, x)| f(i, x))
        .count()
}

fn bench_physics(c: &mut Criterion) {
    let block = generate(&Preset::Typical.params(), 400.0, 300.0, 7)
        .expect("generate")
        .block;
    let knife = Knife::default();
    let one = planner_candidates(&block, 1)[0];
    {
        let sc = PhysicsScorer::new(&block, knife);
        let none = BTreeSet::new();
        let _ = sc.simulate_fast(one.0, one.1, one.2, &none);
        c.bench_function("physics/fast_one_candidate_wall_condensed", |b| {
            b.iter(|| black_box(sc.simulate_fast(one.0, one.1, one.2, &none).expect("fast")))
        });
    }
    c.bench_function("physics/fast_one_wall_cold", |b| {
        b.iter(|| {
            let sc = PhysicsScorer::new(&block, knife);
            black_box(
                sc.simulate_fast(one.0, one.1, one.2, &BTreeSet::new())
                    .expect("fast"),
            )
        })
    });
    // As the planner asks: many places on each wall, a fresh scorer each round (every
    // wall's surroundings condensed inside the measurement).
    let batch = planner_candidates(&block, 40);
    let mut g = c.benchmark_group("physics/candidates");
    g.sample_size(10);
    g.throughput(criterion::Throughput::Elements(batch.len() as u64));
    g.bench_function(format!("{}_on_40_walls_all_cores", batch.len()), |b| {
        b.iter(|| {
            let sc = PhysicsScorer::new(&block, knife);
            let none = BTreeSet::new();
            black_box(on_all_cores(&batch, |_, &(w, p, a)| {
                sc.simulate_fast(w, p, a, &none).is_ok()
            }))
        })
    });
    g.finish();
    // A plan's cuts in cutting order, each on the block as the earlier ones left it (no
    // reuse: every cut condenses its own surroundings), as `honeycut score` does.
    let plan: Vec<(usize, Vec2, f64)> = walls(&block, 300)
        .into_iter()
        .map(|w| {
            let (p, t) = physics::network::point_at(&block.walls[w].points, 0.75);
            (w, p, t.perp().angle())
        })
        .collect();
    let plunges: Vec<PlungeAt> = plan
        .iter()
        .map(|&(_, at, knife_rad)| PlungeAt { at, knife_rad })
        .collect();
    let mut g = c.benchmark_group("physics/score_plan");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    g.bench_function(format!("{}_cuts_in_order_all_cores", plan.len()), |b| {
        b.iter(|| {
            let sc = PhysicsScorer::new(&block, knife);
            black_box(
                sc.simulate_in_order(&plunges, PlungeModel::Fast, false, &|_, _| {}, &|| false),
            )
        })
    });
    g.finish();
    // The rapier models, for scale.
    let sc = PhysicsScorer::new(&block, knife);
    let mut g = c.benchmark_group("physics/rapier");
    g.sample_size(10);
    g.bench_function("one_cut_local", |b| {
        b.iter(|| black_box(sc.simulate(one.0, one.1, one.2, &RegionOptions::local())))
    });
    // The held model and candidates on it: `cargo bench -p physics --bench rapier`.
    g.finish();
    if std::env::var_os("HONEYCUT_BENCH_COMPRESS").is_some() {
        let regular = generate(&Preset::Regular.params(), 200.0, 200.0, 1)
            .expect("generate")
            .block;
        let mut g = c.benchmark_group("physics/compress");
        g.sample_size(10);
        g.measurement_time(Duration::from_secs(60));
        // The defaults: a periodic strip of 2 × 7 cells, one segment a wall, Gauss hinges,
        // four solver iterations.
        g.bench_function("2x7_cells_periodic_defaults", |b| {
            let opt = CompressionOptions::default();
            b.iter(|| black_box(compress(&regular, &opt, |_, _| {}).expect("compress")))
        });
        g.finish();
    }
}

criterion_group!(benches, bench_physics);
criterion_main!(benches);
