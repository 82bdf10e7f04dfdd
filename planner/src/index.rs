//! Spatial indexes the planner queries many times: the block's wall segments and nodes
//! (built once per plan) and a placed part's contour segments (once per placement).

use rstar::primitives::GeomWithData;
use rstar::RTree;
use scenes::geom::{point_segment_distance, Vec2};
use scenes::index::{aabb, segment_tree, SegmentEnvelope};
use scenes::pattern::Contour;
use scenes::Block;

/// The block's walls and nodes, indexed.
pub struct BlockIndex<'b> {
    pub block: &'b Block,
    /// Every wall segment, and the wall it belongs to.
    pub segments: Vec<(Vec2, Vec2)>,
    pub segment_wall: Vec<usize>,
    /// Arc length along its wall at the start of each segment.
    pub segment_start: Vec<f64>,
    tree: RTree<SegmentEnvelope>,
    nodes: RTree<GeomWithData<[f64; 2], usize>>,
    /// Walls meeting at each node.
    pub node_walls: Vec<Vec<usize>>,
    /// The block outline, indexed.
    pub outline: Rings,
    /// A box wholly inside the outline (its bounding box shrunk by the deepest inward reach
    /// of an outline vertex, kept only if no outline edge enters it): points in it need no
    /// query.
    pub outline_inner_box: Option<(Vec2, Vec2)>,
    /// The block's unknown regions, indexed (`None` when it has none).
    pub unknown: Option<Rings>,
}

impl<'b> BlockIndex<'b> {
    pub fn new(block: &'b Block) -> Self {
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
            segments,
            segment_wall,
            segment_start,
            tree,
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

    /// Segments whose boxes come within `r` of the box `lo..hi`.
    pub fn segments_near(&self, lo: Vec2, hi: Vec2, r: f64) -> impl Iterator<Item = usize> + '_ {
        let env = aabb(lo - Vec2::new(r, r), hi + Vec2::new(r, r));
        self.tree
            .locate_in_envelope_intersecting(&env)
            .map(|g| g.data)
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
    let (lo, hi) = scenes::geom::bounding_box(outline.iter().copied())?;
    let reach = outline
        .iter()
        .map(|p| (p.x - lo.x).min(hi.x - p.x).min(p.y - lo.y).min(hi.y - p.y))
        .fold(0.0, f64::max)
        + 1e-6;
    let (blo, bhi) = (lo + Vec2::new(reach, reach), hi - Vec2::new(reach, reach));
    if blo.x >= bhi.x
        || blo.y >= bhi.y
        || !scenes::geom::point_in_polygon(blo.lerp(bhi, 0.5), outline)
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
                scenes::geom::segment_intersection(a, b, corners[k], corners[(k + 1) % 4]).is_some()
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

    /// Inside an odd number of rings (the same rule as [`scenes::geom::point_in_polygon`],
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
            scenes::geom::segment_intersection(a, b, c, d).is_some()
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
