//! The placement search, under an explicit lexicographic objective, in stages:
//!
//! 1. **corner**: the paper's heuristic rotations (the longest straight side along L, both
//!    ways, and across it) and an even sweep, each from the block's lower-left corner over
//!    one lattice period, and with the longest side on each clean straight edge;
//! 2. **refine**: a descent from each of the `search.refine_starts` best, moving to the
//!    best neighbour better than where it stands and halving the steps when none is (half
//!    a grid step and 2° first);
//! 3. **block**, only when the corner leaves problems: placements over the whole block
//!    (a Halton sequence over the rotations and every translation that fits), then the
//!    best of them refined.
//!
//! Most placements cost little: each is given up as soon as its problem points and
//! double-wall cuts pass the best so far by more than `search.block_slack` double-wall
//! cuts (a descent's neighbours: as soon as they pass where it stands), and the cuts likely
//! to be problems (double walls, too little room from the node) are chosen first. The
//! slack keeps near-best placements of other rotations and places as starts: pruned on the
//! best alone, the starts were the chain of improvements that led to it, all in one spot.
//!
//! It stops after the first stage (a search and its refinement) whose best is clean (0
//! problem points, 0 double-wall cuts; of clean placements the least material wins, which
//! is the one nearest the corner), or
//! when the time budget (`search.time_budget_s`) is spent. Placements are evaluated in
//! parallel in fixed batches, the bound that prunes updated between batches, so the result
//! does not depend on the number of threads.

use crate::cuts::{self, Cut, ProblemKind, Required, Rules};
use crate::plan::{SearchRecord, StageRecord};
use crate::scorer::CutScorer;
use crate::separation;
use crate::settings::Settings;
use rayon::prelude::*;
use scenes::geom::{bounding_box, Vec2};
use scenes::index::{BlockIndex, PlacedPart, Rings};
use scenes::pattern::{Contour, Pattern};
use serde::Serialize;
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The objective's terms, compared in this order (smaller is better).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Objective {
    /// Problem points other than double-wall cuts (node zone, node-zone risk, knife
    /// blocked, too far, the part still attached).
    pub problem_points: usize,
    /// Cuts on double walls (each also a problem point of the plan).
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
    fn key(&self) -> Key {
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
    /// The plunges the error budget was shared over.
    pub job_cuts: usize,
}

/// The objective as a lexicographic key.
type Key = (usize, usize, i64, i64, i64);

/// An objective key with the placement it belongs to.
type Scored = (Key, f64, Vec2);

/// Placements evaluated together; the pruning bound is updated between batches.
const BATCH: usize = 16;

pub struct Search<'a> {
    pub index: &'a BlockIndex<'a>,
    pub pattern: &'a Pattern,
    pub settings: &'a Settings,
    /// Ranks cut places during the search.
    pub scorer: &'a dyn CutScorer,
    /// Ranks the final placement's cut places (the same as `scorer` unless that one is
    /// too expensive for the search).
    pub final_scorer: &'a dyn CutScorer,
    /// Placements fully evaluated so far.
    pub evaluations: AtomicUsize,
    /// Placements given up early (worse than the best so far) among the evaluations.
    pub given_up: AtomicUsize,
    /// The part's contours in its own frame, indexed once: every placement shares it.
    shape: Rings,
}

impl<'a> Search<'a> {
    pub fn new(
        index: &'a BlockIndex<'a>,
        pattern: &'a Pattern,
        settings: &'a Settings,
        scorer: &'a dyn CutScorer,
        final_scorer: &'a dyn CutScorer,
    ) -> Self {
        Search {
            index,
            pattern,
            settings,
            scorer,
            final_scorer,
            evaluations: AtomicUsize::new(0),
            given_up: AtomicUsize::new(0),
            shape: Rings::new(
                &pattern
                    .contours
                    .iter()
                    .map(|c| c.points.clone())
                    .collect::<Vec<_>>(),
            ),
        }
    }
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

/// The part turned by `angle` and moved by `t`.
fn placed_contours(p: &Pattern, angle: f64, t: Vec2) -> Vec<Contour> {
    rotate_contours(p, angle)
        .into_iter()
        .map(|c| Contour {
            points: c.points.iter().map(|q| *q + t).collect(),
            ..c
        })
        .collect()
}

/// The `i`-th point of the Halton sequence in base `b` (in [0, 1)).
fn halton(mut i: usize, b: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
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

    /// The part placed at `angle`, `t`, when it fits the block clear of unknown regions.
    fn place(&self, angle: f64, t: Vec2) -> Option<PlacedPart> {
        let contours = placed_contours(self.pattern, angle, t);
        if !self.fits(&contours) {
            return None;
        }
        let part = PlacedPart::moved(&self.shape, contours, angle, t);
        self.index
            .clear_of_unknown(&part, self.margin())
            .then_some(part)
    }

    /// Evaluates the part turned by `angle` and moved by `t`; `None` when it does not fit,
    /// or when its problem points and double-wall cuts (which only grow as cuts are added)
    /// pass `bound`. The error budget is shared over `job_cuts` plunges (by default the
    /// walls it must cut).
    pub fn evaluate(
        &self,
        angle: f64,
        t: Vec2,
        thorough: bool,
        bound: Option<(usize, usize)>,
        job_cuts: Option<usize>,
    ) -> Option<Evaluation> {
        let part = self.place(angle, t)?;
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        let crossings = cuts::crossings(self.index, &part);
        let crossing_walls: BTreeSet<usize> = crossings.iter().map(|x| x.wall).collect();
        let mut required: Vec<Required> = crossings
            .iter()
            .flat_map(|x| cuts::required_cuts(self.index, x))
            .collect();
        let rules_job = job_cuts.unwrap_or(required.len());
        let rules = Rules::new(self.settings, rules_job);
        if !thorough && bound.is_some() {
            // The likely problems first (double walls, too little room from the node), so
            // that a placement worse than the bound is given up after a few cuts. The
            // cuts are sorted by wall below, so the order changes nothing else.
            let walls = &self.index.block().walls;
            let aim = rules.limits.min_node_distance_mm;
            required.sort_by_key(|r| !(walls[r.wall].double || (r.cross_s - r.node_s).abs() < aim));
        }
        let mut chosen: Vec<Cut> = Vec::with_capacity(required.len());
        let (mut hard, mut doubles) = (0usize, 0usize);
        let scorer = if thorough {
            self.final_scorer
        } else {
            self.scorer
        };
        for r in &required {
            let c = cuts::choose(self.index, &part, &rules, scorer, r, thorough);
            let added: Vec<Cut> = if c.problems.is_empty() {
                vec![c]
            } else {
                match cuts::relocate(
                    self.index,
                    &part,
                    &rules,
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
            if let (false, Some(b)) = (thorough, bound) {
                if (hard, doubles) > b {
                    self.given_up.fetch_add(1, Ordering::Relaxed);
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
        let aim = rules.limits.min_node_distance_mm;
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
                .map(|c| (c.candidate.node_distance_mm - aim).abs())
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
                self.settings.cut.max_deviation_mm,
            )
        };
        Some(Evaluation {
            job_cuts: rules_job,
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
    /// it, then an even sweep of `n`.
    fn rotations(&self, n: usize) -> Vec<f64> {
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

    /// The turned part's bounding box.
    fn turned_box(&self, angle: f64) -> (Vec2, Vec2) {
        let pts = rotate_contours(self.pattern, angle);
        bounding_box(pts.iter().flat_map(|c| c.points.iter().copied())).unwrap_or_default()
    }

    /// Translation that puts the turned part's lower-left corner at the block's lower-left
    /// corner plus the margin.
    fn corner(&self, angle: f64) -> Vec2 {
        let (plo, _) = self.turned_box(angle);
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

    /// The objective keys of `placements`, evaluated in parallel; `None` for one that does
    /// not fit or whose problems pass `bound`.
    fn keys(&self, placements: &[(f64, Vec2)], bound: Option<(usize, usize)>) -> Vec<Option<Key>> {
        placements
            .par_iter()
            .map(|&(a, t)| {
                self.evaluate(a, t, false, bound, None)
                    .map(|e| e.objective.key())
            })
            .collect()
    }

    /// Evaluates `placements` in batches, in parallel, pruning on the best so far; adds
    /// every one not pruned to `pool` and keeps `best`. Stops between batches when the
    /// clock passes `deadline`; returns whether it got through all of them.
    fn probe_all(
        &self,
        placements: &[(f64, Vec2)],
        best: &mut Option<Scored>,
        pool: &mut Vec<Scored>,
        deadline: Instant,
        slack: usize,
    ) -> bool {
        for batch in placements.chunks(BATCH) {
            if Instant::now() > deadline {
                return false;
            }
            let bound = best.as_ref().map(|b| (b.0 .0, b.0 .1 + slack));
            let keys = self.keys(batch, bound);
            for (key, &(a, t)) in keys.into_iter().zip(batch) {
                let Some(key) = key else { continue };
                if best.as_ref().is_none_or(|b| key < b.0) {
                    *best = Some((key, a, t));
                }
                pool.push((key, a, t));
            }
        }
        true
    }

    /// Refines around the `search.refine_starts` best of `pool`, each start a descent of
    /// its own: from the start, the eight translations by the step and the two turns by
    /// the angle step; the best of them better than where the descent stands becomes its
    /// centre (the same steps tried again from there), and without one the steps halve,
    /// `search.refine_rounds` times (half a grid step and 2° first). A start's neighbours
    /// are bounded by where it stands, not by the best so far, so a descent that will not
    /// beat the best still moves. Returns whether it finished before `deadline`.
    fn refine(
        &self,
        pool: &mut Vec<Scored>,
        best: &mut Option<Scored>,
        step0: Vec2,
        deadline: Instant,
    ) -> bool {
        pool.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        pool.dedup_by(|a, b| a.0 == b.0 && a.1 == b.1 && a.2 == b.2);
        let starts: Vec<Scored> = pool
            .iter()
            .take(self.settings.search.refine_starts)
            .cloned()
            .collect();
        // A descent moves at most this many times per halving of its steps.
        const MOVES_PER_ROUND: usize = 6;
        for (k0, a0, t0) in starts {
            let (mut here, mut a_c, mut t_c) = (k0, a0, t0);
            let mut step = step0 * 0.5;
            let mut da = if self.settings.search.rotate {
                2f64.to_radians()
            } else {
                0.0
            };
            for _ in 0..self.settings.search.refine_rounds {
                for _ in 0..MOVES_PER_ROUND {
                    if Instant::now() > deadline {
                        return false;
                    }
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
                    let keys = self.keys(&moves, Some((here.0, here.1)));
                    let mut moved = false;
                    for (key, &(a, t)) in keys.into_iter().zip(&moves) {
                        let Some(key) = key else { continue };
                        if best.as_ref().is_none_or(|b| key < b.0) {
                            *best = Some((key, a, t));
                        }
                        if key < here {
                            (here, a_c, t_c) = (key, a, t);
                            moved = true;
                        }
                    }
                    if !moved {
                        break;
                    }
                }
                step = step * 0.5;
                da *= 0.5;
            }
        }
        true
    }

    /// The whole block's placements: a Halton sequence over the rotations and the
    /// translations at which the turned part's box fits the block's.
    fn block_placements(&self, rotations: &[f64], n: usize) -> Vec<(f64, Vec2)> {
        let (blo, bhi) =
            bounding_box(self.index.block().outline.iter().copied()).unwrap_or_default();
        let m = self.margin();
        let ranges: Vec<(f64, Vec2, Vec2)> = rotations
            .iter()
            .filter_map(|&a| {
                let (plo, phi) = self.turned_box(a);
                let lo = blo + Vec2::new(m, m) - plo;
                let hi = bhi - Vec2::new(m, m) - phi;
                (hi.x >= lo.x && hi.y >= lo.y).then_some((a, lo, hi))
            })
            .collect();
        if ranges.is_empty() {
            return Vec::new();
        }
        (1..=n)
            .map(|i| {
                let (a, lo, hi) =
                    ranges[(halton(i, 5) * ranges.len() as f64) as usize % ranges.len()];
                let t = Vec2::new(
                    lo.x + halton(i, 2) * (hi.x - lo.x),
                    lo.y + halton(i, 3) * (hi.y - lo.y),
                );
                (a, t)
            })
            .collect()
    }

    /// The best placement found, or `None` when the part fits nowhere; with the record of
    /// the search's stages.
    pub fn run(&self) -> (Option<Evaluation>, SearchRecord) {
        let started = Instant::now();
        let cfg = &self.settings.search;
        let deadline = started + std::time::Duration::from_secs_f64(cfg.time_budget_s.max(0.0));
        let a = self.index.block().cell_mm;
        let t0 = 60f64.to_radians();
        let period = Vec2::new(2.0 * a * (1.0 + t0.cos()), 2.0 * a * t0.sin());
        let k = cfg.shifts.max(1);
        let grid_step = period * (1.0 / k as f64);
        let mut best: Option<Scored> = None;
        let mut pool: Vec<Scored> = Vec::new();
        let mut record = SearchRecord::default();
        let mut stopped: Option<String> = None;
        let out_of_time = || Some(format!("the time budget of {} s", cfg.time_budget_s));
        let clean = |b: &Option<Scored>| b.as_ref().is_some_and(|b| b.0 .0 == 0 && b.0 .1 == 0);
        let stage = |name: &str,
                     since: Instant,
                     evaluated0: usize,
                     given_up0: usize,
                     best: &Option<Scored>,
                     record: &mut SearchRecord| {
            record.stages.push(StageRecord {
                stage: name.into(),
                given_up: self.given_up.load(Ordering::Relaxed) - given_up0,
                evaluated: self.evaluations.load(Ordering::Relaxed) - evaluated0,
                best_problem_points: best.as_ref().map(|b| b.0 .0),
                best_double_walls_cut: best.as_ref().map(|b| b.0 .1),
                seconds: since.elapsed().as_secs_f64(),
            });
        };
        let counts = || {
            (
                self.evaluations.load(Ordering::Relaxed),
                self.given_up.load(Ordering::Relaxed),
            )
        };

        // 1. From the block's lower-left corner at every candidate rotation, and with the
        // part's longest straight side on each clean straight edge of the block.
        let (since, (e0, s0)) = (Instant::now(), counts());
        let mut frames: Vec<(f64, Vec2, Vec2, Vec2)> = self
            .rotations(cfg.rotations)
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
        let mut corner: Vec<(f64, Vec2)> = Vec::new();
        for (angle, c, u, v) in frames {
            for i in 0..k {
                for j in 0..k {
                    corner.push((
                        angle,
                        c + u * (period.x * i as f64 / k as f64)
                            + v * (period.y * j as f64 / k as f64),
                    ));
                }
            }
        }
        if !self.probe_all(&corner, &mut best, &mut pool, deadline, cfg.block_slack) {
            stopped = out_of_time();
        }
        stage("corner", since, e0, s0, &best, &mut record);

        if stopped.is_none() && !pool.is_empty() {
            let (since, (e0, s0)) = (Instant::now(), counts());
            if !self.refine(&mut pool, &mut best, grid_step, deadline) {
                stopped = out_of_time();
            }
            stage("corner refine", since, e0, s0, &best, &mut record);
        }

        // 3. Over the whole block, when the corner leaves problems.
        // Nothing fitting near the corners (a ragged or notched outline, unknown regions of
        // a scanned map) sends the search over the whole block whatever the setting says.
        let block_placements = if pool.is_empty() {
            cfg.block_placements.max(600)
        } else {
            cfg.block_placements
        };
        if stopped.is_none() && !clean(&best) && block_placements > 0 {
            record.whole_block = true;
            let (since, (e0, s0)) = (Instant::now(), counts());
            let rotations = self.rotations(cfg.rotations.max(cfg.block_rotations));
            let placements = self.block_placements(&rotations, block_placements);
            let mut block_pool = Vec::new();
            if !self.probe_all(
                &placements,
                &mut best,
                &mut block_pool,
                deadline,
                cfg.block_slack,
            ) {
                stopped = out_of_time();
            }
            stage("block", since, e0, s0, &best, &mut record);
            if stopped.is_none() && !clean(&best) && !block_pool.is_empty() {
                let (since, (e0, s0)) = (Instant::now(), counts());
                if !self.refine(&mut block_pool, &mut best, grid_step, deadline) {
                    stopped = out_of_time();
                }
                stage("block refine", since, e0, s0, &best, &mut record);
            }
        }
        record.timed_out = stopped.is_some();
        record.stopped = stopped.unwrap_or_else(|| {
            if clean(&best) {
                "a clean placement was found".into()
            } else {
                "every stage was searched".into()
            }
        });
        // The final placement, thoroughly; the budget shared over the cuts it really has.
        let mut e = best.and_then(|b| self.evaluate(b.1, b.2, true, None, None).map(|e| (b, e)));
        for _ in 0..3 {
            match &e {
                Some((b, x)) if x.cuts.len() > x.job_cuts => {
                    let (b, n) = (*b, x.cuts.len());
                    e = self.evaluate(b.1, b.2, true, None, Some(n)).map(|e| (b, e));
                }
                _ => break,
            }
        }
        record.seconds = started.elapsed().as_secs_f64();
        record.evaluated = self.evaluations.load(Ordering::Relaxed);
        record.given_up = self.given_up.load(Ordering::Relaxed);
        (e.map(|(_, e)| e), record)
    }
}
