//! The knife's plunge: a kinematic blade footprint at the cut point and angle, whose
//! thickness grows from nothing to the blade's, severs its wall and pushes the cut ends
//! apart, touching whatever neighbouring wall is in its way; then it withdraws and the
//! walls settle to what stays bent.

use super::network::{p2, v, Network, TOOL_GROUP, WALL_GROUP};
use rapier2d::prelude::*;
use scenes::geom::Vec2;
pub use scenes::machine::Knife;
use serde::{Deserialize, Serialize};

/// The stepping of the quasi-static plunge on the rapier models (the blade itself is
/// the machine's [`Knife`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlungeSteps {
    /// Steps over which the blade's thickness grows to full (1 ms each).
    pub grow_steps: usize,
    /// Steps held at full thickness (equilibrium check).
    pub hold_steps: usize,
    /// Steps after withdrawal (what stays bent).
    pub relax_steps: usize,
    /// Largest change of the cut wall's deflection over the last hold step, relative to
    /// the deflection, that counts as equilibrium.
    pub settle_tolerance: f64,
}

impl Default for PlungeSteps {
    fn default() -> Self {
        PlungeSteps {
            grow_steps: 12,
            hold_steps: 12,
            relax_steps: 6,
            settle_tolerance: 1e-2,
        }
    }
}

/// The blade's faces against the foil: their friction, and the bevel over which each face
/// opens the cut while the blade moves down.
///
/// A face slides down the foil as fast as the blade plunges, and sideways (in plan view)
/// only as far as the cut end slides along it while the bevel opens the cut: over the
/// bevel's height H = (blade thickness / 2) / tan(bevel) the end is pushed out by the
/// blade's half thickness and slides `s` along the face. Coulomb friction acts against
/// the whole sliding, so its plan-view part is μ·N·s/√(s² + H²) against the slide
/// (a tangential spring μ·N/H for small slides, μ·N for large ones) and the rest,
/// μ·N·H/√(s² + H²), acts on the blade's plunge. A square blade pushes a cut end straight
/// out (s ≈ 0, no plan-view friction); a turned one makes it slide, and friction holds
/// it back.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BladeFaces {
    /// Coulomb friction of the blade's faces on the foil (0: frictionless). Nominal: the
    /// project's references give none (dry tool steel on aluminium is ≈ 0.5 in handbook
    /// tables); measure yours.
    pub friction: f64,
    /// Each face's bevel to the blade's mid-plane, degrees (a 30° edge: 15°).
    pub bevel_deg: f64,
}

impl Default for BladeFaces {
    /// Frictionless faces on a 15° bevel: the scorer's default until a friction is
    /// measured.
    fn default() -> Self {
        BladeFaces {
            friction: 0.0,
            bevel_deg: 15.0,
        }
    }
}

impl BladeFaces {
    /// The height over which a face opens the cut by the blade's half thickness, mm.
    pub fn bevel_height_mm(&self, knife: &Knife) -> f64 {
        let tan = self.bevel_deg.clamp(1.0, 89.0).to_radians().tan();
        0.5 * knife.thickness_mm / tan
    }

    /// A face pressing a cut end with `normal_n` that slides `slide_mm` along it: the
    /// friction's plan-view part (against the slide, N) and its part on the plunge (N).
    pub fn friction_split_n(&self, normal_n: f64, slide_mm: f64, knife: &Knife) -> (f64, f64) {
        let f = self.friction * normal_n.max(0.0);
        let h = self.bevel_height_mm(knife);
        let r = slide_mm.hypot(h);
        (f * slide_mm.abs() / r, f * h / r)
    }
}

/// The cutting edge's force to part a foil of thickness `wall_thickness_mm`, crossed by
/// a blade turned `cos_turn` (the cosine of its angle from square) from it, N: the work
/// per area of cut times the area parted per mm of plunge (the foil's thickness along
/// the blade, t / cos θ).
pub fn cutting_force_n(
    material: &super::material::Material,
    wall_thickness_mm: f64,
    cos_turn: f64,
) -> f64 {
    material.cutting_resistance_n_per_mm * wall_thickness_mm / cos_turn.abs().max(1e-3)
}

/// Calm steps in a row (each changing the cut wall's deflection by less than a tenth of
/// the settle tolerance) that end a plunge's hold on the hold-down.
const CALM_STEPS: usize = 3;

/// Load a node takes from the severed wall's piece attached to it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeLoad {
    /// Network node index (the caller maps it back to the block).
    pub node: usize,
    pub force_n: f64,
    pub moment_n_mm: f64,
    /// Force over the bond strength, or moment over the peel strength, whichever is worse
    /// (1 = the bond opens).
    pub utilisation: f64,
}

/// Contact force of the blade on a wall other than the one it cuts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Collateral {
    /// The wall's tag (its block index).
    pub wall: usize,
    pub force_n: f64,
}

/// A wall left bent past yield: its block index and its centre line after the plunge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetShape {
    pub wall: usize,
    pub points_mm: Vec<Vec2>,
}

/// What one plunge did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlungeResult {
    /// Largest displacement of the cut wall with the blade in, mm.
    pub peak_deflection_mm: f64,
    /// What stays after the blade withdraws (permanent set), mm.
    pub residual_deflection_mm: f64,
    pub node_loads: [NodeLoad; 2],
    pub collateral: Vec<Collateral>,
    /// Elastic energy in the walls with the blade in, mJ (N·mm).
    pub energy_mj: f64,
    /// Hinges that yielded (rapier), or element ends past the plastic moment (fast).
    pub yielded_hinges: usize,
    /// Largest bending moment over its wall's plastic moment, with the blade in.
    #[serde(default)]
    pub max_moment_ratio: f64,
    /// Largest hold-down force over what friction holds (> 1: the block slides under
    /// the hold-down; 0 without one).
    #[serde(default)]
    pub slip_utilisation: f64,
    /// The knife's force on the plunge from this wall, N: the cutting edge parting the
    /// foil ([`cutting_force_n`]) and the friction of its faces along the plunge
    /// ([`BladeFaces`]).
    #[serde(default)]
    pub knife_force_n: f64,
    /// The blade faces' plan-view friction on the cut ends and the walls they press, N
    /// (summed over the contacts; 0 with frictionless faces).
    #[serde(default)]
    pub face_friction_n: f64,
    /// Walls other than the cut one that the plunge left bent past yield (rapier): each
    /// wall's block index and its largest permanent hinge angle, radians.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set_walls: Vec<(usize, f64)>,
    /// The centre line each wall of `set_walls` is left with, blade withdrawn: its
    /// permanent set as a shape, in the frame of the model (the caller moves it to the
    /// block's), end nodes included. [`crate::scorer::PhysicsScorer::simulate_in_order`]
    /// carries it into the next plunges.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set_shapes: Vec<SetShape>,
    /// Where a plunge left walls set: each node of the model that stayed displaced
    /// (by more than a micrometre) and by how much, mm (network node index; the scorer
    /// maps it to the block's). The set walls' shapes end on these nodes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set_nodes: Vec<(usize, Vec2)>,
    /// Whether the solve reached equilibrium (and stayed finite). When false the numbers
    /// are the last state reached, not an answer.
    pub converged: bool,
    pub steps: usize,
}

impl PlungeResult {
    pub fn max_bond_utilisation(&self) -> f64 {
        self.node_loads
            .iter()
            .map(|n| n.utilisation)
            .fold(0.0, f64::max)
    }
    pub fn max_collateral_n(&self) -> f64 {
        self.collateral
            .iter()
            .map(|c| c.force_n)
            .fold(0.0, f64::max)
    }
}

/// One point where the blade touched a wall in the last step.
struct Touch {
    /// Index into the network's pieces.
    piece: usize,
    /// Where, on the wall (world frame), mm.
    at: Vec2,
    /// The blade's push on the wall there, N.
    on_wall: Vec2,
}

/// Every point where the blade `collider` touched a wall in the last step, with the
/// force of the step's contact impulse.
fn touches(net: &Network, collider: ColliderHandle) -> Vec<Touch> {
    let dt = net.world.integration_parameters.dt as f64;
    let mut out = Vec::new();
    for pair in net.world.narrow_phase.contact_pairs_with(collider) {
        let knife_first = pair.collider1 == collider;
        let other = if knife_first {
            pair.collider2
        } else {
            pair.collider1
        };
        let Some(&piece) = net.collider_piece.get(&other) else {
            continue;
        };
        let Some(rigid) = pair.rigid() else { continue };
        let c1 = match net.world.colliders.get(pair.collider1) {
            Some(c) => *c.position(),
            None => continue,
        };
        for m in rigid.solver_manifolds() {
            let n = p2(m.data.normal);
            for pt in &m.points {
                let imp = pt.data.impulse as f64;
                if imp <= 0.0 {
                    continue;
                }
                // The impulse pushes collider2 along the normal.
                let on_wall = if knife_first {
                    n * (imp / dt)
                } else {
                    n * (-imp / dt)
                };
                out.push(Touch {
                    piece,
                    at: p2(c1.transform_point(pt.local_p1)),
                    on_wall,
                });
            }
        }
    }
    out
}

/// The blade's faces' friction on the rapier walls ([`BladeFaces`]): the same law as the
/// fast model's, μ·N·s/√(s² + H²) against each touched point's slide `s` along the blade
/// from where it stood before the plunge, N the step's contact force there. Applied as a
/// force on each touched body for the next step, implicit as the hold-down's foundation
/// is (the hold's calm steps then mean the friction settled too).
struct FaceFriction {
    friction: f64,
    bevel_height_mm: f64,
    along: Vec2,
    /// Each body's pose before the plunge.
    rest: std::collections::HashMap<RigidBodyHandle, Pose>,
    /// The friction force applied on each body for the coming step, N, and its torque
    /// about the body's centre of mass, N·mm.
    applied: std::collections::HashMap<RigidBodyHandle, (Vec2, f64)>,
}

/// What the faces' friction came to at the last step.
#[derive(Default)]
struct FrictionSums {
    /// Its plan-view part, summed over the touches, N.
    plan_n: f64,
    /// Its part along the plunge, N.
    plunge_n: f64,
}

impl FaceFriction {
    fn new(net: &Network, faces: &BladeFaces, knife: &Knife, angle_rad: f64) -> Self {
        FaceFriction {
            friction: faces.friction.max(0.0),
            bevel_height_mm: faces.bevel_height_mm(knife),
            along: Vec2::from_angle(angle_rad),
            rest: net
                .world
                .bodies
                .iter()
                .map(|(h, b)| (h, *b.position()))
                .collect(),
            applied: Default::default(),
        }
    }

    /// The law at one touch: the plan-view force on the wall, its size, the part on the
    /// plunge and the secant stiffness along the blade (N/mm).
    fn at(&self, net: &Network, t: &Touch) -> (Vec2, f64, f64, f64) {
        let body = net.pieces[t.piece].body;
        let (Some(b), Some(rest)) = (net.world.bodies.get(body), self.rest.get(&body)) else {
            return (Vec2::ZERO, 0.0, 0.0, 0.0);
        };
        // The material point now at `at`, where it stood before the plunge.
        let local = b.position().inverse_transform_point(v(t.at));
        let before = p2(rest.transform_point(local));
        let slide = self.along.dot(t.at - before);
        let normal = t.on_wall.norm();
        let r = slide.hypot(self.bevel_height_mm);
        let f = self.friction * normal / r;
        (
            self.along * (-f * slide),
            f * slide.abs(),
            f * self.bevel_height_mm,
            f,
        )
    }

    /// Loads the friction for the coming step from the last step's touches, each touched
    /// body's share implicit ([`Network::set_implicit_stiffness`]: the law's secant
    /// stiffness μ·N/√(s² + H²) at its touches' centroid), so that a face that holds
    /// (large μ) stays stable.
    fn load(&mut self, net: &mut Network, touches: &[Touch]) -> FrictionSums {
        let mut sums = FrictionSums::default();
        // Each body: force, torque about its centre of mass, stiffness, Σ stiffness·point.
        let mut target: std::collections::HashMap<RigidBodyHandle, (Vec2, f64, f64, Vec2)> =
            Default::default();
        for t in touches {
            let (force, plan, plunge, k) = self.at(net, t);
            sums.plan_n += plan;
            sums.plunge_n += plunge;
            let body = net.pieces[t.piece].body;
            let Some(b) = net.world.bodies.get(body) else {
                continue;
            };
            let com = p2(b.center_of_mass());
            let e = target.entry(body).or_default();
            e.0 = e.0 + force;
            e.1 += (t.at - com).cross(force);
            e.2 += k;
            e.3 = e.3 + t.at * k;
        }
        let mut bodies: Vec<RigidBodyHandle> =
            self.applied.keys().chain(target.keys()).copied().collect();
        bodies.sort_by_key(|h| h.into_raw_parts());
        bodies.dedup();
        for h in bodies {
            let old = self.applied.get(&h).copied().unwrap_or_default();
            let (force, torque, k, moment) = target.get(&h).copied().unwrap_or_default();
            if let Some(b) = net.world.bodies.get_mut(h) {
                b.add_force(v(force - old.0), true);
                b.add_torque((torque - old.1) as Real, true);
            }
            let at = if k > 0.0 {
                moment * (1.0 / k)
            } else {
                Vec2::ZERO
            };
            net.set_implicit_stiffness(h, at, k);
            self.applied.insert(h, (force, torque));
        }
        sums
    }

    /// Takes the friction off (the blade withdrew).
    fn release(&mut self, net: &mut Network) {
        for (h, (force, torque)) in self.applied.drain() {
            if let Some(b) = net.world.bodies.get_mut(h) {
                b.add_force(v(-force), true);
                b.add_torque(-torque as Real, true);
            }
            net.set_implicit_stiffness(h, Vec2::ZERO, 0.0);
        }
    }
}

/// Plunges the blade at `at` (network frame) with its long axis at `angle_rad` into wall
/// `cut_wall` (an index into the network's walls), which the network must model as cut.
/// The blade's faces rub the walls they press with `faces`' friction ([`FaceFriction`]:
/// the fast model's law; none at μ 0, where the plunge is exactly the frictionless one).
pub fn plunge(
    net: &mut Network,
    cut_wall: usize,
    at: Vec2,
    angle_rad: f64,
    knife: &Knife,
    faces: &BladeFaces,
    stepping: &PlungeSteps,
) -> PlungeResult {
    let half_w = (0.5 * knife.width_mm) as f32;
    let half_t = 0.5 * knife.thickness_mm;
    let blade = net.world.insert_body(
        RigidBodyBuilder::kinematic_position_based()
            .translation(v(at))
            .rotation(angle_rad as f32),
    );
    let groups = InteractionGroups::new(TOOL_GROUP, WALL_GROUP, InteractionTestMode::And);
    let collider = net.world.insert_collider(
        ColliderBuilder::cuboid(half_w, 1e-4)
            .friction(0.0)
            .collision_groups(groups),
        Some(blade),
    );
    let spec = &net.spec.walls[cut_wall];
    let (node_a, node_b, cut_s) = (
        spec.a,
        spec.b,
        spec.cut_at.map(|c| spec.segments[c]).unwrap_or(0.0),
    );
    let height = net.spec.height_mm;
    let mat = net.spec.material.clone();
    let cut_thickness_mm = net.spec.foil_mm * if spec.double { 2.0 } else { 1.0 };
    let cut_tangent = super::network::point_at(&spec.points, cut_s).1;
    let mut finite = true;
    let mut peak = 0.0f64;
    let mut loads = [(Vec2::ZERO, 0.0), (Vec2::ZERO, 0.0)];
    let mut collateral: std::collections::BTreeMap<usize, f64> = Default::default();
    let mut energy = 0.0;
    let mut moment_ratio = 0.0;
    let mut slip = 0.0f64;
    let mut steps = 0;
    let mut last_change = f64::INFINITY;
    let mut prev_deflection = f64::NAN;
    let total = stepping.grow_steps.max(1) + stepping.hold_steps;
    // On the hold-down the walls settle within a few steps of the blade's full thickness
    // (the foundation is implicit): the hold ends after `CALM_STEPS` calm steps in a row.
    let held = net.is_held_down();
    let mut calm = 0;
    let mut friction =
        (faces.friction > 0.0).then(|| FaceFriction::new(net, faces, knife, angle_rad));
    let mut friction_sums = FrictionSums::default();
    for i in 1..=total {
        let frac = (i as f64 / stepping.grow_steps.max(1) as f64).min(1.0);
        let h = (half_t * frac).max(1e-4) as f32;
        if let Some(c) = net.world.colliders.get_mut(collider) {
            c.set_shape(SharedShape::cuboid(half_w, h));
        }
        if let Some(f) = &mut friction {
            let last = touches(net, collider);
            friction_sums = f.load(net, &last);
        }
        net.step();
        net.yield_hinges();
        steps += 1;
        if !net.is_finite() {
            finite = false;
            break;
        }
        let deflection = net.wall_deflection_mm(cut_wall);
        peak = peak.max(deflection);
        last_change = (deflection - prev_deflection).abs() / deflection.max(1e-6);
        prev_deflection = deflection;
        calm = if i > stepping.grow_steps && last_change <= 0.1 * stepping.settle_tolerance {
            calm + 1
        } else {
            0
        };
        let last = i == total || (held && calm >= CALM_STEPS);
        if last && held && friction.is_some() {
            // On the hold-down each step is a static solve, and the faces' law lags the
            // contact by a step while the blade grows (it overshoots, by up to 13 % at 10°
            // and μ 0.5): the deflection with the blade in is the one it settles at.
            peak = deflection;
        }
        slip = slip.max(net.slip_utilisation());
        if last {
            energy = net.elastic_energy();
            moment_ratio = net.max_moment_ratio();
            // Contact forces at full thickness, and the faces' friction on the cut wall's
            // pieces as this step had it.
            loads = [(Vec2::ZERO, 0.0), (Vec2::ZERO, 0.0)];
            let side = |piece: &super::network::Piece| {
                if piece.s1 <= cut_s + 1e-9 {
                    (0, node_a)
                } else {
                    (1, node_b)
                }
            };
            for t in touches(net, collider) {
                let piece = &net.pieces[t.piece];
                if piece.wall == cut_wall {
                    let (k, node) = side(piece);
                    let arm = t.at - (net.spec.nodes[node].position + net.node_displacement(node));
                    loads[k].0 = loads[k].0 + t.on_wall;
                    loads[k].1 += arm.cross(t.on_wall);
                } else {
                    *collateral
                        .entry(net.spec.walls[piece.wall].tag)
                        .or_default() += t.on_wall.norm();
                }
            }
            if let Some(f) = &friction {
                let mut seen = std::collections::HashSet::new();
                for piece in &net.pieces {
                    if piece.wall != cut_wall || !seen.insert(piece.body) {
                        continue;
                    }
                    let (Some(&(force, torque)), Some(b)) =
                        (f.applied.get(&piece.body), net.world.bodies.get(piece.body))
                    else {
                        continue;
                    };
                    let (k, node) = side(piece);
                    let com = p2(b.center_of_mass());
                    let arm = com - (net.spec.nodes[node].position + net.node_displacement(node));
                    loads[k].0 = loads[k].0 + force;
                    loads[k].1 += torque + arm.cross(force);
                }
            }
            // On the hold-down the bond carries the blade's push less what the table's
            // friction takes under the piece between them (its bodies other than the node's).
            if held {
                let mut seen = std::collections::HashSet::new();
                for piece in &net.pieces {
                    if piece.wall != cut_wall || !seen.insert(piece.body) {
                        continue;
                    }
                    let (k, node) = if piece.s1 <= cut_s + 1e-9 {
                        (0, node_a)
                    } else {
                        (1, node_b)
                    };
                    if piece.body == net.node_bodies[node] {
                        continue;
                    }
                    if let Some((at_w, force, own)) = net.foundation_pull(piece.body) {
                        let arm =
                            at_w - (net.spec.nodes[node].position + net.node_displacement(node));
                        loads[k].0 = loads[k].0 + force;
                        loads[k].1 += arm.cross(force) + own;
                    }
                }
            }
            break;
        }
    }
    // Withdraw and let the walls settle.
    net.world.remove_collider(collider);
    if let Some(f) = &mut friction {
        f.release(net);
    }
    if finite {
        for _ in 0..stepping.relax_steps {
            net.step();
            steps += 1;
        }
        finite = net.is_finite();
    }
    let residual = if finite {
        net.wall_deflection_mm(cut_wall)
    } else {
        f64::NAN
    };
    let bond_f = mat.bond_strength_n_per_mm * height;
    let bond_m = mat.bond_peel_n_mm_per_mm * height;
    let node_load = |k: usize, node: usize| NodeLoad {
        node,
        force_n: loads[k].0.norm(),
        moment_n_mm: loads[k].1.abs(),
        utilisation: (loads[k].0.norm() / bond_f).max(loads[k].1.abs() / bond_m),
    };
    PlungeResult {
        peak_deflection_mm: peak,
        residual_deflection_mm: residual,
        node_loads: [node_load(0, node_a), node_load(1, node_b)],
        collateral: collateral
            .into_iter()
            .map(|(wall, force_n)| Collateral { wall, force_n })
            .collect(),
        energy_mj: energy,
        yielded_hinges: net.springs.iter().filter(|s| s.rest_rad != 0.0).count(),
        max_moment_ratio: moment_ratio,
        slip_utilisation: slip,
        knife_force_n: cutting_force_n(
            &mat,
            cut_thickness_mm,
            Vec2::from_angle(angle_rad).perp().dot(cut_tangent),
        ) + friction_sums.plunge_n,
        face_friction_n: friction_sums.plan_n,
        set_walls: {
            let mut set: std::collections::BTreeMap<usize, f64> = Default::default();
            for sp in net
                .springs
                .iter()
                .filter(|sp| sp.rest_rad != 0.0 && sp.wall != cut_wall)
            {
                let e = set.entry(net.spec.walls[sp.wall].tag).or_default();
                *e = e.max(sp.rest_rad.abs());
            }
            set.into_iter().collect()
        },
        set_shapes: {
            let mut walls: Vec<usize> = net
                .springs
                .iter()
                .filter(|sp| sp.rest_rad != 0.0 && sp.wall != cut_wall)
                .map(|sp| sp.wall)
                .collect();
            walls.sort_unstable();
            walls.dedup();
            walls
                .into_iter()
                .map(|w| SetShape {
                    wall: net.spec.walls[w].tag,
                    points_mm: net.wall_shape(w),
                })
                .collect()
        },
        set_nodes: if net
            .springs
            .iter()
            .any(|sp| sp.rest_rad != 0.0 && sp.wall != cut_wall)
        {
            (0..net.spec.nodes.len())
                .map(|n| (n, net.node_displacement(n)))
                .filter(|(_, d)| d.norm() > 1e-3 && d.x.is_finite() && d.y.is_finite())
                .collect()
        } else {
            Vec::new()
        },
        converged: finite && last_change <= stepping.settle_tolerance,
        steps,
    }
}
