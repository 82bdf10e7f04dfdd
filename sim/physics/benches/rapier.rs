//! The rapier models' cost, built without the rest of the workspace (`cargo bench -p physics
//! --bench rapier`, part of `make bench`): one cut on the local model (no hold-down), on
//! the held model (`PlungeModel::Held`: the hold-down, one ring of rapier walls, the far
//! field condensed onto its edge) and on it at three rings (what a plunge that slides
//! takes), and candidate cuts as the planner asks for them on the held model on both
//! cores (against the ≥ 50 candidates / s a rapier scorer would need), with the far
//! fields condensed once (the scorer keeps them) and afresh.

use criterion::{criterion_group, criterion_main, Criterion};
use physics::plunge::Knife;
use physics::region::RegionOptions;
use physics::scorer::PhysicsScorer;
use rayon::prelude::*;
use scenes::generate::{generate, params::Preset};
use scenes::geom::Vec2;
use std::hint::black_box;
use std::time::Duration;

/// The places the planner tries on each of `n_walls` walls spread over the block: from
/// 0.75 mm from node a outward in 0.25 mm steps, `per_wall` of them, the blade square.
fn candidates(block: &scenes::Block, n_walls: usize, per_wall: usize) -> Vec<(usize, Vec2, f64)> {
    // Inner walls long enough for the places (the first of the spread is at the corner).
    let step = (block.walls.len() / (4 * n_walls)).max(1);
    (0..block.walls.len())
        .step_by(step)
        .filter(|&w| block.walls[w].length_mm() > 0.75 + 0.25 * per_wall as f64 + 1.0)
        .skip(1)
        .take(n_walls)
        .flat_map(|w| {
            (0..per_wall).map(move |k| {
                let (p, t) =
                    physics::network::point_at(&block.walls[w].points, 0.75 + 0.25 * k as f64);
                (w, p, t.perp().angle())
            })
        })
        .collect()
}

/// Every candidate on the held model on both cores (rayon); each must settle.
fn settle_all(sc: &PhysicsScorer, cands: &[(usize, Vec2, f64)]) -> usize {
    let none = Default::default();
    let settled = cands
        .par_iter()
        .filter(|&&(w, p, a)| {
            sc.simulate_held(w, p, a, &none)
                .is_ok_and(|s| s.result.converged)
        })
        .count();
    assert_eq!(settled, cands.len(), "every candidate settles");
    settled
}

fn bench(c: &mut Criterion) {
    let block = generate(&Preset::Typical.params(), 400.0, 300.0, 7)
        .expect("generate")
        .block;
    let sc = PhysicsScorer::new(&block, Knife::default());
    let none = Default::default();
    let wide = RegionOptions::held_wide(sc.fast.hold_down.clone());
    let cands = candidates(&block, 2, 8);
    assert_eq!(cands.len(), 16, "two walls of eight places");
    let one = cands[0];
    let mut g = c.benchmark_group("physics/rapier");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    g.bench_function("one_cut_local", |b| {
        b.iter(|| black_box(sc.simulate(one.0, one.1, one.2, &RegionOptions::local())))
    });
    g.bench_function("one_cut_held", |b| {
        b.iter(|| black_box(sc.simulate_held(one.0, one.1, one.2, &none)))
    });
    g.bench_function("one_cut_held_three_rings", |b| {
        b.iter(|| black_box(sc.simulate(one.0, one.1, one.2, &wide)))
    });
    g.bench_function(format!("{}_candidates_held_all_cores", cands.len()), |b| {
        b.iter(|| black_box(settle_all(&sc, &cands)))
    });
    // The same with the far fields condensed afresh (a new scorer each time: what the
    // planner pays for a wall's first place).
    g.bench_function(
        format!("{}_candidates_held_all_cores_cold", cands.len()),
        |b| {
            b.iter(|| {
                let sc = PhysicsScorer::new(&block, Knife::default());
                black_box(settle_all(&sc, &cands))
            })
        },
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
