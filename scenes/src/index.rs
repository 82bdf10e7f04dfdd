//! Spatial indexes over segments (R-trees from `rstar`), so crossing and proximity
//! queries cost about log n each however large the block is: the raw segment tree, the
//! block's walls ([`WallIndex`], with the one "walls crossed by a segment" query), the
//! block with its nodes and outline ([`BlockIndex`]), closed rings ([`Rings`]) and a placed
//! part ([`PlacedPart`]).

use crate::block::Block;
use crate::geom::{point_segment_distance, segment_intersection, SegmentHit, Vec2};
use crate::pattern::Contour;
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

/// The block's wall segments in an R-tree, owning what it indexes: the one "walls crossed
/// by a segment" query the planner's crossings, the twin's plunges and the physics share.
#[derive(Clone)]
pub struct WallIndex {
    /// Every wall segment, and the wall it belongs to.
    segments: Vec<(Vec2, Vec2)>,
    segment_wall: Vec<usize>,
    /// Arc length along its wall at the start of each segment.
    segment_start: Vec<f64>,
    tree: RTree<SegmentEnvelope>,
}

/// Where a segment crosses a wall.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallHit {
    pub wall: usize,
    /// The wall segment crossed.
    pub segment: usize,
    /// Arc length along the wall to the crossing, mm.
    pub wall_s_mm: f64,
    /// Parameter along the query segment (0 at its start, 1 at its end).
    pub t: f64,
    pub at: Vec2,
}

impl WallIndex {
    pub fn new(block: &Block) -> Self {
        let mut segments = Vec::new();
        let mut segment_wall = Vec::new();
        let mut segment_start = Vec::new();
        for (i, w) in block.walls.iter().enumerate() {
            let mut acc = 0.0;
            for s in w.points.windows(2) {
                segments.push((s[0], s[1]));
                segment_wall.push(i);
                segment_start.push(acc);
                acc += s[0].dist(s[1]);
            }
        }
        let tree = segment_tree(&segments, 0.0);
        WallIndex {
            segments,
            segment_wall,
            segment_start,
            tree,
        }
    }

    /// Segment `si`: its end points.
    pub fn segment(&self, si: usize) -> (Vec2, Vec2) {
        self.segments[si]
    }

    /// The wall segment `si` belongs to.
    pub fn segment_wall(&self, si: usize) -> usize {
        self.segment_wall[si]
    }

    /// Arc length along its wall at the start of segment `si`, mm.
    pub fn segment_start_mm(&self, si: usize) -> f64 {
        self.segment_start[si]
    }

    /// Segments whose boxes come within `r` of the box `lo..hi`.
    pub fn segments_near(&self, lo: Vec2, hi: Vec2, r: f64) -> impl Iterator<Item = usize> + '_ {
        let env = aabb(lo - Vec2::new(r, r), hi + Vec2::new(r, r));
        self.tree
            .locate_in_envelope_intersecting(&env)
            .map(|g| g.data)
    }

    /// Every crossing of the segment `p..q` with a wall segment (a collinear overlap counts,
    /// at a point of the overlap), sorted by wall, then by the place along it.
    pub fn crossings(&self, p: Vec2, q: Vec2) -> Vec<WallHit> {
        let lo = Vec2::new(p.x.min(q.x), p.y.min(q.y));
        let hi = Vec2::new(p.x.max(q.x), p.y.max(q.y));
        let mut hits: Vec<WallHit> = self
            .segments_near(lo, hi, 0.0)
            .filter_map(|si| {
                let (a, b) = self.segments[si];
                let (t, u, at) = match segment_intersection(p, q, a, b)? {
                    SegmentHit::Point { t, u, at } => (t, u, at),
                    SegmentHit::Overlap { at } => {
                        let (_, u) = point_segment_distance(at, a, b);
                        let (_, t) = point_segment_distance(at, p, q);
                        (t, u, at)
                    }
                };
                Some(WallHit {
                    wall: self.segment_wall[si],
                    segment: si,
                    wall_s_mm: self.segment_start[si] + u * a.dist(b),
                    t,
                    at,
                })
            })
            .collect();
        hits.sort_by(|x, y| {
            x.wall
                .cmp(&y.wall)
                .then(x.wall_s_mm.total_cmp(&y.wall_s_mm))
        });
        hits
    }

    /// The walls the segment `p..q` crosses, each once, in index order.
    pub fn walls_crossed(&self, p: Vec2, q: Vec2) -> Vec<usize> {
        let mut walls: Vec<usize> = self.crossings(p, q).iter().map(|h| h.wall).collect();
        walls.dedup();
        walls
    }

    /// The walls any edge of the closed `rings` crosses.
    pub fn walls_crossed_by_rings(&self, rings: &[Vec<Vec2>]) -> std::collections::BTreeSet<usize> {
        let mut out = std::collections::BTreeSet::new();
        for ring in rings {
            let n = ring.len();
            for k in 0..n {
                out.extend(self.walls_crossed(ring[k], ring[(k + 1) % n]));
            }
        }
        out
    }
}

/// The block's walls and nodes, indexed.
pub struct BlockIndex<'b> {
    block: &'b Block,
    walls: WallIndex,
    nodes: RTree<GeomWithData<[f64; 2], usize>>,
    /// Walls meeting at each node.
    node_walls: Vec<Vec<usize>>,
    /// The block outline, indexed.
    outline: Rings,
    /// A box wholly inside the outline (its bounding box shrunk by the deepest inward reach
    /// of an outline vertex, kept only if no outline edge enters it): points in it need no
    /// query.
    outline_inner_box: Option<(Vec2, Vec2)>,
    /// The block's unknown regions, indexed (`None` when it has none).
    unknown: Option<Rings>,
}

impl<'b> BlockIndex<'b> {
    pub fn new(block: &'b Block) -> Self {
        let walls = WallIndex::new(block);
        let nodes = RTree::bulk_load(
            block
                .nodes
                .iter()
                .enumerate()
                .map(|(i, p)| GeomWithData::new([p.x, p.y], i))
                .collect(),
        );
        let mut node_walls = vec![Vec::new(); block.nodes.len()];
        for (i, w) in block.walls.iter().enumerate() {
            if let Some(l) = node_walls.get_mut(w.a) {
                l.push(i);
            }
            if w.b != w.a {
                if let Some(l) = node_walls.get_mut(w.b) {
                    l.push(i);
                }
            }
        }
        let outline = Rings::new(std::slice::from_ref(&block.outline));
        let outline_inner_box = inner_box(&block.outline);
        let unknown = (!block.unknown.is_empty()).then(|| Rings::new(&block.unknown));
        BlockIndex {
            block,
            walls,
            nodes,
            node_walls,
            outline,
            outline_inner_box,
            unknown,
        }
    }

    /// Whether the part keeps `margin` clear of every unknown region and holds none in
    /// its material (an unknown region is unusable: its cells, and so its cuts, are not
    /// known).
    pub fn clear_of_unknown(&self, part: &PlacedPart, margin: f64) -> bool {
        let Some(unknown) = &self.unknown else {
            return true;
        };
        let edges_clear = part.contours.iter().all(|c| {
            let n = c.points.len();
            (0..n).all(|i| {
                let (a, b) = (c.points[i], c.points[(i + 1) % n]);
                !unknown.contains(a) && !unknown.near_segment(a, b, margin)
            })
        });
        edges_clear
            && self
                .block
                .unknown
                .iter()
                .all(|region| region.first().is_none_or(|p| !part.contains(*p)))
    }

    /// The block indexed.
    pub fn block(&self) -> &'b Block {
        self.block
    }

    /// Its wall segments, indexed.
    pub fn walls(&self) -> &WallIndex {
        &self.walls
    }

    /// Segments whose boxes come within `r` of the box `lo..hi`.
    pub fn segments_near(&self, lo: Vec2, hi: Vec2, r: f64) -> impl Iterator<Item = usize> + '_ {
        self.walls.segments_near(lo, hi, r)
    }

    /// Segment `si`: its end points.
    pub fn segment(&self, si: usize) -> (Vec2, Vec2) {
        self.walls.segment(si)
    }

    /// The wall segment `si` belongs to.
    pub fn segment_wall(&self, si: usize) -> usize {
        self.walls.segment_wall(si)
    }

    /// The walls meeting at `node`.
    pub fn walls_at(&self, node: usize) -> &[usize] {
        &self.node_walls[node]
    }

    /// The block's outline, indexed.
    pub fn outline(&self) -> &Rings {
        &self.outline
    }

    /// A box wholly inside the outline, if the outline has one (see the field).
    pub fn outline_inner_box(&self) -> Option<(Vec2, Vec2)> {
        self.outline_inner_box
    }

    /// Distance from `p` to the nearest node.
    pub fn nearest_node(&self, p: Vec2) -> Option<(usize, f64)> {
        self.nodes
            .nearest_neighbor(&[p.x, p.y])
            .map(|g| (g.data, self.block.nodes[g.data].dist(p)))
    }
}

/// See [`BlockIndex::outline_inner_box`].
fn inner_box(outline: &[Vec2]) -> Option<(Vec2, Vec2)> {
    let (lo, hi) = crate::geom::bounding_box(outline.iter().copied())?;
    let reach = outline
        .iter()
        .map(|p| (p.x - lo.x).min(hi.x - p.x).min(p.y - lo.y).min(hi.y - p.y))
        .fold(0.0, f64::max)
        + 1e-6;
    let (blo, bhi) = (lo + Vec2::new(reach, reach), hi - Vec2::new(reach, reach));
    if blo.x >= bhi.x
        || blo.y >= bhi.y
        || !crate::geom::point_in_polygon(blo.lerp(bhi, 0.5), outline)
    {
        return None;
    }
    let corners = [blo, Vec2::new(bhi.x, blo.y), bhi, Vec2::new(blo.x, bhi.y)];
    let n = outline.len();
    for i in 0..n {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        let inside = |p: Vec2| p.x > blo.x && p.x < bhi.x && p.y > blo.y && p.y < bhi.y;
        if inside(a)
            || inside(b)
            || (0..4).any(|k| {
                crate::geom::segment_intersection(a, b, corners[k], corners[(k + 1) % 4]).is_some()
            })
        {
            return None;
        }
    }
    Some((blo, bhi))
}

/// Closed rings (polygon boundaries) with an R-tree over their edges: even-odd
/// containment by a ray cast and distance to the boundary, each about log n.
pub struct Rings {
    pub segments: Vec<(Vec2, Vec2)>,
    pub segment_ring: Vec<usize>,
    tree: RTree<SegmentEnvelope>,
    x_max: f64,
}

impl Rings {
    pub fn new(rings: &[Vec<Vec2>]) -> Self {
        let mut segments = Vec::new();
        let mut segment_ring = Vec::new();
        let mut x_max = f64::NEG_INFINITY;
        for (ri, r) in rings.iter().enumerate() {
            let n = r.len();
            for i in 0..n {
                segments.push((r[i], r[(i + 1) % n]));
                segment_ring.push(ri);
                x_max = x_max.max(r[i].x);
            }
        }
        let tree = segment_tree(&segments, 0.0);
        Rings {
            segments,
            segment_ring,
            tree,
            x_max,
        }
    }

    /// Inside an odd number of rings (the same rule as [`crate::geom::point_in_polygon`],
    /// counting crossings of a ray to +x).
    pub fn contains(&self, p: Vec2) -> bool {
        if p.x > self.x_max {
            return false;
        }
        let env = aabb(p, Vec2::new(self.x_max + 1.0, p.y));
        let mut inside = false;
        for g in self.tree.locate_in_envelope_intersecting(&env) {
            let (a, b) = self.segments[g.data];
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// Distance to the nearest edge (searching up to `limit`; beyond: `limit`).
    pub fn distance(&self, p: Vec2, limit: f64) -> f64 {
        let env = aabb(p - Vec2::new(limit, limit), p + Vec2::new(limit, limit));
        self.tree
            .locate_in_envelope_intersecting(&env)
            .map(|g| {
                let (a, b) = self.segments[g.data];
                point_segment_distance(p, a, b).0
            })
            .fold(limit, f64::min)
    }

    /// Whether any edge comes within `r` of the segment `a..b`.
    pub fn near_segment(&self, a: Vec2, b: Vec2, r: f64) -> bool {
        let env = aabb(
            Vec2::new(a.x.min(b.x) - r, a.y.min(b.y) - r),
            Vec2::new(a.x.max(b.x) + r, a.y.max(b.y) + r),
        );
        self.tree.locate_in_envelope_intersecting(&env).any(|g| {
            let (c, d) = self.segments[g.data];
            crate::geom::segment_intersection(a, b, c, d).is_some()
                || point_segment_distance(a, c, d).0 < r
                || point_segment_distance(b, c, d).0 < r
                || point_segment_distance(c, a, b).0 < r
                || point_segment_distance(d, a, b).0 < r
        })
    }
}

/// A part's contours where the placement puts them, indexed.
pub struct PlacedPart {
    pub contours: Vec<Contour>,
    pub rings: Rings,
}

impl PlacedPart {
    pub fn new(contours: Vec<Contour>) -> Self {
        let rings = Rings::new(
            &contours
                .iter()
                .map(|c| c.points.clone())
                .collect::<Vec<_>>(),
        );
        PlacedPart { contours, rings }
    }

    /// Inside the part's material: inside an odd number of its contours.
    pub fn contains(&self, p: Vec2) -> bool {
        self.rings.contains(p)
    }

    /// Distance to the nearest contour (searching up to `limit`; beyond: `limit`).
    pub fn distance_to_contour(&self, p: Vec2, limit: f64) -> f64 {
        self.rings.distance(p, limit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_regions_inside_on_or_near_a_part_are_not_clear() {
        let square = |x: f64, y: f64, r: f64| {
            vec![
                Vec2::new(x - r, y - r),
                Vec2::new(x + r, y - r),
                Vec2::new(x + r, y + r),
                Vec2::new(x - r, y + r),
            ]
        };
        let part = PlacedPart::new(vec![Contour {
            points: square(100.0, 100.0, 50.0),
            hole: false,
            depth: 0,
            origin: "test".into(),
        }]);
        let clear = |region: Vec<Vec2>| {
            let mut block = Block::empty(square(100.0, 100.0, 100.0));
            block.unknown = vec![region];
            BlockIndex::new(&block).clear_of_unknown(&part, 6.0)
        };
        assert!(!clear(square(100.0, 100.0, 20.0)), "inside the part");
        assert!(!clear(square(150.0, 100.0, 5.0)), "on its contour");
        assert!(!clear(square(158.0, 100.0, 5.0)), "3 mm from its contour");
        assert!(clear(square(170.0, 100.0, 5.0)), "15 mm away");
        let mut none = Block::empty(square(100.0, 100.0, 100.0));
        none.unknown.clear();
        assert!(BlockIndex::new(&none).clear_of_unknown(&part, 6.0));
    }

    #[test]
    fn inner_box_of_a_ragged_rectangle_and_none_for_a_notched_outline() {
        let rect = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(50.0, 3.0),
            Vec2::new(100.0, 0.0),
            Vec2::new(100.0, 80.0),
            Vec2::new(0.0, 80.0),
        ];
        let (lo, hi) = inner_box(&rect).expect("box");
        assert!(
            lo.y >= 3.0 && hi.x <= 100.0 && hi.y <= 80.0,
            "{lo:?} {hi:?}"
        );
        // A C shape: the shrunk box would cover the notch, so there is none.
        let c = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(100.0, 0.0),
            Vec2::new(100.0, 40.0),
            Vec2::new(30.0, 40.0),
            Vec2::new(30.0, 60.0),
            Vec2::new(100.0, 60.0),
            Vec2::new(100.0, 100.0),
            Vec2::new(0.0, 100.0),
        ];
        assert_eq!(inner_box(&c), None);
        let rings = Rings::new(&[c]);
        assert!(!rings.contains(Vec2::new(50.0, 50.0)));
        assert!(rings.contains(Vec2::new(50.0, 20.0)));
        assert!((rings.distance(Vec2::new(50.0, 50.0), 100.0) - 10.0).abs() < 1e-12);
    }
}
