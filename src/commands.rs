//! One function per subcommand.

use crate::output::Output;
use anyhow::{bail, Context, Result};
use clap::Args;
use scenes::generate::{generate as gen_block, GeneratorParams, Preset};
use scenes::geom::Vec2;
use scenes::pattern::{LoadOptions, Pattern};
use scenes::stats::{BlockStats, Distribution};
use scenes::Block;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct GenerateArgs {
    /// Parameter preset: regular, typical or harsh.
    #[arg(long, default_value = "typical")]
    preset: Preset,
    /// Random seed: the same seed gives the same block, byte for byte.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Block size WIDTHxHEIGHT in mm.
    #[arg(long, default_value = "1000x800", value_parser = parse_size)]
    size: (f64, f64),
    /// JSON file of generator parameters that replace the preset's (every field; see
    /// `honeycut generate --print-params`).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Print the preset's parameters as JSON and exit.
    #[arg(long)]
    print_params: bool,
    /// Where to write the block map.
    #[arg(short, long, required_unless_present = "print_params")]
    output: Option<PathBuf>,
}

#[derive(Args)]
pub struct PatternArgs {
    /// End points closer than this chain together, mm.
    #[arg(long, default_value_t = 0.01)]
    chain_tol: f64,
    /// Bridge gaps in contours up to this size, mm.
    #[arg(long, default_value_t = 0.0)]
    close_gaps: f64,
    /// SVG user units per inch (96 by the SVG rule; 90 for old Inkscape files, 72 for
    /// Illustrator's points).
    #[arg(long, default_value_t = 96.0)]
    svg_dpi: f64,
}

impl PatternArgs {
    fn options(&self) -> Result<LoadOptions> {
        for (name, v) in [
            ("--chain-tol", self.chain_tol),
            ("--close-gaps", self.close_gaps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{name} {v}: must be zero or a positive number of mm");
            }
        }
        Ok(LoadOptions {
            chain_tolerance_mm: self.chain_tol,
            close_gaps_mm: self.close_gaps,
            svg_dpi: self.svg_dpi,
            ..LoadOptions::default()
        })
    }
}

#[derive(Args)]
pub struct InspectArgs {
    /// A block map or plan (.json), or a pattern (.dxf, .svg, .json, or builtin:NAME).
    file: String,
    #[command(flatten)]
    pattern: PatternArgs,
}

#[derive(Args)]
pub struct RenderArgs {
    /// Block map to draw.
    #[arg(long)]
    block: Option<PathBuf>,
    /// Pattern to draw over it (.dxf, .svg, .json or builtin:NAME).
    #[arg(long)]
    pattern: Option<String>,
    /// A plan to draw over the block (from `honeycut plan -o`).
    #[arg(long, conflicts_with = "pattern")]
    plan: Option<PathBuf>,
    /// Where the pattern's lower-left bounding-box corner goes in the block frame, X,Y
    /// in mm (default: centred on the block).
    #[arg(long, value_parser = parse_point)]
    at: Option<Vec2>,
    /// Turn the pattern by this angle (degrees, counter-clockwise) before placing it.
    #[arg(long, default_value_t = 0.0)]
    rotate: f64,
    #[command(flatten)]
    pattern_opts: PatternArgs,
    /// Picture resolution, pixels per mm.
    #[arg(long, default_value_t = 2.0)]
    px_per_mm: f64,
    /// Output file: .svg or .png (repeat for both).
    #[arg(short, long, required = true)]
    output: Vec<PathBuf>,
}

fn parse_size(s: &str) -> Result<(f64, f64), String> {
    let (w, h) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("{s:?}: give the size as WIDTHxHEIGHT in mm, e.g. 1000x800"))?;
    let w: f64 = w
        .trim()
        .parse()
        .map_err(|_| format!("{w:?} is not a number of mm"))?;
    let h: f64 = h
        .trim()
        .parse()
        .map_err(|_| format!("{h:?} is not a number of mm"))?;
    if !(w.is_finite() && h.is_finite() && w > 0.0 && h > 0.0) {
        return Err(format!("{s:?}: both sides must be positive"));
    }
    Ok((w, h))
}

fn parse_point(s: &str) -> Result<Vec2, String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("{s:?}: give a point as X,Y in mm, e.g. 20,30"))?;
    let x: f64 = x
        .trim()
        .parse()
        .map_err(|_| format!("{x:?} is not a number of mm"))?;
    let y: f64 = y
        .trim()
        .parse()
        .map_err(|_| format!("{y:?} is not a number of mm"))?;
    if !(x.is_finite() && y.is_finite()) {
        return Err(format!("{s:?} is not a finite point"));
    }
    Ok(Vec2::new(x, y))
}

#[derive(Serialize)]
struct GenerateReport<'a> {
    output: &'a Path,
    preset: String,
    seed: u64,
    size_mm: [f64; 2],
    dents: usize,
    stats: &'a BlockStats,
}

fn dist_line(name: &str, d: &Distribution, unit: &str) -> String {
    format!(
        "  {name:<12} mean {:>7.2} {unit}  sd {:>6.2}  min {:>7.2}  p5 {:>7.2}  median {:>7.2}  p95 {:>7.2}  max {:>7.2}\n",
        d.mean, d.std, d.min, d.p05, d.p50, d.p95, d.max
    )
}

fn stats_text(s: &BlockStats) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "  {} nodes, {} walls ({} double: {:.1} %), {} cells, {} crushed cells",
        s.nodes,
        s.walls,
        s.double_walls,
        100.0 * s.double_wall_fraction,
        s.cells,
        s.crushed_cells
    );
    let _ = writeln!(
        t,
        "  nodes joining 1/2/3 walls: {}/{}/{}; outline {:.0} × {:.0} mm, {:.3} m², {} clean edge(s)",
        s.node_degree_counts[1],
        s.node_degree_counts[2],
        s.node_degree_counts[3],
        s.bbox_mm[2] - s.bbox_mm[0],
        s.bbox_mm[3] - s.bbox_mm[1],
        s.outline_area_mm2 * 1e-6,
        s.clean_edges
    );
    t.push_str(&dist_line("cell area", &s.cell_area_mm2, "mm²"));
    t.push_str(&dist_line("cell angle", &s.cell_angle_deg, "°  "));
    t
}

pub fn generate(a: &GenerateArgs, out: &Output) -> Result<()> {
    let params: GeneratorParams = match &a.params {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?;
            serde_json::from_str(&text).map_err(|e| {
                anyhow::anyhow!(
                    "{}: line {}, column {}: not valid generator parameters: {e}",
                    p.display(),
                    e.line(),
                    e.column()
                )
            })?
        }
        None => a.preset.params(),
    };
    if a.print_params {
        println!("{}", serde_json::to_string_pretty(&params)?);
        return Ok(());
    }
    let Some(path) = &a.output else {
        bail!("give an output file with -o")
    };
    let pb = out.step("generating block");
    let g = gen_block(&params, a.size.0, a.size.1, a.seed)
        .map_err(|e| anyhow::anyhow!("cannot generate: {e}"))?;
    pb.set_message("checking block");
    let problems = g.block.problems();
    if !problems.is_empty() {
        bail!(
            "the generator made an invalid block (a bug; please report the preset, seed and size): {}",
            problems[0]
        );
    }
    pb.set_message("writing block");
    g.block.save(path)?;
    let stats = BlockStats::of(&g.block);
    pb.finish_and_clear();
    let preset = if a.params.is_some() {
        "custom".to_string()
    } else {
        a.preset.to_string()
    };
    out.report(
        &GenerateReport {
            output: path,
            preset: preset.clone(),
            seed: a.seed,
            size_mm: [a.size.0, a.size.1],
            dents: g.dents.len(),
            stats: &stats,
        },
        || {
            format!(
                "generated {preset} block {} × {} mm (seed {}) → {}\n  {} dent(s)\n{}",
                a.size.0,
                a.size.1,
                a.seed,
                path.display(),
                g.dents.len(),
                stats_text(&stats)
            )
        },
    )
}

/// The `format` field of a `.json` file, if it has one.
fn json_format(path: &str) -> Option<String> {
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

/// Is this a block map file? (A `.json` whose `format` says so.)
fn is_block_file(path: &str) -> bool {
    json_format(path).as_deref() == Some(scenes::block::BLOCK_FORMAT)
}

#[derive(Serialize)]
struct ContourReport {
    hole: bool,
    depth: usize,
    area_mm2: f64,
    perimeter_mm: f64,
    points: usize,
    bbox_mm: [f64; 4],
    start_mm: [f64; 2],
    origin: String,
}

#[derive(Serialize)]
struct PatternReport<'a> {
    source: &'a str,
    units: &'a str,
    outers: usize,
    holes: usize,
    net_area_mm2: f64,
    bbox_mm: Option<[f64; 4]>,
    contours: Vec<ContourReport>,
    issues: Vec<String>,
    ignored: &'a std::collections::BTreeMap<String, usize>,
}

fn pattern_report(p: &Pattern) -> PatternReport<'_> {
    PatternReport {
        source: &p.source,
        units: &p.units,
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
        ignored: &p.ignored,
    }
}

pub fn inspect(a: &InspectArgs, out: &Output) -> Result<()> {
    if json_format(&a.file).as_deref() == Some(planner::plan::PLAN_FORMAT) {
        let plan = planner::plan::Plan::load(Path::new(&a.file))?;
        #[derive(Serialize)]
        struct P<'a> {
            cuts: usize,
            double_walls_cut: usize,
            problems: &'a [planner::plan::Problem],
            placement: &'a planner::plan::Placement,
            as_cut_max_deviation_mm: f64,
            order: &'a planner::plan::OrderStats,
            objective: &'a Option<planner::plan::ObjectiveRecord>,
        }
        let r = P {
            cuts: plan.cuts.len(),
            double_walls_cut: plan.cuts.iter().filter(|c| c.double).count(),
            problems: &plan.problems,
            placement: &plan.placement,
            as_cut_max_deviation_mm: plan.as_cut.max_deviation_mm,
            order: &plan.order,
            objective: &plan.objective,
        };
        return out.report(&r, || {
            format!(
                "plan {} ({}): {} cuts ({} on double walls), {} problem point(s)\n  placement x {:.2} mm, y {:.2} mm, angle {:.2}°; largest deviation {:.2} mm; travel {:.0} mm, rotation {:.0}°\n",
                a.file,
                plan.pattern_source,
                r.cuts,
                r.double_walls_cut,
                plan.problems.len(),
                plan.placement.x_mm,
                plan.placement.y_mm,
                plan.placement.angle_deg,
                r.as_cut_max_deviation_mm,
                plan.order.travel_mm,
                plan.order.rotation_deg
            )
        });
    }
    if is_block_file(&a.file) {
        let block = Block::load(Path::new(&a.file))?;
        let stats = BlockStats::of(&block);
        return out.report(&stats, || {
            format!("block map {}\n{}", a.file, stats_text(&stats))
        });
    }
    let p = scenes::shapes::load_any(&a.file, &a.pattern.options()?)?;
    let report = pattern_report(&p);
    out.report(&report, || {
        let mut t = format!(
            "pattern {} (units: {})\n  {} outer contour(s), {} hole(s), net area {:.2} mm²\n",
            p.source, p.units, report.outers, report.holes, report.net_area_mm2
        );
        for c in p.contours.iter().take(40) {
            let _ = writeln!(
                t,
                "  {c}  start ({:.3}, {:.3})",
                c.points[0].x, c.points[0].y
            );
        }
        if p.contours.len() > 40 {
            let _ = writeln!(
                t,
                "  … and {} more contours (see --json)",
                p.contours.len() - 40
            );
        }
        for (k, n) in &p.ignored {
            let _ = writeln!(t, "  ignored: {n} × {k} (no geometry to cut)");
        }
        for i in &p.issues {
            let _ = writeln!(t, "  problem: {i}");
        }
        t
    })
}

/// Places a pattern on a block: rotated, then its bounding box's lower-left at `at` (or
/// centred on the block's outline).
fn place(p: &Pattern, block: Option<&Block>, at: Option<Vec2>, rotate_deg: f64) -> Result<Pattern> {
    let r = rotate_deg.to_radians();
    let turned = p.transformed(|q| q.rotated(r));
    let (lo, hi) = turned
        .bbox()
        .context("the pattern has no contour to place")?;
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

pub fn render(a: &RenderArgs, out: &Output) -> Result<()> {
    if a.block.is_none() && a.pattern.is_none() && a.plan.is_none() {
        bail!("nothing to draw: give --block, --pattern, --plan or a combination");
    }
    if !(a.px_per_mm.is_finite() && a.px_per_mm > 0.0 && a.px_per_mm <= 50.0) {
        bail!(
            "--px-per-mm {}: choose a value between 0 and 50",
            a.px_per_mm
        );
    }
    let block = a.block.as_deref().map(Block::load).transpose()?;
    let pattern = match &a.pattern {
        Some(spec) => Some(scenes::shapes::load_any(spec, &a.pattern_opts.options()?)?),
        None => None,
    };
    let mut pic = render::Picture::new("honeycut");
    if let Some(b) = &block {
        let s = BlockStats::of(b);
        pic.note(format!(
            "block {}: {} cells, {} walls, {:.1} % double, cell angle {:.1}° ± {:.1}°",
            a.block
                .as_deref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            s.cells,
            s.walls,
            100.0 * s.double_wall_fraction,
            s.cell_angle_deg.mean,
            s.cell_angle_deg.std
        ));
        pic.block(b);
    }
    if let Some(p) = &pattern {
        let placed = place(p, block.as_ref(), a.at, a.rotate)?;
        pic.note(format!(
            "part {}: {} outer, {} hole(s), {:.0} mm², turned {}°",
            p.source,
            p.outers().count(),
            p.holes().count(),
            p.net_area_mm2(),
            a.rotate
        ));
        pic.pattern(&placed);
    }
    if let Some(p) = &a.plan {
        let plan = planner::plan::Plan::load(p)?;
        pic.note(format!(
            "plan {}: {} cuts, {} problem point(s)",
            p.display(),
            plan.cuts.len(),
            plan.problems.len()
        ));
        render::plan_layer(&mut pic, &plan);
    }
    let pb = out.step("drawing");
    for path in &a.output {
        pb.set_message(format!("drawing {}", path.display()));
        pic.save(path, a.px_per_mm)?;
    }
    pb.finish_and_clear();
    #[derive(Serialize)]
    struct R<'a> {
        written: &'a [PathBuf],
    }
    out.report(&R { written: &a.output }, || {
        a.output
            .iter()
            .map(|p| format!("wrote {}\n", p.display()))
            .collect()
    })
}

pub fn shapes(out: &Output) -> Result<()> {
    #[derive(Serialize)]
    struct S {
        name: &'static str,
        outers: usize,
        holes: usize,
        net_area_mm2: f64,
        size_mm: [f64; 2],
    }
    let mut list = Vec::new();
    for name in scenes::shapes::names() {
        let p = scenes::shapes::builtin(name)?;
        let (lo, hi) = p.bbox().unwrap_or_default();
        list.push(S {
            name,
            outers: p.outers().count(),
            holes: p.holes().count(),
            net_area_mm2: p.net_area_mm2(),
            size_mm: [hi.x - lo.x, hi.y - lo.y],
        });
    }
    out.report(&list, || {
        list.iter()
            .map(|s| {
                format!(
                    "builtin:{:<14} {:>4.0} × {:<4.0} mm  {:.3} m²  {} hole(s)\n",
                    s.name,
                    s.size_mm[0],
                    s.size_mm[1],
                    s.net_area_mm2 * 1e-6,
                    s.holes
                )
            })
            .collect()
    })
}

pub fn demo(dir: &Path, seed: u64, out: &Output) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create the demo folder", dir.display()))?;
    let block_path = dir.join("block.json");
    generate(
        &GenerateArgs {
            preset: Preset::Typical,
            seed,
            size: (1000.0, 800.0),
            params: None,
            print_params: false,
            output: Some(block_path.clone()),
        },
        out,
    )?;
    // The paper's Scan step on the twin: the camera over the part of the block the part
    // needs (turned either way), recognised into a map in the block frame. The plan is
    // made on that map, not on the truth; the twin's knife then cuts the true block.
    let scanned_path = dir.join("scanned.json");
    crate::machine_commands::scan(
        &crate::machine_commands::ScanArgs {
            twin: true,
            device: None,
            port: None,
            baud: 115_200,
            block: Some(block_path.clone()),
            region: Some("0,0,640,520".into()),
            output: Some(scanned_path.clone()),
            block_frame: true,
            report: true,
            picture: Some(dir.join("scan.png")),
            noise: 4.0,
            seed,
            position_error: 0.05,
            no_registration: false,
            camera: None,
            settings: None,
            record: Default::default(),
        },
        out,
    )?;
    let shape = format!("builtin:{}", scenes::shapes::DEFAULT_SHAPE);
    let plan_path = dir.join("plan.json");
    plan(
        &PlanArgs {
            block: scanned_path.clone(),
            pattern: shape.clone(),
            pattern_opts: PatternArgs {
                chain_tol: 0.01,
                close_gaps: 0.0,
                svg_dpi: 96.0,
            },
            settings: None,
            print_settings: false,
            set: Vec::new(),
            knife_angle_limit: None,
            node_clearance: None,
            max_deviation: None,
            no_rotate: false,
            dialect: None,
            output: Some(plan_path),
            gcode: Some(dir.join("part.nc")),
            picture: vec![dir.join("plan.svg"), dir.join("plan.png")],
            // Double walls that no placement avoids are reported problem points; the demo
            // shows them rather than stopping.
            allow_problems: true,
            scorer: "geometric".into(),
            hold_down: HoldDownArgs::default(),
        },
        out,
    )?;
    score(
        &ScoreArgs {
            block: scanned_path.clone(),
            plan: dir.join("plan.json"),
            worst: 3,
            model: "fast".into(),
            compare: 0,
            hold_down: HoldDownArgs::default(),
            csv: Some(dir.join("scores.csv")),
            independent: false,
            picture: Some(dir.join("plunge.svg")),
            picture_cut: None,
        },
        out,
    )?;
    // The part on the twin, through the same job runner as a real machine, recorded.
    simulate(
        &SimulateArgs {
            gcode: dir.join("part.nc"),
            plan: Some(dir.join("plan.json")),
            settings: None,
            block: Some(block_path.clone()),
            scores: Some(dir.join("scores.csv")),
            record: crate::machine_commands::RecordArgs {
                save: Some(dir.join("run.rrd")),
                ..Default::default()
            },
            hold_down: HoldDownArgs::default(),
        },
        out,
    )?;
    render(
        &RenderArgs {
            block: Some(block_path),
            plan: None,
            pattern: Some(shape),
            at: Some(Vec2::new(40.0, 40.0)),
            rotate: 0.0,
            pattern_opts: PatternArgs {
                chain_tol: 0.01,
                close_gaps: 0.0,
                svg_dpi: 96.0,
            },
            px_per_mm: 2.0,
            output: vec![dir.join("block.svg"), dir.join("block.png")],
        },
        out,
    )
}

#[derive(Args)]
pub struct PlanArgs {
    /// Block map (.json).
    #[arg(long)]
    block: PathBuf,
    /// Part pattern (.dxf, .svg, .json or builtin:NAME).
    #[arg(long)]
    pattern: String,
    #[command(flatten)]
    pattern_opts: PatternArgs,
    /// Planner settings (TOML); see `honeycut plan --print-settings`.
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Print the settings in force as TOML and exit.
    #[arg(long)]
    print_settings: bool,
    /// Override any setting: `--set cut.knife_width_mm=4 --set machine.dialect=linuxcnc`.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// Override the knife angle limit, degrees.
    #[arg(long)]
    knife_angle_limit: Option<f64>,
    /// Override the node clearance, mm.
    #[arg(long)]
    node_clearance: Option<f64>,
    /// Override the maximum deviation, mm.
    #[arg(long)]
    max_deviation: Option<f64>,
    /// Keep the drawing's orientation (no rotation search).
    #[arg(long)]
    no_rotate: bool,
    /// G-code dialect: grblhal or linuxcnc.
    #[arg(long)]
    dialect: Option<String>,
    /// Where to write the plan (JSON).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Where to write the G-code.
    #[arg(long)]
    gcode: Option<PathBuf>,
    /// Pictures of the plan (.svg or .png, repeatable).
    #[arg(long)]
    picture: Vec<PathBuf>,
    /// Write the plan and exit 0 even when problem points remain.
    #[arg(long)]
    allow_problems: bool,
    /// How candidate cut places are ranked: geometric (fast), or physics (each place's
    /// plunge simulated on the final placement; slower).
    #[arg(long, default_value = "geometric", value_parser = ["geometric", "physics"])]
    scorer: String,
    /// The hold-down the physics scorer simulates.
    #[command(flatten)]
    hold_down: HoldDownArgs,
}

fn plan_settings(a: &PlanArgs) -> Result<planner::Settings> {
    let mut s = match &a.settings {
        Some(p) => planner::Settings::load(p)?,
        None => planner::Settings::default(),
    };
    s = s.with_overrides(&a.set)?;
    if let Some(v) = a.knife_angle_limit {
        s.cut.knife_angle_limit_deg = v;
    }
    if let Some(v) = a.node_clearance {
        s.cut.node_clearance_mm = v;
    }
    if let Some(v) = a.max_deviation {
        s.cut.max_deviation_mm = v;
    }
    if a.no_rotate {
        s.search.rotate = false;
    }
    if let Some(d) = &a.dialect {
        s.machine.dialect = match d.as_str() {
            "grblhal" => planner::settings::Dialect::Grblhal,
            "linuxcnc" => planner::settings::Dialect::Linuxcnc,
            other => bail!("--dialect {other:?}: choose grblhal or linuxcnc"),
        };
    }
    s.check()?;
    Ok(s)
}

#[derive(Serialize)]
struct PlanReport<'a> {
    cuts: usize,
    problems: &'a [planner::plan::Problem],
    placement: &'a planner::plan::Placement,
    objective: &'a Option<planner::plan::ObjectiveRecord>,
    order: &'a planner::plan::OrderStats,
    double_walls_cut: usize,
    max_deviation_mm: f64,
    evaluations: usize,
    seconds: f64,
    /// The machine twin's estimate for the written program, s.
    cycle_time_s: Option<f64>,
    written: Vec<PathBuf>,
}

pub fn plan(a: &PlanArgs, out: &Output) -> Result<()> {
    let settings = plan_settings(a)?;
    if a.print_settings {
        print!("{}", settings.to_toml());
        return Ok(());
    }
    let block = Block::load(&a.block)?;
    let pattern = scenes::shapes::load_any(&a.pattern, &a.pattern_opts.options()?)?;
    let pb = out.step("planning (placement search)");
    let t = std::time::Instant::now();
    let geometric = planner::scorer::GeometricScorer {
        optimal_node_distance_mm: settings.cut.optimal_node_distance_mm(),
    };
    let physics;
    let scorer: &dyn planner::scorer::CutScorer = if a.scorer == "physics" {
        physics = sim::physics::scorer::PhysicsScorer::with_fast(
            &block,
            knife_spec(&settings),
            a.hold_down.fast_options()?,
        );
        &physics
    } else {
        &geometric
    };
    let plan = planner::plan(&block, &pattern, &settings, scorer)?;
    let seconds = t.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let mut written = Vec::new();
    if let Some(p) = &a.output {
        std::fs::write(p, plan.to_json_string() + "\n")
            .with_context(|| format!("{}: cannot write", p.display()))?;
        written.push(p.clone());
    }
    let mut cycle_time_s = None;
    if let Some(p) = &a.gcode {
        let (text, _) = planner::gcode::write(&plan, &settings.machine)?;
        let motion = sim::machine::MotionSettings::for_machine(&settings.machine);
        cycle_time_s = Some(sim::machine::run(&text, &motion, &settings.machine)?.cycle_time_s);
        std::fs::write(p, text).with_context(|| format!("{}: cannot write", p.display()))?;
        written.push(p.clone());
    }
    if !a.picture.is_empty() {
        let mut pic = render::Picture::new("honeycut plan");
        pic.note(format!(
            "{} on {}: {} cuts, {} problem point(s)",
            pattern.source,
            a.block.display(),
            plan.cuts.len(),
            plan.problems.len()
        ));
        pic.block(&block);
        render::plan_layer(&mut pic, &plan);
        for p in &a.picture {
            pic.save(p, 2.0)?;
            written.push(p.clone());
        }
    }
    let report = PlanReport {
        cuts: plan.cuts.len(),
        problems: &plan.problems,
        placement: &plan.placement,
        objective: &plan.objective,
        order: &plan.order,
        double_walls_cut: plan.cuts.iter().filter(|c| c.double).count(),
        max_deviation_mm: plan.as_cut.max_deviation_mm,
        evaluations: plan.evaluations,
        seconds,
        cycle_time_s,
        written: written.clone(),
    };
    out.report(&report, || {
        let mut t = format!(
            "planned {} on {}: {} cuts ({} on double walls), {} problem point(s)\n  placement x {:.2} mm, y {:.2} mm, angle {:.2}°  ({} placements evaluated, {:.2} s)\n  largest deviation {:.2} mm; travel {:.0} mm, rotation {:.0}°\n",
            pattern.source,
            a.block.display(),
            report.cuts,
            report.double_walls_cut,
            plan.problems.len(),
            plan.placement.x_mm,
            plan.placement.y_mm,
            plan.placement.angle_deg,
            plan.evaluations,
            seconds,
            plan.as_cut.max_deviation_mm,
            plan.order.travel_mm,
            plan.order.rotation_deg
        );
        if let Some(o) = &plan.objective {
            let _ = writeln!(t, "  objective: {} problems, {} double walls, max deviation {:.2} mm, mean node error {:.3} mm, material {:.3} m²", o.problem_points, o.double_walls_cut, o.max_deviation_mm, o.mean_node_error_mm, o.material_mm2 * 1e-6);
        }
        // Double walls no placement avoids are listed briefly; every other problem in full.
        let doubles: Vec<_> = plan.problems.iter().filter(|p| p.reason == "double_wall").collect();
        if !doubles.is_empty() {
            let walls: Vec<String> = doubles.iter().take(12).map(|p| p.wall.map_or("?".into(), |w| w.to_string())).collect();
            let more = if doubles.len() > 12 { format!(" and {} more", doubles.len() - 12) } else { String::new() };
            let _ = writeln!(t, "  problem: {} cut(s) on double walls no placement avoids (walls {}{more}; see the plan's \"problems\")", doubles.len(), walls.join(", "));
        }
        for p in plan.problems.iter().filter(|p| p.reason != "double_wall") {
            let _ = writeln!(t, "  problem at ({:.2}, {:.2}): {}", p.x_mm, p.y_mm, p.message);
        }
        if let Some(c) = cycle_time_s {
            let _ = writeln!(t, "  estimated cycle time {:.1} s (machine twin, with acceleration)", c);
        }
        for w in &written {
            let _ = writeln!(t, "wrote {}", w.display());
        }
        t
    })?;
    if !plan.problems.is_empty() && !a.allow_problems {
        bail!(
            "{} problem point(s) remain (listed above); the plan was still written — check them, then pass --allow-problems to accept them",
            plan.problems.len()
        );
    }
    Ok(())
}

#[derive(Args)]
pub struct SimulateArgs {
    /// The program to run.
    #[arg(long)]
    gcode: PathBuf,
    /// A plan to compare the plunges with (from `honeycut plan -o`).
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Machine settings (the `[machine]` part of a planner settings file).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// The block being cut (its walls severed by the plunges; drawn in the recording).
    #[arg(long)]
    block: Option<PathBuf>,
    /// Damage scores to add to the recording (the CSV of `honeycut score --csv`).
    #[arg(long, value_name = "CSV")]
    scores: Option<PathBuf>,
    #[command(flatten)]
    record: crate::machine_commands::RecordArgs,
    /// The hold-down the physics simulates each executed plunge on (with --block).
    #[command(flatten)]
    hold_down: HoldDownArgs,
}

/// The physics of a run's plunges, as executed, in order (with --block).
#[derive(Serialize)]
struct PlungePhysics {
    walls_simulated: usize,
    walls_unmodelled: usize,
    unconverged: usize,
    mean_damage: f64,
    max_damage: f64,
    /// The worst plunges: (plunge number from 1, wall, damage).
    worst: Vec<(usize, usize, f64)>,
    seconds: f64,
}

fn plunge_physics(
    block: &Block,
    settings: &planner::Settings,
    hold_down: &HoldDownArgs,
    run: &sim::machine::Run,
    out: &Output,
) -> Result<PlungePhysics> {
    let scorer = sim::physics::scorer::PhysicsScorer::with_fast(
        block,
        knife_spec(settings),
        hold_down.fast_options()?,
    );
    let plunges: Vec<(Vec2, f64)> = run
        .plunges
        .iter()
        .map(|p| (p.knife_in_block, p.a_deg.to_radians()))
        .collect();
    let pb = out.bar(
        plunges.len() as u64,
        "simulating the plunges on the block (fast model)",
    );
    let t = std::time::Instant::now();
    let done = scorer.apply_plunges(&plunges, |k| pb.set_position(k as u64));
    pb.finish_and_clear();
    let mut all: Vec<(usize, usize, f64)> = done
        .iter()
        .flat_map(|d| {
            d.walls
                .iter()
                .map(move |w| (d.plunge + 1, w.wall, w.damage))
        })
        .collect();
    let finite: Vec<f64> = all.iter().map(|x| x.2).filter(|d| d.is_finite()).collect();
    let unconverged = all.len() - finite.len();
    all.sort_by(|x, y| y.2.total_cmp(&x.2));
    Ok(PlungePhysics {
        walls_simulated: all.len(),
        walls_unmodelled: done.iter().map(|d| d.unmodelled.len()).sum(),
        unconverged,
        mean_damage: finite.iter().sum::<f64>() / finite.len().max(1) as f64,
        max_damage: finite.iter().copied().fold(0.0, f64::max),
        worst: all
            .into_iter()
            .filter(|x| x.2.is_finite())
            .take(3)
            .collect(),
        seconds: t.elapsed().as_secs_f64(),
    })
}

pub fn simulate(a: &SimulateArgs, out: &Output) -> Result<()> {
    let settings = match &a.settings {
        Some(p) => planner::Settings::load(p)?,
        None => planner::Settings::default(),
    };
    let text = std::fs::read_to_string(&a.gcode)
        .with_context(|| format!("{}: cannot read", a.gcode.display()))?;
    let motion = sim::machine::MotionSettings::for_machine(&settings.machine);
    let t = std::time::Instant::now();
    let run = sim::machine::run(&text, &motion, &settings.machine)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.gcode.display()))?;
    let wall_s = t.elapsed().as_secs_f64();
    let mut worst = None;
    let plan = a
        .plan
        .as_ref()
        .map(|p| planner::plan::Plan::load(p))
        .transpose()?;
    if let (Some(p), Some(plan)) = (&a.plan, &plan) {
        if plan.cuts.len() != run.plunges.len() {
            bail!(
                "{} has {} cuts but the program plunges {} times",
                p.display(),
                plan.cuts.len(),
                run.plunges.len()
            );
        }
        worst = Some(
            plan.cuts
                .iter()
                .zip(&run.plunges)
                .map(|(c, k)| k.knife_in_block.dist(Vec2::new(c.x_mm, c.y_mm)))
                .fold(0.0, f64::max),
        );
    }
    #[derive(Serialize)]
    struct R {
        moves: usize,
        plunges: usize,
        cycle_time_s: f64,
        xy_travel_mm: f64,
        rotation_deg: f64,
        speed_up: f64,
        worst_plunge_error_mm: Option<f64>,
        recorded_cuts: Option<usize>,
        /// Walls the recorded run's plunges severed (with --block).
        severed_walls: Option<usize>,
        /// Walls of the block that the plan's as-cut outline crosses and no plunge severed
        /// (with --block and --plan): 0 when the part comes free.
        uncut_walls: Option<usize>,
        recording: Option<PathBuf>,
        /// Each executed plunge simulated on the block as the plunges before it left it.
        physics: Option<PlungePhysics>,
    }
    let block = a
        .block
        .as_ref()
        .map(|p| Block::load(p).with_context(|| format!("{}: cannot load the block", p.display())))
        .transpose()?;
    let mut journal = a.gcode.clone().into_os_string();
    journal.push(".sim-journal.json");
    let block_for_check = block.clone();
    let recorded = crate::machine_commands::record_simulation(
        crate::machine_commands::Recording {
            gcode: &a.gcode,
            text: &text,
            machine: &settings.machine,
            block,
            plan: plan.as_ref(),
            scores: a.scores.as_deref(),
            journal: Path::new(&journal),
        },
        &a.record,
    )?;
    let uncut = match (&block_for_check, &plan, &recorded) {
        (Some(b), Some(p), Some((_, severed))) => Some(
            walls_crossed(b, &p.as_cut.outlines)
                .difference(severed)
                .count(),
        ),
        _ => None,
    };
    let physics = match &block_for_check {
        Some(b) => Some(plunge_physics(b, &settings, &a.hold_down, &run, out)?),
        None => None,
    };
    let r = R {
        physics,
        recorded_cuts: recorded.as_ref().map(|r| r.0),
        severed_walls: recorded
            .as_ref()
            .filter(|_| a.block.is_some())
            .map(|r| r.1.len()),
        uncut_walls: uncut,
        recording: recorded.as_ref().and(a.record.save.clone()),
        moves: run.moves.len(),
        plunges: run.plunges.len(),
        cycle_time_s: run.cycle_time_s,
        xy_travel_mm: run.xy_travel_mm,
        rotation_deg: run.rotation_deg,
        speed_up: run.cycle_time_s / wall_s.max(1e-9),
        worst_plunge_error_mm: worst,
    };
    out.report(&r, || {
        let mut t = format!(
            "ran {} on the machine twin: {} moves, {} plunges, cycle time {:.1} s ({:.0}× faster than real time)\n  head travel {:.0} mm, rotation {:.0}°\n",
            a.gcode.display(),
            r.moves,
            r.plunges,
            r.cycle_time_s,
            r.speed_up,
            r.xy_travel_mm,
            r.rotation_deg
        );
        if let Some(w) = worst {
            let _ = writeln!(t, "  every plunge within {w:.4} mm of its planned cut");
        }
        if let (Some(n), Some(p)) = (r.recorded_cuts, &r.recording) {
            let mut severed = r
                .severed_walls
                .map(|s| format!(", {s} walls severed"))
                .unwrap_or_default();
            if let Some(u) = r.uncut_walls {
                severed += &if u == 0 {
                    " (every wall the as-cut outline crosses)".to_string()
                } else {
                    format!(" ({u} wall(s) the as-cut outline crosses left uncut)")
                };
            }
            let _ = writeln!(
                t,
                "  recorded {n} cuts through the job runner{severed} to {} (view: rerun {})",
                p.display(),
                p.display()
            );
        }
        if let Some(ph) = &r.physics {
            let _ = writeln!(
                t,
                "  each plunge as executed, on the block as the ones before left it (fast model): {} walls in {:.2} s, damage mean {:.3}, worst {:.3}{}; {} did not converge, {} could not be modelled",
                ph.walls_simulated,
                ph.seconds,
                ph.mean_damage,
                ph.max_damage,
                ph.worst
                    .first()
                    .map(|w| format!(" (plunge {}, wall {})", w.0, w.1))
                    .unwrap_or_default(),
                ph.unconverged,
                ph.walls_unmodelled
            );
        }
        t
    })
}

/// The walls of `block` that any of the closed `outlines` crosses.
fn walls_crossed(block: &Block, outlines: &[Vec<Vec2>]) -> std::collections::BTreeSet<usize> {
    let mut segments = Vec::new();
    let mut wall_of = Vec::new();
    for (i, w) in block.walls.iter().enumerate() {
        for s in w.points.windows(2) {
            segments.push((s[0], s[1]));
            wall_of.push(i);
        }
    }
    let tree = scenes::index::segment_tree(&segments, 0.0);
    let mut out = std::collections::BTreeSet::new();
    for outline in outlines {
        let n = outline.len();
        for k in 0..n {
            let (a, b) = (outline[k], outline[(k + 1) % n]);
            let env = scenes::index::aabb(
                Vec2::new(a.x.min(b.x), a.y.min(b.y)),
                Vec2::new(a.x.max(b.x), a.y.max(b.y)),
            );
            for g in tree.locate_in_envelope_intersecting(&env) {
                let (p, q) = segments[g.data];
                if scenes::geom::segment_intersection(a, b, p, q).is_some() {
                    out.insert(wall_of[g.data]);
                }
            }
        }
    }
    out
}

fn knife_spec(s: &planner::Settings) -> sim::physics::plunge::KnifeSpec {
    sim::physics::plunge::KnifeSpec {
        width_mm: s.cut.knife_width_mm,
        thickness_mm: s.cut.knife_thickness_mm,
        ..Default::default()
    }
}

/// The spring-loaded hold-down, as the physics sees it (a friction foundation under every
/// wall; see `sim::physics::fast::HoldDown`).
#[derive(Args, Clone, Debug)]
pub struct HoldDownArgs {
    /// Hold-down pressure on the block, kPa (0: no hold-down; the block is then held
    /// against rigid motion only).
    #[arg(long, default_value_t = 20.0)]
    hold_down_kpa: f64,
    /// Friction coefficient of the table and of the hold-down plate.
    #[arg(long, default_value_t = 0.4)]
    friction: f64,
    /// Displacement at which a wall's edges start to slide on the table, mm.
    #[arg(long, default_value_t = 0.3)]
    presliding_mm: f64,
}

impl HoldDownArgs {
    fn fast_options(&self) -> Result<sim::physics::fast::FastOptions> {
        use sim::physics::fast::{FastOptions, HoldDown};
        for (name, v) in [
            ("--hold-down-kpa", self.hold_down_kpa),
            ("--friction", self.friction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{name} {v}: must be a number ≥ 0");
            }
        }
        if !(self.presliding_mm.is_finite() && self.presliding_mm > 0.0) {
            bail!(
                "--presliding-mm {}: must be a number > 0",
                self.presliding_mm
            );
        }
        if self.hold_down_kpa == 0.0 || self.friction == 0.0 {
            return Ok(FastOptions::unheld(FastOptions::default().rings));
        }
        Ok(FastOptions::with_hold_down(HoldDown {
            pressure_kpa: self.hold_down_kpa,
            friction: self.friction,
            presliding_mm: self.presliding_mm,
        }))
    }
}

impl Default for HoldDownArgs {
    fn default() -> Self {
        HoldDownArgs {
            hold_down_kpa: 20.0,
            friction: 0.4,
            presliding_mm: 0.3,
        }
    }
}

#[derive(Args)]
pub struct ScoreArgs {
    /// Block map (.json) the plan was made on.
    #[arg(long)]
    block: PathBuf,
    /// Plan (.json) from `honeycut plan -o`.
    #[arg(long)]
    plan: PathBuf,
    /// How many of the worst cuts to list.
    #[arg(long, default_value_t = 10)]
    worst: usize,
    /// Model: fast (the scorer's: a linear frame of ten rings on the hold-down), local
    /// (rapier, three rings, coarse) or patch (rapier, three rings, fine; seconds a cut).
    /// The rapier models have a free edge and no hold-down.
    #[arg(long, default_value = "fast", value_parser = ["fast", "local", "patch"])]
    model: String,
    /// Also run this many cuts (spread over the plan) on the fast model and on the
    /// rapier patch model (on the region both can model), and on the fast model with twice
    /// the rings, and report how far apart they are.
    #[arg(long, default_value_t = 0)]
    compare: usize,
    #[command(flatten)]
    hold_down: HoldDownArgs,
    /// Write every cut's result as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Simulate every cut on the intact block (default: in cutting order, each on the
    /// block as the earlier plunges left it, their walls severed).
    #[arg(long)]
    independent: bool,
    /// Draw one plunge on the fast model (.svg or .png): the walls around it at rest and
    /// displaced, magnified, and the blade. The worst cut unless --picture-cut says which.
    #[arg(long)]
    picture: Option<PathBuf>,
    /// The cut (number in cutting order, from 1) to draw with --picture.
    #[arg(long)]
    picture_cut: Option<usize>,
}

/// Scores every cut of a plan by simulating its plunge.
pub fn score(a: &ScoreArgs, out: &Output) -> Result<()> {
    use sim::physics::region::RegionOptions;
    use sim::physics::scorer::{compare, compare_far_field, CutScore, PhysicsScorer};
    let block = Block::load(&a.block)?;
    let plan = planner::plan::Plan::load(&a.plan)?;
    let settings = planner::Settings {
        cut: plan.settings.cut.clone(),
        search: plan.settings.search.clone(),
        machine: plan.settings.machine.clone(),
    };
    for (i, c) in plan.cuts.iter().enumerate() {
        if c.wall >= block.walls.len() {
            bail!(
                "{}: cut {} names wall {}, but {} has {} walls: was the plan made on this block?",
                a.plan.display(),
                i + 1,
                c.wall,
                a.block.display(),
                block.walls.len()
            );
        }
        let on_wall = block.walls[c.wall]
            .points
            .windows(2)
            .map(|s| scenes::geom::point_segment_distance(Vec2::new(c.x_mm, c.y_mm), s[0], s[1]).0)
            .fold(f64::INFINITY, f64::min);
        if on_wall > 0.01 {
            bail!(
                "{}: cut {} at ({:.3}, {:.3}) is {on_wall:.3} mm from wall {} of {}: was the plan made on this block (a scanned map, or the true one)?",
                a.plan.display(),
                i + 1,
                c.x_mm,
                c.y_mm,
                c.wall,
                a.block.display()
            );
        }
    }
    if let Some(n) = a.picture_cut {
        if n == 0 || n > plan.cuts.len() {
            bail!(
                "--picture-cut {n}: the plan has cuts 1 to {}",
                plan.cuts.len()
            );
        }
    }
    let scorer =
        PhysicsScorer::with_fast(&block, knife_spec(&settings), a.hold_down.fast_options()?);
    // What each cut meets: the block as the plunges before it in cutting order left it.
    let severed_before: Vec<std::collections::BTreeSet<usize>> = if a.independent {
        vec![Default::default(); plan.cuts.len()]
    } else {
        let mut acc = std::collections::BTreeSet::new();
        plan.cuts
            .iter()
            .map(|c| {
                let before = acc.clone();
                acc.insert(c.wall);
                before
            })
            .collect()
    };
    let opts = match a.model.as_str() {
        "patch" => Some(RegionOptions::patch()),
        "local" => Some(RegionOptions::local()),
        _ => None,
    };
    let pb = out.bar(plan.cuts.len() as u64, "simulating plunges");
    let t = std::time::Instant::now();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<Result<CutScore, String>>> = vec![None; plan.cuts.len()];
    let slots = std::sync::Mutex::new(&mut results);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(c) = plan.cuts.get(i) else { break };
                let (p, k) = (Vec2::new(c.x_mm, c.y_mm), c.knife_deg.to_radians());
                let r = match &opts {
                    Some(o) => scorer.simulate_after(c.wall, p, k, o, &severed_before[i]),
                    None => scorer.simulate_fast(c.wall, p, k, &severed_before[i]),
                }
                .map_err(|e| e.to_string());
                if let Ok(mut s) = slots.lock() {
                    s[i] = Some(r);
                }
                pb.inc(1);
            });
        }
    });
    pb.finish_and_clear();
    let seconds = t.elapsed().as_secs_f64();
    let mut scored: Vec<(usize, CutScore)> = Vec::new();
    let mut failed: Vec<(usize, String)> = Vec::new();
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Some(Ok(s)) => scored.push((i + 1, s)),
            Some(Err(e)) => failed.push((i + 1, e)),
            None => failed.push((i + 1, "not simulated".into())),
        }
    }
    let unconverged = scored.iter().filter(|(_, s)| !s.result.converged).count();
    let finite: Vec<f64> = scored
        .iter()
        .map(|(_, s)| s.damage)
        .filter(|d| d.is_finite())
        .collect();
    let mean = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
    let max = finite.iter().copied().fold(0.0, f64::max);
    let mut order: Vec<usize> = (0..scored.len()).collect();
    order.sort_by(|&x, &y| {
        let (dx, dy) = (scored[x].1.damage, scored[y].1.damage);
        // Unconverged first (they need a look), then by damage.
        dy.is_nan()
            .cmp(&dx.is_nan())
            .then(dy.partial_cmp(&dx).unwrap_or(std::cmp::Ordering::Equal))
    });
    if let Some(path) = &a.picture {
        let pick = a
            .picture_cut
            .unwrap_or_else(|| order.first().map_or(1, |&k| scored[k].0));
        if plan.cuts.is_empty() {
            bail!("{}: the plan has no cuts to draw", a.plan.display());
        }
        let c = &plan.cuts[pick - 1];
        let at = Vec2::new(c.x_mm, c.y_mm);
        let knife = c.knife_deg.to_radians();
        let (s, sur, fp) = scorer
            .simulate_fast_with(c.wall, at, knife, &severed_before[pick - 1], &scorer.fast)
            .map_err(|e| anyhow::anyhow!("cut {pick}: {e}"))?;
        let magnify = (2.0 / s.result.peak_deflection_mm.max(1e-6))
            .clamp(1.0, 1000.0)
            .round();
        let segments = fp.segments_near(&sur, at, 3.0 * block.cell_mm, magnify);
        let (u, v) = (Vec2::from_angle(knife), Vec2::from_angle(knife).perp());
        let (hw, ht) = (0.5 * scorer.knife.width_mm, 0.5 * scorer.knife.thickness_mm);
        let blade = [
            at + u * hw + v * ht,
            at - u * hw + v * ht,
            at - u * hw - v * ht,
            at + u * hw - v * ht,
        ];
        let mut pic = render::Picture::new(format!(
            "cut {pick} on wall {} (fast model): damage {:.3}",
            c.wall, s.damage
        ));
        pic.note(format!(
            "peak deflection {:.3} mm; nodes {:.2} N and {:.2} N; M/Mp {:.2}; hold-down slip {:.2}",
            s.result.peak_deflection_mm,
            s.result.node_loads[0].force_n,
            s.result.node_loads[1].force_n,
            s.result.max_moment_ratio,
            s.result.slip_utilisation
        ));
        render::plunge_layer(&mut pic, &segments, blade, magnify);
        pic.save(path, 20.0)
            .with_context(|| format!("{}: cannot write the picture", path.display()))?;
    }
    if let Some(p) = &a.csv {
        let mut csv = String::from("cut,wall,x_mm,y_mm,knife_deg,damage,converged,peak_deflection_mm,residual_deflection_mm,node_a,node_a_force_n,node_a_moment_n_mm,node_b,node_b_force_n,node_b_moment_n_mm,collateral_n,energy_mj\n");
        for (i, s) in &scored {
            let r = &s.result;
            let _ = writeln!(
                csv,
                "{i},{},{:.4},{:.4},{:.2},{:.5},{},{:.5},{:.5},{},{:.5},{:.5},{},{:.5},{:.5},{:.5},{:.6}",
                s.wall, s.x_mm, s.y_mm, s.knife_deg, s.damage, r.converged, r.peak_deflection_mm,
                r.residual_deflection_mm, r.node_loads[0].node, r.node_loads[0].force_n,
                r.node_loads[0].moment_n_mm, r.node_loads[1].node, r.node_loads[1].force_n,
                r.node_loads[1].moment_n_mm, r.max_collateral_n(), r.energy_mj
            );
        }
        std::fs::write(p, csv).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    let agreement = if a.compare > 0 && !plan.cuts.is_empty() {
        let n = a.compare.min(plan.cuts.len());
        let sample: Vec<(usize, Vec2, f64)> = (0..n)
            .map(|k| {
                let c = &plan.cuts[k * plan.cuts.len() / n];
                (c.wall, Vec2::new(c.x_mm, c.y_mm), c.knife_deg.to_radians())
            })
            .collect();
        let pb = out.step(&format!(
            "comparing the fast model with the rapier patch and with twice the rings on {n} cuts"
        ));
        let ag = vec![
            compare(&scorer, &sample),
            compare_far_field(&scorer, &sample),
        ];
        pb.finish_and_clear();
        Some(ag)
    } else {
        None
    };
    #[derive(Serialize)]
    struct Worst<'a> {
        cut: usize,
        #[serde(flatten)]
        score: &'a CutScore,
    }
    #[derive(Serialize)]
    struct R<'a> {
        model: &'a str,
        cuts: usize,
        simulated: usize,
        unconverged: usize,
        failed: Vec<(usize, String)>,
        mean_damage: f64,
        max_damage: f64,
        seconds: f64,
        cuts_per_second: f64,
        worst: Vec<Worst<'a>>,
        hold_down: Option<sim::physics::fast::HoldDown>,
        agreement: Option<Vec<sim::physics::scorer::Agreement>>,
    }
    let r = R {
        model: &a.model,
        cuts: plan.cuts.len(),
        simulated: scored.len(),
        unconverged,
        failed,
        mean_damage: mean,
        max_damage: max,
        seconds,
        cuts_per_second: scored.len() as f64 / seconds.max(1e-9),
        worst: order
            .iter()
            .take(a.worst)
            .map(|&k| Worst {
                cut: scored[k].0,
                score: &scored[k].1,
            })
            .collect(),
        hold_down: if opts.is_none() {
            scorer.fast.hold_down.clone()
        } else {
            None
        },
        agreement,
    };
    out.report(&r, || {
        let mut t = format!(
            "scored {} cuts of {} on the {} model in {:.1} s ({:.0} cuts/s): mean damage {:.3}, worst {:.3}; {} did not converge, {} could not be simulated\n",
            r.simulated, a.plan.display(), r.model, r.seconds, r.cuts_per_second, r.mean_damage, r.max_damage, r.unconverged, r.failed.len()
        );
        for (i, e) in &r.failed {
            let _ = writeln!(t, "  cut {i}: {e}");
        }
        if !r.worst.is_empty() {
            let _ = writeln!(
                t,
                "{}",
                if r.model == "fast" {
                    "  worst cuts (damage = bond utilisation + overload past the plastic moment + collateral/1 N):"
                } else {
                    "  worst cuts (damage = bond utilisation + set/0.1 mm + collateral/1 N):"
                }
            );
            for w in &r.worst {
                let s = w.score;
                let x = &s.result;
                let _ = writeln!(
                    t,
                    "  cut {:>4} wall {:>6} at ({:.2}, {:.2}) knife {:.1}°: damage {}{}, peak {:.3} mm, set {}, M/Mp {:.2}, nodes {:.2} N / {:.2} N·mm and {:.2} N / {:.2} N·mm, collateral {:.2} N, hold-down slip {:.2}",
                    w.cut, s.wall, s.x_mm, s.y_mm, s.knife_deg,
                    if s.damage.is_finite() { format!("{:.3}", s.damage) } else { "—".into() },
                    if x.converged { "" } else { " (did not converge)" },
                    x.peak_deflection_mm,
                    if x.residual_deflection_mm.is_finite() { format!("{:.4} mm", x.residual_deflection_mm) } else { "past yield".into() },
                    x.max_moment_ratio,
                    x.node_loads[0].force_n, x.node_loads[0].moment_n_mm,
                    x.node_loads[1].force_n, x.node_loads[1].moment_n_mm, x.max_collateral_n(),
                    x.slip_utilisation
                );
            }
        }
        for g in r.agreement.iter().flatten() {
            let _ = writeln!(
                t,
                "  {} over {} cuts ({} both converged): peak deflection median {:.1} % (worst {:.1} %), node load median {:.1} % (worst {:.1} %); {:.0} % of cuts within 10 % on both; {:.2} s a cut for the reference",
                g.models, g.cuts, g.compared, 100.0 * g.deflection_median, 100.0 * g.deflection_worst,
                100.0 * g.node_load_median, 100.0 * g.node_load_worst, 100.0 * g.within_10_percent,
                g.reference_seconds_per_cut
            );
        }
        t
    })
}

#[derive(Args)]
pub struct CompressArgs {
    /// Block map (.json); without it, a regular aluminium block (10 mm cells, 0.1 mm foil).
    #[arg(long)]
    block: Option<PathBuf>,
    /// Loading direction: L (along the ribbon) or W (across it).
    #[arg(long, default_value = "W", value_parser = ["L", "W", "l", "w"])]
    axis: String,
    /// Patch size in cells across the loading axis.
    #[arg(long, default_value_t = 6)]
    cells_across: usize,
    /// Patch size in cells along the loading axis.
    #[arg(long, default_value_t = 7)]
    cells_along: usize,
    /// Bending segments per wall.
    #[arg(long, default_value_t = 4)]
    segments: usize,
    /// Largest nominal strain.
    #[arg(long, default_value_t = 0.004)]
    max_strain: f64,
    /// Solver iterations a step (more close the cells' welds better; each costs a step).
    #[arg(long, default_value_t = 1)]
    solver_iterations: usize,
    /// Write the force–displacement curve as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write the curve as a plot (.svg or .png).
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// In-plane compression test of a patch of core.
pub fn compress(a: &CompressArgs, out: &Output) -> Result<()> {
    use sim::physics::compress::{compress as run, Axis, CompressionOptions};
    let block = match &a.block {
        Some(p) => Block::load(p)?,
        None => {
            gen_block(&Preset::Regular.params(), 200.0, 200.0, 1)
                .map_err(anyhow::Error::msg)?
                .block
        }
    };
    if !(a.max_strain.is_finite() && a.max_strain > 0.0 && a.max_strain <= 0.05) {
        bail!(
            "--max-strain {}: must be above 0 and at most 0.05 (the model is for small strains)",
            a.max_strain
        );
    }
    if a.cells_across < 2 || a.cells_along < 2 || a.segments < 2 || a.segments > 40 {
        bail!("--cells-across and --cells-along must be at least 2, --segments from 2 to 40");
    }
    let opt = CompressionOptions {
        axis: if a.axis.eq_ignore_ascii_case("L") {
            Axis::L
        } else {
            Axis::W
        },
        cells_across: a.cells_across,
        cells_along: a.cells_along,
        wall_segments: a.segments,
        max_strain: a.max_strain,
        solver_iterations: a.solver_iterations.clamp(1, 64),
        ..Default::default()
    };
    let pb = out.bar(opt.increments as u64, "compressing (load increments)");
    let t = std::time::Instant::now();
    let r = run(&block, &opt, |i, _| pb.set_position(i as u64))?;
    pb.finish_and_clear();
    let seconds = t.elapsed().as_secs_f64();
    if let Some(p) = &a.csv {
        let mut csv = String::from("displacement_mm,force_n,strain,stress_mpa,steps,converged\n");
        for c in &r.curve {
            let _ = writeln!(
                csv,
                "{:.6e},{:.6e},{:.6e},{:.6e},{},{}",
                c.displacement_mm, c.force_n, c.strain, c.stress_mpa, c.steps, c.converged
            );
        }
        std::fs::write(p, csv).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &a.plot {
        let mut sim_pts = vec![(0.0, 0.0)];
        sim_pts.extend(
            r.curve
                .iter()
                .map(|c| (c.strain * 100.0, c.stress_mpa * 1000.0)),
        );
        let smax = r.curve.last().map_or(0.0, |c| c.strain);
        let ga = vec![
            (0.0, 0.0),
            (smax * 100.0, r.gibson_ashby_mpa * smax * 1000.0),
        ];
        let svg = render::plot::line_plot_svg(
            &format!("In-plane compression along {:?}: {} walls", r.axis, r.walls),
            "strain, %",
            "stress, kPa",
            &[
                ("rapier2d patch", "#d7191c", sim_pts),
                ("Gibson–Ashby", "#1f5fbf", ga),
            ],
        );
        if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
            std::fs::write(p, render::svg_to_png(&svg)?)
        } else {
            std::fs::write(p, svg)
        }
        .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    #[derive(Serialize)]
    struct R<'a> {
        #[serde(flatten)]
        result: &'a sim::physics::compress::CompressionResult,
        seconds: f64,
    }
    out.report(&R { result: &r, seconds }, || {
        let mut t = format!(
            "compression along {:?} of a {:.0} × {:.0} mm patch ({} walls, {} nodes, {} degrees of freedom) in {:.1} s\n",
            r.axis, r.patch_width_mm, r.patch_length_mm, r.walls, r.nodes, r.dofs, seconds
        );
        for c in &r.curve {
            let _ = writeln!(t, "  force {:.3} N → displacement {:.4} mm (strain {:.3} %){}", c.force_n, c.displacement_mm, c.strain * 100.0, if c.converged { "" } else { "  did not converge" });
        }
        match r.modulus_mpa {
            Some(e) => {
                let _ = writeln!(t, "  effective modulus {:.4} MPa; Gibson–Ashby {:.4} MPa ({:+.1} %)", e, r.gibson_ashby_mpa, (e / r.gibson_ashby_mpa - 1.0) * 100.0);
                if let Some(l) = r.linear_modulus_mpa {
                    let _ = writeln!(t, "  the same patch on the linear frame: {:.4} MPa ({:+.1} % from Gibson–Ashby; the rapier solve {:+.1} % from it)", l, (l / r.gibson_ashby_mpa - 1.0) * 100.0, (e / l - 1.0) * 100.0);
                }
            }
            None => {
                let _ = writeln!(t, "  no modulus: a load increment did not reach equilibrium (Gibson–Ashby {:.4} MPa)", r.gibson_ashby_mpa);
            }
        }
        t
    })
}
