//! The knife footprint (width × thickness rectangle) at a cut, and the search for an angle
//! at which it clears every other wall. Queries use parry2d in a frame centred on the cut
//! point (parry2d is f32; centring keeps 10⁻⁵ mm precision anywhere on the block).

use crate::settings::CutSettings;
use parry2d::math::{Pose, Vector};
use parry2d::shape::{Cuboid, Segment};
use scenes::geom::Vec2;
use scenes::index::BlockIndex;

/// Result of the angle search at one cut point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KnifeFit {
    /// Direction of the blade's long axis, radians (folded later).
    pub angle_rad: f64,
    /// Turn away from the optimal angle, radians.
    pub offset_rad: f64,
    /// Smallest distance from the blade to another wall's face, mm (capped at 10).
    pub clearance_mm: f64,
    /// Whether that clearance covers the margin.
    pub clear: bool,
}

const FAR: f64 = 10.0;

/// Smallest distance from the blade at `angle_rad` to any wall but `own`, face to face.
pub fn clearance(index: &BlockIndex, s: &CutSettings, own: usize, at: Vec2, angle_rad: f64) -> f64 {
    let half = Vector::new(
        (0.5 * s.knife_width_mm) as f32,
        (0.5 * s.knife_thickness_mm) as f32,
    );
    let blade = Cuboid::new(half);
    let pose = Pose::new(Vector::new(0.0, 0.0), angle_rad as f32);
    let reach = 0.5 * s.knife_width_mm + FAR.min(2.0);
    let half_diagonal = (0.5 * s.knife_width_mm).hypot(0.5 * s.knife_thickness_mm);
    let mut best = FAR;
    for si in index.segments_near(at, at, reach) {
        let w = index.segment_wall(si);
        if w == own {
            continue;
        }
        let (a, b) = index.segment(si);
        // The blade lies within its half-diagonal of the cut point: a segment further than
        // that (plus what is already beaten) cannot be nearer.
        let (d_centre, _) = scenes::geom::point_segment_distance(at, a, b);
        if d_centre - half_diagonal >= best + 0.5 * index.block().walls[w].thickness_mm {
            continue;
        }
        let (a, b) = (a - at, b - at);
        let seg = Segment::new(
            Vector::new(a.x as f32, a.y as f32),
            Vector::new(b.x as f32, b.y as f32),
        );
        let d = parry2d::query::distance(&pose, &blade, &Pose::IDENTITY, &seg)
            .map(|d| d.distance as f64)
            .unwrap_or(0.0);
        let face = d - 0.5 * index.block().walls[w].thickness_mm;
        best = best.min(face);
    }
    best
}

/// The angle nearest the optimal (across the wall, `optimal_rad`) within the limit at
/// which the blade clears every other wall by `margin_mm` (the error budget's
/// [`crate::budget::CutLimits::min_clearance_mm`]); the best effort when none does.
pub fn fit(
    index: &BlockIndex,
    s: &CutSettings,
    own: usize,
    at: Vec2,
    optimal_rad: f64,
    margin_mm: f64,
) -> KnifeFit {
    let margin = margin_mm;
    let eval = |off: f64| {
        let c = clearance(index, s, own, at, optimal_rad + off);
        KnifeFit {
            angle_rad: optimal_rad + off,
            offset_rad: off,
            clearance_mm: c,
            clear: c >= margin,
        }
    };
    let first = eval(0.0);
    if first.clear {
        return first;
    }
    let limit = s.knife_angle_limit_deg.to_radians();
    let step = s.knife_angle_step_deg.to_radians();
    // Coarse pass in 1° (or the step, if coarser), both ways; then refine back toward the
    // optimum at the head's resolution.
    let coarse = 1f64.to_radians().max(step);
    let mut best = first;
    let mut k = 1;
    while k as f64 * coarse <= limit + 1e-12 {
        for sign in [1.0, -1.0] {
            let f = eval(sign * k as f64 * coarse);
            if f.clear {
                let mut good = f;
                let mut off = f.offset_rad - sign * step;
                while off * sign > 1e-12 {
                    let g = eval(off);
                    if !g.clear {
                        break;
                    }
                    good = g;
                    off -= sign * step;
                }
                return good;
            }
            if f.clearance_mm > best.clearance_mm {
                best = f;
            }
        }
        k += 1;
    }
    best
}
