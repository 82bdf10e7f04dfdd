//! The planner: its promises checked by code of the test's own (not the planner's checks),
//! G-code read back with an independent parser, golden programs, and bad input.

use crate::util::scratch;
use planner::plan::Plan;
use planner::scorer::GeometricScorer;
use planner::Settings;
use scenes::generate::{generate, Preset};
use scenes::geom::{point_in_polygon, point_segment_distance, segment_intersection, Vec2};
use scenes::pattern::Pattern;
use scenes::Block;

fn scorer(s: &Settings) -> GeometricScorer {
    GeometricScorer {
        optimal_node_distance_mm: s.cut.optimal_node_distance_mm(),
    }
}

/// A quick search, for the many-case property test.
fn quick() -> Settings {
    let mut s = Settings::default();
    s.search.rotations = 1;
    s.search.shifts = 3;
    s.search.refine_rounds = 1;
    s.search.refine_starts = 3;
    s.search.rotate = false;
    s.search.block_placements = 0;
    // Never cut short by the clock (the cases share the cores with other tests).
    s.search.time_budget_s = 1e3;
    s
}

fn inside(plan: &Plan, p: Vec2) -> bool {
    plan.contours_mm
        .iter()
        .filter(|c| point_in_polygon(p, &c.points))
        .count()
        % 2
        == 1
}

fn distance_to_contours(plan: &Plan, p: Vec2) -> f64 {
    plan.contours_mm
        .iter()
        .flat_map(|c| {
            let n = c.points.len();
            (0..n).map(move |i| point_segment_distance(p, c.points[i], c.points[(i + 1) % n]).0)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Arc length of the point of a wall nearest to `p`.
fn along(points: &[Vec2], p: Vec2) -> f64 {
    let mut acc = 0.0;
    let mut best = (f64::INFINITY, 0.0);
    for w in points.windows(2) {
        let (d, t) = point_segment_distance(p, w[0], w[1]);
        if d < best.0 {
            best = (d, acc + t * w[0].dist(w[1]));
        }
        acc += w[0].dist(w[1]);
    }
    best.1
}

/// The part of a polyline between arc lengths `s0` and `s1`.
fn sub_polyline(points: &[Vec2], s0: f64, s1: f64) -> Vec<Vec2> {
    let mut out = Vec::new();
    let mut acc = 0.0;
    for w in points.windows(2) {
        let l = w[0].dist(w[1]);
        let (a, b) = (acc, acc + l);
        if b >= s0 && a <= s1 && l > 0.0 {
            let t0 = ((s0 - a) / l).clamp(0.0, 1.0);
            let t1 = ((s1 - a) / l).clamp(0.0, 1.0);
            if out.is_empty() {
                out.push(w[0].lerp(w[1], t0));
            }
            out.push(w[0].lerp(w[1], t1));
        }
        acc = b;
    }
    out
}

/// Every promise of a plan, checked independently. Returns a description of the first
/// broken one.
fn broken_promise(block: &Block, plan: &Plan) -> Option<String> {
    let s = &plan.settings.cut;
    // The error budget's share of each cut for a job of this plan's cuts: the clearance a
    // blade needs and the nearest a square cut may stand to its node.
    let settings = Settings::from(&plan.settings);
    let limits = settings.error_model().limits(plan.cuts.len());
    let margin = limits.min_clearance_mm;
    for (i, c) in plan.cuts.iter().enumerate() {
        let p = Vec2::new(c.x_mm, c.y_mm);
        // Clearance from every node.
        for (n, q) in block.nodes.iter().enumerate() {
            if q.dist(p) < s.node_clearance_mm - 1e-9 {
                return Some(format!("cut {i} is {:.3} mm from node {n}", q.dist(p)));
            }
        }
        // Unless flagged as a risk, at least the budget's distance from its wall's nodes
        // (a turned knife needs more; this is what any cut needs).
        let risk_flagged = c
            .problems
            .contains(&planner::cuts::ProblemKind::NodeZoneRisk);
        let w = &block.walls[c.wall];
        let own = block.nodes[w.a].dist(p).min(block.nodes[w.b].dist(p));
        if !risk_flagged && own < limits.min_node_distance_mm - 1e-6 {
            return Some(format!(
                "cut {i} is {own:.3} mm from its wall's node, nearer than the budget's {:.3} mm, unflagged",
                limits.min_node_distance_mm
            ));
        }
        // Outside the part (or on its contour) and within the deviation.
        let dev = distance_to_contours(plan, p);
        if inside(plan, p) && dev > 1e-6 {
            return Some(format!("cut {i} at {p:?} is inside the part"));
        }
        if dev > s.max_deviation_mm + 1e-6 {
            return Some(format!("cut {i} is {dev:.3} mm from the contour"));
        }
        // The footprint, grown by the margin and each wall's half thickness, touches no
        // other wall: no wall segment crosses its edges or lies inside it.
        let u = Vec2::from_angle(c.knife_deg.to_radians());
        let v = u.perp();
        for (wi, w) in block.walls.iter().enumerate() {
            if wi == c.wall || w.points.iter().all(|q| q.dist(p) > 10.0) {
                continue;
            }
            // Face-to-face distance from the blade rectangle to each segment of the wall
            // must cover the margin.
            let g = margin + 0.5 * w.thickness_mm;
            let (hw, ht) = (0.5 * s.knife_width_mm, 0.5 * s.knife_thickness_mm);
            let rect = [
                p + u * hw + v * ht,
                p - u * hw + v * ht,
                p - u * hw - v * ht,
                p + u * hw - v * ht,
            ];
            for seg in w.points.windows(2) {
                let touching = point_in_polygon(seg[0], &rect)
                    || point_in_polygon(seg[1], &rect)
                    || (0..4).any(|k| {
                        segment_intersection(seg[0], seg[1], rect[k], rect[(k + 1) % 4]).is_some()
                    });
                let d = if touching {
                    0.0
                } else {
                    (0..4)
                        .flat_map(|k| {
                            let (r0, r1) = (rect[k], rect[(k + 1) % 4]);
                            [
                                point_segment_distance(seg[0], r0, r1).0,
                                point_segment_distance(seg[1], r0, r1).0,
                                point_segment_distance(r0, seg[0], seg[1]).0,
                            ]
                        })
                        .fold(f64::INFINITY, f64::min)
                };
                if d < g - 1e-4 {
                    return Some(format!("cut {i}'s knife (wall {}) is {d:.4} mm from wall {wi}, under the {g:.4} mm margin", c.wall));
                }
            }
        }
    }
    // The part comes free: from every node of the rest of the block (outside the part and
    // beyond the deviation band), walk the walls; no material reached may be inside.
    let mut cuts_on: std::collections::HashMap<usize, Vec<f64>> = Default::default();
    for c in &plan.cuts {
        cuts_on.entry(c.wall).or_default().push(along(
            &block.walls[c.wall].points,
            Vec2::new(c.x_mm, c.y_mm),
        ));
    }
    let far: Vec<bool> = block
        .nodes
        .iter()
        .map(|q| !inside(plan, *q) && distance_to_contours(plan, *q) > s.max_deviation_mm + 1e-6)
        .collect();
    let mut walls_at: Vec<Vec<usize>> = vec![Vec::new(); block.nodes.len()];
    for (i, w) in block.walls.iter().enumerate() {
        walls_at[w.a].push(i);
        walls_at[w.b].push(i);
    }
    // Only walls that come near the part can carry its material.
    let (plo, phi) = scenes::geom::bounding_box(
        plan.contours_mm
            .iter()
            .flat_map(|c| c.points.iter().copied()),
    )
    .expect("contours");
    let near_part = |w: &scenes::Wall| {
        w.points.iter().any(|q| {
            q.x >= plo.x - 1.0 && q.x <= phi.x + 1.0 && q.y >= plo.y - 1.0 && q.y <= phi.y + 1.0
        })
    };
    let contour_segments: Vec<(Vec2, Vec2)> = plan
        .contours_mm
        .iter()
        .flat_map(|c| {
            let n = c.points.len();
            (0..n).map(move |i| (c.points[i], c.points[(i + 1) % n]))
        })
        .collect();
    let mut seen = vec![false; block.nodes.len()];
    let mut stack: Vec<usize> = (0..block.nodes.len()).filter(|&n| far[n]).collect();
    for &n in &stack {
        seen[n] = true;
    }
    while let Some(n) = stack.pop() {
        for &wi in &walls_at[n] {
            let w = &block.walls[wi];
            let len = w.length_mm();
            let from_a = w.a == n;
            let cuts = cuts_on.get(&wi).cloned().unwrap_or_default();
            // Reach along the wall from this node up to the nearest cut (exclusive).
            let (s0, s1) = if from_a {
                (0.0, cuts.iter().copied().fold(len, f64::min))
            } else {
                (cuts.iter().copied().fold(0.0, f64::max), len)
            };
            let (s0, s1) = if cuts.is_empty() {
                (0.0, len)
            } else if from_a {
                (s0, s1 - 1e-3)
            } else {
                (s0 + 1e-3, s1)
            };
            // The piece starts outside (a far node); it reaches part material only by
            // crossing a contour.
            if near_part(w) {
                let piece = sub_polyline(&w.points, s0, s1);
                for seg in piece.windows(2) {
                    for (ca, cb) in &contour_segments {
                        if segment_intersection(seg[0], seg[1], *ca, *cb).is_some() {
                            return Some(format!(
                                "the part is still attached: wall {wi} reaches it from node {n}"
                            ));
                        }
                    }
                }
            }
            if cuts.is_empty() {
                let other = if from_a { w.b } else { w.a };
                if !seen[other] {
                    seen[other] = true;
                    stack.push(other);
                }
            }
        }
    }
    None
}

#[test]
fn plans_keep_every_promise_over_seeds_shapes_and_presets() {
    let seeds: u64 = std::env::var("HONEYCUT_PLAN_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    let settings = quick();
    let sc = scorer(&settings);
    let shapes: Vec<(String, Pattern)> = scenes::shapes::names()
        .map(|n| (n.to_string(), scenes::shapes::builtin(n).expect("shape")))
        .collect();
    // Cases are shared out over the machine's cores.
    let _every_core = crate::grblhal::loads_every_core();
    let cases: Vec<(Preset, u64)> = Preset::ALL
        .iter()
        .flat_map(|&p| (0..seeds).map(move |s| (p, s)))
        .collect();
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(cases.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<(usize, Vec<String>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let (mut plans, mut failures) = (0usize, Vec::new());
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        let Some(&(preset, seed)) = cases.get(k) else {
                            break;
                        };
                        let block = generate(&preset.params(), 900.0, 700.0, 5000 + seed)
                            .expect("generate")
                            .block;
                        for (name, pattern) in &shapes {
                            let plan = planner::plan(&block, pattern, &settings, &sc)
                                .unwrap_or_else(|e| panic!("{preset} seed {seed} {name}: {e}"));
                            plans += 1;
                            if let Some(why) = broken_promise(&block, &plan) {
                                failures.push(format!("{preset} seed {seed} {name}: {why}"));
                            }
                        }
                    }
                    (plans, failures)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("worker"))
            .collect()
    });
    let plans: usize = results.iter().map(|r| r.0).sum();
    let failures: Vec<String> = results.into_iter().flat_map(|r| r.1).collect();
    assert!(
        failures.is_empty(),
        "{} of {plans} plans broke a promise; first: {:?}",
        failures.len(),
        &failures[..failures.len().min(5)]
    );
}

#[test]
fn the_full_search_plans_the_papers_shape_without_hard_problems() {
    let block = generate(&Preset::Typical.params(), 1000.0, 800.0, 7)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("panel_rounded").expect("shape");
    let s = Settings::default();
    let plan = planner::plan(&block, &pattern, &s, &scorer(&s)).expect("plan");
    assert!(broken_promise(&block, &plan).is_none());
    let o = plan.objective.as_ref().expect("objective");
    assert_eq!(o.problem_points, 0);
    // Every remaining problem is a reported double wall, and every double-wall cut is one.
    assert!(plan
        .problems
        .iter()
        .all(|p| p.reason == planner::plan::ProblemReason::DoubleWall));
    assert_eq!(
        plan.problems.len(),
        plan.cuts.iter().filter(|c| c.double).count()
    );
    // Single walls are preferred: most cuts are on single walls.
    assert!(
        o.double_walls_cut * 5 < plan.cuts.len(),
        "{} of {}",
        o.double_walls_cut,
        plan.cuts.len()
    );
}

#[test]
fn the_plan_file_has_the_fields_other_tools_read() {
    let block = generate(&Preset::Regular.params(), 400.0, 300.0, 1)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("flange")
        .expect("shape")
        .transformed(|q| q * 0.4);
    let s = quick();
    let plan = planner::plan(&block, &pattern, &s, &scorer(&s)).expect("plan");
    let v: serde_json::Value =
        serde_json::from_str(&plan.to_json_string().expect("json")).expect("json");
    for k in ["x_mm", "y_mm", "angle_deg"] {
        assert!(v["placement"][k].is_number(), "placement.{k}");
    }
    assert!(
        v["contours_mm"][0]["points"][0][0].is_number() && v["contours_mm"][0]["hole"].is_boolean()
    );
    for k in [
        "x_mm",
        "y_mm",
        "knife_deg",
        "wall",
        "double",
        "node_distance_mm",
        "deviation_mm",
        "clearance_mm",
    ] {
        assert!(!v["cuts"][0][k].is_null(), "cuts[].{k}");
    }
    assert!(v["problems"].is_array());
    for k in [
        "knife_width_mm",
        "knife_thickness_mm",
        "node_clearance_mm",
        "max_deviation_mm",
    ] {
        assert!(v["settings"][k].is_number(), "settings.{k}");
    }
    assert!(v["as_cut"]["max_deviation_mm"].as_f64().expect("dev") <= 5.0 + 1e-9);
    let dir = scratch("plan");
    std::fs::write(dir.join("p.json"), plan.to_json_string().expect("json")).expect("write");
    assert_eq!(Plan::load(&dir.join("p.json")).expect("load"), plan);
}

/// Reads a program with the `gcode` crate and returns every cut's knife point (block frame)
/// and head angle, computed from the written head position and the head geometry.
fn read_back(text: &str, m: &scenes::machine::MachineSettings) -> Vec<(Vec2, f64)> {
    let mut out = Vec::new();
    let (mut x, mut y, mut a, mut z) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut travel_target: Option<(f64, f64, f64)> = None;
    for code in gcode::parse(text) {
        if code.mnemonic() != gcode::Mnemonic::General {
            continue;
        }
        let major = code.major_number();
        assert!(
            major == 0 || major == 1 || major == 21 || major == 90 || major == 17 || major == 94,
            "unexpected G{major}"
        );
        // The parser reports some motion words twice, first without arguments; a code
        // without words moves nothing.
        if major > 1 || code.arguments().is_empty() {
            continue;
        }
        assert!(
            code.value_for('A').is_some(),
            "every move carries an A word: {code:?}"
        );
        x = code.value_for('X').map_or(x, f64::from);
        y = code.value_for('Y').map_or(y, f64::from);
        a = code.value_for('A').map_or(a, f64::from);
        let new_z = code.value_for('Z').map_or(z, f64::from);
        if major == 0 && code.value_for('X').is_some() {
            travel_target = Some((x, y, a));
        }
        if major == 1 && new_z < z {
            let (hx, hy, ha) = travel_target.expect("a plunge follows a travel move");
            let off =
                Vec2::new(m.knife_offset_mm[0], m.knife_offset_mm[1]).rotated(ha.to_radians());
            let knife =
                Vec2::new(hx, hy) + off - Vec2::new(m.block_origin_mm[0], m.block_origin_mm[1]);
            out.push((knife, ha));
        }
        z = new_z;
    }
    out
}

#[test]
fn gcode_read_back_by_an_independent_parser_reproduces_every_cut() {
    let block = generate(&Preset::Typical.params(), 600.0, 500.0, 3)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("ring_sector")
        .expect("shape")
        .transformed(|q| q * 0.6);
    let mut s = quick();
    s.machine.knife_offset_mm = [37.5, -12.25];
    let plan = planner::plan(&block, &pattern, &s, &scorer(&s)).expect("plan");
    for dialect in [
        planner::settings::Dialect::Grblhal,
        planner::settings::Dialect::Linuxcnc,
    ] {
        let mut m = s.machine.clone();
        m.dialect = dialect;
        let (text, _) = planner::gcode::write(&plan, &m).expect("gcode");
        assert!(
            text.contains("G21 G90 G17")
                && text
                    .trim_end()
                    .ends_with(if dialect == planner::settings::Dialect::Linuxcnc {
                        "%"
                    } else {
                        "M2"
                    })
        );
        assert!(
            !text.contains("G2 ") && !text.contains("G3 "),
            "straight moves only"
        );
        let back = read_back(&text, &m);
        assert_eq!(back.len(), plan.cuts.len());
        for (i, (c, (p, a))) in plan.cuts.iter().zip(&back).enumerate() {
            let d = p.dist(Vec2::new(c.x_mm, c.y_mm));
            assert!(d <= 1e-3, "cut {i}: knife lands {d:.5} mm off");
            let da = (a - c.knife_deg).rem_euclid(180.0);
            let da = da.min(180.0 - da);
            assert!(da <= 0.01, "cut {i}: angle off by {da}°");
        }
    }
}

/// Compares two programs token by token, numbers within a tolerance.
fn same_program(got: &str, want: &str) -> Result<(), String> {
    let gl: Vec<&str> = got.lines().collect();
    let wl: Vec<&str> = want.lines().collect();
    if gl.len() != wl.len() {
        return Err(format!("{} lines, golden has {}", gl.len(), wl.len()));
    }
    for (n, (g, w)) in gl.iter().zip(&wl).enumerate() {
        let gt: Vec<&str> = g.split_whitespace().collect();
        let wt: Vec<&str> = w.split_whitespace().collect();
        let same = gt.len() == wt.len()
            && gt.iter().zip(&wt).all(|(a, b)| {
                if a == b {
                    return true;
                }
                let (la, ra) = a.split_at(a.chars().next().map_or(0, |c| c.len_utf8()));
                let (lb, rb) = b.split_at(b.chars().next().map_or(0, |c| c.len_utf8()));
                match (ra.parse::<f64>(), rb.parse::<f64>()) {
                    (Ok(x), Ok(y)) => la == lb && (x - y).abs() <= 2e-3,
                    _ => false,
                }
            });
        if !same {
            return Err(format!("line {}: {g:?} vs golden {w:?}", n + 1));
        }
    }
    Ok(())
}

#[test]
fn golden_programs_for_two_fixed_scenes() {
    let dir = crate::util::repo_dir().join("tests/golden");
    let cases = [
        ("regular_rect", Preset::Regular, 1u64, "panel_rounded", 0.25),
        ("typical_flange", Preset::Typical, 42u64, "flange", 0.3),
    ];
    for (name, preset, seed, shape, scale) in cases {
        let block = generate(&preset.params(), 400.0, 300.0, seed)
            .expect("generate")
            .block;
        let pattern = scenes::shapes::builtin(shape)
            .expect("shape")
            .transformed(|q| q * scale);
        let s = quick();
        let plan = planner::plan(&block, &pattern, &s, &scorer(&s)).expect("plan");
        let (text, _) = planner::gcode::write(&plan, &s.machine).expect("gcode");
        let path = dir.join(format!("{name}.nc"));
        if std::env::var_os("HONEYCUT_BLESS").is_some() {
            std::fs::create_dir_all(&dir).expect("mkdir");
            std::fs::write(&path, &text).expect("bless");
            continue;
        }
        let want = std::fs::read_to_string(&path).unwrap_or_else(|_| {
            panic!(
                "{}: missing; run with HONEYCUT_BLESS=1 to create it",
                path.display()
            )
        });
        if let Err(e) = same_program(&text, &want) {
            panic!("{name}: the program differs from {}: {e} (HONEYCUT_BLESS=1 regenerates after a deliberate change)", path.display());
        }
    }
}

#[test]
fn bad_input_gives_clear_errors() {
    let s = quick();
    let sc = scorer(&s);
    // A part larger than the block.
    let block = generate(&Preset::Regular.params(), 300.0, 200.0, 1)
        .expect("generate")
        .block;
    let big = scenes::shapes::builtin("panel_rounded").expect("shape");
    let e = planner::plan(&block, &big, &s, &sc)
        .expect_err("too big")
        .to_string();
    assert!(
        e.contains("520.0 × 340.0 mm") && e.contains("300.0 × 200.0 mm"),
        "{e}"
    );
    // An empty block.
    let mut empty = block.clone();
    empty.walls.clear();
    empty.nodes.clear();
    let small = big.transformed(|q| q * 0.1);
    let e = planner::plan(&empty, &small, &s, &sc)
        .expect_err("empty")
        .to_string();
    assert!(e.contains("no walls"), "{e}");
    // A pattern with no closed contour.
    let text = r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[0,0],[5,0],[10,0]]}]}"#;
    let flat =
        scenes::pattern::from_json_str(text, "flat.json", &Default::default()).expect("parse");
    let e = planner::plan(&block, &flat, &s, &sc)
        .expect_err("no contour")
        .to_string();
    assert!(
        e.contains("flat.json") && e.contains("encloses no area"),
        "{e}"
    );
    // A cut outside the machine's travel.
    let plan = planner::plan(&block, &small, &s, &sc).expect("plan");
    let mut m = s.machine.clone();
    m.travel_mm = [100.0, 100.0];
    let e = planner::gcode::write(&plan, &m)
        .expect_err("travel")
        .to_string();
    assert!(
        e.contains("outside the machine's travel 0..100 × 0..100 mm"),
        "{e}"
    );
    // Bad settings.
    let mut bad = quick();
    bad.cut.knife_width_mm = -1.0;
    let e = planner::plan(&block, &small, &bad, &sc)
        .expect_err("settings")
        .to_string();
    assert!(e.contains("cut.knife_width_mm"), "{e}");
}

#[test]
fn a_straight_side_is_offered_to_a_clean_edge_away_from_the_corner() {
    // Only the right edge is clean: the frames put the part's longest side along it, the
    // deviation margin inside.
    let mut p = Preset::Typical.params();
    p.clean_edges = vec![scenes::generate::Side::Right];
    let block = generate(&p, 900.0, 700.0, 2).expect("generate").block;
    let pattern = scenes::shapes::builtin("l_bracket").expect("shape");
    let s = Settings::default();
    let sc = scorer(&s);
    let index = scenes::index::BlockIndex::new(&block);
    let search = planner::placement::Search::new(&index, &pattern, &s, &sc, &sc);
    let frames = search.clean_edge_frames();
    assert_eq!(frames.len(), 2, "both ways round");
    let side = planner::placement::longest_straight(&pattern, 10.0).expect("straight side");
    let margin = s.cut.max_deviation_mm + 1.0;
    let mut on_edge = 0;
    for (angle, t, along, _) in frames {
        // The turned side runs along the edge (vertical here).
        let d = Vec2::from_angle(side + angle);
        assert!(d.cross(along).abs() < 1e-9, "side not parallel to the edge");
        let xs: Vec<f64> = pattern
            .outers()
            .flat_map(|c| c.points.iter().map(move |q| (q.rotated(angle) + t).x))
            .collect();
        let x_max = xs.iter().copied().fold(f64::MIN, f64::max);
        assert!(
            (x_max - (900.0 - margin)).abs() < 1e-6,
            "part's right side at {x_max}"
        );
        // In one of the two orientations the longest side itself is the one on the edge.
        let c = pattern.outers().next().expect("outer");
        let n = c.points.len();
        on_edge += (0..n)
            .filter(|&i| {
                let (a, b) = (
                    c.points[i].rotated(angle) + t,
                    c.points[(i + 1) % n].rotated(angle) + t,
                );
                (a.x - x_max).abs() < 1e-6 && (b.x - x_max).abs() < 1e-6 && a.dist(b) > 100.0
            })
            .count();
    }
    assert!(on_edge >= 1);
}

/// The search ranks most placements by its screen (the double-wall cuts expected, no cut
/// chosen); the screen must say what the full evaluation says: on random placements over
/// typical and harsh blocks, the same count in nine of ten, within one in 97 %.
#[test]
fn the_screen_expects_the_double_wall_cuts_the_full_evaluation_makes() {
    let s = Settings::default();
    let sc = scorer(&s);
    let (mut same, mut within_one, mut total, mut worst) = (0, 0, 0, 0i64);
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let mut next = || rng.random::<f64>();
    for (preset, seed, shape) in [
        (Preset::Typical, 3, "flange"),
        (Preset::Harsh, 4, "l_bracket"),
        (Preset::Typical, 5, "window_frame"),
    ] {
        let block = generate(&preset.params(), 800.0, 650.0, seed)
            .expect("generate")
            .block;
        let pattern = scenes::shapes::builtin(shape).expect("shape");
        let index = scenes::index::BlockIndex::new(&block);
        let search = planner::placement::Search::new(&index, &pattern, &s, &sc, &sc);
        let mut tried = 0;
        while tried < 120 {
            let angle = next() * std::f64::consts::TAU;
            let t = Vec2::new(100.0 + 600.0 * next(), 100.0 + 450.0 * next());
            let Some(expected) = search.screen(angle, t) else {
                continue;
            };
            let full = search
                .evaluate(angle, t, false, None, None)
                .expect("it fits: the screen placed it");
            let off = expected as i64 - full.objective.double_walls_cut as i64;
            same += usize::from(off == 0);
            within_one += usize::from(off.abs() <= 1);
            worst = worst.max(off.abs());
            tried += 1;
            total += 1;
        }
    }
    eprintln!(
        "screen against the full evaluation over {total} placements: the same count in {same}, within one in {within_one}, worst {worst} off"
    );
    assert!(10 * same >= 9 * total, "the same in only {same} of {total}");
    assert!(
        100 * within_one >= 97 * total,
        "within one in only {within_one} of {total}"
    );
    assert!(worst <= 4, "{worst} off");
}

/// A search the clock cuts short still plans: what it screened is checked in full, and
/// the plan says the time budget stopped it (not that the part does not fit).
#[test]
fn a_search_out_of_time_still_plans_and_says_so() {
    let block = generate(&Preset::Typical.params(), 1000.0, 800.0, 8)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("wing_rib").expect("shape");
    let mut s = Settings::default();
    s.search.time_budget_s = 0.0;
    let plan = planner::plan(&block, &pattern, &s, &scorer(&s)).expect("a plan, out of time");
    let search = plan.search.as_ref().expect("search record");
    assert!(search.timed_out, "{search:?}");
    assert!(search.stopped.contains("time budget"), "{}", search.stopped);
    assert!(plan.cuts.len() > 50, "{} cuts", plan.cuts.len());
    assert!(search.evaluated >= 1 && search.screened >= 1, "{search:?}");
}

#[test]
fn unknown_regions_are_kept_out_of_the_part_and_its_cuts() {
    // Plan once; then mark two regions on that plan's contour unknown: the new plan keeps
    // its contours (and the deviation band) clear of both and holds neither in its
    // material (a region inside the part: `planner::index` tests).
    let block = generate(&Preset::Typical.params(), 900.0, 700.0, 3)
        .expect("generate")
        .block;
    let pattern = scenes::shapes::builtin("flange").expect("shape");
    let s = quick();
    let first = planner::plan(&block, &pattern, &s, &scorer(&s)).expect("plan");
    let square = |c: Vec2, r: f64| {
        vec![
            c + Vec2::new(-r, -r),
            c + Vec2::new(r, -r),
            c + Vec2::new(r, r),
            c + Vec2::new(-r, r),
        ]
    };
    let outer = &first.contours_mm[0].points;
    let (on_contour, further) = (outer[0], outer[outer.len() / 2]);
    let mut marked = block.clone();
    marked.unknown = vec![square(on_contour, 15.0), square(further, 5.0)];
    assert!(marked.problems().is_empty(), "{:?}", marked.problems());
    let mut wider = s.clone();
    wider.search.shifts = 9;
    let second = planner::plan(&marked, &pattern, &wider, &scorer(&s)).expect("plan");
    let margin = s.cut.max_deviation_mm;
    for region in &marked.unknown {
        for contour in &second.contours_mm {
            let n = contour.points.len();
            for i in 0..n {
                let (a, b) = (contour.points[i], contour.points[(i + 1) % n]);
                assert!(
                    !point_in_polygon(a, region),
                    "contour point {a:?} in an unknown region"
                );
                for k in 0..region.len() {
                    let (p, q) = (region[k], region[(k + 1) % region.len()]);
                    assert!(
                        segment_intersection(a, b, p, q).is_none(),
                        "contour crosses an unknown region"
                    );
                    let d = point_segment_distance(p, a, b)
                        .0
                        .min(point_segment_distance(a, p, q).0);
                    assert!(d >= margin, "contour within {d:.2} mm of an unknown region");
                }
            }
        }
        assert!(
            !inside(&second, region[0]),
            "unknown region inside the part"
        );
    }
    for cut in &second.cuts {
        for region in &marked.unknown {
            assert!(
                !point_in_polygon(Vec2::new(cut.x_mm, cut.y_mm), region),
                "a cut in an unknown region"
            );
        }
    }
    // A block that is all unknown has no placement.
    let mut all = block.clone();
    all.unknown = vec![block.outline.clone()];
    let e = planner::plan(&all, &pattern, &s, &scorer(&s)).expect_err("no room");
    assert!(e.to_string().contains("unknown region"), "{e}");
    // A bad region is named.
    let mut bad = block.clone();
    bad.unknown = vec![vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, f64::NAN)]];
    let p = bad.problems();
    assert!(
        p.iter().any(|p| p.to_string().contains("unknown[0]")),
        "{p:?}"
    );
}

/// Plans at the default settings on the default error budget: every plan without a hard
/// problem point (double-wall cuts may stand) is a go in `validate --plan`'s Monte Carlo,
/// and the Monte Carlo's job risk agrees with the planner's closed form. Full-size parts
/// on 1 m × 0.8 m blocks and small ones (0.4×, where clean plans are common).
#[test]
fn plans_without_hard_problems_are_a_go_in_the_monte_carlo() {
    use workflows::risk::{plan_risk, PlanRiskRequest};
    let dir = scratch("go");
    let s = Settings::default();
    let sc = scorer(&s);
    let quiet = workflows::Quiet::default();
    let mut cases = Vec::new();
    for (k, name) in scenes::shapes::names().enumerate() {
        for (preset, size, scale) in [
            (Preset::Typical, (1000.0, 800.0), 1.0),
            (Preset::Harsh, (1000.0, 800.0), 1.0),
            (Preset::Typical, (500.0, 400.0), 0.4),
        ] {
            cases.push((name.to_string(), preset, size, scale, 200 + k as u64));
        }
    }
    let (mut plans, mut clean) = (0, 0);
    let mut report = Vec::new();
    for (name, preset, (w, h), scale, seed) in cases {
        let block = generate(&preset.params(), w, h, seed)
            .expect("generate")
            .block;
        let pattern = scenes::shapes::builtin(&name)
            .expect("shape")
            .transformed(|q| q * scale);
        let plan = planner::plan(&block, &pattern, &s, &sc).expect("plan");
        let o = plan.objective.clone().expect("objective");
        if o.problem_points > 0 {
            report.push(format!(
                "{name} {preset} {seed} ×{scale}: {} hard problem(s), not checked",
                o.problem_points
            ));
            continue;
        }
        let (bf, pf) = (
            dir.join(format!("b{plans}.json")),
            dir.join(format!("p{plans}.json")),
        );
        block.save(&bf).expect("save block");
        plan.save(&pf).expect("save plan");
        let r = plan_risk(
            &PlanRiskRequest {
                plan: pf.into(),
                block: bf.into(),
                ..Default::default()
            },
            &quiet,
        )
        .expect("risk");
        plans += 1;
        clean += usize::from(plan.problems.is_empty());
        assert!(r.go, "{name} {preset} seed {seed} ×{scale}: {r}");
        // The closed form inside the Monte Carlo's 95 % interval, widened by one trial.
        let [lo, hi] = r.job_risk_interval;
        assert!(
            r.job_risk_closed_form >= lo - 0.005 && r.job_risk_closed_form <= hi + 0.005,
            "{name} {preset} seed {seed}: closed form {} outside {lo}..{hi}",
            r.job_risk_closed_form
        );
    }
    eprintln!("{plans} plans checked, {clean} clean; {report:?}");
    assert!(
        plans >= 20,
        "only {plans} plans without hard problems: {report:?}"
    );
    assert!(clean >= 3, "only {clean} clean plans among {plans}");
}

/// The default placement search against a reference of the same planner searching about
/// twenty times as many placements (finer rotations and translations at the corner, twice
/// the descents, 40× the whole-block placements over three times the rotations, four times
/// the placements checked in full), on 1 m × 0.8 m blocks. Prints per run the
/// problem points and double-wall cuts of each; `HONEYCUT_REFERENCE_SEEDS=N` runs the
/// seven shapes × typical + harsh × seeds 1..=N (the table in docs/GUIDE.md), otherwise a subset.
///
/// What it holds (a guard against the search losing reach, not the issue's target, which
/// today's search does not meet: see docs/GUIDE.md): the reference is never beaten by more
/// than chance would allow a shorter search (it may be: it is a search, not an optimum),
/// and over the runs the default's problems stay within twice the reference's and one a
/// run; the reference searches at least 15× the default's placements where it does not
/// stop early on a clean one.
#[test]
fn the_default_search_against_a_reference_twenty_times_longer() {
    let seeds: Option<u64> = std::env::var("HONEYCUT_REFERENCE_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok());
    let cases: Vec<(Preset, u64, String)> = match seeds {
        Some(n) => (1..=n)
            .flat_map(|seed| {
                [Preset::Typical, Preset::Harsh]
                    .into_iter()
                    .flat_map(move |p| {
                        scenes::shapes::names().map(move |s| (p, seed, s.to_string()))
                    })
            })
            .collect(),
        None => vec![
            (Preset::Typical, 1, "s_panel".into()),
            (Preset::Typical, 2, "panel_rounded".into()),
            (Preset::Harsh, 1, "wing_rib".into()),
        ],
    };
    let s = Settings::default();
    let mut reference = s.clone();
    reference.search.rotations = 72;
    reference.search.shifts = 16;
    reference.search.refine_starts = 48;
    reference.search.block_placements = 80000;
    reference.search.block_rotations = 72;
    reference.search.check_placements = 96;
    reference.search.time_budget_s = 600.0;
    let sc = scorer(&s);
    let (mut total_default, mut total_reference, mut reached, mut clean_ref) = (0, 0, 0, 0);
    let mut times = Vec::new();
    let mut evaluations = (0usize, 0usize);
    // Per (shape, preset): runs, clean (default, reference), problems (default, reference).
    type Row = (usize, usize, usize, usize, usize);
    let mut rows: std::collections::BTreeMap<(String, String), Row> = Default::default();
    for (preset, seed, shape) in &cases {
        let block = generate(&preset.params(), 1000.0, 800.0, *seed)
            .expect("generate")
            .block;
        let pattern = scenes::shapes::builtin(shape).expect("shape");
        let count = |plan: &Plan| {
            let o = plan.objective.as_ref().expect("objective");
            o.problem_points + o.double_walls_cut
        };
        let d = planner::plan(&block, &pattern, &s, &sc).expect("default");
        let r = planner::plan(&block, &pattern, &reference, &sc).expect("reference");
        let (cd, cr) = (count(&d), count(&r));
        let seconds = d.search.as_ref().map_or(0.0, |x| x.seconds);
        times.push(seconds);
        if cr > 0 {
            // Placements tried: screened or in full.
            evaluations.0 += d.evaluations;
            evaluations.1 += r.evaluations;
        }
        eprintln!(
            "{preset} seed {seed} {shape}: default {cd} ({} placements, {seconds:.2} s), reference {cr} ({} placements)",
            d.evaluations, r.evaluations
        );
        total_default += cd;
        total_reference += cr;
        reached += usize::from(cd <= cr);
        clean_ref += usize::from(cr == 0);
        let row = rows.entry((shape.clone(), preset.to_string())).or_default();
        row.0 += 1;
        row.1 += usize::from(cd == 0);
        row.2 += usize::from(cr == 0);
        row.3 += cd;
        row.4 += cr;
    }
    times.sort_by(f64::total_cmp);
    eprintln!(
        "{} runs: the default reaches the reference's count in {reached}; problems {total_default} against {total_reference}; clean {} default, {clean_ref} reference; placements {}× the default's (where the reference found no clean one); default search median {:.2} s, worst {:.2} s",
        cases.len(),
        rows.values().map(|r| r.1).sum::<usize>(),
        evaluations.1 / evaluations.0.max(1),
        times[times.len() / 2],
        times[times.len() - 1]
    );
    eprintln!("| shape | preset | runs | clean (default) | clean (reference) | problems per run (default) | (reference) |");
    for ((shape, preset), r) in &rows {
        eprintln!(
            "| {shape} | {preset} | {} | {} | {} | {:.1} | {:.1} |",
            r.0,
            r.1,
            r.2,
            r.3 as f64 / r.0 as f64,
            r.4 as f64 / r.0 as f64
        );
    }
    assert!(
        evaluations.1 >= 15 * evaluations.0,
        "the reference searched only {}× the default's placements",
        evaluations.1 / evaluations.0.max(1)
    );
    assert!(
        total_default <= 2 * total_reference + cases.len(),
        "the default's {total_default} problems against the reference's {total_reference}"
    );
}
