//! Planner figures: the paper's 0.17 m² shapes on a 1 m × 0.8 m typical block, the full
//! placement search included (corner, refinement, the whole block, polish: none of these finds a
//! clean placement early, so every stage runs), the quickest and the slowest of the
//! bundled shapes; and three part sizes at a fixed placement, to show plan time growing no
//! worse than linearly with the walls crossed. Run with `make bench`.

use criterion::{criterion_group, criterion_main, Criterion};
use planner::scorer::GeometricScorer;
use planner::Settings;
use scenes::generate::{generate, Preset};
use std::hint::black_box;

fn bench_plan(c: &mut Criterion) {
    let block = generate(&Preset::Typical.params(), 1000.0, 800.0, 7)
        .expect("generate")
        .block;
    let s = Settings::default();
    let scorer = GeometricScorer {
        optimal_node_distance_mm: s.cut.optimal_node_distance_mm(),
    };
    let mut g = c.benchmark_group("plan");
    g.sample_size(10);
    let shape = scenes::shapes::builtin("panel_rounded").expect("shape");
    g.bench_function("panel_rounded_0.17m2_full_search", |b| {
        b.iter(|| black_box(planner::plan(&block, &shape, &s, &scorer).expect("plan")))
    });
    let flange = scenes::shapes::builtin("flange").expect("shape");
    g.bench_function("flange_full_search", |b| {
        b.iter(|| black_box(planner::plan(&block, &flange, &s, &scorer).expect("plan")))
    });
    // Part sizes: the same shape scaled; a fixed placement, so only the cut work varies.
    let mut fixed = s.clone();
    fixed.search.rotate = false;
    fixed.search.shifts = 1;
    fixed.search.refine_rounds = 0;
    fixed.search.block_placements = 0;
    fixed.search.polish_rounds = 0;
    for scale in [0.5, 1.0, 1.5] {
        let part = shape.transformed(|q| q * scale);
        let plan = planner::plan(&block, &part, &fixed, &scorer).expect("plan");
        let name = format!("panel_rounded_x{scale}_{}cuts", plan.cuts.len());
        g.bench_function(name, |b| {
            b.iter(|| black_box(planner::plan(&block, &part, &fixed, &scorer).expect("plan")))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
