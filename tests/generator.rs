//! The procedural generator over many seeds and every preset.

use scenes::cells::cells;
use scenes::generate::{generate, Generated, Preset};
use scenes::geom::{distance_to_polygon_boundary, Vec2};
use scenes::stats::BlockStats;
use scenes::Block;
use std::collections::{BTreeMap, HashMap};

const SEEDS: u64 = 200;
const SIZE: (f64, f64) = (260.0, 200.0);

fn gen(preset: Preset, seed: u64) -> Generated {
    generate(&preset.params(), SIZE.0, SIZE.1, seed)
        .unwrap_or_else(|e| panic!("{preset} seed {seed}: {e}"))
}

/// Every interior node (over two cells from the outline) joins exactly three walls.
fn check_interior_degree(b: &Block, what: &str) {
    let deg = b.node_degrees();
    for (i, p) in b.nodes.iter().enumerate() {
        if distance_to_polygon_boundary(*p, &b.outline) > 2.0 * b.cell_mm {
            assert_eq!(
                deg[i], 3,
                "{what}: interior node {i} at {p:?} joins {} walls",
                deg[i]
            );
        }
    }
}

/// Double walls grouped by bond line, sorted along it; stubs (clipped walls) left out.
fn bond_lines(g: &Generated) -> BTreeMap<i64, Vec<usize>> {
    let b = &g.block;
    let mut lines: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
    for (i, w) in b.walls.iter().enumerate() {
        if let Some(k) = g.bond_line[i] {
            assert!(w.double, "wall {i} is on bond line {k} but not double");
            if w.length_mm() > 0.95 * b.cell_mm {
                lines.entry(k).or_default().push(i);
            }
        } else {
            assert!(!w.double, "double wall {i} is on no bond line");
        }
    }
    for list in lines.values_mut() {
        list.sort_by(|&x, &y| b.walls[x].points[0].x.total_cmp(&b.walls[y].points[0].x));
    }
    lines
}

fn direction(b: &Block, w: usize) -> Vec2 {
    let wall = &b.walls[w];
    (wall.points[wall.points.len() - 1] - wall.points[0]).normalized()
}

/// Mean of measured over mean of expected area, over the truth cells that the face finder
/// also finds (both sets are complete interior cells).
fn area_ratio(g: &Generated) -> f64 {
    let key = |nodes: &[usize]| {
        let mut k = nodes.to_vec();
        k.sort_unstable();
        k
    };
    let found: HashMap<Vec<usize>, f64> = cells(&g.block)
        .into_iter()
        .map(|c| (key(&c.nodes), c.area_mm2))
        .collect();
    let (mut measured, mut expected, mut n) = (0.0, 0.0, 0);
    for c in &g.cells {
        if let Some(a) = found.get(&key(&c.nodes)) {
            measured += a;
            expected += c.expected_area_mm2;
            n += 1;
        }
    }
    assert!(n > 50, "only {n} truth cells matched");
    measured / expected
}

/// Every property the issue asks of a generated block; returns its double-wall fraction.
fn check_block(g: &Generated, preset: Preset, what: &str) -> f64 {
    let b = &g.block;
    let problems = b.problems();
    assert!(problems.is_empty(), "{what}: {}", problems[0]);
    check_interior_degree(b, what);
    let ratio = area_ratio(g);
    assert!(
        (ratio - 1.0).abs() <= 0.02,
        "{what}: mean cell area is {ratio:.4} × what the expansion implies"
    );
    let lines = bond_lines(g);
    assert!(lines.len() > 10, "{what}: only {} bond lines", lines.len());
    for (k, walls) in &lines {
        if preset == Preset::Regular {
            // Collinear within 0.05 mm: distance of every point to the line through the
            // first wall's ends.
            let w0 = &b.walls[walls[0]];
            let (p, d) = (w0.points[0], direction(b, walls[0]));
            for &w in walls {
                for q in &b.walls[w].points {
                    let off = (*q - p).cross(d).abs();
                    assert!(
                        off <= 0.05,
                        "{what}: bond line {k}: wall {w} is {off:.4} mm off the line"
                    );
                }
            }
        } else {
            // Consecutive double walls of a line turn by at most 2° (dents aside).
            for pair in walls.windows(2) {
                let (a, c) = (pair[0], pair[1]);
                let in_dent = [a, c].iter().any(|&w| {
                    let q = b.walls[w].points[0];
                    g.dents
                        .iter()
                        .any(|d| (q - d.center).norm() < d.radius_mm + b.cell_mm)
                });
                let gap = b.walls[a].points[0].dist(b.walls[c].points[0]);
                if in_dent || gap > 40.0 {
                    continue;
                }
                let turn = direction(b, a)
                    .cross(direction(b, c))
                    .asin()
                    .abs()
                    .to_degrees();
                assert!(
                    turn <= 2.0,
                    "{what}: bond line {k}: walls {a} and {c} differ by {turn:.2}°"
                );
            }
        }
    }
    BlockStats::of(b).double_wall_fraction
}

#[test]
fn every_preset_and_seed_gives_a_valid_consistent_block() {
    for preset in Preset::ALL {
        for seed in 0..SEEDS {
            let what = format!("{preset} seed {seed}");
            let g = gen(preset, seed);
            let fraction = check_block(&g, preset, &what);
            if preset == Preset::Regular {
                assert!(
                    (0.30..=0.36).contains(&fraction),
                    "{what}: double-wall fraction {fraction:.3}"
                );
            }
            if seed < 3 {
                // Determinism and round trip.
                let b = &g.block;
                let again = gen(preset, seed);
                assert_eq!(
                    b.to_json_string(),
                    again.block.to_json_string(),
                    "{what}: not byte-identical"
                );
                let back =
                    Block::from_json_str(&b.to_json_string(), std::path::Path::new("memory"))
                        .expect("round trip loads");
                assert_eq!(&back, b, "{what}: JSON round trip changed the block");
            }
        }
    }
}

/// Bond lines bend more the further they are from the first row, so full-size blocks are
/// checked too.
#[test]
fn full_size_blocks_keep_every_property() {
    for preset in Preset::ALL {
        for seed in 0..4 {
            let what = format!("{preset} 1000x800 seed {seed}");
            let g = generate(&preset.params(), 1000.0, 800.0, 1000 + seed)
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            let fraction = check_block(&g, preset, &what);
            if preset == Preset::Regular {
                assert!(
                    (0.30..=0.36).contains(&fraction),
                    "{what}: double-wall fraction {fraction:.3}"
                );
            }
        }
    }
}

#[test]
fn seeds_change_irregular_blocks_but_not_regular_ones() {
    let a = gen(Preset::Typical, 1).block.to_json_string();
    let b = gen(Preset::Typical, 2).block.to_json_string();
    assert_ne!(a, b);
    // The regular block has no randomness beyond its provenance record.
    let mut r1 = gen(Preset::Regular, 1).block;
    let mut r2 = gen(Preset::Regular, 2).block;
    r1.source = None;
    r2.source = None;
    assert_eq!(r1, r2);
}

#[test]
fn regular_block_matches_the_hexagon_closed_forms() {
    let g = generate(&Preset::Regular.params(), 400.0, 300.0, 0).expect("generate");
    let s = BlockStats::of(&g.block);
    // Regular hexagon of edge a: area 3√3/2 a², every angle 60°.
    let exact = 1.5 * 3f64.sqrt() * 100.0;
    assert!(
        (s.cell_area_mm2.mean - exact).abs() < 0.01,
        "{}",
        s.cell_area_mm2.mean
    );
    assert!(s.cell_area_mm2.std < 0.01);
    assert!((s.cell_angle_deg.mean - 60.0).abs() < 0.01);
    // Wall lengths are the cell edge (walls the edge did not cut).
    let deg = g.block.node_degrees();
    for w in &g.block.walls {
        if deg[w.a] == 3 && deg[w.b] == 3 {
            assert!(
                (w.length_mm() - 10.0).abs() < 1e-3,
                "wall length {}",
                w.length_mm()
            );
        }
    }
    // Cell count: 400 × 300 mm over 259.8 mm² per cell, less the cells cut by the edge.
    assert!(s.cells > 380 && s.cells <= 462, "{} cells", s.cells);
}

#[test]
fn expansion_moves_the_cell_angle_and_dents_crush_cells() {
    let mut p = Preset::Regular.params();
    p.cell_angle_deg = 70.0;
    let g = generate(&p, 300.0, 300.0, 0).expect("generate");
    let s = BlockStats::of(&g.block);
    assert!(
        (s.cell_angle_deg.mean - 70.0).abs() < 0.05,
        "{}",
        s.cell_angle_deg.mean
    );
    let t = 70f64.to_radians();
    let exact = 2.0 * 100.0 * (1.0 + t.cos()) * t.sin();
    assert!((s.cell_area_mm2.mean - exact).abs() / exact < 1e-3);

    let mut p = Preset::Regular.params();
    p.dents_per_m2 = 30.0;
    p.dent_depth_mm = 8.0;
    p.dent_radius_mm = 25.0;
    let g = generate(&p, 400.0, 400.0, 5).expect("generate");
    assert!(!g.dents.is_empty());
    let s = BlockStats::of(&g.block);
    assert!(s.crushed_cells > 0, "dents crushed no cell");
    assert!(g.block.problems().is_empty());
    // Dented cells are smaller than the rest, and single walls there buckle (curve).
    let curved = g
        .block
        .walls
        .iter()
        .filter(|w| !w.double && w.points.len() > 2)
        .count();
    assert!(curved > 0);
}

#[test]
fn a_one_metre_block_has_the_expected_cell_count() {
    let g = generate(&Preset::Typical.params(), 1000.0, 1000.0, 11).expect("generate");
    let s = BlockStats::of(&g.block);
    // About 1e6 / 259.8 = 3849 cells in all, of which the edge cuts some.
    assert!(s.cells > 3550 && s.cells < 3900, "{} cells", s.cells);
    assert!(g.block.problems().is_empty());
}

#[test]
fn bad_generator_input_is_refused_with_a_reason() {
    let p = Preset::Typical.params();
    assert!(generate(&p, 5.0, 100.0, 0)
        .unwrap_err()
        .to_string()
        .contains("at least two cells"));
    assert!(generate(&p, f64::NAN, 100.0, 0).is_err());
    let mut bad = p.clone();
    bad.cell_mm = -1.0;
    assert!(generate(&bad, 100.0, 100.0, 0)
        .unwrap_err()
        .to_string()
        .contains("cell_mm"));
    let mut bad = p.clone();
    bad.expansion_amplitude_deg = 40.0;
    assert!(generate(&bad, 100.0, 100.0, 0)
        .unwrap_err()
        .to_string()
        .contains("cell_angle_deg"));
    let mut bad = p;
    bad.dent_depth_mm = 100.0;
    assert!(generate(&bad, 100.0, 100.0, 0)
        .unwrap_err()
        .to_string()
        .contains("dent_depth_mm"));
}
