//! `validate --plan`: what one plan meets on the real block, before cutting it. A Monte
//! Carlo over the error budget of [`planner::budget`] — the one the planner chose the cuts
//! under, with the same meaning of every figure: the scan's node error (each node moved,
//! its walls with it), the machine's positioning and angle error and the knife's width
//! tolerance. Per cut, the chance that it lands within the node clearance of a node,
//! misses its wall (and so fails to sever it), or touches a neighbour; the chance that a
//! wall the scan missed crosses the part's outline; the closed-form figures the planner
//! computed beside them; and a go / no-go verdict against the budget's limits.

use crate::error::refuse;
use crate::input::Input;
use crate::progress::{Progress, Step};
use crate::{Error, Result};
use planner::plan::Plan;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use scenes::geom::{point_segment_distance, segment_intersection, Vec2};
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The Monte Carlo of one plan on its block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanRiskRequest {
    pub plan: Input<Plan>,
    /// The block map the plan was made on (a scanned map).
    pub block: Input<Block>,
    pub trials: usize,
    pub seed: u64,
    /// The scan's node error RMS, mm (as `scan --report` prints it); by default the plan's
    /// `budget.scan_node_rms_mm`.
    pub node_error_mm: Option<f64>,
    /// The share of walls the scan misses (1 − recall).
    pub wall_miss_rate: f64,
    /// The knife's width tolerance, ± mm (uniform); by default the plan's.
    pub knife_width_tolerance_mm: Option<f64>,
    /// Go only when no cut's risk is above this (by default the plan's
    /// `budget.max_cut_risk`) …
    pub max_cut_risk: Option<f64>,
    /// … and the chance that any cut goes wrong is below this (`budget.max_job_risk`).
    pub max_job_risk: Option<f64>,
    /// The plan drawn with its cuts at risk ringed (.svg or .png).
    pub picture: Option<PathBuf>,
}

impl Default for PlanRiskRequest {
    fn default() -> Self {
        PlanRiskRequest {
            plan: PathBuf::from("plan.json").into(),
            block: PathBuf::from("scanned.json").into(),
            trials: 200,
            seed: 1,
            node_error_mm: None,
            wall_miss_rate: 0.0,
            knife_width_tolerance_mm: None,
            max_cut_risk: None,
            max_job_risk: None,
            picture: None,
        }
    }
}

/// One cut's risks over the trials.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CutRisk {
    /// The cut's number in cutting order, from 1.
    pub cut: usize,
    pub wall: usize,
    pub x_mm: f64,
    pub y_mm: f64,
    /// Chance the plunge lands within the node clearance of one of its wall's nodes.
    pub node_zone: f64,
    /// Chance the blade misses its wall: the wall is not severed.
    pub misses_wall: f64,
    /// Chance the blade touches another wall.
    pub touches_neighbour: f64,
    /// Chance of any of them.
    pub any: f64,
    /// The closed form of the node-zone chance ([`planner::budget`], this model).
    pub node_zone_closed_form: f64,
    /// The closed form of the touch chance (from the plan's clearance, this model).
    pub touch_closed_form: f64,
}

/// The verdict and the cuts at risk.
#[derive(Clone, Debug, Serialize)]
pub struct PlanRiskReport {
    pub trials: usize,
    pub cuts: usize,
    /// Chance that at least one cut goes wrong in a job.
    pub job_risk: f64,
    /// Its 95 % interval (Wilson) from the trials.
    pub job_risk_interval: [f64; 2],
    /// The same chance in the closed form of [`planner::budget`] under this Monte Carlo's
    /// error model (the plan's budget unless overridden): 1 − Π (1 − node zone − touch).
    pub job_risk_closed_form: f64,
    /// The limits the verdict used.
    pub max_cut_risk: f64,
    pub max_job_risk: f64,
    /// Chance that a wall the scan missed crosses the part's outline (the plan then has
    /// no cut for it).
    pub missed_wall_risk: f64,
    pub go: bool,
    /// Why (the thresholds against the figures).
    pub verdict: String,
    /// The cuts whose risk is above zero, riskiest first.
    pub at_risk: Vec<CutRisk>,
    pub picture: Option<PathBuf>,
}

fn gauss(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Runs the Monte Carlo.
pub fn plan_risk(r: &PlanRiskRequest, progress: &dyn Progress) -> Result<PlanRiskReport> {
    if r.trials == 0 {
        refuse!("--trials 0: give at least one trial");
    }
    for (name, v) in [
        ("--node-error", r.node_error_mm),
        ("--miss-rate", Some(r.wall_miss_rate)),
        ("--width-tolerance", r.knife_width_tolerance_mm),
    ] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            refuse!("{name} {v}: must be zero or positive");
        }
    }
    for (name, v) in [
        ("--max-cut-risk", r.max_cut_risk),
        ("--max-job-risk", r.max_job_risk),
    ] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0 && *v <= 1.0)) {
            refuse!("{name} {v}: must be a share above 0 and at most 1");
        }
    }
    let block = r.block.block()?;
    let plan = r.plan.plan()?;
    crate::score::check_plan_on_block(&plan, r.plan.path(), &block, r.block.path())?;
    let mut budget = plan.settings.budget.clone();
    budget.scan_node_rms_mm = r.node_error_mm.unwrap_or(budget.scan_node_rms_mm);
    budget.knife_width_tolerance_mm = r
        .knife_width_tolerance_mm
        .unwrap_or(budget.knife_width_tolerance_mm);
    budget.max_cut_risk = r.max_cut_risk.unwrap_or(budget.max_cut_risk);
    budget.max_job_risk = r.max_job_risk.unwrap_or(budget.max_job_risk);
    let mut report = monte_carlo(
        &plan,
        &block,
        &MonteCarlo {
            budget,
            trials: r.trials,
            seed: r.seed,
            wall_miss_rate: r.wall_miss_rate,
        },
        progress,
    )?;
    if let Some(path) = &r.picture {
        let mut pic = render::Picture::new("honeycut plan: cuts at risk");
        pic.note(format!("{} trials; {}", r.trials, report.verdict));
        pic.block(&block);
        render::plan_layer(&mut pic, &plan);
        let mut svg = String::new();
        let mut extent = Vec::new();
        for c in report
            .at_risk
            .iter()
            .filter(|c| c.any > report.max_cut_risk)
        {
            svg += &format!(
                "<circle cx=\"{:.3}\" cy=\"{:.3}\" r=\"{:.2}\" fill=\"none\" stroke=\"#ff7f00\" stroke-width=\"1.5\"/>\n",
                c.x_mm,
                c.y_mm,
                3.0 + 10.0 * c.any
            );
            extent.push(Vec2::new(c.x_mm, c.y_mm));
        }
        pic.raw(&svg, &extent);
        pic.legend("cut at risk (over --max-cut-risk)", "#ff7f00", 2.0);
        pic.save(path, 2.0)?;
    }
    report.picture = r.picture.clone();
    Ok(report)
}

/// A Monte Carlo's conditions: the error budget (its errors and its limits), the trials
/// and their seed, and the share of walls the scan misses.
#[derive(Clone, Debug, PartialEq)]
pub struct MonteCarlo {
    pub budget: planner::budget::BudgetSettings,
    pub trials: usize,
    pub seed: u64,
    pub wall_miss_rate: f64,
}

/// The Monte Carlo of `plan` on `block`, the map it was made on (already checked to be
/// that map): each trial moves the nodes by the scan's error (only the nodes of the walls
/// a cut can meet are drawn: the others cannot change a cut's outcome), then plunges every
/// cut with the machine's errors and a blade width within its tolerance.
pub fn monte_carlo(
    plan: &Plan,
    block: &scenes::Block,
    mc: &MonteCarlo,
    progress: &dyn Progress,
) -> Result<PlanRiskReport> {
    if mc.trials == 0 {
        refuse!("--trials 0: give at least one trial");
    }
    let cut_settings = &plan.settings.cut;
    let budget = &mc.budget;
    let model = planner::budget::ErrorModel::new(cut_settings, budget);
    let index = scenes::index::WallIndex::new(block);
    // The walls near each cut (unperturbed, with room for every error).
    let reach = 0.5 * cut_settings.knife_width_mm + model.width_tolerance_mm + 1.0;
    let near: Vec<Vec<usize>> = plan
        .cuts
        .iter()
        .map(|c| {
            let p = Vec2::new(c.x_mm, c.y_mm);
            let mut w: Vec<usize> = index
                .segments_near(p, p, reach)
                .map(|s| index.segment_wall(s))
                .collect();
            w.sort_unstable();
            w.dedup();
            w
        })
        .collect();
    // The nodes whose error can matter: the ends of every wall a cut can meet.
    let mut drawn: Vec<usize> = plan
        .cuts
        .iter()
        .map(|c| c.wall)
        .chain(near.iter().flatten().copied())
        .filter(|&w| w < block.walls.len())
        .flat_map(|w| [block.walls[w].a, block.walls[w].b])
        .collect();
    drawn.sort_unstable();
    drawn.dedup();
    let knife = cut_settings.knife();
    let mut counts = vec![[0usize; 4]; plan.cuts.len()];
    let mut jobs_wrong = 0usize;
    let step = Step::new(progress, "trials", Some(mc.trials as u64));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(mc.seed);
    let mut moved = vec![Vec2::new(0.0, 0.0); block.nodes.len()];
    for t in 0..mc.trials {
        if progress.cancelled() {
            return Err(Error::Cancelled {
                what: format!("after {t} trials"),
            });
        }
        for &n in &drawn {
            moved[n] = Vec2::new(gauss(&mut rng), gauss(&mut rng)) * model.node_sigma_mm;
        }
        // A wall's points move with its nodes, by arc length between them.
        let wall_at = |w: usize| -> Vec<Vec2> {
            let wall = &block.walls[w];
            let n = wall.points.len();
            (0..n)
                .map(|i| {
                    let f = i as f64 / (n - 1).max(1) as f64;
                    wall.points[i] + moved[wall.a] * (1.0 - f) + moved[wall.b] * f
                })
                .collect()
        };
        let mut wrong = false;
        for (k, c) in plan.cuts.iter().enumerate() {
            let at = Vec2::new(c.x_mm, c.y_mm)
                + Vec2::new(gauss(&mut rng), gauss(&mut rng)) * model.position_sigma_mm;
            let angle = c.knife_deg.to_radians() + gauss(&mut rng) * model.angle_sigma_rad;
            let width = knife.width_mm + rng.random_range(-1.0..=1.0) * model.width_tolerance_mm;
            let blade = scenes::machine::Knife {
                width_mm: width.max(0.01),
                thickness_mm: knife.thickness_mm,
            };
            let (e0, e1) = blade.edge(at, angle);
            let own = wall_at(c.wall);
            let crossing =
                own.windows(2)
                    .find_map(|s| match segment_intersection(e0, e1, s[0], s[1]) {
                        Some(
                            scenes::geom::SegmentHit::Point { at, .. }
                            | scenes::geom::SegmentHit::Overlap { at },
                        ) => Some(at),
                        None => None,
                    });
            let wall = &block.walls[c.wall];
            let node_zone = crossing.is_some_and(|x| {
                [wall.a, wall.b]
                    .iter()
                    .any(|&n| (block.nodes[n] + moved[n]).dist(x) < cut_settings.node_clearance_mm)
            });
            let misses = crossing.is_none();
            let f = blade.footprint(at, angle);
            let touches = near[k].iter().filter(|&&w| w != c.wall).any(|&w| {
                wall_at(w).windows(2).any(|s| {
                    (0..4).any(|e| segment_intersection(f[e], f[(e + 1) % 4], s[0], s[1]).is_some())
                        || scenes::geom::point_in_polygon(s[0], &f)
                        || point_segment_distance(s[0], f[0], f[1]).0 < 1e-9
                })
            });
            for (slot, hit) in [node_zone, misses, touches, node_zone || misses || touches]
                .iter()
                .enumerate()
            {
                counts[k][slot] += usize::from(*hit);
            }
            wrong |= node_zone || misses || touches;
        }
        jobs_wrong += usize::from(wrong);
        step.set(t as u64 + 1);
    }
    drop(step);
    let n = mc.trials as f64;
    // The closed form beside the trials, under the same model (so an override of the
    // scan's error or the width tolerance moves both).
    let closed: Vec<(f64, f64)> = plan
        .cuts
        .iter()
        .map(|c| {
            (
                crate::checker::node_zone_risk(&model, block, c).unwrap_or(1.0),
                model.touch_risk(c.clearance_mm),
            )
        })
        .collect();
    let mut at_risk: Vec<CutRisk> = plan
        .cuts
        .iter()
        .zip(&counts)
        .enumerate()
        .filter(|(_, (_, k))| k[3] > 0)
        .map(|(i, (c, k))| CutRisk {
            cut: i + 1,
            wall: c.wall,
            x_mm: c.x_mm,
            y_mm: c.y_mm,
            node_zone: k[0] as f64 / n,
            misses_wall: k[1] as f64 / n,
            touches_neighbour: k[2] as f64 / n,
            any: k[3] as f64 / n,
            node_zone_closed_form: closed[i].0,
            touch_closed_form: closed[i].1,
        })
        .collect();
    let job_risk_closed_form = 1.0
        - closed
            .iter()
            .map(|(z, t)| 1.0 - (z + t).min(1.0))
            .product::<f64>();
    at_risk.sort_by(|a, b| b.any.total_cmp(&a.any).then(a.cut.cmp(&b.cut)));
    let crossing_walls = index.walls_crossed_by_rings(&plan.as_cut.outlines).len();
    let missed_wall_risk = 1.0 - (1.0 - mc.wall_miss_rate).powi(crossing_walls as i32);
    let job_risk = jobs_wrong as f64 / n;
    let worst_cut = at_risk.first().map_or(0.0, |c| c.any);
    let (max_cut_risk, max_job_risk) = (budget.max_cut_risk, budget.max_job_risk);
    let go =
        worst_cut <= max_cut_risk && job_risk <= max_job_risk && missed_wall_risk <= max_job_risk;
    let verdict = format!(
        "{}: the riskiest cut goes wrong in {:.1} % of trials (at most {:.1} %), a job in {:.1} % (at most {:.1} %), a missed wall crosses the outline in {:.1} %",
        if go { "go" } else { "no-go" },
        100.0 * worst_cut,
        100.0 * max_cut_risk,
        100.0 * job_risk,
        100.0 * max_job_risk,
        100.0 * missed_wall_risk
    );
    Ok(PlanRiskReport {
        trials: mc.trials,
        cuts: plan.cuts.len(),
        job_risk,
        job_risk_interval: crate::statistics::wilson(jobs_wrong, mc.trials, planner::budget::Z95),
        job_risk_closed_form,
        max_cut_risk,
        max_job_risk,
        missed_wall_risk,
        go,
        verdict,
        at_risk,
        picture: None,
    })
}

impl std::fmt::Display for PlanRiskReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} cuts over {} trials — {}",
            self.cuts, self.trials, self.verdict
        )?;
        writeln!(
            f,
            "  job risk {:.1} % (95 % interval {:.1}–{:.1} %); the closed form {:.2} %",
            100.0 * self.job_risk,
            100.0 * self.job_risk_interval[0],
            100.0 * self.job_risk_interval[1],
            100.0 * self.job_risk_closed_form
        )?;
        for c in self.at_risk.iter().take(10) {
            writeln!(
                f,
                "  cut {:>4} wall {:>6} at ({:.2}, {:.2}): {:.1} % (node zone {:.1} %, misses its wall {:.1} %, touches a neighbour {:.1} %)",
                c.cut,
                c.wall,
                c.x_mm,
                c.y_mm,
                100.0 * c.any,
                100.0 * c.node_zone,
                100.0 * c.misses_wall,
                100.0 * c.touches_neighbour
            )?;
        }
        if self.at_risk.len() > 10 {
            writeln!(
                f,
                "  … and {} more cuts at risk (see --json)",
                self.at_risk.len() - 10
            )?;
        }
        if let Some(p) = &self.picture {
            writeln!(f, "wrote {}", p.display())?;
        }
        Ok(())
    }
}
