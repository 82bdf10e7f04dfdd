//! `simulate`: a program on the machine twin (cycle time, plunges), optionally through the
//! job runner against a block (its walls severed, recorded) and with every executed
//! plunge simulated on the physics.

use crate::error::read_text;
use crate::input::Input;
use crate::machine::{record_twin_run, RecordRequest, Recording};
use crate::progress::{Progress, Step};
use crate::settings::{HoldDownRequest, SettingsSource};
use crate::{Error, Result};
use physics::scorer::{PlungeAt, PlungeModel};
use scenes::geom::Vec2;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What to simulate.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulateRequest {
    pub gcode: PathBuf,
    /// A plan to compare the plunges with (its knife is the twin's).
    pub plan: Option<Input<planner::plan::Plan>>,
    /// The machine section of these settings (and the knife, without a plan).
    pub settings: SettingsSource,
    /// The block being cut (its walls severed by the plunges; drawn in the recording).
    pub block: Option<Input<Block>>,
    /// Damage scores to add to the recording (`score`'s CSV).
    pub scores: Option<PathBuf>,
    pub record: RecordRequest,
    /// The hold-down the physics simulates each executed plunge on (with a block).
    pub hold_down: HoldDownRequest,
}

/// The physics of a run's plunges, as executed, in order (with a block).
#[derive(Clone, Debug, Serialize)]
pub struct PlungePhysics {
    pub walls_simulated: usize,
    pub walls_unmodelled: usize,
    /// Walls the plunges left bent past yield (rapier, where the fast model handed a cut
    /// over), each carried into the later plunges' models in its new shape.
    pub walls_set: usize,
    pub unconverged: usize,
    pub mean_damage: f64,
    pub max_damage: f64,
    /// The worst plunges: (plunge number from 1, wall, damage).
    pub worst: Vec<(usize, usize, f64)>,
    pub seconds: f64,
    /// Each plunge in order: the walls it severed and its worst damage (NaN when no wall
    /// it met converged) — what the console colours the cuts by.
    #[serde(skip)]
    pub per_plunge: Vec<(Vec<usize>, f64)>,
}

/// What the twin did.
#[derive(Clone, Debug, Serialize)]
pub struct SimulateReport {
    pub moves: usize,
    pub plunges: usize,
    pub cycle_time_s: f64,
    pub xy_travel_mm: f64,
    pub rotation_deg: f64,
    pub speed_up: f64,
    pub worst_plunge_error_mm: Option<f64>,
    pub recorded_cuts: Option<usize>,
    /// Walls the recorded run's plunges severed (with a block).
    pub severed_walls: Option<usize>,
    /// Walls of the block that the plan's as-cut outline crosses and no plunge severed
    /// (with a block and a plan): 0 when the part comes free.
    pub uncut_walls: Option<usize>,
    pub recording: Option<PathBuf>,
    /// Each executed plunge simulated on the block as the plunges before it left it.
    pub physics: Option<PlungePhysics>,
    /// The twin's run itself (every move timed, every plunge): the console animates it.
    #[serde(skip)]
    pub run: twin::Run,
    #[serde(skip)]
    gcode: PathBuf,
}

/// Each executed plunge applied to the block in order on the fast model.
fn plunge_physics(
    block: &Block,
    knife: scenes::machine::Knife,
    hold_down: &HoldDownRequest,
    run: &twin::Run,
    progress: &dyn Progress,
) -> Result<PlungePhysics> {
    let scorer = hold_down.scorer(block, knife)?;
    let plunges: Vec<PlungeAt> = run
        .plunges
        .iter()
        .map(|p| PlungeAt {
            at: p.knife_in_block,
            knife_rad: p.a_deg.to_radians(),
        })
        .collect();
    let step = Step::new(
        progress,
        "simulating the plunges on the block (fast model)",
        Some(plunges.len() as u64),
    );
    let t = std::time::Instant::now();
    let done = scorer
        .simulate_in_order(
            &plunges,
            PlungeModel::Fast,
            false,
            &|n, total| step.set((n * plunges.len() / total.max(1)) as u64),
            &|| progress.cancelled(),
        )
        .ok_or_else(|| Error::Cancelled {
            what: "simulating the plunges".into(),
        })?;
    drop(step);
    let per_plunge = done
        .iter()
        .map(|d| (d.walls.iter().map(|w| w.wall).collect(), d.damage()))
        .collect();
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
        walls_set: done
            .iter()
            .flat_map(|d| &d.walls)
            .map(|w| w.result.set_walls.len())
            .sum(),
        unconverged,
        mean_damage: finite.iter().sum::<f64>() / finite.len().max(1) as f64,
        max_damage: finite.iter().copied().fold(0.0, f64::max),
        worst: all
            .into_iter()
            .filter(|x| x.2.is_finite())
            .take(3)
            .collect(),
        seconds: t.elapsed().as_secs_f64(),
        per_plunge,
    })
}

/// Runs the program on the twin.
pub fn simulate(r: &SimulateRequest, progress: &dyn Progress) -> Result<SimulateReport> {
    let settings = r.settings.load()?;
    let text = read_text(&r.gcode, "cannot read")?;
    let motion = twin::MotionSettings::for_machine(&settings.machine);
    let t = std::time::Instant::now();
    let run = twin::run(&text, &motion, &settings.machine).map_err(|e| Error::Content {
        path: r.gcode.clone(),
        message: e.to_string(),
    })?;
    let wall_s = t.elapsed().as_secs_f64();
    let plan = r.plan.as_ref().map(Input::plan).transpose()?;
    let mut worst = None;
    if let (Some(p), Some(plan)) = (&r.plan, &plan) {
        if plan.cuts.len() != run.plunges.len() {
            crate::error::refuse!(
                "{} has {} cuts but the program plunges {} times",
                p.path().display(),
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
    let knife = plan
        .as_ref()
        .map_or(settings.knife(), |p| p.settings.cut.knife());
    let block = r.block.as_ref().map(Input::block).transpose()?;
    let mut journal = r.gcode.clone().into_os_string();
    journal.push(".sim-journal.json");
    let recorded = record_twin_run(
        Recording {
            gcode: &r.gcode,
            text: &text,
            machine: &settings.machine,
            knife,
            block: block.as_deref().cloned(),
            plan: plan.as_deref(),
            scores: r.scores.as_deref(),
            journal: Path::new(&journal),
        },
        &r.record,
        progress,
    )?;
    let uncut = match (&block, &plan, &recorded) {
        (Some(b), Some(p), Some((_, severed))) => Some(
            scenes::index::WallIndex::new(b)
                .walls_crossed_by_rings(&p.as_cut.outlines)
                .difference(severed)
                .count(),
        ),
        _ => None,
    };
    let physics = match &block {
        Some(b) => Some(plunge_physics(b, knife, &r.hold_down, &run, progress)?),
        None => None,
    };
    Ok(SimulateReport {
        physics,
        recorded_cuts: recorded.as_ref().map(|r| r.0),
        severed_walls: recorded
            .as_ref()
            .filter(|_| r.block.is_some())
            .map(|r| r.1.len()),
        uncut_walls: uncut,
        recording: recorded.as_ref().and(r.record.save.clone()),
        moves: run.moves.len(),
        plunges: run.plunges.len(),
        cycle_time_s: run.cycle_time_s,
        xy_travel_mm: run.xy_travel_mm,
        rotation_deg: run.rotation_deg,
        speed_up: run.cycle_time_s / wall_s.max(1e-9),
        worst_plunge_error_mm: worst,
        run,
        gcode: r.gcode.clone(),
    })
}

impl std::fmt::Display for SimulateReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "ran {} on the machine twin: {} moves, {} plunges, cycle time {:.1} s ({:.0}× faster than real time)\n  head travel {:.0} mm, rotation {:.0}°",
            self.gcode.display(),
            self.moves,
            self.plunges,
            self.cycle_time_s,
            self.speed_up,
            self.xy_travel_mm,
            self.rotation_deg
        )?;
        if let Some(w) = self.worst_plunge_error_mm {
            writeln!(f, "  every plunge within {w:.4} mm of its planned cut")?;
        }
        if let (Some(n), Some(p)) = (self.recorded_cuts, &self.recording) {
            let mut severed = self
                .severed_walls
                .map(|s| format!(", {s} walls severed"))
                .unwrap_or_default();
            if let Some(u) = self.uncut_walls {
                severed += &if u == 0 {
                    " (every wall the as-cut outline crosses)".to_string()
                } else {
                    format!(" ({u} wall(s) the as-cut outline crosses left uncut)")
                };
            }
            writeln!(
                f,
                "  recorded {n} cuts through the job runner{severed} to {} (view: rerun {})",
                p.display(),
                p.display()
            )?;
        }
        if let Some(ph) = &self.physics {
            writeln!(
                f,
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
            )?;
            if ph.walls_set > 0 {
                writeln!(
                    f,
                    "  {} walls left bent past yield, each carried in its new shape into the later plunges",
                    ph.walls_set
                )?;
            }
        }
        Ok(())
    }
}
