//! `inspect`: the figures of a block map, a plan or a pattern, whichever the file is.

use crate::text::stats_text;
use crate::Result;
use scenes::pattern::{LoadOptions, Pattern};
use scenes::stats::BlockStats;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// How a pattern file is read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PatternOptions {
    /// End points closer than this chain together, mm.
    pub chain_tolerance_mm: f64,
    /// Bridge gaps in contours up to this size, mm.
    pub close_gaps_mm: f64,
    /// SVG user units per inch (96 by the SVG rule).
    pub svg_dpi: f64,
    /// Read a DXF in these units whatever its header says (`mm`, `inch`, …).
    pub units: Option<String>,
}

impl Default for PatternOptions {
    fn default() -> Self {
        let d = LoadOptions::default();
        PatternOptions {
            chain_tolerance_mm: d.chain_tolerance_mm,
            close_gaps_mm: d.close_gaps_mm,
            svg_dpi: d.svg_dpi,
            units: None,
        }
    }
}

impl PatternOptions {
    /// The loader's options, checked.
    pub fn load_options(&self) -> Result<LoadOptions> {
        for (name, v) in [
            ("chain tolerance", self.chain_tolerance_mm),
            ("gap to close", self.close_gaps_mm),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                crate::error::refuse!("{name} {v}: must be zero or a positive number of mm");
            }
        }
        Ok(LoadOptions {
            chain_tolerance_mm: self.chain_tolerance_mm,
            close_gaps_mm: self.close_gaps_mm,
            svg_dpi: self.svg_dpi,
            units: self.units.clone(),
            ..LoadOptions::default()
        })
    }

    /// Loads `spec` (a file, or `builtin:NAME`).
    pub fn load(&self, spec: &str) -> Result<Pattern> {
        Ok(scenes::shapes::load_any(spec, &self.load_options()?)?)
    }
}

/// The `format` field of a `.json` file, if it has one.
pub fn json_format(path: &str) -> Option<String> {
    if !path.to_ascii_lowercase().ends_with(".json") {
        return None;
    }
    #[derive(serde::Deserialize)]
    struct Head {
        format: Option<String>,
    }
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<Head>(&t).ok())
        .and_then(|h| h.format)
}

/// One contour of a pattern.
#[derive(Clone, Debug, Serialize)]
pub struct ContourReport {
    pub hole: bool,
    pub depth: usize,
    pub area_mm2: f64,
    pub perimeter_mm: f64,
    pub points: usize,
    pub bbox_mm: [f64; 4],
    pub start_mm: [f64; 2],
    pub origin: String,
}

/// What a pattern holds.
#[derive(Clone, Debug, Serialize)]
pub struct PatternReport {
    pub source: String,
    pub units: String,
    pub outers: usize,
    pub holes: usize,
    pub net_area_mm2: f64,
    pub bbox_mm: Option<[f64; 4]>,
    pub contours: Vec<ContourReport>,
    pub issues: Vec<String>,
    pub ignored: BTreeMap<String, usize>,
    /// Exact duplicate pieces dropped before chaining (some exporters write every entity
    /// twice).
    pub duplicates_dropped: usize,
    /// Said when the drawing is larger than any machine's travel: its unit header is
    /// probably wrong.
    pub warnings: Vec<String>,
    #[serde(skip)]
    listing: Vec<String>,
}

impl PatternReport {
    pub fn of(p: &Pattern) -> Self {
        PatternReport {
            source: p.source.clone(),
            units: p.units.clone(),
            outers: p.outers().count(),
            holes: p.holes().count(),
            net_area_mm2: p.net_area_mm2(),
            bbox_mm: p.bbox().map(|(lo, hi)| [lo.x, lo.y, hi.x, hi.y]),
            contours: p
                .contours
                .iter()
                .map(|c| {
                    let (lo, hi) = c.bbox();
                    ContourReport {
                        hole: c.hole,
                        depth: c.depth,
                        area_mm2: c.area_mm2(),
                        perimeter_mm: c.perimeter_mm(),
                        points: c.points.len(),
                        bbox_mm: [lo.x, lo.y, hi.x, hi.y],
                        start_mm: [c.points[0].x, c.points[0].y],
                        origin: c.origin.clone(),
                    }
                })
                .collect(),
            issues: p.issues.iter().map(|i| i.to_string()).collect(),
            ignored: p.ignored.clone(),
            duplicates_dropped: p.duplicates_dropped,
            warnings: p.warnings.clone(),
            listing: p
                .contours
                .iter()
                .take(40)
                .map(|c| format!("  {c}  start ({:.3}, {:.3})", c.points[0].x, c.points[0].y))
                .collect(),
        }
    }
}

impl std::fmt::Display for PatternReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "pattern {} (units: {})", self.source, self.units)?;
        writeln!(
            f,
            "  {} outer contour(s), {} hole(s), net area {:.2} mm²",
            self.outers, self.holes, self.net_area_mm2
        )?;
        for l in &self.listing {
            writeln!(f, "{l}")?;
        }
        if self.contours.len() > 40 {
            writeln!(
                f,
                "  … and {} more contours (see --json)",
                self.contours.len() - 40
            )?;
        }
        if self.duplicates_dropped > 0 {
            writeln!(
                f,
                "  {} exact duplicate piece(s) dropped (the exporter wrote them twice)",
                self.duplicates_dropped
            )?;
        }
        for (k, n) in &self.ignored {
            writeln!(f, "  ignored: {n} × {k} (no geometry to cut)")?;
        }
        for w in &self.warnings {
            writeln!(f, "  warning: {w}")?;
        }
        for i in &self.issues {
            writeln!(f, "  problem: {i}")?;
        }
        Ok(())
    }
}

/// A plan's figures.
#[derive(Clone, Debug, Serialize)]
pub struct PlanSummary {
    pub cuts: usize,
    pub double_walls_cut: usize,
    pub problems: Vec<planner::plan::Problem>,
    pub placement: planner::plan::Placement,
    pub as_cut_max_deviation_mm: f64,
    pub order: planner::plan::OrderStats,
    pub objective: Option<planner::plan::ObjectiveRecord>,
    #[serde(skip)]
    file: String,
    #[serde(skip)]
    pattern_source: String,
}

impl std::fmt::Display for PlanSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "plan {} ({}): {} cuts ({} on double walls), {} problem point(s)",
            self.file,
            self.pattern_source,
            self.cuts,
            self.double_walls_cut,
            self.problems.len()
        )?;
        writeln!(
            f,
            "  placement x {:.2} mm, y {:.2} mm, angle {:.2}°; largest deviation {:.2} mm; travel {:.0} mm, rotation {:.0}°",
            self.placement.x_mm,
            self.placement.y_mm,
            self.placement.angle_deg,
            self.as_cut_max_deviation_mm,
            self.order.travel_mm,
            self.order.rotation_deg
        )
    }
}

/// A block map's figures.
#[derive(Clone, Debug, Serialize)]
#[serde(transparent)]
pub struct BlockReport {
    pub stats: BlockStats,
    #[serde(skip)]
    file: String,
}

impl std::fmt::Display for BlockReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "block map {}\n{}", self.file, stats_text(&self.stats))
    }
}

/// What `inspect` found: the file is a block map, a plan or a pattern.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum InspectReport {
    Block(Box<BlockReport>),
    Plan(Box<PlanSummary>),
    Pattern(Box<PatternReport>),
}

impl std::fmt::Display for InspectReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InspectReport::Block(b) => b.fmt(f),
            InspectReport::Plan(p) => p.fmt(f),
            InspectReport::Pattern(p) => p.fmt(f),
        }
    }
}

/// Inspects `file`: a block map or plan (`.json` with its `format`), or a pattern
/// (`.dxf`, `.svg`, `.json`, `builtin:NAME`).
pub fn inspect(file: &str, pattern: &PatternOptions) -> Result<InspectReport> {
    let format = json_format(file);
    if format.as_deref() == Some(planner::plan::PLAN_FORMAT) {
        let plan = planner::plan::Plan::load(Path::new(file))?;
        return Ok(InspectReport::Plan(Box::new(PlanSummary {
            cuts: plan.cuts.len(),
            double_walls_cut: plan.cuts.iter().filter(|c| c.double).count(),
            problems: plan.problems.clone(),
            placement: plan.placement.clone(),
            as_cut_max_deviation_mm: plan.as_cut.max_deviation_mm,
            order: plan.order.clone(),
            objective: plan.objective.clone(),
            file: file.to_string(),
            pattern_source: plan.pattern_source.clone(),
        })));
    }
    if format.as_deref() == Some(scenes::block::BLOCK_FORMAT) {
        let block = crate::error::load_block(Path::new(file))?;
        return Ok(InspectReport::Block(Box::new(BlockReport {
            stats: BlockStats::of(&block),
            file: file.to_string(),
        })));
    }
    let p = pattern.load(file)?;
    Ok(InspectReport::Pattern(Box::new(PatternReport::of(&p))))
}

/// One bundled test shape.
#[derive(Clone, Debug, Serialize)]
pub struct ShapeReport {
    pub name: &'static str,
    pub outers: usize,
    pub holes: usize,
    pub net_area_mm2: f64,
    pub size_mm: [f64; 2],
}

/// The bundled test shapes.
#[derive(Clone, Debug, Serialize)]
#[serde(transparent)]
pub struct ShapesReport(pub Vec<ShapeReport>);

/// The paper's test shapes bundled with honeycut (use them as `builtin:NAME`).
pub fn shapes() -> Result<ShapesReport> {
    let mut list = Vec::new();
    for name in scenes::shapes::names() {
        let p = scenes::shapes::builtin(name)?;
        let (lo, hi) = p.bbox().unwrap_or_default();
        list.push(ShapeReport {
            name,
            outers: p.outers().count(),
            holes: p.holes().count(),
            net_area_mm2: p.net_area_mm2(),
            size_mm: [hi.x - lo.x, hi.y - lo.y],
        });
    }
    Ok(ShapesReport(list))
}

impl std::fmt::Display for ShapesReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut t = String::new();
        for s in &self.0 {
            let _ = writeln!(
                t,
                "builtin:{:<14} {:>4.0} × {:<4.0} mm  {:.3} m²  {} hole(s)",
                s.name,
                s.size_mm[0],
                s.size_mm[1],
                s.net_area_mm2 * 1e-6,
                s.holes
            );
        }
        f.write_str(&t)
    }
}
