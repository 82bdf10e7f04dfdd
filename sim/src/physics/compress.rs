//! In-plane uniaxial compression of a patch of core between two plates: the
//! force–displacement curve and the effective Young's modulus, in L or W.
//!
//! The patch is every wall wholly inside a window of `cells_across × cells_along` cells at
//! the block's centre (dangling walls pruned). The bottom plate holds the nodes nearest
//! it along the axis (free to slide along the plate; one is pinned so the patch cannot
//! drift); the top plate presses the nodes nearest it with equal forces (uniform pressure,
//! frictionless). Stress = force / (block height × patch width).
//!
//! Strain is measured twice. Between the plates (mean top-node displacement / patch
//! length) it includes the patch's free sides and the cells the plates cut, which make a
//! small patch softer than the core. In the interior — the nodes within the middle half
//! of the patch both along and across the axis, as a strain gauge on a test piece — it is
//! the least-squares slope of the nodes' displacement against their position, along the
//! axis (the strain) and across it (the lateral strain, for Poisson's ratio). The interior
//! figure is the modulus reported and checked against Gibson and Ashby; the plate figure
//! is reported beside it.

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
}

fn one() -> usize {
    1
}

impl Default for CompressionOptions {
    fn default() -> Self {
        CompressionOptions {
            axis: Axis::W,
            cells_across: 6,
            cells_along: 7,
            wall_segments: 1,
            hinges: HingeRule::Gauss,
            increments: 4,
            max_strain: 0.004,
            max_steps_per_increment: 80,
            tolerance: 2e-4,
            solver_iterations: 1,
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
    length_mm: f64,
    width_mm: f64,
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
    let centre = scenes::geom::centroid(&block.outline);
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
    // Prune dangling walls (a node of degree 1) until none is left.
    loop {
        let mut degree: BTreeMap<usize, usize> = BTreeMap::new();
        for &w in &walls {
            *degree.entry(block.walls[w].a).or_default() += 1;
            *degree.entry(block.walls[w].b).or_default() += 1;
        }
        let before = walls.len();
        walls.retain(|&w| degree[&block.walls[w].a] > 1 && degree[&block.walls[w].b] > 1);
        if walls.len() == before {
            break;
        }
    }
    if walls.is_empty() {
        return Err(CompressionError::Empty);
    }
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
    let min_c = block_nodes
        .iter()
        .map(|&n| coord(n))
        .fold(f64::INFINITY, f64::min);
    let max_c = block_nodes
        .iter()
        .map(|&n| coord(n))
        .fold(f64::NEG_INFINITY, f64::max);
    let tol = 0.25 * a;
    let bottom: Vec<usize> = (0..block_nodes.len())
        .filter(|&i| coord(block_nodes[i]) <= min_c + tol)
        .collect();
    let top: Vec<usize> = (0..block_nodes.len())
        .filter(|&i| coord(block_nodes[i]) >= max_c - tol)
        .collect();
    let mid_c = 0.5 * (min_c + max_c);
    let gauge: Vec<usize> = (0..block_nodes.len())
        .filter(|&i| {
            let n = block_nodes[i];
            (coord(n) - mid_c).abs() <= 0.25 * (max_c - min_c) && lat(n).abs() <= 0.25 * len_across
        })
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
        hinges: opt.hinges,
        nodes,
        walls: specs,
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
            if prev.is_finite() && (disp - prev).abs() <= opt.tolerance * disp.abs().max(1e-9) {
                converged = true;
                break;
            }
            prev = disp;
        }
        all_converged &= converged;
        let strain = disp / patch_length;
        let local = |p: Vec2| Vec2::new(p.dot(across_dir), p.dot(axis_dir));
        let (interior_strain, interior_lateral_strain) = interior_strains(gauge.iter().map(|&g| {
            (
                local(net.spec.nodes[g].position),
                local(net.node_displacement(g)),
            )
        }))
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
    let (interior, lateral) = interior_strains(s.gauge.iter().map(|&i| {
        let q = point_of[&block_nodes[i]];
        (frame.points[q], Vec2::new(u[3 * q], u[3 * q + 1]))
    }))?;
    let ok = |e: f64| e > 0.0 && e.is_finite();
    (ok(strain) && ok(interior)).then(|| LinearModuli {
        interior_mpa: stress / interior,
        plate_mpa: stress / strain,
        poisson_ratio: lateral / interior,
    })
}
