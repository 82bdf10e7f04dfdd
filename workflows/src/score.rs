//! `score`: every cut of a plan simulated, in cutting order, on a physical model of the
//! block; the worst listed, every one written as CSV, one drawn.

use crate::error::{load_block, read_text, refuse, write_file};
use crate::progress::{Progress, Step};
use crate::settings::HoldDownRequest;
use crate::{Error, Result};
use physics::scorer::{
    compare, compare_far_field, compare_held, Agreement, CutScore, PhysicsScorer, PlungeAt,
    PlungeModel,
};
use planner::plan::Plan;
use scenes::geom::Vec2;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What to score.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScoreRequest {
    /// The block map the plan was made on.
    pub block: PathBuf,
    pub plan: PathBuf,
    /// How many of the worst cuts to list.
    pub worst: usize,
    pub model: PlungeModel,
    /// Also run this many cuts (spread over the plan) on the fast model against the rapier
    /// patch, against rapier on the hold-down (the same region) and against twice the
    /// rings, and report how far apart they are.
    pub compare: usize,
    pub hold_down: HoldDownRequest,
    /// Every cut's result as CSV.
    pub csv: Option<PathBuf>,
    /// Each cut on the intact block (default: on the block as the earlier plunges left it).
    pub independent: bool,
    /// One plunge drawn on the fast model (.svg or .png): the worst, or `picture_cut`.
    pub picture: Option<PathBuf>,
    /// The cut (number in cutting order, from 1) to draw.
    pub picture_cut: Option<usize>,
}

impl Default for ScoreRequest {
    fn default() -> Self {
        ScoreRequest {
            block: PathBuf::from("block.json"),
            plan: PathBuf::from("plan.json"),
            worst: 10,
            model: PlungeModel::Fast,
            compare: 0,
            hold_down: HoldDownRequest::default(),
            csv: None,
            independent: false,
            picture: None,
            picture_cut: None,
        }
    }
}

/// A cut among the worst.
#[derive(Clone, Debug, Serialize)]
pub struct WorstCut {
    pub cut: usize,
    #[serde(flatten)]
    pub score: CutScore,
}

/// How the plan's cuts fared.
#[derive(Clone, Debug, Serialize)]
pub struct ScoreReport {
    pub model: PlungeModel,
    pub cuts: usize,
    pub simulated: usize,
    pub unconverged: usize,
    /// Cuts the fast model handed to rapier on the hold-down (past the plastic moment, or
    /// sliding under the hold-down).
    pub escalated: usize,
    /// Cuts that could not be simulated: (cut number, why).
    pub failed: Vec<(usize, String)>,
    pub mean_damage: f64,
    pub max_damage: f64,
    pub seconds: f64,
    pub cuts_per_second: f64,
    pub worst: Vec<WorstCut>,
    pub hold_down: Option<physics::fast::HoldDown>,
    pub agreement: Option<Vec<Agreement>>,
    /// Walls that cuts left bent past yield (rapier's hinges): in cutting order, each
    /// carried into the later plunges' models unless they were simulated independently.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set_walls: Vec<SetWall>,
    /// Bonds that cuts opened (a piece of the cut wall torn from its node: utilisation
    /// ≥ 1). The piece belongs to a severed wall, which the later plunges' models leave
    /// out already; it is listed for the operator, who sees it on the part's edge.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub opened_bonds: Vec<OpenedBond>,
    /// Whether each cut was simulated on the intact block (no severed walls, no set).
    pub independent: bool,
    /// Every simulated cut: (cut number, score), in cutting order.
    #[serde(skip)]
    pub scored: Vec<(usize, CutScore)>,
    #[serde(skip)]
    plan_file: PathBuf,
}

/// A wall a cut left bent past yield.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SetWall {
    /// The cut's number (from 1).
    pub cut: usize,
    pub wall: usize,
    /// Its largest permanent hinge angle, radians.
    pub hinge_rad: f64,
}

/// A bond a cut opened.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OpenedBond {
    /// The cut's number (from 1).
    pub cut: usize,
    pub wall: usize,
    /// The block node the piece was bonded to.
    pub node: usize,
    pub utilisation: f64,
}

/// Refuses a plan that was not made on this block: a cut naming a wall the block lacks,
/// or a cut point off its wall (a plan made on a scanned map, scored on the true block).
pub fn check_plan_on_block(
    plan: &Plan,
    plan_file: &Path,
    block: &Block,
    block_file: &Path,
) -> Result<()> {
    for (i, c) in plan.cuts.iter().enumerate() {
        let Some(w) = block.walls.get(c.wall) else {
            refuse!(
                "{}: cut {} names wall {}, but {} has {} walls: was the plan made on this block?",
                plan_file.display(),
                i + 1,
                c.wall,
                block_file.display(),
                block.walls.len()
            );
        };
        let on_wall = w
            .points
            .windows(2)
            .map(|s| scenes::geom::point_segment_distance(Vec2::new(c.x_mm, c.y_mm), s[0], s[1]).0)
            .fold(f64::INFINITY, f64::min);
        if on_wall > 0.01 {
            refuse!(
                "{}: cut {} at ({:.3}, {:.3}) is {on_wall:.3} mm from wall {} of {}: was the plan made on this block (a scanned map, or the true one)?",
                plan_file.display(),
                i + 1,
                c.x_mm,
                c.y_mm,
                c.wall,
                block_file.display()
            );
        }
    }
    Ok(())
}

/// Scores every cut of the plan.
pub fn score(r: &ScoreRequest, progress: &dyn Progress) -> Result<ScoreReport> {
    let block = load_block(&r.block)?;
    let plan = Plan::load(&r.plan)?;
    let settings = planner::Settings::from(&plan.settings);
    check_plan_on_block(&plan, &r.plan, &block, &r.block)?;
    if let Some(n) = r.picture_cut {
        if n == 0 || n > plan.cuts.len() {
            refuse!(
                "--picture-cut {n}: the plan has cuts 1 to {}",
                plan.cuts.len()
            );
        }
    }
    if r.picture.is_some() && plan.cuts.is_empty() {
        refuse!("{}: the plan has no cuts to draw", r.plan.display());
    }
    let scorer = r.hold_down.scorer(&block, settings.knife())?;
    let plunges: Vec<PlungeAt> = crate::physics_scorer::plunges_of(&plan);
    let step = Step::new(progress, "simulating plunges", Some(plan.cuts.len() as u64));
    let t = std::time::Instant::now();
    let done = scorer
        .simulate_in_order(
            &plunges,
            r.model,
            r.independent,
            &|n, total| step.set((n * plunges.len() / total.max(1)) as u64),
            &|| progress.cancelled(),
        )
        .ok_or_else(|| Error::Cancelled {
            what: "scoring the plan".into(),
        })?;
    drop(step);
    let seconds = t.elapsed().as_secs_f64();
    let mut scored: Vec<(usize, CutScore)> = Vec::new();
    let mut failed: Vec<(usize, String)> = Vec::new();
    for (k, (c, d)) in plan.cuts.iter().zip(done).enumerate() {
        let i = d.plunge + 1;
        // A wall cut twice (at both ends, by two relocations): in order, the second
        // plunge meets it severed, and the model leaves severed walls out.
        let earlier = (!r.independent)
            .then(|| plan.cuts[..k].iter().position(|e| e.wall == c.wall))
            .flatten();
        match d.walls.into_iter().find(|s| s.wall == c.wall) {
            Some(s) => scored.push((i, s)),
            None => failed.push((
                i,
                d.unmodelled
                    .into_iter()
                    .find(|u| u.0 == c.wall)
                    .map(|u| u.1)
                    .unwrap_or_else(|| match earlier {
                        Some(e) => format!(
                            "wall {} was severed by cut {} before; the model leaves a severed wall out (the piece still on this cut's node is not modelled)",
                            c.wall,
                            e + 1
                        ),
                        None => format!("the blade does not cross wall {}", c.wall),
                    }),
            )),
        }
    }
    let unconverged = scored.iter().filter(|(_, s)| !s.result.converged).count();
    let escalated = scored.iter().filter(|(_, s)| s.escalated.is_some()).count();
    let finite: Vec<f64> = scored
        .iter()
        .map(|(_, s)| s.damage)
        .filter(|d| d.is_finite())
        .collect();
    let mut order: Vec<usize> = (0..scored.len()).collect();
    order.sort_by(|&x, &y| {
        let (dx, dy) = (scored[x].1.damage, scored[y].1.damage);
        // Unconverged first (they need a look), then by damage.
        dy.is_nan()
            .cmp(&dx.is_nan())
            .then(dy.partial_cmp(&dx).unwrap_or(std::cmp::Ordering::Equal))
    });
    if let Some(path) = &r.picture {
        let pick = r
            .picture_cut
            .unwrap_or_else(|| order.first().map_or(1, |&k| scored[k].0));
        draw_plunge(&scorer, &plan, pick, &block, !r.independent, path)?;
    }
    if let Some(p) = &r.csv {
        write_file(p, scores_csv(&scored)?)?;
    }
    let agreement = (r.compare > 0 && !plan.cuts.is_empty()).then(|| {
        let n = r.compare.min(plan.cuts.len());
        let sample: Vec<(usize, Vec2, f64)> = (0..n)
            .map(|k| {
                let c = &plan.cuts[k * plan.cuts.len() / n];
                (c.wall, Vec2::new(c.x_mm, c.y_mm), c.knife_deg.to_radians())
            })
            .collect();
        let _step = Step::new(
            progress,
            &format!("comparing the fast model with the rapier patch, with rapier on the hold-down and with twice the rings on {n} cuts"),
            None,
        );
        vec![
            compare(&scorer, &sample),
            compare_held(&scorer, &sample),
            compare_far_field(&scorer, &sample),
        ]
    });
    Ok(ScoreReport {
        model: r.model,
        cuts: plan.cuts.len(),
        simulated: scored.len(),
        unconverged,
        escalated,
        failed,
        mean_damage: finite.iter().sum::<f64>() / finite.len().max(1) as f64,
        max_damage: finite.iter().copied().fold(0.0, f64::max),
        seconds,
        cuts_per_second: scored.len() as f64 / seconds.max(1e-9),
        worst: order
            .iter()
            .take(r.worst)
            .map(|&k| WorstCut {
                cut: scored[k].0,
                score: scored[k].1.clone(),
            })
            .collect(),
        hold_down: if matches!(r.model, PlungeModel::Fast | PlungeModel::Held) {
            scorer.fast.hold_down.clone()
        } else {
            None
        },
        agreement,
        set_walls: scored
            .iter()
            .flat_map(|(cut, s)| {
                s.result.set_walls.iter().map(|&(wall, hinge_rad)| SetWall {
                    cut: *cut,
                    wall,
                    hinge_rad,
                })
            })
            .collect(),
        opened_bonds: scored
            .iter()
            .flat_map(|(cut, s)| {
                s.result
                    .node_loads
                    .iter()
                    .filter(|n| n.utilisation >= 1.0)
                    .map(|n| OpenedBond {
                        cut: *cut,
                        wall: s.wall,
                        node: n.node,
                        utilisation: n.utilisation,
                    })
            })
            .collect(),
        independent: r.independent,
        scored,
        plan_file: r.plan.clone(),
    })
}

/// Draws cut `pick` (from 1) on the fast model: the walls around it at rest and
/// displaced, magnified, and the blade.
fn draw_plunge(
    scorer: &PhysicsScorer,
    plan: &Plan,
    pick: usize,
    block: &Block,
    in_order: bool,
    path: &Path,
) -> Result<()> {
    let c = &plan.cuts[pick - 1];
    let severed: std::collections::BTreeSet<usize> = if in_order {
        plan.cuts[..pick - 1].iter().map(|c| c.wall).collect()
    } else {
        Default::default()
    };
    let at = Vec2::new(c.x_mm, c.y_mm);
    let knife = c.knife_deg.to_radians();
    let (s, sur, fp) = scorer
        .simulate_fast_with(c.wall, at, knife, &severed, &scorer.fast)
        .map_err(|e| Error::Request(format!("cut {pick}: {e}")))?;
    let magnify = (2.0 / s.result.peak_deflection_mm.max(1e-6))
        .clamp(1.0, 1000.0)
        .round();
    let segments = fp.segments_near(&sur, at, 3.0 * block.cell_mm, magnify);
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
    render::plunge_layer(
        &mut pic,
        &segments,
        scorer.knife.footprint(at, knife),
        magnify,
    );
    pic.save(path, 20.0)?;
    Ok(())
}

/// The header of the scores CSV; [`read_damage`] reads the `cut` and `damage` columns back.
const CSV_HEADER: &str = "cut,wall,x_mm,y_mm,knife_deg,damage,converged,peak_deflection_mm,residual_deflection_mm,node_a,node_a_force_n,node_a_moment_n_mm,node_b,node_b_force_n,node_b_moment_n_mm,collateral_n,energy_mj";

/// Every scored cut as CSV.
pub fn scores_csv(scored: &[(usize, CutScore)]) -> Result<String> {
    let header: Vec<&str> = CSV_HEADER.split(',').collect();
    crate::table::csv_text(
        &header,
        scored.iter().map(|(i, s)| {
            let r = &s.result;
            vec![
                i.to_string(),
                s.wall.to_string(),
                format!("{:.4}", s.x_mm),
                format!("{:.4}", s.y_mm),
                format!("{:.2}", s.knife_deg),
                format!("{:.5}", s.damage),
                r.converged.to_string(),
                format!("{:.5}", r.peak_deflection_mm),
                format!("{:.5}", r.residual_deflection_mm),
                r.node_loads[0].node.to_string(),
                format!("{:.5}", r.node_loads[0].force_n),
                format!("{:.5}", r.node_loads[0].moment_n_mm),
                r.node_loads[1].node.to_string(),
                format!("{:.5}", r.node_loads[1].force_n),
                format!("{:.5}", r.node_loads[1].moment_n_mm),
                format!("{:.5}", r.max_collateral_n()),
                format!("{:.6}", r.energy_mj),
            ]
        }),
    )
}

/// The damage column of a scores CSV ([`scores_csv`]): (cut, damage) where simulated.
pub fn read_damage(path: &Path) -> Result<Vec<(usize, f64)>> {
    let text = read_text(path, "cannot read the scores")?;
    let bad = |message: String| Error::Content {
        path: path.to_path_buf(),
        message,
    };
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader
        .headers()
        .map_err(|e| bad(format!("not a CSV table: {e}")))?
        .clone();
    let col = |name: &str| {
        header.iter().position(|h| h.trim() == name).ok_or_else(|| {
            bad(format!(
                "no {name:?} column (expected the CSV of `honeycut score --csv`)"
            ))
        })
    };
    let (c_cut, c_damage) = (col("cut")?, col("damage")?);
    let mut out = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let f = record.map_err(|e| bad(format!("line {line}: {e}")))?;
        let cut = f
            .get(c_cut)
            .and_then(|v| v.trim().parse::<usize>().ok())
            .ok_or_else(|| bad(format!("line {line}: no cut number")))?;
        if let Some(d) = f.get(c_damage).and_then(|v| v.trim().parse::<f64>().ok()) {
            if d.is_finite() {
                out.push((cut, d));
            }
        }
    }
    Ok(out)
}

/// The first few of a list, and how many more `--json` gives.
fn first_of(items: impl Iterator<Item = String>) -> String {
    const SHOWN: usize = 6;
    let all: Vec<String> = items.collect();
    let mut t = all[..all.len().min(SHOWN)].join(", ");
    if all.len() > SHOWN {
        let _ = write!(t, " and {} more (--json lists them all)", all.len() - SHOWN);
    }
    t
}

impl std::fmt::Display for ScoreReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let model = match self.model {
            PlungeModel::Fast => "fast",
            PlungeModel::Local => "local",
            PlungeModel::Patch => "patch",
            PlungeModel::Held => "held rapier",
        };
        let mut t = format!(
            "scored {} cuts of {} on the {} model in {:.1} s ({:.0} cuts/s): mean damage {:.3}, worst {:.3}; {} did not converge, {} could not be simulated\n",
            self.simulated, self.plan_file.display(), model, self.seconds, self.cuts_per_second, self.mean_damage, self.max_damage, self.unconverged, self.failed.len()
        );
        for (i, e) in &self.failed {
            let _ = writeln!(t, "  cut {i}: {e}");
        }
        if self.escalated > 0 {
            let _ = writeln!(
                t,
                "  {} handed by the fast model to rapier on the hold-down (past the plastic moment, or sliding under the hold-down)",
                self.escalated
            );
        }
        if !self.set_walls.is_empty() {
            let cuts: std::collections::BTreeSet<usize> =
                self.set_walls.iter().map(|s| s.cut).collect();
            let _ = writeln!(
                t,
                "  {} walls left bent past yield by {} cuts ({}): {}",
                self.set_walls.len(),
                cuts.len(),
                if self.independent {
                    "each cut simulated on the intact block: not carried"
                } else {
                    "each carried, in its new shape, into the later plunges' models"
                },
                first_of(
                    self.set_walls
                        .iter()
                        .map(|s| format!("cut {} wall {} ({:.4} rad)", s.cut, s.wall, s.hinge_rad))
                )
            );
        }
        if !self.opened_bonds.is_empty() {
            let _ = writeln!(
                t,
                "  {} bonds opened (the cut wall's piece torn from its node): {}",
                self.opened_bonds.len(),
                first_of(self.opened_bonds.iter().map(|b| format!(
                    "cut {} wall {} at node {} ({:.2})",
                    b.cut, b.wall, b.node, b.utilisation
                )))
            );
        }
        if !self.worst.is_empty() {
            let _ = writeln!(
                t,
                "{}",
                if self.model == PlungeModel::Fast {
                    "  worst cuts (damage = bond utilisation + overload past the plastic moment + collateral/1 N):"
                } else {
                    "  worst cuts (damage = bond utilisation + set/0.1 mm + collateral/1 N):"
                }
            );
            for w in &self.worst {
                let s = &w.score;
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
        for g in self.agreement.iter().flatten() {
            let _ = writeln!(
                t,
                "  {} over {} cuts ({} both converged): peak deflection median {:.1} % (worst {:.1} %), node load median {:.1} % (worst {:.1} %); {:.0} % of cuts within 10 % on both; {:.2} s a cut for the reference",
                g.models, g.cuts, g.compared, 100.0 * g.deflection_median, 100.0 * g.deflection_worst,
                100.0 * g.node_load_median, 100.0 * g.node_load_worst, 100.0 * g.within_10_percent,
                g.reference_seconds_per_cut
            );
        }
        f.write_str(&t)
    }
}
