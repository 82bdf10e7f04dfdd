//! Which walls must be cut for a placed part to come free, and where on each the knife
//! plunges.
//!
//! A wall that crosses the part's contours is split at the crossings into intervals that
//! alternate inside/outside. Every outside interval that joins a node to an inside interval
//! needs one cut: on it, outside the part (or on its contour), at least the clearance from
//! every node, within the maximum deviation of the contour, as near the optimal node
//! distance as possible, with a knife angle that clears every other wall. When no place on
//! the wall works, the cut is relocated onto the other walls of the outside node, within
//! the relocation radius; failing that it stays, marked as a problem point.

use crate::budget::{CutLimits, ErrorModel};
use crate::knife;
use crate::scorer::{Candidate, CutScorer};
use crate::settings::{CutSettings, Settings};
use scenes::geom::Vec2;
use scenes::index::{BlockIndex, PlacedPart};
use serde::{Deserialize, Serialize};

/// Why a cut is a problem point.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProblemKind {
    /// No place on the wall outside the part is far enough from every node.
    NodeZone,
    /// The wall is a double wall (two bonded foils).
    DoubleWall,
    /// No knife angle within the limit clears the other walls.
    KnifeBlocked,
    /// The only places are further than the maximum deviation from the contour.
    TooFar,
    /// Outside the node zone, but so near it that the error budget lands it inside more
    /// often than the job's share allows (the deviation limit keeps it nearer).
    NodeZoneRisk,
}

/// The rules a cut is chosen under: the settings, the error budget and this job's share of
/// it ([`crate::budget`]).
#[derive(Clone, Copy, Debug)]
pub struct Rules<'a> {
    pub cut: &'a CutSettings,
    pub model: ErrorModel,
    pub limits: CutLimits,
}

impl<'a> Rules<'a> {
    /// The rules for a job of `job_cuts` plunges.
    pub fn new(settings: &'a Settings, job_cuts: usize) -> Rules<'a> {
        let model = settings.error_model();
        Rules {
            cut: &settings.cut,
            model,
            limits: model.limits(job_cuts),
        }
    }
}

/// A cut's chances of going wrong under the error budget (closed form).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CutRisk {
    /// Of landing within the node clearance of one of its wall's nodes (or past it).
    pub node_zone: f64,
    /// Of the blade touching its nearest other wall.
    pub touch: f64,
}

/// A chosen cut.
#[derive(Clone, Debug, PartialEq)]
pub struct Cut {
    pub candidate: Candidate,
    pub knife_rad: f64,
    /// Arc length from the wall's node `a`, mm.
    pub along_mm: f64,
    pub problems: Vec<ProblemKind>,
    /// Placed by relocation onto a neighbouring wall.
    pub relocated: bool,
    /// The contour it belongs to.
    pub contour: usize,
    pub risk: CutRisk,
}

/// A wall's intervals between crossings.
#[derive(Clone, Debug)]
pub struct WallCrossing {
    pub wall: usize,
    /// Arc lengths of the crossings from node `a`, sorted.
    pub crossings: Vec<(f64, usize)>,
    pub a_inside: bool,
    pub length: f64,
}

impl WallCrossing {
    /// Whether the material at arc length `s` is inside the part.
    pub fn inside_at(&self, s: f64) -> bool {
        let passed = self.crossings.iter().filter(|(c, _)| *c < s).count();
        self.a_inside ^ (passed % 2 == 1)
    }
}

/// Point and unit tangent at arc length `s` along a polyline.
pub fn point_at(points: &[Vec2], s: f64) -> (Vec2, Vec2) {
    let mut left = s.max(0.0);
    for w in points.windows(2) {
        let l = w[0].dist(w[1]);
        if left <= l {
            let t = if l > 0.0 { left / l } else { 0.0 };
            return (w[0].lerp(w[1], t), (w[1] - w[0]).normalized());
        }
        left -= l;
    }
    let n = points.len();
    (
        points[n - 1],
        (points[n - 1] - points[n.saturating_sub(2)]).normalized(),
    )
}

/// Every wall that crosses the part's contours, with its crossings.
pub fn crossings(index: &BlockIndex, part: &PlacedPart) -> Vec<WallCrossing> {
    use std::collections::BTreeMap;
    let block = index.block();
    let mut hits: BTreeMap<usize, Vec<(f64, usize)>> = BTreeMap::new();
    index
        .walls()
        .crossings_along(&part.rings.segments, |edge, h| {
            hits.entry(h.wall)
                .or_default()
                .push((h.wall_s_mm, part.rings.segment_ring[edge]));
        });
    hits.into_iter()
        .map(|(w, mut cs)| {
            cs.sort_by(|x, y| x.0.total_cmp(&y.0));
            // A crossing exactly at a segment joint is found twice.
            cs.dedup_by(|x, y| (x.0 - y.0).abs() < 1e-9);
            let length = index.wall_length_mm(w);
            WallCrossing {
                wall: w,
                a_inside: a_inside(part, &block.walls[w].points, length, &cs),
                crossings: cs,
                length,
            }
        })
        .collect()
}

/// Whether the stretch of a wall (its `points`, `length` mm long) at its node `a` is inside
/// the part, its `crossings` with the contour known: read at the middle of the first
/// stretch between crossings that has a length, then carried back over the crossings
/// before it. A node exactly on the contour has no side of its own: read there, a wall
/// running from it into the part would count as outside after its crossing at 0.
pub fn a_inside(
    part: &PlacedPart,
    points: &[Vec2],
    length: f64,
    crossings: &[(f64, usize)],
) -> bool {
    let mut from = 0.0;
    for (k, &(s, _)) in crossings
        .iter()
        .chain(std::iter::once(&(length, 0)))
        .enumerate()
    {
        if s - from > 1e-9 {
            let (mid, _) = point_at(points, 0.5 * (from + s));
            return part.contains(mid) ^ (k % 2 == 1);
        }
        from = s;
    }
    points.first().is_some_and(|&p| part.contains(p))
}

/// An outside interval that must be cut: from the node at `node_end` (0 or the wall's
/// length) to the crossing at `cross_s`.
#[derive(Clone, Debug)]
pub struct Required {
    pub wall: usize,
    pub node: usize,
    pub node_s: f64,
    pub cross_s: f64,
    pub contour: usize,
}

pub fn required_cuts(index: &BlockIndex, x: &WallCrossing) -> Vec<Required> {
    let wall = &index.block().walls[x.wall];
    let mut out = Vec::new();
    if x.crossings.is_empty() {
        return out;
    }
    // Interval at node a: [0, first crossing]; outside when a is outside.
    let (first, c_first) = x.crossings[0];
    if !x.a_inside {
        out.push(Required {
            wall: x.wall,
            node: wall.a,
            node_s: 0.0,
            cross_s: first,
            contour: c_first,
        });
    }
    let (last, c_last) = x.crossings[x.crossings.len() - 1];
    let b_inside = x.inside_at(x.length + 1.0);
    if !b_inside {
        out.push(Required {
            wall: x.wall,
            node: wall.b,
            node_s: x.length,
            cross_s: last,
            contour: c_last,
        });
    }
    // Both ends outside with nothing inside between (the wall touches the contour twice
    // from outside, e.g. grazing a corner): no material of the part on it.
    if !x.a_inside
        && !b_inside
        && !(0..x.crossings.len().saturating_sub(1)).any(|i| {
            let mid = 0.5 * (x.crossings[i].0 + x.crossings[i + 1].0);
            x.inside_at(mid)
        })
    {
        out.clear();
    }
    out
}

/// Distance from `p` to the part's contour, mm: exact up to a little past the deviation
/// limit (the query that decides), then up to 4 × the limit + 10 mm (what a report says).
fn deviation_mm(part: &PlacedPart, p: Vec2, max_deviation_mm: f64) -> f64 {
    let near = max_deviation_mm + 0.5;
    let d = part.distance_to_contour(p, near);
    if d < near {
        d
    } else {
        part.distance_to_contour(p, max_deviation_mm * 4.0 + 10.0)
    }
}

/// The candidate at arc length `s` of `wall`, its knife fit and its risks.
fn candidate(
    index: &BlockIndex,
    part: &PlacedPart,
    rules: &Rules,
    wall: usize,
    s: f64,
) -> (Candidate, knife::KnifeFit, CutRisk) {
    let s_cfg = rules.cut;
    let w = &index.block().walls[wall];
    let (p, t) = point_at(&w.points, s);
    let node_distance = index.nearest_node(p).map_or(f64::INFINITY, |(_, d)| d);
    let deviation = deviation_mm(part, p, s_cfg.max_deviation_mm);
    let optimal = t.perp().angle();
    let margin = rules.limits.min_clearance_mm;
    // A place that already breaks the node or deviation rule is not worth an angle
    // search; its clearance square to the wall is enough to rank it.
    let ruled_out = node_distance < s_cfg.node_clearance_mm || deviation > s_cfg.max_deviation_mm;
    let fit = if ruled_out {
        let c = knife::clearance(index, s_cfg, wall, p, optimal);
        knife::KnifeFit {
            angle_rad: optimal,
            offset_rad: 0.0,
            clearance_mm: c,
            clear: c >= margin,
        }
    } else {
        knife::fit(index, s_cfg, wall, p, optimal, margin)
    };
    let nodes = index.block().nodes.as_slice();
    let risk = CutRisk {
        node_zone: rules
            .model
            .node_zone_risk(&[p.dist(nodes[w.a]), p.dist(nodes[w.b])], fit.offset_rad),
        touch: rules.model.touch_risk(fit.clearance_mm),
    };
    (
        Candidate {
            wall,
            point: p,
            tangent: t,
            node_distance_mm: node_distance,
            deviation_mm: deviation,
            angle_offset_deg: fit.offset_rad.to_degrees().abs(),
            clearance_mm: fit.clearance_mm,
            double: w.double,
            knife_rad: fit.angle_rad,
            along_mm: s,
        },
        fit,
        risk,
    )
}

fn problems_of(
    c: &Candidate,
    fit: &knife::KnifeFit,
    risk: &CutRisk,
    rules: &Rules,
) -> Vec<ProblemKind> {
    let s = rules.cut;
    let mut p = Vec::new();
    if c.node_distance_mm < s.node_clearance_mm - 1e-9 {
        p.push(ProblemKind::NodeZone);
    } else if risk.node_zone > rules.limits.node_zone_risk * (1.0 + 1e-6) {
        p.push(ProblemKind::NodeZoneRisk);
    }
    if c.deviation_mm > s.max_deviation_mm + 1e-9 {
        p.push(ProblemKind::TooFar);
    }
    if c.double {
        p.push(ProblemKind::DoubleWall);
    }
    if !fit.clear {
        p.push(ProblemKind::KnifeBlocked);
    }
    p
}

/// The cut at arc length `sa` of `wall`: place, knife angle, risks and problems.
fn cut_at(
    index: &BlockIndex,
    part: &PlacedPart,
    rules: &Rules,
    wall: usize,
    sa: f64,
    contour: usize,
    relocated: bool,
) -> Cut {
    let (c, fit, risk) = candidate(index, part, rules, wall, sa);
    let problems = problems_of(&c, &fit, &risk, rules);
    Cut {
        candidate: c,
        knife_rad: fit.angle_rad,
        along_mm: sa,
        problems,
        relocated,
        contour,
        risk,
    }
}

/// How far over the job's share a cut's risks are (0 within it): ranks places that all
/// break the budget.
fn excess_risk(c: &Cut, limits: &CutLimits) -> f64 {
    (c.risk.node_zone - limits.node_zone_risk).max(0.0)
        + (c.risk.touch - limits.touch_risk).max(0.0)
}

/// Problems other than a double wall (which is reported but may stand).
fn hard_problems(c: &Cut) -> usize {
    c.problems
        .iter()
        .filter(|p| **p != ProblemKind::DoubleWall)
        .count()
}

/// Chooses the cut for one required interval: the place nearest the node (the paper's
/// rule) whose risks stay within the job's share of the error budget, ranked by the scorer
/// among those within its resolution.
/// `thorough`: rank every candidate place with the scorer; otherwise stop at the first
/// place that breaks no rule (the placement search uses that).
pub fn choose(
    index: &BlockIndex,
    part: &PlacedPart,
    rules: &Rules,
    scorer: &dyn CutScorer,
    r: &Required,
    thorough: bool,
) -> Cut {
    let s = rules.cut;
    let dir = if r.cross_s >= r.node_s { 1.0 } else { -1.0 };
    let span = (r.cross_s - r.node_s).abs();
    let aim = rules.limits.min_node_distance_mm;
    // Whether the place at `u` from the node is further from the contour than the
    // deviation allows (the distance falls toward the crossing).
    let too_far_at = |u: f64| {
        let (p, _) = point_at(&index.block().walls[r.wall].points, r.node_s + dir * u);
        !part.near_contour(p, s.max_deviation_mm)
    };
    // Start at the budget's nearest distance, or at the nearest point to the node within
    // the deviation (bisection); then step outward toward the crossing, finely first (a
    // turned knife needs a little more room) and then in 0.25 mm steps.
    let mut start = aim.min(span);
    if too_far_at(start) {
        let (mut lo, mut hi) = (start, span);
        for _ in 0..14 {
            let mid = 0.5 * (lo + hi);
            if too_far_at(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        start = hi;
    }
    let mut us: Vec<f64> = Vec::new();
    for extra in [0.0, 0.05, 0.1, 0.2] {
        if start + extra <= span + 1e-9 {
            us.push(start + extra);
        }
    }
    let mut u = start + 0.45;
    while u <= span + 1e-9 && us.len() < 18 {
        us.push(u);
        u += 0.25;
    }
    us.push(span);
    if aim > span {
        us.push(s.node_clearance_mm.min(span));
    }
    // Hard rules first (fewest problems, then the least risk over the budget), then the
    // scorer. `us` always holds the crossing.
    let place = |u: f64| {
        let cut = cut_at(
            index,
            part,
            rules,
            r.wall,
            r.node_s + dir * u,
            r.contour,
            false,
        );
        (hard_problems(&cut), scorer.score(&cut.candidate), cut)
    };
    if thorough && scorer.resolution() > 0.0 {
        let placed: Vec<(usize, f64, Cut)> = us.iter().map(|&u| place(u)).collect();
        if let Some(best) = pick_within(placed, scorer.resolution(), aim, &rules.limits) {
            return best;
        }
    }
    let rank = |p: &(usize, f64, Cut)| (p.0, excess_risk(&p.2, &rules.limits), p.1);
    let mut best = place(us[0]);
    for &u in &us[1..] {
        if best.0 == 0 && !thorough {
            break;
        }
        let next = place(u);
        if rank(&next).partial_cmp(&rank(&best)) == Some(std::cmp::Ordering::Less) {
            best = next;
        }
    }
    best.2
}

/// Of `placed` (each: hard problems, score, the cut), the fewest hard problems and of
/// those the least risk over the budget, then the places whose score is within
/// `resolution` (relative) of the best: of those, the one nearest the node distance
/// `opt_mm` (the paper's rule), ties by score. With no finite score among them, the first.
/// `None` only when `placed` is empty.
fn pick_within(
    placed: Vec<(usize, f64, Cut)>,
    resolution: f64,
    opt_mm: f64,
    limits: &CutLimits,
) -> Option<Cut> {
    let hard = placed.iter().map(|p| p.0).min()?;
    let least_excess = placed
        .iter()
        .filter(|p| p.0 == hard)
        .map(|p| excess_risk(&p.2, limits))
        .fold(f64::INFINITY, f64::min);
    let placed: Vec<(usize, f64, Cut)> = placed
        .into_iter()
        .filter(|p| p.0 == hard && excess_risk(&p.2, limits) <= least_excess + 1e-12)
        .collect();
    let best = placed
        .iter()
        .filter(|p| p.0 == hard && p.1.is_finite())
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min);
    let mut fewest = placed.into_iter().filter(|p| p.0 == hard);
    if !best.is_finite() {
        return fewest.next().map(|p| p.2);
    }
    let limit = best + resolution * best.abs();
    fewest
        .filter(|p| p.1 <= limit)
        .min_by(|a, b| {
            let off = |p: &(usize, f64, Cut)| (p.2.candidate.node_distance_mm - opt_mm).abs();
            off(a).total_cmp(&off(b)).then(a.1.total_cmp(&b.1))
        })
        .map(|p| p.2)
}

/// Tries to sever the connection at the outside node of `r` instead: cut the node's other
/// walls that lie wholly outside the part, near the node, so the node rides along with the
/// part. Each such cut must be free of problems (or only on a double wall, when `original`
/// has a worse problem), outside the part and within the relocation radius of `original`.
#[allow(clippy::too_many_arguments)]
pub fn relocate(
    index: &BlockIndex,
    part: &PlacedPart,
    rules: &Rules,
    scorer: &dyn CutScorer,
    r: &Required,
    original: &Cut,
    crossing_walls: &std::collections::BTreeSet<usize>,
    thorough: bool,
) -> Option<Vec<Cut>> {
    let block = index.block();
    let s = rules.cut;
    let node = r.node;
    let hard_original = original
        .problems
        .iter()
        .any(|p| *p != ProblemKind::DoubleWall);
    let mut cuts = Vec::new();
    for &wi in index.walls_at(node) {
        let w = &block.walls[wi];
        if wi == r.wall {
            continue;
        }
        // A wall at the node that also crosses the contour rides along with the node (its
        // far end has its own required cut); only wholly outside walls are cut.
        if crossing_walls.contains(&wi) {
            continue;
        }
        let len = index.wall_length_mm(wi);
        let from_a = w.a == node;
        let opt = rules.limits.min_node_distance_mm;
        // Every acceptable place (the first alone unless ranking thoroughly): hard
        // problems 0, score, the cut.
        let mut acceptable_places: Vec<(usize, f64, Cut)> = Vec::new();
        let mut u = opt;
        while u < len * 0.5 && u <= opt + 2.0 {
            let sa = if from_a { u } else { len - u };
            // What rules a place out without a knife fit: too far from the original, from
            // the contour, inside the part, or a double wall where that is not accepted
            // (the same tests as below, the cheap ones first).
            let (p, _) = point_at(&w.points, sa);
            if p.dist(original.candidate.point) > s.relocation_radius_mm
                || (w.double && !hard_original)
                || !part.near_contour(p, s.max_deviation_mm + 1e-9)
                || part.contains(p)
            {
                u += 0.25;
                continue;
            }
            let cut = cut_at(index, part, rules, wi, sa, r.contour, true);
            let far = cut.candidate.point.dist(original.candidate.point) > s.relocation_radius_mm;
            // A double wall is acceptable in place of a hard problem, not of a double.
            let acceptable = cut
                .problems
                .iter()
                .all(|p| *p == ProblemKind::DoubleWall && hard_original);
            if acceptable && !far && !part.contains(cut.candidate.point) {
                acceptable_places.push((0, scorer.score(&cut.candidate), cut));
                if !thorough {
                    break;
                }
            }
            u += 0.25;
        }
        let best = if thorough && scorer.resolution() > 0.0 {
            pick_within(acceptable_places, scorer.resolution(), opt, &rules.limits)
        } else {
            // The least score, the first of equals.
            acceptable_places
                .into_iter()
                .reduce(|best, next| if next.1 < best.1 { next } else { best })
                .map(|p| p.2)
        };
        cuts.push(best?);
    }
    (!cuts.is_empty()).then_some(cuts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cut_at_distance(node_distance_mm: f64) -> Cut {
        Cut {
            candidate: Candidate {
                wall: 0,
                point: Vec2::ZERO,
                tangent: Vec2::new(1.0, 0.0),
                node_distance_mm,
                deviation_mm: 0.0,
                angle_offset_deg: 0.0,
                clearance_mm: 1.0,
                double: false,
                knife_rad: 0.0,
                along_mm: node_distance_mm,
            },
            knife_rad: 0.0,
            along_mm: node_distance_mm,
            problems: Vec::new(),
            relocated: false,
            contour: 0,
            risk: CutRisk::default(),
        }
    }

    #[test]
    fn places_the_scorer_cannot_tell_apart_go_to_the_one_nearest_the_optimal_node_distance() {
        let places = |scores: &[(usize, f64, f64)]| -> Vec<(usize, f64, Cut)> {
            scores
                .iter()
                .map(|&(hard, score, d)| (hard, score, cut_at_distance(d)))
                .collect()
        };
        let picked = |scores: &[(usize, f64, f64)], resolution: f64| {
            let limits = CutLimits {
                node_zone_risk: 1e-4,
                touch_risk: 1e-4,
                min_node_distance_mm: 0.75,
                min_clearance_mm: 0.2,
            };
            pick_within(places(scores), resolution, 0.75, &limits)
                .map(|c| c.candidate.node_distance_mm)
        };
        // Within 10 % of the least damage (0.043): the place nearest 0.75 mm.
        let square = [
            (0, 0.048, 0.5),
            (0, 0.046, 1.0),
            (0, 0.043, 2.5),
            (0, 0.043, 5.0),
        ];
        assert_eq!(picked(&square, 0.1), Some(1.0));
        // Every difference counts: the least damage.
        assert_eq!(picked(&square, 0.0), Some(2.5));
        // A turned cut's 2× is evidence: the least damage.
        let turned = [(0, 0.203, 0.75), (0, 0.275, 2.5), (0, 0.095, 4.0)];
        assert_eq!(picked(&turned, 0.1), Some(4.0));
        // Hard problems first, whatever the score.
        let hard = [(1, 0.01, 0.75), (0, 0.5, 3.0)];
        assert_eq!(picked(&hard, 0.1), Some(3.0));
        // Nothing simulated: the first place; no place: none.
        assert_eq!(
            picked(&[(0, f64::NAN, 0.75), (0, f64::NAN, 1.0)], 0.1),
            Some(0.75)
        );
        assert_eq!(picked(&[], 0.1), None);
    }
}
