//! The block around a cut, as both models take it in: the walls within some rings of the
//! cut wall's nodes, the cut's place along its wall, and how a region with a free edge is
//! held against rigid motion. The fast model and the rapier region share these, so they
//! pick the same walls and hold the same nodes.

use scenes::geom::Vec2;
use scenes::index::BlockIndex;
use std::collections::BTreeSet;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegionError {
    #[error("wall {wall} is not in the block (it has {count} walls)")]
    NoSuchWall { wall: usize, count: usize },
    #[error("wall {wall}: the cut at {s_mm:.3} mm along it is {reason}")]
    BadCut {
        wall: usize,
        s_mm: f64,
        reason: String,
    },
    #[error("the block beyond the region around wall {wall}: {source}")]
    FarField {
        wall: usize,
        #[source]
        source: crate::frame::FrameError,
    },
}

/// Holds a region with a free edge against rigid motion only, at three degrees of
/// freedom: `edge` (block node, position) pins the node farthest from `centre`, and holds
/// the node farthest from that one across the line between them. Returns (pinned node,
/// held node, direction the held node may slide along), or `None` with fewer than two
/// edge nodes. The fast and the rapier models pick the same nodes from the same edge.
pub fn rigid_hold(edge: &[(usize, Vec2)], centre: Vec2) -> Option<(usize, usize, Vec2)> {
    let far = |from: Vec2, skip: Option<usize>| {
        edge.iter()
            .filter(|(n, _)| Some(*n) != skip)
            .max_by(|a, b| {
                a.1.dist(from)
                    .total_cmp(&b.1.dist(from))
                    .then(b.0.cmp(&a.0))
            })
            .copied()
    };
    let (pin, at) = far(centre, None)?;
    let (held, at2) = far(at, Some(pin))?;
    let along = (at2 - at).normalized();
    // Axis-aligned, as the frame holds dofs: slide along the axis nearer the line.
    let axis = if along.x.abs() >= along.y.abs() {
        Vec2::new(1.0, 0.0)
    } else {
        Vec2::new(0.0, 1.0)
    };
    Some((pin, held, axis))
}

/// The block's wall `wall`, or the error that names how many walls there are.
pub fn wall_of(block: &scenes::Block, wall: usize) -> Result<&scenes::block::Wall, RegionError> {
    block.walls.get(wall).ok_or(RegionError::NoSuchWall {
        wall,
        count: block.walls.len(),
    })
}

/// The walls within `rings` rings of junctions around `wall`'s two nodes (1: the walls
/// meeting them), `wall` itself and those in `severed` left out (a severed wall does not
/// carry the ring walk on).
pub fn walls_in_rings(
    index: &BlockIndex,
    wall: usize,
    rings: usize,
    severed: &BTreeSet<usize>,
) -> BTreeSet<usize> {
    let block = index.block();
    let mut walls = BTreeSet::new();
    let Some(w) = block.walls.get(wall) else {
        return walls;
    };
    let mut frontier: BTreeSet<usize> = [w.a, w.b].into_iter().collect();
    let mut seen: BTreeSet<usize> = frontier.clone();
    for _ in 0..rings {
        let mut next = BTreeSet::new();
        for &n in &frontier {
            for &wi in index.walls_at(n) {
                if wi == wall || severed.contains(&wi) || !walls.insert(wi) {
                    continue;
                }
                let o = &block.walls[wi];
                for m in [o.a, o.b] {
                    if seen.insert(m) {
                        next.insert(m);
                    }
                }
            }
        }
        frontier = next;
    }
    walls
}

/// Arc length of the point on `points` nearest `p`.
pub fn arc_length_of(points: &[Vec2], p: Vec2) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    let mut acc = 0.0;
    for w in points.windows(2) {
        let l = w[0].dist(w[1]);
        let (d, t) = scenes::geom::point_segment_distance(p, w[0], w[1]);
        if d < best.0 {
            best = (d, acc + t * l);
        }
        acc += l;
    }
    best.1
}
