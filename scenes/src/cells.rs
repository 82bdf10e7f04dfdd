//! The cells of a block map: the bounded faces of its planar wall graph.
//!
//! Works on any map (generated or scanned): at every node the walls are sorted by the
//! direction in which they leave it, and each face is walked by always taking the next
//! wall clockwise from the one we arrived on. A face is a cell when it is counter-clockwise
//! (bounded), every node on it joins three or more walls (no stub or torn edge) and it has
//! a plausible number of walls.

use crate::block::Block;
use crate::geom::{signed_area, Vec2};

/// A cell: its walls in counter-clockwise order and its boundary.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Node indices, counter-clockwise.
    pub nodes: Vec<usize>,
    /// Wall indices; `walls[i]` joins `nodes[i]` and `nodes[i+1]`.
    pub walls: Vec<usize>,
    /// Boundary following the walls' real shape, mm.
    pub boundary: Vec<Vec2>,
    pub area_mm2: f64,
}

impl Cell {
    pub fn double_walls(&self, block: &Block) -> usize {
        self.walls
            .iter()
            .filter(|&&w| block.walls[w].double)
            .count()
    }

    /// Mean angle between the single walls' chords and the cell's double walls (or the
    /// ribbon direction when it has none), in degrees, folded into 0..90.
    pub fn angle_deg(&self, block: &Block) -> Option<f64> {
        let mut ribbon = Vec2::ZERO;
        for &w in &self.walls {
            let wall = &block.walls[w];
            if wall.double {
                let mut d = block.nodes[wall.b] - block.nodes[wall.a];
                if d.x < 0.0 {
                    d = -d;
                }
                ribbon = ribbon + d.normalized();
            }
        }
        let ribbon = if ribbon.norm() > 0.0 {
            ribbon.normalized()
        } else {
            Vec2::from_angle(block.ribbon_deg.to_radians())
        };
        let mut sum = 0.0;
        let mut n = 0;
        for &w in &self.walls {
            let wall = &block.walls[w];
            if wall.double {
                continue;
            }
            let d = (block.nodes[wall.b] - block.nodes[wall.a]).normalized();
            let c = d.dot(ribbon).abs().min(1.0);
            sum += c.acos().to_degrees();
            n += 1;
        }
        (n > 0).then(|| sum / n as f64)
    }
}

/// Most walls a face may have and still be called a cell.
pub const MAX_CELL_WALLS: usize = 10;

/// The cells of the map, in a stable order (by their smallest half-edge).
pub fn cells(block: &Block) -> Vec<Cell> {
    cells_with_degree(block, 3)
}

/// [`cells`], where every node of a cell joins at least `min_degree` walls: 2 accepts
/// cells whose corner lost its third wall (at a torn or scanned edge).
pub fn cells_with_degree(block: &Block, min_degree: usize) -> Vec<Cell> {
    let n = block.nodes.len();
    // Half-edge h = 2·wall + dir; dir 0 goes a→b, dir 1 goes b→a.
    let mut out_edges: Vec<Vec<(f64, usize)>> = vec![Vec::new(); n];
    for (i, w) in block.walls.iter().enumerate() {
        if w.a >= n || w.b >= n || w.points.len() < 2 || w.a == w.b {
            continue;
        }
        let k = w.points.len();
        let da = w.points[1] - w.points[0];
        let db = w.points[k - 2] - w.points[k - 1];
        out_edges[w.a].push((da.angle(), 2 * i));
        out_edges[w.b].push((db.angle(), 2 * i + 1));
    }
    // Sort counter-clockwise by angle; position of each half-edge in its node's list.
    let mut pos = vec![usize::MAX; block.walls.len() * 2];
    for list in &mut out_edges {
        list.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        for (j, &(_, h)) in list.iter().enumerate() {
            pos[h] = j;
        }
    }
    let head = |h: usize| {
        let w = &block.walls[h / 2];
        if h % 2 == 0 {
            w.b
        } else {
            w.a
        }
    };
    let tail = |h: usize| {
        let w = &block.walls[h / 2];
        if h % 2 == 0 {
            w.a
        } else {
            w.b
        }
    };
    let degree: Vec<usize> = out_edges.iter().map(|l| l.len()).collect();
    let mut visited = vec![false; block.walls.len() * 2];
    let mut result = Vec::new();
    for start in 0..block.walls.len() * 2 {
        if visited[start] || pos[start] == usize::MAX {
            continue;
        }
        let mut face = Vec::new();
        let mut h = start;
        let mut ok = true;
        loop {
            visited[h] = true;
            face.push(h);
            if face.len() > 4 * MAX_CELL_WALLS {
                ok = false;
            }
            let v = head(h);
            let twin = h ^ 1;
            let list = &out_edges[v];
            // Next clockwise from the twin = previous in counter-clockwise order.
            let j = pos[twin];
            let next = list[(j + list.len() - 1) % list.len()].1;
            h = next;
            if h == start || visited[h] {
                if h != start {
                    ok = false;
                }
                break;
            }
        }
        if !ok || face.len() < 3 || face.len() > MAX_CELL_WALLS {
            continue;
        }
        if face.iter().any(|&h| degree[tail(h)] < min_degree) {
            continue;
        }
        let mut boundary = Vec::new();
        for &h in &face {
            let pts = &block.walls[h / 2].points;
            if h % 2 == 0 {
                boundary.extend_from_slice(&pts[..pts.len() - 1]);
            } else {
                boundary.extend(pts[1..].iter().rev());
            }
        }
        let area = signed_area(&boundary);
        if area <= 0.0 {
            continue;
        }
        result.push(Cell {
            nodes: face.iter().map(|&h| tail(h)).collect(),
            walls: face.iter().map(|&h| h / 2).collect(),
            boundary,
            area_mm2: area,
        });
    }
    result
}

/// The area the cells cover, as rings following the walls: outer boundaries
/// counter-clockwise, the holes in the cover (faces that are not cells) clockwise.
/// Where cover touches itself at a single node the rings are split there, so each ring is
/// a simple polygon.
pub fn cell_cover(block: &Block, cells: &[Cell]) -> Vec<Vec<Vec2>> {
    // Half-edges of the cells (2·wall + 0 for a→b, 1 for b→a), interior on their left.
    let half = |cell: &Cell, i: usize| {
        let w = cell.walls[i];
        if block.walls[w].a == cell.nodes[i] {
            2 * w
        } else {
            2 * w + 1
        }
    };
    let mut inside = std::collections::HashSet::new();
    for c in cells {
        for i in 0..c.walls.len() {
            inside.insert(half(c, i));
        }
    }
    let boundary: std::collections::BTreeSet<usize> = inside
        .iter()
        .copied()
        .filter(|h| !inside.contains(&(h ^ 1)))
        .collect();
    let ends = |h: usize| {
        let w = &block.walls[h / 2];
        if h % 2 == 0 {
            (w.a, w.b)
        } else {
            (w.b, w.a)
        }
    };
    let tail = |h: usize| ends(h).0;
    let head = |h: usize| ends(h).1;
    // Boundary half-edges leaving each node, with the direction they leave in.
    let mut leaving: std::collections::HashMap<usize, Vec<(usize, Vec2)>> = Default::default();
    for &h in &boundary {
        let pts = &block.walls[h / 2].points;
        let d = if h % 2 == 0 {
            pts[1] - pts[0]
        } else {
            pts[pts.len() - 2] - pts[pts.len() - 1]
        };
        leaving.entry(tail(h)).or_default().push((h, d));
    }
    let arriving = |h: usize| {
        let pts = &block.walls[h / 2].points;
        if h % 2 == 0 {
            pts[pts.len() - 1] - pts[pts.len() - 2]
        } else {
            pts[0] - pts[1]
        }
    };
    let mut used = std::collections::HashSet::new();
    let mut rings = Vec::new();
    for &start in &boundary {
        if used.contains(&start) {
            continue;
        }
        let mut ring = Vec::new();
        let mut h = start;
        loop {
            used.insert(h);
            let pts = &block.walls[h / 2].points;
            if h % 2 == 0 {
                ring.extend_from_slice(&pts[..pts.len() - 1]);
            } else {
                ring.extend(pts[1..].iter().rev());
            }
            // Of the boundary half-edges leaving the head, the one turning most to the
            // left: it keeps the same piece of cover on the left.
            let d_in = arriving(h);
            let next = leaving
                .get(&head(h))
                .into_iter()
                .flatten()
                .filter(|(k, _)| !used.contains(k) || *k == start)
                .max_by(|x, y| {
                    let turn = |d: Vec2| d_in.cross(d).atan2(d_in.dot(d));
                    turn(x.1).total_cmp(&turn(y.1))
                })
                .map(|x| x.0);
            match next {
                Some(k) if k != start => h = k,
                _ => break,
            }
        }
        if ring.len() >= 3 {
            rings.push(ring);
        }
    }
    rings
}
