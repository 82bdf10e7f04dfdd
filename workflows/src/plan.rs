//! `plan`: place a part on a block map, choose every cut and knife angle, and write the
//! plan, its program and its pictures.

use crate::error::write_file;
use crate::input::Input;
use crate::inspect::PatternOptions;
use crate::progress::{Progress, Step};
use crate::settings::{HoldDownRequest, SettingsSource};
use crate::Result;
use planner::plan::{Plan, ProblemReason};
use planner::settings::Dialect;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::PathBuf;

/// How candidate cut places are ranked.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scorer {
    /// Distance from the optimal node distance and the contour (fast).
    #[default]
    Geometric,
    /// Each place's plunge simulated on the fast physics model (final placement only).
    Physics,
}

/// What to plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanRequest {
    pub block: Input<Block>,
    /// The part: a file (.dxf, .svg, .json) or `builtin:NAME`.
    pub pattern: String,
    pub pattern_options: PatternOptions,
    pub settings: SettingsSource,
    /// Overrides of the settings in force, applied last.
    pub knife_angle_limit_deg: Option<f64>,
    pub node_clearance_mm: Option<f64>,
    pub max_deviation_mm: Option<f64>,
    /// Keep the drawing's orientation (no rotation search).
    pub no_rotate: bool,
    pub dialect: Option<Dialect>,
    pub scorer: Scorer,
    /// The model the physics scorer simulates each candidate on: `fast` (the linear
    /// frame, handing what it cannot follow to rapier) or `held` (rapier on the
    /// hold-down, seconds a cut); `local` and `patch` have no hold-down and are refused.
    pub model: physics::scorer::PlungeModel,
    /// The relative difference of damage the physics scorer does not act on (its places
    /// within it of the least damage go by the paper's rule; 0: every difference counts).
    pub damage_resolution: f64,
    /// The hold-down the physics scorer simulates.
    pub hold_down: HoldDownRequest,
    /// Where to write the plan (JSON), the program and pictures (.svg, .png).
    pub output: Option<PathBuf>,
    pub gcode: Option<PathBuf>,
    pub pictures: Vec<PathBuf>,
}

impl Default for PlanRequest {
    fn default() -> Self {
        PlanRequest {
            block: PathBuf::from("block.json").into(),
            pattern: format!("builtin:{}", scenes::shapes::DEFAULT_SHAPE),
            pattern_options: PatternOptions::default(),
            settings: SettingsSource::default(),
            knife_angle_limit_deg: None,
            node_clearance_mm: None,
            max_deviation_mm: None,
            no_rotate: false,
            dialect: None,
            scorer: Scorer::Geometric,
            model: physics::scorer::PlungeModel::Fast,
            damage_resolution: physics::scorer::RESOLUTION,
            hold_down: HoldDownRequest::default(),
            output: None,
            gcode: None,
            pictures: Vec::new(),
        }
    }
}

/// The settings a plan request is planned with.
pub fn settings_of(r: &PlanRequest) -> Result<planner::Settings> {
    let mut s = r.settings.load()?;
    if let Some(v) = r.knife_angle_limit_deg {
        s.cut.knife_angle_limit_deg = v;
    }
    if let Some(v) = r.node_clearance_mm {
        s.cut.node_clearance_mm = v;
    }
    if let Some(v) = r.max_deviation_mm {
        s.cut.max_deviation_mm = v;
    }
    if r.no_rotate {
        s.search.rotate = false;
    }
    if let Some(d) = r.dialect {
        s.machine.dialect = d;
    }
    s.check()?;
    Ok(s)
}

/// What was planned.
#[derive(Clone, Debug, Serialize)]
pub struct PlanReport {
    pub cuts: usize,
    pub problems: Vec<planner::plan::Problem>,
    pub placement: planner::plan::Placement,
    pub objective: Option<planner::plan::ObjectiveRecord>,
    pub order: planner::plan::OrderStats,
    pub double_walls_cut: usize,
    pub max_deviation_mm: f64,
    pub evaluations: usize,
    /// How the placement search went (stages, placements, why it stopped).
    pub search: Option<planner::plan::SearchRecord>,
    /// The chance a job goes wrong under the error budget, in the planner's closed form.
    pub job_risk_closed_form: f64,
    pub seconds: f64,
    /// The machine twin's estimate for the written program, s.
    pub cycle_time_s: Option<f64>,
    pub written: Vec<PathBuf>,
    /// The plan itself.
    #[serde(skip)]
    pub plan: Plan,
    /// The settings it was planned with (the request's, read once).
    #[serde(skip)]
    pub settings: planner::Settings,
    #[serde(skip)]
    block_file: PathBuf,
}

/// Plans the part on the block and writes what the request asks for.
pub fn plan(r: &PlanRequest, progress: &dyn Progress) -> Result<PlanReport> {
    let settings = settings_of(r)?;
    let block = r.block.block()?;
    let pattern = r.pattern_options.load(&r.pattern)?;
    let step = Step::new(progress, "planning (placement search)", None);
    let t = std::time::Instant::now();
    let geometric = planner::scorer::GeometricScorer {
        optimal_node_distance_mm: settings.cut.optimal_node_distance_mm(),
    };
    let physics;
    let ranked;
    let scorer: &dyn planner::scorer::CutScorer = match r.scorer {
        Scorer::Physics => {
            use physics::scorer::PlungeModel;
            if matches!(r.model, PlungeModel::Local | PlungeModel::Patch) {
                crate::error::refuse!(
                    "the physics scorer's model {:?} has no hold-down and is a reference, not a scorer: choose `fast` or `held`",
                    r.model
                );
            }
            if !(r.damage_resolution.is_finite() && (0.0..=1.0).contains(&r.damage_resolution)) {
                crate::error::refuse!(
                    "damage resolution {}: must be a number from 0 to 1 (a relative difference of damage; 0: every difference counts)",
                    r.damage_resolution
                );
            }
            let mut p = r.hold_down.scorer(&block, settings.knife())?;
            p.ranking = r.model;
            p.resolution = r.damage_resolution;
            physics = p;
            ranked = crate::physics_scorer::PhysicsCutScorer(&physics);
            &ranked
        }
        Scorer::Geometric => &geometric,
    };
    let plan = planner::plan(&block, &pattern, &settings, scorer)?;
    let seconds = t.elapsed().as_secs_f64();
    drop(step);
    let mut written = Vec::new();
    if let Some(p) = &r.output {
        plan.save(p)?;
        written.push(p.clone());
    }
    let mut cycle_time_s = None;
    if let Some(p) = &r.gcode {
        let (text, _) = planner::gcode::write(&plan, &settings.machine)?;
        let motion = twin::MotionSettings::for_machine(&settings.machine);
        cycle_time_s = Some(twin::run(&text, &motion, &settings.machine)?.cycle_time_s);
        write_file(p, text)?;
        written.push(p.clone());
    }
    if !r.pictures.is_empty() {
        let mut pic = render::Picture::new("honeycut plan");
        pic.note(format!(
            "{} on {}: {} cuts, {} problem point(s)",
            pattern.source,
            r.block.path().display(),
            plan.cuts.len(),
            plan.problems.len()
        ));
        pic.block(&block);
        render::plan_layer(&mut pic, &plan);
        for p in &r.pictures {
            pic.save(p, 2.0)?;
            written.push(p.clone());
        }
    }
    Ok(PlanReport {
        cuts: plan.cuts.len(),
        problems: plan.problems.clone(),
        placement: plan.placement.clone(),
        objective: plan.objective.clone(),
        order: plan.order.clone(),
        double_walls_cut: plan.cuts.iter().filter(|c| c.double).count(),
        max_deviation_mm: plan.as_cut.max_deviation_mm,
        evaluations: plan.evaluations,
        search: plan.search.clone(),
        job_risk_closed_form: plan.job_risk(),
        seconds,
        cycle_time_s,
        written,
        plan,
        settings,
        block_file: r.block.path().to_path_buf(),
    })
}

impl std::fmt::Display for PlanReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plan = &self.plan;
        let mut t = format!(
            "planned {} on {}: {} cuts ({} on double walls), {} problem point(s)\n  placement x {:.2} mm, y {:.2} mm, angle {:.2}°  ({}, {:.2} s)\n  largest deviation {:.2} mm; travel {:.0} mm, rotation {:.0}°\n",
            plan.pattern_source,
            self.block_file.display(),
            self.cuts,
            self.double_walls_cut,
            self.problems.len(),
            self.placement.x_mm,
            self.placement.y_mm,
            self.placement.angle_deg,
            self.search.as_ref().map_or_else(
                || format!("{} placements", self.evaluations),
                |s| s.tried()
            ),
            self.seconds,
            self.max_deviation_mm,
            self.order.travel_mm,
            self.order.rotation_deg
        );
        if let Some(o) = &self.objective {
            let _ = writeln!(t, "  objective, in order: {} problem point(s) besides double walls, {} double-wall cut(s), largest deviation {:.2} mm, mean node distance off the budget's nearest {:.3} mm, material {:.3} m²", o.problem_points, o.double_walls_cut, o.max_deviation_mm, o.mean_node_error_mm, o.material_mm2 * 1e-6);
        }
        let _ = writeln!(
            t,
            "  error budget: a job goes wrong in {:.2} % (closed form; at most {:.1} % planned, {:.1} % allowed; `validate --plan` checks it)",
            100.0 * self.job_risk_closed_form,
            100.0 * plan.settings.budget.planning_share * plan.settings.budget.max_job_risk,
            100.0 * plan.settings.budget.max_job_risk
        );
        if let Some(s) = &self.search {
            let stages: Vec<String> = s
                .stages
                .iter()
                .map(|g| {
                    let mut tried = Vec::new();
                    if g.screened > 0 {
                        tried.push(format!("{} screened", g.screened));
                    }
                    if g.evaluated > 0 {
                        tried.push(format!(
                            "{} in full{}",
                            g.evaluated,
                            if g.given_up > 0 {
                                format!(" ({} given up early)", g.given_up)
                            } else {
                                String::new()
                            }
                        ));
                    }
                    let found = match (
                        g.evaluated,
                        g.best_problem_points,
                        g.best_double_walls_cut,
                        g.best_screened_double_walls,
                    ) {
                        (0, _, _, Some(n)) => format!("{n} double expected at best"),
                        (_, Some(p), Some(d), _) => format!("best {p} + {d} double"),
                        _ => "nothing fits".into(),
                    };
                    if tried.is_empty() {
                        format!("{} nothing tried → {found}", g.stage)
                    } else {
                        format!("{} {} → {found}", g.stage, tried.join(" + "))
                    }
                })
                .collect();
            let _ = writeln!(t, "  search: {}; stopped: {}", stages.join(", "), s.stopped);
        }
        // Double walls no placement avoids are listed briefly; every other problem in full.
        let doubles: Vec<_> = self
            .problems
            .iter()
            .filter(|p| p.reason == ProblemReason::DoubleWall)
            .collect();
        if !doubles.is_empty() {
            let walls: Vec<String> = doubles
                .iter()
                .take(12)
                .map(|p| p.wall.map_or("?".into(), |w| w.to_string()))
                .collect();
            let more = if doubles.len() > 12 {
                format!(" and {} more", doubles.len() - 12)
            } else {
                String::new()
            };
            let searched = self.search.as_ref().map_or(String::new(), |s| {
                format!("; none found avoiding them in {} {}", s.tried(), s.reach())
            });
            let _ = writeln!(t, "  problem: {} cut(s) on double walls (walls {}{more}{searched}; see the plan's \"problems\")", doubles.len(), walls.join(", "));
        }
        for p in self
            .problems
            .iter()
            .filter(|p| p.reason != ProblemReason::DoubleWall)
        {
            let _ = writeln!(
                t,
                "  problem at ({:.2}, {:.2}): {}",
                p.x_mm, p.y_mm, p.message
            );
        }
        if let Some(c) = self.cycle_time_s {
            let _ = writeln!(
                t,
                "  estimated cycle time {c:.1} s (machine twin, with acceleration)"
            );
        }
        for w in &self.written {
            let _ = writeln!(t, "wrote {}", w.display());
        }
        f.write_str(&t)
    }
}
