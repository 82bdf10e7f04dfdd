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
    let motion = twin::MotionSettings::for_machine(&s.machine);
    let run = twin::run(&program, &motion, &s.machine).expect("twin run");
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

/// The walls whose segments the knife's cutting edge crosses, found by looking at every
/// segment of every wall (no index): the truth the twin's plunges are held to.
fn walls_under_blade(block: &scenes::Block, at: Vec2, a_deg: f64, width_mm: f64) -> Vec<usize> {
    let half = Vec2::from_angle(a_deg.to_radians()) * (0.5 * width_mm);
    let (p, q) = (at - half, at + half);
    (0..block.walls.len())
        .filter(|&w| {
            block.walls[w]
                .points
                .windows(2)
                .any(|s| scenes::geom::segment_intersection(p, q, s[0], s[1]).is_some())
        })
        .collect()
}

/// Regression: the twin's controller always severed with a 5 mm blade (its blade width
/// was a third definition of the knife, next to the planner's and the physics', and
/// nothing set it), so a plan made for another knife was cut on the twin by a blade it
/// was not planned for, and `simulate`'s severed and uncut walls described that blade.
/// Now one `Knife` is used by all three: plans for a 2 mm, an 8 mm and a 40 mm knife, run
/// through the job runner on the twin (with default settings, so only the plan carries the
/// knife), sever exactly the walls that knife's edge crosses at each executed plunge. The
/// planner keeps a 2 or 8 mm blade clear of other walls, so there the width changes
/// nothing; a 40 mm blade reaches across the cells (17 mm across their flats) to other walls, so a wrong blade shows.
#[test]
fn the_twin_severs_exactly_the_walls_the_planned_knife_crosses() {
    use workflows::machine::{RunRequest, Target};
    use workflows::settings::SettingsSource;
    let dir = crate::util::scratch("knife");
    let quiet = workflows::Quiet::default();
    let block_path = dir.join("block.json");
    workflows::generate::generate(
        &workflows::generate::GenerateRequest {
            preset: Preset::Typical,
            seed: 5,
            size_mm: [650.0, 560.0],
            output: block_path.clone(),
            ..Default::default()
        },
        &quiet,
    )
    .expect("generate");
    let block = scenes::Block::load(&block_path).expect("block");
    let mut would_differ = 0;
    for width in [2.0, 8.0, 40.0] {
        let (plan, gcode) = (
            dir.join(format!("plan{width}.json")),
            dir.join(format!("part{width}.nc")),
        );
        workflows::plan::plan(
            &workflows::plan::PlanRequest {
                block: block_path.clone().into(),
                pattern: "builtin:flange".into(),
                settings: SettingsSource {
                    file: None,
                    // One placement: the knife, not the search, is under test.
                    set: vec![
                        format!("cut.knife_width_mm={width}"),
                        "search.rotate=false".into(),
                        "search.shifts=1".into(),
                        "search.refine_rounds=0".into(),
                    ],
                },
                output: Some(plan.clone()),
                gcode: Some(gcode.clone()),
                ..Default::default()
            },
            &quiet,
        )
        .expect("plan");
        let run = workflows::machine::run(
            &RunRequest {
                target: Target::Twin {
                    speed: 0.0,
                    faults: Default::default(),
                },
                gcode: Some(gcode),
                block: Some(block_path.clone().into()),
                plan: Some(plan.into()),
                home: true,
                ..Default::default()
            },
            &quiet,
        )
        .expect("run");
        assert!(
            run.twin_plunges.len() > 20,
            "{width} mm: {} plunges",
            run.twin_plunges.len()
        );
        for (k, p) in run.twin_plunges.iter().enumerate() {
            let want = walls_under_blade(&block, p.knife_in_block, p.a_deg, width);
            assert_eq!(p.severed_walls, want, "{width} mm knife, plunge {k}");
            if walls_under_blade(&block, p.knife_in_block, p.a_deg, 5.0) != want {
                would_differ += 1;
            }
        }
    }
    // The default 5 mm blade would have severed other walls at some of these plunges:
    // the test sees a wrong blade.
    assert!(
        would_differ > 0,
        "no plunge where the blade's width matters"
    );
}
