//! In-plane uniaxial compression of a patch of core between two plates: the
//! force–displacement curve and the effective Young's modulus, in L or W.
//!
//! The patch is every wall wholly inside a window of `cells_across × cells_along` cells at
//! the block's centre (dangling walls pruned). Its sides are periodic where the block
//! repeats across the window ([`Sides`]): the walls crossing one side keep their outer
//! node, tied to its image one period across, so the patch is a slice of an endless strip
//! with no soft free edges; else they are free. The bottom plate holds the nodes nearest
//! it along the axis (free to slide along the plate; one is pinned so the patch cannot
//! drift); the top plate presses the nodes nearest it with equal forces (uniform pressure,
//! frictionless). Stress = force / (block height × patch width).
//!
//! Strain is measured twice. Between the plates (mean top-node displacement / patch
//! length) it includes the cells the plates cut (and free sides), which make a short patch
//! softer than the core. In the interior, an extensometer: two bands across the patch one
//! lattice period long each, whole periods apart in the middle half, the difference of
//! their mean displacements over the distance between them (a regular lattice's bands
//! hold the same places of its cells, so their departures from the mean strain cancel).
//! Across: the ties' stretch over the period, or the least-squares slope over the middle
//! half with free sides (for Poisson's ratio). The interior figure is the modulus reported
//! and checked against Gibson and Ashby; the plate figure is reported beside it.

use super::material::Material;
use super::network::{
    uniform_segments, HingeRule, Network, NetworkSpec, NodeSpec, Support, WallSpec,
};
use scenes::block::Block;
use scenes::geom::Vec2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Axis {
    /// Along the ribbon (the double walls).
    L,
    /// Across the ribbon (expansion direction).
    W,
}

/// How the patch's sides (parallel to the loading axis) are held.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sides {
    /// Periodic where the block repeats across the patch (a regular block), else free.
    #[default]
    Auto,
    /// Periodic: the patch is one period of an endless strip. The walls that cross one
    /// side keep their outer node, tied to its image one period across (the same motion
    /// along the axis, free across it, neither turning: `network::TieSpec`); those that
    /// cross the other side are that side's images and are left out. Refused where the
    /// block does not repeat across the patch.
    Periodic,
    /// Free: the walls that cross the sides are left out (a test piece cut from the
    /// block; the incomplete cells at the sides are soft).
    Free,
}

/// Which model a compression result comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CompressionModel {
    /// The rapier multibody patch, loaded in increments (the curve).
    #[default]
    Rapier,
    /// The linear frame of the same patch only (no curve, no rapier figures).
    Linear,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompressionOptions {
    pub axis: Axis,
    /// Patch size in cells, across and along the loading axis.
    pub cells_across: usize,
    pub cells_along: usize,
    /// Bending segments per wall.
    pub wall_segments: usize,
    /// Where the hinges sit in the segments (Gauss: exact for walls loaded at their ends).
    #[serde(default)]
    pub hinges: HingeRule,
    /// Load increments up to the largest strain.
    pub increments: usize,
    /// Largest nominal strain (estimated from Gibson–Ashby for the force), e.g. 0.005.
    pub max_strain: f64,
    /// Steps allowed per increment to reach equilibrium.
    pub max_steps_per_increment: usize,
    /// Relative change of the mean displacement between steps that counts as settled.
    pub tolerance: f64,
    /// Solver iterations a step (the welds closing the cells converge with them).
    #[serde(default = "one")]
    pub solver_iterations: usize,
    /// How the sides are held.
    #[serde(default)]
    pub sides: Sides,
}

fn one() -> usize {
    1
}

impl Default for CompressionOptions {
    fn default() -> Self {
        CompressionOptions {
            axis: Axis::W,
            // One period of the lattice across (two cells) with periodic sides.
            cells_across: 2,
            cells_along: 7,
            wall_segments: 1,
            hinges: HingeRule::Gauss,
            increments: 4,
            max_strain: 0.004,
            max_steps_per_increment: 600,
            tolerance: 2e-5,
            // For the welds and ties that close the strip's loops (rapier does not
            // warm-start joints on a multibody): at one iteration W does not settle and L
            // is −26 % from the frame, at four −3.8 % and −0.7 % (measured).
            solver_iterations: 4,
            sides: Sides::Auto,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub displacement_mm: f64,
    pub force_n: f64,
    pub strain: f64,
    pub stress_mpa: f64,
    /// The interior's strain along the axis (compression positive) and across it.
    #[serde(default)]
    pub interior_strain: f64,
    #[serde(default)]
    pub interior_lateral_strain: f64,
    pub steps: usize,
    pub converged: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompressionResult {
    #[serde(default)]
    pub model: CompressionModel,
    pub axis: Axis,
    /// How the sides were held (periodic or free; never auto).
    #[serde(default)]
    pub sides: Sides,
    /// Periodic ties across the sides (0 with free sides).
    #[serde(default)]
    pub ties: usize,
    /// Why the sides are free under `Sides::Auto` (the block does not repeat: where).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_because: Option<String>,
    pub walls: usize,
    pub nodes: usize,
    pub dofs: usize,
    pub patch_length_mm: f64,
    pub patch_width_mm: f64,
    pub curve: Vec<CurvePoint>,
    /// Nodes in the interior gauge (the middle half of the patch both ways).
    #[serde(default)]
    pub interior_nodes: usize,
    /// Secant modulus from the interior's strain (least squares through the origin), MPa.
    /// `None` when a load increment did not converge.
    pub modulus_mpa: Option<f64>,
    /// The same from the plates' displacement (the whole patch, free sides included), MPa.
    #[serde(default)]
    pub plate_modulus_mpa: Option<f64>,
    /// Poisson's ratio in the interior (lateral over axial strain; Gibson–Ashby: 1 for
    /// regular hexagons).
    #[serde(default)]
    pub poisson_ratio: Option<f64>,
    /// Gibson–Ashby's modulus for a regular hexagonal core of this cell, foil and
    /// material, MPa (the closed form the patch is checked against).
    pub gibson_ashby_mpa: f64,
    /// The same patch, supports and load on the linear frame ([`super::frame`], exact
    /// for a linear elastic patch), interior strain, MPa: what the rapier solve should
    /// approach.
    #[serde(default)]
    pub linear_modulus_mpa: Option<f64>,
    /// The linear frame's modulus from the plates' displacement, MPa.
    #[serde(default)]
    pub linear_plate_modulus_mpa: Option<f64>,
    pub converged: bool,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompressionError {
    #[error("the patch of {cells_across} × {cells_along} cells does not fit in the block ({width:.0} × {height:.0} mm); use a smaller patch or a larger block")]
    TooSmall {
        cells_across: usize,
        cells_along: usize,
        width: f64,
        height: f64,
    },
    #[error("the patch window holds no connected walls")]
    Empty,
    #[error("the block does not repeat across the {cells_across}-cell patch ({reason}), so its sides cannot be periodic; use free sides (--sides free) or a regular block")]
    NotPeriodic { cells_across: usize, reason: String },
    #[error(transparent)]
    Network(#[from] super::network::NetworkError),
}

/// The walls of the test window and how the plates hold and load them.
struct Patch {
    walls: Vec<usize>,
    block_nodes: Vec<usize>,
    centre: Vec2,
    axis_dir: Vec2,
    across_dir: Vec2,
    /// Indices into `block_nodes`.
    pinned: Option<usize>,
    bottom: Vec<usize>,
    top: Vec<usize>,
    /// Indices into `block_nodes`: the interior gauge.
    gauge: Vec<usize>,
    /// The extensometer: indices into `block_nodes` of the nodes in two bands across the
    /// axis, each one lattice period long, whole periods apart, in the interior.
    lower_band: Vec<usize>,
    upper_band: Vec<usize>,
    /// Periodic ties (indices into `block_nodes`): the outer node of a wall crossing a
    /// side, and its image one period across.
    ties: Vec<(usize, usize)>,
    sides: Sides,
    /// Why the sides are free where periodic ones were asked for where possible.
    free_because: Option<String>,
    length_mm: f64,
    width_mm: f64,
}

/// The walls a periodic patch takes across its sides, with its ties as block nodes.
struct PeriodicSides {
    walls: Vec<usize>,
    ties: Vec<(usize, usize)>,
}

/// The walls wholly inside the window along the axis that cross its `left` side, each
/// with its outer node's image one `period` across, and a check that the walls crossing
/// the `right` side are those images. `lat` is a point's coordinate across the axis,
/// `tol` how close an image must be.
fn periodic_sides(
    block: &Block,
    candidates: &[usize],
    lat: &dyn Fn(Vec2) -> f64,
    (left, right): (f64, f64),
    shift: Vec2,
    tol: f64,
) -> Result<PeriodicSides, String> {
    let near = |p: Vec2| {
        (0..block.nodes.len())
            .filter(|&n| block.nodes[n].dist(p) <= tol)
            .min_by(|&x, &y| block.nodes[x].dist(p).total_cmp(&block.nodes[y].dist(p)))
    };
    let mut walls = Vec::new();
    let mut ties = Vec::new();
    let mut crossing_right = Vec::new();
    for &w in candidates {
        let o = &block.walls[w];
        let (la, lb) = (lat(block.nodes[o.a]), lat(block.nodes[o.b]));
        let beyond_right = o.points.iter().any(|&p| lat(p) > right);
        let beyond_left = o.points.iter().any(|&p| lat(p) < left);
        if beyond_left && beyond_right {
            return Err(format!("wall {w} spans the whole patch"));
        }
        if beyond_right {
            if la <= right || lb <= right {
                crossing_right.push(w);
            }
            continue;
        }
        if !beyond_left {
            continue;
        }
        let outer = match (la < left, lb < left) {
            (true, false) => o.a,
            (false, true) => o.b,
            _ => continue,
        };
        let image = near(block.nodes[outer] + shift)
            .ok_or_else(|| format!("node {outer} on one side has no image on the other"))?;
        walls.push(w);
        if !ties.contains(&(outer, image)) {
            ties.push((outer, image));
        }
    }
    // Every wall crossing the right side must be the image of one crossing the left.
    for &w in &crossing_right {
        let o = &block.walls[w];
        let matched = walls.iter().any(|&l| {
            let m = &block.walls[l];
            let (pa, pb) = (block.nodes[m.a] + shift, block.nodes[m.b] + shift);
            let (qa, qb) = (block.nodes[o.a], block.nodes[o.b]);
            (pa.dist(qa) <= tol && pb.dist(qb) <= tol) || (pa.dist(qb) <= tol && pb.dist(qa) <= tol)
        });
        if !matched {
            return Err(format!(
                "wall {w} crosses one side with no wall crossing the other there"
            ));
        }
    }
    if walls.len() != crossing_right.len() {
        return Err(format!(
            "{} walls cross one side and {} the other",
            walls.len(),
            crossing_right.len()
        ));
    }
    Ok(PeriodicSides { walls, ties })
}

/// How far to move a line at `at` so it lies midway in the widest gap between the rows of
/// `coords` within half a `pitch` of it: a periodic patch's side (for a regular block,
/// the middles of the walls that cross it, where they carry no moment) or an
/// extensometer band's edge, so no node sits on either.
fn to_widest_gap(coords: &[f64], at: f64, pitch: f64) -> f64 {
    let mut near: Vec<f64> = coords
        .iter()
        .copied()
        .filter(|&l| (l - at).abs() <= pitch)
        .collect();
    near.sort_by(f64::total_cmp);
    near.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    near.windows(2)
        .map(|w| (w[1] - w[0], 0.5 * (w[0] + w[1])))
        .filter(|&(_, mid)| (mid - at).abs() <= 0.5 * pitch)
        .max_by(|x, y| x.0.total_cmp(&y.0))
        .map_or(0.0, |(_, mid)| mid - at)
}

fn select_patch(block: &Block, opt: &CompressionOptions) -> Result<Patch, CompressionError> {
    let a = block.cell_mm;
    // Loading axis in the block frame.
    let l_dir = Vec2::from_angle(block.ribbon_deg.to_radians());
    let w_dir = l_dir.perp();
    let (axis_dir, across_dir) = match opt.axis {
        Axis::L => (l_dir, w_dir),
        Axis::W => (w_dir, l_dir),
    };
    // Cell pitches of a regular hexagon with its double walls along L.
    let pitch_w = 2.0 * a * 30f64.to_radians().cos();
    let pitch_l = a * (1.0 + 30f64.to_radians().sin());
    let (p_along, p_across) = match opt.axis {
        Axis::L => (pitch_l, pitch_w),
        Axis::W => (pitch_w, pitch_l),
    };
    let len_along = p_along * opt.cells_along as f64;
    let len_across = p_across * opt.cells_across as f64;
    let (lo, hi) = scenes::geom::bounding_box(block.outline.iter().copied()).unwrap_or_default();
    let mut centre = scenes::geom::centroid(&block.outline);
    if opt.sides != Sides::Free {
        // Periodic sides midway between nodes, so no node sits on a side.
        let lats: Vec<f64> = block
            .nodes
            .iter()
            .filter(|&&p| (p - centre).dot(axis_dir).abs() <= 0.5 * len_along)
            .map(|&p| (p - centre).dot(across_dir))
            .collect();
        centre = centre + across_dir * to_widest_gap(&lats, -0.5 * len_across, p_across);
    }
    let inside = |p: Vec2| {
        let d = p - centre;
        d.dot(axis_dir).abs() <= 0.5 * len_along && d.dot(across_dir).abs() <= 0.5 * len_across
    };
    let fits = [
        centre + axis_dir * (0.5 * len_along) + across_dir * (0.5 * len_across),
        centre - axis_dir * (0.5 * len_along) - across_dir * (0.5 * len_across),
        centre + axis_dir * (0.5 * len_along) - across_dir * (0.5 * len_across),
        centre - axis_dir * (0.5 * len_along) + across_dir * (0.5 * len_across),
    ]
    .iter()
    .all(|&p| scenes::geom::point_in_polygon(p, &block.outline));
    if !fits {
        return Err(CompressionError::TooSmall {
            cells_across: opt.cells_across,
            cells_along: opt.cells_along,
            width: hi.x - lo.x,
            height: hi.y - lo.y,
        });
    }
    let mut walls: Vec<usize> = (0..block.walls.len())
        .filter(|&w| block.walls[w].points.iter().all(|&p| inside(p)))
        .collect();
    let lat_of = |p: Vec2| (p - centre).dot(across_dir);
    let along_inside: Vec<usize> = (0..block.walls.len())
        .filter(|&w| {
            block.walls[w]
                .points
                .iter()
                .all(|&p| (p - centre).dot(axis_dir).abs() <= 0.5 * len_along)
        })
        .collect();
    let mut free_because = None;
    let periodic = match opt.sides {
        Sides::Free => None,
        rule => match periodic_sides(
            block,
            &along_inside,
            &lat_of,
            (-0.5 * len_across, 0.5 * len_across),
            across_dir * len_across,
            0.02 * a,
        ) {
            Ok(p) => Some(p),
            Err(reason) => {
                let hint = if opt.axis == Axis::W && opt.cells_across % 2 == 1 {
                    "; across W loading the rows alternate, so take an even number of cells"
                } else {
                    ""
                };
                let reason = format!("{reason}{hint}");
                if rule == Sides::Periodic {
                    return Err(CompressionError::NotPeriodic {
                        cells_across: opt.cells_across,
                        reason,
                    });
                }
                free_because = Some(reason);
                None
            }
        },
    };
    let mut ties: Vec<(usize, usize)> = Vec::new();
    if let Some(p) = periodic {
        walls.extend(p.walls);
        ties = p.ties;
    }
    // Prune dangling walls (a node of degree 1, a tied pair counting as one node) and
    // ties whose image left the patch, until none is left.
    loop {
        let mut degree: BTreeMap<usize, usize> = BTreeMap::new();
        for &w in &walls {
            *degree.entry(block.walls[w].a).or_default() += 1;
            *degree.entry(block.walls[w].b).or_default() += 1;
        }
        let (walls_before, ties_before) = (walls.len(), ties.len());
        ties.retain(|&(from, to)| degree.contains_key(&from) && degree.contains_key(&to));
        // A node and its image are one node of the lattice: the walls at both count.
        for &(from, to) in &ties {
            let both = degree[&from] + degree[&to];
            degree.insert(from, both);
            degree.insert(to, both);
        }
        walls.retain(|&w| degree[&block.walls[w].a] > 1 && degree[&block.walls[w].b] > 1);
        if walls.len() == walls_before && ties.len() == ties_before {
            break;
        }
    }
    if walls.is_empty() {
        return Err(CompressionError::Empty);
    }
    let outer: std::collections::BTreeSet<usize> = ties.iter().map(|t| t.0).collect();
    let mut node_of: BTreeMap<usize, usize> = BTreeMap::new();
    let mut block_nodes: Vec<usize> = Vec::new();
    for &w in &walls {
        for n in [block.walls[w].a, block.walls[w].b] {
            node_of.entry(n).or_insert_with(|| {
                block_nodes.push(n);
                block_nodes.len() - 1
            });
        }
    }
    let coord = |n: usize| (block.nodes[n] - centre).dot(axis_dir);
    let lat = |n: usize| (block.nodes[n] - centre).dot(across_dir);
    // The outer nodes of the ties are images of nodes inside: held, loaded and gauged
    // through those.
    let own: Vec<usize> = (0..block_nodes.len())
        .filter(|&i| !outer.contains(&block_nodes[i]))
        .collect();
    let min_c = own
        .iter()
        .map(|&i| coord(block_nodes[i]))
        .fold(f64::INFINITY, f64::min);
    let max_c = own
        .iter()
        .map(|&i| coord(block_nodes[i]))
        .fold(f64::NEG_INFINITY, f64::max);
    let tol = 0.25 * a;
    let bottom: Vec<usize> = own
        .iter()
        .copied()
        .filter(|&i| coord(block_nodes[i]) <= min_c + tol)
        .collect();
    let top: Vec<usize> = own
        .iter()
        .copied()
        .filter(|&i| coord(block_nodes[i]) >= max_c - tol)
        .collect();
    let mid_c = 0.5 * (min_c + max_c);
    // Across, the middle half with free sides; the whole period with periodic ones (no
    // side to keep away from).
    let gauge_across = if ties.is_empty() { 0.25 } else { 0.5 } * len_across;
    let gauge: Vec<usize> = own
        .iter()
        .copied()
        .filter(|&i| {
            let n = block_nodes[i];
            (coord(n) - mid_c).abs() <= 0.25 * (max_c - min_c) && lat(n).abs() <= gauge_across
        })
        .collect();
    // The extensometer's bands: one period of the lattice along the axis each (so a
    // regular lattice's bands hold the same places of its cells, whose displacement
    // departs alike from the mean strain), whole periods apart, centred, within the
    // middle half where it holds two periods or more; edges midway between node rows.
    let period_along = match opt.axis {
        Axis::W => pitch_w,
        Axis::L => 2.0 * pitch_l,
    };
    let span = 0.5 * (max_c - min_c);
    let apart = ((span / period_along).floor() - 1.0).max(1.0);
    let gauged = |i: &usize| lat(block_nodes[*i]).abs() <= gauge_across;
    let rows: Vec<f64> = own
        .iter()
        .filter(|i| gauged(i))
        .map(|&i| coord(block_nodes[i]))
        .collect();
    let start = mid_c - 0.5 * (apart + 1.0) * period_along;
    let start = start + to_widest_gap(&rows, start, period_along);
    let band = |from: f64| -> Vec<usize> {
        own.iter()
            .copied()
            .filter(|i| gauged(i))
            .filter(|&i| (from..from + period_along).contains(&coord(block_nodes[i])))
            .collect()
    };
    let lower_band = band(start);
    let upper_band = band(start + apart * period_along);
    let sides = if ties.is_empty() {
        Sides::Free
    } else {
        Sides::Periodic
    };
    let ties: Vec<(usize, usize)> = ties
        .iter()
        .map(|&(from, to)| (node_of[&from], node_of[&to]))
        .collect();
    let pinned = bottom.iter().copied().min_by(|&x, &y| {
        lat(block_nodes[x])
            .abs()
            .total_cmp(&lat(block_nodes[y]).abs())
    });
    Ok(Patch {
        walls,
        block_nodes,
        centre,
        axis_dir,
        across_dir,
        pinned,
        bottom,
        top,
        gauge,
        lower_band,
        upper_band,
        ties,
        sides,
        free_because,
        length_mm: max_c - min_c,
        width_mm: len_across,
    })
}

/// The test patch's moduli on the linear frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinearModuli {
    /// From the interior's strain, MPa.
    pub interior_mpa: f64,
    /// From the plates' displacement, MPa.
    pub plate_mpa: f64,
    /// The interior's Poisson's ratio.
    pub poisson_ratio: f64,
}

/// The test patch's moduli on the linear frame alone (no rapier solve): fast, so it can
/// take patches far larger than the rapier test can.
pub fn linear_moduli_of(
    block: &Block,
    opt: &CompressionOptions,
) -> Result<LinearModuli, CompressionError> {
    let p = select_patch(block, opt)?;
    linear_modulus(block, &Material::of(block.material), &p).ok_or(CompressionError::Empty)
}

/// The compression test on the linear frame alone: the moduli of the same patch, no
/// curve.
pub fn compress_linear(
    block: &Block,
    opt: &CompressionOptions,
) -> Result<CompressionResult, CompressionError> {
    let p = select_patch(block, opt)?;
    let material = Material::of(block.material);
    let lin = linear_modulus(block, &material, &p).ok_or(CompressionError::Empty)?;
    Ok(CompressionResult {
        model: CompressionModel::Linear,
        axis: opt.axis,
        sides: p.sides,
        ties: p.ties.len(),
        free_because: p.free_because.clone(),
        walls: p.walls.len(),
        nodes: p.block_nodes.len(),
        dofs: 3 * p.block_nodes.len(),
        patch_length_mm: p.length_mm,
        patch_width_mm: p.width_mm,
        curve: Vec::new(),
        interior_nodes: p.gauge.len(),
        modulus_mpa: None,
        plate_modulus_mpa: None,
        poisson_ratio: Some(lin.poisson_ratio),
        gibson_ashby_mpa: gibson_ashby(block, &material, opt.axis),
        linear_modulus_mpa: Some(lin.interior_mpa),
        linear_plate_modulus_mpa: Some(lin.plate_mpa),
        converged: true,
    })
}

/// Gibson and Ashby's modulus of a regular hexagonal core of the block's cell, foil and
/// material along `axis`, MPa.
fn gibson_ashby(block: &Block, material: &Material, axis: Axis) -> f64 {
    let (ga_w, ga_l) =
        super::beam::gibson_ashby_moduli(block.foil_mm / block.cell_mm, 1.0, 30f64.to_radians());
    material.youngs_modulus_mpa
        * match axis {
            Axis::W => ga_w,
            Axis::L => ga_l,
        }
}

impl Patch {
    /// The interior's strains (compression along the axis, positive; the strain across
    /// it) from the nodes' positions and displacements in the patch's axes (x across the
    /// loading axis, y along it). Along: the extensometer, the difference of the bands'
    /// mean displacements over the distance of their mean positions. Across: with
    /// periodic sides, the ties' mean stretch over the period (the lattice's own lateral
    /// strain); with free sides, the least-squares slope over the gauge. `None` where a
    /// band is empty or the gauge too thin.
    fn strains(
        &self,
        pos: impl Fn(usize) -> Vec2,
        disp: impl Fn(usize) -> Vec2,
    ) -> Option<(f64, f64)> {
        let mean = |band: &[usize], f: &dyn Fn(usize) -> f64| {
            (!band.is_empty()).then(|| band.iter().map(|&i| f(i)).sum::<f64>() / band.len() as f64)
        };
        let (lo, hi) = (&self.lower_band, &self.upper_band);
        let length = mean(hi, &|i| pos(i).y)? - mean(lo, &|i| pos(i).y)?;
        let shortening = mean(lo, &|i| disp(i).y)? - mean(hi, &|i| disp(i).y)?;
        if length <= 1e-9 {
            return None;
        }
        let along = shortening / length;
        let across = if self.ties.is_empty() {
            interior_strains(self.gauge.iter().map(|&i| (pos(i), disp(i))))?.1
        } else {
            // The ties between the bands (all where none is: a short patch).
            let (y0, y1) = lo
                .iter()
                .chain(hi.iter())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| {
                    (a.min(pos(i).y), b.max(pos(i).y))
                });
            let between: Vec<(usize, usize)> = self
                .ties
                .iter()
                .copied()
                .filter(|&(_, to)| (y0..=y1).contains(&pos(to).y))
                .collect();
            let ties = if between.is_empty() {
                &self.ties
            } else {
                &between
            };
            ties.iter()
                .map(|&(from, to)| (disp(to).x - disp(from).x) / self.width_mm)
                .sum::<f64>()
                / ties.len() as f64
        };
        Some((along, across))
    }
}

/// The interior's strains, from its nodes' positions and displacements in the patch's
/// axes (x across the loading axis, y along it): the least-squares slopes of the
/// displacement against the position, as (compression along the axis, positive; the
/// strain across it). `None` with fewer than three distinct positions either way.
fn interior_strains(nodes: impl Iterator<Item = (Vec2, Vec2)>) -> Option<(f64, f64)> {
    let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sux, mut suy, mut sx_ux, mut sy_uy) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (p, u) in nodes {
        n += 1.0;
        sx += p.x;
        sy += p.y;
        sxx += p.x * p.x;
        syy += p.y * p.y;
        sux += u.x;
        suy += u.y;
        sx_ux += p.x * u.x;
        sy_uy += p.y * u.y;
    }
    if n < 3.0 {
        return None;
    }
    let var_x = sxx - sx * sx / n;
    let var_y = syy - sy * sy / n;
    if var_x <= 1e-9 || var_y <= 1e-9 {
        return None;
    }
    let along = (sy_uy - sy * suy / n) / var_y;
    let across = (sx_ux - sx * sux / n) / var_x;
    Some((-along, across))
}

/// Steps in a row within the tolerance that count as settled.
const CALM_STEPS: usize = 5;

/// Runs the compression test; `progress(i, n)` after each increment.
pub fn compress(
    block: &Block,
    opt: &CompressionOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<CompressionResult, CompressionError> {
    let material = Material::of(block.material);
    let patch = select_patch(block, opt)?;
    let Patch {
        ref walls,
        ref block_nodes,
        centre,
        axis_dir,
        across_dir,
        pinned,
        ref bottom,
        ref top,
        ref gauge,
        lower_band: _,
        upper_band: _,
        ref ties,
        sides,
        ref free_because,
        length_mm: _,
        width_mm: len_across,
    } = patch;
    let node_of: BTreeMap<usize, usize> = block_nodes
        .iter()
        .enumerate()
        .map(|(i, &n)| (n, i))
        .collect();
    let nodes: Vec<NodeSpec> = block_nodes
        .iter()
        .enumerate()
        .map(|(i, &n)| NodeSpec {
            position: block.nodes[n] - centre,
            support: if Some(i) == pinned {
                Support::Pinned
            } else if bottom.contains(&i) {
                Support::Slider { axis: across_dir }
            } else {
                Support::Free
            },
        })
        .collect();
    let specs: Vec<WallSpec> = walls
        .iter()
        .map(|&w| {
            let o = &block.walls[w];
            let points: Vec<Vec2> = o.points.iter().map(|p| *p - centre).collect();
            let l = scenes::geom::polyline_length(&points);
            WallSpec {
                a: node_of[&o.a],
                b: node_of[&o.b],
                points,
                double: o.double,
                segments: uniform_segments(l, opt.wall_segments),
                cut_at: None,
                tag: w,
            }
        })
        .collect();
    let spec = NetworkSpec {
        foundation: None,
        far_field: None,
        hinges: opt.hinges,
        nodes,
        walls: specs,
        ties: ties
            .iter()
            .map(|&(from, to)| super::network::TieSpec {
                from,
                to,
                axis: across_dir,
            })
            .collect(),
        material: material.clone(),
        foil_mm: block.foil_mm,
        height_mm: block.height_mm,
    };
    let linear = linear_modulus(block, &material, &patch);
    let mut net = Network::build(spec)?;
    net.set_solver_iterations(opt.solver_iterations);
    let patch_length = patch.length_mm;
    let width = len_across;
    let ga = gibson_ashby(block, &material, opt.axis);
    let f_max = ga * opt.max_strain * block.height_mm * width;
    let mut curve = Vec::new();
    let mut all_converged = true;
    let n_inc = opt.increments.max(1);
    for i in 1..=n_inc {
        let f = f_max * i as f64 / n_inc as f64;
        let per = f / top.len().max(1) as f64;
        let mut prev = f64::NAN;
        let mut steps = 0;
        let mut converged = false;
        let mut disp = 0.0;
        let mut calm = 0;
        for _ in 0..opt.max_steps_per_increment {
            net.clear_loads();
            for &t in top {
                let h = net.node_bodies[t];
                if let Some(b) = net.world.bodies.get_mut(h) {
                    b.add_force(super::network::v(axis_dir * (-per)), true);
                }
            }
            net.step();
            steps += 1;
            if !net.is_finite() {
                break;
            }
            disp = top
                .iter()
                .map(|&t| -net.node_displacement(t).dot(axis_dir))
                .sum::<f64>()
                / top.len().max(1) as f64;
            // Settled when calm for several steps in a row: the loops' slow creep can
            // pause for a step (measured: one increment "settled" after 16 steps 8 %
            // stiff).
            if prev.is_finite() && (disp - prev).abs() <= opt.tolerance * disp.abs().max(1e-9) {
                calm += 1;
                if calm >= CALM_STEPS {
                    converged = true;
                    break;
                }
            } else {
                calm = 0;
            }
            prev = disp;
        }
        all_converged &= converged;
        let strain = disp / patch_length;
        let local = |p: Vec2| Vec2::new(p.dot(across_dir), p.dot(axis_dir));
        let (interior_strain, interior_lateral_strain) = patch
            .strains(
                |g| local(net.spec.nodes[g].position),
                |g| local(net.node_displacement(g)),
            )
            .unwrap_or((f64::NAN, f64::NAN));
        curve.push(CurvePoint {
            displacement_mm: disp,
            force_n: f,
            strain,
            stress_mpa: f / (block.height_mm * width),
            interior_strain,
            interior_lateral_strain,
            steps,
            converged,
        });
        progress(i, n_inc);
        if !net.is_finite() {
            break;
        }
    }
    // Least squares through the origin of stress against a strain.
    let secant = |strain: &dyn Fn(&CurvePoint) -> f64| {
        if !all_converged || curve.is_empty() {
            return None;
        }
        let (sxy, sxx) = curve.iter().fold((0.0, 0.0), |(a, b), p| {
            (a + strain(p) * p.stress_mpa, b + strain(p) * strain(p))
        });
        let e = sxy / sxx;
        (sxx > 0.0 && e.is_finite() && e > 0.0).then_some(e)
    };
    let modulus = secant(&|p| p.interior_strain);
    let plate_modulus = secant(&|p| p.strain);
    let poisson_ratio = curve
        .last()
        .map(|p| p.interior_lateral_strain / p.interior_strain)
        .filter(|v| v.is_finite() && modulus.is_some());
    Ok(CompressionResult {
        model: CompressionModel::Rapier,
        axis: opt.axis,
        sides,
        ties: ties.len(),
        free_because: free_because.clone(),
        walls: walls.len(),
        nodes: block_nodes.len(),
        dofs: net.dofs,
        patch_length_mm: patch_length,
        patch_width_mm: width,
        curve,
        interior_nodes: gauge.len(),
        modulus_mpa: modulus,
        plate_modulus_mpa: plate_modulus,
        poisson_ratio,
        gibson_ashby_mpa: ga,
        linear_modulus_mpa: linear.map(|l| l.interior_mpa),
        linear_plate_modulus_mpa: linear.map(|l| l.plate_mpa),
        converged: all_converged,
    })
}

/// The patch's modulus on the linear frame, in axes (across, along) so the bottom plate
/// holds one axis: unit total force on the top nodes, mean top displacement.
fn linear_modulus(block: &Block, material: &Material, s: &Patch) -> Option<LinearModuli> {
    let (walls, block_nodes) = (&s.walls, &s.block_nodes);
    let (width_mm, length_mm) = (s.width_mm, s.length_mm);
    use super::frame::{Element, Frame};
    let local = |p: Vec2| {
        let d = p - s.centre;
        Vec2::new(d.dot(s.across_dir), d.dot(s.axis_dir))
    };
    let mut frame = Frame::default();
    let mut point_of: BTreeMap<usize, usize> = BTreeMap::new();
    for &n in block_nodes.iter() {
        point_of.insert(n, frame.point(local(block.nodes[n])));
    }
    for &w in walls.iter() {
        let o = &block.walls[w];
        let sec = super::material::Section::of(material, block.foil_mm, block.height_mm, o.double);
        let ea = material.youngs_modulus_mpa * block.height_mm * sec.thickness_mm;
        let mut prev = point_of[&o.a];
        for (k, p) in o.points.iter().enumerate().skip(1) {
            let next = if k + 1 == o.points.len() {
                point_of[&o.b]
            } else {
                frame.point(local(*p))
            };
            frame.elements.push(Element {
                a: prev,
                b: next,
                ea_n: ea,
                ei_n_mm2: sec.ei_n_mm2,
                foundation_n_per_mm2: 0.0,
            });
            prev = next;
        }
    }
    for &i in &s.bottom {
        frame.held[point_of[&block_nodes[i]]][1] = true;
    }
    if let Some(i) = s.pinned {
        frame.held[point_of[&block_nodes[i]]][0] = true;
    }
    // Ties in the patch's axes (x across, y along): the same motion along and neither
    // node turning, as in the rapier patch (`network::TieSpec`).
    for &(from, to) in &s.ties {
        let to = point_of[&block_nodes[to]];
        frame.ties.push(super::frame::Tie {
            from: point_of[&block_nodes[from]],
            to,
            dofs: [false, true, true],
        });
        frame.held[to][2] = true;
    }
    let fac = frame.factor(1e-9).ok()?;
    let mut load = vec![0.0; 3 * frame.points.len()];
    let per = 1.0 / s.top.len().max(1) as f64;
    for &i in &s.top {
        load[3 * point_of[&block_nodes[i]] + 1] = -per;
    }
    let u = fac.solve(&load);
    let disp = s
        .top
        .iter()
        .map(|&i| -u[3 * point_of[&block_nodes[i]] + 1])
        .sum::<f64>()
        / s.top.len().max(1) as f64;
    let stress = 1.0 / (block.height_mm * width_mm);
    let strain = disp / length_mm;
    let (interior, lateral) = s.strains(
        |i| frame.points[point_of[&block_nodes[i]]],
        |i| {
            let q = point_of[&block_nodes[i]];
            Vec2::new(u[3 * q], u[3 * q + 1])
        },
    )?;
    let ok = |e: f64| e > 0.0 && e.is_finite();
    (ok(strain) && ok(interior)).then(|| LinearModuli {
        interior_mpa: stress / interior,
        plate_mpa: stress / strain,
        poisson_ratio: lateral / interior,
    })
}
