//! A scan against the block it looked at: nodes matched, their error, walls missed and
//! invented, double walls told.

use crate::map::ScanMap;
use scenes::geom::Vec2;
use scenes::Block;
use serde::Serialize;
use std::collections::HashMap;

/// The scan against the block it looked at.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Accuracy {
    /// Truth nodes (junctions of three walls, corners of two) inside the covered area, away
    /// from its edge.
    pub truth_nodes: usize,
    pub found_nodes: usize,
    pub matched_nodes: usize,
    pub node_rms_mm: f64,
    pub node_p99_mm: f64,
    pub node_max_mm: f64,
    /// How much larger than the block the map is (a scale error, dimensionless: the found
    /// nodes' errors fitted as a shift plus an isotropic scale about their centre), and the
    /// node RMS that fit leaves. A scale error across the whole map is not a node-by-node
    /// error: a lens or height calibration, or a bias the registration cannot see.
    pub scale_error: f64,
    pub node_rms_after_scale_mm: f64,
    pub wall_recall: f64,
    pub wall_precision: f64,
    /// Matched walls whose single/double class is right (of those whose truth is one
    /// class: a chain through a bend may join a double and a single wall).
    pub double_accuracy: f64,
    /// Truth walls the scan missed, and walls it saw that are not there (machine frame,
    /// each by its two ends), for pictures and diagnosis.
    pub missed_walls: Vec<(Vec2, Vec2)>,
    pub false_walls: Vec<(Vec2, Vec2)>,
    /// The matched node farthest from its truth: where the block has it and where the
    /// scan found it (machine frame), for diagnosis (`None` with none matched).
    pub worst_node: Option<(Vec2, Vec2)>,
}

/// Compares a scan with the block (placed at `origin` in the machine frame).
pub fn accuracy(scan: &ScanMap, truth: &Block, origin: Vec2, edge_mm: f64) -> Accuracy {
    let mut degree = vec![0usize; truth.nodes.len()];
    for w in &truth.walls {
        degree[w.a] += 1;
        degree[w.b] += 1;
    }
    let within = |p: Vec2, edge: f64| {
        p.x > scan.covered_lo.x + edge
            && p.x < scan.covered_hi.x - edge
            && p.y > scan.covered_lo.y + edge
            && p.y < scan.covered_hi.y - edge
    };
    let inside = |p: Vec2| within(p, edge_mm);
    let truth_m: Vec<Vec2> = truth.nodes.iter().map(|p| *p + origin).collect();
    // Where two walls meet at a sharp angle (the third torn off at a ragged edge) the
    // camera sees a corner, a node; where they go on nearly straight, one bent wall.
    let mut leaving: Vec<Vec<Vec2>> = vec![Vec::new(); truth.nodes.len()];
    for w in &truth.walls {
        for (node, pts) in [
            (w.a, w.points.clone()),
            (w.b, w.points.iter().rev().copied().collect::<Vec<_>>()),
        ] {
            let from = pts[0];
            let far = pts
                .iter()
                .find(|p| p.dist(from) >= 1.5)
                .or(pts.last())
                .copied()
                .unwrap_or(from);
            if far.dist(from) > 0.0 {
                leaving[node].push((far - from).normalized());
            }
        }
    }
    let corner: Vec<bool> = leaving
        .iter()
        .enumerate()
        .map(|(i, d)| {
            degree[i] == 2 && d.len() == 2 && d[0].dot(d[1]) > -(40f64.to_radians().cos())
        })
        .collect();
    let eligible: Vec<bool> = (0..truth.nodes.len())
        .map(|i| (degree[i] >= 3 || corner[i]) && inside(truth_m[i]))
        .collect();
    // Nearest truth node for every found node (grid).
    let cell = 2.0;
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in truth_m.iter().enumerate() {
        grid.entry(((p.x / cell).floor() as i64, (p.y / cell).floor() as i64))
            .or_default()
            .push(i);
    }
    let nearest = |p: Vec2| {
        let (kx, ky) = ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
        let mut best: Option<(usize, f64)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &i in grid.get(&(kx + dx, ky + dy)).into_iter().flatten() {
                    let d = truth_m[i].dist(p);
                    if best.is_none_or(|b| d < b.1) {
                        best = Some((i, d));
                    }
                }
            }
        }
        best
    };
    let mut to_truth: Vec<Option<usize>> = vec![None; scan.nodes.len()];
    let mut errors = Vec::new();
    // (truth, found − truth) of the matched eligible nodes, for the scale fit.
    let mut matched: Vec<(Vec2, Vec2)> = Vec::new();
    let mut found_inside = 0;
    let mut worst_node: Option<(f64, Vec2, Vec2)> = None;
    for (k, p) in scan.nodes.iter().enumerate() {
        // Found nodes are matched a little beyond the edge band, so a node found a hair
        // across the band's edge still meets its truth node (which alone decides).
        if !within(*p, edge_mm - 1.0) {
            continue;
        }
        found_inside += usize::from(inside(*p));
        if let Some((i, d)) = nearest(*p) {
            if d <= 1.0 {
                to_truth[k] = Some(i);
                if eligible[i] {
                    errors.push(d);
                    matched.push((truth_m[i], *p - truth_m[i]));
                    if worst_node.is_none_or(|w| d > w.0) {
                        worst_node = Some((d, truth_m[i], *p));
                    }
                }
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    let p99 = errors
        .get(((errors.len() as f64 * 0.99).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(f64::NAN);
    // Walls between eligible nodes, through nodes where only two walls meet (a bend is
    // no junction: the camera sees one wall there).
    let mut adjacent: Vec<Vec<usize>> = vec![Vec::new(); truth.nodes.len()];
    for (k, w) in truth.walls.iter().enumerate() {
        adjacent[w.a].push(k);
        adjacent[w.b].push(k);
    }
    // (node, node) → the class, when every wall of the chain has the same one.
    let mut truth_walls: HashMap<(usize, usize), Option<bool>> = HashMap::new();
    for (start, _) in eligible.iter().enumerate().filter(|(_, e)| **e) {
        for &first in &adjacent[start] {
            let (mut at, mut k) = (start, first);
            let mut class: Option<Option<bool>> = None;
            for _ in 0..truth.walls.len() {
                let w = &truth.walls[k];
                class = Some(match class {
                    None => Some(w.double),
                    Some(Some(c)) if c == w.double => Some(c),
                    Some(_) => None,
                });
                let other = if w.a == at { w.b } else { w.a };
                if degree[other] == 2 && !corner[other] {
                    match adjacent[other].iter().find(|&&kk| kk != k) {
                        Some(&kk) => {
                            at = other;
                            k = kk;
                            continue;
                        }
                        None => break,
                    }
                }
                if eligible[other] && other != start {
                    truth_walls.insert((start.min(other), start.max(other)), class.flatten());
                }
                break;
            }
        }
    }
    let (mut hit, mut classed, mut class_known, mut seen) = (0usize, 0usize, 0usize, 0usize);
    let mut found_pairs = std::collections::HashSet::new();
    let mut false_walls = Vec::new();
    for &(a, b, _, double) in &scan.walls {
        let (Some(ta), Some(tb)) = (to_truth[a], to_truth[b]) else {
            continue;
        };
        if !(eligible[ta] && eligible[tb]) {
            continue;
        }
        seen += 1;
        if let Some(&d) = truth_walls.get(&(ta.min(tb), ta.max(tb))) {
            hit += 1;
            found_pairs.insert((ta.min(tb), ta.max(tb)));
            if let Some(d) = d {
                class_known += 1;
                if d == double {
                    classed += 1;
                }
            }
        } else {
            false_walls.push((scan.nodes[a], scan.nodes[b]));
        }
    }
    let mut missed_walls: Vec<(Vec2, Vec2)> = truth_walls
        .keys()
        .filter(|k| !found_pairs.contains(*k))
        .map(|&(a, b)| (truth_m[a], truth_m[b]))
        .collect();
    missed_walls.sort_by(|p, q| {
        (p.0.x, p.0.y)
            .partial_cmp(&(q.0.x, q.0.y))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let (scale_error, node_rms_after_scale_mm) = crate::registration::fit_growth(&matched)
        .map_or((f64::NAN, f64::NAN), |g| (g.scale, g.rms_left));
    Accuracy {
        truth_nodes: eligible.iter().filter(|&&e| e).count(),
        found_nodes: found_inside,
        matched_nodes: errors.len(),
        node_rms_mm: rms,
        node_p99_mm: p99,
        node_max_mm: errors.last().copied().unwrap_or(f64::NAN),
        scale_error,
        node_rms_after_scale_mm,
        wall_recall: hit as f64 / truth_walls.len().max(1) as f64,
        wall_precision: hit as f64 / seen.max(1) as f64,
        double_accuracy: classed as f64 / class_known.max(1) as f64,
        missed_walls,
        false_walls,
        worst_node: worst_node.map(|(_, truth, found)| (truth, found)),
    }
}
