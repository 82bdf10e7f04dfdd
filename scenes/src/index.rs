//! Spatial indexes over segments, so crossing and proximity queries cost about the same
//! however large the block is: the raw segment tree (`rstar`, for one-off queries, in
//! [`crate::crossings`]), uniform
//! grids of segments' boxes for the repeated ones, the block's walls ([`WallIndex`], with the one "walls crossed by a segment" query), the
//! block with its nodes and outline ([`BlockIndex`]), closed rings ([`Rings`]) and a placed
//! part ([`PlacedPart`]).

use crate::block::Block;
pub use crate::crossings::{aabb, segment_tree, SegmentEnvelope};
use crate::geom::{point_segment_distance, segment_intersection, SegmentHit, Vec2};
use crate::pattern::Contour;
use rstar::{primitives::GeomWithData, RTree};

/// Segments' bounding boxes binned on a uniform grid: for the block's walls (many short
/// segments, evenly spread) a box query costs a few bins, several times less than the
/// R-tree's descent. Each segment is listed in every bin its box meets and reported once,
/// from the first bin of the query its box meets.
#[derive(Clone)]
struct SegmentGrid {
    lo: Vec2,
    /// A bin's width and height, mm.
    cell: Vec2,
    nx: usize,
    ny: usize,
    /// Bin `b` holds `items[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
    /// Each segment's box, and its first bin.
    boxes: Vec<(Vec2, Vec2, usize, usize)>,
}

/// The bin of coordinate `v` on an axis from `lo` in bins of `c`, clamped to the `n` bins
/// (a coordinate that is not a number: the first).
fn bin_of(v: f64, lo: f64, c: f64, n: usize) -> usize {
    // `max` takes 0 over NaN.
    (((v - lo) / c).floor().max(0.0) as usize).min(n - 1)
}

impl SegmentGrid {
    /// Square bins of about the mean segment's length, at most about four per segment.
    fn new(segments: &[(Vec2, Vec2)]) -> Self {
        Self::binned(segments, false, 0.0)
    }

    /// Horizontal strips (one bin across) of about the mean segment's height: for
    /// queries along a horizontal ray.
    fn strips(segments: &[(Vec2, Vec2)]) -> Self {
        Self::binned(segments, true, 0.0)
    }

    fn binned(segments: &[(Vec2, Vec2)], strips: bool, min_bin_mm: f64) -> Self {
        let finite = |p: Vec2| p.x.is_finite() && p.y.is_finite();
        let kept = || segments.iter().filter(|(a, b)| finite(*a) && finite(*b));
        let (mut lo, mut hi) = (Vec2::new(f64::MAX, f64::MAX), Vec2::new(f64::MIN, f64::MIN));
        let (mut n, mut length) = (0usize, 0.0);
        for &(a, b) in kept() {
            lo = Vec2::new(lo.x.min(a.x.min(b.x)), lo.y.min(a.y.min(b.y)));
            hi = Vec2::new(hi.x.max(a.x.max(b.x)), hi.y.max(a.y.max(b.y)));
            n += 1;
            length += if strips { (a.y - b.y).abs() } else { a.dist(b) };
        }
        if n == 0 {
            lo = Vec2::ZERO;
            hi = Vec2::ZERO;
        }
        let span = hi - lo;
        let mut cell_mm = (length / n.max(1) as f64).max(min_bin_mm).max(1e-3);
        // Keep the bins within a few per segment whatever the spread.
        let bins_for = |c: f64| {
            let across = if strips {
                1.0
            } else {
                (span.x / c).floor() + 1.0
            };
            across * ((span.y / c).floor() + 1.0)
        };
        while bins_for(cell_mm) > 4.0 * n.max(1) as f64 + 16.0 {
            cell_mm *= 2.0;
        }
        let cell = Vec2::new(if strips { span.x + 1.0 } else { cell_mm }, cell_mm);
        let nx = (span.x / cell.x).floor() as usize + 1;
        let ny = (span.y / cell.y).floor() as usize + 1;
        let bin = bin_of;
        let boxes: Vec<(Vec2, Vec2, usize, usize)> = segments
            .iter()
            .map(|&(a, b)| {
                let (l, h) = (
                    Vec2::new(a.x.min(b.x), a.y.min(b.y)),
                    Vec2::new(a.x.max(b.x), a.y.max(b.y)),
                );
                (l, h, bin(l.x, lo.x, cell.x, nx), bin(l.y, lo.y, cell.y, ny))
            })
            .collect();
        let mut counts = vec![0u32; nx * ny + 1];
        let spans: Vec<Option<(usize, usize, usize, usize)>> = segments
            .iter()
            .zip(&boxes)
            .map(|(&(a, b), &(_, h, x0, y0))| {
                (finite(a) && finite(b)).then(|| {
                    (
                        x0,
                        bin(h.x, lo.x, cell.x, nx),
                        y0,
                        bin(h.y, lo.y, cell.y, ny),
                    )
                })
            })
            .collect();
        for &(x0, x1, y0, y1) in spans.iter().flatten() {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    counts[y * nx + x + 1] += 1;
                }
            }
        }
        for b in 1..counts.len() {
            counts[b] += counts[b - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; counts[nx * ny] as usize];
        for (si, span) in spans.iter().enumerate() {
            let Some((x0, x1, y0, y1)) = *span else {
                continue;
            };
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let b = y * nx + x;
                    items[fill[b] as usize] = si as u32;
                    fill[b] += 1;
                }
            }
        }
        SegmentGrid {
            lo,
            cell,
            nx,
            ny,
            start: counts,
            items,
            boxes,
        }
    }

    /// Segments whose boxes meet the box `lo..hi` (edges included), each once.
    fn query(&self, lo: Vec2, hi: Vec2) -> GridQuery<'_> {
        let bin = bin_of;
        let (cx, cy) = (self.cell.x, self.cell.y);
        let (x0, x1) = (
            bin(lo.x, self.lo.x, cx, self.nx),
            bin(hi.x, self.lo.x, cx, self.nx),
        );
        let (y0, y1) = (
            bin(lo.y, self.lo.y, cy, self.ny),
            bin(hi.y, self.lo.y, cy, self.ny),
        );
        let first = y0 * self.nx + x0;
        GridQuery {
            grid: self,
            lo,
            hi,
            x0,
            x1,
            y0,
            y1,
            x: x0,
            y: y0,
            at: self.start[first] as usize,
            end: self.start[first + 1] as usize,
        }
    }
}

/// The walk of a [`SegmentGrid`] query over its bins.
struct GridQuery<'g> {
    grid: &'g SegmentGrid,
    lo: Vec2,
    hi: Vec2,
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
    x: usize,
    y: usize,
    at: usize,
    end: usize,
}

impl Iterator for GridQuery<'_> {
    type Item = usize;

    fn next(&mut self) -> Option<usize> {
        let g = self.grid;
        loop {
            while self.at < self.end {
                let si = g.items[self.at] as usize;
                self.at += 1;
                let (l, h, sx, sy) = g.boxes[si];
                if sx.max(self.x0) == self.x
                    && sy.max(self.y0) == self.y
                    && l.x <= self.hi.x
                    && self.lo.x <= h.x
                    && l.y <= self.hi.y
                    && self.lo.y <= h.y
                {
                    return Some(si);
                }
            }
            if self.x < self.x1 {
                self.x += 1;
            } else if self.y < self.y1 {
                self.x = self.x0;
                self.y += 1;
            } else {
                return None;
            }
            let b = self.y * g.nx + self.x;
            self.at = g.start[b] as usize;
            self.end = g.start[b + 1] as usize;
        }
    }
}

/// The block's wall segments binned on a grid, owning what it indexes: the one "walls crossed
/// by a segment" query the planner's crossings, the twin's plunges and the physics share.
#[derive(Clone)]
pub struct WallIndex {
    /// Every wall segment, and the wall it belongs to.
    segments: Vec<(Vec2, Vec2)>,
    segment_wall: Vec<usize>,
    /// Arc length along its wall at the start of each segment.
    segment_start: Vec<f64>,
    grid: SegmentGrid,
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
        let all: Vec<(usize, f64, f64)> = (0..block.walls.len())
            .map(|i| (i, 0.0, f64::INFINITY))
            .collect();
        Self::of_stretches(block, &all, 0.0)
    }

    /// The index of stretches of walls: (wall, from, to) in arc length from its node `a`,
    /// mm (wall indices and arc lengths stay the wall's), in bins of at least
    /// `min_bin_mm` (short stretches among long ones: fewer bins a query).
    pub fn of_stretches(block: &Block, stretches: &[(usize, f64, f64)], min_bin_mm: f64) -> Self {
        let mut segments = Vec::new();
        let mut segment_wall = Vec::new();
        let mut segment_start = Vec::new();
        for &(i, from, to) in stretches {
            let Some(w) = block.walls.get(i) else {
                continue;
            };
            let mut acc = 0.0;
            for s in w.points.windows(2) {
                let l = s[0].dist(s[1]);
                let (u0, u1) = (from.max(acc), to.min(acc + l));
                if u1 > u0 || (l == 0.0 && from <= acc && acc <= to) {
                    // Whole segments exactly as they are.
                    let at = |u: f64| {
                        if u <= acc || l == 0.0 {
                            s[0]
                        } else if u >= acc + l {
                            s[1]
                        } else {
                            s[0].lerp(s[1], (u - acc) / l)
                        }
                    };
                    segments.push((at(u0), at(u1)));
                    segment_wall.push(i);
                    segment_start.push(u0);
                }
                acc += l;
            }
        }
        let grid = SegmentGrid::binned(&segments, false, min_bin_mm);
        WallIndex {
            segments,
            segment_wall,
            segment_start,
            grid,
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
        self.grid.query(lo - Vec2::new(r, r), hi + Vec2::new(r, r))
    }

    /// Every crossing of the segment `p..q` with a wall segment (a collinear overlap counts,
    /// at a point of the overlap), sorted by wall, then by the place along it.
    pub fn crossings(&self, p: Vec2, q: Vec2) -> Vec<WallHit> {
        let lo = Vec2::new(p.x.min(q.x), p.y.min(q.y));
        let hi = Vec2::new(p.x.max(q.x), p.y.max(q.y));
        let mut hits: Vec<WallHit> = self
            .segments_near(lo, hi, 0.0)
            .filter_map(|si| self.hit(p, q, si))
            .collect();
        hits.sort_by(|x, y| {
            x.wall
                .cmp(&y.wall)
                .then(x.wall_s_mm.total_cmp(&y.wall_s_mm))
        });
        hits
    }

    /// Where the segment `p..q` crosses wall segment `si`, if it does.
    fn hit(&self, p: Vec2, q: Vec2, si: usize) -> Option<WallHit> {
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
    }

    /// Every crossing of each of `edges` with a wall segment, as [`WallIndex::crossings`]
    /// finds them (in no particular order): `found(edge, hit)`. Consecutive edges of a
    /// path share one grid query per run of about a cell's span, so a contour of many
    /// short edges costs far fewer queries than an edge at a time.
    pub fn crossings_along(&self, edges: &[(Vec2, Vec2)], mut found: impl FnMut(usize, WallHit)) {
        const RUN_SPAN_MM: f64 = 8.0;
        const RUN_EDGES: usize = 32;
        let boxed = |(p, q): (Vec2, Vec2)| {
            (
                Vec2::new(p.x.min(q.x), p.y.min(q.y)),
                Vec2::new(p.x.max(q.x), p.y.max(q.y)),
            )
        };
        let mut near: Vec<(usize, Vec2, Vec2)> = Vec::new();
        let mut first = 0;
        while first < edges.len() {
            // The run: edges while their joint box stays within the span.
            let (mut lo, mut hi) = boxed(edges[first]);
            let mut end = first + 1;
            while end < edges.len() && end - first < RUN_EDGES {
                let (l, h) = boxed(edges[end]);
                let (l2, h2) = (
                    Vec2::new(lo.x.min(l.x), lo.y.min(l.y)),
                    Vec2::new(hi.x.max(h.x), hi.y.max(h.y)),
                );
                if (h2.x - l2.x).max(h2.y - l2.y) > RUN_SPAN_MM {
                    break;
                }
                (lo, hi) = (l2, h2);
                end += 1;
            }
            near.clear();
            near.extend(self.segments_near(lo, hi, 0.0).map(|si| {
                let (l, h) = boxed(self.segments[si]);
                (si, l, h)
            }));
            for (k, &(p, q)) in edges.iter().enumerate().take(end).skip(first) {
                let (l, h) = boxed((p, q));
                // The same boxes the single query would meet (its envelope test is
                // inclusive).
                for &(si, sl, sh) in &near {
                    if sl.x <= h.x && l.x <= sh.x && sl.y <= h.y && l.y <= sh.y {
                        if let Some(hit) = self.hit(p, q, si) {
                            found(k, hit);
                        }
                    }
                }
            }
            first = end;
        }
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
    /// Each wall's length, mm.
    wall_lengths: Vec<f64>,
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
    /// The nodes in a uniform grid, for the nearest-node query the planner asks at every
    /// candidate cut.
    node_grid: NodeGrid,
}

/// Points binned in square cells (a compressed row of indices per cell): the nearest point
/// by rings of cells around the query's, stopping once no further ring can hold a nearer
/// one. Exact, as the R-tree's query is; several times cheaper for dense, even points.
struct NodeGrid {
    origin: Vec2,
    cell_mm: f64,
    nx: usize,
    ny: usize,
    /// Cell `c` holds `items[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl NodeGrid {
    fn new(points: &[Vec2], cell_mm: f64) -> Self {
        let (lo, hi) = crate::geom::bounding_box(points.iter().copied()).unwrap_or_default();
        let cell_mm = if cell_mm.is_finite() && cell_mm > 0.0 {
            cell_mm
        } else {
            1.0
        };
        // At most about four million cells, however far apart the points lie.
        let span = (hi - lo).x.max((hi - lo).y);
        let cell_mm = cell_mm.max(span / 2048.0);
        let nx = (((hi.x - lo.x) / cell_mm).floor() as usize + 1).max(1);
        let ny = (((hi.y - lo.y) / cell_mm).floor() as usize + 1).max(1);
        let cell_of = |p: Vec2| {
            let i = (((p.x - lo.x) / cell_mm).floor().max(0.0) as usize).min(nx - 1);
            let j = (((p.y - lo.y) / cell_mm).floor().max(0.0) as usize).min(ny - 1);
            j * nx + i
        };
        let mut starts = vec![0u32; nx * ny + 1];
        for p in points {
            starts[cell_of(*p) + 1] += 1;
        }
        for c in 0..nx * ny {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut items = vec![0u32; points.len()];
        for (k, p) in points.iter().enumerate() {
            let c = cell_of(*p);
            items[fill[c] as usize] = k as u32;
            fill[c] += 1;
        }
        NodeGrid {
            origin: lo,
            cell_mm,
            nx,
            ny,
            starts,
            items,
        }
    }

    /// The nearest of `points` (those the grid was built from) to `p`, when `p` lies over
    /// the grid; `None` off it (the caller asks the tree).
    fn nearest(&self, points: &[Vec2], p: Vec2) -> Option<(usize, f64)> {
        let fx = (p.x - self.origin.x) / self.cell_mm;
        let fy = (p.y - self.origin.y) / self.cell_mm;
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx as f64 && fy < self.ny as f64) {
            return None;
        }
        let (ci, cj) = (fx as usize, fy as usize);
        let mut best: Option<(usize, f64)> = None;
        let max_ring = self.nx.max(self.ny);
        for ring in 0..=max_ring {
            let (i0, i1) = (ci as i64 - ring as i64, ci as i64 + ring as i64);
            let (j0, j1) = (cj as i64 - ring as i64, cj as i64 + ring as i64);
            for j in j0..=j1 {
                if j < 0 || j >= self.ny as i64 {
                    continue;
                }
                let edge_row = j == j0 || j == j1;
                let mut i = i0;
                while i <= i1 {
                    if i >= 0 && i < self.nx as i64 {
                        let c = j as usize * self.nx + i as usize;
                        for &k in &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
                        {
                            let d = points[k as usize].dist(p);
                            if best.is_none_or(|(_, b)| d < b) {
                                best = Some((k as usize, d));
                            }
                        }
                    }
                    // Inner rows visit only the ring's two end cells.
                    i = if edge_row || i == i1 { i + 1 } else { i1 };
                }
            }
            // Every cell beyond this ring lies at least `ring` cells from `p`'s.
            if best.is_some_and(|(_, d)| d <= ring as f64 * self.cell_mm) {
                break;
            }
        }
        best
    }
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
        let node_grid = NodeGrid::new(&block.nodes, 0.5 * block.cell_mm);
        BlockIndex {
            block,
            wall_lengths: block.walls.iter().map(|w| w.length_mm()).collect(),
            walls,
            nodes,
            node_walls,
            outline,
            outline_inner_box,
            unknown,
            node_grid,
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

    /// Wall `w`'s length ([`crate::block::Wall::length_mm`]), mm.
    pub fn wall_length_mm(&self, w: usize) -> f64 {
        self.wall_lengths[w]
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
        if let Some(hit) = self.node_grid.nearest(&self.block.nodes, p) {
            return Some(hit);
        }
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

/// Closed rings (polygon boundaries) with grids over their edges: even-odd
/// containment by a ray cast and distance to the boundary, each a few bins.
///
/// The index is built once in the rings' own frame and shared: the same rings moved
/// rigidly ([`Rings::moved`], a placed part) answer in that frame, the query point carried
/// back into it, so a placement costs no tree of its own.
pub struct Rings {
    /// The edges where the rings are (moved, when they were).
    pub segments: Vec<(Vec2, Vec2)>,
    pub segment_ring: Vec<usize>,
    local: std::sync::Arc<LocalRings>,
    /// From where the rings are into their own frame: (cos, sin) of minus the turn, and
    /// the move; `None` when they were not moved.
    to_local: Option<(f64, f64, Vec2)>,
}

/// The rings in their own frame, indexed.
struct LocalRings {
    segments: Vec<(Vec2, Vec2)>,
    /// For the box queries (distance, proximity).
    grid: SegmentGrid,
    /// For the ray of [`Rings::contains`].
    strips: SegmentGrid,
    x_max: f64,
}

/// The half-width of the box [`Rings::distance`] searches first, mm.
const NEAR_FIRST_MM: f64 = 1.5;

impl LocalRings {
    /// The least distance from `p` to an edge whose box meets the square of half-width
    /// `r` around it (infinite when none does).
    fn nearest_in_box(&self, p: Vec2, r: f64) -> f64 {
        self.grid
            .query(p - Vec2::new(r, r), p + Vec2::new(r, r))
            .map(|si| {
                let (a, b) = self.segments[si];
                point_segment_distance(p, a, b).0
            })
            .fold(f64::INFINITY, f64::min)
    }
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
        let (grid, strips) = (SegmentGrid::new(&segments), SegmentGrid::strips(&segments));
        Rings {
            segments: segments.clone(),
            segment_ring,
            local: std::sync::Arc::new(LocalRings {
                segments,
                grid,
                strips,
                x_max,
            }),
            to_local: None,
        }
    }

    /// These rings turned by `angle_rad` about their origin, then moved by `t`: the edges
    /// where they land, the index shared. Only rings that were not moved themselves can
    /// be moved (a placement is taken from the part's own frame).
    pub fn moved(&self, angle_rad: f64, t: Vec2) -> Rings {
        debug_assert!(self.to_local.is_none(), "moved rings moved again");
        let (s, c) = angle_rad.sin_cos();
        let place = |p: Vec2| Vec2::new(c * p.x - s * p.y, s * p.x + c * p.y) + t;
        Rings {
            segments: self
                .local
                .segments
                .iter()
                .map(|&(a, b)| (place(a), place(b)))
                .collect(),
            segment_ring: self.segment_ring.clone(),
            local: self.local.clone(),
            to_local: Some((c, -s, t)),
        }
    }

    /// A point where the rings are, in their own frame.
    fn local_point(&self, p: Vec2) -> Vec2 {
        match self.to_local {
            None => p,
            Some((c, s, t)) => {
                let q = p - t;
                Vec2::new(c * q.x - s * q.y, s * q.x + c * q.y)
            }
        }
    }

    /// Inside an odd number of rings (the same rule as [`crate::geom::point_in_polygon`],
    /// counting crossings of a ray to +x in the rings' own frame: the parity does not
    /// depend on the ray's direction).
    pub fn contains(&self, p: Vec2) -> bool {
        let p = self.local_point(p);
        let local = &*self.local;
        if p.x > local.x_max {
            return false;
        }
        let mut inside = false;
        for si in local.strips.query(p, Vec2::new(local.x_max + 1.0, p.y)) {
            let (a, b) = local.segments[si];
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
        let p = self.local_point(p);
        // A small box first: an edge within its half-width of `p` lies in it, so a
        // distance found there within that is the nearest.
        let near = NEAR_FIRST_MM.min(limit);
        let d = self.local.nearest_in_box(p, near);
        if d <= near || near >= limit {
            return d.min(limit);
        }
        self.local.nearest_in_box(p, limit).min(limit)
    }

    /// Whether an edge comes within `r` of `p` (the same as `distance(p, l) <= r` for any
    /// `l > r`, without finding the nearest).
    pub fn within(&self, p: Vec2, r: f64) -> bool {
        let p = self.local_point(p);
        let local = &*self.local;
        local
            .grid
            .query(p - Vec2::new(r, r), p + Vec2::new(r, r))
            .any(|si| {
                let (a, b) = local.segments[si];
                point_segment_distance(p, a, b).0 <= r
            })
    }

    /// Whether any edge comes within `r` of the segment `a..b`.
    pub fn near_segment(&self, a: Vec2, b: Vec2, r: f64) -> bool {
        let (a, b) = (self.local_point(a), self.local_point(b));
        let local = &*self.local;
        let (lo, hi) = (
            Vec2::new(a.x.min(b.x) - r, a.y.min(b.y) - r),
            Vec2::new(a.x.max(b.x) + r, a.y.max(b.y) + r),
        );
        local.grid.query(lo, hi).any(|si| {
            let (c, d) = local.segments[si];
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

    /// The part whose contours in its own frame `shape` indexes (built by
    /// [`Rings::new`] from them), turned by `angle_rad` and moved by `t`; `contours` are
    /// those contours so placed. The index is shared, not rebuilt.
    pub fn moved(shape: &Rings, contours: Vec<Contour>, angle_rad: f64, t: Vec2) -> Self {
        PlacedPart {
            contours,
            rings: shape.moved(angle_rad, t),
        }
    }

    /// Inside the part's material: inside an odd number of its contours.
    pub fn contains(&self, p: Vec2) -> bool {
        self.rings.contains(p)
    }

    /// Distance to the nearest contour (searching up to `limit`; beyond: `limit`).
    pub fn distance_to_contour(&self, p: Vec2, limit: f64) -> f64 {
        self.rings.distance(p, limit)
    }

    /// Whether a contour comes within `r` of `p`.
    pub fn near_contour(&self, p: Vec2, r: f64) -> bool {
        self.rings.within(p, r)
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
    fn crossings_along_a_path_are_those_of_each_edge() {
        let block =
            crate::generate::generate(&crate::generate::Preset::Typical.params(), 200.0, 160.0, 7)
                .expect("generate")
                .block;
        let walls = WallIndex::new(&block);
        // A circle of short edges and a long straight run of a few long ones.
        let mut edges: Vec<(Vec2, Vec2)> = Vec::new();
        let ring: Vec<Vec2> = (0..300)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 300.0;
                Vec2::new(100.0 + 55.0 * a.cos(), 80.0 + 55.0 * a.sin())
            })
            .collect();
        for i in 0..ring.len() {
            edges.push((ring[i], ring[(i + 1) % ring.len()]));
        }
        edges.push((Vec2::new(5.0, 5.0), Vec2::new(190.0, 150.0)));
        edges.push((Vec2::new(190.0, 150.0), Vec2::new(20.0, 140.0)));
        let mut along: Vec<Vec<WallHit>> = vec![Vec::new(); edges.len()];
        walls.crossings_along(&edges, |k, h| along[k].push(h));
        let mut total = 0;
        for (k, &(p, q)) in edges.iter().enumerate() {
            let mut got = along[k].clone();
            got.sort_by(|x, y| {
                x.wall
                    .cmp(&y.wall)
                    .then(x.wall_s_mm.total_cmp(&y.wall_s_mm))
            });
            assert_eq!(got, walls.crossings(p, q), "edge {k}");
            total += got.len();
        }
        assert!(total > 40, "only {total} crossings");
    }

    #[test]
    fn the_segment_grid_finds_the_segments_the_tree_finds() {
        let block =
            crate::generate::generate(&crate::generate::Preset::Harsh.params(), 150.0, 120.0, 5)
                .expect("generate")
                .block;
        let walls = WallIndex::new(&block);
        let tree = segment_tree(&walls.segments, 0.0);
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut next = || rng.random::<f64>();
        let mut found = 0;
        for k in 0..4000 {
            // Boxes from points to larger than the block, over it and past its edges; a
            // segment's own box (edges touching) every tenth.
            let (lo, hi) = if k % 10 == 0 {
                let (a, b) = walls.segments[(next() * walls.segments.len() as f64) as usize];
                (
                    Vec2::new(a.x.min(b.x), a.y.min(b.y)),
                    Vec2::new(a.x.max(b.x), a.y.max(b.y)),
                )
            } else {
                let lo = Vec2::new(-30.0 + 210.0 * next(), -30.0 + 180.0 * next());
                let size = if k % 97 == 0 { 300.0 } else { 12.0 };
                (lo, lo + Vec2::new(size * next(), size * next()))
            };
            let mut by_grid: Vec<usize> = walls.segments_near(lo, hi, 0.0).collect();
            let n = by_grid.len();
            by_grid.sort_unstable();
            by_grid.dedup();
            assert_eq!(
                by_grid.len(),
                n,
                "a segment reported twice for {lo:?}..{hi:?}"
            );
            let mut by_tree: Vec<usize> = tree
                .locate_in_envelope_intersecting(&aabb(lo, hi))
                .map(|g| g.data)
                .collect();
            by_tree.sort_unstable();
            assert_eq!(by_grid, by_tree, "{lo:?}..{hi:?}");
            found += n;
        }
        assert!(found > 5_000, "{found} segments found in all");
        // No segments: nothing found anywhere.
        let empty = WallIndex::new(&Block::empty(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 10.0),
        ]));
        assert_eq!(
            empty
                .segments_near(Vec2::ZERO, Vec2::new(5.0, 5.0), 1.0)
                .count(),
            0
        );
    }

    #[test]
    fn the_node_grid_finds_the_nodes_the_tree_finds() {
        let block =
            crate::generate::generate(&crate::generate::Preset::Harsh.params(), 150.0, 120.0, 3)
                .expect("generate")
                .block;
        let index = BlockIndex::new(&block);
        let mut state = 99u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut on_grid, mut off_grid) = (0, 0);
        for _ in 0..5000 {
            // Over the block and a little past it.
            let p = Vec2::new(-20.0 + 190.0 * next(), -20.0 + 160.0 * next());
            let by_grid = index.node_grid.nearest(&block.nodes, p);
            let tree = index
                .nodes
                .nearest_neighbor(&[p.x, p.y])
                .map(|g| block.nodes[g.data].dist(p))
                .expect("nodes");
            match by_grid {
                Some((k, d)) => {
                    on_grid += 1;
                    assert_eq!(d, tree, "{p:?}");
                    assert_eq!(block.nodes[k].dist(p), d);
                }
                None => off_grid += 1,
            }
            assert_eq!(index.nearest_node(p).map(|h| h.1), Some(tree));
        }
        assert!(
            on_grid > 2000 && off_grid > 100,
            "{on_grid} on, {off_grid} off the grid"
        );
        // No nodes, no nearest.
        let empty = Block::empty(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 10.0),
        ]);
        assert_eq!(
            BlockIndex::new(&empty).nearest_node(Vec2::new(1.0, 1.0)),
            None
        );
    }

    #[test]
    fn moved_rings_answer_as_rings_built_where_they_landed() {
        // A square with a square hole, and a triangle: turned by 37° and moved.
        let rings = vec![
            vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(40.0, 0.0),
                Vec2::new(40.0, 40.0),
                Vec2::new(0.0, 40.0),
            ],
            vec![
                Vec2::new(10.0, 10.0),
                Vec2::new(30.0, 10.0),
                Vec2::new(30.0, 30.0),
                Vec2::new(10.0, 30.0),
            ],
            vec![
                Vec2::new(60.0, 0.0),
                Vec2::new(80.0, 5.0),
                Vec2::new(65.0, 25.0),
            ],
        ];
        let (angle, t) = (37f64.to_radians(), Vec2::new(123.4, -56.7));
        let landed: Vec<Vec<Vec2>> = rings
            .iter()
            .map(|r| r.iter().map(|p| p.rotated(angle) + t).collect())
            .collect();
        let built = Rings::new(&landed);
        let moved = Rings::new(&rings).moved(angle, t);
        assert_eq!(moved.segments, built.segments);
        let mut rng_state = 12345u64;
        let mut next = || {
            rng_state = rng_state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng_state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..2000 {
            let p = Vec2::new(40.0 + 120.0 * next(), -90.0 + 120.0 * next());
            assert_eq!(moved.contains(p), built.contains(p), "{p:?}");
            let odd = landed
                .iter()
                .filter(|r| crate::geom::point_in_polygon(p, r))
                .count()
                % 2
                == 1;
            assert_eq!(built.contains(p), odd, "{p:?}");
            let (dm, db) = (moved.distance(p, 8.0), built.distance(p, 8.0));
            assert!((dm - db).abs() < 1e-9, "{p:?}: {dm} against {db}");
            for r in [0.5, 1.5, 3.0, 8.0] {
                assert_eq!(
                    moved.within(p, r),
                    built.distance(p, 100.0) <= r,
                    "{p:?} {r}"
                );
            }
            // The small box first changes nothing: the same as one search of the limit.
            let limit = 6.0;
            let full = built
                .segments
                .iter()
                .map(|&(a, b)| point_segment_distance(p, a, b).0)
                .fold(limit, f64::min);
            assert!((built.distance(p, limit) - full).abs() < 1e-12, "{p:?}");
            let q = p + Vec2::new(3.0 * next() - 1.5, 3.0 * next() - 1.5);
            assert_eq!(moved.near_segment(p, q, 0.7), built.near_segment(p, q, 0.7));
        }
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
