//! One run of a study: generate or take the block, plan, check, the Monte Carlo, the
//! physics in cutting order, the twin cutting the block; never fails (what went wrong is
//! the row's outcome).

use super::output::erased;
use super::{
    Core, Outcome, OutcomeClass, RunRisk, RunRow, ScanFigures, StudyRequest, DEFAULT_TRIALS,
};
use crate::checker::{check_budget, check_rules, still_attached};
use crate::{Error, Result};
use driver::emulator::Faults;
use driver::runner::{self, RunOptions};
use physics::scorer::{PhysicsScorer, PlungeAt, PlungeModel};
use planner::plan::Plan;
use scenes::geom::Vec2;
use scenes::Block;
use std::collections::BTreeMap;
use std::path::Path;

/// What one run needs.
pub(super) struct RunSpec<'a> {
    pub(super) study: &'a str,
    pub(super) study_runs: usize,
    pub(super) index: usize,
    pub(super) core: &'a Core,
    pub(super) pattern: &'a str,
    pub(super) block_seed: Option<u64>,
    pub(super) request: &'a StudyRequest,
    pub(super) settings: &'a planner::Settings,
    pub(super) scratch: &'a Path,
}

/// One run: generate, plan, check, score, cut on the twin. Never fails: what went wrong
/// is the row's outcome.
pub(super) fn one_run(s: &RunSpec, pattern: &scenes::pattern::Pattern) -> RunRow {
    let mut row = RunRow {
        study: s.study.to_string(),
        index: s.index,
        study_runs: s.study_runs,
        core: s.core.label().to_string(),
        pattern: s.pattern.to_string(),
        block_seed: s.block_seed,
        outcome: Outcome::Ok,
        class: OutcomeClass::Clean,
        problems: BTreeMap::new(),
        violations: Vec::new(),
        cuts: 0,
        double_wall_cuts: 0,
        max_deviation_mm: f64::NAN,
        min_node_distance_mm: f64::NAN,
        mean_node_distance_mm: f64::NAN,
        mean_damage: f64::NAN,
        max_damage: f64::NAN,
        unconverged: 0,
        uncut_walls: 0,
        cycle_time_s: f64::NAN,
        risk: None,
        plan_digest: String::new(),
        scan: None,
        message: None,
        reproduce: reproduce_command(s),
    };
    if let Err(e) = run_into(s, pattern, &mut row) {
        row.outcome = match &e {
            Error::Plan(planner::PlanError::DoesNotFit { .. }) => Outcome::DoesNotFit,
            _ => Outcome::Failed,
        };
        row.message = Some(e.to_string());
    }
    row.class = row.outcome.class();
    row
}

fn reproduce_command(s: &RunSpec) -> String {
    let r = s.request;
    let mut c = format!(
        "honeycut validate --pattern {} {}",
        s.pattern,
        s.core.flag()
    );
    if let Some(seed) = s.block_seed {
        c += &format!(
            " --block-seed {seed} --size {}x{}",
            r.size_mm[0], r.size_mm[1]
        );
    }
    if let Some(f) = &r.settings.file {
        c += &format!(" --settings {}", f.display());
    }
    for o in &r.settings.set {
        c += &format!(" --set {o}");
    }
    if r.trials != DEFAULT_TRIALS {
        c += &format!(" --trials {}", r.trials);
    }
    if r.machine_error {
        c += " --machine-error";
    }
    if r.scan {
        c += " --scan";
    }
    c
}

/// The map a run plans on with `--scan`: the twin camera over the block's lower-left
/// region the part needs (its bounding box and 30 mm each way: the map loses the cells cut
/// by the region's edge, and the planner keeps its distance from the map's edge),
/// recognised into a block-frame map, with what the scan got right.
fn scan_for_run(
    s: &RunSpec,
    block: &Block,
    pattern: &scenes::pattern::Pattern,
) -> Result<(Block, ScanFigures)> {
    let (plo, phi) = scenes::geom::bounding_box(
        pattern
            .contours
            .iter()
            .flat_map(|c| c.points.iter().copied()),
    )
    .ok_or_else(|| Error::Request(format!("{}: the pattern has no contour", s.pattern)))?;
    let (blo, bhi) = scenes::geom::bounding_box(block.outline.iter().copied())
        .ok_or_else(|| Error::Request("the block has no outline".into()))?;
    let size = phi - plo + Vec2::new(60.0, 60.0);
    let region = [
        blo.x,
        blo.y,
        (blo.x + size.x).min(bhi.x),
        (blo.y + size.y).min(bhi.y),
    ];
    let path = s.scratch.join(format!("run-{}.block.json", s.index));
    block.save(&path)?;
    let request = crate::scan::ScanRequest {
        block: Some(path.clone()),
        region_mm: Some(region),
        block_frame: true,
        report: true,
        seed: s.block_seed.unwrap_or(s.index as u64),
        position_error_mm: 0.05,
        settings: s.request.settings.clone(),
        ..Default::default()
    };
    let scanned = crate::scan::scan(&request, &crate::progress::Quiet::default());
    let _ = std::fs::remove_file(&path);
    let scanned = scanned?;
    let figures = scanned.accuracy.as_ref().map_or(
        ScanFigures {
            frames: scanned.frames,
            node_rms_mm: f64::NAN,
            node_p99_mm: f64::NAN,
            wall_recall: f64::NAN,
            double_accuracy: f64::NAN,
        },
        |a| ScanFigures {
            frames: scanned.frames,
            node_rms_mm: a.node_rms_mm,
            node_p99_mm: a.node_p99_mm,
            wall_recall: a.wall_recall,
            double_accuracy: a.double_accuracy,
        },
    );
    Ok((scanned.map, figures))
}

fn run_into(s: &RunSpec, pattern: &scenes::pattern::Pattern, row: &mut RunRow) -> Result<()> {
    let block = match (s.core, s.block_seed) {
        (Core::Generated { params, .. }, Some(seed)) => {
            let [w, h] = s.request.size_mm;
            scenes::generate::generate(params, w, h, seed)?.block
        }
        (Core::Recorded { block, .. }, _) => block.clone(),
        (Core::Generated { .. }, None) => {
            return Err(Error::Request("a generated block needs a seed".into()))
        }
    };
    let geometric = planner::scorer::GeometricScorer {
        optimal_node_distance_mm: s.settings.cut.optimal_node_distance_mm(),
    };
    // The planner sees the scanned map when there is one; everything after it (the
    // checker, the physics, the twin's knife) meets the true block.
    let scanned;
    let map = if s.request.scan {
        let (m, figures) = scan_for_run(s, &block, pattern)?;
        row.scan = Some(figures);
        scanned = m;
        &scanned
    } else {
        &block
    };
    let plan = planner::plan(map, pattern, s.settings, &geometric)?;
    row.cuts = plan.cuts.len();
    row.double_wall_cuts = plan.cuts.iter().filter(|c| c.double).count();
    for p in &plan.problems {
        let kind = erased::Tag::tag(&p.reason);
        *row.problems.entry(kind).or_default() += 1;
    }
    let nd: Vec<f64> = plan.cuts.iter().map(|c| c.node_distance_mm).collect();
    row.max_deviation_mm = plan.as_cut.max_deviation_mm;
    row.min_node_distance_mm = nd.iter().copied().fold(f64::INFINITY, f64::min);
    row.mean_node_distance_mm = nd.iter().sum::<f64>() / nd.len().max(1) as f64;
    row.plan_digest = plan_digest(&plan);
    // What the machine cuts: the plan, or with `machine_error` each cut where the
    // machine's errors put it. The checker, the physics and the twin meet these cuts.
    let seed = s.block_seed.unwrap_or(s.index as u64);
    let executed = if s.request.machine_error {
        with_machine_error(&plan, &s.settings.error_model(), seed)
    } else {
        plan.clone()
    };
    row.violations = check_rules(&block, &executed, s.settings);
    row.violations.extend(check_budget(map, &plan, s.settings));
    // The plan under the error budget, on the map it was made on (as `validate --plan`).
    if s.request.trials > 0 {
        let mc = crate::risk::monte_carlo(
            &plan,
            map,
            &crate::risk::MonteCarlo {
                budget: s.settings.budget.clone(),
                trials: s.request.trials,
                seed,
                wall_miss_rate: 0.0,
            },
            &crate::progress::Quiet::default(),
        )?;
        row.risk = Some(RunRisk {
            trials: mc.trials,
            go: mc.go,
            job_risk: mc.job_risk,
            riskiest_cut: mc.at_risk.first().map_or(0.0, |c| c.any),
            cuts_over_limit: mc
                .at_risk
                .iter()
                .filter(|c| c.any > mc.max_cut_risk)
                .count(),
            min_node_margin_mm: row.min_node_distance_mm - s.settings.cut.node_clearance_mm,
        });
    }
    // Physics: every cut in cutting order on the fast model.
    let scorer = PhysicsScorer::new(&block, s.settings.knife());
    let plunges: Vec<PlungeAt> = crate::physics_scorer::plunges_of(&executed);
    let scored = scorer
        .simulate_in_order(&plunges, PlungeModel::Fast, false, &|_, _| {}, &|| false)
        .unwrap_or_default();
    let damage: Vec<f64> = scored
        .iter()
        .flat_map(|d| d.walls.iter().map(|w| w.damage))
        .collect();
    row.unconverged = damage.iter().filter(|d| !d.is_finite()).count();
    let finite: Vec<f64> = damage.iter().copied().filter(|d| d.is_finite()).collect();
    row.mean_damage = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
    row.max_damage = finite.iter().copied().fold(0.0, f64::max);
    // The twin: the program through the job runner, cutting the true block.
    let (program, _) = planner::gcode::write(&executed, &s.settings.machine)?;
    let motion = twin::MotionSettings::for_machine(&s.settings.machine);
    row.cycle_time_s = twin::run(&program, &motion, &s.settings.machine)?.cycle_time_s;
    let job = driver::job::Job::parse("validation run", &program, &motion, [0.0; 4])?;
    let ctl = crate::machine::twin_controller(
        &s.settings.machine,
        s.settings.knife(),
        Some(block.clone()),
        Faults::default(),
    );
    let mut twin = driver::twin::TwinMachine::new(ctl);
    let journal = s.scratch.join(format!("run-{}.journal.json", s.index));
    runner::run_job(
        &mut twin,
        &job,
        &RunOptions {
            journal: journal.clone(),
            machine: s.settings.machine.clone(),
            home_first: true,
            stop: None,
            check_first: false,
            hold: None,
        },
        &mut |_| {},
    )?;
    let _ = std::fs::remove_file(&journal);
    let reach = s.settings.cut.max_deviation_mm + block.cell_mm;
    row.uncut_walls =
        still_attached(&block, &executed, twin.controller().severed_walls(), reach).len();
    row.outcome = if !row.violations.is_empty() {
        Outcome::RuleViolated
    } else if row.uncut_walls > 0 {
        Outcome::WallsUncut
    } else if row.unconverged > 0 {
        Outcome::PhysicsUnconverged
    } else if !plan.problems.is_empty() {
        Outcome::Problems
    } else {
        Outcome::Ok
    };
    Ok(())
}

/// The plan as a machine with the error budget's errors cuts it: each cut's position moved
/// by a normal draw of the positioning error (both axes) and its knife angle by one of the
/// angle error, from `seed` (the same run, the same errors).
pub fn with_machine_error(plan: &Plan, model: &planner::budget::ErrorModel, seed: u64) -> Plan {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6d61_6368_696e_6521);
    let mut out = plan.clone();
    for c in &mut out.cuts {
        let (dx, dy, da): (f64, f64, f64) = (
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        );
        c.x_mm += dx * model.position_sigma_mm;
        c.y_mm += dy * model.position_sigma_mm;
        c.knife_deg += (da * model.angle_sigma_rad).to_degrees();
    }
    out
}

/// A digest of the plan's cuts (FNV-1a over each cut's wall, position to a micrometre and
/// knife angle to a hundredth of a degree, in cutting order): two plans with the same
/// digest cut the same.
pub fn plan_digest(plan: &Plan) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for c in &plan.cuts {
        let key = format!(
            "{} {} {} {};",
            c.wall,
            (c.x_mm * 1000.0).round() as i64,
            (c.y_mm * 1000.0).round() as i64,
            (c.knife_deg * 100.0).round() as i64
        );
        for b in key.bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}
