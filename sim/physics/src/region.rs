//! Cutting a region out of a block map as a wall network: the walls within a number of
//! rings of junctions around a cut (the local model and the larger patch model), the
//! walls the blade could reach, and the boundary held as the surrounding cells hold it.

use super::fast::HoldDown;
use super::material::Material;
use super::network::{graded_segments, uniform_segments, NetworkSpec, NodeSpec, Support, WallSpec};
use scenes::geom::{polyline_length, Vec2};
use scenes::index::BlockIndex;
use std::collections::{BTreeMap, BTreeSet};

/// How finely walls are split, and how far the region reaches.
#[derive(Clone, Debug, PartialEq)]
pub struct RegionOptions {
    /// Rings of walls around the cut wall's two nodes (1: the walls meeting them).
    pub rings: usize,
    /// Bending segments of a wall without a cut or load on it.
    pub wall_segments: usize,
    /// Where the hinges sit in the segments.
    pub hinges: super::network::HingeRule,
    /// Largest segment near a cut, mm (also at most a quarter of the node distance).
    pub fine_mm: f64,
    /// Largest segment on the cut wall away from the cut, mm.
    pub coarse_mm: f64,
    /// How the region's outer nodes are held. `Free`: the edge is free and the region is
    /// held against rigid motion only ([`rigid_hold`]). Clamping or pinning the edge of a
    /// lattice of inextensible walls locks it: a node tied by two walls to held nodes
    /// cannot move, and that spreads inward ring by ring.
    pub boundary: Support,
    /// Solver iterations a step (the welds that close the cells converge with them).
    pub solver_iterations: usize,
    /// The hold-down under every wall (`None`: none, and a free edge is held against
    /// rigid motion instead).
    pub hold_down: Option<HoldDown>,
    /// With a hold-down: the walls out to this many rings beyond the region's own, as a
    /// linear frame on the hold-down condensed to the region's edge (0 or no more than
    /// `rings`: none, the edge free on the foundation).
    pub far_rings: usize,
}

impl RegionOptions {
    /// A coarse rapier model: three rings of walls around the cut wall's nodes, two
    /// segments a wall, the edge free.
    pub fn local() -> RegionOptions {
        RegionOptions {
            rings: 3,
            wall_segments: 2,
            hinges: super::network::HingeRule::Midpoint,
            fine_mm: 0.2,
            coarse_mm: 2.5,
            boundary: Support::Free,
            solver_iterations: 4,
            hold_down: None,
            far_rings: 0,
        }
    }
    /// The rapier patch model the fast model is checked against: three rings, six
    /// segments a wall and 0.1 mm at the cut, the edge free, the cells' welds resolved.
    pub fn patch() -> RegionOptions {
        RegionOptions {
            rings: 3,
            wall_segments: 6,
            hinges: super::network::HingeRule::Midpoint,
            fine_mm: 0.1,
            coarse_mm: 1.0,
            boundary: Support::Free,
            solver_iterations: 8,
            hold_down: None,
            far_rings: 0,
        }
    }
    /// The rapier model in the scorer's conditions ([`super::scorer::PlungeModel::Held`]):
    /// [`HELD_RINGS`] ring of walls, [`HELD_WALL_SEGMENTS`] segment a wall with
    /// [`HELD_HINGES`] hinges, 0.2 mm at the cut and [`HELD_SOLVER_ITERATIONS`] solver
    /// iterations, on `hold_down` (the fast model's: the same foundation under every
    /// wall), the block beyond out to the fast model's rings as a linear frame condensed
    /// onto the region's edge. Without a hold-down, [`Self::held_wide`]: a free edge one
    /// ring out would leave the cut wall's nodes almost unheld.
    pub fn held(hold_down: Option<HoldDown>) -> RegionOptions {
        match hold_down {
            Some(_) => RegionOptions {
                rings: HELD_RINGS,
                wall_segments: HELD_WALL_SEGMENTS,
                solver_iterations: HELD_SOLVER_ITERATIONS,
                ..RegionOptions::held_wide(hold_down)
            },
            None => RegionOptions::held_wide(None),
        }
    }
    /// The rapier model on the hold-down where one ring is not enough: a plunge whose
    /// walls slide under the hold-down or yield, which the linear far field cannot do, or
    /// no hold-down (the edge free and held against rigid motion). [`HELD_RINGS_WIDE`]
    /// rings, [`HELD_WIDE_WALL_SEGMENTS`] segments a wall with [`HELD_HINGES`] hinges,
    /// four solver iterations (the welds that close the cells converge with them).
    pub fn held_wide(hold_down: Option<HoldDown>) -> RegionOptions {
        RegionOptions {
            rings: HELD_RINGS_WIDE,
            wall_segments: HELD_WIDE_WALL_SEGMENTS,
            hinges: HELD_HINGES,
            hold_down,
            far_rings: super::fast::FastOptions::default().rings,
            ..RegionOptions::local()
        }
    }
}

/// Rings of the rapier model on the hold-down ([`RegionOptions::held`]): the walls that
/// meet the cut wall's nodes. The block beyond is the linear far field, which agrees with
/// rapier wherever rapier stays linear: measured over 118 cuts of a typical block (seed
/// 7, 0.75 and 2 mm from a node), one ring with the far field against the fast model,
/// deflection within 2.1 % and node force within 2.5 %, at 0.06 s a cut against 1.0 s at
/// three rings (both at two segments a wall and four iterations). Where the walls slide
/// or yield ([`super::scorer::beyond_linear`]) the scorer runs
/// [`RegionOptions::held_wide`] instead.
pub const HELD_RINGS: usize = 1;
/// Bending segments a wall of the one-ring rapier model on the hold-down, with two Gauss
/// hinges ([`HELD_HINGES`]: exact for a wall loaded at its ends; the cut wall is graded
/// finer). Measured over 38 cuts of a typical block (seed 7, 0.75 and 2 mm from a node,
/// `physics::one_ring…`), against the fast model: one segment, node force within 1.9 %
/// and deflection within 2.0 % at 64 cuts / s on both cores; two segments, 10.2 % and
/// 2.0 % at 47 / s.
pub const HELD_WALL_SEGMENTS: usize = 1;
/// Solver iterations of the one-ring rapier model on the hold-down. Its walls form a tree
/// (no welds close a cell one ring out); the blade's contact needs two. Measured on the
/// same 38 cuts at one segment a wall: one iteration, deflection within 6.8 %; two,
/// within 1.9 % and node force within 1.8 % at 114 cuts / s; four, 2.0 % and 1.9 % at 64 / s.
pub const HELD_SOLVER_ITERATIONS: usize = 2;
/// Rings of the rapier model on the hold-down where one ring is not enough
/// ([`RegionOptions::held_wide`]).
pub const HELD_RINGS_WIDE: usize = 3;
/// Bending segments a wall of [`RegionOptions::held_wide`]. Measured against the fast
/// model over a plan's 48 plunges in cutting order at three rings: midpoint hinges at
/// four segments a wall left one node force 10.2 % apart (the S-bend 1/(N² − 1) too
/// stiff); Gauss hinges at two, with as many hinges, 3.2 % at worst.
pub const HELD_WIDE_WALL_SEGMENTS: usize = 2;
/// Where the hinges of the rapier models on the hold-down sit.
pub const HELD_HINGES: super::network::HingeRule = super::network::HingeRule::Gauss;

/// A region of the block as a network, in a frame centred on `origin` (block frame).
#[derive(Clone, Debug)]
pub struct Region {
    pub spec: NetworkSpec,
    pub origin: Vec2,
    /// Block node index of each network node.
    pub block_nodes: Vec<usize>,
    /// Index (into `spec.walls`) of the wall being cut.
    pub cut_wall: usize,
}

pub use crate::around::{arc_length_of, rigid_hold, wall_of, walls_in_rings, RegionError};

/// The region around a cut of `wall` at arc length `cut_s_mm`; `reach` adds every wall
/// within that distance of `cut_point` (the blade's reach) with its nodes. Walls in
/// `severed` (cut by earlier plunges) carry no load: they are left out, and a node is not
/// held for lacking them.
pub fn around_cut(
    index: &BlockIndex,
    material: &Material,
    wall: usize,
    cut_s_mm: f64,
    reach_mm: f64,
    opt: &RegionOptions,
    severed: &BTreeSet<usize>,
) -> Result<Region, RegionError> {
    around_cut_cached(
        index, material, wall, cut_s_mm, reach_mm, opt, severed, None,
    )
}

/// Far fields already condensed, by what they are condensed from: the planner asks for
/// many places on one wall, and they share a region's walls and edge. For one block (the
/// scorer that owns it holds the block).
#[derive(Debug, Default)]
pub struct FarFieldCache {
    condensed: std::sync::Mutex<BTreeMap<FarKey, std::sync::Arc<nalgebra::DMatrix<f64>>>>,
}

/// The material and hold-down (as written), the block's walls a far field is made of and
/// the nodes it is condensed onto.
type FarKey = (String, Vec<usize>, Vec<usize>);

/// [`around_cut`], taking the far field from `cache` when it holds it (and keeping it
/// there when not).
#[allow(clippy::too_many_arguments)]
pub fn around_cut_cached(
    index: &BlockIndex,
    material: &Material,
    wall: usize,
    cut_s_mm: f64,
    reach_mm: f64,
    opt: &RegionOptions,
    severed: &BTreeSet<usize>,
    cache: Option<&FarFieldCache>,
) -> Result<Region, RegionError> {
    let block = index.block();
    let w = wall_of(block, wall)?;
    let len = polyline_length(&w.points);
    let node_d = cut_s_mm.min(len - cut_s_mm);
    if !(cut_s_mm.is_finite()) || node_d < 0.02 {
        return Err(RegionError::BadCut {
            wall,
            s_mm: cut_s_mm,
            reason: format!("within {node_d:.3} mm of a node: too close to model a severed end"),
        });
    }
    let (cut_point, _) = super::network::point_at(&w.points, cut_s_mm);
    // Walls by rings of junctions.
    let mut walls = walls_in_rings(index, wall, opt.rings, severed);
    walls.insert(wall);
    for si in index.segments_near(cut_point, cut_point, reach_mm) {
        let wi = index.segment_wall(si);
        let (a, b) = index.segment(si);
        if scenes::geom::point_segment_distance(cut_point, a, b).0 <= reach_mm
            && (wi == wall || !severed.contains(&wi))
        {
            walls.insert(wi);
        }
    }
    // Nodes: every end of a chosen wall; held where one of its walls is left out.
    let mut node_of: BTreeMap<usize, usize> = BTreeMap::new();
    let mut block_nodes = Vec::new();
    for &wi in &walls {
        let o = &block.walls[wi];
        for m in [o.a, o.b] {
            node_of.entry(m).or_insert_with(|| {
                block_nodes.push(m);
                block_nodes.len() - 1
            });
        }
    }
    let mut nodes: Vec<NodeSpec> = block_nodes
        .iter()
        .map(|&m| {
            let complete = index
                .walls_at(m)
                .iter()
                .all(|x| walls.contains(x) || severed.contains(x));
            NodeSpec {
                position: block.nodes[m] - cut_point,
                support: if complete {
                    Support::Free
                } else {
                    opt.boundary
                },
            }
        })
        .collect();
    if opt.boundary == Support::Free && opt.hold_down.is_none() {
        let edge: Vec<(usize, Vec2)> = block_nodes
            .iter()
            .filter(|&&m| {
                !index
                    .walls_at(m)
                    .iter()
                    .all(|x| walls.contains(x) || severed.contains(x))
            })
            .map(|&m| (m, block.nodes[m]))
            .collect();
        if let Some((pin, held, axis)) =
            rigid_hold(&edge, super::network::point_at(&w.points, 0.5 * len).0)
        {
            for (k, &m) in block_nodes.iter().enumerate() {
                if m == pin {
                    nodes[k].support = Support::Pinned;
                } else if m == held {
                    nodes[k].support = Support::Slider { axis };
                }
            }
        }
    }
    let far_field = match &opt.hold_down {
        Some(h) if opt.far_rings > opt.rings => {
            let outer: BTreeSet<usize> = walls_in_rings(index, wall, opt.far_rings, severed)
                .into_iter()
                .filter(|wi| !walls.contains(wi))
                .collect();
            let edge: Vec<usize> = (0..block_nodes.len())
                .filter(|&k| {
                    index
                        .walls_at(block_nodes[k])
                        .iter()
                        .any(|wi| outer.contains(wi))
                })
                .collect();
            if edge.is_empty() {
                None
            } else {
                let at: Vec<usize> = edge.iter().map(|&k| block_nodes[k]).collect();
                let key: FarKey = (
                    format!("{material:?} {h:?}"),
                    outer.iter().copied().collect(),
                    at.clone(),
                );
                let held = cache.and_then(|c| c.condensed.lock().ok()?.get(&key).cloned());
                let stiffness = match held {
                    Some(k) => k.as_ref().clone(),
                    None => {
                        let k = super::fast::condensed_stiffness(
                            index,
                            material,
                            &outer,
                            &at,
                            Some(h),
                            2.0,
                        )
                        .map_err(|source| RegionError::FarField { wall, source })?;
                        if let Some(mut c) = cache.and_then(|c| c.condensed.lock().ok()) {
                            c.insert(key, std::sync::Arc::new(k.clone()));
                        }
                        k
                    }
                };
                Some(super::network::FarField {
                    nodes: edge,
                    stiffness,
                })
            }
        }
        _ => None,
    };
    let mut specs = Vec::new();
    let mut cut_wall = 0;
    for &wi in &walls {
        let o = &block.walls[wi];
        let points: Vec<Vec2> = o.points.iter().map(|p| *p - cut_point).collect();
        let l = polyline_length(&points);
        let (segments, cut_at) = if wi == wall {
            cut_wall = specs.len();
            let fine = opt.fine_mm.min(0.25 * node_d).max(0.005);
            let segs = graded_segments(l, &[cut_s_mm], fine, opt.coarse_mm, 2.0 * fine);
            let c = segs
                .iter()
                .position(|s| (s - cut_s_mm).abs() < 1e-9)
                .filter(|&c| c > 0 && c + 1 < segs.len());
            let Some(c) = c else {
                return Err(RegionError::BadCut {
                    wall,
                    s_mm: cut_s_mm,
                    reason: "not inside the wall".into(),
                });
            };
            (segs, Some(c))
        } else {
            (uniform_segments(l, opt.wall_segments), None)
        };
        specs.push(WallSpec {
            a: node_of[&o.a],
            b: node_of[&o.b],
            points,
            double: o.double,
            segments,
            cut_at,
            tag: wi,
        });
    }
    Ok(Region {
        spec: NetworkSpec {
            ties: Vec::new(),
            far_field,
            foundation: opt.hold_down.as_ref().map(|h| {
                let area = super::fast::area_per_wall_mm(block);
                super::network::Foundation {
                    n_per_mm2: h.foundation_n_per_mm2(area),
                    slip_n_per_mm: h.slip_n_per_mm(area),
                }
            }),
            hinges: opt.hinges,
            nodes,
            walls: specs,
            material: material.clone(),
            foil_mm: block.foil_mm,
            height_mm: block.height_mm,
        },
        origin: cut_point,
        block_nodes,
        cut_wall,
    })
}
