//! The placement search: rotations (the paper's heuristic ones and an even sweep) and
//! translations from the block's lower-left corner over one lattice period, refined around
//! the best, under an explicit lexicographic objective.

use crate::cuts::{self, Cut, ProblemKind, Required};
use crate::scorer::CutScorer;
use crate::separation;
use crate::settings::Settings;
use scenes::geom::{bounding_box, Vec2};
use scenes::index::{BlockIndex, PlacedPart};
use scenes::pattern::{Contour, Pattern};
use serde::Serialize;
use std::collections::BTreeSet;

/// The objective's terms, compared in this order (smaller is better).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Objective {
    pub problem_points: usize,
    pub double_walls_cut: usize,
    /// Largest distance of a cut from the drawn contour, mm.
    pub max_deviation_mm: f64,
    /// Mean |node distance − optimum| over the cuts, mm.
    pub mean_node_error_mm: f64,
    /// Block area from its lower-left corner to the part's far corner, mm².
    pub material_mm2: f64,
}

impl Objective {
    /// Lexicographic key; deviations compared to 0.1 mm and node errors to 0.01 mm, so
    /// that noise in a later term cannot hide a real gain in an earlier one.
    fn key(&self) -> (usize, usize, i64, i64, i64) {
        (
            self.problem_points,
            self.double_walls_cut,
            (self.max_deviation_mm * 10.0).round() as i64,
            (self.mean_node_error_mm * 100.0).round() as i64,
            self.material_mm2.round() as i64,
        )
    }
}

/// One evaluated placement.
pub struct Evaluation {
    pub angle_rad: f64,
    pub translation: Vec2,
    pub part: PlacedPart,
    pub cuts: Vec<Cut>,
    pub objective: Objective,
    pub attached: Option<separation::Attachment>,
}

/// An objective key with the placement it belongs to.
type Scored = ((usize, usize, i64, i64, i64), f64, Vec2);

pub struct Search<'a> {
    pub index: &'a BlockIndex<'a>,
    pub pattern: &'a Pattern,
    pub settings: &'a Settings,
    /// Ranks cut places during the search.
    pub scorer: &'a dyn CutScorer,
    /// Ranks the final placement's cut places (the same as `scorer` unless that one is
    /// too expensive for the search).
    pub final_scorer: &'a dyn CutScorer,
    pub evaluations: usize,
    /// While searching: give up on a placement once its problem points and double walls
    /// (which only grow as cuts are added) exceed these.
    pub bound: Option<(usize, usize)>,
}

fn rotate_contours(p: &Pattern, angle: f64) -> Vec<Contour> {
    p.contours
        .iter()
        .map(|c| Contour {
            points: c.points.iter().map(|q| q.rotated(angle)).collect(),
            ..c.clone()
        })
        .collect()
}

/// The direction of the outer contour's longest straight run, if it has one of at least
/// a cell's length.
pub fn longest_straight(p: &Pattern, min_len: f64) -> Option<f64> {
    let mut best: Option<(f64, f64)> = None;
    for c in p.outers() {
        let n = c.points.len();
        for i in 0..n {
            let (a, b) = (c.points[i], c.points[(i + 1) % n]);
            let l = a.dist(b);
            if l >= min_len && best.is_none_or(|(bl, _)| l > bl) {
                best = Some((l, (b - a).angle()));
            }
        }
    }
    best.map(|(_, a)| a)
}

impl<'a> Search<'a> {
    fn margin(&self) -> f64 {
        self.settings.cut.max_deviation_mm + 1.0
    }

    /// Whether the placed part (with the deviation band) lies inside the block outline.
    pub fn fits(&self, contours: &[Contour]) -> bool {
        let outline = self.index.outline();
        let margin = self.margin();
        // Points well inside the outline's safe box need no query.
        let safe = self.index.outline_inner_box().map(|(lo, hi)| {
            (
                lo + Vec2::new(margin, margin),
                hi - Vec2::new(margin, margin),
            )
        });
        contours.iter().filter(|c| !c.hole).all(|c| {
            c.points.iter().all(|p| {
                safe.is_some_and(|(lo, hi)| p.x > lo.x && p.x < hi.x && p.y > lo.y && p.y < hi.y)
                    || (outline.contains(*p) && outline.distance(*p, margin) >= margin)
            })
        })
    }

    /// Evaluates the part turned by `angle` and moved by `t`; `None` when it does not fit.
    pub fn evaluate(&mut self, angle: f64, t: Vec2, thorough: bool) -> Option<Evaluation> {
        let contours: Vec<Contour> = rotate_contours(self.pattern, angle)
            .into_iter()
            .map(|c| Contour {
                points: c.points.iter().map(|q| *q + t).collect(),
                ..c
            })
            .collect();
        if !self.fits(&contours) {
            return None;
        }
        let part = PlacedPart::new(contours);
        if !self.index.clear_of_unknown(&part, self.margin()) {
            return None;
        }
        self.evaluations += 1;
        let s = &self.settings.cut;
        let crossings = cuts::crossings(self.index, &part);
        let crossing_walls: BTreeSet<usize> = crossings.iter().map(|x| x.wall).collect();
        let required: Vec<Required> = crossings
            .iter()
            .flat_map(|x| cuts::required_cuts(self.index, x))
            .collect();
        let mut chosen: Vec<Cut> = Vec::with_capacity(required.len());
        let (mut hard, mut doubles) = (0usize, 0usize);
        for r in &required {
            let scorer = if thorough {
                self.final_scorer
            } else {
                self.scorer
            };
            let c = cuts::choose(self.index, &part, s, scorer, r, thorough);
            let added: Vec<Cut> = if c.problems.is_empty() {
                vec![c]
            } else {
                match cuts::relocate(
                    self.index,
                    &part,
                    s,
                    scorer,
                    r,
                    &c,
                    &crossing_walls,
                    thorough,
                ) {
                    Some(moved) => moved,
                    None => vec![c],
                }
            };
            for c in &added {
                hard += usize::from(c.problems.iter().any(|p| *p != ProblemKind::DoubleWall));
                doubles += usize::from(c.candidate.double);
            }
            chosen.extend(added);
            if let (false, Some(b)) = (thorough, self.bound) {
                if (hard, doubles) > b {
                    return None;
                }
            }
        }
        // The same relocated cut can serve two required intervals at one node.
        chosen.sort_by(|a, b| {
            (a.candidate.wall, a.along_mm)
                .partial_cmp(&(b.candidate.wall, b.along_mm))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        chosen.dedup_by(|a, b| {
            a.candidate.wall == b.candidate.wall && (a.along_mm - b.along_mm).abs() < 1e-6
        });
        let opt = s.optimal_node_distance_mm();
        let problem_points = chosen
            .iter()
            .filter(|c| c.problems.iter().any(|p| *p != ProblemKind::DoubleWall))
            .count();
        let double_walls_cut = chosen.iter().filter(|c| c.candidate.double).count();
        let max_dev = chosen
            .iter()
            .map(|c| c.candidate.deviation_mm)
            .fold(0.0, f64::max);
        let node_err = if chosen.is_empty() {
            0.0
        } else {
            chosen
                .iter()
                .map(|c| (c.candidate.node_distance_mm - opt).abs())
                .sum::<f64>()
                / chosen.len() as f64
        };
        let lo = bounding_box(self.index.block().outline.iter().copied())
            .map(|b| b.0)
            .unwrap_or_default();
        let hi = part
            .contours
            .iter()
            .flat_map(|c| c.points.iter().copied())
            .fold(lo, |m, p| Vec2::new(m.x.max(p.x), m.y.max(p.y)));
        // The search trusts the cut rules; the final, thorough evaluation checks on the wall
        // graph that the part comes free.
        let attached = if !thorough {
            None
        } else {
            separation::attachment(
                self.index.block(),
                &part,
                &crossings,
                &chosen
                    .iter()
                    .map(|c| (c.candidate.wall, c.along_mm))
                    .collect::<Vec<_>>(),
                s.max_deviation_mm,
            )
        };
        Some(Evaluation {
            angle_rad: angle,
            translation: t,
            objective: Objective {
                problem_points: problem_points + usize::from(attached.is_some()),
                double_walls_cut,
                max_deviation_mm: max_dev,
                mean_node_error_mm: node_err,
                material_mm2: (hi.x - lo.x) * (hi.y - lo.y),
            },
            part,
            cuts: chosen,
            attached,
        })
    }

    /// The candidate rotations: the longest straight side along L (both ways) and across
    /// it, then an even sweep.
    fn rotations(&self) -> Vec<f64> {
        let mut out = vec![0.0];
        if self.settings.search.rotate {
            if let Some(dir) = longest_straight(self.pattern, self.index.block().cell_mm) {
                let l = self.index.block().ribbon_deg.to_radians();
                for extra in [
                    0.0,
                    std::f64::consts::PI,
                    std::f64::consts::FRAC_PI_2,
                    -std::f64::consts::FRAC_PI_2,
                ] {
                    out.push(l - dir + extra);
                }
            }
            let n = self.settings.search.rotations;
            for i in 1..n {
                out.push(std::f64::consts::TAU * i as f64 / n as f64);
            }
        }
        let mut folded: Vec<f64> = out
            .into_iter()
            .map(|a| a.rem_euclid(std::f64::consts::TAU))
            .collect();
        folded.sort_by(f64::total_cmp);
        folded.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
        folded
    }

    /// Translation that puts the turned part's lower-left corner at the block's lower-left
    /// corner plus the margin.
    fn corner(&self, angle: f64) -> Vec2 {
        let pts = rotate_contours(self.pattern, angle);
        let (plo, _) =
            bounding_box(pts.iter().flat_map(|c| c.points.iter().copied())).unwrap_or_default();
        let (blo, _) = bounding_box(self.index.block().outline.iter().copied()).unwrap_or_default();
        blo + Vec2::new(self.margin(), self.margin()) - plo
    }

    /// Placements that put the part's longest straight side on a clean straight edge of
    /// the block (the deviation margin inside it), starting at the edge's first corner:
    /// (angle, translation, along-edge axis, inward axis).
    pub fn clean_edge_frames(&self) -> Vec<(f64, Vec2, Vec2, Vec2)> {
        let block = self.index.block();
        let Some(side) = longest_straight(self.pattern, block.cell_mm) else {
            return Vec::new();
        };
        if !self.settings.search.rotate {
            return Vec::new();
        }
        let outline = &block.outline;
        let ccw = scenes::geom::signed_area(outline) > 0.0;
        let m = self.margin();
        let mut out = Vec::new();
        for &e in &block.clean_edges {
            let (a, b) = (outline[e % outline.len()], outline[(e + 1) % outline.len()]);
            let edge = (b - a).normalized();
            let inward = if ccw { edge.perp() } else { -edge.perp() };
            // Start from the end nearer the block's lower-left corner (least material). An
            // edge that starts at that corner is already covered by the corner frames.
            let lo = bounding_box(outline.iter().copied()).map_or(a, |(l, _)| l);
            let (a, dir) = if a.dist(lo) <= b.dist(lo) {
                (a, edge)
            } else {
                (b, -edge)
            };
            if a.dist(lo) < 1.0 {
                continue;
            }
            for flip in [0.0, std::f64::consts::PI] {
                let angle = (dir.angle() - side + flip).rem_euclid(std::f64::consts::TAU);
                let pts: Vec<Vec2> = self
                    .pattern
                    .outers()
                    .flat_map(|c| c.points.iter().map(move |p| p.rotated(angle)))
                    .collect();
                let Some(n_min) = pts.iter().map(|p| p.dot(inward)).reduce(f64::min) else {
                    continue;
                };
                let Some(u_min) = pts.iter().map(|p| p.dot(dir)).reduce(f64::min) else {
                    continue;
                };
                let t = inward * (a.dot(inward) + m - n_min) + dir * (a.dot(dir) + m - u_min);
                out.push((angle, t, dir, inward));
            }
        }
        out
    }

    /// Evaluates under the current bound; returns the objective key if not pruned.
    fn probe(
        &mut self,
        angle: f64,
        t: Vec2,
        best: &mut Option<Scored>,
    ) -> Option<(usize, usize, i64, i64, i64)> {
        self.bound = best.as_ref().map(|b| (b.0 .0, b.0 .1));
        let e = self.evaluate(angle, t, false)?;
        let key = e.objective.key();
        if best.as_ref().is_none_or(|b| key < b.0) {
            *best = Some((key, angle, t));
        }
        Some(key)
    }

    /// The best placement found, or `None` when the part fits nowhere.
    pub fn run(&mut self) -> Option<Evaluation> {
        let a = self.index.block().cell_mm;
        let t0 = 60f64.to_radians();
        let period = Vec2::new(2.0 * a * (1.0 + t0.cos()), 2.0 * a * t0.sin());
        let k = self.settings.search.shifts.max(1);
        let mut best = None;
        let mut pool: Vec<Scored> = Vec::new();
        // Start frames: (angle, translation, shift axes). From the block's lower-left
        // corner at every candidate rotation, and with the part's longest straight side
        // on each clean straight edge of the block.
        let mut frames: Vec<(f64, Vec2, Vec2, Vec2)> = self
            .rotations()
            .into_iter()
            .map(|angle| {
                (
                    angle,
                    self.corner(angle),
                    Vec2::new(1.0, 0.0),
                    Vec2::new(0.0, 1.0),
                )
            })
            .collect();
        frames.extend(self.clean_edge_frames());
        for (angle, c, u, v) in frames {
            for i in 0..k {
                for j in 0..k {
                    let t = c
                        + u * (period.x * i as f64 / k as f64)
                        + v * (period.y * j as f64 / k as f64);
                    if let Some(key) = self.probe(angle, t, &mut best) {
                        pool.push((key, angle, t));
                    }
                }
            }
        }
        // Nothing fits near the corners (a ragged or notched outline, unknown regions of a
        // scanned map): look over the whole block on the same grid.
        if pool.is_empty() {
            let (blo, bhi) =
                bounding_box(self.index.block().outline.iter().copied()).unwrap_or_default();
            let span = bhi - blo;
            let step = period * (1.0 / k as f64);
            let (nx, ny) = (
                (span.x / step.x).ceil() as usize,
                (span.y / step.y).ceil() as usize,
            );
            for angle in self.rotations() {
                let c = self.corner(angle);
                for i in 0..nx {
                    for j in 0..ny {
                        let t = c + Vec2::new(step.x * i as f64, step.y * j as f64);
                        if let Some(key) = self.probe(angle, t, &mut best) {
                            pool.push((key, angle, t));
                        }
                    }
                }
            }
        }
        // Refine around the three best: translations by half a grid step, then a quarter;
        // the angle by 2°, then 1°.
        pool.sort_by_key(|x| x.0);
        pool.truncate(3);
        for (_, a0, t0) in pool {
            let (mut a_c, mut t_c) = (a0, t0);
            let mut step = Vec2::new(period.x / k as f64 / 2.0, period.y / k as f64 / 2.0);
            let mut da = if self.settings.search.rotate {
                2f64.to_radians()
            } else {
                0.0
            };
            for _ in 0..self.settings.search.refine_rounds {
                let mut moves: Vec<(f64, Vec2)> = Vec::new();
                for dx in [-1.0, 0.0, 1.0] {
                    for dy in [-1.0, 0.0, 1.0] {
                        if dx != 0.0 || dy != 0.0 {
                            moves.push((a_c, t_c + Vec2::new(dx * step.x, dy * step.y)));
                        }
                    }
                }
                if da > 0.0 {
                    moves.push((a_c + da, t_c));
                    moves.push((a_c - da, t_c));
                }
                for (a1, t1) in moves {
                    let before = best.as_ref().map(|b| b.0);
                    self.probe(a1, t1, &mut best);
                    if best.as_ref().map(|b| b.0) != before {
                        if let Some(b) = best.as_ref() {
                            (a_c, t_c) = (b.1, b.2);
                        }
                    }
                }
                step = step * 0.5;
                da *= 0.5;
            }
        }
        self.bound = None;
        let b = best?;
        self.evaluate(b.1, b.2, true)
    }
}
