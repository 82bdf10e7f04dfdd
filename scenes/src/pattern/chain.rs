//! Pieces to contours: chaining end points within a tolerance, optional gap bridging,
//! clean-up, validation, nesting and orientation.

use super::{Contour, LoadOptions, Pattern, Piece, Pieces};
use crate::crossings::polygon_self_intersection;
use crate::geom::{signed_area, Vec2};
use serde::Serialize;
use std::collections::HashMap;
use std::fmt;

/// A chain of pieces that does not close.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OpenChain {
    pub start: Vec2,
    pub end: Vec2,
    /// Distance from the end back to the start.
    pub gap_mm: f64,
    /// Nearest other loose end to this chain's end (or start), and its distance, if any is
    /// nearer than the chain's own start.
    pub nearest: Option<(Vec2, Vec2, f64)>,
    pub length_mm: f64,
    pub origin: String,
}

/// What is wrong with a would-be contour.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ContourIssue {
    Open(OpenChain),
    SelfIntersecting { at: Vec2, origin: String },
    ZeroArea { at: Vec2, origin: String },
}

impl fmt::Display for ContourIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ContourIssue::Open(c) => {
                let (a, b, g) = match c.nearest {
                    Some((a, b, g)) if g < c.gap_mm => (a, b, g),
                    _ => (c.end, c.start, c.gap_mm),
                };
                write!(
                    f,
                    "open contour ({}, {:.1} mm long): gap {:.4} mm between ({:.3}, {:.3}) and ({:.3}, {:.3})",
                    c.origin, c.length_mm, g, a.x, a.y, b.x, b.y
                )
            }
            ContourIssue::SelfIntersecting { at, origin } => {
                write!(
                    f,
                    "contour ({origin}) crosses itself at ({:.3}, {:.3})",
                    at.x, at.y
                )
            }
            ContourIssue::ZeroArea { at, origin } => {
                write!(
                    f,
                    "contour ({origin}) at ({:.3}, {:.3}) encloses no area",
                    at.x, at.y
                )
            }
        }
    }
}

struct Chain {
    points: Vec<Vec2>,
    origins: Vec<String>,
    closed: bool,
}

fn origin_text(origins: &[String]) -> String {
    match origins.len() {
        0 => "no entity".to_string(),
        1 => origins[0].clone(),
        n if n <= 3 => origins.join(" + "),
        n => format!("{} + {} more", origins[..2].join(" + "), n - 2),
    }
}

/// Joins pieces into chains: closed pieces stand alone, open ones are linked end to end.
fn link(pieces: Vec<Piece>, tol: f64) -> Vec<Chain> {
    let mut chains = Vec::new();
    let mut open: Vec<Piece> = Vec::new();
    for p in pieces {
        if p.points.len() < 2 {
            continue;
        }
        let closes = p.points.len() > 2 && p.points[0].dist(p.points[p.points.len() - 1]) <= tol;
        if p.closed || closes {
            let mut pts = p.points;
            if closes {
                pts.pop();
            }
            chains.push(Chain {
                points: pts,
                origins: vec![p.origin],
                closed: true,
            });
        } else {
            open.push(p);
        }
    }
    // Hash grid of open ends: cell = tolerance.
    let cell = tol.max(1e-9);
    let key = |q: Vec2| ((q.x / cell).floor() as i64, (q.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<(usize, bool)>> = HashMap::new();
    for (i, p) in open.iter().enumerate() {
        grid.entry(key(p.points[0])).or_default().push((i, false));
        grid.entry(key(p.points[p.points.len() - 1]))
            .or_default()
            .push((i, true));
    }
    let mut used = vec![false; open.len()];
    // Nearest unused end within tolerance of `q`: (piece, is_its_end).
    let find = |q: Vec2, used: &[bool], grid: &HashMap<(i64, i64), Vec<(usize, bool)>>| {
        let (kx, ky) = key(q);
        let mut best: Option<(f64, usize, bool)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(list) = grid.get(&(kx + dx, ky + dy)) {
                    for &(i, is_end) in list {
                        if used[i] {
                            continue;
                        }
                        let p = &open[i].points;
                        let e = if is_end { p[p.len() - 1] } else { p[0] };
                        let d = e.dist(q);
                        if d <= tol && best.is_none_or(|b| d < b.0 || (d == b.0 && i < b.1)) {
                            best = Some((d, i, is_end));
                        }
                    }
                }
            }
        }
        best.map(|b| (b.1, b.2))
    };
    for start in 0..open.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let mut pts = open[start].points.clone();
        let mut origins = vec![open[start].origin.clone()];
        // Forward.
        while let Some((i, is_end)) = find(pts[pts.len() - 1], &used, &grid) {
            used[i] = true;
            let mut add = open[i].points.clone();
            if is_end {
                add.reverse();
            }
            pts.extend_from_slice(&add[1..]);
            origins.push(open[i].origin.clone());
        }
        let closed = pts.len() > 2 && pts[0].dist(pts[pts.len() - 1]) <= tol;
        if !closed {
            // Backward from the start.
            while let Some((i, is_end)) = find(pts[0], &used, &grid) {
                used[i] = true;
                let mut add = open[i].points.clone();
                if !is_end {
                    add.reverse();
                }
                add.pop();
                add.extend_from_slice(&pts);
                pts = add;
                origins.insert(0, open[i].origin.clone());
            }
        }
        let closed = pts.len() > 2 && pts[0].dist(pts[pts.len() - 1]) <= tol;
        if closed {
            pts.pop();
        }
        chains.push(Chain {
            points: pts,
            origins,
            closed,
        });
    }
    chains
}

/// Bridges the smallest gaps first, up to `max_gap`, between open chains' ends (a chain's
/// own two ends included).
fn bridge(chains: &mut Vec<Chain>, max_gap: f64) {
    loop {
        let idx: Vec<usize> = (0..chains.len()).filter(|&i| !chains[i].closed).collect();
        let mut best: Option<(f64, usize, bool, usize, bool)> = None;
        for (ai, &a) in idx.iter().enumerate() {
            let pa = &chains[a].points;
            let a_end = pa[pa.len() - 1];
            // Own ends.
            if pa.len() > 2 {
                let d = a_end.dist(pa[0]);
                if d <= max_gap && best.is_none_or(|b| d < b.0) {
                    best = Some((d, a, true, a, false));
                }
            }
            for &b in &idx[ai + 1..] {
                let pb = &chains[b].points;
                for (ea, qa) in [(false, pa[0]), (true, a_end)] {
                    for (eb, qb) in [(false, pb[0]), (true, pb[pb.len() - 1])] {
                        let d = qa.dist(qb);
                        if d <= max_gap && best.is_none_or(|x| d < x.0) {
                            best = Some((d, a, ea, b, eb));
                        }
                    }
                }
            }
        }
        let Some((_, a, ea, b, eb)) = best else {
            return;
        };
        if a == b {
            chains[a].closed = true;
            continue;
        }
        let cb = chains.remove(b);
        let ca = &mut chains[if b < a { a - 1 } else { a }];
        // Orient so that a's end meets b's start.
        if !ea {
            ca.points.reverse();
            ca.origins.reverse();
        }
        let mut bp = cb.points;
        let mut bo = cb.origins;
        if eb {
            bp.reverse();
            bo.reverse();
        }
        ca.points.extend(bp);
        ca.origins.extend(bo);
        let n = ca.points.len();
        if n > 2 && ca.points[0].dist(ca.points[n - 1]) < 1e-12 {
            ca.points.pop();
            ca.closed = true;
        }
    }
}

/// Removes repeated points and spikes (a point where the contour doubles straight back).
fn clean(points: &mut Vec<Vec2>, tol: f64) {
    let mut changed = true;
    while changed && points.len() >= 3 {
        changed = false;
        let mut out: Vec<Vec2> = Vec::with_capacity(points.len());
        for &p in points.iter() {
            if out.last().is_some_and(|l: &Vec2| l.dist(p) <= tol * 1e-3) {
                changed = true;
                continue;
            }
            out.push(p);
        }
        while out.len() > 1 && out[0].dist(out[out.len() - 1]) <= tol * 1e-3 {
            out.pop();
            changed = true;
        }
        let n = out.len();
        if n >= 3 {
            let mut keep = vec![true; n];
            for i in 0..n {
                let prev = out[(i + n - 1) % n];
                let next = out[(i + 1) % n];
                let d1 = (out[i] - prev).normalized();
                let d2 = (next - out[i]).normalized();
                // Folds back on itself (turn of ~180°, collinear).
                if d1.dot(d2) < -0.999_999 && d1.cross(d2).abs() < 1e-6 {
                    keep[i] = false;
                    changed = true;
                    break;
                }
            }
            out = out
                .into_iter()
                .zip(keep)
                .filter(|(_, k)| *k)
                .map(|(p, _)| p)
                .collect();
        }
        *points = out;
    }
}

/// Pieces in, pattern out.
pub fn assemble(raw: Pieces, source: &str, opts: &LoadOptions) -> Pattern {
    let tol = opts.chain_tolerance_mm.max(1e-9);
    let (pieces, duplicates_dropped) = drop_duplicates(raw.pieces);
    let mut chains = link(pieces, tol);
    if opts.close_gaps_mm > 0.0 {
        bridge(&mut chains, opts.close_gaps_mm);
    }
    let mut issues = Vec::new();
    let mut loops: Vec<(Vec<Vec2>, String)> = Vec::new();
    let loose: Vec<(usize, Vec2, Vec2)> = chains
        .iter()
        .enumerate()
        .filter(|(_, c)| !c.closed)
        .map(|(i, c)| (i, c.points[0], c.points[c.points.len() - 1]))
        .collect();
    for (ci, c) in chains.into_iter().enumerate() {
        let origin = origin_text(&c.origins);
        if !c.closed {
            let (s, e) = (c.points[0], c.points[c.points.len() - 1]);
            // Nearest loose end of another chain.
            let mut nearest: Option<(Vec2, Vec2, f64)> = None;
            for &(_, os, oe) in loose.iter().filter(|l| l.0 != ci) {
                for mine in [s, e] {
                    for theirs in [os, oe] {
                        let d = mine.dist(theirs);
                        if nearest.is_none_or(|n| d < n.2) {
                            nearest = Some((mine, theirs, d));
                        }
                    }
                }
            }
            issues.push(ContourIssue::Open(OpenChain {
                start: s,
                end: e,
                gap_mm: s.dist(e),
                nearest,
                length_mm: crate::geom::polyline_length(&c.points),
                origin,
            }));
            continue;
        }
        let at = c.points.first().copied().unwrap_or_default();
        let mut pts = c.points;
        clean(&mut pts, tol);
        let area = signed_area(&pts);
        let perimeter: f64 = (0..pts.len())
            .map(|i| pts[i].dist(pts[(i + 1) % pts.len()]))
            .sum();
        if pts.len() >= 3 {
            if let Some(x) = polygon_self_intersection(&pts) {
                issues.push(ContourIssue::SelfIntersecting { at: x, origin });
                continue;
            }
        }
        if pts.len() < 3 || area.abs() <= 1e-9 * perimeter.max(1.0).powi(2) {
            issues.push(ContourIssue::ZeroArea { at, origin });
            continue;
        }
        loops.push((pts, origin));
    }
    // Nesting: a contour's parent is the smallest larger one containing it.
    let areas: Vec<f64> = loops.iter().map(|(p, _)| signed_area(p).abs()).collect();
    let mut order: Vec<usize> = (0..loops.len()).collect();
    order.sort_by(|&a, &b| areas[b].total_cmp(&areas[a]).then(a.cmp(&b)));
    let mut depth = vec![0usize; loops.len()];
    for (oi, &i) in order.iter().enumerate() {
        let probe = interior_probe(&loops[i].0);
        let mut parent: Option<usize> = None;
        for &j in order[..oi].iter().rev() {
            if crate::geom::point_in_polygon(probe, &loops[j].0) {
                parent = Some(j);
                break;
            }
        }
        depth[i] = parent.map_or(0, |p| depth[p] + 1);
    }
    let contours = loops
        .into_iter()
        .zip(depth)
        .map(|((mut pts, origin), d)| {
            let hole = d % 2 == 1;
            let ccw = signed_area(&pts) > 0.0;
            if ccw == hole {
                // Reverse but keep the same start point.
                pts[1..].reverse();
            }
            Contour {
                points: pts,
                hole,
                depth: d,
                origin,
            }
        })
        .collect();
    Pattern {
        source: source.to_string(),
        units: raw.units,
        contours,
        issues,
        ignored: raw.ignored,
        duplicates_dropped,
        warnings: Vec::new(),
    }
}

/// Drops every piece whose points are exactly those of an earlier one (either way round),
/// and says how many.
fn drop_duplicates(pieces: Vec<Piece>) -> (Vec<Piece>, usize) {
    let key = |p: &Piece| -> Vec<(u64, u64)> {
        let mut k: Vec<(u64, u64)> = p
            .points
            .iter()
            .map(|q| (q.x.to_bits(), q.y.to_bits()))
            .collect();
        let mut r = k.clone();
        r.reverse();
        if r < k {
            k = r;
        }
        k
    };
    let mut seen = std::collections::HashSet::new();
    let before = pieces.len();
    let kept: Vec<Piece> = pieces.into_iter().filter(|p| seen.insert(key(p))).collect();
    let dropped = before - kept.len();
    (kept, dropped)
}

/// A point strictly inside a simple polygon, near its first vertex: used to ask which
/// other contours contain it without landing on a shared boundary.
fn interior_probe(pts: &[Vec2]) -> Vec2 {
    let n = pts.len();
    let ccw = signed_area(pts) > 0.0;
    for i in 0..n {
        let a = pts[i];
        let b = pts[(i + 1) % n];
        let mid = a.lerp(b, 0.5);
        let len = a.dist(b);
        if len < 1e-9 {
            continue;
        }
        let mut inward = (b - a).perp().normalized();
        if !ccw {
            inward = -inward;
        }
        let probe = mid + inward * (len * 1e-3).min(1e-3);
        if crate::geom::point_in_polygon(probe, pts) {
            return probe;
        }
    }
    pts[0]
}
