//! `render`: a block, a part placed on it, or a plan, drawn to SVG or PNG.

use crate::error::{load_block, refuse};
use crate::inspect::PatternOptions;
use crate::progress::{Progress, Step};
use crate::Result;
use scenes::geom::Vec2;
use scenes::pattern::Pattern;
use scenes::stats::BlockStats;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What to draw.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderRequest {
    pub block: Option<PathBuf>,
    /// A pattern to place on the block (a file or `builtin:NAME`).
    pub pattern: Option<String>,
    pub pattern_options: PatternOptions,
    /// A plan to draw over the block.
    pub plan: Option<PathBuf>,
    /// Where the pattern's lower-left bounding-box corner goes (block frame, mm); centred
    /// on the block when not given.
    pub at_mm: Option<[f64; 2]>,
    /// Turn the pattern by this angle (counter-clockwise) before placing it.
    pub rotate_deg: f64,
    pub px_per_mm: f64,
    /// Pictures to write (.svg or .png).
    pub outputs: Vec<PathBuf>,
}

impl Default for RenderRequest {
    fn default() -> Self {
        RenderRequest {
            block: None,
            pattern: None,
            pattern_options: PatternOptions::default(),
            plan: None,
            at_mm: None,
            rotate_deg: 0.0,
            px_per_mm: 2.0,
            outputs: Vec::new(),
        }
    }
}

/// The pictures written.
#[derive(Clone, Debug, Serialize)]
pub struct RenderReport {
    pub written: Vec<PathBuf>,
}

impl std::fmt::Display for RenderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for p in &self.written {
            writeln!(f, "wrote {}", p.display())?;
        }
        Ok(())
    }
}

/// Places a pattern on a block: rotated, then its bounding box's lower-left at `at` (or
/// centred on the block's outline).
pub fn place(
    p: &Pattern,
    block: Option<&Block>,
    at: Option<Vec2>,
    rotate_deg: f64,
) -> Result<Pattern> {
    let r = rotate_deg.to_radians();
    let turned = p.transformed(|q| q.rotated(r));
    let Some((lo, hi)) = turned.bbox() else {
        refuse!("the pattern has no contour to place")
    };
    let target = match (at, block) {
        (Some(at), _) => at,
        (None, Some(b)) => {
            let (blo, bhi) =
                scenes::geom::bounding_box(b.outline.iter().copied()).unwrap_or_default();
            (blo + bhi) * 0.5 - (hi - lo) * 0.5
        }
        (None, None) => lo,
    };
    Ok(turned.transformed(|q| q - lo + target))
}

/// Draws what the request names into each of its outputs.
pub fn render(r: &RenderRequest, progress: &dyn Progress) -> Result<RenderReport> {
    if r.block.is_none() && r.pattern.is_none() && r.plan.is_none() {
        refuse!("nothing to draw: give --block, --pattern, --plan or a combination");
    }
    if !(r.px_per_mm.is_finite() && r.px_per_mm > 0.0 && r.px_per_mm <= 50.0) {
        refuse!(
            "--px-per-mm {}: choose a value between 0 and 50",
            r.px_per_mm
        );
    }
    let block = r.block.as_deref().map(load_block).transpose()?;
    let pattern = match &r.pattern {
        Some(spec) => Some(r.pattern_options.load(spec)?),
        None => None,
    };
    let mut pic = render::Picture::new("honeycut");
    if let (Some(b), Some(path)) = (&block, &r.block) {
        let s = BlockStats::of(b);
        pic.note(format!(
            "block {}: {} cells, {} walls, {:.1} % double, cell angle {:.1}° ± {:.1}°",
            path.display(),
            s.cells,
            s.walls,
            100.0 * s.double_wall_fraction,
            s.cell_angle_deg.mean,
            s.cell_angle_deg.std
        ));
        pic.block(b);
    }
    if let Some(p) = &pattern {
        let at = r.at_mm.map(|a| Vec2::new(a[0], a[1]));
        let placed = place(p, block.as_ref(), at, r.rotate_deg)?;
        pic.note(format!(
            "part {}: {} outer, {} hole(s), {:.0} mm², turned {}°",
            p.source,
            p.outers().count(),
            p.holes().count(),
            p.net_area_mm2(),
            r.rotate_deg
        ));
        pic.pattern(&placed);
    }
    if let Some(p) = &r.plan {
        let plan = planner::plan::Plan::load(p)?;
        pic.note(format!(
            "plan {}: {} cuts, {} problem point(s)",
            p.display(),
            plan.cuts.len(),
            plan.problems.len()
        ));
        render::plan_layer(&mut pic, &plan);
    }
    let step = Step::new(progress, "drawing", Some(r.outputs.len() as u64));
    for (k, path) in r.outputs.iter().enumerate() {
        pic.save(path, r.px_per_mm)?;
        step.set(k as u64 + 1);
    }
    Ok(RenderReport {
        written: r.outputs.clone(),
    })
}
