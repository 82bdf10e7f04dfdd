//! The machine twin runs the planner's programs: every plunge lands where the plan says.

use planner::scorer::GeometricScorer;
use planner::Settings;
use scenes::generate::{generate, Preset};
use scenes::geom::Vec2;

#[test]
fn the_twin_plunges_where_the_plan_cuts() {
    let block = generate(&Preset::Typical.params(), 700.0, 500.0, 9)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("s_panel")
        .expect("shape")
        .transformed(|q| q * 0.7);
    let mut s = Settings::default();
    s.search.rotate = false;
    s.search.shifts = 2;
    s.machine.knife_offset_mm = [35.0, 8.0];
    let sc = GeometricScorer {
        optimal_node_distance_mm: s.cut.optimal_node_distance_mm(),
    };
    let plan = planner::plan(&block, &pattern, &s, &sc).expect("plan");
    let (program, _) = planner::gcode::write(&plan, &s.machine).expect("gcode");
    let motion = sim::machine::MotionSettings::for_machine(&s.machine);
    let run = sim::machine::run(&program, &motion, &s.machine).expect("twin run");
    assert_eq!(run.plunges.len(), plan.cuts.len());
    for (i, (p, c)) in run.plunges.iter().zip(&plan.cuts).enumerate() {
        let d = p.knife_in_block.dist(Vec2::new(c.x_mm, c.y_mm));
        assert!(d <= 1e-3, "plunge {i} lands {d:.5} mm off its cut");
        let da = (p.a_deg - c.knife_deg).rem_euclid(180.0);
        assert!(da.min(180.0 - da) <= 0.01, "plunge {i} angle");
        assert!(
            (p.z_mm + block.height_mm + s.machine.backing_depth_mm).abs() < 1e-3,
            "plunge {i} depth {}",
            p.z_mm
        );
    }
    // Times are consistent: moves follow each other and add up to the cycle time.
    let mut t = 0.0;
    for m in &run.moves {
        assert!((m.start_s - t).abs() < 1e-9 && m.duration_s > 0.0);
        t += m.duration_s;
    }
    assert!((t - run.cycle_time_s).abs() < 1e-9);
    // A lower bound that ignores acceleration: the pure travel at top speed.
    let lower: f64 = run.moves.iter().map(|m| m.length / m.nominal).sum();
    assert!(run.cycle_time_s > lower);
}
