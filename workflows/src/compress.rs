//! `compress`: the in-plane compression test of a patch of core (rapier), its curve and
//! modulus against Gibson and Ashby's closed form and the linear frame.

use crate::error::{load_block, refuse, write_file};
use crate::progress::{Progress, Step};
use crate::Result;
use scenes::generate::Preset;
use serde::{Deserialize, Serialize};
use sim::physics::compress::{compress as run, Axis, CompressionOptions, CompressionResult};
use std::fmt::Write as _;
use std::path::PathBuf;

/// The test to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CompressRequest {
    /// A block map; a regular aluminium block (10 mm cells, 0.1 mm foil) without one.
    pub block: Option<PathBuf>,
    pub axis: Axis,
    pub cells_across: usize,
    pub cells_along: usize,
    /// Bending segments per wall.
    pub segments: usize,
    pub max_strain: f64,
    /// Solver iterations a step.
    pub solver_iterations: usize,
    /// The curve as CSV, and as a plot (.svg or .png).
    pub csv: Option<PathBuf>,
    pub plot: Option<PathBuf>,
}

impl Default for CompressRequest {
    fn default() -> Self {
        let d = CompressionOptions::default();
        CompressRequest {
            block: None,
            axis: d.axis,
            cells_across: d.cells_across,
            cells_along: d.cells_along,
            segments: d.wall_segments,
            max_strain: 0.004,
            solver_iterations: d.solver_iterations,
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

/// Runs the compression test.
pub fn compress(r: &CompressRequest, progress: &dyn Progress) -> Result<CompressReport> {
    let block = match &r.block {
        Some(p) => load_block(p)?,
        None => scenes::generate::generate(&Preset::Regular.params(), 200.0, 200.0, 1)?.block,
    };
    if !(r.max_strain.is_finite() && r.max_strain > 0.0 && r.max_strain <= 0.05) {
        refuse!(
            "--max-strain {}: must be above 0 and at most 0.05 (the model is for small strains)",
            r.max_strain
        );
    }
    if r.cells_across < 2 || r.cells_along < 2 || r.segments < 2 || r.segments > 40 {
        refuse!("--cells-across and --cells-along must be at least 2, --segments from 2 to 40");
    }
    let opt = CompressionOptions {
        axis: r.axis,
        cells_across: r.cells_across,
        cells_along: r.cells_along,
        wall_segments: r.segments,
        max_strain: r.max_strain,
        solver_iterations: r.solver_iterations.clamp(1, 64),
        ..Default::default()
    };
    let step = Step::new(
        progress,
        "compressing (load increments)",
        Some(opt.increments as u64),
    );
    let t = std::time::Instant::now();
    let result = run(&block, &opt, |i, _| step.set(i as u64))?;
    drop(step);
    let seconds = t.elapsed().as_secs_f64();
    if let Some(p) = &r.csv {
        let mut csv = String::from("displacement_mm,force_n,strain,stress_mpa,steps,converged\n");
        for c in &result.curve {
            let _ = writeln!(
                csv,
                "{:.6e},{:.6e},{:.6e},{:.6e},{},{}",
                c.displacement_mm, c.force_n, c.strain, c.stress_mpa, c.steps, c.converged
            );
        }
        write_file(p, csv)?;
    }
    if let Some(p) = &r.plot {
        let mut sim_pts = vec![(0.0, 0.0)];
        sim_pts.extend(
            result
                .curve
                .iter()
                .map(|c| (c.strain * 100.0, c.stress_mpa * 1000.0)),
        );
        let smax = result.curve.last().map_or(0.0, |c| c.strain);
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
                ("rapier2d patch", "#d7191c", sim_pts),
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
        let mut t = format!(
            "compression along {:?} of a {:.0} × {:.0} mm patch ({} walls, {} nodes, {} degrees of freedom) in {:.1} s\n",
            r.axis, r.patch_width_mm, r.patch_length_mm, r.walls, r.nodes, r.dofs, self.seconds
        );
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
        match r.modulus_mpa {
            Some(e) => {
                let _ = writeln!(
                    t,
                    "  effective modulus {:.4} MPa; Gibson–Ashby {:.4} MPa ({:+.1} %)",
                    e,
                    r.gibson_ashby_mpa,
                    (e / r.gibson_ashby_mpa - 1.0) * 100.0
                );
                if let Some(l) = r.linear_modulus_mpa {
                    let _ = writeln!(t, "  the same patch on the linear frame: {:.4} MPa ({:+.1} % from Gibson–Ashby; the rapier solve {:+.1} % from it)", l, (l / r.gibson_ashby_mpa - 1.0) * 100.0, (e / l - 1.0) * 100.0);
                }
            }
            None => {
                let _ = writeln!(t, "  no modulus: a load increment did not reach equilibrium (Gibson–Ashby {:.4} MPa)", r.gibson_ashby_mpa);
            }
        }
        f.write_str(&t)
    }
}
