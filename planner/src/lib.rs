//! # planner — from a block map and a part to a plan and G-code
//!
//! [`plan`] checks that the part fits, searches a placement ([`placement`]) under an explicit
//! objective, chooses every cut and knife angle ([`cuts`], [`knife`]) ranked by a
//! [`scorer::CutScorer`], checks on the wall graph that the part comes free
//! ([`separation`]), orders the cuts ([`order`]) and writes the plan ([`plan`]); [`gcode`]
//! turns it into a program. The planner does no I/O beyond reading its settings file.

pub mod budget;
pub mod cuts;
pub mod gcode;
pub mod knife;
pub mod order;
pub mod placement;
pub mod plan;
pub mod scorer;
pub mod separation;
pub mod settings;

use cuts::ProblemKind;
use plan::{
    AsCut, ObjectiveRecord, OrderStats, Placement, Plan, PlanContour, PlanCut, PlanSettings,
    Problem,
};
use scenes::geom::{bounding_box, Vec2};
use scenes::index::BlockIndex;
use scenes::pattern::Pattern;
use scenes::Block;
pub use settings::Settings;

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("the block has no walls: nothing to cut (is the block map empty?)")]
    EmptyBlock,
    #[error("{0}")]
    Pattern(#[from] scenes::pattern::PatternError),
    #[error("the part ({part_w:.1} × {part_h:.1} mm) does not fit the block ({block_w:.1} × {block_h:.1} mm) at any position and rotation, keeping {margin:.1} mm from its edge for the cuts{}", if *unknown_regions > 0 { format!(" and clear of its {unknown_regions} unknown region(s) (rescan them, or plan a smaller part)") } else { String::new() })]
    DoesNotFit {
        part_w: f64,
        part_h: f64,
        block_w: f64,
        block_h: f64,
        margin: f64,
        unknown_regions: usize,
    },
    #[error("{0}")]
    Settings(#[from] settings::SettingsError),
}

/// Plans `pattern` on `block`: the fit check, the placement search, the cutting order,
/// the problem points and the as-cut outline, recorded as a [`Plan`].
pub fn plan(
    block: &Block,
    pattern: &Pattern,
    settings: &Settings,
    scorer: &dyn scorer::CutScorer,
) -> Result<Plan, PlanError> {
    settings.check()?;
    pattern.require_clean()?;
    if block.walls.is_empty() {
        return Err(PlanError::EmptyBlock);
    }
    let index = BlockIndex::new(block);
    let margin = settings.cut.max_deviation_mm + 1.0;
    let (blo, bhi) = bounding_box(block.outline.iter().copied()).unwrap_or_default();
    let geometric = scorer::GeometricScorer {
        optimal_node_distance_mm: settings.cut.optimal_node_distance_mm(),
    };
    let search = placement::Search::new(
        &index,
        pattern,
        settings,
        if scorer.cheap() { scorer } else { &geometric },
        scorer,
    );
    let (best, record) = if fits_somewhere(pattern, bhi - blo, margin) {
        search.run()
    } else {
        (None, plan::SearchRecord::default())
    };
    let Some(best) = best else {
        let (plo, phi) = pattern.bbox().unwrap_or_default();
        return Err(PlanError::DoesNotFit {
            part_w: phi.x - plo.x,
            part_h: phi.y - plo.y,
            block_w: bhi.x - blo.x,
            block_h: bhi.y - blo.y,
            margin,
            unknown_regions: block.unknown.len(),
        });
    };
    let (cuts, order) = ordered_cuts(&best, settings, blo);
    let mut problems = problems_of(&cuts, settings, &record);
    if let Some(a) = &best.attached {
        problems.push(Problem {
            x_mm: a.at.x,
            y_mm: a.at.y,
            wall: Some(a.wall),
            reason: plan::ProblemReason::Attached,
            message: format!("the part is still joined to the block: node {} at ({:.2}, {:.2}) reaches part material on wall {}", a.node, a.at.x, a.at.y, a.wall),
        });
    }
    let as_cut = as_cut(&best, &cuts);
    Ok(Plan {
        format: plan::PLAN_FORMAT.into(),
        version: plan::PLAN_VERSION,
        placement: Placement {
            x_mm: best.translation.x,
            y_mm: best.translation.y,
            angle_deg: best.angle_rad.to_degrees(),
        },
        contours_mm: best
            .part
            .contours
            .iter()
            .map(|c| PlanContour {
                points: c.points.clone(),
                hole: c.hole,
            })
            .collect(),
        cuts,
        problems,
        settings: PlanSettings::from(settings),
        as_cut,
        order,
        objective: Some(ObjectiveRecord::from(&best.objective)),
        scorer: scorer.name().into(),
        evaluations: record.placements(),
        search: Some(record),
        block_height_mm: block.height_mm,
        pattern_source: pattern.source.clone(),
    })
}

/// Whether the part's bounding box, turned in 5° steps, fits `block_size` with `margin`
/// on every side at some angle (the cheap check before the search).
fn fits_somewhere(pattern: &Pattern, block_size: Vec2, margin: f64) -> bool {
    (0..36).any(|i| {
        let a = std::f64::consts::PI * i as f64 / 36.0;
        let pts: Vec<Vec2> = pattern
            .outers()
            .flat_map(|c| c.points.iter().map(move |p| p.rotated(a)))
            .collect();
        let (lo, hi) = bounding_box(pts).unwrap_or_default();
        hi.x - lo.x + 2.0 * margin <= block_size.x && hi.y - lo.y + 2.0 * margin <= block_size.y
    })
}

/// The placement's cuts in cutting order (from the block's lower-left corner), with the
/// order's travel and rotation.
fn ordered_cuts(
    best: &placement::Evaluation,
    settings: &Settings,
    start: Vec2,
) -> (Vec<PlanCut>, OrderStats) {
    let pts: Vec<(Vec2, f64)> = best
        .cuts
        .iter()
        .map(|c| {
            (
                c.candidate.point,
                c.knife_rad.to_degrees().rem_euclid(180.0),
            )
        })
        .collect();
    let m = &settings.machine;
    let route = order::order(&pts, (start, 0.0), m.rapid_xy_mm_min, m.rapid_a_deg_min);
    let mut travel = 0.0;
    let mut rotation = 0.0;
    let mut prev = (start, 0.0);
    for &i in &route {
        travel += prev.0.dist(pts[i].0);
        rotation += order::fold_delta_deg(prev.1, pts[i].1);
        prev = pts[i];
    }
    let cuts = route
        .iter()
        .map(|&i| {
            let c = &best.cuts[i];
            PlanCut {
                x_mm: c.candidate.point.x,
                y_mm: c.candidate.point.y,
                knife_deg: c.knife_rad.to_degrees().rem_euclid(180.0),
                wall: c.candidate.wall,
                double: c.candidate.double,
                node_distance_mm: c.candidate.node_distance_mm,
                deviation_mm: c.candidate.deviation_mm,
                clearance_mm: c.candidate.clearance_mm,
                angle_offset_deg: c.candidate.angle_offset_deg,
                relocated: c.relocated,
                problems: c.problems.clone(),
                contour: c.contour,
                node_zone_risk: c.risk.node_zone,
                touch_risk: c.risk.touch,
            }
        })
        .collect();
    (
        cuts,
        OrderStats {
            travel_mm: travel,
            rotation_deg: rotation,
        },
    )
}

/// A problem point for every rule a cut breaks, with what it means.
fn problems_of(cuts: &[PlanCut], settings: &Settings, search: &plan::SearchRecord) -> Vec<Problem> {
    let limits = settings.error_model().limits(cuts.len());
    let searched = if search.timed_out {
        format!("none found in {} before {}", search.tried(), search.stopped)
    } else {
        format!("none found in {} {}", search.tried(), search.reach())
    };
    let searched = &searched;
    let limits = &limits;
    cuts.iter()
        .flat_map(|c| {
            c.problems.iter().map(move |p| Problem {
                x_mm: c.x_mm,
                y_mm: c.y_mm,
                wall: Some(c.wall),
                reason: (*p).into(),
                message: match p {
                    ProblemKind::NodeZone => format!(
                        "wall {}: no place outside the part is {:.2} mm from every node",
                        c.wall, settings.cut.node_clearance_mm
                    ),
                    ProblemKind::DoubleWall => format!(
                        "wall {} is a double wall; a placement that avoids cutting it: {searched}",
                        c.wall
                    ),
                    ProblemKind::NodeZoneRisk => format!(
                        "wall {}: the cut {:.2} mm from its node lands within {:.2} mm of it in {:.3} % of jobs under the error budget (each cut may take {:.4} %); the contour leaves no room farther out",
                        c.wall,
                        c.node_distance_mm,
                        settings.cut.node_clearance_mm,
                        100.0 * c.node_zone_risk,
                        100.0 * limits.node_zone_risk
                    ),
                    ProblemKind::KnifeBlocked => format!(
                        "wall {}: no knife angle within ±{}° clears the other walls",
                        c.wall, settings.cut.knife_angle_limit_deg
                    ),
                    ProblemKind::TooFar => format!(
                        "wall {}: the cut is {:.2} mm from the contour, over the {:.1} mm allowed",
                        c.wall, c.deviation_mm, settings.cut.max_deviation_mm
                    ),
                },
            })
        })
        .collect()
}

/// The part's outline as it will be cut: per contour, its cut points in order along it.
fn as_cut(best: &placement::Evaluation, cuts: &[PlanCut]) -> AsCut {
    let outlines = best
        .part
        .contours
        .iter()
        .enumerate()
        .map(|(ci, c)| {
            let mut along: Vec<(f64, Vec2)> = cuts
                .iter()
                .filter(|k| k.contour == ci)
                .map(|k| {
                    let p = Vec2::new(k.x_mm, k.y_mm);
                    (contour_param(&c.points, p), p)
                })
                .collect();
            along.sort_by(|a, b| a.0.total_cmp(&b.0));
            along.into_iter().map(|(_, p)| p).collect()
        })
        .collect();
    AsCut {
        outlines,
        max_deviation_mm: cuts.iter().map(|c| c.deviation_mm).fold(0.0, f64::max),
    }
}

/// Arc-length parameter of the point of a closed polygon nearest to `p`.
fn contour_param(points: &[Vec2], p: Vec2) -> f64 {
    let n = points.len();
    let mut acc = 0.0;
    let mut best = (f64::INFINITY, 0.0);
    for i in 0..n {
        let (a, b) = (points[i], points[(i + 1) % n]);
        let (d, t) = scenes::geom::point_segment_distance(p, a, b);
        if d < best.0 {
            best = (d, acc + t * a.dist(b));
        }
        acc += a.dist(b);
    }
    best.1
}
