//! The placement search, under an explicit lexicographic objective, in stages:
//!
//! 1. **corner**: the paper's heuristic rotations (the longest straight side along L, both
//!    ways, and across it) and an even sweep, each from the block's lower-left corner over
//!    one lattice period, and with the longest side on each clean straight edge;
//! 2. **corner refine**: a descent from each of the `search.refine_starts` best, moving to
//!    the best neighbour better than where it stands and halving the steps when none is
//!    (half a grid step and 2° first); then the `search.check_placements` best of all it
//!    saw evaluated in full;
//! 3. **block** and **block refine**, only when the corner leaves problems: the same over
//!    the whole block (a Halton sequence over the rotations and every translation that
//!    fits);
//! 4. **polish**: a descent from the best by the full objective (its later terms, and what
//!    the screen does not see);
//! 5. **final**: the best few evaluated thoroughly (every cut place ranked by the final
//!    scorer, the error budget shared over the cuts each really has), the best of them.
//!
//! Stages 1–3 rank placements by the **screen** ([`Search::screen`]): the double-wall cuts
//! a placement will have, from the crossings of the contour with the double walls and with
//! the single walls' stubs at their nodes, without choosing a cut (about a quarter of a
//! full evaluation's cost, the same count in about 97 placements of 100, within one in
//! 99). Ties go to the placement whose expected double-wall cuts miss being avoided by
//! the least (a slope for the descents on the count's plateaus), then to the least
//! material. The full evaluations prune: each is given up as soon as its problem points
//! and double-wall cuts pass the best so far (in a descent: where it stands), the cuts
//! likely to be problems (double walls, too little room from the node) chosen first.
//!
//! The block stages run only when the corner's best is not clean (0 problem points, 0
//! double-wall cuts; of clean placements the least material wins, which is the one nearest
//! the corner). The time budget (`search.time_budget_s`) stops any stage between batches.
//! Placements are evaluated in parallel in fixed batches, the bound that prunes updated
//! between batches, so the result does not depend on the number of threads.

use crate::cuts::{self, Cut, ProblemKind, Required, Rules};
use crate::plan::{ObjectiveRecord, SearchRecord, StageRecord};
use crate::scorer::CutScorer;
use crate::separation;
use crate::settings::Settings;
use rayon::prelude::*;
use scenes::geom::{bounding_box, Vec2};
use scenes::index::{BlockIndex, PlacedPart, Rings, WallIndex};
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

/// How many of the best fully evaluated placements the final, thorough evaluation ranks.
const FINALISTS: usize = 4;

/// How a stage ranks placements.
#[derive(Clone, Copy, Debug, PartialEq)]
enum How {
    /// [`Search::screen`]: the expected double-wall cuts, no cut chosen.
    Screen,
    /// [`Search::evaluate`]: every cut chosen, the objective.
    Full,
}

/// Best first (by key, then angle), each placement once.
fn sort_pool(pool: &mut Vec<Scored>) {
    pool.sort_by(|a, b| {
        a.0.cmp(&b.0)
            .then(a.1.total_cmp(&b.1))
            .then(a.2.x.total_cmp(&b.2.x))
            .then(a.2.y.total_cmp(&b.2.y))
    });
    pool.dedup_by(|a, b| a.1 == b.1 && a.2 == b.2);
}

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
    /// The block's double walls and the single walls' stubs at their nodes, for
    /// [`Search::screen`].
    doubles: WallIndex,
    /// Placements screened so far.
    pub screened: AtomicUsize,
    /// The block outline's lower-left corner.
    block_lo: Vec2,
}

/// What [`Search::screen_detail`] found.
struct Screened {
    walls: Vec<(usize, usize)>,
    excess_mm: f64,
    material_mm2: f64,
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
            doubles: screen_index(index, settings),
            screened: AtomicUsize::new(0),
            block_lo: bounding_box(index.block().outline.iter().copied())
                .map(|b| b.0)
                .unwrap_or_default(),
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

/// How near a node a crossing leaves no place on the wall for a cut (about the budget's
/// nearest node distance for a job of a few hundred cuts), mm.
fn stub_mm(settings: &Settings) -> f64 {
    settings.cut.node_clearance_mm + 0.2
}

/// The double walls, and the first [`stub_mm`] of every single wall at their nodes: a
/// contour crossing a stub leaves its cut no room on that wall, and the cut moved to the
/// node's other walls lands on the double wall.
fn screen_index(index: &BlockIndex, settings: &Settings) -> WallIndex {
    let block = index.block();
    let stub = stub_mm(settings);
    let mut stretches: Vec<(usize, f64, f64)> = Vec::new();
    for (i, w) in block.walls.iter().enumerate() {
        if w.double {
            stretches.push((i, 0.0, f64::INFINITY));
            continue;
        }
        let at_double = |n: usize| {
            index
                .walls_at(n)
                .iter()
                .any(|&o| o != i && block.walls[o].double)
        };
        let len = index.wall_length_mm(i);
        if at_double(w.a) {
            stretches.push((i, 0.0, stub.min(len)));
        }
        if at_double(w.b) {
            stretches.push((i, (len - stub).max(0.0), len));
        }
    }
    // Bins of most of a cell: the stubs are short, and a query meets fewer bins.
    WallIndex::of_stretches(block, &stretches, 0.8 * block.cell_mm)
}

fn rotate_contours(p: &Pattern, angle: f64) -> Vec<Contour> {
    placed_contours(p, angle, Vec2::ZERO)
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
    // `Vec2::rotated`, its sine and cosine found once.
    let (s, c) = angle.sin_cos();
    p.contours
        .iter()
        .map(|k| Contour {
            points: k
                .points
                .iter()
                .map(|q| Vec2::new(c * q.x - s * q.y, s * q.x + c * q.y) + t)
                .collect(),
            hole: k.hole,
            depth: k.depth,
            origin: k.origin.clone(),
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
        let scorer = if thorough {
            self.final_scorer
        } else {
            self.scorer
        };
        self.evaluate_with(angle, t, thorough, scorer, bound, job_cuts)
    }

    /// [`Search::evaluate`] with the cut places ranked by `scorer`.
    fn evaluate_with(
        &self,
        angle: f64,
        t: Vec2,
        thorough: bool,
        scorer: &dyn CutScorer,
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
        let material_mm2 = self.material_mm2(&part);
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
                material_mm2,
            },
            part,
            cuts: chosen,
            attached,
        })
    }

    /// A quick estimate of the placement's double-wall cuts, without choosing a cut (see
    /// `screen_detail`). `None` when the part does not fit.
    pub fn screen(&self, angle: f64, t: Vec2) -> Option<usize> {
        self.screen_detail(angle, t).map(|s| s.walls.len())
    }

    /// The screen's estimate: the double walls it expects cut, how far in all they miss
    /// being avoided, and the material the placement uses.
    ///
    /// A double wall is expected cut where it crosses the contour and its outside node's
    /// connection cannot be severed on the node's single walls instead (one of them, at
    /// the nearest node distance, further than the deviation limit from the contour, or
    /// double), or where a single wall at one of its nodes crosses the contour within
    /// [`stub_mm`] of that node (no room for a cut there: the cut moves to the node's
    /// other walls, the double one among them, unless it crosses the contour too). On 360
    /// random placements it gave the full evaluation's double-wall cuts in 350, within one
    /// in 358, three off at worst
    /// (`planning::the_screen_expects_the_double_wall_cuts_the_full_evaluation_makes` in
    /// `tests/`).
    fn screen_detail(&self, angle: f64, t: Vec2) -> Option<Screened> {
        let part = self.place(angle, t)?;
        self.screened.fetch_add(1, Ordering::Relaxed);
        let block = self.index.block();
        let mut hits: Vec<(usize, f64, usize)> = Vec::new();
        self.doubles
            .crossings_along(&part.rings.segments, |edge, h| {
                hits.push((h.wall, h.wall_s_mm, part.rings.segment_ring[edge]));
            });
        hits.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
        let reach = self.settings.cut.max_deviation_mm;
        let stub = stub_mm(self.settings);
        let mut walls = Vec::new();
        let mut excess_mm = 0.0;
        let crossing_doubles: BTreeSet<usize> = hits
            .iter()
            .filter(|h| block.walls[h.0].double)
            .map(|h| h.0)
            .collect();
        for run in hits.chunk_by(|x, y| x.0 == y.0) {
            let w = run[0].0;
            let wall = &block.walls[w];
            if !wall.double {
                let len = self.index.wall_length_mm(w);
                let (first, last) = (run[0].1, run[run.len() - 1].1);
                for (node, room) in [(wall.a, first), (wall.b, len - last)] {
                    if room <= stub && !part.contains(block.nodes[node]) {
                        for &o in self.index.walls_at(node) {
                            if block.walls[o].double && !crossing_doubles.contains(&o) {
                                walls.push((o, node));
                                excess_mm += stub - room;
                            }
                        }
                    }
                }
                continue;
            }
            let mut crossings: Vec<(f64, usize)> = run.iter().map(|h| (h.1, h.2)).collect();
            crossings.dedup_by(|x, y| (x.0 - y.0).abs() < 1e-9);
            let length = self.index.wall_length_mm(w);
            let x = cuts::WallCrossing {
                wall: w,
                a_inside: cuts::a_inside(&part, &wall.points, length, &crossings),
                crossings,
                length,
            };
            for r in cuts::required_cuts(self.index, &x) {
                if !self.severable_at_node(&part, &r, reach) {
                    walls.push((r.wall, r.node));
                    let d = part.distance_to_contour(block.nodes[r.node], reach + 10.0);
                    excess_mm += (d - reach).max(0.0);
                }
            }
        }
        walls.sort_unstable();
        walls.dedup();
        Some(Screened {
            walls,
            excess_mm,
            material_mm2: self.material_mm2(&part),
        })
    }

    /// Block area from its lower-left corner to the part's far corner, mm².
    fn material_mm2(&self, part: &PlacedPart) -> f64 {
        let lo = self.block_lo;
        let hi = part
            .contours
            .iter()
            .flat_map(|c| c.points.iter().copied())
            .fold(lo, |m, p| Vec2::new(m.x.max(p.x), m.y.max(p.y)));
        (hi.x - lo.x) * (hi.y - lo.y)
    }

    /// Whether the connection `r` looks severable on its outside node's other walls
    /// instead: each of them, at the budget's nearest node distance from the node, lies
    /// within `reach` of the contour and on a single wall, or inside the part (a wall
    /// that crosses the contour too rides along with the node).
    fn severable_at_node(&self, part: &PlacedPart, r: &Required, reach: f64) -> bool {
        let block = self.index.block();
        let opt = stub_mm(self.settings);
        self.index.walls_at(r.node).iter().all(|&wi| {
            if wi == r.wall {
                return true;
            }
            let w = &block.walls[wi];
            let len = self.index.wall_length_mm(wi);
            let (p, _) = cuts::point_at(&w.points, if w.a == r.node { opt } else { len - opt });
            part.contains(p) || (!w.double && part.near_contour(p, reach))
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

    /// The keys of `placements`, in parallel: by the screen (its estimate of the double-wall
    /// cuts, then how far they miss being avoided, then material) or by the full
    /// evaluation (the objective); `None` for one that does not fit or, fully evaluated,
    /// whose problems pass `bound`.
    fn keys(
        &self,
        placements: &[(f64, Vec2)],
        bound: Option<(usize, usize)>,
        how: How,
    ) -> Vec<Option<Key>> {
        placements
            .par_iter()
            .map(|&(a, t)| match how {
                How::Full => self
                    .evaluate(a, t, false, bound, None)
                    .map(|e| e.objective.key()),
                How::Screen => self.screen_detail(a, t).map(|s| {
                    (
                        0,
                        s.walls.len(),
                        (s.excess_mm * 10.0).round() as i64,
                        0,
                        s.material_mm2.round() as i64,
                    )
                }),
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
        how: How,
    ) -> bool {
        let batch_size = match how {
            How::Full => BATCH,
            How::Screen => 4 * BATCH,
        };
        for batch in placements.chunks(batch_size) {
            // Past the deadline only once something fits: a stage the clock cuts short
            // still has its best.
            if Instant::now() > deadline && best.is_some() {
                return false;
            }
            let bound = best.as_ref().map(|b| (b.0 .0, b.0 .1));
            let keys = self.keys(batch, bound, how);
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

    /// Fully evaluates the `n` best distinct placements of `pool` (by their screen keys),
    /// in parallel, pruned on the best so far, whatever the clock says (a few dozen
    /// evaluations): the screen's candidates checked, added to `checked`.
    fn check(
        &self,
        pool: &mut Vec<Scored>,
        n: usize,
        best: &mut Option<Scored>,
        checked: &mut Vec<Scored>,
    ) {
        sort_pool(pool);
        let top: Vec<(f64, Vec2)> = pool.iter().take(n).map(|p| (p.1, p.2)).collect();
        let unbounded = Instant::now() + std::time::Duration::from_secs(3600);
        self.probe_all(&top, best, checked, unbounded, How::Full);
    }

    /// Refines around the `starts` best of `pool`, each start a descent of its own (where
    /// each ends added to `found`), ranking by `how`: from the start, the eight translations by the step and the two turns by
    /// the angle step; the best of them better than where the descent stands becomes its
    /// centre (the same steps tried again from there), and without one the steps halve,
    /// `rounds` times (half a grid step and 2° first). A start's neighbours
    /// are bounded by where it stands, not by the best so far, so a descent that will not
    /// beat the best still moves. Returns whether it finished before `deadline`.
    #[allow(clippy::too_many_arguments)]
    fn refine(
        &self,
        pool: &mut Vec<Scored>,
        best: &mut Option<Scored>,
        step0: Vec2,
        deadline: Instant,
        starts: usize,
        rounds: usize,
        found: &mut Vec<Scored>,
        how: How,
    ) -> bool {
        sort_pool(pool);
        let starts: Vec<Scored> = pool.iter().take(starts).cloned().collect();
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
            for _ in 0..rounds {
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
                    let keys = self.keys(&moves, Some((here.0, here.1)), how);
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
            found.push((here, a_c, t_c));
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
        // The best fully evaluated, and the best screened.
        let mut best: Option<Scored> = None;
        let mut record = SearchRecord::default();
        let mut stopped: Option<String> = None;
        let out_of_time = || Some(format!("the time budget of {} s", cfg.time_budget_s));
        let clean = |b: &Option<Scored>| b.as_ref().is_some_and(|b| b.0 .0 == 0 && b.0 .1 == 0);
        let counts = || {
            (
                self.evaluations.load(Ordering::Relaxed),
                self.given_up.load(Ordering::Relaxed),
                self.screened.load(Ordering::Relaxed),
            )
        };
        let stage = |name: &str,
                     since: Instant,
                     (e0, g0, s0): (usize, usize, usize),
                     best: &Option<Scored>,
                     screened_best: Option<usize>,
                     record: &mut SearchRecord| {
            let (e, g, sc) = counts();
            record.stages.push(StageRecord {
                stage: name.into(),
                given_up: g - g0,
                evaluated: e - e0,
                screened: sc - s0,
                best_screened_double_walls: screened_best,
                best_problem_points: best.as_ref().map(|b| b.0 .0),
                best_double_walls_cut: best.as_ref().map(|b| b.0 .1),
                seconds: since.elapsed().as_secs_f64(),
            });
        };
        // A screened stage: screen `placements`, descend from the best by the screen, then
        // check the best of everything screened by the full evaluation.
        let screened_stage = |name: &str,
                              placements: &[(f64, Vec2)],
                              best: &mut Option<Scored>,
                              finalists: &mut Vec<Scored>,
                              record: &mut SearchRecord|
         -> Result<(), ()> {
            let (since, c0) = (Instant::now(), counts());
            let mut pool = Vec::new();
            let mut top: Option<Scored> = None;
            let screened_all =
                self.probe_all(placements, &mut top, &mut pool, deadline, How::Screen);
            stage(name, since, c0, best, top.as_ref().map(|b| b.0 .1), record);
            if pool.is_empty() {
                return if screened_all { Ok(()) } else { Err(()) };
            }
            let (since, c0) = (Instant::now(), counts());
            let mut ends = Vec::new();
            let done = screened_all
                && self.refine(
                    &mut pool,
                    &mut top,
                    grid_step,
                    deadline,
                    cfg.refine_starts,
                    cfg.refine_rounds,
                    &mut ends,
                    How::Screen,
                );
            pool.extend(ends);
            // What was screened is checked in full even past the time budget, so a search
            // the clock cut short still has a placement.
            self.check(&mut pool, cfg.check_placements, best, finalists);
            stage(
                &format!("{name} refine"),
                since,
                c0,
                best,
                top.as_ref().map(|b| b.0 .1),
                record,
            );
            if done {
                Ok(())
            } else {
                Err(())
            }
        };

        // 1. From the block's lower-left corner at every candidate rotation, and with the
        // part's longest straight side on each clean straight edge of the block.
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
        let mut finalists: Vec<Scored> = Vec::new();
        if screened_stage("corner", &corner, &mut best, &mut finalists, &mut record).is_err() {
            stopped = out_of_time();
        }

        // 2. Over the whole block, when the corner leaves problems.
        // Nothing fitting near the corners (a ragged or notched outline, unknown regions of
        // a scanned map) sends the search over the whole block whatever the setting says.
        let block_placements = if best.is_none() {
            cfg.block_placements.max(600)
        } else {
            cfg.block_placements
        };
        if stopped.is_none() && !clean(&best) && block_placements > 0 {
            record.whole_block = true;
            let rotations = self.rotations(cfg.rotations.max(cfg.block_rotations));
            let placements = self.block_placements(&rotations, block_placements);
            if screened_stage("block", &placements, &mut best, &mut finalists, &mut record).is_err()
            {
                stopped = out_of_time();
            }
        }

        // 3. The best fully evaluated, refined by the full objective (its later terms: the
        // deviation, the node distances, the material; and what the screen does not see).
        if stopped.is_none() && best.is_some() && cfg.polish_rounds > 0 {
            let (since, c0) = (Instant::now(), counts());
            let mut pool: Vec<Scored> = best.iter().cloned().collect();
            if !self.refine(
                &mut pool,
                &mut best,
                grid_step * 0.5,
                deadline,
                1,
                cfg.polish_rounds,
                &mut finalists,
                How::Full,
            ) {
                stopped = out_of_time();
            }
            stage("polish", since, c0, &best, None, &mut record);
        }
        record.timed_out = stopped.is_some();
        record.stopped = stopped.unwrap_or_else(|| {
            if clean(&best) {
                "a clean placement was found".into()
            } else {
                "every stage was searched".into()
            }
        });
        // The final placement: the best few fully evaluated, thoroughly (every cut place
        // ranked by the final scorer, the budget shared over the cuts each really has),
        // the best of them by the same objective.
        if let Some(b) = best {
            finalists.push(b);
        }
        sort_pool(&mut finalists);
        finalists.truncate(FINALISTS);
        let (since, c0) = (Instant::now(), counts());
        // Ranked with the search's scorer; the winner then with the final one, when that
        // is another (a physics scorer: too costly for every finalist).
        let thorough = |a: f64, t: Vec2, scorer: &dyn CutScorer| {
            let mut e = self.evaluate_with(a, t, true, scorer, None, None);
            for _ in 0..3 {
                match &e {
                    Some(x) if x.cuts.len() > x.job_cuts => {
                        let n = x.cuts.len();
                        e = self.evaluate_with(a, t, true, scorer, None, Some(n));
                    }
                    _ => break,
                }
            }
            e
        };
        let ranked = finalists
            .par_iter()
            .filter_map(|b| thorough(b.1, b.2, self.scorer))
            .collect::<Vec<Evaluation>>()
            .into_iter()
            .min_by(|x, y| x.objective.key().cmp(&y.objective.key()));
        let same_scorer = std::ptr::addr_eq(
            self.scorer as *const dyn CutScorer,
            self.final_scorer as *const dyn CutScorer,
        );
        let e = match ranked {
            Some(r) if !same_scorer => {
                thorough(r.angle_rad, r.translation, self.final_scorer).or(Some(r))
            }
            r => r,
        };
        let last = e
            .as_ref()
            .map(|x| (x.objective.key(), x.angle_rad, x.translation));
        stage("final", since, c0, &last, None, &mut record);
        record.seconds = started.elapsed().as_secs_f64();
        record.evaluated = self.evaluations.load(Ordering::Relaxed);
        record.given_up = self.given_up.load(Ordering::Relaxed);
        record.screened = self.screened.load(Ordering::Relaxed);
        (e, record)
    }
}

impl From<&Objective> for ObjectiveRecord {
    fn from(o: &Objective) -> Self {
        ObjectiveRecord {
            problem_points: o.problem_points,
            double_walls_cut: o.double_walls_cut,
            max_deviation_mm: o.max_deviation_mm,
            mean_node_error_mm: o.mean_node_error_mm,
            material_mm2: o.material_mm2,
        }
    }
}
