//! The independent checker: a plan held against the block by plain geometry (no index,
//! none of the planner's code) — the paper's rules on the block as cut, the error budget
//! on the map planned on, each cut's closed-form chance of landing in its node's zone,
//! and whether the part came free after the plunges.

use planner::plan::{Plan, ProblemReason};
use scenes::geom::{point_segment_distance, Vec2};
use scenes::Block;
use std::collections::BTreeSet;

/// The paper's rules checked by plain geometry over every node and wall segment (no
/// index, none of the planner's code): a cut not flagged as a problem keeps the node
/// clearance, lies within the deviation of the contour, its cutting edge crosses the wall
/// nearest to it, that wall is single, and its blade (at the planned angle) clears every
/// other wall. `block` is the block as it is, which need not be the map the plan was made
/// on (a scan): walls are found by where they are, not by the plan's indices. Returns
/// what is broken.
pub fn check_rules(block: &Block, plan: &Plan, settings: &planner::Settings) -> Vec<String> {
    let c = &settings.cut;
    let knife = settings.knife();
    let mut out = Vec::new();
    let contours: Vec<&Vec<Vec2>> = plan.contours_mm.iter().map(|k| &k.points).collect();
    // Each wall's bounding box: a wall whose box is farther than the best so far, or
    // clear of the blade's box, cannot be nearer or touched (exact, and no index).
    let boxes: Vec<(Vec2, Vec2)> = block
        .walls
        .iter()
        .map(|w| {
            scenes::geom::bounding_box(w.points.iter().copied()).unwrap_or((
                Vec2::new(f64::INFINITY, f64::INFINITY),
                Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
            ))
        })
        .collect();
    let box_distance = |b: &(Vec2, Vec2), p: Vec2| {
        let dx = (b.0.x - p.x).max(p.x - b.1.x).max(0.0);
        let dy = (b.0.y - p.y).max(p.y - b.1.y).max(0.0);
        (dx * dx + dy * dy).sqrt()
    };
    for (i, cut) in plan.cuts.iter().enumerate() {
        let at = Vec2::new(cut.x_mm, cut.y_mm);
        let flagged = |r: ProblemReason| cut.problems.iter().any(|p| ProblemReason::from(*p) == r);
        let node = block
            .nodes
            .iter()
            .map(|n| n.dist(at))
            .fold(f64::INFINITY, f64::min);
        if node < c.node_clearance_mm - 1e-6 && !flagged(ProblemReason::NodeZone) {
            out.push(format!(
                "cut {}: {node:.3} mm from a node (clearance {} mm)",
                i + 1,
                c.node_clearance_mm
            ));
        }
        let dev = contours
            .iter()
            .flat_map(|k| {
                (0..k.len()).map(move |j| point_segment_distance(at, k[j], k[(j + 1) % k.len()]).0)
            })
            .fold(f64::INFINITY, f64::min);
        if dev > c.max_deviation_mm + 1e-6 && !flagged(ProblemReason::TooFar) {
            out.push(format!(
                "cut {}: {dev:.3} mm from the contour (at most {} mm)",
                i + 1,
                c.max_deviation_mm
            ));
        }
        // The wall the cut is on, found on this block by geometry (the plan's wall index
        // is of the map it was planned on, which may be a scan): the nearest wall, which
        // the blade's cutting edge must cross.
        let mut nearest: Option<(usize, f64)> = None;
        for (w, wall) in block.walls.iter().enumerate() {
            if nearest.is_some_and(|(_, d)| box_distance(&boxes[w], at) >= d) {
                continue;
            }
            for p in wall.points.windows(2) {
                let d = point_segment_distance(at, p[0], p[1]).0;
                if nearest.is_none_or(|(_, best)| d < best) {
                    nearest = Some((w, d));
                }
            }
        }
        let Some((wall_index, off_mm)) = nearest else {
            out.push(format!("cut {}: the block has no walls", i + 1));
            continue;
        };
        let wall = &block.walls[wall_index];
        let (e0, e1) = knife.edge(at, cut.knife_deg.to_radians());
        let crosses = wall
            .points
            .windows(2)
            .any(|p| scenes::geom::segment_intersection(e0, e1, p[0], p[1]).is_some());
        if !crosses {
            out.push(format!(
                "cut {}: the blade misses its wall (the nearest wall, {wall_index}, is {off_mm:.3} mm away and the cutting edge does not cross it)",
                i + 1
            ));
            continue;
        }
        if wall.double && !flagged(ProblemReason::DoubleWall) {
            out.push(format!("cut {}: wall {wall_index} is a double wall", i + 1));
        }
        if !flagged(ProblemReason::KnifeBlocked) {
            let f = knife.footprint(at, cut.knife_deg.to_radians());
            let (flo, fhi) = scenes::geom::bounding_box(f.iter().copied()).unwrap_or((at, at));
            let touched = block.walls.iter().enumerate().find(|(w, other)| {
                let (lo, hi) = boxes[*w];
                *w != wall_index
                    && lo.x <= fhi.x
                    && hi.x >= flo.x
                    && lo.y <= fhi.y
                    && hi.y >= flo.y
                    && other.points.windows(2).any(|s| {
                        (0..4).any(|e| {
                            scenes::geom::segment_intersection(f[e], f[(e + 1) % 4], s[0], s[1])
                                .is_some()
                        }) || scenes::geom::point_in_polygon(s[0], &f)
                    })
            });
            if let Some((w, _)) = touched {
                out.push(format!("cut {}: the blade touches wall {w}", i + 1));
            }
        }
    }
    out
}

/// The error budget's rule, checked on `map`, the block map the plan was made on (the
/// budget already holds the scan's error, so it is not checked again on the truth): every
/// cut not flagged as a node-zone risk lands within the node clearance no more often than
/// the job's share allows, by the closed form of [`planner::budget`] — the definition the
/// planner chose the cuts under — from this map's geometry (the cut point's distances to
/// its wall's ends, the knife's turn from square to the wall there). Returns what is broken.
pub fn check_budget(map: &Block, plan: &Plan, settings: &planner::Settings) -> Vec<String> {
    let model = settings.error_model();
    let limits = model.limits(plan.cuts.len());
    let clearance = settings.cut.node_clearance_mm;
    let mut out = Vec::new();
    for (i, cut) in plan.cuts.iter().enumerate() {
        let flagged = cut.problems.iter().any(|p| {
            matches!(
                ProblemReason::from(*p),
                ProblemReason::NodeZone | ProblemReason::NodeZoneRisk
            )
        });
        let Some(risk) = node_zone_risk(&model, map, cut) else {
            out.push(format!(
                "cut {}: wall {} is not in this map ({} walls): not the map the plan was made on",
                i + 1,
                cut.wall,
                map.walls.len()
            ));
            continue;
        };
        if flagged {
            continue;
        }
        if risk > limits.node_zone_risk * 1.01 + 1e-12 {
            out.push(format!(
                "cut {}: lands within {clearance} mm of a node in {:.3} % of jobs under the error budget (each cut may take {:.4} %), unflagged",
                i + 1,
                100.0 * risk,
                100.0 * limits.node_zone_risk
            ));
        }
    }
    out
}

/// The closed-form chance ([`planner::budget`]) that `cut` lands within the node clearance,
/// from `map`'s geometry: the cut point's distances to its wall's ends and the knife's turn
/// from square to the wall there. `None` when the map has no such wall.
pub fn node_zone_risk(
    model: &planner::budget::ErrorModel,
    map: &Block,
    cut: &planner::plan::PlanCut,
) -> Option<f64> {
    let wall = map.walls.get(cut.wall)?;
    let at = Vec2::new(cut.x_mm, cut.y_mm);
    let square = tangent_near(&wall.points, at).perp().angle();
    let turn = (cut.knife_deg.to_radians() - square).rem_euclid(std::f64::consts::PI);
    let turn = turn.min(std::f64::consts::PI - turn);
    let ends = [at.dist(map.nodes[wall.a]), at.dist(map.nodes[wall.b])];
    Some(model.node_zone_risk(&ends, turn))
}

/// The direction of the polyline `points` at its segment nearest to `p`.
fn tangent_near(points: &[Vec2], p: Vec2) -> Vec2 {
    let mut best = (f64::INFINITY, Vec2::new(1.0, 0.0));
    for s in points.windows(2) {
        let d = point_segment_distance(p, s[0], s[1]).0;
        if d < best.0 && s[0].dist(s[1]) > 0.0 {
            best = (d, (s[1] - s[0]).normalized());
        }
    }
    best.1
}

/// Whether the part came free after the twin's plunges, by plain geometry and a
/// union-find over the walls no plunge severed: returns the nodes of the block's rest
/// (outside the part and more than the deviation plus a cell from its contours) that are
/// still joined to a node in the part's material. Nodes near the contour outside it may
/// go with the part (a cut relocated onto an outside node's walls takes that node along).
pub fn still_attached(
    block: &Block,
    plan: &Plan,
    severed: &BTreeSet<usize>,
    reach_mm: f64,
) -> Vec<usize> {
    let inside = |p: Vec2| {
        plan.contours_mm
            .iter()
            .filter(|c| scenes::geom::point_in_polygon(p, &c.points))
            .count()
            % 2
            == 1
    };
    let near = |p: Vec2| {
        plan.contours_mm.iter().any(|c| {
            let n = c.points.len();
            (0..n).any(|i| {
                point_segment_distance(p, c.points[i], c.points[(i + 1) % n]).0 <= reach_mm
            })
        })
    };
    let mut parent: Vec<usize> = (0..block.nodes.len()).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for (w, wall) in block.walls.iter().enumerate() {
        if !severed.contains(&w) {
            let (a, b) = (find(&mut parent, wall.a), find(&mut parent, wall.b));
            parent[a] = b;
        }
    }
    let mut part_roots = BTreeSet::new();
    let mut rest = Vec::new();
    for (i, &n) in block.nodes.iter().enumerate() {
        if inside(n) {
            part_roots.insert(find(&mut parent, i));
        } else if !near(n) {
            rest.push(i);
        }
    }
    rest.into_iter()
        .filter(|&i| part_roots.contains(&find(&mut parent, i)))
        .collect()
}
