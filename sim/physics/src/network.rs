//! A network of walls as a rapier2d world: every wall an elastic beam, every node a
//! bonded junction, the region's boundary held by supports.
//!
//! Discretisation (PHYSICS-NOTES): a wall's arc length is split into bending segments;
//! a revolute joint with its own implicit spring (k = EI/Δs) sits at each segment's
//! midpoint, and the rigid pieces between springs are bodies. The half segments at the
//! ends are fused into the node bodies, so a node is one rigid junction of all its walls.
//! The whole network is one reduced-coordinate multibody over a spanning tree; each wall
//! that would close a loop (a cell) is split at a segment boundary inside it and closed
//! there with an impulse weld. Walls are inextensible: a honeycomb's in-plane response is
//! bending-dominated (axial strain is (t/l)² smaller), and a clamped wall needs one end
//! free to slide axially, as beam theory assumes.
//!
//! Every body starts unrotated, so joint frames carry no initial rotation and the rapier
//! solve starts from the drawn shape. Coordinates are in a local frame chosen by the
//! caller (near the origin: rapier is f32).

use super::material::{Material, Section};
use rapier2d::prelude::*;
use scenes::geom::Vec2;

/// How the surroundings hold a node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Support {
    Free,
    /// Position and rotation held.
    Clamped,
    /// Position held, rotation free.
    Pinned,
    /// Rotation held, free to slide along `axis` (unit), held across it.
    Roller {
        axis: Vec2,
    },
    /// Free to slide along `axis` and to rotate, held across it.
    Slider {
        axis: Vec2,
    },
}

#[derive(Clone, Debug)]
pub struct NodeSpec {
    pub position: Vec2,
    pub support: Support,
}

#[derive(Clone, Debug)]
pub struct WallSpec {
    pub a: usize,
    pub b: usize,
    /// Centre line from node `a` to node `b`.
    pub points: Vec<Vec2>,
    pub double: bool,
    /// Arc-length boundaries of the bending segments: 0 first, the length last,
    /// increasing, at least two segments.
    pub segments: Vec<f64>,
    /// Severed at this segment boundary (an index into `segments`, strictly inside).
    pub cut_at: Option<usize>,
    /// The caller's name for the wall (its index in the block).
    pub tag: usize,
}

/// A periodic boundary: node `from` (outside the patch) is the image of node `to` (inside
/// it) one period along `axis` (unit); it moves with `to` across `axis`, free along it,
/// and neither turns. The patch then repeats across its sides as the lattice does, each
/// side free to move along `axis` (no stress across the sides). Holding the pair from
/// turning is exact for a regular block loaded along or across its ribbon, whose nodes
/// all lie on mirror lines of the lattice and its load and so do not turn, away from
/// the plates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TieSpec {
    pub from: usize,
    pub to: usize,
    pub axis: Vec2,
}

/// The hold-down under every wall, in plan view: the friction of the table and the plate
/// at the walls' edges, elastic up to the pre-sliding displacement, then sliding at a
/// constant force (elastic–perfectly plastic, the slip kept). The same foundation as the
/// fast model's ([`super::fast::HoldDown`]), per mm of wall and the same both ways in
/// the plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Foundation {
    /// Stiffness per mm of wall, N/mm².
    pub n_per_mm2: f64,
    /// Force per mm of wall at which the wall slides, N/mm.
    pub slip_n_per_mm: f64,
}

/// What lies beyond the network's edge, as the stiffness it adds at the edge's nodes: a
/// dense symmetric matrix over the three dofs (x, y, rotation) of each of `nodes`, row
/// 3k + d for `nodes[k]`'s dof d (N/mm, N, N·mm/rad): a linear frame condensed to them
/// ([`super::fast::condensed_stiffness`]). Applied as a force each step, with each node's
/// own diagonal made implicit as the foundation's is.
#[derive(Clone, Debug)]
pub struct FarField {
    pub nodes: Vec<usize>,
    pub stiffness: nalgebra::DMatrix<f64>,
}

#[derive(Clone, Debug)]
pub struct NetworkSpec {
    /// Where the hinges sit in the walls' bending segments.
    pub hinges: HingeRule,
    /// The hold-down under the walls (`None`: none).
    pub foundation: Option<Foundation>,
    /// The block beyond the edge (`None`: the edge is free).
    pub far_field: Option<FarField>,
    pub nodes: Vec<NodeSpec>,
    pub walls: Vec<WallSpec>,
    /// Periodic boundaries between nodes (empty: none).
    pub ties: Vec<TieSpec>,
    pub material: Material,
    pub foil_mm: f64,
    pub height_mm: f64,
}

/// Where a wall's hinges sit in its bending segments: the quadrature of its bending
/// energy. A chain of rigid pieces joined by hinges of stiffness EI/w has the compliance
/// Σ w·M(s)·m(s)/EI over its hinges s, with weights w — a quadrature of the beam's
/// ∫ M·m/EI ds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HingeRule {
    /// One hinge at each segment's midpoint, k = EI/Δs: the midpoint rule, exact for a
    /// moment constant over the segment; an end-loaded wall of N segments comes out
    /// stiffer by 1/(N² − 1) in its S-bend (+6.7 % at four).
    #[default]
    Midpoint,
    /// Two hinges at each segment's Gauss–Legendre points (Δs/2·(1 ± 1/√3) from its
    /// start), k = 2·EI/Δs each: the two-point Gauss rule, exact for any moment linear
    /// over the segment — a wall loaded only at its ends and at segment boundaries, as
    /// in compression. Twice the hinges of the midpoint rule for the same segments.
    Gauss,
}

/// Why a network cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetworkError {
    #[error("wall {tag}: {message}")]
    BadWall { tag: usize, message: String },
    #[error("node {node}: {message}")]
    BadNode { node: usize, message: String },
}

/// One spring (a bending hinge) of the discretised network.
#[derive(Clone, Debug)]
pub struct Spring {
    /// Index into the spec's walls.
    pub wall: usize,
    /// Arc length of the hinge along its wall.
    pub s_mm: f64,
    pub k_n_mm_per_rad: f64,
    pub plastic_moment_n_mm: f64,
    /// Rest angle; moves when the hinge yields (permanent set), radians.
    pub rest_rad: f64,
    handle: MultibodyJointHandle,
}

/// A rigid piece of a wall: arc `[s0, s1]` carried by `body`.
#[derive(Clone, Debug)]
pub struct Piece {
    pub wall: usize,
    pub s0: f64,
    pub s1: f64,
    pub body: RigidBodyHandle,
    /// The piece's centre line, in the body's frame (the body starts at `origin`).
    pub local: Vec<Vec2>,
    pub origin: Vec2,
    pub colliders: Vec<ColliderHandle>,
}

/// Collision groups: walls touch only tools (knife, plates), never each other.
pub const WALL_GROUP: Group = Group::GROUP_1;
pub const TOOL_GROUP: Group = Group::GROUP_2;

/// The built world and the map from its bodies back to the spec.
pub struct Network {
    pub world: PhysicsWorld,
    pub spec: NetworkSpec,
    pub ground: RigidBodyHandle,
    pub node_bodies: Vec<RigidBodyHandle>,
    pub springs: Vec<Spring>,
    pub pieces: Vec<Piece>,
    /// Collider → index into `pieces`.
    pub collider_piece: std::collections::HashMap<ColliderHandle, usize>,
    /// Degrees of freedom of the multibody (what its cost grows with).
    pub dofs: usize,
    /// Each body's share of the foundation (empty without one).
    held: Vec<HeldBody>,
    /// The multibodies (one per floating part).
    multibodies: Vec<MultibodyIndex>,
    /// The far field's state (`None` without one).
    far: Option<FarState>,
    /// Each held body's implicit mass for its foundation and far field ([`mass_holds`]),
    /// which [`Network::set_implicit_stiffness`] adds to.
    held_mass: Vec<(RigidBodyHandle, MassProperties)>,
}

/// The far field in the world: its nodes' bodies, the stiffness, what of each node's own
/// block of it is made implicit (stability: the added mass must outweigh the coupling
/// between the edge's nodes) and the forces applied for the coming step.
#[derive(Clone, Debug)]
struct FarState {
    bodies: Vec<RigidBodyHandle>,
    rest: Vec<Vec2>,
    stiffness: nalgebra::DMatrix<f64>,
    /// Per node: the stiffness made implicit along the two principal axes of its own
    /// translational block, and in rotation.
    implicit: Vec<NodeImplicit>,
    /// Per node: the link that carries the stiff axis's extra share ([`far_axis`]).
    axis_bodies: Vec<RigidBodyHandle>,
    applied: Vec<(Vec2, f64)>,
}

/// A far-field node's implicit stiffness: N/mm along each of two perpendicular axes (unit
/// vectors, block frame; the soft one first), N·mm/rad in rotation.
///
/// Anisotropic on purpose. An edge node at the end of a straight run of walls is
/// thousands of times stiffer along it than across (measured: 5.6e4 against 32 N/mm at
/// two rings around a double wall of a typical block). One isotropic mass big enough for
/// the stiff direction's stability left the soft direction moving a 1/1,750th of the way
/// a step: the plunge looked settled long before it was, and slid 26 mm under a
/// hold-down the fast model had at half its friction.
#[derive(Clone, Copy, Debug)]
struct NodeImplicit {
    axes: [(Vec2, f64); 2],
    k_rot_n_mm_per_rad: f64,
}

/// A body's share of the foundation: the rigid piece(s) of wall it carries, on the
/// foundation, as one spring to the table at their centroid, in translation (k·L) and in
/// rotation (k·∫r² about the centroid).
///
/// Made implicit as the multibody makes its own joint springs: a backward-Euler step
/// from rest, m·v⁺ = dt·(F − K·(x − rest) − K·dt·v⁺), has its part in v⁺ as a mass added
/// to the body (at the centroid, with its inertia: rapier puts it into the multibody's
/// mass matrix with the body's own), the rest a force applied before the step. On the
/// hold-down every step starts from rest (the quasi-static solve carries no velocity from
/// step to step). Rapier splits a step into `n` substeps (its solver iterations), so a
/// constant force moves a body only (n + 1)/2n of the way its end velocity says (measured:
/// 0.625 at four); the mass is α·dt²·K with α = (n + 1)/2n, and a lone body on its spring
/// reaches the static answer in one step. The statics are exact whatever the stiffness
/// (the fixed point is the balance of forces), and a step is stable however stiff.
#[derive(Clone, Debug)]
struct HeldBody {
    body: RigidBodyHandle,
    /// The centroid in the body's frame and at rest in the world.
    local_centre: Vec2,
    rest_centre: Vec2,
    /// N/mm and N·mm/rad.
    k_n_per_mm: f64,
    k_rot_n_mm_per_rad: f64,
    /// The friction force at which it slides, N.
    slip_n: f64,
    /// How far it has slid (the spring's rest moves with it), mm.
    slid: Vec2,
    /// The force and the torque about the centre of mass applied for the coming step,
    /// taken off before the next one.
    applied: (Vec2, f64),
    /// The same as the foundation's pull on the body: where (the centroid), the force and
    /// the torque about the centroid.
    pull: (Vec2, Vec2, f64),
    /// The spring force before sliding capped it, over the slip force, at the last step.
    demand: f64,
}

/// Length, first and second moment (about the frame's origin) of a polyline: ∫ds, ∫r ds,
/// ∫|r|² ds.
fn moments(points: &[Vec2]) -> (f64, Vec2, f64) {
    let mut out = (0.0, Vec2::ZERO, 0.0);
    for w in points.windows(2) {
        let (p, q) = (w[0], w[1]);
        let l = p.dist(q);
        out.0 += l;
        out.1 = out.1 + (p + q) * (0.5 * l);
        out.2 += l * (p.dot(p) + p.dot(q) + q.dot(q)) / 3.0;
    }
    out
}

/// Uniform segment boundaries: `n` segments (at least one) over `length`.
pub fn uniform_segments(length_mm: f64, n: usize) -> Vec<f64> {
    let n = n.max(1);
    (0..=n).map(|i| length_mm * i as f64 / n as f64).collect()
}

/// Segment boundaries no longer than `coarse_mm`, refined to `fine_mm` within `zone_mm`
/// of each focus arc length (a load or a cut); every focus becomes a boundary.
pub fn graded_segments(
    length_mm: f64,
    focus: &[f64],
    fine_mm: f64,
    coarse_mm: f64,
    zone_mm: f64,
) -> Vec<f64> {
    let fine = fine_mm.max(1e-3);
    let coarse = coarse_mm.max(fine);
    let mut fixed: Vec<f64> = vec![0.0, length_mm];
    for &f in focus {
        if f > 0.0 && f < length_mm {
            fixed.push(f);
        }
    }
    fixed.sort_by(f64::total_cmp);
    fixed.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let size_at = |s: f64| {
        let d = focus
            .iter()
            .map(|f| (s - f).abs())
            .fold(f64::INFINITY, f64::min);
        if d <= zone_mm {
            fine
        } else {
            // Grow by half the distance beyond the zone: a smooth grading.
            (fine + 0.5 * (d - zone_mm)).min(coarse)
        }
    };
    let mut out = vec![0.0];
    for w in fixed.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        let mut s = lo;
        let mut inner = Vec::new();
        while s < hi {
            let step = size_at(s).min(size_at((s + size_at(s)).min(hi)));
            s += step;
            if s < hi - 0.3 * step {
                inner.push(s);
            }
        }
        out.extend(inner);
        out.push(hi);
    }
    if out.len() < 3 {
        out = uniform_segments(length_mm, 2);
    }
    out
}

/// Point and unit tangent at arc length `s` of a polyline.
pub fn point_at(points: &[Vec2], s: f64) -> (Vec2, Vec2) {
    let mut acc = 0.0;
    for w in points.windows(2) {
        let l = w[0].dist(w[1]);
        if acc + l >= s || std::ptr::eq(w, points.windows(2).last().unwrap_or(w)) {
            let t = if l > 0.0 {
                ((s - acc) / l).clamp(0.0, 1.0)
            } else {
                0.0
            };
            return (w[0].lerp(w[1], t), (w[1] - w[0]).normalized());
        }
        acc += l;
    }
    let p = points.last().copied().unwrap_or(Vec2::ZERO);
    (p, Vec2::new(1.0, 0.0))
}

/// The sub-polyline between arc lengths `s0` and `s1`.
pub fn sub_polyline(points: &[Vec2], s0: f64, s1: f64) -> Vec<Vec2> {
    let mut out = vec![point_at(points, s0).0];
    let mut acc = 0.0;
    for w in points.windows(2) {
        acc += w[0].dist(w[1]);
        if acc > s0 + 1e-9 && acc < s1 - 1e-9 {
            out.push(w[1]);
        }
    }
    out.push(point_at(points, s1).0);
    out
}

pub(crate) fn v(p: Vec2) -> Vector {
    Vector::new(p.x as f32, p.y as f32)
}
pub(crate) fn p2(p: Vector) -> Vec2 {
    Vec2::new(p.x as f64, p.y as f64)
}

enum EdgeKind {
    Spring {
        spring: usize,
    },
    Weld,
    Support(Support),
    /// A support's joint between two bodies (a tie's parts).
    Link(Support),
    /// Rotation shared, translation free.
    Turnless,
}

/// Refuses a spec with a non-finite node, a wall naming a missing node, too few or
/// non-finite points, segments that do not run from 0 to the wall's length, or a cut
/// that is not strictly inside.
fn check_spec(spec: &NetworkSpec) -> Result<(), NetworkError> {
    for (i, n) in spec.nodes.iter().enumerate() {
        if !n.position.is_finite() {
            return Err(NetworkError::BadNode {
                node: i,
                message: "position is not finite".into(),
            });
        }
    }
    for (i, t) in spec.ties.iter().enumerate() {
        if t.from >= spec.nodes.len()
            || t.to >= spec.nodes.len()
            || t.from == t.to
            || !t.axis.is_finite()
            || (t.axis.norm() - 1.0).abs() > 1e-6
        {
            return Err(NetworkError::BadNode {
                node: t.from.min(spec.nodes.len()),
                message: format!("tie {i} needs two distinct nodes of the network and a unit axis"),
            });
        }
    }
    for w in &spec.walls {
        let bad = |m: &str| NetworkError::BadWall {
            tag: w.tag,
            message: m.into(),
        };
        if w.a >= spec.nodes.len() || w.b >= spec.nodes.len() {
            return Err(bad("names a node that is not in the network"));
        }
        if w.points.len() < 2 || w.points.iter().any(|p| !p.is_finite()) {
            return Err(bad("needs at least two finite points"));
        }
        let len = scenes::geom::polyline_length(&w.points);
        let least = match spec.hinges {
            HingeRule::Midpoint => 3,
            HingeRule::Gauss => 2,
        };
        if w.segments.len() < least
            || w.segments[0] != 0.0
            || (w.segments[w.segments.len() - 1] - len).abs() > 1e-6 * len.max(1.0)
            || w.segments.windows(2).any(|p| p[1] - p[0] <= 1e-6)
        {
            return Err(bad(
                "segments must run from 0 to the wall's length, increasing, at least two (one with Gauss hinges)",
            ));
        }
        if let Some(c) = w.cut_at {
            if c == 0 || c + 1 >= w.segments.len() {
                return Err(bad("a cut must lie strictly inside the wall, at a segment boundary between two others"));
            }
        }
    }
    Ok(())
}

/// The spanning forest over the bodies (edge `i` in it or not): supports, then hinges,
/// then welds; what closes a loop is an impulse joint (only welds and supports can), so a
/// hinge that closes one is an error (`Err` with its edge).
fn spanning_forest(nb: usize, edges: &[Edge]) -> Result<Vec<bool>, usize> {
    let mut parent: Vec<usize> = (0..nb).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let rank = |e: &Edge| match e.kind {
        EdgeKind::Support(_) | EdgeKind::Link(_) | EdgeKind::Turnless => 0,
        EdgeKind::Spring { .. } => 1,
        EdgeKind::Weld => 2,
    };
    let mut order: Vec<usize> = (0..edges.len()).collect();
    order.sort_by_key(|&i| rank(&edges[i]));
    let mut tree = vec![false; edges.len()];
    for &i in &order {
        let (r1, r2) = (
            find(&mut parent, edges[i].b1),
            find(&mut parent, edges[i].b2),
        );
        if r1 != r2 {
            parent[r1] = r2;
            tree[i] = true;
        } else if matches!(edges[i].kind, EdgeKind::Spring { .. }) {
            return Err(i);
        }
    }
    Ok(tree)
}

struct Edge {
    /// Body indices (0 = ground).
    b1: usize,
    b2: usize,
    at: Vec2,
    kind: EdgeKind,
}

struct PendingSpring {
    wall: usize,
    s: f64,
    k: f64,
    mp: f64,
}

impl Network {
    pub fn build(spec: NetworkSpec) -> Result<Network, NetworkError> {
        check_spec(&spec)?;
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = 1.0; // ms
                                               // One solver iteration a step resolves the hinge springs (implicit, exact in one
                                               // step); the welds closing the cells need more (`set_solver_iterations`).
        world.integration_parameters.num_solver_iterations = 1;
        // Cheap inner iterations resolve the blade's contacts (measured: 1 and 4 leave
        // them half resolved, 16 gives the same answer as 30 steps more).
        world.integration_parameters.num_internal_pgs_iterations = 16;
        world.integration_parameters.contact_clustering = false;
        world.integration_parameters.contact_recycling = false;
        world.integration_parameters.normalized_allowed_linear_error = 1e-4;
        world.integration_parameters.normalized_prediction_distance = 0.02;

        // Bodies: 0 = ground, 1..=nodes, then pieces.
        let mut handles: Vec<RigidBodyHandle> = Vec::new();
        let ground = world.insert_body(RigidBodyBuilder::fixed());
        handles.push(ground);
        let mut node_bodies = Vec::new();
        for n in &spec.nodes {
            let h = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .translation(v(n.position))
                    .can_sleep(false),
            );
            handles.push(h);
            node_bodies.push(h);
        }
        let mut pieces: Vec<Piece> = Vec::new();
        let mut edges: Vec<Edge> = Vec::new();
        let mut pending: Vec<PendingSpring> = Vec::new();

        for (i, n) in spec.nodes.iter().enumerate() {
            if n.support != Support::Free {
                edges.push(Edge {
                    b1: 0,
                    b2: i + 1,
                    at: n.position,
                    kind: EdgeKind::Support(n.support),
                });
            }
        }

        // A tie: node `from` held from turning (to the ground, translation free) and a
        // prismatic joint along the axis from it to node `to`, anchored where `to` is: `to`
        // moves with `from` across the axis, free along it, and does not turn either. The
        // joint's frame is `from`'s, which does not turn, and its anchors meet at `to`, so
        // no rotation swings an anchor across the period (a joint anchored on two turning
        // nodes a period apart lets a rotation θ move them period × θ apart: a soft shear
        // mode of the strip, measured at −50 % of the modulus). `from` is the joint's first
        // body whether it closes a loop or not (it hangs from the ground).
        for t in &spec.ties {
            edges.push(Edge {
                b1: 0,
                b2: t.from + 1,
                at: spec.nodes[t.from].position,
                kind: EdgeKind::Turnless,
            });
            edges.push(Edge {
                b1: t.from + 1,
                b2: t.to + 1,
                at: spec.nodes[t.to].position,
                kind: EdgeKind::Link(Support::Roller { axis: t.axis }),
            });
        }

        for (wi, w) in spec.walls.iter().enumerate() {
            let sec = Section::of(&spec.material, spec.foil_mm, spec.height_mm, w.double);
            let b = &w.segments;
            let m = b.len() - 1;
            // Hinges (arc length, the length of wall whose bending each carries).
            let hinges: Vec<(f64, f64)> = match spec.hinges {
                HingeRule::Midpoint => (1..=m)
                    .map(|j| (0.5 * (b[j - 1] + b[j]), b[j] - b[j - 1]))
                    .collect(),
                HingeRule::Gauss => (1..=m)
                    .flat_map(|j| {
                        let (c, half) = (0.5 * (b[j - 1] + b[j]), 0.5 * (b[j] - b[j - 1]));
                        let g = half / 3f64.sqrt();
                        [(c - g, half), (c + g, half)]
                    })
                    .collect(),
            };
            let nh = hinges.len();
            // Rigid arcs between hinges: [0, h1] (node a), [h_i, h_i+1], [h_n, L] (node b).
            // The interior arc holding the split is split there: the cut, or a weld in
            // the middle of the wall.
            let split_s = match w.cut_at {
                Some(c) => b[c],
                None if m >= 2 => b[m / 2],
                None => 0.5 * (hinges[0].0 + hinges[nh - 1].0),
            };
            // Each interior arc with what joins it to the previous body: a hinge (index
            // into `hinges`) or the split.
            let mut arcs: Vec<(f64, f64, Option<usize>)> = Vec::new();
            for i in 1..nh {
                let (s0, s1) = (hinges[i - 1].0, hinges[i].0);
                if s0 < split_s && split_s < s1 {
                    arcs.push((s0, split_s, Some(i - 1)));
                    arcs.push((split_s, s1, None));
                } else {
                    arcs.push((s0, s1, Some(i - 1)));
                }
            }
            let radius = (0.5 * sec.thickness_mm) as f32;
            let groups = InteractionGroups::new(WALL_GROUP, TOOL_GROUP, InteractionTestMode::And);
            let add_piece = |world: &mut PhysicsWorld,
                             body: RigidBodyHandle,
                             origin: Vec2,
                             s0: f64,
                             s1: f64|
             -> Piece {
                let pts = sub_polyline(&w.points, s0, s1);
                let local: Vec<Vec2> = pts.iter().map(|p| *p - origin).collect();
                let mut cs = Vec::new();
                for seg in local.windows(2) {
                    let l = seg[0].dist(seg[1]);
                    if l <= 1e-9 {
                        continue;
                    }
                    // A flat-ended box: a severed end's face meets the blade's face.
                    let mid = seg[0].lerp(seg[1], 0.5);
                    let ang = (seg[1] - seg[0]).angle();
                    let c = ColliderBuilder::cuboid((0.5 * l) as f32, radius)
                        .position(Pose::new(v(mid), ang as f32))
                        .mass((sec.mass_per_mm * l) as f32)
                        .friction(0.0)
                        .collision_groups(groups);
                    cs.push(world.insert_collider(c, Some(body)));
                }
                Piece {
                    wall: wi,
                    s0,
                    s1,
                    body,
                    local,
                    origin,
                    colliders: cs,
                }
            };
            // Node halves.
            for (node, s0, s1) in [(w.a, 0.0, hinges[0].0), (w.b, hinges[nh - 1].0, b[m])] {
                let origin = spec.nodes[node].position;
                let body = handles[node + 1];
                pieces.push(add_piece(&mut world, body, origin, s0, s1));
            }
            // Interior pieces, in order along the wall, each joined to the one before.
            let mut prev = w.a + 1;
            let mut joins: Vec<(usize, usize, Option<usize>)> = Vec::new();
            for &(s0, s1, join) in &arcs {
                let origin = point_at(&w.points, s0).0;
                let body = world.insert_body(
                    RigidBodyBuilder::dynamic()
                        .translation(v(origin))
                        .can_sleep(false),
                );
                handles.push(body);
                let bi = handles.len() - 1;
                pieces.push(add_piece(&mut world, body, origin, s0, s1));
                joins.push((prev, bi, join));
                prev = bi;
            }
            joins.push((prev, w.b + 1, Some(nh - 1)));
            for (b1, b2, join) in joins {
                match join {
                    Some(h) => {
                        pending.push(PendingSpring {
                            wall: wi,
                            s: hinges[h].0,
                            k: sec.ei_n_mm2 / hinges[h].1,
                            mp: sec.plastic_moment_n_mm,
                        });
                        edges.push(Edge {
                            b1,
                            b2,
                            at: point_at(&w.points, hinges[h].0).0,
                            kind: EdgeKind::Spring {
                                spring: pending.len() - 1,
                            },
                        });
                    }
                    None if w.cut_at.is_none() => edges.push(Edge {
                        b1,
                        b2,
                        at: point_at(&w.points, split_s).0,
                        kind: EdgeKind::Weld,
                    }),
                    None => {}
                }
            }
        }

        let nb = handles.len();
        let tree = spanning_forest(nb, &edges).map_err(|i| NetworkError::BadWall {
            tag: spec.walls[pending_wall(&edges[i], &pending)].tag,
            message:
                "a hinge closes a loop (two walls join the same nodes without a node between them)"
                    .into(),
        })?;
        // Orient the tree from the ground (or any root of a floating part) outward.
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); nb];
        for (i, e) in edges.iter().enumerate() {
            if tree[i] {
                adj[e.b1].push(i);
                adj[e.b2].push(i);
            }
        }
        let body_origin =
            |world: &PhysicsWorld, bi: usize| p2(world.bodies[handles[bi]].translation());
        let mut seen = vec![false; nb];
        let mut spring_handles: Vec<Option<MultibodyJointHandle>> = vec![None; pending.len()];
        let mut queue = std::collections::VecDeque::new();
        for root in 0..nb {
            if seen[root] {
                continue;
            }
            seen[root] = true;
            queue.push_back(root);
            while let Some(x) = queue.pop_front() {
                for &ei in &adj[x] {
                    let e = &edges[ei];
                    let y = if e.b1 == x { e.b2 } else { e.b1 };
                    if seen[y] {
                        continue;
                    }
                    seen[y] = true;
                    queue.push_back(y);
                    let a1 = e.at - body_origin(&world, x);
                    let a2 = e.at - body_origin(&world, y);
                    let joint: GenericJoint = joint_of(&e.kind, a1, a2);
                    let h = world
                        .insert_multibody_joint(handles[x], handles[y], joint)
                        .ok_or_else(|| NetworkError::BadNode {
                            node: 0,
                            message: "rapier refused a multibody joint".into(),
                        })?;
                    if let EdgeKind::Spring { spring } = e.kind {
                        spring_handles[spring] = Some(h);
                    }
                }
            }
        }
        for (i, e) in edges.iter().enumerate() {
            if tree[i] {
                continue;
            }
            let a1 = e.at - body_origin(&world, e.b1);
            let a2 = e.at - body_origin(&world, e.b2);
            let joint = joint_of(&e.kind, a1, a2);
            world.insert_impulse_joint(handles[e.b1], handles[e.b2], joint);
        }
        let mut springs = Vec::with_capacity(pending.len());
        for (i, p) in pending.iter().enumerate() {
            let Some(handle) = spring_handles[i] else {
                return Err(NetworkError::BadWall {
                    tag: spec.walls[p.wall].tag,
                    message: "hinge left out of the multibody".into(),
                });
            };
            if let Some((mb, link)) = world.multibody_joints.get_mut(handle) {
                if let Some(l) = mb.link_mut(link) {
                    l.joint.set_spring(2, p.k as f32, 0.0);
                }
                // The multibody default damping (0.1) would bias a static solve.
                mb.damping_mut().fill(0.0);
            }
            springs.push(Spring {
                wall: p.wall,
                s_mm: p.s,
                k_n_mm_per_rad: p.k,
                plastic_moment_n_mm: p.mp,
                rest_rad: 0.0,
                handle,
            });
        }
        let mut dofs = 0;
        for mb in world.multibody_joints.multibodies() {
            dofs += mb.ndofs();
        }
        let mut collider_piece = std::collections::HashMap::new();
        for (i, p) in pieces.iter().enumerate() {
            for c in &p.colliders {
                collider_piece.insert(*c, i);
            }
        }
        let held = match spec.foundation {
            Some(f) if f.n_per_mm2 > 0.0 => hold_down(&pieces, f),
            _ => Vec::new(),
        };
        let far = match &spec.far_field {
            Some(f) => Some(far_state(&mut world, &spec, &node_bodies, f)?),
            None => None,
        };
        let held_mass = mass_holds(&mut world, &held, far.as_ref());
        let mut multibodies: Vec<MultibodyIndex> = Vec::new();
        for &h in &handles[1..] {
            if let Some(link) = world.multibody_joints.rigid_body_link(h) {
                if !multibodies.contains(&link.multibody) {
                    multibodies.push(link.multibody);
                }
            }
        }
        Ok(Network {
            world,
            spec,
            ground,
            node_bodies,
            springs,
            pieces,
            collider_piece,
            dofs,
            held,
            multibodies,
            far,
            held_mass,
        })
    }

    /// Current world position of a point given in a piece's body frame.
    pub fn piece_point(&self, piece: usize, local: Vec2) -> Vec2 {
        let p = &self.pieces[piece];
        let pose = self.world.bodies[p.body].position();
        p2(pose.transform_point(v(local)))
    }

    /// Largest displacement of any vertex of `wall`'s pieces from the drawn shape, mm.
    pub fn wall_deflection_mm(&self, wall: usize) -> f64 {
        let mut worst = 0.0f64;
        for (i, p) in self.pieces.iter().enumerate() {
            if p.wall != wall {
                continue;
            }
            for &l in &p.local {
                let now = self.piece_point(i, l);
                worst = worst.max(now.dist(p.origin + l));
            }
        }
        worst
    }

    /// The centre line of `wall` (an index into the spec's walls) as it is now, from its
    /// first point to its last: each piece's points where its body has moved them, the
    /// point a piece shares with the one before it taken once.
    pub fn wall_shape(&self, wall: usize) -> Vec<Vec2> {
        let mut pieces: Vec<usize> = (0..self.pieces.len())
            .filter(|&i| self.pieces[i].wall == wall)
            .collect();
        pieces.sort_by(|&a, &b| self.pieces[a].s0.total_cmp(&self.pieces[b].s0));
        let mut points = Vec::new();
        for (k, &i) in pieces.iter().enumerate() {
            let skip = usize::from(k > 0);
            for &l in self.pieces[i].local.iter().skip(skip) {
                points.push(self.piece_point(i, l));
            }
        }
        points
    }

    /// Displacement of a node from its drawn position, mm.
    pub fn node_displacement(&self, node: usize) -> Vec2 {
        let b = &self.world.bodies[self.node_bodies[node]];
        p2(b.translation()) - self.spec.nodes[node].position
    }

    fn hinge_angle(&self, s: &Spring) -> f64 {
        self.world
            .multibody_joints
            .get(s.handle)
            .and_then(|(mb, link)| mb.link(link))
            .map(|l| l.joint.coords()[2] as f64)
            .unwrap_or(0.0)
    }

    /// Largest hinge moment over its plastic moment.
    pub fn max_moment_ratio(&self) -> f64 {
        self.springs
            .iter()
            .map(|s| {
                (s.k_n_mm_per_rad * (self.hinge_angle(s) - s.rest_rad)).abs()
                    / s.plastic_moment_n_mm
            })
            .fold(0.0, f64::max)
    }

    /// Sets how many solver iterations a step takes. One resolves the hinge springs
    /// (implicit in the multibody); the welds that close the cells converge with more:
    /// a node's stiffness inside a patch is 2× too soft at 1 and within 10 % at 16.
    pub fn set_solver_iterations(&mut self, n: usize) {
        self.world.integration_parameters.num_solver_iterations = n.max(1);
        // The foundation's implicit mass depends on the substeps.
        self.held_mass = mass_holds(&mut self.world, &self.held, self.far.as_ref());
    }

    /// Makes a spring of stiffness `k_n_per_mm` at `at` (world frame) on `body`, whose
    /// force the caller applies before each step, implicit as the foundation's is: its
    /// mass α·dt²·k there, added to the body's foundation share (0 takes it off). From
    /// rest the statics do not depend on the mass; it keeps a stiff spring stable.
    pub fn set_implicit_stiffness(&mut self, body: RigidBodyHandle, at: Vec2, k_n_per_mm: f64) {
        let mut m = self
            .held_mass
            .iter()
            .find(|b| b.0 == body)
            .map(|b| b.1)
            .unwrap_or_default();
        let scale = implicit_scale(&self.world);
        if let Some(b) = self.world.bodies.get_mut(body) {
            if k_n_per_mm > 0.0 {
                let local = p2(b.position().inverse_transform_point(v(at)));
                m += MassProperties::new(v(local), (scale * k_n_per_mm) as f32, 0.0);
            }
            b.set_additional_mass_properties(m, false);
        }
    }

    /// Elastic energy stored in the hinges, N·mm (= mJ).
    pub fn elastic_energy(&self) -> f64 {
        self.springs
            .iter()
            .map(|s| {
                let d = self.hinge_angle(s) - s.rest_rad;
                0.5 * s.k_n_mm_per_rad * d * d
            })
            .sum()
    }

    /// Lets hinges beyond their plastic moment take a permanent set (elastic–perfectly
    /// plastic). Returns how many yielded.
    pub fn yield_hinges(&mut self) -> usize {
        let mut yielded = 0;
        for i in 0..self.springs.len() {
            let q = self.hinge_angle(&self.springs[i]);
            let s = &mut self.springs[i];
            let m = s.k_n_mm_per_rad * (q - s.rest_rad);
            if m.abs() > s.plastic_moment_n_mm {
                s.rest_rad = q - m.signum() * s.plastic_moment_n_mm / s.k_n_mm_per_rad;
                yielded += 1;
                let (k, r, h) = (s.k_n_mm_per_rad as f32, s.rest_rad as f32, s.handle);
                if let Some((mb, link)) = self.world.multibody_joints.get_mut(h) {
                    if let Some(l) = mb.link_mut(link) {
                        l.joint.set_spring(2, k, r);
                    }
                }
            }
        }
        yielded
    }

    /// Clears user forces and torques on every body.
    pub fn clear_loads(&mut self) {
        for (_, b) in self.world.bodies.iter_mut() {
            b.reset_forces(false);
            b.reset_torques(false);
        }
        // The foundation's and the far field's are loaded afresh before the next step.
        for h in &mut self.held {
            h.applied = (Vec2::ZERO, 0.0);
        }
        if let Some(f) = &mut self.far {
            f.applied.iter_mut().for_each(|a| *a = (Vec2::ZERO, 0.0));
        }
    }

    /// Adds a force (N) at a world point on a piece.
    pub fn push_piece(&mut self, piece: usize, at: Vec2, force: Vec2) {
        let h = self.pieces[piece].body;
        if let Some(b) = self.world.bodies.get_mut(h) {
            b.add_force_at_point(v(force), v(at), true);
        }
    }

    /// Whether every body's state is finite.
    pub fn is_finite(&self) -> bool {
        self.world.bodies.iter().all(|(_, b)| {
            let t = b.translation();
            t.x.is_finite() && t.y.is_finite() && b.rotation().angle().is_finite()
        })
    }

    /// One step (1 ms), with the foundation's and the far field's forces for it when
    /// there are any.
    pub fn step(&mut self) {
        self.load_holds();
        self.world.step();
    }

    /// The foundation's and the far field's forces for the coming step, from rest (the
    /// explicit part of their backward-Euler step; the implicit part is the mass they
    /// added), with sliding: a foundation spring stretched past the slip force slides until
    /// it holds just that.
    fn load_holds(&mut self) {
        if self.held.is_empty() && self.far.is_none() {
            return;
        }
        // From rest: every dynamic body here is a link of one of the multibodies.
        for &m in &self.multibodies {
            if let Some(mb) = self.world.multibody_joints.get_multibody_mut(m) {
                mb.generalized_velocity_mut().fill(0.0);
            }
        }
        for h in &mut self.held {
            let Some(b) = self.world.bodies.get_mut(h.body) else {
                continue;
            };
            // Off with the last step's.
            b.add_force(v(-h.applied.0), false);
            b.add_torque(-h.applied.1 as f32, false);
            let pose = *b.position();
            let centre = p2(pose.transform_point(v(h.local_centre)));
            let com = p2(b.center_of_mass());
            let mut stretch = centre - h.rest_centre - h.slid;
            let force = stretch * h.k_n_per_mm;
            h.demand = force.norm() / h.slip_n.max(1e-12);
            if h.demand > 1.0 {
                let keep = stretch * (1.0 / h.demand);
                h.slid = h.slid + (stretch - keep);
                stretch = keep;
            }
            let angle = pose.rotation.angle() as f64;
            let force = stretch * -h.k_n_per_mm;
            let own = -h.k_rot_n_mm_per_rad * angle;
            let torque = own + (centre - com).cross(force);
            b.add_force(v(force), false);
            b.add_torque(torque as f32, false);
            h.applied = (force, torque);
            h.pull = (centre, force, own);
        }
        if let Some(f) = &mut self.far {
            let n = f.bodies.len();
            let mut u = nalgebra::DVector::<f64>::zeros(3 * n);
            for (k, &h) in f.bodies.iter().enumerate() {
                if let Some(b) = self.world.bodies.get(h) {
                    let d = p2(b.translation()) - f.rest[k];
                    u[3 * k] = d.x;
                    u[3 * k + 1] = d.y;
                    u[3 * k + 2] = b.rotation().angle() as f64;
                }
            }
            let load = -(&f.stiffness * u);
            for (k, &h) in f.bodies.iter().enumerate() {
                let Some(b) = self.world.bodies.get_mut(h) else {
                    continue;
                };
                b.add_force(v(-f.applied[k].0), false);
                b.add_torque(-f.applied[k].1 as f32, false);
                // At the node (the body's origin), about the centre of mass.
                let at = p2(b.translation());
                let com = p2(b.center_of_mass());
                let force = Vec2::new(load[3 * k], load[3 * k + 1]);
                let torque = load[3 * k + 2] + (at - com).cross(force);
                b.add_force(v(force), false);
                b.add_torque(torque as f32, false);
                f.applied[k] = (force, torque);
            }
        }
    }

    /// The foundation's pull on `body` for the last step: where (its centroid), the force
    /// (N) and the torque about that point (N·mm); `None` if the body stands on none.
    pub fn foundation_pull(&self, body: RigidBodyHandle) -> Option<(Vec2, Vec2, f64)> {
        self.held.iter().find(|h| h.body == body).map(|h| h.pull)
    }

    /// Whether the network stands on a foundation or is held by a far field (each step
    /// then starts from rest).
    pub fn is_held_down(&self) -> bool {
        !self.held.is_empty() || self.far.is_some()
    }

    /// The largest foundation force over what friction holds, at the last step (> 1: that
    /// part of the wall slid; 0 without a foundation).
    pub fn slip_utilisation(&self) -> f64 {
        self.held.iter().map(|h| h.demand).fold(0.0, f64::max)
    }

    /// How far the walls have slid under the hold-down, at most, mm.
    pub fn max_slid_mm(&self) -> f64 {
        self.held.iter().map(|h| h.slid.norm()).fold(0.0, f64::max)
    }
}

/// Every body's share of the foundation: the spring at the centroid of its pieces that
/// [`Network::load_holds`] loads ([`mass_holds`] gives it the implicit part).
fn hold_down(pieces: &[Piece], f: Foundation) -> Vec<HeldBody> {
    let mut by_body: Vec<(RigidBodyHandle, Vec2, (f64, Vec2, f64))> = Vec::new();
    for p in pieces {
        let m = moments(&p.local);
        match by_body.iter_mut().find(|b| b.0 == p.body) {
            Some(b) => b.2 = (b.2 .0 + m.0, b.2 .1 + m.1, b.2 .2 + m.2),
            None => by_body.push((p.body, p.origin, m)),
        }
    }
    let mut held = Vec::new();
    for (body, origin, (length, first, second)) in by_body {
        if length <= 1e-9 {
            continue;
        }
        let centre = first * (1.0 / length);
        let k = f.n_per_mm2 * length;
        let k_rot = f.n_per_mm2 * (second - length * centre.dot(centre)).max(0.0);
        held.push(HeldBody {
            body,
            local_centre: centre,
            rest_centre: origin + centre,
            k_n_per_mm: k,
            k_rot_n_mm_per_rad: k_rot,
            slip_n: f.slip_n_per_mm * length,
            slid: Vec2::ZERO,
            applied: (Vec2::ZERO, 0.0),
            pull: (origin + centre, Vec2::ZERO, 0.0),
            demand: 0.0,
        });
    }
    held
}

/// The far field at the network's nodes, with the part of it each node takes implicitly:
/// β times its own block (the 2 × 2 translational block by its principal axes, and the
/// rotation), β = max(1, 0.6·λmax) where λmax is the largest eigenvalue of the stiffness
/// scaled by those blocks (a step from rest is then stable: 2·β·D exceeds the coupled
/// stiffness). The stiff axis's extra share rides on a link the node carries
/// ([`far_axis`]).
fn far_state(
    world: &mut PhysicsWorld,
    spec: &NetworkSpec,
    node_bodies: &[RigidBodyHandle],
    f: &FarField,
) -> Result<FarState, NetworkError> {
    let n = f.nodes.len();
    if f.stiffness.nrows() != 3 * n || f.stiffness.ncols() != 3 * n {
        return Err(NetworkError::BadNode {
            node: 0,
            message: format!(
                "the far field's stiffness is {}×{}, its {n} nodes need {}×{}",
                f.stiffness.nrows(),
                f.stiffness.ncols(),
                3 * n,
                3 * n
            ),
        });
    }
    if let Some(&bad) = f.nodes.iter().find(|&&m| m >= spec.nodes.len()) {
        return Err(NetworkError::BadNode {
            node: bad,
            message: "the far field names a node that is not in the network".into(),
        });
    }
    if f.stiffness.iter().any(|k| !k.is_finite()) {
        return Err(NetworkError::BadNode {
            node: f.nodes.first().copied().unwrap_or(0),
            message: "the far field's stiffness is not finite".into(),
        });
    }
    // Each node's own block, and its inverse square root for the scaling.
    let own: Vec<NodeImplicit> = (0..n)
        .map(|k| {
            let (i, j) = (3 * k, 3 * k + 1);
            let block = nalgebra::Matrix2::new(
                f.stiffness[(i, i)],
                f.stiffness[(i, j)],
                f.stiffness[(j, i)],
                f.stiffness[(j, j)],
            );
            let e = block.symmetric_eigen();
            let axis = |c: usize| {
                let a = Vec2::new(e.eigenvectors[(0, c)], e.eigenvectors[(1, c)]);
                (a * (1.0 / a.norm().max(1e-12)), e.eigenvalues[c].max(1e-9))
            };
            let (soft, stiff) = if e.eigenvalues[0] <= e.eigenvalues[1] {
                (0, 1)
            } else {
                (1, 0)
            };
            NodeImplicit {
                axes: [axis(soft), axis(stiff)],
                k_rot_n_mm_per_rad: f.stiffness[(3 * k + 2, 3 * k + 2)].max(1e-9),
            }
        })
        .collect();
    let mut scale = nalgebra::DMatrix::<f64>::zeros(3 * n, 3 * n);
    for (k, o) in own.iter().enumerate() {
        for (c, (a, kc)) in o.axes.iter().enumerate() {
            let r = 1.0 / kc.sqrt();
            for (d, ad) in [a.x, a.y].into_iter().enumerate() {
                scale[(3 * k + d, 3 * k + c)] = ad * r;
            }
        }
        scale[(3 * k + 2, 3 * k + 2)] = 1.0 / o.k_rot_n_mm_per_rad.sqrt();
    }
    let scaled = scale.transpose() * &f.stiffness * &scale;
    let lambda = scaled
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let beta = (0.6 * lambda).max(1.0);
    let implicit = own
        .into_iter()
        .map(|o| NodeImplicit {
            axes: o.axes.map(|(a, k)| (a, beta * k)),
            k_rot_n_mm_per_rad: beta * o.k_rot_n_mm_per_rad,
        })
        .collect::<Vec<_>>();
    let bodies: Vec<RigidBodyHandle> = f.nodes.iter().map(|&m| node_bodies[m]).collect();
    let axis_bodies = bodies
        .iter()
        .zip(&implicit)
        .map(|(&b, o)| far_axis(world, b, o))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(FarState {
        bodies,
        rest: f.nodes.iter().map(|&m| spec.nodes[m].position).collect(),
        stiffness: f.stiffness.clone(),
        implicit,
        axis_bodies,
        applied: vec![(Vec2::ZERO, 0.0); n],
    })
}

/// A massive link hung on a far-field node's body on a prismatic joint that slides across
/// the stiffer principal axis: the link follows the node along that axis and not across
/// it, so its mass adds to the node's along that axis only (the kinetic energy of a link
/// free to slide across is m·(v·a)²/2). The node itself takes the softer axis's share as
/// an isotropic mass, the link the difference: together exactly the node's block. Rapier's
/// bodies have one translational mass; this is how a multibody carries an anisotropic
/// one, at one more degree of freedom. The link has no collider and no load; where it
/// drifts across its axis does not matter, since every step starts from rest.
fn far_axis(
    world: &mut PhysicsWorld,
    node: RigidBodyHandle,
    o: &NodeImplicit,
) -> Result<RigidBodyHandle, NetworkError> {
    let at = world.bodies[node].translation();
    let link = world.insert_body(RigidBodyBuilder::dynamic().translation(at).can_sleep(false));
    // Free across the stiff axis: the slide is along the soft one.
    let joint: GenericJoint = PrismaticJointBuilder::new(v(o.axes[0].0)).build().into();
    world
        .insert_multibody_joint(node, link, joint)
        .ok_or_else(|| NetworkError::BadNode {
            node: 0,
            message: "rapier refused a far-field node's axis link".into(),
        })?;
    Ok(link)
}

/// Gives every held body the implicit part of its foundation and far field for the
/// world's substeps: the mass α·dt²·K at its centroid and the inertia α·dt²·K_rot,
/// α = (n + 1)/2n.
fn mass_holds(
    world: &mut PhysicsWorld,
    held: &[HeldBody],
    far: Option<&FarState>,
) -> Vec<(RigidBodyHandle, MassProperties)> {
    let scale = implicit_scale(world);
    let mut by_body: Vec<(RigidBodyHandle, MassProperties)> = Vec::new();
    let mut add = |body: RigidBodyHandle, at: Vec2, k: f64, k_rot: f64| {
        let m = MassProperties::new(v(at), (scale * k) as f32, (scale * k_rot) as f32);
        match by_body.iter_mut().find(|b| b.0 == body) {
            Some(b) => b.1 += m,
            None => by_body.push((body, m)),
        }
    };
    for h in held {
        add(h.body, h.local_centre, h.k_n_per_mm, h.k_rot_n_mm_per_rad);
    }
    if let Some(f) = far {
        for (k, &b) in f.bodies.iter().enumerate() {
            let o = &f.implicit[k];
            let [(_, soft), (_, stiff)] = o.axes;
            add(b, Vec2::ZERO, soft, o.k_rot_n_mm_per_rad);
            // Never massless: the link's slide would leave the mass matrix singular.
            add(
                f.axis_bodies[k],
                Vec2::ZERO,
                (stiff - soft).max(0.01 * stiff),
                0.0,
            );
        }
    }
    for (body, m) in &by_body {
        if let Some(b) = world.bodies.get_mut(*body) {
            b.set_additional_mass_properties(*m, false);
        }
    }
    by_body
}

/// The mass per stiffness, α·dt², that makes a spring whose force is applied before a
/// step implicit over the world's substeps, α = (n + 1)/2n.
fn implicit_scale(world: &PhysicsWorld) -> f64 {
    let dt = world.integration_parameters.dt as f64;
    let n = world.integration_parameters.num_solver_iterations.max(1) as f64;
    (n + 1.0) / (2.0 * n) * dt * dt
}

fn pending_wall(e: &Edge, pending: &[PendingSpring]) -> usize {
    match e.kind {
        EdgeKind::Spring { spring } => pending[spring].wall,
        _ => 0,
    }
}

fn joint_of(kind: &EdgeKind, a1: Vec2, a2: Vec2) -> GenericJoint {
    match kind {
        EdgeKind::Link(s) => joint_of(&EdgeKind::Support(*s), a1, a2),
        EdgeKind::Turnless => GenericJointBuilder::new(JointAxesMask::ANG_X)
            .local_anchor1(v(a1))
            .local_anchor2(v(a2))
            .build(),
        EdgeKind::Spring { .. } => RevoluteJointBuilder::new()
            .local_anchor1(v(a1))
            .local_anchor2(v(a2))
            .build()
            .into(),
        EdgeKind::Weld | EdgeKind::Support(Support::Clamped) | EdgeKind::Support(Support::Free) => {
            FixedJointBuilder::new()
                .local_anchor1(v(a1))
                .local_anchor2(v(a2))
                .build()
                .into()
        }
        EdgeKind::Support(Support::Pinned) => RevoluteJointBuilder::new()
            .local_anchor1(v(a1))
            .local_anchor2(v(a2))
            .build()
            .into(),
        EdgeKind::Support(Support::Roller { axis }) => PrismaticJointBuilder::new(v(*axis))
            .local_anchor1(v(a1))
            .local_anchor2(v(a2))
            .build()
            .into(),
        EdgeKind::Support(Support::Slider { axis }) => {
            let mut j: GenericJoint = PrismaticJointBuilder::new(v(*axis))
                .local_anchor1(v(a1))
                .local_anchor2(v(a2))
                .build()
                .into();
            j.locked_axes = JointAxesMask::LIN_Y;
            j
        }
    }
}
