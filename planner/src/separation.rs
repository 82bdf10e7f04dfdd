//! Does the part come free? Checked on the wall graph itself: every wall is split into
//! pieces at its cuts; pieces join at nodes (union-find). The part is free when no
//! connected set holds both material inside the part and a node of the rest of the block,
//! i.e. outside the part and further than the maximum deviation from its contour. (A node
//! just outside the contour may ride along with the part when a cut was relocated past it:
//! that stays within the deviation the part may have.)

use crate::cuts::WallCrossing;
use scenes::geom::Vec2;
use scenes::index::PlacedPart;
use scenes::Block;
use std::collections::HashMap;

struct Dsu(Vec<usize>);
impl Dsu {
    fn find(&mut self, x: usize) -> usize {
        let mut r = x;
        while self.0[r] != r {
            r = self.0[r];
        }
        let mut y = x;
        while self.0[y] != r {
            let n = self.0[y];
            self.0[y] = r;
            y = n;
        }
        r
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
}

/// Where the part is still attached, if it is.
#[derive(Clone, Debug, PartialEq)]
pub struct Attachment {
    /// An outside node joined to the part's material.
    pub node: usize,
    pub at: Vec2,
    /// A wall carrying part material in the same connected set.
    pub wall: usize,
}

/// `cuts`: (wall, arc length from node a). `crossings`: the walls that cross the
/// contours (all others are wholly inside or wholly outside).
pub fn attachment(
    block: &Block,
    part: &PlacedPart,
    crossings: &[WallCrossing],
    cuts: &[(usize, f64)],
    max_deviation_mm: f64,
) -> Option<Attachment> {
    let n = block.nodes.len();
    let mut by_wall: HashMap<usize, Vec<f64>> = HashMap::new();
    for &(w, s) in cuts {
        by_wall.entry(w).or_default().push(s);
    }
    let crossing: HashMap<usize, &WallCrossing> = crossings.iter().map(|x| (x.wall, x)).collect();
    let (lo, hi) =
        scenes::geom::bounding_box(part.contours.iter().flat_map(|c| c.points.iter().copied()))
            .unwrap_or_default();
    let node_inside: Vec<bool> = block
        .nodes
        .iter()
        .map(|p| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y && part.contains(*p))
        .collect();
    // Elements: nodes, then pieces.
    let mut parent: Vec<usize> = (0..n).collect();
    let mut piece_inside: Vec<(usize, bool, usize)> = Vec::new();
    let mut dsu_edges: Vec<(usize, usize)> = Vec::new();
    for (wi, w) in block.walls.iter().enumerate() {
        let mut cs = by_wall.get(&wi).cloned().unwrap_or_default();
        cs.sort_by(f64::total_cmp);
        let len = w.length_mm();
        let mut bounds = vec![0.0];
        bounds.extend(cs.iter().copied());
        bounds.push(len);
        let k = bounds.len() - 1;
        for i in 0..k {
            let (s0, s1) = (bounds[i], bounds[i + 1]);
            let inside = match crossing.get(&wi) {
                Some(x) => {
                    // Inside material anywhere on [s0, s1]: at an inside interval's sample.
                    let mut marks = vec![s0, s1];
                    marks.extend(
                        x.crossings
                            .iter()
                            .map(|c| c.0)
                            .filter(|c| *c > s0 && *c < s1),
                    );
                    marks.sort_by(f64::total_cmp);
                    // Slivers (a cut placed on the contour itself) carry no material.
                    marks
                        .windows(2)
                        .any(|m| m[1] - m[0] > 1e-6 && x.inside_at(0.5 * (m[0] + m[1])))
                }
                None => node_inside[w.a],
            };
            let id = parent.len();
            parent.push(id);
            piece_inside.push((id, inside, wi));
            if i == 0 {
                dsu_edges.push((id, w.a));
            }
            if i == k - 1 {
                dsu_edges.push((id, w.b));
            }
        }
    }
    let mut dsu = Dsu(parent);
    for (a, b) in dsu_edges {
        dsu.union(a, b);
    }
    let mut has_inside: HashMap<usize, usize> = HashMap::new();
    for (id, inside, wall) in piece_inside {
        if inside {
            has_inside.entry(dsu.find(id)).or_insert(wall);
        }
    }
    for (node, &inside) in node_inside.iter().enumerate() {
        if !inside {
            if let Some(&wall) = has_inside.get(&dsu.find(node)) {
                let p = block.nodes[node];
                if part.distance_to_contour(p, max_deviation_mm + 1.0) > max_deviation_mm + 1e-6 {
                    return Some(Attachment { node, at: p, wall });
                }
            }
        }
    }
    None
}
