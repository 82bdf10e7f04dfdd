//! The honeycomb physics (the physics crate) against closed forms, and its reliability.

use physics::network::{graded_segments, uniform_segments, HingeRule};
use physics::plunge::{plunge, BladeFaces, Knife, PlungeSteps};
use physics::region::{around_cut, RegionOptions};
use physics::*;
use scenes::generate::{generate, params::Preset};
use scenes::geom::Vec2;
use scenes::index::BlockIndex;

/// A straight wall of span `l` from (-l/2, 0) to (l/2, 0): node a clamped, node b held in
/// rotation and across but free to slide along the wall (beam theory's clamped-clamped).
fn clamped_wall(l: f64, segments: Vec<f64>) -> Network {
    wall_between(l, segments, HingeRule::Midpoint, Vec2::new(1.0, 0.0))
}

/// The same wall with node b held in rotation and sliding along `slide`, with hinges by
/// `hinges`.
fn wall_between(l: f64, segments: Vec<f64>, hinges: HingeRule, slide: Vec2) -> Network {
    Network::build(NetworkSpec {
        ties: Vec::new(),
        foundation: None,
        far_field: None,
        hinges,
        nodes: vec![
            NodeSpec {
                position: Vec2::new(-l / 2.0, 0.0),
                support: Support::Clamped,
            },
            NodeSpec {
                position: Vec2::new(l / 2.0, 0.0),
                support: Support::Roller { axis: slide },
            },
        ],
        walls: vec![WallSpec {
            a: 0,
            b: 1,
            points: vec![Vec2::new(-l / 2.0, 0.0), Vec2::new(l / 2.0, 0.0)],
            double: false,
            segments,
            cut_at: None,
            tag: 0,
        }],
        material: Material::aluminium(),
        foil_mm: 0.1,
        height_mm: 40.0,
    })
    .expect("build")
}

/// Deflection at distance `a` from node a under a point load `p` (N), after `steps`.
fn deflection_under_load(net: &mut Network, l: f64, a: f64, p: f64, steps: usize) -> f64 {
    let at = Vec2::new(-l / 2.0 + a, 0.0);
    let pi = net
        .pieces
        .iter()
        .position(|q| q.s0 <= a && a <= q.s1 && q.s1 > q.s0)
        .expect("piece at the load");
    let local = at - net.pieces[pi].origin;
    for _ in 0..steps {
        net.clear_loads();
        let here = net.piece_point(pi, local);
        net.push_piece(pi, here, Vec2::new(0.0, -p));
        net.step();
    }
    -net.piece_point(pi, local).y
}

fn ei() -> f64 {
    Section::of(&Material::aluminium(), 0.1, 40.0, false).ei_n_mm2
}

#[test]
fn clamped_wall_mid_span_load_matches_euler_bernoulli_and_converges() {
    let (l, p) = (10.0, 0.2);
    let exact = beam::clamped_clamped_deflection_at_load(p, 5.0, l, ei());
    let mut errors = Vec::new();
    for n in [6, 12, 24] {
        let mut net = clamped_wall(l, uniform_segments(l, n));
        let got = deflection_under_load(&mut net, l, 5.0, p, 4);
        errors.push((got / exact - 1.0).abs());
    }
    assert!(errors[2] < 0.02, "N = 24: {:.3} % off", errors[2] * 100.0);
    assert!(
        errors[0] > errors[1] && errors[1] > errors[2],
        "error falls with refinement: {errors:?}"
    );
    // Second order: halving the segments divides the error by about four.
    assert!(
        errors[0] / errors[1] > 3.0 && errors[1] / errors[2] > 3.0,
        "{errors:?}"
    );
}

#[test]
fn an_end_loaded_wall_is_exact_with_gauss_hinges_and_converges_as_the_midpoint_rule_says() {
    // A wall loaded only at its ends, as every wall of a compressed honeycomb is: here a
    // cantilever from a clamped node, pushed across at its free node. Euler–Bernoulli:
    // δ = P·l³/(3·EI). The moment is linear along the wall, so the two-point Gauss rule of
    // the hinges is exact at one segment; the midpoint rule's error for the cantilever is
    // −1/(4N²) of the compliance (for the S-bend of a honeycomb wall, −1/N²).
    let (l, p) = (10.0f64, 0.01);
    let exact = p * l.powi(3) / (3.0 * ei());
    let tip = |hinges: HingeRule, n: usize| {
        let mut net = Network::build(NetworkSpec {
            ties: Vec::new(),
            foundation: None,
            far_field: None,
            hinges,
            nodes: vec![
                NodeSpec {
                    position: Vec2::new(0.0, 0.0),
                    support: Support::Clamped,
                },
                NodeSpec {
                    position: Vec2::new(l, 0.0),
                    support: Support::Free,
                },
            ],
            walls: vec![WallSpec {
                a: 0,
                b: 1,
                points: vec![Vec2::new(0.0, 0.0), Vec2::new(l, 0.0)],
                double: false,
                segments: uniform_segments(l, n),
                cut_at: None,
                tag: 0,
            }],
            material: Material::aluminium(),
            foil_mm: 0.1,
            height_mm: 40.0,
        })
        .expect("build");
        let node_b = net.node_bodies[1];
        let piece = net
            .pieces
            .iter()
            .position(|q| q.body == node_b)
            .expect("node b's piece");
        for _ in 0..8 {
            net.clear_loads();
            let at = Vec2::new(l, 0.0) + net.node_displacement(1);
            net.push_piece(piece, at, Vec2::new(0.0, p));
            net.step();
        }
        net.node_displacement(1).y
    };
    for n in [1usize, 2, 4] {
        let got = tip(HingeRule::Gauss, n);
        assert!(
            (got / exact - 1.0).abs() < 0.003,
            "Gauss, {n} segments: {got:.6} mm vs {exact:.6} mm ({:+.2} %)",
            (got / exact - 1.0) * 100.0
        );
    }
    for n in [2usize, 4, 8] {
        let got = tip(HingeRule::Midpoint, n);
        let predicted = exact * (1.0 - 1.0 / (4.0 * (n * n) as f64));
        assert!(
            (got / predicted - 1.0).abs() < 0.003,
            "midpoint, {n} segments: {got:.6} mm vs {predicted:.6} mm ({exact:.6} mm continuous)"
        );
    }
}

#[test]
fn clamped_wall_load_one_mm_from_a_node_matches_euler_bernoulli() {
    let (l, p) = (10.0, 0.2);
    let exact = beam::clamped_clamped_deflection_at_load(p, 1.0, l, ei());
    let mut errors = Vec::new();
    for fine in [0.5, 0.25, 0.1] {
        let segs = graded_segments(l, &[1.0], fine, 1.0, 1.0);
        let mut net = clamped_wall(l, segs);
        let got = deflection_under_load(&mut net, l, 1.0, p, 4);
        errors.push((got / exact - 1.0).abs());
    }
    assert!(errors[2] < 0.02, "finest: {:.3} % off", errors[2] * 100.0);
    assert!(
        errors[0] > errors[2],
        "error falls with refinement: {errors:?}"
    );
}

/// A straight wall of length `l` along x through the origin, both ends free, standing on
/// `foundation`, in `n` segments.
fn wall_on_foundation(l: f64, n: usize, foundation: network::Foundation) -> Network {
    let free = |x: f64| NodeSpec {
        position: Vec2::new(x, 0.0),
        support: Support::Free,
    };
    let mut net = Network::build(NetworkSpec {
        ties: Vec::new(),
        foundation: Some(foundation),
        far_field: None,
        hinges: HingeRule::Midpoint,
        nodes: vec![free(-l / 2.0), free(l / 2.0)],
        walls: vec![WallSpec {
            a: 0,
            b: 1,
            points: vec![Vec2::new(-l / 2.0, 0.0), Vec2::new(l / 2.0, 0.0)],
            double: false,
            segments: uniform_segments(l, n),
            cut_at: None,
            tag: 0,
        }],
        material: Material::aluminium(),
        foil_mm: 0.1,
        height_mm: 40.0,
    })
    .expect("build");
    net.set_solver_iterations(4);
    net
}

#[test]
fn a_wall_on_the_rapier_hold_down_matches_hetenyi_and_slides_past_friction() {
    // The foundation the rapier models stand on, against the closed forms of a beam on an
    // elastic (Winkler) foundation. Across: an infinite beam under a point load sinks
    // w0 = P·β / 2k, β = (k / 4EI)^¼ (Hetényi); a free wall 10/β long is that within
    // e^−5 at its middle. Along: an inextensible wall moves rigidly, u = P / (k·L).
    let k = 10.0; // N/mm², stiffer than the default hold-down so the wall is short
    let beta = (k / (4.0 * ei())).powf(0.25);
    let l = 10.0 / beta;
    let slip = 1.0; // N/mm
    let found = network::Foundation {
        n_per_mm2: k,
        slip_n_per_mm: slip,
    };
    // Across, at the middle: a load small enough not to slide (P·β/2 ≪ slip per mm).
    let p = 0.2;
    let exact = p * beta / (2.0 * k);
    let mut errors = Vec::new();
    for n in [32, 64, 128] {
        let mut net = wall_on_foundation(l, n, found);
        let w = deflection_under_load(&mut net, l, 0.5 * l, p, 40);
        errors.push((w - exact) / exact);
        assert!(net.slip_utilisation() < 0.5, "{}", net.slip_utilisation());
    }
    // Measured: −1.6 %, −0.39 %, −0.09 %: second order in the segments.
    eprintln!("across: w0 {exact:.5} mm, errors at 32/64/128 segments {errors:?}");
    assert!(errors[2].abs() < 0.005, "{errors:?}");
    assert!(
        errors[2].abs() < errors[1].abs() && errors[1].abs() < errors[0].abs(),
        "{errors:?}"
    );
    // Along: a push of half the friction moves the wall P / (k·L); it springs back.
    let mut net = wall_on_foundation(l, 32, found);
    let end = net.pieces.iter().position(|q| q.s0 == 0.0).expect("end");
    let push = |net: &mut Network, f: f64, steps: usize| {
        for _ in 0..steps {
            net.clear_loads();
            let at = net.piece_point(end, Vec2::ZERO);
            net.push_piece(end, at, Vec2::new(f, 0.0));
            net.step();
        }
        net.node_displacement(0).x
    };
    let half = 0.5 * slip * l;
    let u = push(&mut net, half, 20);
    let rigid = half / (k * l);
    assert!(
        (u - rigid).abs() < 0.005 * rigid,
        "along: {u} mm, closed form {rigid} mm"
    );
    let back = push(&mut net, 0.0, 20);
    assert!(back.abs() < 0.005 * rigid, "springs back: {back} mm");
    assert_eq!(net.max_slid_mm(), 0.0);
    // Twice the friction: it slides on (no equilibrium), and what it slid stays.
    let slid_at = |net: &mut Network, steps| push(net, 2.0 * slip * l, steps);
    let u10 = slid_at(&mut net, 10);
    let u20 = slid_at(&mut net, 10);
    assert!(u20 > u10 && u10 > slip / k, "sliding: {u10} then {u20} mm");
    assert!(net.slip_utilisation() > 1.0);
    let kept = push(&mut net, 0.0, 20);
    let presliding = slip / k;
    assert!(
        (kept - (u20 - presliding)).abs() < 0.01 * presliding,
        "released after sliding to {u20} mm: {kept} mm kept, expected {} mm",
        u20 - presliding
    );
    assert!((net.max_slid_mm() - kept).abs() < 0.01 * presliding);
}

#[test]
fn network_rejects_bad_specs_naming_the_wall() {
    let mut spec = NetworkSpec {
        ties: Vec::new(),
        foundation: None,
        far_field: None,
        hinges: HingeRule::Midpoint,
        nodes: vec![
            NodeSpec {
                position: Vec2::new(0.0, 0.0),
                support: Support::Clamped,
            },
            NodeSpec {
                position: Vec2::new(10.0, 0.0),
                support: Support::Free,
            },
        ],
        walls: vec![WallSpec {
            a: 0,
            b: 7,
            points: vec![Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0)],
            double: false,
            segments: uniform_segments(10.0, 4),
            cut_at: None,
            tag: 42,
        }],
        material: Material::aluminium(),
        foil_mm: 0.1,
        height_mm: 40.0,
    };
    let e = Network::build(spec.clone())
        .err()
        .expect("dangling node")
        .to_string();
    assert!(e.contains("wall 42"), "{e}");
    spec.walls[0].b = 1;
    spec.walls[0].segments = vec![0.0, 3.0, 2.0, 10.0];
    let e = Network::build(spec.clone())
        .err()
        .expect("unordered segments")
        .to_string();
    assert!(e.contains("wall 42") && e.contains("increasing"), "{e}");
    spec.walls[0].segments = uniform_segments(10.0, 4);
    spec.walls[0].cut_at = Some(0);
    assert!(Network::build(spec).is_err(), "a cut at the node");
}

fn sample_block(preset: Preset, seed: u64) -> scenes::Block {
    generate(&preset.params(), 120.0, 100.0, seed)
        .expect("generate")
        .block
}

/// A single wall well inside the block, its cut at `d` from node a.
fn inner_single_wall(block: &scenes::Block) -> usize {
    single_wall_near(block, Vec2::new(60.0, 50.0))
}

/// The single wall longer than 6 mm that starts nearest `c` (block frame).
fn single_wall_near(block: &scenes::Block, c: Vec2) -> usize {
    (0..block.walls.len())
        .filter(|&w| !block.walls[w].double && block.walls[w].length_mm() > 6.0)
        .min_by(|&x, &y| {
            block.walls[x].points[0]
                .dist(c)
                .total_cmp(&block.walls[y].points[0].dist(c))
        })
        .expect("a single wall")
}

#[test]
fn a_square_blade_pushes_the_cut_ends_apart_by_its_thickness() {
    let block = sample_block(Preset::Regular, 1);
    let index = BlockIndex::new(&block);
    let w = inner_single_wall(&block);
    let wall = &block.walls[w];
    let d = 0.75;
    let (_, t) = physics::network::point_at(&wall.points, d);
    let region = around_cut(
        &index,
        &Material::aluminium(),
        w,
        d,
        3.0,
        &RegionOptions::local(),
        &Default::default(),
    )
    .expect("region");
    let mut net = Network::build(region.spec.clone()).expect("network");
    let stepping = PlungeSteps {
        relax_steps: 0,
        ..Default::default()
    };
    // Run the plunge up to the hold, then check where the two cut ends are.
    let r = plunge(
        &mut net,
        region.cut_wall,
        Vec2::ZERO,
        t.perp().angle(),
        &Knife::default(),
        &BladeFaces::default(),
        &stepping,
    );
    assert!(r.converged, "{r:?}");
    // The blade is gone after the plunge (relax 0): the ends sit where it left them.
    let mut gap_ends = Vec::new();
    for (i, p) in net.pieces.iter().enumerate() {
        if p.wall != region.cut_wall {
            continue;
        }
        for (end_s, local) in [(p.s0, p.local[0]), (p.s1, *p.local.last().expect("point"))] {
            if (end_s - d).abs() < 1e-9 {
                gap_ends.push(net.piece_point(i, local));
            }
        }
    }
    assert_eq!(gap_ends.len(), 2, "two cut ends");
    let gap = (gap_ends[0] - gap_ends[1]).dot(t).abs();
    assert!(
        (gap - 0.3).abs() < 0.02,
        "cut ends {gap:.4} mm apart along the wall; the blade is 0.3 mm"
    );
    // Both nodes carry the push; nothing else is touched.
    assert!(r.node_loads.iter().all(|n| n.force_n > 0.0), "{r:?}");
    assert!(r.collateral.is_empty(), "{r:?}");
}

#[test]
fn obliquity_bends_the_stub_and_loads_the_node_in_moment() {
    let block = sample_block(Preset::Regular, 1);
    let index = BlockIndex::new(&block);
    let w = inner_single_wall(&block);
    let (_, t) = physics::network::point_at(&block.walls[w].points, 2.0);
    let run = |off_deg: f64| {
        let region = around_cut(
            &index,
            &Material::aluminium(),
            w,
            2.0,
            3.0,
            &RegionOptions::local(),
            &Default::default(),
        )
        .expect("region");
        let mut net = Network::build(region.spec.clone()).expect("network");
        plunge(
            &mut net,
            region.cut_wall,
            Vec2::ZERO,
            t.perp().angle() + off_deg.to_radians(),
            &Knife::default(),
            &BladeFaces::default(),
            &PlungeSteps::default(),
        )
    };
    let square = run(0.0);
    let oblique = run(25.0);
    assert!(square.converged && oblique.converged);
    assert!(
        oblique.node_loads[0].moment_n_mm > 3.0 * square.node_loads[0].moment_n_mm,
        "square {:.3} N·mm, oblique {:.3} N·mm",
        square.node_loads[0].moment_n_mm,
        oblique.node_loads[0].moment_n_mm
    );
}

#[test]
fn a_blade_that_touches_a_neighbour_reports_collateral_force() {
    // Turn the blade at a cut 0.75 mm from a node until (by the planner's own clearance
    // query) its face overlaps a neighbouring wall: the plunge must then push that wall.
    let block = sample_block(Preset::Regular, 1);
    let index = BlockIndex::new(&block);
    let w = inner_single_wall(&block);
    let (p, t) = physics::network::point_at(&block.walls[w].points, 0.75);
    let cut = planner::settings::CutSettings::default();
    let square = t.perp().angle();
    let first_overlap = (1..=60)
        .map(|k| square + (2.0 * k as f64).to_radians())
        .find(|&a| planner::knife::clearance(&index, &cut, w, p, a) < 0.0)
        .expect("an angle at which the blade overlaps a neighbour");
    let run = |angle: f64| {
        let region = around_cut(
            &index,
            &Material::aluminium(),
            w,
            0.75,
            3.0,
            &RegionOptions::local(),
            &Default::default(),
        )
        .expect("region");
        let mut net = Network::build(region.spec.clone()).expect("network");
        plunge(
            &mut net,
            region.cut_wall,
            Vec2::ZERO,
            angle,
            &Knife::default(),
            &BladeFaces::default(),
            &PlungeSteps::default(),
        )
    };
    let clear = run(square);
    assert!(
        clear.collateral.iter().all(|c| c.force_n < 1e-3),
        "{clear:?}"
    );
    // Within 12° past the first overlap the blade presses the neighbour (the first
    // degrees only graze it: the neighbour's node gives way).
    let hit = (0..=6)
        .map(|k| run(first_overlap + (2.0 * k as f64).to_radians()))
        .find(|r| r.max_collateral_n() > 0.01);
    assert!(hit.is_some(), "no collateral force past the overlap");
}

#[test]
fn compression_with_the_defaults_is_within_ten_percent_of_gibson_ashby_both_ways() {
    // The default test: one period of a regular block across (two cells) with periodic
    // sides, seven cells long, one segment a wall with Gauss hinges (exact for walls
    // loaded at their ends: `an_end_loaded_wall_is_exact_…`), four solver iterations.
    let block = generate(&Preset::Regular.params(), 200.0, 200.0, 1)
        .expect("generate")
        .block;
    for axis in [compress::Axis::W, compress::Axis::L] {
        let opt = compress::CompressionOptions {
            axis,
            ..Default::default()
        };
        let r = compress::compress(&block, &opt, |_, _| {}).expect("compress");
        assert!(r.converged, "{r:?}");
        assert_eq!(r.sides, compress::Sides::Periodic, "{r:?}");
        assert!(r.ties >= 5, "{r:?}");
        let e = r.modulus_mpa.expect("modulus");
        let lin = r.linear_modulus_mpa.expect("linear modulus");
        let ga = r.gibson_ashby_mpa;
        // Measured: rapier W −3.9 %, L −0.8 %; the frame of the same strip −0.0 % both
        // ways (the strip is the endless lattice; its extensometer reads the interior).
        assert!(
            (e / ga - 1.0).abs() < 0.10,
            "{axis:?}: rapier {e:.4} vs {ga:.4} MPa"
        );
        assert!(
            (lin / ga - 1.0).abs() < 0.01,
            "{axis:?}: frame {lin:.4} vs {ga:.4} MPa"
        );
        // Rapier below its frame by what its welds and ties leave unresolved.
        let rel = e / lin - 1.0;
        assert!(
            (-0.07..0.01).contains(&rel),
            "{axis:?}: rapier {:+.1} % from its frame",
            rel * 100.0
        );
        // Poisson's ratio of regular hexagons is 1 (measured W 0.968, L 0.985).
        let nu = r.poisson_ratio.expect("Poisson's ratio");
        assert!((nu - 1.0).abs() < 0.06, "{axis:?}: ν = {nu:.3}");
        // Linear at small strain: each increment's secant within 3 % of the last one's.
        let last = r.curve.last().expect("curve");
        let sec = |p: &compress::CurvePoint| p.stress_mpa / p.interior_strain;
        for p in &r.curve {
            assert!((sec(p) / sec(last) - 1.0).abs() < 0.03, "{:?}", r.curve);
        }
    }
}

#[test]
fn a_periodic_strip_on_the_linear_frame_is_gibson_ashby_at_every_length_width_and_cell() {
    // The frame (exact for a linear elastic lattice) of a periodic strip: the extensometer
    // in its interior reads the endless lattice's modulus at any length and width, and
    // Poisson's ratio 1; between the plates the cells they cut make it softer, less so as
    // the strip grows.
    let block = generate(&Preset::Regular.params(), 900.0, 900.0, 1)
        .expect("generate")
        .block;
    let mut params = Preset::Regular.params();
    params.material = scenes::block::Material::Aramid;
    params.cell_mm = 5.0;
    params.foil_mm = 0.05;
    let small = generate(&params, 450.0, 450.0, 1).expect("generate").block;
    for (b, material) in [
        (&block, Material::aluminium()),
        (&small, Material::aramid()),
    ] {
        for axis in [compress::Axis::W, compress::Axis::L] {
            let (gw, gl) =
                beam::gibson_ashby_moduli(b.foil_mm / b.cell_mm, 1.0, 30f64.to_radians());
            let ga = material.youngs_modulus_mpa * if axis == compress::Axis::W { gw } else { gl };
            let mut plates = Vec::new();
            for (across, along) in [(2, 4), (2, 7), (4, 7), (2, 14), (2, 28)] {
                let opt = compress::CompressionOptions {
                    axis,
                    cells_across: across,
                    cells_along: along,
                    sides: compress::Sides::Periodic,
                    ..Default::default()
                };
                let e = compress::linear_moduli_of(b, &opt).expect("modulus");
                let gap = e.interior_mpa / ga - 1.0;
                // Measured: within 0.1 % at every size but W 2 × 4 (+0.17 %); ν within 0.3 %.
                assert!(
                    gap.abs() < 0.006,
                    "{axis:?} {across}×{along}: {:+.2} %",
                    gap * 100.0
                );
                assert!(
                    (e.poisson_ratio - 1.0).abs() < 0.005,
                    "{axis:?} {across}×{along}: ν {}",
                    e.poisson_ratio
                );
                if across == 2 {
                    plates.push(e.plate_mpa / ga - 1.0);
                }
            }
            assert!(
                plates.windows(2).all(|w| w[1].abs() < w[0].abs()),
                "{axis:?}: {plates:?}"
            );
        }
    }
}

#[test]
fn periodic_sides_are_refused_where_the_block_does_not_repeat_and_auto_falls_back_to_free() {
    let typical = generate(&Preset::Typical.params(), 300.0, 300.0, 2)
        .expect("generate")
        .block;
    let opt = |sides, cells_across| compress::CompressionOptions {
        sides,
        cells_across,
        ..Default::default()
    };
    let e = compress::compress_linear(&typical, &opt(compress::Sides::Periodic, 6))
        .expect_err("a typical block does not repeat");
    assert!(
        matches!(e, compress::CompressionError::NotPeriodic { .. }),
        "{e}"
    );
    assert!(e.to_string().contains("--sides free"), "{e}");
    let r = compress::compress_linear(&typical, &opt(compress::Sides::Auto, 6)).expect("auto");
    assert_eq!((r.sides, r.ties), (compress::Sides::Free, 0));
    assert!(
        r.free_because
            .as_deref()
            .is_some_and(|w| w.contains("image")),
        "{r:?}"
    );
    // A regular block across W repeats every two cells (its rows alternate).
    let regular = generate(&Preset::Regular.params(), 200.0, 200.0, 1)
        .expect("generate")
        .block;
    let e = compress::compress_linear(&regular, &opt(compress::Sides::Periodic, 3))
        .expect_err("three cells across W are not a period");
    assert!(e.to_string().contains("even number of cells"), "{e}");
}

/// Random plunges (wall, place along it, blade turned up to ±0.6 rad from square) over
/// random blocks of every preset, `n` blocks × 4.
fn random_plunges(n: usize, mut each: impl FnMut(u64, &scorer::PhysicsScorer, usize, Vec2, f64)) {
    for seed in 0..n as u64 {
        let preset = [Preset::Regular, Preset::Typical, Preset::Harsh][seed as usize % 3];
        let block = sample_block(preset, seed);
        let sc = scorer::PhysicsScorer::new(&block, Knife::default());
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..4 {
            let w = rng.random_range(0..block.walls.len());
            let wall = &block.walls[w];
            let l = wall.length_mm();
            let s = rng.random_range(0.3..(l - 0.3).max(0.31));
            let (p, t) = physics::network::point_at(&wall.points, s.min(l - 0.05));
            let angle = t.perp().angle() + rng.random_range(-0.6..0.6);
            each(seed, &sc, w, p, angle);
        }
    }
}

#[test]
fn fast_plunges_on_random_blocks_stay_finite() {
    // `make stress` runs 250 blocks × 4 = 1,000 plunges.
    let n: usize = std::env::var("HONEYCUT_PHYSICS_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(12);
    let mut done = 0;
    random_plunges(n, |seed, sc, w, p, angle| {
        match sc.simulate_fast(w, p, angle, &Default::default()) {
            Ok(r) => {
                let x = &r.result;
                // The fast model's contact solve is exact: it always settles.
                assert!(x.converged, "seed {seed} wall {w}: {x:?}");
                assert!(r.damage.is_finite(), "seed {seed} wall {w}: {r:?}");
                assert!(
                    x.peak_deflection_mm.is_finite() && x.peak_deflection_mm < 5.0,
                    "seed {seed} wall {w}: {x:?}"
                );
                assert!(x.node_loads.iter().all(|l| l.force_n.is_finite()));
                done += 1;
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    });
    assert!(done * 10 >= n * 4 * 9, "{done} of {} simulated", n * 4);
}

#[test]
fn rapier_plunges_on_random_blocks_stay_finite_and_say_when_they_do_not_settle() {
    let n: usize = std::env::var("HONEYCUT_PHYSICS_SEEDS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .map_or(9, |n| n.min(60));
    let mut converged = 0;
    random_plunges(n, |seed, sc, w, p, angle| {
        match sc.simulate(w, p, angle, &RegionOptions::local()) {
            Ok(r) => {
                let x = &r.result;
                if x.converged {
                    converged += 1;
                    assert!(r.damage.is_finite(), "seed {seed} wall {w}: {r:?}");
                    assert!(
                        x.peak_deflection_mm.is_finite() && x.peak_deflection_mm < 5.0,
                        "seed {seed} wall {w}: {x:?}"
                    );
                } else {
                    assert!(
                        r.damage.is_nan(),
                        "an unsettled plunge gives no damage number"
                    );
                }
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    });
    // Measured: 35 of 48 settle within the plunge's 12 hold steps (the free edge lets an
    // oblique blade swing the stub for longer); the rest say so.
    assert!(
        converged * 10 >= n * 4 * 6,
        "{converged} of {} settled",
        n * 4
    );
}

/// A fixed set of plunges on both models (the fast linear frame and the rapier patch):
/// eight walls of a typical block, the knife 0.75 mm and 2.5 mm from node a, square and
/// turned 0.3 rad, each plunge's whole result as JSON; the turned ones also with the
/// blade's faces' friction (μ 0.5) on the fast model and on rapier on the hold-down.
fn fixed_plunges() -> serde_json::Value {
    let block = sample_block(Preset::Typical, 5);
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let mut with_friction = scorer::PhysicsScorer::new(&block, Knife::default());
    with_friction.faces.friction = 0.5;
    let mut out = Vec::new();
    for w in (0..block.walls.len())
        .step_by(block.walls.len() / 8 + 1)
        .take(8)
    {
        let wall = &block.walls[w];
        for (k, (s_mm, turn)) in [(0.75, 0.0), (2.5, 0.3)].into_iter().enumerate() {
            let (p, t) = physics::network::point_at(&wall.points, s_mm);
            let knife = t.perp().angle() + turn;
            let json = |r: Result<scorer::CutScore, scorer::ScoreError>| match r {
                Ok(r) => serde_json::to_value(&r).expect("json"),
                Err(e) => serde_json::json!({ "error": e.to_string() }),
            };
            let fast = json(sc.simulate_fast(w, p, knife, &Default::default()));
            // Rapier on the first place of each wall (seconds a plunge).
            let rapier = (k == 0).then(|| json(sc.simulate(w, p, knife, &RegionOptions::local())));
            // Both models with the blade's faces' friction on the turned place (rapier on
            // the hold-down, where its friction is checked against the fast model's).
            let fast_friction = (k == 1)
                .then(|| json(with_friction.simulate_fast(w, p, knife, &Default::default())));
            let rapier_friction = (k == 1)
                .then(|| json(with_friction.simulate_held(w, p, knife, &Default::default())));
            out.push(serde_json::json!({
                "wall": w, "s_mm": s_mm, "knife_rad": knife, "fast": fast, "rapier": rapier,
                "fast_friction": fast_friction, "rapier_friction": rapier_friction,
            }));
        }
    }
    serde_json::Value::Array(out)
}

#[test]
fn a_fixed_set_of_plunges_gives_the_results_stored_in_its_golden_file() {
    // Bit for bit: rapier is built with `enhanced-determinism` (libm's math instead of the
    // platform's), the fast model is plain f64, and serde_json writes every f64 so that
    // it reads back exactly. A change that moves a result fails here, naming the plunge;
    // if the change is meant, rewrite the file: HONEYCUT_BLESS=1 cargo test -- golden.
    let golden = crate::util::repo_dir().join("tests/golden/physics_plunges.json");
    let now = fixed_plunges();
    assert_eq!(
        now,
        fixed_plunges(),
        "the same plunges twice in one run differ"
    );
    if std::env::var_os("HONEYCUT_BLESS").is_some() {
        std::fs::create_dir_all(golden.parent().expect("parent")).expect("mkdir");
        std::fs::write(
            &golden,
            serde_json::to_string_pretty(&now).expect("json") + "\n",
        )
        .expect("write the golden file");
        return;
    }
    let text = std::fs::read_to_string(&golden).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (write it with HONEYCUT_BLESS=1 cargo test -- golden)",
            golden.display()
        )
    });
    let stored: serde_json::Value = serde_json::from_str(&text).expect("golden JSON");
    let (now_list, stored_list) = (
        now.as_array().expect("list"),
        stored.as_array().expect("golden list"),
    );
    assert_eq!(
        now_list.len(),
        stored_list.len(),
        "plunges in the golden file"
    );
    for (i, (a, b)) in now_list.iter().zip(stored_list).enumerate() {
        for model in ["fast", "rapier", "fast_friction", "rapier_friction"] {
            assert!(
                a[model] == b[model],
                "plunge {i} (wall {}, {} mm, knife {} rad), {model} model: now {}\n  stored {}",
                a["wall"],
                a["s_mm"],
                a["knife_rad"],
                a[model],
                b[model]
            );
        }
    }
}

#[test]
fn physics_scorer_plans_a_part() {
    let block = generate(&Preset::Typical.params(), 260.0, 200.0, 3)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("panel_rounded").expect("shape");
    let settings = planner::Settings::default();
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    // The bundled shapes are ~0.17 m²; scale this one down to fit the small block.
    let small = pattern.transformed(|p| p * 0.3);
    let plan = planner::plan(
        &block,
        &small,
        &settings,
        &workflows::physics_scorer::PhysicsCutScorer(&sc),
    )
    .expect("plan");
    assert_eq!(plan.scorer, "physics");
    assert!(!plan.cuts.is_empty());
}

/// The physics scorer ranks a cut's places by damage only where the damage tells them
/// apart (`scorer::RESOLUTION`, 10 %: its models' agreement); within that the paper's
/// rule decides (as close to the node as the clearance allows). Ranked on every
/// difference, a square cut's 12 % along a wall moved the cuts off the nodes, and the
/// cuts moved off kept the planner from relocating double-wall cuts (the relocation
/// radius is measured from the place chosen).
#[test]
fn the_physics_scorer_keeps_the_papers_rule_where_its_damage_cannot_tell_places_apart() {
    // Measured: geometric scorer median node distance 0.75 mm, 20 double walls, mean
    // damage 0.066; physics on every difference 1.75 mm, 31, 0.057; physics at its
    // resolution 0.81 mm, 20, 0.058 (the same placement: the search is geometric).
    let block = generate(&Preset::Typical.params(), 600.0, 600.0, 4)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("flange").expect("shape");
    let settings = planner::Settings::default();
    let geometric = planner::scorer::GeometricScorer {
        optimal_node_distance_mm: settings.cut.optimal_node_distance_mm(),
    };
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let mut exact = scorer::PhysicsScorer::new(&block, Knife::default());
    exact.resolution = 0.0;
    let figures = |plan: &planner::plan::Plan| {
        let mut nd: Vec<f64> = plan.cuts.iter().map(|c| c.node_distance_mm).collect();
        nd.sort_by(f64::total_cmp);
        let doubles = plan.cuts.iter().filter(|c| c.double).count();
        let plunges: Vec<scorer::PlungeAt> = workflows::physics_scorer::plunges_of(plan);
        let damage: Vec<f64> = sc
            .simulate_in_order(
                &plunges,
                scorer::PlungeModel::Fast,
                false,
                &|_, _| {},
                &|| false,
            )
            .expect("not cancelled")
            .iter()
            .map(|p| p.damage())
            .filter(|d| d.is_finite())
            .collect();
        let mean = damage.iter().sum::<f64>() / damage.len().max(1) as f64;
        (nd[nd.len() / 2], doubles, mean, plan.placement.clone())
    };
    let geometric_plan = planner::plan(&block, &pattern, &settings, &geometric).expect("plan");
    let g = figures(&geometric_plan);
    let p = figures(
        &planner::plan(
            &block,
            &pattern,
            &settings,
            &workflows::physics_scorer::PhysicsCutScorer(&sc),
        )
        .expect("plan"),
    );
    let e = figures(
        &planner::plan(
            &block,
            &pattern,
            &settings,
            &workflows::physics_scorer::PhysicsCutScorer(&exact),
        )
        .expect("plan"),
    );
    eprintln!(
        "(median node distance mm, double walls, mean damage): geometric {:?}, physics {:?}, physics on every difference {:?}",
        (g.0, g.1, g.2),
        (p.0, p.1, p.2),
        (e.0, e.1, e.2)
    );
    assert_eq!(g.3, p.3, "the same placement");
    assert!(
        p.0 <= g.0 + 0.25,
        "median node distance {} against {}",
        p.0,
        g.0
    );
    assert!(p.1 <= g.1, "double walls {} against {}", p.1, g.1);
    // It still lowers the damage, and gives up little of what ranking on every
    // difference would.
    assert!(
        p.2 < g.2,
        "mean damage {} against the geometric {}",
        p.2,
        g.2
    );
    assert!(p.2 <= 1.05 * e.2, "mean damage {} against {}", p.2, e.2);
    // A plan that cuts one wall twice (the search's plans did here, two relocations onto
    // one wall; when this one does not, its first cut repeated at once stands in): in
    // cutting order the second plunge meets it severed, and `score` says so, naming the
    // first cut.
    let mut geometric_plan = geometric_plan;
    let cut_twice = |plan: &planner::plan::Plan| -> Vec<usize> {
        (0..plan.cuts.len())
            .filter(|&k| plan.cuts[..k].iter().any(|c| c.wall == plan.cuts[k].wall))
            .collect()
    };
    if cut_twice(&geometric_plan).is_empty() {
        let first = geometric_plan.cuts[0].clone();
        geometric_plan.cuts.insert(1, first);
    }
    let twice = cut_twice(&geometric_plan);
    assert!(!twice.is_empty(), "no wall cut twice in this plan");
    let dir = crate::util::scratch("cut-twice");
    let (b, pl) = (dir.join("block.json"), dir.join("plan.json"));
    block.save(&b).expect("save the block");
    geometric_plan.save(&pl).expect("save the plan");
    let (code, out, err) = crate::util::honeycut(&[
        "--json",
        "score",
        "--block",
        b.to_str().expect("path"),
        "--plan",
        pl.to_str().expect("path"),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    let failed = v["failed"].as_array().expect("failed");
    for &k in &twice {
        let why = failed
            .iter()
            .find(|f| f[0].as_u64() == Some(k as u64 + 1))
            .unwrap_or_else(|| panic!("cut {} is not among the failed: {failed:?}", k + 1));
        assert!(
            why[1]
                .as_str()
                .is_some_and(|m| m.contains("was severed by cut")),
            "{why}"
        );
    }
}

#[test]
fn score_and_compress_commands_report_and_refuse_bad_input() {
    use crate::util::{honeycut, scratch};
    let dir = scratch("score");
    let block = dir.join("block.json");
    let plan = dir.join("plan.json");
    let b = block.to_str().expect("path");
    let p = plan.to_str().expect("path");
    let (code, _, err) = honeycut(&[
        "generate", "--preset", "typical", "--size", "700x600", "--seed", "3", "-o", b,
    ]);
    assert_eq!(code, 0, "{err}");
    let gcode = dir.join("part.nc");
    let g = gcode.to_str().expect("path");
    let (code, _, err) = honeycut(&[
        "plan",
        "--block",
        b,
        "--pattern",
        "builtin:l_bracket",
        "-o",
        p,
        "--gcode",
        g,
        "--allow-problems",
    ]);
    assert_eq!(code, 0, "{err}");
    let csv = dir.join("scores.csv");
    let (code, out, err) = honeycut(&[
        "--json",
        "score",
        "--block",
        b,
        "--plan",
        p,
        "--worst",
        "3",
        "--csv",
        csv.to_str().expect("path"),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    let cuts = v["cuts"].as_u64().expect("cuts");
    // Every cut simulated but the second plunge on a wall cut at both ends, which meets
    // its wall severed by the first and says so.
    let failed = v["failed"].as_array().expect("failed");
    assert!(
        failed.iter().all(|f| f[1]
            .as_str()
            .is_some_and(|w| w.contains("was severed by cut"))),
        "{failed:?}"
    );
    let simulated = v["simulated"].as_u64().expect("simulated");
    assert_eq!(simulated + failed.len() as u64, cuts);
    assert!(v["worst"].as_array().expect("worst").len() <= 3);
    let rows = std::fs::read_to_string(&csv).expect("csv").lines().count();
    assert_eq!(
        rows as u64,
        simulated + 1,
        "a header and a row per simulated cut"
    );
    // A picture of one plunge; a cut the plan does not have is named.
    let pic = dir.join("plunge.svg");
    let picture = |cut: &str| {
        honeycut(&[
            "score",
            "--block",
            b,
            "--plan",
            p,
            "--picture",
            pic.to_str().expect("path"),
            "--picture-cut",
            cut,
        ])
    };
    let (code, _, err) = picture("1");
    assert_eq!(code, 0, "{err}");
    let svg = std::fs::read_to_string(&pic).expect("picture");
    assert!(
        svg.starts_with("<svg") && svg.contains("blade in (displacements"),
        "{}",
        &svg[..200.min(svg.len())]
    );
    let (code, _, err) = picture("99999");
    assert_eq!(code, 1);
    assert!(err.contains("--picture-cut 99999"), "{err}");
    // The physics scorer's settings are checked: a rapier model without a hold-down is a
    // reference, not the planner's scorer; a damage resolution out of range is named.
    let physics_plan = |extra: &[&str]| {
        let mut args = vec![
            "plan",
            "--block",
            b,
            "--pattern",
            "builtin:l_bracket",
            "--scorer",
            "physics",
        ];
        args.extend_from_slice(extra);
        honeycut(&args)
    };
    let (code, _, err) = physics_plan(&["--model", "local"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("no hold-down") && err.contains("`held`"),
        "{err}"
    );
    let (code, _, err) = physics_plan(&["--damage-resolution", "1.5"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("damage resolution 1.5") && err.contains("from 0 to 1"),
        "{err}"
    );
    // The machine twin's executed plunges, applied to the block in order, meet the same
    // walls in the same states as `score` does: the same damage.
    let (code, out, err) = honeycut(&[
        "--json", "simulate", "--gcode", g, "--plan", p, "--block", b,
    ]);
    assert_eq!(code, 0, "{err}");
    let sim: serde_json::Value = serde_json::from_str(&out).expect("json");
    let ph = &sim["physics"];
    assert_eq!(ph["walls_simulated"].as_u64(), Some(simulated), "{ph}");
    let (m1, m2) = (
        ph["mean_damage"].as_f64().expect("mean"),
        v["mean_damage"].as_f64().expect("mean"),
    );
    assert!(
        (m1 - m2).abs() < 1e-3 * m2.max(1e-9),
        "simulate {m1} vs score {m2}"
    );
    // A plan made on another block names walls this one does not have.
    let other = dir.join("other.json");
    let o = other.to_str().expect("path");
    let (code, _, _) = honeycut(&[
        "generate", "--preset", "regular", "--size", "40x40", "-o", o,
    ]);
    assert_eq!(code, 0);
    let (code, _, err) = honeycut(&["score", "--block", o, "--plan", p]);
    assert_eq!(code, 1);
    assert!(err.contains("was the plan made on this block"), "{err}");
    // Compression: a patch larger than the block is refused with both sizes.
    let (code, _, err) = honeycut(&["compress", "--block", o, "--axis", "W"]);
    assert_eq!(code, 1);
    assert!(err.contains("does not fit"), "{err}");
    let (code, _, err) = honeycut(&["compress", "--max-strain", "2"]);
    assert_eq!(code, 1);
    assert!(err.contains("--max-strain"), "{err}");
}

/// A wall, one of its nodes, and a single neighbour at that node with the arc length 0.75
/// mm from the node along it: (first, shared node, second, s).
fn neighbours_at_a_node(block: &scenes::Block) -> (usize, usize, usize, f64) {
    let index = BlockIndex::new(block);
    let first = inner_single_wall(block);
    let shared = block.walls[first].a;
    let second = *index
        .walls_at(shared)
        .iter()
        .find(|&&w| w != first && !block.walls[w].double)
        .expect("a single neighbour at the node");
    let s = if block.walls[second].a == shared {
        0.75
    } else {
        block.walls[second].length_mm() - 0.75
    };
    (first, shared, second, s)
}

/// The force a cut puts on `node`.
fn force_at(c: &scorer::CutScore, node: usize) -> f64 {
    c.result
        .node_loads
        .iter()
        .find(|l| l.node == node)
        .map(|l| l.force_n)
        .expect("load at the node")
}

#[test]
fn a_wall_severed_by_an_earlier_plunge_carries_no_load() {
    // Cut a wall; then cut its neighbour at the shared node. On the block as the first
    // plunge left it, the first wall is out of the model and the shared node is free (not
    // held for lacking it), and the second plunge meets a node one wall weaker: its
    // load on that node differs from the intact block's.
    let block = sample_block(Preset::Regular, 1);
    let index = BlockIndex::new(&block);
    let (first, shared, second, s) = neighbours_at_a_node(&block);
    let severed: std::collections::BTreeSet<usize> = [first].into_iter().collect();
    let region = |sev: &std::collections::BTreeSet<usize>| {
        around_cut(
            &index,
            &Material::aluminium(),
            second,
            s,
            3.0,
            &RegionOptions::local(),
            sev,
        )
        .expect("region")
    };
    let intact = region(&Default::default());
    let after = region(&severed);
    let tags = |r: &physics::region::Region| -> Vec<usize> {
        r.spec.walls.iter().map(|w| w.tag).collect()
    };
    assert!(tags(&intact).contains(&first));
    assert!(!tags(&after).contains(&first), "the severed wall is out");
    let k = after
        .block_nodes
        .iter()
        .position(|&n| n == shared)
        .expect("shared node in the model");
    assert_eq!(after.spec.nodes[k].support, physics::network::Support::Free);
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let w = &block.walls[second];
    let (p, t) = physics::network::point_at(&w.points, s);
    let angle = t.angle() + std::f64::consts::FRAC_PI_2;
    let a = sc
        .simulate(second, p, angle, &RegionOptions::local())
        .expect("intact");
    let b = sc
        .simulate_after(second, p, angle, &RegionOptions::local(), &severed)
        .expect("after");
    let load_at_shared = |c: &scorer::CutScore| force_at(c, shared);
    eprintln!(
        "node load at the shared node: intact {:.3} N, first wall severed {:.3} N",
        load_at_shared(&a),
        load_at_shared(&b)
    );
    assert!(
        (load_at_shared(&a) - load_at_shared(&b)).abs() > 0.05 * load_at_shared(&a),
        "the earlier cut changes what the node takes"
    );
}

/// The block the physics figures are measured on (typical, 400 × 300 mm, seed 7).
fn typical_400_by_300() -> scenes::Block {
    generate(&Preset::Typical.params(), 400.0, 300.0, 7)
        .expect("generate")
        .block
}

/// Cuts 0.75 mm from a node on `n` walls spread over the block, the blade turned `off`
/// from square.
fn spread_cuts(block: &scenes::Block, n: usize, off: f64) -> Vec<(usize, Vec2, f64)> {
    let step = (block.walls.len() / n).max(1);
    (0..block.walls.len())
        .step_by(step)
        .filter(|&w| block.walls[w].length_mm() > 2.0)
        .take(n)
        .map(|w| {
            let (p, t) = physics::network::point_at(&block.walls[w].points, 0.75);
            (w, p, t.perp().angle() + off)
        })
        .collect()
}

#[test]
fn the_fast_model_agrees_with_the_rapier_patch_where_both_apply() {
    // Same region (three rings), a free edge held against rigid motion, no hold-down:
    // a linear frame condensed to the cut wall's nodes against a nonlinear multibody of
    // six segments a wall. Measured over 12 cuts of this block: deflection within 2.4 %
    // square and 8 % at 0.2 rad, node load within 2.5 %.
    let block = typical_400_by_300();
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    // Inner walls (the first of the spread is at the block's corner).
    let mut cuts = spread_cuts(&block, 12, 0.0)[1..3].to_vec();
    cuts.extend_from_slice(&spread_cuts(&block, 12, 0.2)[3..5]);
    let g = scorer::compare(&sc, &cuts);
    eprintln!("{g:?}");
    assert!(g.compared >= 3, "{g:?}");
    assert!(
        g.deflection_worst <= 0.1 && g.node_load_worst <= 0.1,
        "{g:?}"
    );
}

#[test]
fn the_fast_models_far_field_is_within_10_percent_of_twice_the_rings() {
    let block = typical_400_by_300();
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let g = scorer::compare_far_field(&sc, &spread_cuts(&block, 8, 0.0));
    eprintln!("{g:?}");
    assert_eq!(g.compared, g.cuts, "{g:?}");
    assert!(
        g.deflection_worst <= 0.1 && g.node_load_worst <= 0.1,
        "{g:?}"
    );
}

#[test]
fn the_fast_model_pushes_the_cut_ends_apart_and_the_hold_down_holds_them() {
    let block = sample_block(Preset::Regular, 1);
    let w = inner_single_wall(&block);
    let (p, t) = physics::network::point_at(&block.walls[w].points, 0.75);
    let run = |kpa: f64| {
        let fast = if kpa > 0.0 {
            fast::FastOptions::with_hold_down(fast::HoldDown {
                pressure_kpa: kpa,
                ..Default::default()
            })
        } else {
            fast::FastOptions::unheld(fast::FastOptions::default().rings)
        };
        let sc = scorer::PhysicsScorer::with_fast(&block, Knife::default(), fast);
        sc.simulate_fast(w, p, t.perp().angle(), &Default::default())
            .expect("simulate")
    };
    let force = |r: &scorer::CutScore| {
        r.result
            .node_loads
            .iter()
            .map(|n| n.force_n)
            .fold(0.0, f64::max)
    };
    let runs: Vec<scorer::CutScore> = [0.0, 5.0, 20.0, 80.0].iter().map(|&k| run(k)).collect();
    for r in &runs {
        // Each end moves at least half the blade's thickness (it clears the blade's face).
        assert!(r.result.peak_deflection_mm >= 0.15 - 1e-9, "{r:?}");
        assert!(
            r.result.converged && r.result.collateral.is_empty(),
            "{r:?}"
        );
        assert_eq!(r.model, scorer::Model::Fast);
    }
    // A firmer hold-down holds the walls around the cut harder: the same opening takes more force.
    for pair in runs.windows(2) {
        assert!(
            force(&pair[1]) > force(&pair[0]),
            "{:?}",
            runs.iter().map(force).collect::<Vec<_>>()
        );
    }
    assert_eq!(runs[0].result.slip_utilisation, 0.0);
    assert!(runs[2].result.slip_utilisation > 0.0);
}

#[test]
fn a_blade_that_overlaps_a_neighbour_presses_it_on_the_fast_model() {
    let block = sample_block(Preset::Regular, 1);
    let index = BlockIndex::new(&block);
    let w = inner_single_wall(&block);
    let (p, t) = physics::network::point_at(&block.walls[w].points, 0.75);
    let cut = planner::settings::CutSettings::default();
    let square = t.perp().angle();
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let clear = sc
        .simulate_fast(w, p, square, &Default::default())
        .expect("square");
    assert!(clear.result.collateral.is_empty(), "{clear:?}");
    let overlap = (1..=60)
        .map(|k| square + (2.0 * k as f64).to_radians())
        .find(|&a| planner::knife::clearance(&index, &cut, w, p, a) < 0.0)
        .expect("an angle at which the blade overlaps a neighbour");
    let hit = sc
        .simulate_fast(w, p, overlap + 4f64.to_radians(), &Default::default())
        .expect("overlapping");
    assert!(hit.result.max_collateral_n() > 0.01, "{hit:?}");
    assert!(
        hit.damage > clear.damage,
        "{} vs {}",
        hit.damage,
        clear.damage
    );
}

#[test]
fn a_wall_severed_earlier_carries_no_load_on_the_fast_model() {
    let block = sample_block(Preset::Regular, 1);
    let (first, shared, second, s) = neighbours_at_a_node(&block);
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let (p, t) = physics::network::point_at(&block.walls[second].points, s);
    let angle = t.perp().angle();
    let severed: std::collections::BTreeSet<usize> = [first].into_iter().collect();
    let a = sc
        .simulate_fast(second, p, angle, &Default::default())
        .expect("intact");
    let b = sc.simulate_fast(second, p, angle, &severed).expect("after");
    let at_shared = |c: &scorer::CutScore| force_at(c, shared);
    eprintln!(
        "fast: node load at the shared node: intact {:.3} N, first wall severed {:.3} N",
        at_shared(&a),
        at_shared(&b)
    );
    // One wall fewer at the node: it gives way more, the same opening takes less force.
    assert!(at_shared(&b) < 0.95 * at_shared(&a));
}

#[test]
fn the_linear_frame_of_a_free_sided_regular_patch_approaches_gibson_ashby_as_it_grows() {
    // The fast model's lattice against the closed form: a patch between plates, free at
    // its sides, is softer than the infinite honeycomb by its edges; the gap closes as
    // the patch grows. Its interior (the middle half both ways) is the core's own
    // response already in a small patch.
    let block = generate(&Preset::Regular.params(), 900.0, 900.0, 1)
        .expect("generate")
        .block;
    for axis in [compress::Axis::W, compress::Axis::L] {
        let (mut plate, mut interior, mut poisson) = (Vec::new(), Vec::new(), Vec::new());
        for k in [1usize, 2, 3, 5] {
            let opt = compress::CompressionOptions {
                axis,
                cells_across: 6 * k,
                cells_along: 7 * k,
                sides: compress::Sides::Free,
                ..Default::default()
            };
            let e = compress::linear_moduli_of(&block, &opt).expect("modulus");
            let (gw, gl) =
                beam::gibson_ashby_moduli(block.foil_mm / block.cell_mm, 1.0, 30f64.to_radians());
            let ga = Material::aluminium().youngs_modulus_mpa
                * if axis == compress::Axis::W { gw } else { gl };
            plate.push(e.plate_mpa / ga - 1.0);
            interior.push(e.interior_mpa / ga - 1.0);
            poisson.push(e.poisson_ratio);
        }
        eprintln!(
            "{axis:?}: linear frame vs Gibson–Ashby at 6×7, 12×14, 18×21, 30×35 cells: between the plates {plate:?}, interior {interior:?}, Poisson {poisson:?}"
        );
        // Measured between the plates: W −13.2, −4.3, −2.0, −0.9 %; L −24.9, −11.2, −7.4,
        // −4.3 %. In the interior (the extensometer): W −16.3, −5.8, −2.5, −0.8 %; L −18.8,
        // −8.6, −5.6, −3.3 %.
        assert!(
            plate.windows(2).all(|w| w[1].abs() < w[0].abs()),
            "{plate:?}"
        );
        let limit = if axis == compress::Axis::W {
            0.02
        } else {
            0.05
        };
        assert!(plate[3].abs() < limit, "{plate:?}");
        assert!(interior[3].abs() < 0.04, "{interior:?}");
        assert!(interior[1].abs() < 0.10, "{interior:?}");
        // Poisson's ratio of regular hexagons: 1 (measured within 0.6 % at 30 × 35).
        assert!((poisson[3] - 1.0).abs() < 0.03, "{poisson:?}");
    }
    // A second cell and foil (5 mm walls of 0.05 mm aramid): Gibson–Ashby scales as
    // E_s·(t/l)³, and so does the frame — the same gaps within 0.5 %.
    let mut params = Preset::Regular.params();
    params.material = scenes::block::Material::Aramid;
    params.cell_mm = 5.0;
    params.foil_mm = 0.05;
    let small = generate(&params, 450.0, 450.0, 1).expect("generate").block;
    for axis in [compress::Axis::W, compress::Axis::L] {
        let opt = compress::CompressionOptions {
            axis,
            cells_across: 30,
            cells_along: 35,
            sides: compress::Sides::Free,
            ..Default::default()
        };
        let gap = |b: &scenes::block::Block, m: Material| {
            let e = compress::linear_moduli_of(b, &opt).expect("modulus");
            let (gw, gl) =
                beam::gibson_ashby_moduli(b.foil_mm / b.cell_mm, 1.0, 30f64.to_radians());
            let ga = m.youngs_modulus_mpa * if axis == compress::Axis::W { gw } else { gl };
            e.interior_mpa / ga - 1.0
        };
        let (g_al, g_ar) = (
            gap(&block, Material::aluminium()),
            gap(&small, Material::aramid()),
        );
        assert!(
            (g_al - g_ar).abs() < 0.005 && g_ar.abs() < 0.04,
            "{axis:?}: aluminium 10/0.1 {g_al:+.4}, aramid 5/0.05 {g_ar:+.4}"
        );
    }
}

/// A straight single wall of span `l` on the x axis whose two nodes are held as good as
/// rigidly: at each, three stubby double walls of 0.01 mm to nodes that a wall beyond holds
/// (the edge of a one-ring model, clamped). Wall 0 is the wall.
fn wall_on_stiff_spiders(l: f64) -> scenes::Block {
    let mut nodes = vec![Vec2::new(0.0, 0.0), Vec2::new(l, 0.0)];
    let mut walls = Vec::new();
    let wall = |a: usize, b: usize, nodes: &[Vec2], double: bool| scenes::Wall {
        a,
        b,
        double,
        points: vec![nodes[a], nodes[b]],
        thickness_mm: if double { 0.2 } else { 0.1 },
    };
    walls.push(wall(0, 1, &nodes, false));
    for (node, out) in [(0usize, std::f64::consts::PI), (1, 0.0)] {
        for k in [-1.0, 0.0, 1.0] {
            let dir = Vec2::from_angle(out + k * std::f64::consts::FRAC_PI_3);
            let leg = nodes.len();
            nodes.push(nodes[node] + dir * 0.01);
            let far = nodes.len();
            nodes.push(nodes[node] + dir * 3.0);
            walls.push(wall(node, leg, &nodes, true));
            walls.push(wall(leg, far, &nodes, true));
        }
    }
    scenes::Block {
        format: scenes::block::BLOCK_FORMAT.into(),
        version: scenes::block::BLOCK_FORMAT_VERSION,
        material: scenes::Material::Aluminium,
        cell_mm: l,
        foil_mm: 0.1,
        height_mm: 40.0,
        ribbon_deg: 0.0,
        nodes,
        walls,
        outline: vec![
            Vec2::new(-5.0, -5.0),
            Vec2::new(l + 5.0, -5.0),
            Vec2::new(l + 5.0, 5.0),
            Vec2::new(-5.0, 5.0),
        ],
        clean_edges: Vec::new(),
        unknown: Vec::new(),
        source: None,
    }
}

#[test]
fn the_intact_wall_between_rigid_nodes_gives_as_a_clamped_clamped_beam_under_a_point_load() {
    // The paper's reason to cut close to a node ("a wall cut far from its junction deforms
    // strongly") is the intact wall's compliance across it, a³b³/(3EIL³) between rigid
    // nodes: 0.5 mm from a node of a 6 mm wall it is 1/35 of mid-span. The fast model's intact wall
    // (the severed pieces tied back together in its condensed surroundings) must give it.
    use physics::fast::{intact_compliance_mm_per_n, FastOptions, Surroundings};
    let l = 6.0;
    let block = wall_on_stiff_spiders(l);
    let index = BlockIndex::new(&block);
    let material = Material::aluminium();
    let opt = FastOptions {
        rings: 1,
        boundary: Support::Clamped,
        hold_down: None,
        element_mm: f64::INFINITY,
    };
    let sur = Surroundings::new(&index, &material, 0, &Default::default(), &[], &opt)
        .expect("surroundings");
    let ei = Section::of(&material, 0.1, 40.0, false).ei_n_mm2;
    // (The spiders give a little, rotating: 0.36 % at 0.5 mm with 0.02 mm legs, 1.6 % with 0.1 mm:
    // their error falls with the legs. Closer to the node than 0.5 mm it is no longer small.)
    for s in [0.5, 1.0, 2.0, 3.0, 4.5, 5.5] {
        let got = intact_compliance_mm_per_n(&sur, &block, &material, s).expect("compliance");
        let want = beam::clamped_clamped_deflection_at_load(1.0, s, l, ei);
        assert!(
            (got / want - 1.0).abs() < 5e-3,
            "{s} mm from the node: {got:.6e} mm/N, the closed form {want:.6e}"
        );
    }
    // Off the wall, or at a node, is refused, not answered.
    for s in [0.0, l, -1.0, f64::NAN] {
        assert!(
            intact_compliance_mm_per_n(&sur, &block, &material, s).is_err(),
            "{s}"
        );
    }
}

#[test]
fn node_distance_says_why_the_scorer_places_a_cut_where_it_does_and_refuses_bad_ranges() {
    use crate::util::{honeycut, scratch};
    let dir = scratch("node-distance");
    let plot = dir.join("plots/nd.svg");
    let csv = dir.join("nd.csv");
    let (code, out, err) = honeycut(&[
        "--json",
        "node-distance",
        "--step-mm",
        "0.5",
        "--plot",
        plot.to_str().expect("path"),
        "--csv",
        csv.to_str().expect("path"),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    let rows = v["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 10, "0.5 … 5 mm by 0.5 mm");
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k}: {r}"));
    for r in rows {
        let terms = f(r, "bond_term") + f(r, "set_term") + f(r, "collateral_term");
        assert!(
            (f(r, "damage") - terms).abs() < 1e-12,
            "damage is its terms: {r}"
        );
        // The friction under a piece only takes from the push before it reaches the bond.
        for side in ["near", "far"] {
            let (push, bond) = (
                f(r, &format!("{side}_push_n")),
                f(r, &format!("{side}_bond_force_n")),
            );
            assert!(bond > 0.0 && bond <= push + 1e-9, "{side}: {r}");
        }
        // The lattice's nodes give: the intact wall is softer than between rigid nodes.
        assert!(
            f(r, "intact_compliance_um_per_n") > f(r, "clamped_compliance_um_per_n"),
            "{r}"
        );
    }
    let (first, mid) = (&rows[0], &rows[9]);
    assert!(
        (f(mid, "distance_mm") - 5.0).abs() < 1e-9
            && (v["wall_length_mm"].as_f64().expect("length") - 10.0).abs() < 1e-3
    );
    // At mid-wall the lattice is symmetric: both pieces take the same push.
    assert!(
        (f(mid, "near_push_n") - f(mid, "far_push_n")).abs() < 1e-3,
        "{mid}"
    );
    // Near a node the blade pushes the long far piece harder than the short near one, but
    // through the bonds the two forces are nearly equal: the difference is the hold-down's
    // friction under the longer piece, and the bond force is the same all along the wall.
    let push_gap = f(first, "far_push_n") - f(first, "near_push_n");
    let bond_gap = f(first, "far_bond_force_n") - f(first, "near_bond_force_n");
    assert!(push_gap > 0.1 && bond_gap.abs() < 0.1 * push_gap, "{first}");
    for r in rows {
        for side in ["near_bond_force_n", "far_bond_force_n"] {
            assert!(
                (f(r, side) / f(mid, side) - 1.0).abs() < 0.02,
                "{side}: {r}"
            );
        }
    }
    // What the damage sees near a node is the far bond's moment: its node swings the long
    // far piece against the same friction. At mid-wall both bonds bend alike, less.
    assert!(
        f(first, "damage") > 1.05 * f(mid, "damage"),
        "{first}\n{mid}"
    );
    assert_eq!(first["worst_bond"], "far", "{first}");
    assert!(
        f(first, "far_bond_moment_n_mm") > 2.0 * f(mid, "far_bond_moment_n_mm"),
        "{first}\n{mid}"
    );
    // Without a hold-down nothing holds a piece but its bond: push and bond force agree,
    // no moment builds up, and the place along the wall makes no difference.
    let (code, out, err) = honeycut(&[
        "--json",
        "node-distance",
        "--step-mm",
        "1.5",
        "--hold-down-kpa",
        "0",
    ]);
    assert_eq!(code, 0, "{err}");
    let free: serde_json::Value = serde_json::from_str(&out).expect("json");
    let free_rows = free["rows"].as_array().expect("rows");
    for r in free_rows {
        for side in ["near", "far"] {
            let (push, bond) = (
                f(r, &format!("{side}_push_n")),
                f(r, &format!("{side}_bond_force_n")),
            );
            assert!((push - bond).abs() < 1e-6 * push, "{side}: {r}");
        }
        assert!(
            (f(r, "damage") / f(&free_rows[0], "damage") - 1.0).abs() < 0.01,
            "{r}"
        );
    }
    // The paper's reason to cut near the node is the intact wall: it gives more and more
    // toward mid-wall, in the lattice and between rigid nodes.
    for w in rows.windows(2) {
        for k in ["intact_compliance_um_per_n", "clamped_compliance_um_per_n"] {
            assert!(f(&w[1], k) > f(&w[0], k), "{k}: {} then {}", w[0], w[1]);
        }
    }
    for p in [plot.clone(), dir.join("plots/nd-compliance.svg")] {
        let svg = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(svg.starts_with("<svg"), "{}", p.display());
    }
    let lines = std::fs::read_to_string(&csv).expect("csv").lines().count();
    assert_eq!(lines, 11, "a header and a row per distance");
    // A range off the wall, or from the node itself, is refused and says why.
    let (code, _, err) = honeycut(&["node-distance", "--to-mm", "9.8"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("--to-mm 9.8") && err.contains("10.0 mm long"),
        "{err}"
    );
    let (code, _, err) = honeycut(&["node-distance", "--from-mm", "0"]);
    assert_eq!(code, 1);
    assert!(err.contains("--from-mm 0"), "{err}");
}

#[test]
fn rapier_on_the_hold_down_settles_every_plunge_of_a_plan_and_agrees_with_the_fast_model() {
    // Rapier in the scorer's conditions against the scorer's fast model: the hold-down,
    // the blade, twelve rings (rapier's three, and beyond them the far field condensed onto
    // its edge), each plunge of the plan in cutting order on the block the plunges before
    // it left. Measured: 48 plunges of this plan, all settled, deflection within 2.7 % and
    // node force within 3.2 % of the fast model's; 9 cuts at the block's corner and
    // elsewhere, square and turned, within 8.5 % (the oblique cut at the corner) and 4.0 %.
    let block = generate(&Preset::Typical.params(), 260.0, 200.0, 3)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("panel_rounded").expect("shape");
    let small = pattern.transformed(|p| p * 0.3);
    let geometric = planner::scorer::GeometricScorer {
        optimal_node_distance_mm: 0.75,
    };
    let plan =
        planner::plan(&block, &small, &planner::Settings::default(), &geometric).expect("plan");
    let plunges: Vec<scorer::PlungeAt> = workflows::physics_scorer::plunges_of(&plan);
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    // The fast model alone (it hands nothing to rapier).
    let mut linear_only = scorer::PhysicsScorer::new(&block, Knife::default());
    linear_only.escalate = false;
    let run = |s: &scorer::PhysicsScorer, model| {
        s.simulate_in_order(&plunges, model, false, &|_, _| {}, &|| false)
            .expect("not cancelled")
    };
    let rapier = run(&sc, scorer::PlungeModel::Held);
    let linear = run(&linear_only, scorer::PlungeModel::Fast);
    let force = |c: &scorer::CutScore| {
        c.result
            .node_loads
            .iter()
            .map(|n| n.force_n)
            .fold(0.0, f64::max)
    };
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-9);
    let mut compared = Vec::new();
    for (r, l) in rapier.iter().zip(&linear) {
        assert!(
            r.unmodelled.is_empty(),
            "plunge {}: {:?}",
            r.plunge,
            r.unmodelled
        );
        for (x, y) in r.walls.iter().zip(&l.walls) {
            assert_eq!(x.wall, y.wall);
            assert!(
                x.result.converged && x.damage.is_finite(),
                "plunge {} wall {} did not settle on rapier: {:?}",
                r.plunge,
                x.wall,
                x.result
            );
            assert_eq!(x.model, scorer::Model::Rapier);
            compared.push((
                x.wall,
                rel(x.result.peak_deflection_mm, y.result.peak_deflection_mm),
                rel(force(x), force(y)),
            ));
        }
    }
    // The block's corner and edges, square and turned, on the intact block.
    let mut cuts = spread_cuts(&block, 6, 0.0);
    cuts.extend(spread_cuts(&block, 3, 0.2));
    let edge = scorer::compare_held(&sc, &cuts);
    eprintln!(
        "plan: {} walls; worst deflection {:.3}, node force {:.3}; edges and corners: {edge:?}",
        compared.len(),
        compared.iter().map(|c| c.1).fold(0.0, f64::max),
        compared.iter().map(|c| c.2).fold(0.0, f64::max),
    );
    for c in &edge.per_cut {
        assert!(c.converged[1], "rapier did not settle at the edge: {c:?}");
        compared.push((
            c.wall,
            rel(c.deflection_mm[1], c.deflection_mm[0]),
            rel(c.node_force_n[1], c.node_force_n[0]),
        ));
    }
    assert!(compared.len() >= 50, "{} cuts", compared.len());
    let mut worst = compared.clone();
    worst.sort_by(|a, b| (b.1.max(b.2)).total_cmp(&a.1.max(a.2)));
    eprintln!(
        "worst five (wall, deflection, node force): {:?}",
        &worst[..5]
    );
    for (wall, d, f) in &compared {
        assert!(
            *d <= 0.1 && *f <= 0.1,
            "wall {wall}: deflection {:.1} %, node force {:.1} % apart",
            100.0 * d,
            100.0 * f
        );
    }
}

#[test]
fn a_cut_the_fast_model_cannot_follow_goes_to_rapier_on_the_hold_down() {
    // A hold-down that slides after 15 µm (not 0.3 mm) lets the walls slide under the
    // blade's push: the linear foundation cannot, so the scorer hands the cut to rapier,
    // whose foundation slides. Measured: slip 10.0 on the fast model; on rapier it slid
    // (6.0), settled in 17 steps and left the wall 0.119 mm from where it was.
    let block = sample_block(Preset::Regular, 1);
    let w = inner_single_wall(&block);
    let (p, t) = physics::network::point_at(&block.walls[w].points, 0.75);
    let knife = t.perp().angle();
    let none = Default::default();
    let scorer_at = |presliding_mm: f64| {
        scorer::PhysicsScorer::with_fast(
            &block,
            Knife::default(),
            fast::FastOptions::with_hold_down(fast::HoldDown {
                presliding_mm,
                ..Default::default()
            }),
        )
    };
    let firm = scorer_at(0.3);
    let r = firm
        .simulate_escalating(w, p, knife, &none)
        .expect("simulate");
    assert_eq!(
        (r.model, r.escalated.as_deref()),
        (scorer::Model::Fast, None)
    );
    let light = scorer_at(0.015);
    let linear = light.simulate_fast(w, p, knife, &none).expect("fast");
    assert!(linear.result.slip_utilisation > 1.0, "{:?}", linear.result);
    assert_eq!(
        scorer::beyond_linear(&linear.result),
        Some("the hold-down slides")
    );
    let r = light
        .simulate_escalating(w, p, knife, &none)
        .expect("simulate");
    assert_eq!(r.model, scorer::Model::Rapier, "{r:?}");
    assert_eq!(r.escalated.as_deref(), Some("the hold-down slides"));
    assert!(r.result.converged && r.damage.is_finite(), "{r:?}");
    assert!(r.result.slip_utilisation > 1.0, "{:?}", r.result);
    // The ends still clear the blade's faces, and what slid stays.
    assert!(r.result.peak_deflection_mm >= 0.15 - 1e-3, "{:?}", r.result);
    assert!(r.result.residual_deflection_mm > 0.05, "{:?}", r.result);
    let mut off = scorer_at(0.015);
    off.escalate = false;
    let r = off
        .simulate_escalating(w, p, knife, &none)
        .expect("simulate");
    assert_eq!(r.model, scorer::Model::Fast);
}

#[test]
fn the_planner_ranks_candidate_places_on_rapier_on_the_hold_down() {
    // `plan --scorer physics --model held`: every candidate place of the final placement's
    // cuts simulated on rapier on the hold-down. The plan is made, every place it chose
    // settles on rapier, and the scorer is named in the plan. Measured (dev build; the
    // planner ranks a cut's places one after another): 8 cuts in 3.7 s, against 462 s at
    // three rings before one ring and the far fields condensed once.
    let block = generate(&Preset::Typical.params(), 160.0, 130.0, 3)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("panel_rounded").expect("shape");
    let small = pattern.transformed(|p| p * 0.06);
    let mut sc = scorer::PhysicsScorer::new(&block, Knife::default());
    sc.ranking = scorer::PlungeModel::Held;
    let t0 = std::time::Instant::now();
    let plan = planner::plan(
        &block,
        &small,
        &planner::Settings::default(),
        &workflows::physics_scorer::PhysicsCutScorer(&sc),
    )
    .expect("plan");
    eprintln!(
        "{} cuts ranked on rapier in {:.1} s",
        plan.cuts.len(),
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(plan.scorer, "physics (rapier on the hold-down)");
    assert!(plan.cuts.len() >= 3, "{} cuts", plan.cuts.len());
    let none = Default::default();
    for c in plan.cuts.iter().take(4) {
        let s = sc
            .simulate_held(
                c.wall,
                Vec2::new(c.x_mm, c.y_mm),
                c.knife_deg.to_radians(),
                &none,
            )
            .expect("simulate");
        assert!(s.result.converged && s.damage.is_finite(), "{s:?}");
    }
}

#[test]
fn one_ring_of_rapier_with_the_far_field_agrees_with_the_fast_model_along_and_across_bond_lines() {
    // The far field is stiff along a straight run of walls and soft across it (5.6e4
    // against 32 N/mm at a node of this block). With one isotropic implicit mass per
    // edge node the soft direction crept and the plunge stopped early: over 18 cuts of
    // this block one node force came out 12 % from the fast model's (two segments a
    // wall, four iterations), and at two rings the walls slid 26 mm. With the stiff
    // axis's share on its own link and the held model's defaults, measured over these
    // 38: deflection within 1.9 %, node force within 1.8 %; the same with one isotropic
    // mass again (the link left nearly massless), deflection within 4.7 %.
    let block = generate(&Preset::Typical.params(), 400.0, 300.0, 7)
        .expect("generate")
        .block;
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let step = block.walls.len() / 20;
    let cuts: Vec<(usize, Vec2, f64)> = (0..block.walls.len())
        .step_by(step)
        .filter(|&w| block.walls[w].length_mm() > 4.0)
        .flat_map(|w| {
            let points = &block.walls[w].points;
            [0.75, 2.0].map(|d| {
                let (p, t) = physics::network::point_at(points, d);
                (w, p, t.perp().angle())
            })
        })
        .collect();
    assert!(cuts.len() >= 36, "{} cuts", cuts.len());
    let a = scorer::compare_held(&sc, &cuts);
    println!("{}: {} of {} compared, deflection within {:.1} %, node force within {:.1} %, {:.3} s a cut", a.models, a.compared, a.cuts, 100.0 * a.deflection_worst, 100.0 * a.node_load_worst, a.reference_seconds_per_cut);
    assert!(a.models.contains("1 rings"), "{}", a.models);
    assert_eq!(a.compared, a.cuts, "every cut settles on both");
    assert!(a.deflection_worst <= 0.03, "{a:?}");
    assert!(a.node_load_worst <= 0.05, "{a:?}");
}

#[test]
fn rapier_on_the_hold_down_agrees_with_the_fast_model_on_every_preset_edges_included() {
    // Walls spread over whole 120 × 100 mm blocks of each preset (their edges and
    // corners among them), 0.75 mm from a node square and 1.5 mm turned 0.35 rad, in the
    // scorer's conditions (one ring of rapier, three where a plunge slides or yields).
    // Measured (release): Regular 50 cuts, deflection within 4.4 %, node force within
    // 9.9 %; Typical 46, 4.9 % and 7.0 %; Harsh 56, 4.2 % and 6.8 %; all settled, all
    // within 10 % on both.
    for preset in Preset::ALL {
        let block = sample_block(preset, 1);
        let sc = scorer::PhysicsScorer::new(&block, Knife::default());
        let step = (block.walls.len() / 25).max(1);
        let cuts: Vec<(usize, Vec2, f64)> = (0..block.walls.len())
            .step_by(step)
            .filter(|&w| block.walls[w].length_mm() > 3.0)
            .flat_map(|w| {
                let points = &block.walls[w].points;
                [(0.75, 0.0), (1.5, 0.35)].map(|(d, turn)| {
                    let (p, t) = physics::network::point_at(points, d);
                    (w, p, t.perp().angle() + turn)
                })
            })
            .collect();
        let a = scorer::compare_held(&sc, &cuts);
        println!(
            "{preset:?}: {} cuts, {} compared, deflection within {:.1} % (median {:.1} %), node force within {:.1} % (median {:.1} %), {:.0} % within 10 % on both",
            a.cuts,
            a.compared,
            100.0 * a.deflection_worst,
            100.0 * a.deflection_median,
            100.0 * a.node_load_worst,
            100.0 * a.node_load_median,
            100.0 * a.within_10_percent
        );
        assert!(a.cuts >= 40, "{preset:?}: {} cuts", a.cuts);
        assert_eq!(a.compared, a.cuts, "{preset:?}: every cut settles on both");
        assert!(a.within_10_percent >= 0.97, "{preset:?}: {a:?}");
        assert!(
            a.deflection_worst <= 0.15 && a.node_load_worst <= 0.15,
            "{preset:?}: {a:?}"
        );
    }
}

/// The blade's faces on the foil (`plunge::BladeFaces`): the cutting edge's force against
/// its closed form, the response to the blade's angle with and without friction, and the
/// friction's limit (a face that holds the cut end: it slides no more along the blade).
#[test]
fn the_blade_faces_load_a_turned_cut_more_than_a_square_one_and_friction_holds_the_ends() {
    use crate::util::honeycut;
    use physics::plunge::cutting_force_n;
    let block = generate(&Preset::Regular.params(), 200.0, 200.0, 1)
        .expect("generate")
        .block;
    let wall = single_wall_near(&block, scenes::geom::centroid(&block.outline));
    let w = &block.walls[wall];
    let mut sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let plunge_at = |sc: &scorer::PhysicsScorer, d: f64, turn_deg: f64| {
        let (p, t) = physics::network::point_at(&w.points, d);
        let knife = t.perp().angle() + turn_deg.to_radians();
        let (s, _, fp) = sc
            .simulate_fast_with(wall, p, knife, &Default::default(), &sc.fast)
            .expect("plunge");
        assert!(s.result.converged, "{d} mm, {turn_deg}°: {:?}", s.result);
        // How far each cut end slid along the blade.
        let along = Vec2::from_angle(knife);
        let slide = fp
            .pieces
            .iter()
            .map(|p| p.last().map_or(0.0, |(_, u)| u.dot(along).abs()))
            .fold(0.0, f64::max);
        (s, slide)
    };
    let mat = material::Material::aluminium();
    for mu in [0.0, 0.5] {
        sc.faces = BladeFaces {
            friction: mu,
            ..Default::default()
        };
        for d in [0.75, 2.5, 5.0] {
            let (square, _) = plunge_at(&sc, d, 0.0);
            for turn in [10.0, 20.0, 30.0] {
                let (turned, _) = plunge_at(&sc, d, turn);
                assert!(
                    turned.damage > 1.5 * square.damage,
                    "μ {mu}, {d} mm: {turn}° {} against square {}",
                    turned.damage,
                    square.damage
                );
                let cutting = cutting_force_n(&mat, block.foil_mm, turn.to_radians().cos());
                // The cutting edge parts t / cos θ of foil per mm of plunge.
                assert!(
                    (cutting - 20.0 * 0.1 / turn.to_radians().cos()).abs() < 1e-12,
                    "{cutting}"
                );
                if mu == 0.0 {
                    assert!((turned.result.knife_force_n - cutting).abs() < 1e-9);
                    assert_eq!(turned.result.face_friction_n, 0.0);
                } else {
                    // The faces' friction adds to the plunge, and it is ≤ μ · the faces'
                    // push on the two ends (each ≤ the push the bonds and foundation take).
                    let push: f64 = turned.result.node_loads.iter().map(|n| n.force_n).sum();
                    let extra = turned.result.knife_force_n - cutting;
                    assert!(extra > 0.0, "{:?}", turned.result);
                    assert!(
                        extra.hypot(turned.result.face_friction_n) <= mu * 1.5 * push,
                        "{extra} and {} against μ·{push}",
                        turned.result.face_friction_n
                    );
                }
            }
            if mu > 0.0 {
                // A square blade pushes the ends straight out: its faces' plan-view
                // friction is under half of a 20° turned one's.
                let (turned, _) = plunge_at(&sc, d, 20.0);
                assert!(
                    square.result.face_friction_n < 0.5 * turned.result.face_friction_n,
                    "{d} mm: square {} against 20° {}",
                    square.result.face_friction_n,
                    turned.result.face_friction_n
                );
            }
        }
    }
    // Friction holds a turned blade's cut ends: with μ = 50 (the law's limit, a face
    // that sticks) they slide under a tenth of what they slide frictionless, and the
    // mid-wall cut's damage falls (the end can no longer swing along the blade).
    let mut slides = Vec::new();
    let mut damage = Vec::new();
    for mu in [0.0, 0.5, 50.0] {
        sc.faces.friction = mu;
        let (s, slide) = plunge_at(&sc, 5.0, 20.0);
        slides.push(slide);
        damage.push(s.damage);
    }
    assert!(slides[1] < slides[0], "{slides:?}");
    assert!(slides[2] < 0.1 * slides[0], "{slides:?}");
    assert!(damage[1] < damage[0] && damage[2] < damage[1], "{damage:?}");
    eprintln!("mid-wall, 20°: slide {slides:?} mm, damage {damage:?}");
    // The commands take the faces, and refuse a friction or bevel out of range.
    let (code, out, err) = honeycut(&[
        "--json",
        "node-distance",
        "--step-mm",
        "2.25",
        "--turn-deg",
        "20",
        "--blade-friction",
        "0.5",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    for r in v["rows"].as_array().expect("rows") {
        let (knife, friction) = (
            r["knife_force_n"].as_f64().expect("knife_force_n"),
            r["face_friction_n"].as_f64().expect("face_friction_n"),
        );
        assert!(
            knife > 2.0 / 20f64.to_radians().cos() && friction > 0.0,
            "{r}"
        );
    }
    for (flag, value) in [("--blade-friction", "-1"), ("--blade-bevel-deg", "0")] {
        let (code, _, err) = honeycut(&["node-distance", &format!("{flag}={value}")]);
        assert_eq!(code, 1, "{flag} {value}");
        assert!(err.contains(value) && err.contains("must be"), "{err}");
    }
}

/// What a plunge leaves for the next one: a permanent set (walls bent past yield) and
/// opened bonds. On the plans the planner makes neither happens, on rapier on the
/// hold-down or on the fast model, so there is nothing to carry from plunge to plunge
/// there; random plunges (any place along any wall, turned up to 45°) show the models do
/// produce both where a cut is bad.
#[test]
fn planned_cuts_leave_no_permanent_set_and_open_no_bond_for_the_next_plunge() {
    let mut random = (0usize, 0usize, 0usize, 0usize);
    let mut planned = (0usize, 0.0f64);
    for (preset, seed, scale) in [
        (Preset::Typical, 3u64, 0.3),
        (Preset::Harsh, 4, 0.4),
        (Preset::Regular, 5, 0.4),
    ] {
        let block = generate(&preset.params(), 260.0, 200.0, seed)
            .expect("generate")
            .block;
        let small = scenes::shapes::builtin("panel_rounded")
            .expect("shape")
            .transformed(|p| p * scale);
        let geometric = planner::scorer::GeometricScorer {
            optimal_node_distance_mm: 0.75,
        };
        let plan =
            planner::plan(&block, &small, &planner::Settings::default(), &geometric).expect("plan");
        let plunges: Vec<scorer::PlungeAt> = workflows::physics_scorer::plunges_of(&plan);
        let sc = scorer::PhysicsScorer::new(&block, Knife::default());
        for model in [scorer::PlungeModel::Held, scorer::PlungeModel::Fast] {
            let run = sc
                .simulate_in_order(&plunges, model, false, &|_, _| {}, &|| false)
                .expect("not cancelled");
            for p in &run {
                for w in &p.walls {
                    let r = &w.result;
                    assert!(
                        r.converged,
                        "{preset:?} plunge {} ({model:?}): {r:?}",
                        p.plunge
                    );
                    assert!(
                        r.set_walls.is_empty()
                            && r.yielded_hinges == 0
                            && r.max_moment_ratio <= 1.0,
                        "{preset:?} plunge {} ({model:?}) left a set: {r:?}",
                        p.plunge
                    );
                    assert!(
                        r.max_bond_utilisation() < 1.0,
                        "{preset:?} plunge {} ({model:?}) opened a bond: {r:?}",
                        p.plunge
                    );
                    planned.0 += 1;
                    planned.1 = planned.1.max(r.max_bond_utilisation());
                }
            }
        }
        // Bad plunges, on the fast model: the ones past yield, opening a bond, touching
        // a neighbour.
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        let mut uniform = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            let w = ((uniform() * block.walls.len() as f64) as usize).min(block.walls.len() - 1);
            let wall = &block.walls[w];
            let len = wall.length_mm();
            let (s, turn) = (0.3 + uniform() * (len - 0.6), uniform() * 90.0 - 45.0);
            if len < 2.0 {
                continue;
            }
            let (p, t) = physics::network::point_at(&wall.points, s);
            let knife = t.perp().angle() + turn.to_radians();
            let Ok(f) = sc.simulate_fast(w, p, knife, &Default::default()) else {
                continue;
            };
            random.0 += 1;
            random.1 += usize::from(f.result.max_moment_ratio > 1.0);
            random.2 += usize::from(f.result.max_bond_utilisation() > 1.0);
            random.3 += usize::from(!f.result.collateral.is_empty());
        }
    }
    eprintln!(
        "planned: {} wall plunges (each wall on both models), none set, worst bond utilisation {:.3}; random: {} plunges, {} past the plastic moment, {} opening a bond, {} touching a neighbour",
        planned.0, planned.1, random.0, random.1, random.2, random.3
    );
    assert!(planned.0 >= 300, "{planned:?}");
    assert!(
        random.1 + random.2 > 0,
        "the models never yield or open: {random:?}"
    );
}

/// Where the blade overlaps a neighbouring wall at rest, rapier on the hold-down does not
/// follow the fast model (its contact pushes the neighbour along the least overlap, not
/// along the blade's face): measured on four such cuts of a typical block. The scorer's
/// escalation keeps the fast model's answer for them, even past the plastic moment.
#[test]
fn rapier_is_not_handed_a_blade_that_presses_a_neighbour() {
    let block = generate(&Preset::Typical.params(), 260.0, 200.0, 3)
        .expect("generate")
        .block;
    let sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let mut far_off = 0;
    let mut beyond = 0;
    for (w, s, turn_deg) in [
        (460usize, 0.34, 42.3f64),
        (37, 0.50, 44.2),
        (288, 9.67, 37.3),
        (556, 9.66, 44.9),
    ] {
        let wall = &block.walls[w];
        let (p, t) = physics::network::point_at(&wall.points, s);
        let knife = t.perp().angle() + turn_deg.to_radians();
        let fast = sc
            .simulate_fast(w, p, knife, &Default::default())
            .expect("fast");
        assert!(
            !fast.result.collateral.is_empty() && fast.result.converged,
            "wall {w}: the blade should press a neighbour: {:?}",
            fast.result
        );
        let held = sc
            .simulate_held(w, p, knife, &Default::default())
            .expect("held");
        let ratio = held.result.peak_deflection_mm / fast.result.peak_deflection_mm;
        eprintln!(
            "wall {w}: fast {:.3} mm, rapier {:.3} mm (settled {}), fast moment ratio {:.2}",
            fast.result.peak_deflection_mm,
            held.result.peak_deflection_mm,
            held.result.converged,
            fast.result.max_moment_ratio
        );
        far_off += usize::from(!held.result.converged || !(0.5..2.0).contains(&ratio));
        let escalating = sc
            .simulate_escalating(w, p, knife, &Default::default())
            .expect("escalating");
        beyond += usize::from(scorer::beyond_linear(&fast.result).is_some());
        assert_eq!(escalating.model, scorer::Model::Fast, "wall {w}");
        // (Debug: a linear model past yield gives NaN for the set, and NaN ≠ NaN.)
        assert_eq!(format!("{escalating:?}"), format!("{fast:?}"), "wall {w}");
    }
    assert_eq!(
        far_off, 4,
        "rapier followed some of them: mend it and escalate again"
    );
    assert!(beyond >= 2, "{beyond} of the four go past the linear model");
}

/// A plunge that leaves walls bent past yield leaves them so for the next plunges: the
/// ordered simulation carries each set wall into the later plunges' models in the shape
/// the plunge left it, at rest there. A 1 mm blade on a stiff hold-down (400 kPa, μ 0.5,
/// sliding after 0.05 mm) bends two neighbours of a typical block's wall past yield; the
/// next plunge, on a wall that meets one of them, sees them bent.
#[test]
fn a_permanent_set_is_carried_into_the_next_plunges_model() {
    let block = generate(&Preset::Typical.params(), 260.0, 200.0, 3)
        .expect("generate")
        .block;
    let mut sc = scorer::PhysicsScorer::new(&block, Knife::default());
    sc.knife.thickness_mm = 1.0;
    sc.fast.hold_down = Some(physics::fast::HoldDown {
        pressure_kpa: 400.0,
        friction: 0.5,
        presliding_mm: 0.05,
    });
    let square_at_mid = |w: usize| {
        let wall = &block.walls[w];
        let (p, t) = physics::network::point_at(&wall.points, 0.5 * wall.length_mm());
        scorer::PlungeAt {
            at: p,
            knife_rad: t.perp().angle(),
        }
    };
    let a = square_at_mid(100);
    let first = sc
        .simulate_held(100, a.at, a.knife_rad, &Default::default())
        .expect("plunge A");
    assert!(first.result.converged, "{:?}", first.result);
    let set: std::collections::BTreeSet<usize> =
        first.result.set_walls.iter().map(|s| s.0).collect();
    assert!(
        !set.is_empty(),
        "plunge A should bend a neighbour past yield: {:?}",
        first.result
    );
    let shapes_set: std::collections::BTreeSet<usize> =
        first.result.set_shapes.iter().map(|s| s.wall).collect();
    assert_eq!(set, shapes_set, "a shape for each set wall");

    // The carried block: the set walls take their new shape and the nodes the plunge left
    // displaced stay so; walls that are neither set nor meet such a node do not move.
    let carried = scorer::carry_set(&block, &first.result.set_shapes, &first.result.set_nodes);
    let index = BlockIndex::new(&block);
    let moved_nodes: std::collections::BTreeSet<usize> =
        first.result.set_nodes.iter().map(|n| n.0).collect();
    let slid = first
        .result
        .set_nodes
        .iter()
        .map(|n| n.1.norm())
        .fold(0.0f64, f64::max);
    eprintln!(
        "{} nodes left displaced, up to {slid:.4} mm",
        moved_nodes.len()
    );
    assert!(
        !moved_nodes.is_empty() && slid < 2.0,
        "{:?}",
        first.result.set_nodes
    );
    for (n, d) in &first.result.set_nodes {
        assert!((carried.nodes[*n] - block.nodes[*n] - *d).norm() < 1e-12);
    }
    for (w, (before, after)) in block.walls.iter().zip(&carried.walls).enumerate() {
        let at_moved = moved_nodes.contains(&before.a) || moved_nodes.contains(&before.b);
        if !set.contains(&w) {
            if !at_moved {
                assert_eq!(before, after, "wall {w} is not set and must not move");
            }
            assert_eq!(after.points[0], carried.nodes[after.a]);
            assert_eq!(*after.points.last().unwrap(), carried.nodes[after.b]);
            continue;
        }
        assert_eq!(after.points[0], carried.nodes[after.a]);
        assert_eq!(*after.points.last().unwrap(), carried.nodes[after.b]);
        // Its set: how far its points stand off the drawn wall carried along by its ends
        // (the shape a wall that only followed its nodes would have).
        let followed: Vec<Vec2> = {
            let len = before.length_mm();
            let (da, db) = (
                carried.nodes[before.a] - block.nodes[before.a],
                carried.nodes[before.b] - block.nodes[before.b],
            );
            let mut s = 0.0;
            let mut last = before.points[0];
            before
                .points
                .iter()
                .map(|p| {
                    s += p.dist(last);
                    last = *p;
                    let t = s / len;
                    *p + da * (1.0 - t) + db * t
                })
                .collect()
        };
        let bend = after
            .points
            .iter()
            .map(|p| {
                let s = physics::region::arc_length_of(&followed, *p);
                physics::network::point_at(&followed, s).0.dist(*p)
            })
            .fold(0.0f64, f64::max);
        eprintln!("set wall {w}: {bend:.4} mm off the drawn wall carried by its ends");
        assert!(
            bend.abs() > 1e-3 && bend.abs() < 2.0,
            "wall {w} bent {bend} mm"
        );
    }

    // The next plunge: square at mid-wall on a wall that meets a set wall (not A's).
    let w_set = *set.iter().next().unwrap();
    let wb = [block.walls[w_set].a, block.walls[w_set].b]
        .iter()
        .flat_map(|&n| index.walls_at(n).iter().copied())
        .find(|&w| w != 100 && !set.contains(&w) && block.walls[w].length_mm() > 2.0)
        .expect("a wall meeting the set one");
    let b = square_at_mid(wb);
    let in_order = |independent: bool| {
        sc.simulate_in_order(
            &[a, b],
            scorer::PlungeModel::Held,
            independent,
            &|_, _| {},
            &|| false,
        )
        .expect("not cancelled")
    };
    let run = in_order(false);
    assert_eq!(run[0].carried_set, Vec::<usize>::new());
    let carried_into_b: std::collections::BTreeSet<usize> =
        run[1].carried_set.iter().copied().collect();
    assert_eq!(carried_into_b, set, "plunge B carries what A left set");
    let b_carried = run[1]
        .walls
        .iter()
        .find(|s| s.wall == wb)
        .expect("B scored");
    let severed_by_a: std::collections::BTreeSet<usize> =
        run[0].walls.iter().map(|s| s.wall).collect();
    let b_fresh = sc
        .simulate_held(wb, b.at, b.knife_rad, &severed_by_a)
        .expect("B on the block without the set");
    let on_carried = sc
        .on_block(&carried)
        .simulate_held(wb, b.at, b.knife_rad, &severed_by_a)
        .expect("B on the carried block");
    eprintln!(
        "plunge B on wall {wb}: peak {:.4} mm, nodes {:.3} / {:.3} N with the set; {:.4} mm, {:.3} / {:.3} N without",
        b_carried.result.peak_deflection_mm,
        b_carried.result.node_loads[0].force_n,
        b_carried.result.node_loads[1].force_n,
        b_fresh.result.peak_deflection_mm,
        b_fresh.result.node_loads[0].force_n,
        b_fresh.result.node_loads[1].force_n,
    );
    assert_eq!(
        b_carried.result, on_carried.result,
        "the ordered run is B on the carried block"
    );
    assert_ne!(
        b_carried.result, b_fresh.result,
        "the set changes nothing for B"
    );
    let independent = in_order(true);
    assert!(independent[1].carried_set.is_empty());

    // At rest in its new shape: B's region on the carried block, no blade, stays where
    // it is drawn (a set carried as moved rest angles on the drawn shape would spring).
    let carried_index = BlockIndex::new(&carried);
    let wall_b = &carried.walls[wb];
    let region = around_cut(
        &carried_index,
        &sc.material,
        wb,
        0.5 * wall_b.length_mm(),
        3.0,
        &RegionOptions::held(sc.fast.hold_down.clone()),
        &severed_by_a,
    )
    .expect("region");
    let mut net = Network::build(region.spec.clone()).expect("network");
    for _ in 0..50 {
        net.step();
    }
    for (k, spec) in region.spec.walls.iter().enumerate() {
        if set.contains(&spec.tag) {
            let d = net.wall_deflection_mm(k);
            assert!(d < 1e-4, "set wall {} moved {d} mm at rest", spec.tag);
        }
    }
    assert!(
        net.elastic_energy() < 1e-9,
        "energy at rest {}",
        net.elastic_energy()
    );
}

/// The blade's faces' friction on rapier on the hold-down (the fast model's law, applied
/// as an implicit force on each touched body): against the fast model with the same
/// friction, square and turned, near the node and at mid-wall, up to the largest friction
/// the commands take (2) and a face that sticks (50); and, as on the fast model, friction
/// that holds a turned blade's cut ends back lowers that cut's damage on rapier too. The
/// free patch takes the same friction and settles with it.
#[test]
fn rapier_on_the_hold_down_rubs_the_blade_faces_as_the_fast_model_does() {
    let block = generate(&Preset::Regular.params(), 200.0, 200.0, 1)
        .expect("generate")
        .block;
    let wall = single_wall_near(&block, scenes::geom::centroid(&block.outline));
    let w = &block.walls[wall];
    let mut sc = scorer::PhysicsScorer::new(&block, Knife::default());
    let none = Default::default();
    let force = |s: &scorer::CutScore| {
        s.result
            .node_loads
            .iter()
            .map(|n| n.force_n)
            .fold(0.0, f64::max)
    };
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-9);
    let mut mid_wall_20 = Vec::new();
    for mu in [0.0, 0.5, 2.0, 50.0] {
        sc.faces.friction = mu;
        // Worst relative difference: deflection, node force, damage, plan-view
        // friction (turned cuts), knife force.
        let mut worst = [0.0f64; 5];
        for d in [0.75, 2.5, 5.0] {
            for turn in [0.0, 10.0, 20.0, 30.0] {
                let (p, t) = physics::network::point_at(&w.points, d);
                let knife = t.perp().angle() + f64::to_radians(turn);
                let fast = sc.simulate_fast(wall, p, knife, &none).expect("fast");
                let rapier = sc.simulate_held(wall, p, knife, &none).expect("rapier");
                let (f, r) = (&fast.result, &rapier.result);
                assert!(f.converged && r.converged, "μ {mu}, {d} mm, {turn}°: {r:?}");
                let here = [
                    rel(r.peak_deflection_mm, f.peak_deflection_mm),
                    rel(force(&rapier), force(&fast)),
                    rel(rapier.damage, fast.damage),
                    if turn > 0.0 && mu > 0.0 {
                        rel(r.face_friction_n, f.face_friction_n)
                    } else {
                        0.0
                    },
                    rel(r.knife_force_n, f.knife_force_n),
                ];
                for (a, b) in worst.iter_mut().zip(here) {
                    *a = a.max(b);
                }
                if mu == 0.0 {
                    // Frictionless faces: nothing rubs.
                    assert_eq!(r.face_friction_n, 0.0);
                } else {
                    assert!(r.face_friction_n > 0.0, "μ {mu}, {d} mm, {turn}°: {r:?}");
                }
                if d == 5.0 && turn == 20.0 {
                    mid_wall_20.push((mu, rapier.damage, fast.damage));
                }
            }
        }
        eprintln!(
            "μ {mu}: rapier against fast, worst: deflection {:.1} %, node force {:.1} %, damage {:.1} %, plan-view friction {:.1} %, knife force {:.1} %",
            100.0 * worst[0],
            100.0 * worst[1],
            100.0 * worst[2],
            100.0 * worst[3],
            100.0 * worst[4]
        );
        // Measured: frictionless, deflection within 9.1 %, node force 3.9 %, damage
        // 31.7 % (the turned cuts 0.75 mm from the node: 0.215 fast, 0.284 rapier at
        // 20°); at μ 0.5: 3.3, 3.0, 10.8 %, the faces' plan-view friction 7.7 %, the
        // knife's force 2.2 %; μ 2: 1.3, 2.0, 8.6, 7.6, 1.7 %; μ 50: 0.6, 1.4, 9.3, 10.6,
        // 1.5 %.
        assert!(worst[0] <= 0.1 && worst[1] <= 0.1, "μ {mu}: {worst:?}");
        if mu > 0.0 {
            assert!(
                worst[2] <= 0.15 && worst[3] <= 0.15 && worst[4] <= 0.05,
                "μ {mu}: {worst:?}"
            );
        } else {
            assert!(worst[2] <= 0.35, "μ {mu}: damage {worst:?}");
        }
    }
    eprintln!("mid-wall, 20° (μ, rapier, fast damage): {mid_wall_20:?}");
    // The free patch (rapier without the hold-down, dynamic) takes the same friction and
    // settles with it up to the largest the commands take. Measured: all 9 settle in 30
    // steps, plan-view friction 0.03–0.13 N.
    for mu in [0.0, 0.5, 2.0] {
        sc.faces.friction = mu;
        for (d, turn) in [(0.75, 0.0), (2.5, 20.0), (5.0, 30.0)] {
            let (p, t) = physics::network::point_at(&w.points, d);
            let knife = t.perp().angle() + f64::to_radians(turn);
            let free = sc
                .simulate(wall, p, knife, &RegionOptions::local())
                .expect("the free patch");
            let r = &free.result;
            assert!(
                r.converged && free.damage.is_finite() && r.peak_deflection_mm < 0.5,
                "μ {mu}, {d} mm, {turn}°: {r:?}"
            );
            assert_eq!(r.face_friction_n > 0.0, mu > 0.0, "μ {mu}: {r:?}");
        }
    }
    // Friction holds the turned blade's cut ends on rapier as on the fast model: the
    // damage falls as μ grows, on both.
    for pair in mid_wall_20.windows(2) {
        assert!(
            pair[1].1 < pair[0].1 && pair[1].2 < pair[0].2,
            "{mid_wall_20:?}"
        );
    }
}
