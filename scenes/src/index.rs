//! Spatial index over segments (an R-tree from `rstar`), so crossing and proximity queries
//! cost about log n each however large the block is.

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
