//! The honeycomb block map: nodes, walls, outline. The same file comes from the generator
//! and (later) from scanning, so everything downstream works on either.
//!
//! Frame: the block map's own frame, millimetres, x along the first outline edge by
//! convention, y up. `ribbon_deg` says where the ribbon direction L points in that frame.

use crate::crossings::{aabb, polygon_self_intersection, polyline_self_intersection, segment_tree};
use crate::geom::{point_in_polygon, polyline_length, segment_intersection, SegmentHit, Vec2};
use crate::json::explain_json_error;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// The block file format version this build writes and reads.
pub const BLOCK_FORMAT_VERSION: u32 = 1;
/// The `format` tag of a block file.
pub const BLOCK_FORMAT: &str = "honeycut-block";

/// Foil material of the core. Mechanical constants live with the physics (the physics crate).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    #[default]
    Aluminium,
    Aramid,
}

impl fmt::Display for Material {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Material::Aluminium => "aluminium",
            Material::Aramid => "aramid",
        })
    }
}

/// One wall between two nodes, with its real (possibly curved) shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    /// Index of the node at `points[0]`.
    pub a: usize,
    /// Index of the node at the last point.
    pub b: usize,
    /// Two bonded foils (on a bond line, parallel to L) rather than one.
    pub double: bool,
    /// The wall's centre line, both end nodes included, in mm.
    pub points: Vec<Vec2>,
    /// Total wall thickness (2 × foil for a double wall).
    pub thickness_mm: f64,
}

impl Wall {
    pub fn length_mm(&self) -> f64 {
        polyline_length(&self.points)
    }
}

/// A honeycomb block map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Block {
    /// Always [`BLOCK_FORMAT`].
    pub format: String,
    /// File format version; see [`BLOCK_FORMAT_VERSION`].
    pub version: u32,
    pub material: Material,
    /// Nominal cell edge (wall length), mm.
    pub cell_mm: f64,
    /// Foil thickness of a single wall, mm.
    pub foil_mm: f64,
    /// Block height (T direction), mm.
    pub height_mm: f64,
    /// Ribbon direction L in the map frame, degrees counter-clockwise from +x.
    pub ribbon_deg: f64,
    /// Node (wall junction) positions, mm.
    pub nodes: Vec<Vec2>,
    pub walls: Vec<Wall>,
    /// The block's outline, a simple polygon, counter-clockwise.
    pub outline: Vec<Vec2>,
    /// Indices `i` of outline edges (from `outline[i]` to `outline[i+1]`) that are clean
    /// straight cuts, usable as a reference edge.
    #[serde(default)]
    pub clean_edges: Vec<usize>,
    /// Regions inside the outline whose cells are not known (a scan could not recognise
    /// them): simple polygons. Nothing may be planned in them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unknown: Vec<Vec<Vec2>>,
    /// Free-form provenance (generator preset and seed, scanner settings).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<serde_json::Value>,
}

/// What is wrong with a block map, naming the element.
#[derive(Clone, Debug, PartialEq)]
pub enum BlockProblem {
    UnknownFormat {
        found: String,
    },
    UnknownVersion {
        found: u32,
    },
    BadScalar {
        field: &'static str,
        value: f64,
    },
    NonFiniteNode {
        node: usize,
    },
    NonFiniteWallPoint {
        wall: usize,
        point: usize,
    },
    NonFiniteOutline {
        point: usize,
    },
    DanglingNode {
        wall: usize,
        end: char,
        node: usize,
        nodes: usize,
    },
    TooFewPoints {
        wall: usize,
        points: usize,
    },
    EndMismatch {
        wall: usize,
        end: char,
        node: usize,
        gap_mm: f64,
    },
    BadThickness {
        wall: usize,
        thickness_mm: f64,
    },
    ZeroLengthWall {
        wall: usize,
        at: Vec2,
    },
    SelfCrossingWall {
        wall: usize,
        at: Vec2,
    },
    WallsCross {
        wall: usize,
        other: usize,
        at: Vec2,
    },
    DuplicateNodes {
        node: usize,
        other: usize,
        at: Vec2,
    },
    NodeOutsideOutline {
        node: usize,
        at: Vec2,
    },
    OutlineTooSmall {
        points: usize,
    },
    OutlineSelfCrossing {
        at: Vec2,
    },
    BadCleanEdge {
        edge: usize,
        edges: usize,
    },
    BadUnknownRegion {
        region: usize,
        points: usize,
    },
}

impl fmt::Display for BlockProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use BlockProblem::*;
        match self {
            UnknownFormat { found } => write!(f, "format is {found:?}, expected {BLOCK_FORMAT:?}: this is not a honeycut block file"),
            UnknownVersion { found } => write!(f, "version {found} is not known to this build (it reads version {BLOCK_FORMAT_VERSION}); upgrade honeycut or re-export the block"),
            BadScalar { field, value } => write!(f, "{field} is {value}, it must be a positive finite number"),
            NonFiniteNode { node } => write!(f, "nodes[{node}] has a NaN or infinite coordinate"),
            NonFiniteWallPoint { wall, point } => write!(f, "walls[{wall}].points[{point}] has a NaN or infinite coordinate"),
            NonFiniteOutline { point } => write!(f, "outline[{point}] has a NaN or infinite coordinate"),
            DanglingNode { wall, end, node, nodes } => write!(f, "walls[{wall}].{end} = {node} names no node (there are {nodes} nodes, indices 0..{})", nodes.saturating_sub(1)),
            TooFewPoints { wall, points } => write!(f, "walls[{wall}] has {points} point(s); a wall needs at least its two end nodes"),
            EndMismatch { wall, end, node, gap_mm } => write!(f, "walls[{wall}] end {end} is {gap_mm:.4} mm from its node nodes[{node}]; the first and last points must be the end nodes"),
            BadThickness { wall, thickness_mm } => write!(f, "walls[{wall}].thickness_mm is {thickness_mm}; it must be positive"),
            ZeroLengthWall { wall, at } => write!(f, "walls[{wall}] has zero length (at {:.3}, {:.3})", at.x, at.y),
            SelfCrossingWall { wall, at } => write!(f, "walls[{wall}] crosses itself at ({:.3}, {:.3})", at.x, at.y),
            WallsCross { wall, other, at } => write!(f, "walls[{wall}] and walls[{other}] cross at ({:.3}, {:.3}); walls may only meet at shared nodes", at.x, at.y),
            DuplicateNodes { node, other, at } => write!(f, "nodes[{node}] and nodes[{other}] are the same point ({:.4}, {:.4})", at.x, at.y),
            NodeOutsideOutline { node, at } => write!(f, "nodes[{node}] at ({:.3}, {:.3}) lies outside the block outline", at.x, at.y),
            OutlineTooSmall { points } => write!(f, "the outline has {points} point(s); it needs at least 3"),
            OutlineSelfCrossing { at } => write!(f, "the outline crosses itself at ({:.3}, {:.3})", at.x, at.y),
            BadCleanEdge { edge, edges } => write!(f, "clean_edges names edge {edge}, but the outline has {edges} edges"),
            BadUnknownRegion { region, points } => write!(f, "unknown[{region}] has {points} point(s) or a NaN or infinite coordinate; an unknown region is a polygon of at least 3 finite points"),
        }
    }
}

/// Errors loading or saving a block map.
#[derive(Debug, thiserror::Error)]
pub enum BlockError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: line {line}, column {column}: not a valid block file: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{path}: invalid block map: {}", summarize(.problems))]
    Invalid {
        path: PathBuf,
        problems: Vec<BlockProblem>,
    },
}

fn summarize(problems: &[BlockProblem]) -> String {
    let shown: Vec<String> = problems.iter().take(5).map(|p| p.to_string()).collect();
    let mut s = shown.join("; ");
    if problems.len() > 5 {
        s.push_str(&format!("; and {} more problem(s)", problems.len() - 5));
    }
    s
}

/// Distance under which two nodes are the same point, mm.
pub const DUPLICATE_NODE_MM: f64 = 1e-3;
/// How far a node may sit outside the outline (clipped wall ends sit on it), mm.
pub const OUTLINE_TOLERANCE_MM: f64 = 1e-2;
/// Largest gap allowed between a wall's end point and its node, mm.
pub const END_TOLERANCE_MM: f64 = 1e-3;

impl Block {
    /// An empty block of the given outline with the paper's defaults.
    pub fn empty(outline: Vec<Vec2>) -> Block {
        Block {
            format: BLOCK_FORMAT.to_string(),
            version: BLOCK_FORMAT_VERSION,
            material: Material::Aluminium,
            cell_mm: 10.0,
            foil_mm: 0.1,
            height_mm: 40.0,
            ribbon_deg: 0.0,
            nodes: Vec::new(),
            walls: Vec::new(),
            outline,
            clean_edges: Vec::new(),
            unknown: Vec::new(),
            source: None,
        }
    }

    /// Parses and validates a block map from JSON text; `origin` names it in errors.
    pub fn from_json_str(text: &str, origin: &Path) -> Result<Block, BlockError> {
        // Check format and version first, so an unknown version is reported as such and
        // not as a missing field.
        #[derive(Deserialize)]
        struct Head {
            format: Option<String>,
            version: Option<u32>,
        }
        let parse_err = |e: serde_json::Error| BlockError::Parse {
            path: origin.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: explain_json_error(&e),
        };
        let head: Head = serde_json::from_str(text).map_err(parse_err)?;
        let mut early = Vec::new();
        match head.format.as_deref() {
            Some(BLOCK_FORMAT) => {}
            other => early.push(BlockProblem::UnknownFormat {
                found: other.unwrap_or("(missing)").to_string(),
            }),
        }
        match head.version {
            Some(BLOCK_FORMAT_VERSION) => {}
            Some(v) => early.push(BlockProblem::UnknownVersion { found: v }),
            None => early.push(BlockProblem::UnknownVersion { found: 0 }),
        }
        if !early.is_empty() {
            return Err(BlockError::Invalid {
                path: origin.to_path_buf(),
                problems: early,
            });
        }
        let block: Block = serde_json::from_str(text).map_err(parse_err)?;
        let problems = block.problems();
        if problems.is_empty() {
            Ok(block)
        } else {
            Err(BlockError::Invalid {
                path: origin.to_path_buf(),
                problems,
            })
        }
    }

    /// Reads and validates a block file.
    pub fn load(path: &Path) -> Result<Block, BlockError> {
        let text = std::fs::read_to_string(path).map_err(|source| BlockError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Block::from_json_str(&text, path)
    }

    /// Canonical JSON text (compact, stable field order).
    pub fn to_json_string(&self) -> String {
        // Serialising plain data with finite floats cannot fail.
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// Writes the block as JSON.
    pub fn save(&self, path: &Path) -> Result<(), BlockError> {
        let mut text = self.to_json_string();
        text.push('\n');
        std::fs::write(path, text).map_err(|source| BlockError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Number of walls meeting at each node.
    pub fn node_degrees(&self) -> Vec<usize> {
        let mut deg = vec![0; self.nodes.len()];
        for w in &self.walls {
            if let Some(d) = deg.get_mut(w.a) {
                *d += 1;
            }
            if let Some(d) = deg.get_mut(w.b) {
                *d += 1;
            }
        }
        deg
    }

    /// Every problem of the map, in a stable order (empty when the map is valid).
    /// At most a few of each kind are listed.
    pub fn problems(&self) -> Vec<BlockProblem> {
        let mut out = Vec::new();
        for (field, value) in [
            ("cell_mm", self.cell_mm),
            ("foil_mm", self.foil_mm),
            ("height_mm", self.height_mm),
        ] {
            if !(value.is_finite() && value > 0.0) {
                out.push(BlockProblem::BadScalar { field, value });
            }
        }
        if !self.ribbon_deg.is_finite() {
            out.push(BlockProblem::BadScalar {
                field: "ribbon_deg",
                value: self.ribbon_deg,
            });
        }
        let mut structural = false;
        for (i, p) in self.nodes.iter().enumerate() {
            if !p.is_finite() {
                out.push(BlockProblem::NonFiniteNode { node: i });
                structural = true;
            }
        }
        for (i, p) in self.outline.iter().enumerate() {
            if !p.is_finite() {
                out.push(BlockProblem::NonFiniteOutline { point: i });
                structural = true;
            }
        }
        if self.outline.len() < 3 {
            out.push(BlockProblem::OutlineTooSmall {
                points: self.outline.len(),
            });
            structural = true;
        }
        for (i, region) in self.unknown.iter().enumerate() {
            if region.len() < 3 || region.iter().any(|p| !p.is_finite()) {
                out.push(BlockProblem::BadUnknownRegion {
                    region: i,
                    points: region.len(),
                });
            }
        }
        for &e in &self.clean_edges {
            if e >= self.outline.len() {
                out.push(BlockProblem::BadCleanEdge {
                    edge: e,
                    edges: self.outline.len(),
                });
            }
        }
        let n = self.nodes.len();
        for (i, w) in self.walls.iter().enumerate() {
            for (end, node) in [('a', w.a), ('b', w.b)] {
                if node >= n {
                    out.push(BlockProblem::DanglingNode {
                        wall: i,
                        end,
                        node,
                        nodes: n,
                    });
                    structural = true;
                }
            }
            if w.points.len() < 2 {
                out.push(BlockProblem::TooFewPoints {
                    wall: i,
                    points: w.points.len(),
                });
                structural = true;
                continue;
            }
            for (j, p) in w.points.iter().enumerate() {
                if !p.is_finite() {
                    out.push(BlockProblem::NonFiniteWallPoint { wall: i, point: j });
                    structural = true;
                }
            }
            if !(w.thickness_mm.is_finite() && w.thickness_mm > 0.0) {
                out.push(BlockProblem::BadThickness {
                    wall: i,
                    thickness_mm: w.thickness_mm,
                });
            }
        }
        if structural {
            return out;
        }
        // Geometry of each wall.
        for (i, w) in self.walls.iter().enumerate() {
            let first = w.points[0];
            let last = w.points[w.points.len() - 1];
            for (end, node, p) in [('a', w.a, first), ('b', w.b, last)] {
                let gap = p.dist(self.nodes[node]);
                if gap > END_TOLERANCE_MM {
                    out.push(BlockProblem::EndMismatch {
                        wall: i,
                        end,
                        node,
                        gap_mm: gap,
                    });
                }
            }
            if w.a == w.b || w.length_mm() < 1e-6 || first.dist(last) < 1e-6 {
                out.push(BlockProblem::ZeroLengthWall { wall: i, at: first });
            } else if let Some(at) = polyline_self_intersection(&w.points) {
                out.push(BlockProblem::SelfCrossingWall { wall: i, at });
            }
        }
        // Duplicate nodes, through a hash grid.
        let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        let key = |p: Vec2| {
            (
                (p.x / DUPLICATE_NODE_MM).floor() as i64,
                (p.y / DUPLICATE_NODE_MM).floor() as i64,
            )
        };
        let mut dups = 0;
        for (i, p) in self.nodes.iter().enumerate() {
            let (kx, ky) = key(*p);
            let mut found = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    if let Some(list) = grid.get(&(kx + dx, ky + dy)) {
                        for &j in list {
                            if self.nodes[j].dist(*p) < DUPLICATE_NODE_MM {
                                found = Some(j);
                                break 'search;
                            }
                        }
                    }
                }
            }
            if let Some(j) = found {
                dups += 1;
                if dups <= 10 {
                    out.push(BlockProblem::DuplicateNodes {
                        node: i,
                        other: j,
                        at: *p,
                    });
                }
            }
            grid.entry((kx, ky)).or_default().push(i);
        }
        // Outline.
        if let Some(at) = polygon_self_intersection(&self.outline) {
            out.push(BlockProblem::OutlineSelfCrossing { at });
        }
        let mut outside = 0;
        for (i, p) in self.nodes.iter().enumerate() {
            if !point_in_polygon(*p, &self.outline)
                && crate::geom::distance_to_polygon_boundary(*p, &self.outline)
                    > OUTLINE_TOLERANCE_MM
            {
                outside += 1;
                if outside <= 10 {
                    out.push(BlockProblem::NodeOutsideOutline { node: i, at: *p });
                }
            }
        }
        out.extend(self.wall_crossings(10));
        out
    }

    /// Up to `limit` pairs of walls that cross (or overlap) other than at a shared node.
    pub fn wall_crossings(&self, limit: usize) -> Vec<BlockProblem> {
        let mut segs = Vec::new();
        let mut owner = Vec::new();
        for (i, w) in self.walls.iter().enumerate() {
            for s in w.points.windows(2) {
                segs.push((s[0], s[1]));
                owner.push(i);
            }
        }
        let tree = segment_tree(&segs, 0.0);
        let mut out = Vec::new();
        let shared = |wa: &Wall, wb: &Wall, at: Vec2| -> bool {
            for na in [wa.a, wa.b] {
                for nb in [wb.a, wb.b] {
                    if na == nb && self.nodes[na].dist(at) < 1e-6 {
                        return true;
                    }
                }
            }
            false
        };
        for (s, &(p, q)) in segs.iter().enumerate() {
            let env = aabb(
                Vec2::new(p.x.min(q.x), p.y.min(q.y)),
                Vec2::new(p.x.max(q.x), p.y.max(q.y)),
            );
            let mut cands: Vec<usize> = tree
                .locate_in_envelope_intersecting(&env)
                .map(|g| g.data)
                .filter(|&t| t > s && owner[t] != owner[s])
                .collect();
            cands.sort_unstable();
            for t in cands {
                let (wa, wb) = (owner[s], owner[t]);
                let (c, d) = segs[t];
                let hit = match segment_intersection(p, q, c, d) {
                    None => continue,
                    Some(SegmentHit::Overlap { at }) => at,
                    Some(SegmentHit::Point { at, .. }) => {
                        if shared(&self.walls[wa], &self.walls[wb], at) {
                            continue;
                        }
                        at
                    }
                };
                out.push(BlockProblem::WallsCross {
                    wall: wa,
                    other: wb,
                    at: hit,
                });
                if out.len() >= limit {
                    return out;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_block() -> Block {
        let mut b = Block::empty(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(20.0, 0.0),
            Vec2::new(20.0, 20.0),
            Vec2::new(0.0, 20.0),
        ]);
        b.nodes = vec![
            Vec2::new(5.0, 5.0),
            Vec2::new(15.0, 5.0),
            Vec2::new(10.0, 15.0),
        ];
        for (a, c) in [(0, 1), (1, 2), (2, 0)] {
            b.walls.push(Wall {
                a,
                b: c,
                double: a == 0,
                points: vec![b.nodes[a], b.nodes[c]],
                thickness_mm: 0.1,
            });
        }
        b
    }

    #[test]
    fn valid_triangle_has_no_problems() {
        assert_eq!(square_block().problems(), vec![]);
    }

    #[test]
    fn crossing_walls_are_found() {
        let mut b = square_block();
        b.nodes.push(Vec2::new(10.0, 2.0));
        b.nodes.push(Vec2::new(10.0, 8.0));
        b.walls.push(Wall {
            a: 3,
            b: 4,
            double: false,
            points: vec![b.nodes[3], b.nodes[4]],
            thickness_mm: 0.1,
        });
        let p = b.problems();
        assert!(
            matches!(
                p[0],
                BlockProblem::WallsCross {
                    wall: 0,
                    other: 3,
                    ..
                }
            ),
            "{p:?}"
        );
    }
}
