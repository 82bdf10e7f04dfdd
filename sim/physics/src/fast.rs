//! The fast model of a plunge: the block around the cut wall as a linear frame (every
//! wall an Euler–Bernoulli beam, exact for loads at its ends), condensed to the six
//! degrees of freedom of the cut wall's two nodes; on top of that the two severed pieces
//! of the wall and the blade's contact with their cut ends, solved exactly (an active set
//! over the ends' corners), frictionless or with the faces' friction ([`BladeFaces`]: a
//! fixed point of tangential springs over the active set).
//!
//! What it leaves to the rapier model (the scorer escalates,
//! [`super::scorer::beyond_linear`]): a plunge that bends a wall past its plastic moment
//! (permanent set) or slides the hold-down; not one whose blade presses a neighbouring
//! wall (the pressed points are this model's contacts too, and rapier does not follow an
//! overlap at rest). What it adds: the lattice far beyond a rapier
//! region (the surroundings are condensed once per wall, so many rings cost little) and
//! the hold-down as an elastic foundation under every wall.

use super::frame::{element_stiffness, end_forces, Element, Factored, Frame, FrameError};
use super::material::{Material, Section};
use super::network::{point_at, sub_polyline, Support};
use super::plunge::{cutting_force_n, BladeFaces, Knife, NodeLoad, PlungeResult};
use crate::around::RegionError;
use scenes::block::Block;
use scenes::geom::{polyline_length, Vec2};
use scenes::index::BlockIndex;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// The spring-loaded hold-down pressing the block onto the table: in plan view, the
/// friction at every wall's edges holds the wall like an elastic foundation until it
/// slides (pre-sliding displacement), then no more than friction × pressure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HoldDown {
    /// Pressure on the block's face, kPa.
    pub pressure_kpa: f64,
    /// Friction coefficient of each face (table and hold-down plate).
    pub friction: f64,
    /// Displacement at which the faces start to slide, mm.
    pub presliding_mm: f64,
}

impl Default for HoldDown {
    fn default() -> Self {
        HoldDown {
            pressure_kpa: 20.0,
            friction: 0.4,
            presliding_mm: 0.3,
        }
    }
}

impl HoldDown {
    /// Friction force per mm of wall that the two faces can hold before sliding, N/mm:
    /// 2 · μ · p · (block area per mm of wall).
    pub fn slip_n_per_mm(&self, area_per_wall_mm: f64) -> f64 {
        2.0 * self.friction * self.pressure_kpa * 1e-3 * area_per_wall_mm
    }
    /// Foundation stiffness per mm of wall, N/mm².
    pub fn foundation_n_per_mm2(&self, area_per_wall_mm: f64) -> f64 {
        self.slip_n_per_mm(area_per_wall_mm) / self.presliding_mm.max(1e-6)
    }
}

/// How far the fast model reaches and how it holds its edge.
#[derive(Clone, Debug, PartialEq)]
pub struct FastOptions {
    /// Rings of walls around the cut wall's nodes.
    pub rings: usize,
    /// How the outermost nodes are held (`Clamped` or `Pinned`).
    pub boundary: Support,
    pub hold_down: Option<HoldDown>,
    /// Longest element, mm: straight pieces of wall are split to it. Without a
    /// foundation one element a piece is exact (`f64::INFINITY`); on one, the element's
    /// error falls with its length (`frame` tests).
    pub element_mm: f64,
}

impl Default for FastOptions {
    /// Twelve rings with a free edge on the default hold-down, elements of at most 2 mm.
    fn default() -> Self {
        FastOptions::with_hold_down(HoldDown::default())
    }
}

impl FastOptions {
    /// No hold-down: `rings` rings, the edge free and held against rigid motion only, one
    /// element a straight piece (exact without a foundation).
    pub fn unheld(rings: usize) -> FastOptions {
        FastOptions {
            rings,
            boundary: Support::Free,
            hold_down: None,
            element_mm: f64::INFINITY,
        }
    }

    pub fn with_hold_down(hold_down: HoldDown) -> FastOptions {
        FastOptions {
            rings: 12,
            boundary: Support::Free,
            hold_down: Some(hold_down),
            element_mm: 2.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FastError {
    /// No such wall, or a cut the model cannot take (the same reasons as the rapier
    /// region's).
    #[error(transparent)]
    Cut(#[from] RegionError),
    #[error("the block around wall {wall}: {source}")]
    Frame {
        wall: usize,
        #[source]
        source: FrameError,
    },
}

/// A point on a neighbouring wall that the blade presses (collateral contact).
#[derive(Clone, Debug, PartialEq)]
pub struct Touch {
    /// The wall (block index) and the arc length of its deepest point in the blade.
    pub wall: usize,
    pub s_mm: f64,
    pub at: Vec2,
    /// How far that point must move to clear the blade's face, mm.
    pub depth_mm: f64,
    /// Direction it is pushed (unit, away from the blade's midline).
    pub push: Vec2,
}

/// The block around one wall, without it, as a factorised frame condensed to the
/// wall's two nodes (and to any points the blade presses on other walls).
#[derive(Clone, Debug)]
pub struct Surroundings {
    pub wall: usize,
    pub frame: Frame,
    /// Block node → frame point.
    pub point_of_node: BTreeMap<usize, usize>,
    /// Frame points kept in the condensation: node a, node b, then one per touch.
    retained: Vec<usize>,
    /// The touches the retained points after the nodes stand for.
    pub touches: Vec<Touch>,
    /// Plastic moment of each element of the frame.
    element_plastic_moment: Vec<f64>,
    /// Displacements of every dof under a unit load at each retained dof.
    columns: Vec<Vec<f64>>,
    /// The lattice's stiffness at the retained dofs (inverse of their flexibility).
    stiffness: nalgebra::DMatrix<f64>,
    foundation_n_per_mm2: f64,
    slip_n_per_mm: f64,
    element_mm: f64,
}

/// Regularisation of every free dof, N/mm (and N·mm/rad): a part nothing holds moves
/// freely instead of failing. A wall's own bending stiffness is ~10 N/mm.
const REGULARISATION: f64 = 1e-6;

/// Block area per mm of wall (what one mm of wall carries of the hold-down's pressure).
pub fn area_per_wall_mm(block: &Block) -> f64 {
    let walls: f64 = block.walls.iter().map(|w| w.length_mm()).sum();
    let area = scenes::geom::signed_area(&block.outline).abs();
    if walls > 0.0 && area > 0.0 {
        area / walls
    } else {
        // A regular hexagonal cell: (√3/4)·s per wall of side s = cell/√3.
        0.25 * block.cell_mm
    }
}

/// Elements a straight piece of `length` is split into, none longer than `element_mm`.
fn pieces_of(length: f64, element_mm: f64) -> usize {
    if element_mm.is_finite() {
        ((length / element_mm).ceil() as usize).clamp(1, 64)
    } else {
        1
    }
}

/// Splits the straight piece `seg` of a wall into elements no longer than `element_mm`
/// with `props`' section, from frame point `from` to frame point `to` (the wall's far
/// node, on its last piece) or to a new point; returns the end point and how many
/// elements it pushed.
fn split_into_elements(
    frame: &mut Frame,
    seg: &[Vec2],
    from: usize,
    to: Option<usize>,
    element_mm: f64,
    props: &Element,
) -> (usize, usize) {
    let per = pieces_of(seg[0].dist(seg[1]), element_mm);
    let mut prev = from;
    for j in 1..=per {
        let next = match to {
            Some(end) if j == per => end,
            _ => frame.point(seg[0].lerp(seg[1], j as f64 / per as f64)),
        };
        frame.elements.push(Element {
            a: prev,
            b: next,
            ..*props
        });
        prev = next;
    }
    (prev, per)
}

/// A polyline with extra vertices at arc lengths `at` (sorted on the way), and the index
/// of the vertex each one became.
fn with_vertices(points: &[Vec2], at: &[f64]) -> (Vec<Vec2>, Vec<usize>) {
    let mut order: Vec<usize> = (0..at.len()).collect();
    order.sort_by(|&x, &y| at[x].total_cmp(&at[y]));
    let mut out = vec![points[0]];
    let mut index = vec![0; at.len()];
    let mut acc = 0.0;
    let mut k = 0;
    for seg in points.windows(2) {
        let l = seg[0].dist(seg[1]);
        while k < order.len() && at[order[k]] < acc + l {
            let t = ((at[order[k]] - acc) / l.max(1e-12)).clamp(0.0, 1.0);
            out.push(seg[0].lerp(seg[1], t));
            index[order[k]] = out.len() - 1;
            k += 1;
        }
        out.push(seg[1]);
        acc += l;
    }
    while k < order.len() {
        index[order[k]] = out.len() - 1;
        k += 1;
    }
    (out, index)
}

/// The walls `walls` of the block as a linear frame on the hold-down (`hold_down`, or
/// none), condensed to the three degrees of freedom (x, y, rotation) of each block node in
/// `retained`: the stiffness those walls add at those nodes, a dense symmetric matrix in
/// (N/mm, N, N·mm/rad), row 3k + d for node k's dof d. What a rapier region leaves out
/// beyond its rings, put back at its edge ([`super::network::FarField`]).
pub fn condensed_stiffness(
    index: &BlockIndex,
    material: &Material,
    walls: &BTreeSet<usize>,
    retained: &[usize],
    hold_down: Option<&HoldDown>,
    element_mm: f64,
) -> Result<nalgebra::DMatrix<f64>, FrameError> {
    let block = index.block();
    let kf = hold_down.map_or(0.0, |h| h.foundation_n_per_mm2(area_per_wall_mm(block)));
    let mut frame = Frame::default();
    let mut point_of_node = BTreeMap::new();
    for &m in retained {
        point_of_node
            .entry(m)
            .or_insert_with(|| frame.point(block.nodes[m]));
    }
    for &wi in walls {
        let o = &block.walls[wi];
        let sec = Section::of(material, block.foil_mm, block.height_mm, o.double);
        let ea = material.youngs_modulus_mpa * block.height_mm * sec.thickness_mm;
        let pa = *point_of_node
            .entry(o.a)
            .or_insert_with(|| frame.point(block.nodes[o.a]));
        let pb = *point_of_node
            .entry(o.b)
            .or_insert_with(|| frame.point(block.nodes[o.b]));
        let mut prev = pa;
        let n = o.points.len();
        for (k, seg) in o.points.windows(2).enumerate() {
            if seg[0].dist(seg[1]) < 1e-9 {
                continue;
            }
            let props = Element {
                a: prev,
                b: prev,
                ea_n: ea,
                ei_n_mm2: sec.ei_n_mm2,
                foundation_n_per_mm2: kf,
            };
            let to = (k + 2 == n).then_some(pb);
            prev = split_into_elements(&mut frame, seg, prev, to, element_mm, &props).0;
        }
    }
    let factored = frame.factor(REGULARISATION)?;
    let dofs: Vec<usize> = retained
        .iter()
        .flat_map(|m| {
            let p = point_of_node[m];
            [3 * p, 3 * p + 1, 3 * p + 2]
        })
        .collect();
    let columns: Vec<Vec<f64>> = dofs
        .iter()
        .map(|&d| {
            let mut load = vec![0.0; 3 * frame.points.len()];
            load[d] = 1.0;
            factored.solve(&load)
        })
        .collect();
    let r = dofs.len();
    let flex = nalgebra::DMatrix::from_fn(r, r, |i, j| {
        0.5 * (columns[j][dofs[i]] + columns[i][dofs[j]])
    });
    // A node only the regularisation holds (no outer wall at it) adds nothing: its
    // flexibility is huge and its stiffness ~1e-6; the inverse stays well defined.
    flex.cholesky()
        .map(|c| c.inverse())
        .ok_or_else(|| FrameError::BadElement {
            element: 0,
            message: "the far field's flexibility at the region's edge is singular".into(),
        })
}

impl Surroundings {
    /// Builds and condenses the surroundings of `wall`; walls in `severed` are left out;
    /// each of `touches` (on walls of the surroundings) is kept as a point of its own.
    pub fn new(
        index: &BlockIndex,
        material: &Material,
        wall: usize,
        severed: &BTreeSet<usize>,
        touches: &[Touch],
        opt: &FastOptions,
    ) -> Result<Surroundings, FastError> {
        let block = index.block();
        let w = crate::around::wall_of(block, wall)?;
        let skip = |wi: usize| wi == wall || severed.contains(&wi);
        let mut walls = crate::around::walls_in_rings(index, wall, opt.rings, severed);
        // A pressed wall is in the model, whatever the rings.
        for t in touches {
            if !skip(t.wall) && t.wall < block.walls.len() {
                walls.insert(t.wall);
            }
        }
        let (slip, kf) = match &opt.hold_down {
            Some(h) => {
                let a = area_per_wall_mm(block);
                (h.slip_n_per_mm(a), h.foundation_n_per_mm2(a))
            }
            None => (f64::INFINITY, 0.0),
        };
        let mut frame = Frame::default();
        let mut point_of_node = BTreeMap::new();
        let mut node_point = |frame: &mut Frame, m: usize| -> usize {
            *point_of_node
                .entry(m)
                .or_insert_with(|| frame.point(block.nodes[m]))
        };
        node_point(&mut frame, w.a);
        node_point(&mut frame, w.b);
        let mut plastic = Vec::new();
        let mut touch_point = vec![None; touches.len()];
        let element_mm = if opt.element_mm > 0.0 {
            opt.element_mm
        } else {
            f64::INFINITY
        };
        for &wi in &walls {
            let o = &block.walls[wi];
            let sec = Section::of(material, block.foil_mm, block.height_mm, o.double);
            let ea = material.youngs_modulus_mpa * block.height_mm * sec.thickness_mm;
            let (pa, pb) = (node_point(&mut frame, o.a), node_point(&mut frame, o.b));
            let len = o.length_mm();
            // Touches inside the wall get a vertex; those at its ends use the node.
            let mine: Vec<usize> = (0..touches.len())
                .filter(|&k| touches[k].wall == wi)
                .collect();
            let inner: Vec<usize> = mine
                .iter()
                .copied()
                .filter(|&k| touches[k].s_mm > 0.01 && touches[k].s_mm < len - 0.01)
                .collect();
            for &k in &mine {
                if touches[k].s_mm <= 0.01 {
                    touch_point[k] = Some(pa);
                } else if touches[k].s_mm >= len - 0.01 {
                    touch_point[k] = Some(pb);
                }
            }
            let at: Vec<f64> = inner.iter().map(|&k| touches[k].s_mm).collect();
            let (pts, vertex) = with_vertices(&o.points, &at);
            let mut point_of_vertex = vec![usize::MAX; pts.len()];
            point_of_vertex[0] = pa;
            let n = pts.len();
            let mut prev = pa;
            for (k, seg) in pts.windows(2).enumerate() {
                if seg[0].dist(seg[1]) < 1e-9 {
                    point_of_vertex[k + 1] = prev;
                    continue;
                }
                let props = Element {
                    a: prev,
                    b: prev,
                    ea_n: ea,
                    ei_n_mm2: sec.ei_n_mm2,
                    foundation_n_per_mm2: kf,
                };
                let to = (k + 2 == n).then_some(pb);
                let (end, pushed) =
                    split_into_elements(&mut frame, seg, prev, to, element_mm, &props);
                plastic.extend(std::iter::repeat_n(sec.plastic_moment_n_mm, pushed));
                prev = end;
                point_of_vertex[k + 1] = prev;
            }
            for (j, &k) in inner.iter().enumerate() {
                touch_point[k] = Some(point_of_vertex[vertex[j]]);
            }
        }
        // The edge: nodes with a wall beyond the region.
        let mut edge = Vec::new();
        for (&m, &p) in &point_of_node {
            let outside = index
                .walls_at(m)
                .iter()
                .any(|&wi| !skip(wi) && !walls.contains(&wi));
            if outside {
                edge.push((m, block.nodes[m]));
                frame.held[p] = match opt.boundary {
                    Support::Free => [false; 3],
                    Support::Pinned => [true, true, false],
                    _ => [true; 3],
                };
            }
        }
        // A free edge without a hold-down: held against rigid motion only.
        if opt.boundary == Support::Free && kf == 0.0 {
            let (mid, _) = point_at(&w.points, 0.5 * w.length_mm());
            if let Some((pin, held, axis)) = crate::around::rigid_hold(&edge, mid) {
                frame.held[point_of_node[&pin]] = [true, true, false];
                frame.held[point_of_node[&held]] = if axis.x != 0.0 {
                    [false, true, false]
                } else {
                    [true, false, false]
                };
            }
        }
        let factored: Factored = frame
            .factor(REGULARISATION)
            .map_err(|source| FastError::Frame { wall, source })?;
        let mut retained = vec![point_of_node[&w.a], point_of_node[&w.b]];
        let mut kept = Vec::new();
        for (k, t) in touches.iter().enumerate() {
            if let Some(p) = touch_point[k] {
                retained.push(p);
                kept.push(t.clone());
            }
        }
        let dofs: Vec<usize> = retained
            .iter()
            .flat_map(|&p| [3 * p, 3 * p + 1, 3 * p + 2])
            .collect();
        let mut columns = Vec::with_capacity(dofs.len());
        for &d in &dofs {
            let mut load = vec![0.0; 3 * frame.points.len()];
            load[d] = 1.0;
            columns.push(factored.solve(&load));
        }
        let r = dofs.len();
        let flex = nalgebra::DMatrix::from_fn(r, r, |i, j| {
            0.5 * (columns[j][dofs[i]] + columns[i][dofs[j]])
        });
        let stiffness = flex
            .cholesky()
            .map(|c| c.inverse())
            .ok_or_else(|| FastError::Frame {
                wall,
                source: FrameError::BadElement {
                    element: 0,
                    message: "the flexibility at the wall's nodes is singular".into(),
                },
            })?;
        Ok(Surroundings {
            wall,
            frame,
            point_of_node,
            retained,
            touches: kept,
            element_plastic_moment: plastic,
            columns,
            stiffness,
            foundation_n_per_mm2: kf,
            slip_n_per_mm: slip,
            element_mm,
        })
    }

    /// The hold-down's foundation under every wall, N/mm² (0 without one).
    pub fn foundation_n_per_mm2(&self) -> f64 {
        self.foundation_n_per_mm2
    }

    /// Degrees of freedom of the frame (its size).
    pub fn dofs(&self) -> usize {
        3 * self.frame.points.len()
    }
}

/// What the fast model found for one plunge.
#[derive(Clone, Debug)]
pub struct FastPlunge {
    pub result: PlungeResult,
    /// Displacement of every dof of the surroundings' frame with the blade in.
    pub field: Vec<f64>,
    /// The two severed pieces of the cut wall, node to cut end: each point at rest and its
    /// displacement with the blade in.
    pub pieces: [Vec<(Vec2, Vec2)>; 2],
    /// The blade's push on each piece (node a's, node b's): the force, N, and its moment
    /// about the piece's node, N·mm. On the hold-down part of it goes into the table's
    /// friction under the piece before it reaches the bond; the result's node loads are
    /// what reaches the bond.
    pub blade_push: [(Vec2, f64); 2],
}

impl FastPlunge {
    /// Every element of the surroundings and the cut wall's pieces within `radius_mm` of
    /// `centre`, as segments at rest and displaced (×`magnify`): for pictures.
    pub fn segments_near(
        &self,
        sur: &Surroundings,
        centre: Vec2,
        radius_mm: f64,
        magnify: f64,
    ) -> Vec<([Vec2; 2], [Vec2; 2])> {
        let at = |p: usize| {
            let r = sur.frame.points[p];
            let u = Vec2::new(self.field[3 * p], self.field[3 * p + 1]);
            (r, r + u * magnify)
        };
        let mut out = Vec::new();
        for e in &sur.frame.elements {
            let ((ra, da), (rb, db)) = (at(e.a), at(e.b));
            if ra.dist(centre) <= radius_mm || rb.dist(centre) <= radius_mm {
                out.push(([ra, rb], [da, db]));
            }
        }
        for piece in &self.pieces {
            for w in piece.windows(2) {
                out.push((
                    [w[0].0, w[1].0],
                    [w[0].0 + w[0].1 * magnify, w[1].0 + w[1].1 * magnify],
                ));
            }
        }
        out
    }
}

/// The walls other than `wall` that the blade's footprint (its thickness plus each
/// wall's half thickness) overlaps at rest, each at its deepest point.
pub fn blade_touches(
    index: &BlockIndex,
    wall: usize,
    at: Vec2,
    knife_rad: f64,
    knife: &Knife,
    severed: &BTreeSet<usize>,
) -> Vec<Touch> {
    let block = index.block();
    let blade = Vec2::from_angle(knife_rad);
    let normal = blade.perp();
    let half_w = 0.5 * knife.width_mm;
    let mut best: BTreeMap<usize, Touch> = BTreeMap::new();
    for si in index.segments_near(at, at, half_w + 1.0) {
        let wi = index.segment_wall(si);
        if wi == wall || severed.contains(&wi) {
            continue;
        }
        let half_t = 0.5 * knife.thickness_mm + 0.5 * block.walls[wi].thickness_mm;
        let (a, b) = index.segment(si);
        // Clip the segment to the footprint in the blade's frame (Liang–Barsky).
        let to = |p: Vec2| {
            let d = p - at;
            Vec2::new(d.dot(blade), d.dot(normal))
        };
        let (p, q) = (to(a), to(b));
        let d = q - p;
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let mut inside = true;
        for (pc, dc, lim) in [(p.x, d.x, half_w), (p.y, d.y, half_t)] {
            for (num, den) in [(lim - pc, dc), (lim + pc, -dc)] {
                if den.abs() < 1e-15 {
                    inside &= num >= 0.0;
                } else if den > 0.0 {
                    t1 = t1.min(num / den);
                } else {
                    t0 = t0.max(num / den);
                }
            }
        }
        if !inside || t0 > t1 {
            continue;
        }
        // Deepest point: nearest the midline (where it crosses, the blade cuts it: it is
        // pushed to the nearer face from there).
        let y = |t: f64| p.y + t * d.y;
        let mut t = if y(t0).abs() <= y(t1).abs() { t0 } else { t1 };
        if y(t0) * y(t1) < 0.0 {
            t = -p.y / d.y;
        }
        let side = if y(t).abs() > 1e-9 {
            y(t).signum()
        } else if (y(t0) + y(t1)) != 0.0 {
            (y(t0) + y(t1)).signum()
        } else {
            1.0
        };
        let depth = half_t - y(t).abs();
        if depth <= 1e-6 {
            continue;
        }
        let point = a.lerp(b, t);
        let s = crate::around::arc_length_of(&block.walls[wi].points, point);
        let touch = Touch {
            wall: wi,
            s_mm: s,
            at: point,
            depth_mm: depth,
            push: normal * side,
        };
        if best.get(&wi).is_none_or(|o| o.depth_mm < depth) {
            best.insert(wi, touch);
        }
    }
    best.into_values().collect()
}

/// The plunge at arc length `s_mm` along the surroundings' wall, the blade's long axis at
/// `knife_rad` (block frame). The surroundings must carry the touches of this plunge
/// ([`blade_touches`]): they are pressed as the blade's face reaches them. The faces'
/// friction is `faces`' ([`BladeFaces`]).
pub fn plunge_fast(
    sur: &Surroundings,
    block: &Block,
    material: &Material,
    s_mm: f64,
    knife_rad: f64,
    knife: &Knife,
    faces: &BladeFaces,
) -> Result<FastPlunge, FastError> {
    let wall = sur.wall;
    let w = &block.walls[wall];
    let Cut {
        sec,
        elem,
        tangent,
        pieces,
    } = cut_at(sur, block, material, s_mm)?;
    let blade = Vec2::from_angle(knife_rad);
    let normal = blade.perp();
    let side = normal.dot(tangent);
    if side.abs() < 1e-3 || !knife_rad.is_finite() {
        return Err(FastError::from(RegionError::BadCut {
            wall,
            s_mm,
            reason: "along the blade (the blade would slide along the wall)".into(),
        }));
    }
    let nr = sur.retained.len();
    let k = assemble(sur, &pieces, &elem);
    let contacts = blade_contacts(sur, &pieces, tangent, normal * side.signum(), knife, &sec);
    let Solved {
        u,
        lambda,
        converged,
        iterations,
        face_stiffness,
    } = solve_with_friction(&k, &contacts, blade, faces, knife);
    let Pieces {
        points,
        elements,
        piece_points,
        ..
    } = pieces;
    // Loads on the nodes: the blade's push on each piece, with its moment about the node.
    let mut loads = [(Vec2::ZERO, 0.0f64); 2];
    let mut energy = 0.0;
    let mut collateral = Vec::new();
    let mut knife_force = cutting_force_n(material, sec.thickness_mm, side);
    let mut face_friction = 0.0;
    for (i, c) in contacts.iter().enumerate() {
        let slide = blade.dot(Vec2::new(u[3 * c.point], u[3 * c.point + 1]));
        let f = c.n * lambda[i] - blade * (face_stiffness[i] * slide);
        if faces.friction > 0.0 {
            let (plan, plunge) = faces.friction_split_n(lambda[i], slide, knife);
            face_friction += plan;
            knife_force += plunge;
        } else {
            energy += 0.5 * lambda[i] * c.gap;
        }
        if c.what < 2 {
            let node = points[c.what];
            loads[c.what].0 = loads[c.what].0 + f;
            loads[c.what].1 += (points[c.point] - node).cross(f);
        } else {
            collateral.push(super::plunge::Collateral {
                wall: sur.touches[c.what - 2].wall,
                force_n: lambda[i].max(0.0),
            });
        }
    }
    if faces.friction > 0.0 {
        // With friction the faces do work the walls do not store: the walls' energy is
        // ½·uᵀ·K·u.
        let uv = nalgebra::DVector::from_column_slice(&u);
        energy = 0.5 * uv.dot(&(&k * &uv));
    }
    // The cut wall's largest displacement (its nodes and pieces).
    let peak = [0usize, 1]
        .into_iter()
        .chain(nr..points.len())
        .map(|p| Vec2::new(u[3 * p], u[3 * p + 1]).norm())
        .fold(0.0, f64::max);
    // Through each bond: the force and moment the piece's first element puts on its node.
    let bond_loads = [0usize, 1].map(|k| {
        let Some(&(a, b)) = elements.iter().find(|e| e.0 == k) else {
            return (Vec2::ZERO, 0.0);
        };
        let ke = element_stiffness(points[a], points[b], &elem);
        let ue: Vec<f64> = [3 * a, 3 * a + 1, 3 * a + 2, 3 * b, 3 * b + 1, 3 * b + 2]
            .iter()
            .map(|&d| u[d])
            .collect();
        let on_element = |i: usize| -> f64 { (0..6).map(|j| ke[i][j] * ue[j]).sum() };
        // The node pushes the element with K·u at its end; the element pushes back.
        (Vec2::new(-on_element(0), -on_element(1)), -on_element(2))
    });
    let field = surroundings_field(sur, &u);
    let (yielded, ratio) = bending_check(sur, &points, &elements, &elem, &u, &field, &sec);
    let slip_utilisation = if sur.foundation_n_per_mm2 > 0.0 {
        let worst = (0..sur.frame.points.len())
            .map(|p| Vec2::new(field[3 * p], field[3 * p + 1]).norm())
            .chain((nr..points.len()).map(|p| Vec2::new(u[3 * p], u[3 * p + 1]).norm()))
            .fold(0.0, f64::max);
        sur.foundation_n_per_mm2 * worst / sur.slip_n_per_mm
    } else {
        0.0
    };
    let bond_f = material.bond_strength_n_per_mm * block.height_mm;
    let bond_m = material.bond_peel_n_mm_per_mm * block.height_mm;
    // The bond carries what the piece passes to its node, not the blade's whole push.
    let node_load = |k: usize, node: usize| NodeLoad {
        node,
        force_n: bond_loads[k].0.norm(),
        moment_n_mm: bond_loads[k].1.abs(),
        utilisation: (bond_loads[k].0.norm() / bond_f).max(bond_loads[k].1.abs() / bond_m),
    };
    Ok(FastPlunge {
        result: PlungeResult {
            peak_deflection_mm: peak,
            // Elastic, it springs back; past the plastic moment a linear model cannot
            // say how far it stays bent (the overload is in `max_moment_ratio`).
            residual_deflection_mm: if yielded == 0 { 0.0 } else { f64::NAN },
            node_loads: [node_load(0, w.a), node_load(1, w.b)],
            collateral,
            energy_mj: energy,
            yielded_hinges: yielded,
            max_moment_ratio: ratio,
            slip_utilisation,
            knife_force_n: knife_force,
            face_friction_n: face_friction,
            set_walls: Vec::new(),
            set_shapes: Vec::new(),
            set_nodes: Vec::new(),
            converged,
            steps: iterations,
        },
        field,
        blade_push: loads,
        pieces: [0usize, 1].map(|k| {
            std::iter::once(k)
                .chain(piece_points[k].iter().copied())
                .map(|p| (points[p], Vec2::new(u[3 * p], u[3 * p + 1])))
                .collect()
        }),
    })
}

/// How far the intact wall gives at `s_mm` (arc length from node a) under a unit force
/// across it, before the blade has severed it, mm/N: the wall in its condensed
/// surroundings, on the hold-down's foundation where there is one. Between rigid nodes it
/// is the clamped-clamped closed form a³·b³/(3·E·I·L³) ([`super::beam`]); it grows as the
/// place moves away from the node, which is the paper's reason to cut close to a node ("a
/// wall cut far from its junction deforms strongly"). The plunge's damage does not use it
/// yet: that needs the blade's force on the foil before it shears.
pub fn intact_compliance_mm_per_n(
    sur: &Surroundings,
    block: &Block,
    material: &Material,
    s_mm: f64,
) -> Result<f64, FastError> {
    let wall = sur.wall;
    let Cut {
        elem,
        tangent,
        pieces,
        ..
    } = cut_at(sur, block, material, s_mm)?;
    let k = assemble(sur, &pieces, &elem);
    // The two cut ends tied back together (all three dofs): the wall whole again.
    let m = k.nrows();
    let mut kkt = nalgebra::DMatrix::<f64>::zeros(m + 3, m + 3);
    kkt.view_mut((0, 0), (m, m)).copy_from(&k);
    let [t0, t1] = pieces.tips;
    for j in 0..3 {
        for (t, v) in [(t0, 1.0), (t1, -1.0)] {
            kkt[(m + j, 3 * t + j)] = v;
            kkt[(3 * t + j, m + j)] = v;
        }
    }
    let across = tangent.perp();
    let mut rhs = nalgebra::DVector::<f64>::zeros(m + 3);
    rhs[3 * t0] = across.x;
    rhs[3 * t0 + 1] = across.y;
    let x = kkt.lu().solve(&rhs).ok_or_else(|| FastError::Frame {
        wall,
        source: FrameError::BadElement {
            element: 0,
            message: "the intact wall in its surroundings is singular".into(),
        },
    })?;
    Ok(across.x * x[3 * t0] + across.y * x[3 * t0 + 1])
}

/// The cut wall at a place: its section, its elements' properties (on the surroundings'
/// foundation), the tangent there and the two pieces the cut leaves.
struct Cut {
    sec: Section,
    elem: Element,
    tangent: Vec2,
    pieces: Pieces,
}

fn cut_at(
    sur: &Surroundings,
    block: &Block,
    material: &Material,
    s_mm: f64,
) -> Result<Cut, FastError> {
    let wall = sur.wall;
    let w = &block.walls[wall];
    let len = polyline_length(&w.points);
    let bad = |reason: &str| {
        FastError::from(RegionError::BadCut {
            wall,
            s_mm,
            reason: reason.into(),
        })
    };
    if !(s_mm.is_finite() && s_mm > 0.02 && s_mm < len - 0.02) {
        return Err(bad("within 0.02 mm of a node or off the wall"));
    }
    let sec = Section::of(material, block.foil_mm, block.height_mm, w.double);
    let elem = Element {
        a: 0,
        b: 0,
        ea_n: material.youngs_modulus_mpa * block.height_mm * sec.thickness_mm,
        ei_n_mm2: sec.ei_n_mm2,
        foundation_n_per_mm2: sur.foundation_n_per_mm2,
    };
    let (_, tangent) = point_at(&w.points, s_mm);
    let pieces = severed_pieces(sur, &w.points, s_mm, len)
        .ok_or_else(|| bad("leaving a piece without length"))?;
    Ok(Cut {
        sec,
        elem,
        tangent,
        pieces,
    })
}

/// The two pieces the cut leaves of its wall, as frame points after the retained ones
/// (node a, node b, touches): piece 0 from node a to the cut, piece 1 from node b.
struct Pieces {
    points: Vec<Vec2>,
    elements: Vec<(usize, usize)>,
    /// The cut end of each piece.
    tips: [usize; 2],
    piece_points: [Vec<usize>; 2],
}

/// The pieces of `wall_points` cut at `s_mm` (of `len`), in elements of at most the
/// surroundings' element length; `None` if a piece has no length.
fn severed_pieces(sur: &Surroundings, wall_points: &[Vec2], s_mm: f64, len: f64) -> Option<Pieces> {
    let nr = sur.retained.len();
    let mut points: Vec<Vec2> = sur.retained.iter().map(|&p| sur.frame.points[p]).collect();
    let pieces = [
        sub_polyline(wall_points, 0.0, s_mm),
        sub_polyline(wall_points, s_mm, len)
            .into_iter()
            .rev()
            .collect::<Vec<_>>(),
    ];
    let mut elements: Vec<(usize, usize)> = Vec::new();
    let mut tips = [0usize; 2];
    let mut piece_points: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    for (k, piece) in pieces.iter().enumerate() {
        let mut prev = k;
        for seg in piece.windows(2) {
            if seg[0].dist(seg[1]) < 1e-9 {
                continue;
            }
            let per = pieces_of(seg[0].dist(seg[1]), sur.element_mm);
            for j in 1..=per {
                points.push(seg[0].lerp(seg[1], j as f64 / per as f64));
                let next = points.len() - 1;
                elements.push((prev, next));
                piece_points[k].push(next);
                prev = next;
            }
        }
        tips[k] = prev;
    }
    (tips.iter().all(|&t| t >= nr)).then_some(Pieces {
        points,
        elements,
        tips,
        piece_points,
    })
}

/// The stiffness of the condensed surroundings with the pieces' elements on top.
fn assemble(sur: &Surroundings, pieces: &Pieces, elem: &Element) -> nalgebra::DMatrix<f64> {
    let nr = sur.retained.len();
    let m = 3 * pieces.points.len();
    let mut k = nalgebra::DMatrix::<f64>::zeros(m, m);
    k.view_mut((0, 0), (3 * nr, 3 * nr))
        .copy_from(&sur.stiffness);
    for &(a, b) in &pieces.elements {
        let ke = element_stiffness(pieces.points[a], pieces.points[b], elem);
        let d = [3 * a, 3 * a + 1, 3 * a + 2, 3 * b, 3 * b + 1, 3 * b + 2];
        for i in 0..6 {
            for j in 0..6 {
                k[(d[i], d[j])] += ke[i][j];
            }
        }
    }
    k
}

/// A contact: point `point` must move at least `gap` along `n` (the faces' friction is
/// added by [`solve_with_friction`]).
struct Contact {
    point: usize,
    n: Vec2,
    gap: f64,
    /// Which cut end (0, 1), or the touch's index + 2.
    what: usize,
}

/// The blade's contacts. It meets each cut end at its centre line (a foil's end face is
/// too narrow to carry a moment): the end must clear the blade's face, which the wall's
/// half thickness reaches further by the blade's obliquity. Each pressed point of a
/// neighbour must clear it by its depth. `normal` is the blade's face normal pointing
/// along the wall's tangent.
fn blade_contacts(
    sur: &Surroundings,
    pieces: &Pieces,
    tangent: Vec2,
    normal: Vec2,
    knife: &Knife,
    sec: &Section,
) -> Vec<Contact> {
    let wall_normal = tangent.perp();
    let half_blade = 0.5 * knife.thickness_mm;
    let mut contacts = Vec::new();
    for (piece, sign) in [(0usize, -1.0), (1, 1.0)] {
        // Piece a lies behind the cut (−tangent), piece b ahead.
        let n = normal * sign;
        contacts.push(Contact {
            point: pieces.tips[piece],
            n,
            gap: half_blade + 0.5 * sec.thickness_mm * n.dot(wall_normal).abs(),
            what: piece,
        });
    }
    for (j, t) in sur.touches.iter().enumerate() {
        contacts.push(Contact {
            point: 2 + j,
            n: t.push,
            gap: t.depth_mm,
            what: 2 + j,
        });
    }
    contacts
}

/// The contact problem's solution: displacements, contact forces (≥ 0 where active), and
/// the faces' friction as a tangential stiffness at each contact.
struct Solved {
    u: Vec<f64>,
    lambda: Vec<f64>,
    converged: bool,
    iterations: usize,
    face_stiffness: Vec<f64>,
}

/// Fixed-point rounds of the faces' friction, and the change of its stiffness between
/// rounds (relative to the largest) that ends them.
const FRICTION_ROUNDS: usize = 60;
const FRICTION_TOLERANCE: f64 = 1e-6;

/// [`solve_contacts`] with the blade's faces' friction ([`BladeFaces`]): at each contact
/// a spring along the face (`along`) of stiffness μ·N/√(s² + H²), which is the friction's
/// plan-view part μ·N·s/√(s² + H²) against the slide `s`; solved by fixed point (N and s
/// from the last round, half a step at a time), frictionless when μ = 0.
fn solve_with_friction(
    k: &nalgebra::DMatrix<f64>,
    contacts: &[Contact],
    along: Vec2,
    faces: &BladeFaces,
    knife: &Knife,
) -> Solved {
    let first = solve_contacts(k, contacts);
    if faces.friction <= 0.0 || !first.converged {
        return first;
    }
    let h = faces.bevel_height_mm(knife);
    let slide = |u: &[f64], c: &Contact| along.x * u[3 * c.point] + along.y * u[3 * c.point + 1];
    let mut kt = vec![0.0; contacts.len()];
    let mut solved = first;
    let mut iterations = solved.iterations;
    let mut settled = false;
    for _ in 0..FRICTION_ROUNDS {
        let target: Vec<f64> = contacts
            .iter()
            .zip(&solved.lambda)
            .map(|(c, &l)| faces.friction * l.max(0.0) / slide(&solved.u, c).hypot(h))
            .collect();
        let scale = target.iter().chain(&kt).fold(1e-12f64, |a, &b| a.max(b));
        let change = target
            .iter()
            .zip(&kt)
            .map(|(t, k)| (t - k).abs())
            .fold(0.0, f64::max);
        if change <= FRICTION_TOLERANCE * scale {
            settled = true;
            break;
        }
        for (k_old, t) in kt.iter_mut().zip(&target) {
            *k_old = 0.5 * (*k_old + t);
        }
        let mut kf = k.clone();
        for (c, &kc) in contacts.iter().zip(&kt) {
            let d = [3 * c.point, 3 * c.point + 1];
            let b = [along.x, along.y];
            for i in 0..2 {
                for j in 0..2 {
                    kf[(d[i], d[j])] += kc * b[i] * b[j];
                }
            }
        }
        solved = solve_contacts(&kf, contacts);
        iterations += solved.iterations;
        if !solved.converged {
            break;
        }
    }
    solved.converged &= settled;
    solved.iterations = iterations;
    solved.face_stiffness = kt;
    solved
}

/// Solves `k·u = f` with the contacts by an active set: every contact touches to begin
/// with; a pulling one is released (the worst first), a penetrating one added, until
/// nothing changes.
fn solve_contacts(k: &nalgebra::DMatrix<f64>, contacts: &[Contact]) -> Solved {
    let m = k.nrows();
    let moved = |c: &Contact, u: &[f64]| c.n.x * u[3 * c.point] + c.n.y * u[3 * c.point + 1];
    let mut active = vec![true; contacts.len()];
    let mut u = vec![0.0; m];
    let mut lambda = vec![0.0; contacts.len()];
    let mut converged = false;
    let mut iterations = 0;
    for _ in 0..(4 + 2 * contacts.len()) {
        iterations += 1;
        let act: Vec<usize> = (0..contacts.len()).filter(|&i| active[i]).collect();
        let na = act.len();
        let mut kkt = nalgebra::DMatrix::<f64>::zeros(m + na, m + na);
        kkt.view_mut((0, 0), (m, m)).copy_from(k);
        let mut rhs = nalgebra::DVector::<f64>::zeros(m + na);
        for (r, &ci) in act.iter().enumerate() {
            let c = &contacts[ci];
            for (j, v) in [c.n.x, c.n.y].iter().enumerate() {
                kkt[(m + r, 3 * c.point + j)] = *v;
                kkt[(3 * c.point + j, m + r)] = -*v;
            }
            rhs[m + r] = c.gap;
        }
        let Some(x) = kkt.lu().solve(&rhs) else {
            break;
        };
        u.copy_from_slice(&x.as_slice()[..m]);
        lambda.iter_mut().for_each(|l| *l = 0.0);
        for (r, &ci) in act.iter().enumerate() {
            lambda[ci] = x[m + r];
        }
        let pulling = (0..contacts.len())
            .filter(|&i| active[i] && lambda[i] < -1e-12)
            .min_by(|&a, &b| lambda[a].total_cmp(&lambda[b]));
        let mut changed = false;
        if let Some(i) = pulling {
            active[i] = false;
            changed = true;
        } else {
            for (i, c) in contacts.iter().enumerate() {
                if !active[i] && moved(c, &u) < c.gap - 1e-9 {
                    active[i] = true;
                    changed = true;
                }
            }
        }
        if !changed {
            converged = u.iter().chain(&lambda).all(|x| x.is_finite());
            break;
        }
    }
    Solved {
        u,
        lambda,
        converged,
        iterations,
        face_stiffness: vec![0.0; contacts.len()],
    }
}

/// The surroundings' field: the pieces and the blade load the retained points with S·u_r.
fn surroundings_field(sur: &Surroundings, u: &[f64]) -> Vec<f64> {
    let nr = sur.retained.len();
    let ur = nalgebra::DVector::from_column_slice(&u[..3 * nr]);
    let fr = &sur.stiffness * ur;
    let mut field = vec![0.0; sur.dofs()];
    for (j, col) in sur.columns.iter().enumerate() {
        for (f, c) in field.iter_mut().zip(col) {
            *f += fr[j] * c;
        }
    }
    field
}

/// Bending against the plastic moment everywhere (the pieces and the surroundings): the
/// hinges past it and the largest ratio.
fn bending_check(
    sur: &Surroundings,
    points: &[Vec2],
    elements: &[(usize, usize)],
    elem: &Element,
    u: &[f64],
    field: &[f64],
    sec: &Section,
) -> (usize, f64) {
    let local = Frame {
        points: points.to_vec(),
        elements: elements
            .iter()
            .map(|&(a, b)| Element {
                a,
                b,
                ..elem.clone()
            })
            .collect(),
        held: vec![[false; 3]; points.len()],
        ties: Vec::new(),
    };
    let mut yielded = 0;
    let mut ratio = 0.0f64;
    let mut check = |m: f64, mp: f64| {
        ratio = ratio.max(m.abs() / mp);
        yielded += usize::from(m.abs() > mp);
    };
    for e in 0..local.elements.len() {
        let f = end_forces(&local, e, u);
        check(f[2], sec.plastic_moment_n_mm);
        check(f[5], sec.plastic_moment_n_mm);
    }
    for (e, mp) in sur.element_plastic_moment.iter().enumerate() {
        let f = end_forces(&sur.frame, e, field);
        check(f[2], *mp);
        check(f[5], *mp);
    }
    (yielded, ratio)
}
