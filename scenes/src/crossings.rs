//! Where segments cross, for one-off queries: an R-tree over segments' boxes (`rstar`),
//! the first crossing in a set of segments, and a polygon's or polyline's first crossing
//! with itself. The repeated queries use the grids of [`crate::index`].

use crate::geom::{segment_intersection, SegmentHit, Vec2};
use rstar::{primitives::GeomWithData, RTree, AABB};

/// A segment's bounding box in the tree, carrying the segment's index.
pub type SegmentEnvelope = GeomWithData<rstar::primitives::Rectangle<[f64; 2]>, usize>;

/// Builds an R-tree over segments' bounding boxes, each grown by `margin_mm`.
pub fn segment_tree(segments: &[(Vec2, Vec2)], margin_mm: f64) -> RTree<SegmentEnvelope> {
    let items = segments
        .iter()
        .enumerate()
        .map(|(i, (a, b))| {
            let lo = [a.x.min(b.x) - margin_mm, a.y.min(b.y) - margin_mm];
            let hi = [a.x.max(b.x) + margin_mm, a.y.max(b.y) + margin_mm];
            GeomWithData::new(rstar::primitives::Rectangle::from_corners(lo, hi), i)
        })
        .collect();
    RTree::bulk_load(items)
}

/// Envelope of a box given by its corners.
pub fn aabb(lo: Vec2, hi: Vec2) -> AABB<[f64; 2]> {
    AABB::from_corners([lo.x, lo.y], [hi.x, hi.y])
}

/// The first crossing between two segments of the set (in index order of the first
/// segment), skipping pairs for which `touching_allowed(i, j)` says they may share an end
/// point: those are reported only when they overlap along a length.
pub fn first_crossing(
    segments: &[(Vec2, Vec2)],
    touching_allowed: impl Fn(usize, usize) -> bool,
) -> Option<Vec2> {
    let tree = segment_tree(segments, 0.0);
    for (i, &(a, b)) in segments.iter().enumerate() {
        let env = aabb(
            Vec2::new(a.x.min(b.x), a.y.min(b.y)),
            Vec2::new(a.x.max(b.x), a.y.max(b.y)),
        );
        let mut hits: Vec<usize> = tree
            .locate_in_envelope_intersecting(&env)
            .map(|g| g.data)
            .filter(|&j| j > i)
            .collect();
        hits.sort_unstable();
        for j in hits {
            let (c, d) = segments[j];
            match segment_intersection(a, b, c, d) {
                None => {}
                Some(SegmentHit::Overlap { at }) => return Some(at),
                Some(SegmentHit::Point { at, .. }) if !touching_allowed(i, j) => return Some(at),
                Some(SegmentHit::Point { .. }) => {}
            }
        }
    }
    None
}

/// First place where a closed polygon crosses itself, if any: two non-adjacent edges
/// that meet, or adjacent edges that fold back over each other. Uses an R-tree over edges,
/// so the cost is about n·log n.
pub fn polygon_self_intersection(poly: &[Vec2]) -> Option<Vec2> {
    let n = poly.len();
    if n < 3 {
        return None;
    }
    let segs: Vec<(Vec2, Vec2)> = (0..n).map(|i| (poly[i], poly[(i + 1) % n])).collect();
    first_crossing(&segs, |i, j| {
        // Adjacent edges share a vertex; only report them when they overlap.
        (i + 1) % n == j || (j + 1) % n == i
    })
}

/// First place where an open polyline crosses itself, if any.
pub fn polyline_self_intersection(points: &[Vec2]) -> Option<Vec2> {
    if points.len() < 3 {
        return None;
    }
    let segs: Vec<(Vec2, Vec2)> = points.windows(2).map(|w| (w[0], w[1])).collect();
    first_crossing(&segs, |i, j| i + 1 == j || j + 1 == i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bow_tie_self_intersects_and_square_does_not() {
        let bow = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 1.0),
        ];
        assert!(polygon_self_intersection(&bow).is_some());
        let sq = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ];
        assert!(polygon_self_intersection(&sq).is_none());
    }
}
