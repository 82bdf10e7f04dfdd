//! Procedural honeycomb blocks, built the way HOBE core is made.
//!
//! Foil strips run along L (x here). Neighbouring strips are bonded on glue lines of one
//! cell edge `a`, staggered by half a period, then the stack is expanded: each bond line
//! `k` carries a row of double walls ("flats"), and the strip between lines `k` and `k+1`
//! zig-zags from the end of a flat on one line to the start of a flat on the other.
//!
//! The construction works in parametric coordinates `(φ, ψ)`: `φ` counts cell periods
//! along L, `ψ` counts bond lines. A smooth random field gives the local cell angle
//! `θ(p)`; the local period along L is `P(θ) = 2a(1 + cos θ)` and the spacing of bond
//! lines `h(θ) = a sin θ`, so the map `(φ, ψ) → (x, y)` is integrated from them:
//! `x = ∫ P dφ` along each line, `y = ∫ h dψ` across lines. Every cell then has the area
//! the expansion implies, `P·h = 2a²(1 + cos θ) sin θ`. On top come the block-scale
//! distortions (ribbon bow and waviness, shear, dents), the rigid scatter of each bonded
//! wall pair, the bowing of single walls, and the cut to the block's outline.

mod field;
pub mod params;

pub use params::{GeneratorParams, Preset, Side};

use crate::block::{Block, Wall, BLOCK_FORMAT, BLOCK_FORMAT_VERSION};
use crate::geom::{point_in_polygon, segment_intersection, SegmentHit, Vec2};
use field::{normal, SmoothField};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A locally crushed region.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dent {
    pub center: Vec2,
    pub radius_mm: f64,
    pub depth_mm: f64,
}

impl Dent {
    /// Radial contraction factor at distance `r` from the centre (1 outside).
    fn factor(&self, r: f64) -> f64 {
        if r >= self.radius_mm {
            return 1.0;
        }
        let s = r / self.radius_mm;
        let q = 1.0 - s * s;
        1.0 - self.depth_mm / self.radius_mm * q * q
    }

    fn apply(&self, p: Vec2) -> Vec2 {
        let d = p - self.center;
        self.center + d * self.factor(d.norm())
    }

    /// Area ratio of the map at `p` (tangential × radial stretch).
    fn area_ratio(&self, p: Vec2) -> f64 {
        let r = (p - self.center).norm();
        if r >= self.radius_mm {
            return 1.0;
        }
        let g = self.factor(r);
        let s = r / self.radius_mm;
        let k = self.depth_mm / self.radius_mm;
        // r·g'(r) = k · 4 s² (1 − s²)
        let rg = k * 4.0 * s * s * (1.0 - s * s);
        g * (g + rg)
    }
}

/// One complete cell as the generator built it, for checking the map against the truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthCell {
    /// The six nodes, counter-clockwise from the bottom-left.
    pub nodes: [usize; 6],
    /// The area the expansion (and any dent) implies at the cell's centre, mm².
    pub expected_area_mm2: f64,
    /// The local cell angle from the expansion field, degrees.
    pub expected_angle_deg: f64,
    /// Inside a dent.
    pub dented: bool,
}

/// A generated block with the generator's ground truth.
#[derive(Clone, Debug)]
pub struct Generated {
    pub block: Block,
    pub cells: Vec<TruthCell>,
    pub dents: Vec<Dent>,
    /// For each wall of the block: the bond line it lies on (double walls only).
    pub bond_line: Vec<Option<i64>>,
}

/// Generates a `width_mm × height_mm` block; fully determined by `params` and `seed`.
pub fn generate(
    params: &GeneratorParams,
    width_mm: f64,
    height_mm: f64,
    seed: u64,
) -> Result<Generated, GenerateError> {
    params.check()?;
    if !(width_mm.is_finite() && height_mm.is_finite())
        || width_mm < 2.0 * params.cell_mm
        || height_mm < 2.0 * params.cell_mm
    {
        return Err(GenerateError::TooSmall {
            width_mm,
            height_mm,
            min_mm: 2.0 * params.cell_mm,
        });
    }
    if width_mm * height_mm > 25.0e6 {
        return Err(GenerateError::TooLarge {
            width_mm,
            height_mm,
        });
    }
    Ok(Builder::new(params, width_mm, height_mm, seed).build())
}

/// Why a block could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    /// A generator parameter is out of its range (the message names it).
    #[error("{0}")]
    Parameter(String),
    /// A side of the block is shorter than two cells.
    #[error("block size {width_mm} × {height_mm} mm: each side must be at least two cells ({min_mm} mm)")]
    TooSmall {
        width_mm: f64,
        height_mm: f64,
        min_mm: f64,
    },
    /// The block is over 25 m²: one map that size would not fit in memory well.
    #[error("block size {width_mm} × {height_mm} mm is over 25 m²; split it into smaller maps")]
    TooLarge { width_mm: f64, height_mm: f64 },
}

/// The random draws that shape a whole block.
struct Draws {
    expansion: SmoothField,
    bow_sign: f64,
    wave_phase: f64,
    dents: Vec<Dent>,
}

/// The parametric extent of the lattice: bond lines `k_lo..=k_hi`, flats `n_lo..=n_hi`
/// on each, φ from `phi_lo` to `phi_hi`.
struct Extent {
    phi_lo: f64,
    phi_hi: f64,
    k_lo: i64,
    k_hi: i64,
    n_lo: i64,
    n_hi: i64,
}

impl Extent {
    fn lines(&self) -> usize {
        (self.k_hi - self.k_lo + 1) as usize
    }
    fn per_line(&self) -> usize {
        (self.n_hi - self.n_lo + 1) as usize
    }
    /// The flat of line `li` at `phi`, if the extent holds it.
    fn flat_index(&self, li: usize, phi: f64) -> Option<usize> {
        let k = self.k_lo + li as i64;
        let shift = if k.rem_euclid(2) == 1 { 0.5 } else { 0.0 };
        let n = (phi - shift).round() as i64;
        (self.n_lo..=self.n_hi)
            .contains(&n)
            .then(|| li * self.per_line() + (n - self.n_lo) as usize)
    }
}

/// The map (φ, ψ) → reference plane: the cell angle θ sampled on a grid, and every bond
/// line's points `gx[line][i]`, `gy[line][i]` at φ = `phi_lo + i·dphi`.
struct ReferenceMap {
    cell_mm: f64,
    phi_lo: f64,
    dphi: f64,
    steps: usize,
    lines: usize,
    k_lo: i64,
    theta0: f64,
    theta_grid: Vec<Vec<f64>>,
    gx: Vec<Vec<f64>>,
    gy: Vec<Vec<f64>>,
}

impl ReferenceMap {
    /// θ at a grid point (φ a multiple of dφ, ψ a multiple of ½: every caller asks there).
    fn theta_at(&self, phi: f64, psi: f64) -> f64 {
        let i = (((phi - self.phi_lo) / self.dphi).round().max(0.0) as usize).min(self.steps);
        let j = (((psi - self.k_lo as f64) * 2.0).round().max(0.0) as usize).min(2 * self.lines);
        self.theta0 + self.theta_grid[j][i]
    }
    /// The period along a bond line of cells at angle `t`.
    fn period(&self, t: f64) -> f64 {
        2.0 * self.cell_mm * (1.0 + t.cos())
    }
    /// The spacing of bond lines for cells at angle `t`.
    fn spacing(&self, t: f64) -> f64 {
        self.cell_mm * t.sin()
    }
    /// The point of bond line `li` at `phi`.
    fn on_line(&self, li: usize, phi: f64) -> Vec2 {
        let f = ((phi - self.phi_lo) / self.dphi).clamp(0.0, self.steps as f64 - 1e-9);
        let i = f.floor() as usize;
        let t = f - i as f64;
        let j = (i + 1).min(self.steps);
        let (gx, gy) = (&self.gx[li], &self.gy[li]);
        Vec2::new(gx[i] + (gx[j] - gx[i]) * t, gy[i] + (gy[j] - gy[i]) * t)
    }
}

/// The block-scale distortions of the reference plane (bow, waviness, shear) and the
/// dents that crush it afterwards.
struct Distortion<'d> {
    w: f64,
    h: f64,
    /// Sagitta of the bow over one metre of ribbon, signed, mm.
    bow: f64,
    waviness: f64,
    wavelength: f64,
    wave_phase: f64,
    /// tan of the shear angle.
    shear: f64,
    dents: &'d [Dent],
}

impl Distortion<'_> {
    /// Bow (a parabola centred on the block), waviness, then shear.
    fn distort(&self, q: Vec2) -> Vec2 {
        let u = 2.0 * (q.x - 0.5 * self.w) / 1000.0;
        let mut y = q.y + self.bow * (1.0 - u * u);
        y += self.waviness
            * (std::f64::consts::TAU * q.x / self.wavelength
                + std::f64::consts::TAU * q.y / (4.0 * self.wavelength)
                + self.wave_phase)
                .sin();
        let x = q.x + (y - 0.5 * self.h) * self.shear;
        Vec2::new(x, y)
    }
    fn crush(&self, mut r: Vec2) -> Vec2 {
        for d in self.dents {
            r = d.apply(r);
        }
        r
    }
}

/// The truth cells, before clipping (node ids of the unclipped lattice), with the area
/// and angle each should have.
fn truth_cells(
    ext: &Extent,
    map: &ReferenceMap,
    shape: &Distortion,
    flats: &[Flat],
) -> Vec<TruthCell> {
    let (lines, per_line) = (ext.lines(), ext.per_line());
    let mut truth = Vec::new();
    for li in 1..lines.saturating_sub(1) {
        let k = ext.k_lo + li as i64;
        let odd = k.rem_euclid(2) == 1;
        for ni in 0..per_line {
            let bottom = (li - 1) * per_line + ni;
            let top = (li + 1) * per_line + ni;
            let m = ext.n_lo + ni as i64;
            let (left_n, right_n) = if odd { (m - 1, m) } else { (m, m + 1) };
            if left_n < ext.n_lo || right_n > ext.n_hi {
                continue;
            }
            let left = li * per_line + (left_n - ext.n_lo) as usize;
            let right = li * per_line + (right_n - ext.n_lo) as usize;
            let phi = flats[bottom].phi;
            let theta = map.theta_at(phi, k as f64);
            // Dents act after the other distortions, which preserve area to first order.
            let mut ratio = 1.0;
            let mut q = shape.distort(map.on_line(li, phi));
            let mut dented = false;
            for d in shape.dents {
                ratio *= d.area_ratio(q);
                dented |= (q - d.center).norm() < d.radius_mm;
                q = d.apply(q);
            }
            truth.push(TruthCell {
                nodes: [
                    2 * bottom,
                    2 * bottom + 1,
                    2 * right,
                    2 * top + 1,
                    2 * top,
                    2 * left + 1,
                ],
                expected_area_mm2: map.period(theta) * map.spacing(theta) * ratio,
                expected_angle_deg: theta.to_degrees(),
                dented,
            });
        }
    }
    truth
}

struct Builder<'a> {
    p: &'a GeneratorParams,
    w: f64,
    h: f64,
    seed: u64,
    rng: ChaCha8Rng,
    theta0: f64,
    period0: f64,
    spacing0: f64,
}

/// Flat (double wall) on bond line `k`, index `n`, before clipping.
struct Flat {
    points: Vec<Vec2>,
    /// Parametric centre.
    phi: f64,
}

const SAMPLES_PER_PERIOD: f64 = 8.0;

impl<'a> Builder<'a> {
    fn new(p: &'a GeneratorParams, w: f64, h: f64, seed: u64) -> Self {
        let theta0 = p.cell_angle_deg.to_radians();
        let a = p.cell_mm;
        Builder {
            p,
            w,
            h,
            seed,
            rng: ChaCha8Rng::seed_from_u64(seed),
            theta0,
            period0: 2.0 * a * (1.0 + theta0.cos()),
            spacing0: a * theta0.sin(),
        }
    }

    fn build(mut self) -> Generated {
        let draws = self.draw();
        let ext = self.extent();
        let map = self.reference_map(&ext, &draws.expansion);
        let shape = Distortion {
            w: self.w,
            h: self.h,
            bow: self.p.bow_mm * draws.bow_sign,
            waviness: self.p.waviness_mm,
            wavelength: self.p.waviness_wavelength_mm,
            wave_phase: draws.wave_phase,
            shear: self.p.shear_deg.to_radians().tan(),
            dents: &draws.dents,
        };
        let (flats, uncrushed) = self.flats(&ext, &map, &shape);
        let (nodes, walls, bond) = self.lattice_walls(&ext, &flats, &uncrushed);
        let truth = truth_cells(&ext, &map, &shape, &flats);
        let (block, truth, bond_line) = self.clipped(nodes, walls, bond, truth);
        // Truth cells must not include cells whose walls were clipped away.
        let truth = keep_complete_cells(&block, truth);
        Generated {
            block,
            cells: truth,
            dents: draws.dents,
            bond_line,
        }
    }

    /// The random draws that shape the whole block, in a fixed order.
    fn draw(&mut self) -> Draws {
        let p = self.p;
        // The expansion varies mostly across W (the pull): waves within 40° of the y axis.
        // A wave running along L would accumulate over the rows (each row's height adds
        // up) and bend the bond lines far more than real blocks show.
        let expansion = SmoothField::random(
            &mut self.rng,
            p.expansion_amplitude_deg.to_radians(),
            p.expansion_wavelength_mm,
            6,
            40f64.to_radians(),
        );
        let bow_sign = if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let wave_phase = self.rng.random_range(0.0..std::f64::consts::TAU);
        let dent_count = {
            let mean = p.dents_per_m2 * self.w * self.h * 1e-6;
            let base = mean.floor();
            base as usize + usize::from(self.rng.random_range(0.0..1.0) < mean - base)
        };
        let dents: Vec<Dent> = (0..dent_count)
            .map(|_| Dent {
                center: Vec2::new(
                    self.rng.random_range(0.0..self.w),
                    self.rng.random_range(0.0..self.h),
                ),
                radius_mm: p.dent_radius_mm,
                depth_mm: p.dent_depth_mm * self.rng.random_range(0.5..1.0),
            })
            .collect();
        Draws {
            expansion,
            bow_sign,
            wave_phase,
            dents,
        }
    }

    /// The parametric extent, with a margin for every distortion.
    fn extent(&self) -> Extent {
        let p = self.p;
        let shear = p.shear_deg.to_radians().tan();
        let margin = 3.0 * p.cell_mm
            + p.bow_mm * (1.0 + (self.w / 1000.0).powi(2))
            + p.waviness_mm
            + shear.abs() * self.h
            + p.ragged_mm;
        let stretch = 1.0 + 0.2 * p.expansion_amplitude_deg / 10.0;
        let phi_lo = ((-margin * stretch) / self.period0).floor() - 1.0;
        let phi_hi = ((self.w + margin) * stretch / self.period0).ceil() + 1.0;
        Extent {
            phi_lo,
            phi_hi,
            k_lo: ((-margin * stretch) / self.spacing0).floor() as i64 - 1,
            k_hi: ((self.h + margin) * stretch / self.spacing0).ceil() as i64 + 1,
            n_lo: phi_lo as i64,
            n_hi: phi_hi as i64,
        }
    }

    /// The map (φ, ψ) → reference plane, on a grid in φ for every bond line.
    fn reference_map(&self, ext: &Extent, expansion: &SmoothField) -> ReferenceMap {
        let steps = ((ext.phi_hi - ext.phi_lo) * SAMPLES_PER_PERIOD).ceil() as usize;
        let dphi = 1.0 / SAMPLES_PER_PERIOD;
        let lines = ext.lines();
        // θ on the grid: every φ sample, every half line ψ = k_lo + j/2.
        let xs: Vec<f64> = (0..=steps)
            .map(|i| (ext.phi_lo + i as f64 * dphi) * self.period0)
            .collect();
        let ys: Vec<f64> = (0..=2 * lines)
            .map(|j| (ext.k_lo as f64 + 0.5 * j as f64) * self.spacing0)
            .collect();
        let mut map = ReferenceMap {
            cell_mm: self.p.cell_mm,
            phi_lo: ext.phi_lo,
            dphi,
            steps,
            lines,
            k_lo: ext.k_lo,
            theta0: self.theta0,
            theta_grid: expansion.grid(&xs, &ys),
            gx: vec![vec![0.0; steps + 1]; lines],
            gy: vec![vec![0.0; steps + 1]; lines],
        };
        // x: integrate P along φ from φ = 0 on every line.
        let i0 = (-ext.phi_lo * SAMPLES_PER_PERIOD).round() as usize;
        for li in 0..lines {
            let psi = (ext.k_lo + li as i64) as f64;
            let pv: Vec<f64> = (0..=steps)
                .map(|i| map.period(map.theta_at(ext.phi_lo + i as f64 * dphi, psi)))
                .collect();
            let row = &mut map.gx[li];
            for i in i0 + 1..=steps {
                row[i] = row[i - 1] + 0.5 * (pv[i - 1] + pv[i]) * dphi;
            }
            for i in (0..i0).rev() {
                row[i] = row[i + 1] - 0.5 * (pv[i + 1] + pv[i]) * dphi;
            }
        }
        // y: integrate h across lines from ψ = 0 at every φ (midpoint rule).
        let l0 = (-ext.k_lo) as usize;
        for i in 0..=steps {
            let phi = ext.phi_lo + i as f64 * dphi;
            for li in l0 + 1..lines {
                let psi = (ext.k_lo + li as i64) as f64 - 0.5;
                map.gy[li][i] = map.gy[li - 1][i] + map.spacing(map.theta_at(phi, psi));
            }
            for li in (0..l0).rev() {
                let psi = (ext.k_lo + li as i64) as f64 + 0.5;
                map.gy[li][i] = map.gy[li + 1][i] - map.spacing(map.theta_at(phi, psi));
            }
        }
        map
    }

    /// The flats (the bonded pairs) on every bond line, scattered, then crushed by the
    /// dents; and each flat's end points before the crush.
    fn flats(
        &mut self,
        ext: &Extent,
        map: &ReferenceMap,
        shape: &Distortion,
    ) -> (Vec<Flat>, Vec<Vec2>) {
        let a = self.p.cell_mm;
        let per_line = ext.per_line();
        let mut flats: Vec<Flat> = Vec::with_capacity(ext.lines() * per_line);
        for li in 0..ext.lines() {
            let k = ext.k_lo + li as i64;
            let shift = if k.rem_euclid(2) == 1 { 0.5 } else { 0.0 };
            for ni in 0..per_line {
                let phi = (ext.n_lo + ni as i64) as f64 + shift;
                let half = a / (2.0 * map.period(map.theta_at(phi, k as f64)));
                let pts: Vec<Vec2> = (0..5)
                    .map(|s| shape.distort(map.on_line(li, phi - half + half * 0.5 * s as f64)))
                    .collect();
                flats.push(Flat { points: pts, phi });
            }
        }
        // Rigid scatter of each bonded pair along and across its line.
        let scatter = self.p.node_scatter_mm;
        if scatter > 0.0 {
            for f in &mut flats {
                let along = (f.points[4] - f.points[0]).normalized();
                let d = along * (normal(&mut self.rng) * scatter)
                    + along.perp() * (normal(&mut self.rng) * scatter);
                for q in &mut f.points {
                    *q = *q + d;
                }
            }
        }
        // Node positions before the dents crush them: a single wall whose chord the dent
        // shortens keeps its foil length and buckles.
        let mut uncrushed: Vec<Vec2> = Vec::with_capacity(flats.len() * 2);
        for f in &mut flats {
            uncrushed.push(f.points[0]);
            uncrushed.push(f.points[4]);
            for q in &mut f.points {
                *q = shape.crush(*q);
            }
        }
        (flats, uncrushed)
    }

    /// The walls of the unclipped lattice (node of flat f: start 2f, end 2f + 1), with
    /// the bond line of each double wall.
    fn lattice_walls(
        &mut self,
        ext: &Extent,
        flats: &[Flat],
        uncrushed: &[Vec2],
    ) -> (Vec<Vec2>, Vec<Wall>, Vec<Option<i64>>) {
        let (lines, per_line) = (ext.lines(), ext.per_line());
        let nodes: Vec<Vec2> = flats
            .iter()
            .flat_map(|f| [f.points[0], f.points[4]])
            .collect();
        let mut walls: Vec<Wall> = Vec::with_capacity(flats.len() * 3);
        let mut bond: Vec<Option<i64>> = Vec::with_capacity(flats.len() * 3);
        let t1 = self.p.foil_mm;
        for li in 0..lines {
            let k = ext.k_lo + li as i64;
            for ni in 0..per_line {
                let fi = li * per_line + ni;
                walls.push(Wall {
                    a: 2 * fi,
                    b: 2 * fi + 1,
                    double: true,
                    points: flats[fi].points.clone(),
                    thickness_mm: 2.0 * t1,
                });
                bond.push(Some(k));
                let phi = flats[fi].phi;
                for lj in [li.checked_sub(1), Some(li + 1).filter(|&x| x < lines)]
                    .into_iter()
                    .flatten()
                {
                    if let Some(fj) = ext.flat_index(lj, phi + 0.5) {
                        let (pa, pb) = (nodes[2 * fi + 1], nodes[2 * fj]);
                        let foil = uncrushed[2 * fi + 1].dist(uncrushed[2 * fj]);
                        let points = self.bowed(pa, pb, foil);
                        walls.push(Wall {
                            a: 2 * fi + 1,
                            b: 2 * fj,
                            double: false,
                            points,
                            thickness_mm: t1,
                        });
                        bond.push(None);
                    }
                }
            }
        }
        (nodes, walls, bond)
    }

    /// The block: the lattice clipped to the outline, unused nodes dropped and the rest
    /// numbered in order, coordinates rounded; the truth cells and bond lines renumbered.
    fn clipped(
        &mut self,
        mut nodes: Vec<Vec2>,
        walls: Vec<Wall>,
        bond: Vec<Option<i64>>,
        truth: Vec<TruthCell>,
    ) -> (Block, Vec<TruthCell>, Vec<Option<i64>>) {
        let p = self.p;
        let (w, h) = (self.w, self.h);
        let (outline, clean_edges) = self.outline();
        let clip = Clipper::new(&outline, p.ragged_mm, w, h);
        let mut kept_walls = Vec::with_capacity(walls.len());
        let mut kept_bond = Vec::with_capacity(walls.len());
        for (wall, b) in walls.into_iter().zip(bond) {
            if let Some(wall) = clip.clip(wall, &mut nodes) {
                kept_walls.push(wall);
                kept_bond.push(b);
            }
        }
        // Drop nodes no wall uses; renumber in order.
        let mut used = vec![false; nodes.len()];
        for wall in &kept_walls {
            used[wall.a] = true;
            used[wall.b] = true;
        }
        let mut new_id = vec![usize::MAX; nodes.len()];
        let mut final_nodes = Vec::new();
        for (i, q) in nodes.iter().enumerate() {
            if used[i] {
                new_id[i] = final_nodes.len();
                final_nodes.push(q.rounded(ROUND_MM));
            }
        }
        for wall in &mut kept_walls {
            wall.a = new_id[wall.a];
            wall.b = new_id[wall.b];
            for q in &mut wall.points {
                *q = q.rounded(ROUND_MM);
            }
            let last = wall.points.len() - 1;
            wall.points[0] = final_nodes[wall.a];
            wall.points[last] = final_nodes[wall.b];
        }
        let truth: Vec<TruthCell> = truth
            .into_iter()
            .filter_map(|c| {
                let mut ids = [0; 6];
                for (slot, &n) in ids.iter_mut().zip(&c.nodes) {
                    if new_id[n] == usize::MAX {
                        return None;
                    }
                    *slot = new_id[n];
                }
                Some(TruthCell { nodes: ids, ..c })
            })
            .collect();
        let block = Block {
            format: BLOCK_FORMAT.to_string(),
            version: BLOCK_FORMAT_VERSION,
            material: p.material,
            cell_mm: p.cell_mm,
            foil_mm: p.foil_mm,
            height_mm: p.height_mm,
            ribbon_deg: 0.0,
            nodes: final_nodes,
            walls: kept_walls,
            outline: outline.iter().map(|q| q.rounded(ROUND_MM)).collect(),
            clean_edges,
            unknown: Vec::new(),
            source: Some(serde_json::json!({
                "generator": "honeycut",
                "seed": self.seed,
                "size_mm": [w, h],
                "params": p,
            })),
        };
        (block, truth, kept_bond)
    }

    /// A single wall from `pa` to `pb` whose foil length is `foil_len`: straight, or bowed
    /// sideways when the chord is shorter than the foil (crushed) or by random bow.
    fn bowed(&mut self, pa: Vec2, pb: Vec2, foil_len: f64) -> Vec<Vec2> {
        let c = pa.dist(pb);
        let slack = (foil_len - c).max(0.0);
        let sign = if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let random = self.p.wall_bow_mm * self.rng.random_range(-1.0..1.0);
        // Parabolic arc of length L over chord c: L ≈ c + 8s²/(3c).
        let crush = if slack > 1e-3 * foil_len {
            (3.0 * c * slack / 8.0).sqrt()
        } else {
            0.0
        };
        let s = (sign * crush + random).clamp(-0.12 * c, 0.12 * c);
        if s.abs() < 1e-3 {
            return vec![pa, pb];
        }
        let n = (pb - pa).perp().normalized();
        (0..=6)
            .map(|i| {
                let t = i as f64 / 6.0;
                pa.lerp(pb, t) + n * (s * 4.0 * t * (1.0 - t))
            })
            .collect()
    }

    /// The block outline (counter-clockwise from the lower-left corner) and the indices of
    /// its clean edges.
    fn outline(&mut self) -> (Vec<Vec2>, Vec<usize>) {
        let corners = [
            Vec2::new(0.0, 0.0),
            Vec2::new(self.w, 0.0),
            Vec2::new(self.w, self.h),
            Vec2::new(0.0, self.h),
        ];
        let sides = [Side::Bottom, Side::Right, Side::Top, Side::Left];
        let mut pts = Vec::new();
        let mut clean = Vec::new();
        for (i, side) in sides.iter().enumerate() {
            let (p0, p1) = (corners[i], corners[(i + 1) % 4]);
            let len = p0.dist(p1);
            let inward = (p1 - p0).normalized().perp();
            if self.p.clean_edges.contains(side) || self.p.ragged_mm == 0.0 {
                clean.push(pts.len());
                pts.push(p0);
                continue;
            }
            let n = (len / 5.0).ceil().max(2.0) as usize;
            let ph1 = self.rng.random_range(0.0..std::f64::consts::TAU);
            let ph2 = self.rng.random_range(0.0..std::f64::consts::TAU);
            let l1 = self.rng.random_range(80.0..200.0);
            for j in 0..n {
                let t = j as f64 / n as f64;
                let s = t * len;
                let taper = (s / 20.0).min((len - s) / 20.0).clamp(0.0, 1.0);
                let noise = 0.5
                    + 0.25 * (std::f64::consts::TAU * s / l1 + ph1).sin()
                    + 0.1 * (std::f64::consts::TAU * s / 23.0 + ph2).sin()
                    + 0.15 * self.rng.random_range(-1.0..1.0);
                let depth = self.p.ragged_mm * noise.clamp(0.0, 1.0) * taper;
                pts.push(p0.lerp(p1, t) + inward * depth);
            }
        }
        (pts, clean)
    }
}

/// Output coordinates are rounded to this grid (0.1 µm) so files are canonical.
pub const ROUND_MM: f64 = 1e-4;

fn keep_complete_cells(block: &Block, cells: Vec<TruthCell>) -> Vec<TruthCell> {
    use std::collections::HashSet;
    let edges: HashSet<(usize, usize)> = block
        .walls
        .iter()
        .map(|w| (w.a.min(w.b), w.a.max(w.b)))
        .collect();
    cells
        .into_iter()
        .filter(|c| {
            (0..6).all(|i| {
                let (u, v) = (c.nodes[i], c.nodes[(i + 1) % 6]);
                edges.contains(&(u.min(v), u.max(v)))
            })
        })
        .collect()
}

/// Cuts walls to the outline: walls inside are kept, walls with one end outside become
/// stubs ending on the outline, walls with both ends outside (or that leave and re-enter)
/// are dropped.
struct Clipper<'o> {
    outline: &'o [Vec2],
    inner_lo: Vec2,
    inner_hi: Vec2,
    outer_lo: Vec2,
    outer_hi: Vec2,
}

/// Clipped wall ends are moved this far back inside the outline, mm.
const CLIP_INSET_MM: f64 = 1e-3;
/// Stubs shorter than this are dropped, mm.
const MIN_STUB_MM: f64 = 0.3;

impl<'o> Clipper<'o> {
    fn new(outline: &'o [Vec2], ragged: f64, w: f64, h: f64) -> Self {
        let e = 1e-6;
        Clipper {
            outline,
            inner_lo: Vec2::new(ragged + e, ragged + e),
            inner_hi: Vec2::new(w - ragged - e, h - ragged - e),
            outer_lo: Vec2::new(-e, -e),
            outer_hi: Vec2::new(w + e, h + e),
        }
    }

    fn inside(&self, q: Vec2) -> bool {
        if q.x > self.inner_lo.x
            && q.x < self.inner_hi.x
            && q.y > self.inner_lo.y
            && q.y < self.inner_hi.y
        {
            return true;
        }
        if q.x < self.outer_lo.x
            || q.x > self.outer_hi.x
            || q.y < self.outer_lo.y
            || q.y > self.outer_hi.y
        {
            return false;
        }
        point_in_polygon(q, self.outline)
    }

    /// First crossing of the segment `p→q` with the outline, as a parameter along it.
    fn crossing(&self, p: Vec2, q: Vec2) -> Option<f64> {
        let n = self.outline.len();
        let mut best: Option<f64> = None;
        for i in 0..n {
            let (a, b) = (self.outline[i], self.outline[(i + 1) % n]);
            if a.x.max(b.x) < p.x.min(q.x)
                || a.x.min(b.x) > p.x.max(q.x)
                || a.y.max(b.y) < p.y.min(q.y)
                || a.y.min(b.y) > p.y.max(q.y)
            {
                continue;
            }
            if let Some(SegmentHit::Point { t, .. }) = segment_intersection(p, q, a, b) {
                best = Some(best.map_or(t, |x: f64| x.min(t)));
            }
        }
        best
    }

    fn clip(&self, mut wall: Wall, nodes: &mut Vec<Vec2>) -> Option<Wall> {
        let inside: Vec<bool> = wall.points.iter().map(|q| self.inside(*q)).collect();
        if inside.iter().all(|&x| x) {
            return Some(wall);
        }
        let (ia, ib) = (inside[0], inside[inside.len() - 1]);
        if ia == ib {
            return None;
        }
        if !ia {
            wall.points.reverse();
            std::mem::swap(&mut wall.a, &mut wall.b);
        }
        // Walk from the inside end to the first crossing.
        let mut kept = vec![wall.points[0]];
        let mut cut = None;
        for s in wall.points.windows(2) {
            if let Some(t) = self.crossing(s[0], s[1]) {
                let len = s[0].dist(s[1]);
                let t_in = (t - CLIP_INSET_MM / len.max(1e-9)).max(0.0);
                cut = Some(s[0].lerp(s[1], t_in));
                break;
            }
            kept.push(s[1]);
        }
        let end = cut?;
        // The last kept point may coincide with the cut point.
        if kept.last().is_some_and(|l| l.dist(end) < 1e-6) {
            kept.pop();
        }
        kept.push(end);
        if crate::geom::polyline_length(&kept) < MIN_STUB_MM || kept.len() < 2 {
            return None;
        }
        let id = nodes.len();
        nodes.push(end);
        wall.points = kept;
        wall.b = id;
        Some(wall)
    }
}
