//! `compress`: the in-plane compression test of a patch of core (rapier), its curve and
//! modulus against Gibson and Ashby's closed form and the linear frame.

use crate::error::{load_block, refuse, write_file};
use crate::progress::{Progress, Step};
use crate::Result;
use physics::compress::{
    compress as run, compress_linear, Axis, CompressionModel, CompressionOptions,
    CompressionResult, Sides,
};
use scenes::generate::Preset;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::PathBuf;

/// The test to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CompressRequest {
    /// A block map; without one, a block generated from `preset` (regular: 10 mm cells of
    /// 0.1 mm aluminium), with the cell, foil and material below where given.
    pub block: Option<PathBuf>,
    pub preset: Preset,
    pub seed: u64,
    pub material: Option<scenes::block::Material>,
    pub cell_mm: Option<f64>,
    pub foil_mm: Option<f64>,
    pub axis: Axis,
    pub cells_across: usize,
    pub cells_along: usize,
    /// How the patch's sides are held: periodic where the block repeats (auto), or as
    /// asked.
    pub sides: Sides,
    /// Bending segments per wall.
    pub segments: usize,
    /// Where the hinges sit in them.
    pub hinges: physics::network::HingeRule,
    pub max_strain: f64,
    /// Solver iterations a step.
    pub solver_iterations: usize,
    /// Steps allowed per load increment, and the relative change of the displacement
    /// between steps that counts as settled.
    pub max_steps: usize,
    pub tolerance: f64,
    /// Rapier (the curve) or the linear frame alone (fast: large patches).
    pub model: CompressionModel,
    /// The curve as CSV, and as a plot (.svg or .png).
    pub csv: Option<PathBuf>,
    pub plot: Option<PathBuf>,
}

impl Default for CompressRequest {
    fn default() -> Self {
        let d = CompressionOptions::default();
        CompressRequest {
            block: None,
            preset: Preset::Regular,
            seed: 1,
            material: None,
            cell_mm: None,
            foil_mm: None,
            axis: d.axis,
            cells_across: d.cells_across,
            cells_along: d.cells_along,
            sides: d.sides,
            segments: d.wall_segments,
            hinges: d.hinges,
            max_strain: 0.004,
            solver_iterations: d.solver_iterations,
            max_steps: d.max_steps_per_increment,
            tolerance: d.tolerance,
            model: CompressionModel::Rapier,
            csv: None,
            plot: None,
        }
    }
}

/// The curve and the modulus.
#[derive(Clone, Debug, Serialize)]
pub struct CompressReport {
    #[serde(flatten)]
    pub result: CompressionResult,
    pub seconds: f64,
}

/// The block a request without a map generates: large enough for the patch with two
/// cells to spare on every side.
fn generated_block(r: &CompressRequest) -> Result<scenes::block::Block> {
    let mut params = r.preset.params();
    if let Some(m) = r.material {
        params.material = m;
    }
    if let Some(c) = r.cell_mm {
        params.cell_mm = c;
    }
    if let Some(t) = r.foil_mm {
        params.foil_mm = t;
    }
    let cells = r.cells_across.max(r.cells_along) as f64 + 4.0;
    let side_mm = (2.0 * params.cell_mm * cells).clamp(200.0, 5_000.0);
    Ok(scenes::generate::generate(&params, side_mm, side_mm, r.seed)?.block)
}

/// Runs the compression test.
pub fn compress(r: &CompressRequest, progress: &dyn Progress) -> Result<CompressReport> {
    let block = match &r.block {
        Some(p) => {
            if r.cell_mm.is_some() || r.foil_mm.is_some() || r.material.is_some() {
                refuse!("--cell-mm, --foil-mm and --material describe a generated block; a block map ({}) carries its own", p.display());
            }
            load_block(p)?
        }
        None => generated_block(r)?,
    };
    if !(r.max_strain.is_finite() && r.max_strain > 0.0 && r.max_strain <= 0.05) {
        refuse!(
            "--max-strain {}: must be above 0 and at most 0.05 (the model is for small strains)",
            r.max_strain
        );
    }
    if !(r.tolerance.is_finite() && r.tolerance > 0.0 && r.tolerance < 0.1) {
        refuse!(
            "--tolerance {}: give a relative change above 0 and below 0.1",
            r.tolerance
        );
    }
    let least = match r.hinges {
        physics::network::HingeRule::Midpoint => 2,
        physics::network::HingeRule::Gauss => 1,
    };
    if r.cells_across < 2 || r.cells_along < 2 || r.segments < least || r.segments > 40 {
        refuse!("--cells-across and --cells-along must be at least 2, --segments from {least} to 40 (from 1 with --hinges gauss)");
    }
    let opt = CompressionOptions {
        axis: r.axis,
        cells_across: r.cells_across,
        cells_along: r.cells_along,
        sides: r.sides,
        wall_segments: r.segments,
        hinges: r.hinges,
        max_strain: r.max_strain,
        solver_iterations: r.solver_iterations.clamp(1, 64),
        max_steps_per_increment: r.max_steps.max(2),
        tolerance: r.tolerance,
        ..Default::default()
    };
    let step = Step::new(
        progress,
        "compressing (load increments)",
        Some(opt.increments as u64),
    );
    let t = std::time::Instant::now();
    let result = match r.model {
        CompressionModel::Rapier => run(&block, &opt, |i, _| step.set(i as u64))?,
        CompressionModel::Linear => {
            if r.csv.is_some() || r.plot.is_some() {
                refuse!("--csv and --plot draw the rapier curve; the linear frame gives moduli only (leave out --model linear)");
            }
            compress_linear(&block, &opt)?
        }
    };
    drop(step);
    let seconds = t.elapsed().as_secs_f64();
    if let Some(p) = &r.csv {
        let header: Vec<&str> = "displacement_mm,force_n,strain,stress_mpa,interior_strain,interior_lateral_strain,steps,converged".split(',').collect();
        let csv = crate::table::csv_text(
            &header,
            result.curve.iter().map(|c| {
                vec![
                    format!("{:.6e}", c.displacement_mm),
                    format!("{:.6e}", c.force_n),
                    format!("{:.6e}", c.strain),
                    format!("{:.6e}", c.stress_mpa),
                    format!("{:.6e}", c.interior_strain),
                    format!("{:.6e}", c.interior_lateral_strain),
                    c.steps.to_string(),
                    c.converged.to_string(),
                ]
            }),
        )?;
        write_file(p, csv)?;
    }
    if let Some(p) = &r.plot {
        let mut sim_pts = vec![(0.0, 0.0)];
        sim_pts.extend(
            result
                .curve
                .iter()
                .map(|c| (c.interior_strain * 100.0, c.stress_mpa * 1000.0)),
        );
        let mut plate_pts = vec![(0.0, 0.0)];
        plate_pts.extend(
            result
                .curve
                .iter()
                .map(|c| (c.strain * 100.0, c.stress_mpa * 1000.0)),
        );
        let smax = result
            .curve
            .iter()
            .map(|c| c.strain.max(c.interior_strain))
            .fold(0.0, f64::max);
        let ga = vec![
            (0.0, 0.0),
            (smax * 100.0, result.gibson_ashby_mpa * smax * 1000.0),
        ];
        let svg = render::plot::line_plot_svg(
            &format!(
                "In-plane compression along {:?}: {} walls",
                result.axis, result.walls
            ),
            "strain, %",
            "stress, kPa",
            &[
                ("rapier2d patch, interior strain", "#d7191c", sim_pts),
                ("rapier2d patch, between the plates", "#fdae61", plate_pts),
                ("Gibson–Ashby", "#1f5fbf", ga),
            ],
        );
        if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
            write_file(p, render::svg_to_png(&svg)?)?;
        } else {
            write_file(p, svg)?;
        }
    }
    Ok(CompressReport { result, seconds })
}

impl std::fmt::Display for CompressReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.result;
        let sides = match r.sides {
            Sides::Periodic => format!("periodic sides, {} ties", r.ties),
            _ => "free sides".to_string(),
        };
        let mut t = format!(
            "compression along {:?} of a {:.0} × {:.0} mm patch ({} walls, {} nodes, {} degrees of freedom, {sides}) in {:.1} s\n",
            r.axis, r.patch_width_mm, r.patch_length_mm, r.walls, r.nodes, r.dofs, self.seconds
        );
        if let Some(why) = &r.free_because {
            let _ = writeln!(
                t,
                "  free sides: the block does not repeat across the patch ({why})"
            );
        }
        if r.sides == Sides::Free && r.patch_width_mm < 60.0 {
            let _ = writeln!(
                t,
                "  note: a patch this narrow with free sides is far softer than the core (take --cells-across 6 or more, or --model linear with 30 or more)"
            );
        }
        for c in &r.curve {
            let _ = writeln!(
                t,
                "  force {:.3} N → displacement {:.4} mm (strain {:.3} %){}",
                c.force_n,
                c.displacement_mm,
                c.strain * 100.0,
                if c.converged {
                    ""
                } else {
                    "  did not converge"
                }
            );
        }
        let pct = |e: f64, of: f64| (e / of - 1.0) * 100.0;
        let ga = r.gibson_ashby_mpa;
        if r.model == CompressionModel::Linear {
            if let (Some(i), Some(p)) = (r.linear_modulus_mpa, r.linear_plate_modulus_mpa) {
                let _ = writeln!(
                    t,
                    "  linear frame: {:.4} MPa in the interior ({} nodes, {:+.1} % from Gibson–Ashby's {:.4} MPa), {:.4} MPa between the plates ({:+.1} %)",
                    i,
                    r.interior_nodes,
                    pct(i, ga),
                    ga,
                    p,
                    pct(p, ga)
                );
            }
            if let Some(v) = r.poisson_ratio {
                let _ = writeln!(t, "  Poisson's ratio in the interior {v:.3} (Gibson–Ashby: 1 for regular hexagons)");
            }
            return f.write_str(&t);
        }
        match r.modulus_mpa {
            Some(e) => {
                let _ = writeln!(
                    t,
                    "  effective modulus in the interior ({} nodes) {:.4} MPa; Gibson–Ashby {:.4} MPa ({:+.1} %)",
                    r.interior_nodes,
                    e,
                    ga,
                    pct(e, ga)
                );
                if let Some(p) = r.plate_modulus_mpa {
                    let _ = writeln!(
                        t,
                        "  between the plates (the cells the plates cut included) {:.4} MPa ({:+.1} %)",
                        p,
                        pct(p, ga)
                    );
                }
                if let Some(v) = r.poisson_ratio {
                    let _ = writeln!(t, "  Poisson's ratio in the interior {v:.3} (Gibson–Ashby: 1 for regular hexagons)");
                }
                if let Some(l) = r.linear_modulus_mpa {
                    let _ = writeln!(
                        t,
                        "  the same patch on the linear frame: {:.4} MPa in the interior ({:+.1} % from Gibson–Ashby; the rapier solve {:+.1} % from it)",
                        l,
                        pct(l, ga),
                        pct(e, l)
                    );
                }
            }
            None => {
                let _ = writeln!(
                    t,
                    "  no modulus: a load increment did not reach equilibrium (Gibson–Ashby {ga:.4} MPa)"
                );
            }
        }
        f.write_str(&t)
    }
}
