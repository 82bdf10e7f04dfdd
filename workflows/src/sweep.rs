//! `sweep`: a setting tuned from evidence. For each value of one setting, the same study
//! (the same blocks: every value meets the same seeds) is run with that value, and the
//! measures that matter are set side by side — the clean and came-free shares with their
//! intervals, failed runs, problem points, double-wall cuts, the plans' risk, damage,
//! cycle time — as a table and a plot per measure. When every value gives the same plans
//! the sweep says the setting never took effect and recommends nothing; otherwise it
//! compares the values run by run (paired: the same block at every value) and recommends
//! only on differences whose 95 % interval excludes zero, naming the order of the measures
//! it chose by and the trade-offs that order made.

use crate::error::{refuse, write_file};
use crate::progress::Progress;
use crate::validate::{validate, OutcomeClass, Rate, RunRow, StudyReport, StudyRequest};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A sweep of one setting over values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepRequest {
    /// The study each value runs (its `out` is the sweep's folder).
    pub study: StudyRequest,
    /// The setting swept, `section.key` (e.g. `cut.knife_angle_limit_deg`).
    pub setting: String,
    pub values: Vec<f64>,
    /// A second setting swept against the first (every pair of values: a grid).
    pub second: Option<(String, Vec<f64>)>,
}

impl Default for SweepRequest {
    fn default() -> Self {
        SweepRequest {
            study: StudyRequest::default(),
            setting: "cut.knife_angle_limit_deg".into(),
            values: vec![10.0, 20.0, 30.0],
            second: None,
        }
    }
}

/// `KEY=A:B:STEP` (from A to B inclusive) or `KEY=V1,V2,…` into the key and its values.
pub fn parse_sweep(spec: &str) -> Result<(String, Vec<f64>)> {
    let bad = |why: &str| Error::Request(format!("--set {spec}: {why}"));
    let (key, range) = spec
        .split_once('=')
        .ok_or_else(|| bad("write it as section.key=FROM:TO:STEP or section.key=V1,V2,…"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(&format!("{v:?} is not a number")))
    };
    let values: Vec<f64> = if range.contains(':') {
        let parts: Vec<&str> = range.split(':').collect();
        let [from, to, step] = parts[..] else {
            return Err(bad("a range is FROM:TO:STEP"));
        };
        let (from, to, step) = (num(from)?, num(to)?, num(step)?);
        if step <= 0.0 {
            return Err(bad("the step must be positive"));
        }
        if to < from {
            return Err(bad("the range is reversed (TO is below FROM)"));
        }
        let n = ((to - from) / step + 1e-9).floor() as usize + 1;
        if n > 1000 {
            return Err(bad(&format!("{n} values: sweep at most 1000")));
        }
        (0..n).map(|i| from + step * i as f64).collect()
    } else {
        range.split(',').map(num).collect::<Result<_>>()?
    };
    if values.is_empty() {
        return Err(bad("no values"));
    }
    Ok((key.trim().to_string(), values))
}

/// One value's figures.
#[derive(Clone, Debug, Serialize)]
pub struct SweepPoint {
    pub value: f64,
    /// The second setting's value (in a grid).
    pub second_value: Option<f64>,
    pub runs: usize,
    pub clean: Rate,
    pub came_free: Rate,
    pub failed: usize,
    /// Runs that left problem points.
    pub runs_with_problems: usize,
    pub mean_problem_points: f64,
    pub mean_double_wall_cuts: f64,
    /// Runs whose plan the Monte Carlo calls a go.
    pub go: Option<Rate>,
    pub mean_job_risk: f64,
    pub mean_worst_damage: f64,
    pub worst_damage: f64,
    pub mean_cycle_time_s: f64,
    pub summary_file: Option<PathBuf>,
}

/// A measure of a run: its name and how to read it from the row.
type RowMeasure = (&'static str, fn(&RunRow) -> f64);

/// The measures a recommendation compares, in the order it chooses by (all lower is
/// better), each per run.
const MEASURES: [RowMeasure; 4] = [
    ("failed runs", |r| {
        f64::from(u8::from(r.class == OutcomeClass::Failed))
    }),
    ("problem points", |r| {
        r.problems.values().sum::<usize>() as f64
    }),
    ("job risk", |r| {
        r.risk.as_ref().map_or(f64::NAN, |k| k.job_risk)
    }),
    ("worst damage", |r| r.max_damage),
];

/// A paired difference between two values on one measure: the mean over the runs both
/// have of (a − b), and its 95 % interval (Student's t).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Difference {
    pub mean: f64,
    pub interval_95: [f64; 2],
    pub runs: usize,
}

impl Difference {
    /// Whether the interval excludes zero.
    pub fn resolved(&self) -> bool {
        self.runs >= 2 && (self.interval_95[0] > 0.0 || self.interval_95[1] < 0.0)
    }
}

/// The paired difference of `measure` between the runs `a` and `b` (matched by index).
pub fn paired(a: &[RunRow], b: &[RunRow], measure: fn(&RunRow) -> f64) -> Difference {
    let by_index: std::collections::BTreeMap<usize, &RunRow> =
        b.iter().map(|r| (r.index, r)).collect();
    let d: Vec<f64> = a
        .iter()
        .filter_map(|x| by_index.get(&x.index).map(|y| measure(x) - measure(y)))
        .filter(|v| v.is_finite())
        .collect();
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n.max(1) as f64;
    if n < 2 {
        return Difference {
            mean,
            interval_95: [f64::NEG_INFINITY, f64::INFINITY],
            runs: n,
        };
    }
    let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = student_t95(n - 1) * (var / n as f64).sqrt();
    Difference {
        mean,
        interval_95: [mean - half, mean + half],
        runs: n,
    }
}

/// The two-sided 95 % quantile of Student's t with `dof` degrees of freedom (tabulated to
/// 30, then the normal's 1.96 plus the first term of its expansion).
fn student_t95(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::INFINITY,
        1..=30 => T[dof - 1],
        _ => 1.959_964 + 2.37 / dof as f64,
    }
}

/// The sweep's table, plots and recommendation.
#[derive(Clone, Debug, Serialize)]
pub struct SweepReport {
    pub setting: String,
    pub second_setting: Option<String>,
    pub points: Vec<SweepPoint>,
    /// Every value gave the same plans on every block: the setting never took effect.
    pub no_effect: bool,
    /// The value recommended (and the second setting's, in a grid): only when the
    /// comparison resolved one value as better than every other.
    pub recommended: Option<f64>,
    pub recommended_second: Option<f64>,
    /// The values (pairs, in a grid) no other was resolved better than.
    pub not_worse: Vec<(f64, Option<f64>)>,
    /// The recommendation, or why there is none, in words with its evidence.
    pub recommendation: String,
    pub table_file: PathBuf,
    pub plots: Vec<PathBuf>,
}

fn point(value: f64, second_value: Option<f64>, s: &StudyReport, rows: &[RunRow]) -> SweepPoint {
    let mean = |f: &dyn Fn(&RunRow) -> f64| {
        let v: Vec<f64> = rows.iter().map(f).filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    SweepPoint {
        value,
        second_value,
        runs: s.runs,
        clean: s.clean.clone(),
        came_free: s.came_free.clone(),
        failed: s.failed,
        runs_with_problems: rows.iter().filter(|r| !r.problems.is_empty()).count(),
        mean_problem_points: mean(&|r| r.problems.values().sum::<usize>() as f64),
        mean_double_wall_cuts: mean(&|r| r.double_wall_cuts as f64),
        go: s.go.clone(),
        mean_job_risk: mean(&|r| r.risk.as_ref().map_or(f64::NAN, |k| k.job_risk)),
        mean_worst_damage: mean(&|r| r.max_damage),
        worst_damage: rows
            .iter()
            .map(|r| r.max_damage)
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max),
        mean_cycle_time_s: mean(&|r| r.cycle_time_s),
        summary_file: s.summary_file.clone(),
    }
}

/// Runs the sweep: one study a value, in `study.out/KEY=VALUE/`.
pub fn sweep(r: &SweepRequest, progress: &dyn Progress) -> Result<SweepReport> {
    if r.values.is_empty() {
        refuse!("no values to sweep");
    }
    if r.study.shard.is_some() {
        refuse!("a sweep runs whole studies: shard each value's study with `validate` instead");
    }
    // The setting must exist: checked once, before any run.
    crate::settings::SettingsSource {
        file: r.study.settings.file.clone(),
        set: [
            r.study.settings.set.clone(),
            vec![format!("{}={}", r.setting, r.values[0])],
        ]
        .concat(),
    }
    .load()?;
    let mut points = Vec::new();
    let mut runs: Vec<Vec<RunRow>> = Vec::new();
    let seconds: Vec<Option<f64>> = match &r.second {
        Some((_, vs)) if vs.is_empty() => refuse!("no values for the second setting"),
        Some((_, vs)) => vs.iter().map(|&v| Some(v)).collect(),
        None => vec![None],
    };
    for &v in &r.values {
        for &w in &seconds {
            let mut study = r.study.clone();
            study.settings.set.push(format!("{}={v}", r.setting));
            let mut folder = format!("{}={v}", r.setting);
            if let (Some((key, _)), Some(w)) = (&r.second, w) {
                study.settings.set.push(format!("{key}={w}"));
                folder += &format!(",{key}={w}");
            }
            study.out = r.study.out.join(folder);
            let report = validate(&study, progress)?;
            let rows = crate::validate::read_rows(&report.rows_file)?;
            points.push(point(v, w, &report, &rows));
            runs.push(rows);
        }
    }
    let second_key = r.second.as_ref().map(|s| s.0.clone());
    let choice = recommend(&r.setting, second_key.as_deref(), &points, &runs);
    std::fs::create_dir_all(&r.study.out).map_err(|source| Error::File {
        path: r.study.out.clone(),
        what: "cannot create the sweep folder",
        source,
    })?;
    let mut header = vec![r.setting.as_str()];
    header.extend(second_key.as_deref());
    header.extend([
        "runs",
        "clean",
        "clean_rate",
        "clean_lo",
        "clean_hi",
        "came_free",
        "came_free_rate",
        "came_free_lo",
        "came_free_hi",
        "failed",
        "runs_with_problems",
        "mean_problem_points",
        "mean_double_wall_cuts",
        "go_rate",
        "mean_job_risk",
        "mean_worst_damage",
        "worst_damage",
        "mean_cycle_time_s",
    ]);
    let csv = crate::table::csv_text(
        &header,
        points.iter().map(|p| {
            let mut row = vec![p.value.to_string()];
            row.extend(p.second_value.map(|w| w.to_string()));
            row.extend([
                p.runs.to_string(),
                p.clean.count.to_string(),
                format!("{:.4}", p.clean.rate),
                format!("{:.4}", p.clean.interval_95[0]),
                format!("{:.4}", p.clean.interval_95[1]),
                p.came_free.count.to_string(),
                format!("{:.4}", p.came_free.rate),
                format!("{:.4}", p.came_free.interval_95[0]),
                format!("{:.4}", p.came_free.interval_95[1]),
                p.failed.to_string(),
                p.runs_with_problems.to_string(),
                format!("{:.3}", p.mean_problem_points),
                format!("{:.3}", p.mean_double_wall_cuts),
                p.go.as_ref()
                    .map_or(String::new(), |g| format!("{:.4}", g.rate)),
                format!("{:.4}", p.mean_job_risk),
                format!("{:.4}", p.mean_worst_damage),
                format!("{:.4}", p.worst_damage),
                format!("{:.2}", p.mean_cycle_time_s),
            ]);
            row
        }),
    )?;
    let table_file = r.study.out.join("sweep.csv");
    write_file(&table_file, csv)?;
    type Measure<'f> = (&'f str, &'f str, &'f dyn Fn(&SweepPoint) -> f64);
    let success: Measure = ("clean", "#1a9641", &|p| 100.0 * p.clean.rate);
    let low: Measure = ("clean, 95 % interval, low", "#a6d96a", &|p| {
        100.0 * p.clean.interval_95[0]
    });
    let high: Measure = ("clean, 95 % interval, high", "#a6d96a", &|p| {
        100.0 * p.clean.interval_95[1]
    });
    let came_free: Measure = ("came free", "#2b83ba", &|p| 100.0 * p.came_free.rate);
    let problems: Measure = ("mean", "#d7191c", &|p| p.mean_problem_points);
    let job_risk: Measure = ("mean job risk", "#d7191c", &|p| 100.0 * p.mean_job_risk);
    let mean_worst: Measure = ("worst in a run, mean", "#fdae61", &|p| p.mean_worst_damage);
    let worst: Measure = ("worst of all runs", "#d7191c", &|p| p.worst_damage);
    let double: Measure = ("mean", "#2b83ba", &|p| p.mean_double_wall_cuts);
    let cycle: Measure = ("mean", "#5e3c99", &|p| p.mean_cycle_time_s);
    let grid = r.second.is_some();
    let plots: Vec<(&str, &str, Vec<Measure>)> = vec![
        (
            "outcomes",
            "% of runs",
            if grid {
                vec![success]
            } else {
                vec![success, low, high, came_free]
            },
        ),
        ("problem_points", "problem points a run", vec![problems]),
        (
            "damage",
            "damage",
            if grid {
                vec![mean_worst]
            } else {
                vec![mean_worst, worst]
            },
        ),
        ("double_walls", "double-wall cuts a run", vec![double]),
        ("cycle_time", "cycle time, s", vec![cycle]),
    ];
    let mut plots = plots;
    if points.iter().any(|p| p.go.is_some()) {
        plots.push(("job_risk", "job risk, % of trials", vec![job_risk]));
    }
    // In a grid, one line per value of the second setting.
    let (points_ref, key_ref, seconds_ref) = (&points, &second_key, &seconds);
    const COLOURS: [&str; 6] = [
        "#1a9641", "#2b83ba", "#d7191c", "#fdae61", "#5e3c99", "#a6d96a",
    ];
    /// A plot's lines: (label, colour, points).
    type Lines<'c> = Vec<(String, &'c str, Vec<(f64, f64)>)>;
    let plots: Vec<(&str, &str, Lines)> = plots
        .into_iter()
        .map(|(name, y, measures)| {
            let lines = measures
                .iter()
                .flat_map(|&(label, colour, f)| {
                    seconds_ref.iter().enumerate().map(move |(gi, &w)| {
                        let pts: Vec<(f64, f64)> = points_ref
                            .iter()
                            .filter(|p| p.second_value == w)
                            .map(|p| (p.value, f(p)))
                            .collect();
                        match (w, key_ref) {
                            (Some(w), Some(k)) => (
                                format!("{label}, {k} = {w}"),
                                COLOURS[gi % COLOURS.len()],
                                pts,
                            ),
                            _ => (label.to_string(), colour, pts),
                        }
                    })
                })
                .collect();
            (name, y, lines)
        })
        .collect();
    let mut written = Vec::new();
    for (name, y, lines) in plots {
        let s: Vec<render::plot::Series> = lines
            .iter()
            .map(|(l, c, p)| (l.as_str(), *c, p.clone()))
            .collect();
        let svg =
            render::plot::line_plot_svg(&format!("{y} against {}", r.setting), &r.setting, y, &s);
        let path = r.study.out.join(format!("sweep-{name}.svg"));
        write_file(&path, svg)?;
        written.push(path);
    }
    let report = SweepReport {
        setting: r.setting.clone(),
        second_setting: second_key.clone(),
        points,
        no_effect: choice.no_effect,
        recommended: choice.recommended.map(|v| v.0),
        recommended_second: choice.recommended.and_then(|v| v.1),
        not_worse: choice.not_worse,
        recommendation: choice.text,
        table_file,
        plots: written,
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::Request(e.to_string()))?;
    write_file(&r.study.out.join("sweep.json"), json + "\n")?;
    Ok(report)
}

/// What the comparison chose.
struct Choice {
    no_effect: bool,
    recommended: Option<(f64, Option<f64>)>,
    not_worse: Vec<(f64, Option<f64>)>,
    text: String,
}

/// Compares the values run by run. When every value gave the same plan on every block,
/// the setting never took effect: nothing is recommended. Otherwise the values are
/// narrowed measure by measure in the order of [`MEASURES`] (failed runs, problem points,
/// job risk, worst damage): at each, a value stays unless the best one there is resolved
/// better than it (the paired 95 % interval of the difference excludes zero). One value
/// left is recommended; several are named as not told apart. A value dropped for an
/// earlier measure that is resolved better than the survivors on a later one is named as
/// the trade-off the order made.
fn recommend(
    setting: &str,
    second: Option<&str>,
    points: &[SweepPoint],
    runs: &[Vec<RunRow>],
) -> Choice {
    let at = |k: usize| match (second, points[k].second_value) {
        (Some(key), Some(w)) => format!("{setting} = {}, {key} = {w}", points[k].value),
        _ => format!("{setting} = {}", points[k].value),
    };
    let key = |k: usize| (points[k].value, points[k].second_value);
    if points.is_empty() {
        return Choice {
            no_effect: false,
            recommended: None,
            not_worse: Vec::new(),
            text: "no values".into(),
        };
    }
    let digests = |rows: &[RunRow]| -> Vec<(usize, String)> {
        let mut v: Vec<(usize, String)> = rows
            .iter()
            .map(|r| (r.index, r.plan_digest.clone()))
            .collect();
        v.sort();
        v
    };
    let first = digests(&runs[0]);
    let planned = first.iter().any(|(_, d)| !d.is_empty());
    if planned && runs.iter().all(|r| digests(r) == first) {
        return Choice {
            no_effect: true,
            recommended: None,
            not_worse: Vec::new(),
            text: format!(
                "the setting never took effect on these blocks: every value gave the same plan on each of the {} blocks, so nothing is recommended (with 10 mm cells a knife-angle limit binds only where the blade is wider than about √3 × the cell edge, or on under-expanded core: sweep on such a core with --params)",
                first.len()
            ),
        };
    }
    let mut alive: Vec<usize> = (0..points.len()).collect();
    let mut dropped: Vec<(usize, usize, Difference)> = Vec::new();
    let mut because: Vec<String> = Vec::new();
    for (m, (name, measure)) in MEASURES.iter().enumerate() {
        let mean = |k: usize| {
            let v: Vec<f64> = runs[k]
                .iter()
                .map(measure)
                .filter(|x| x.is_finite())
                .collect();
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let Some(&best) = alive
            .iter()
            .filter(|&&k| mean(k).is_finite())
            .min_by(|&&a, &&b| mean(a).total_cmp(&mean(b)))
        else {
            continue;
        };
        let mut kept = Vec::new();
        for &k in &alive {
            let d = paired(&runs[k], &runs[best], *measure);
            if k != best && d.resolved() && d.mean > 0.0 {
                because.push(format!(
                    "{} has more {name} than {} ({:+.3} a run, 95 % {:+.3} to {:+.3}, {} runs)",
                    at(k),
                    at(best),
                    d.mean,
                    d.interval_95[0],
                    d.interval_95[1],
                    d.runs
                ));
                dropped.push((k, m, d));
            } else {
                kept.push(k);
            }
        }
        alive = kept;
    }
    // Trade-offs: a value dropped for one measure that is resolved better than every
    // survivor on a later one.
    let mut trade_offs = Vec::new();
    for &(k, m, _) in &dropped {
        for (name, measure) in MEASURES.iter().skip(m + 1) {
            let better: Vec<Difference> = alive
                .iter()
                .map(|&s| paired(&runs[k], &runs[s], *measure))
                .collect();
            if !better.is_empty() && better.iter().all(|d| d.resolved() && d.mean < 0.0) {
                trade_offs.push(format!(
                    "{} has less {name} ({:+.3} a run against {}) but was set aside for its {}",
                    at(k),
                    better[0].mean,
                    at(alive[0]),
                    MEASURES[m].0
                ));
            }
        }
    }
    let order = "compared run by run on the same blocks, by failed runs, then problem points, then job risk, then worst damage";
    let not_worse: Vec<(f64, Option<f64>)> = alive.iter().map(|&k| key(k)).collect();
    let mut text = if alive.len() == points.len() {
        format!(
            "no value was resolved better than another ({order}; {} runs a value): nothing is recommended — a longer study (more --seeds) may tell them apart",
            points[0].runs
        )
    } else if alive.len() == 1 {
        format!("{} ({order}): {}", at(alive[0]), because.join("; "))
    } else {
        let names: Vec<String> = alive.iter().map(|&k| at(k)).collect();
        format!(
            "not told apart: {} ({order}); set aside: {}",
            names.join("; "),
            because.join("; ")
        )
    };
    if !trade_offs.is_empty() {
        text += &format!("; trade-off: {}", trade_offs.join("; "));
    }
    Choice {
        no_effect: false,
        recommended: (alive.len() == 1).then(|| key(alive[0])),
        not_worse,
        text,
    }
}

impl std::fmt::Display for SweepReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = match &self.second_setting {
            Some(k) => format!(
                "{} and {k} over {} pair(s)",
                self.setting,
                self.points.len()
            ),
            None => format!("{} over {} value(s)", self.setting, self.points.len()),
        };
        writeln!(
            f,
            "sweep of {what}:\n  {:>10}  {:>5}  {:>15}  {:>9}  {:>6}  {:>8}  {:>7}  {:>6}  {:>8}  {:>8}  {:>8}",
            "value", "runs", "clean (95 %)", "came free", "failed", "problems", "double", "go", "damage", "worst", "cycle s"
        )?;
        for p in &self.points {
            let value = match p.second_value {
                Some(w) => format!("{}, {w}", p.value),
                None => p.value.to_string(),
            };
            writeln!(
                f,
                "  {:>10}  {:>5}  {:>5.1} ({:>3.0}–{:>3.0})  {:>7.1} %  {:>6}  {:>8.1}  {:>7.1}  {:>6}  {:>8.3}  {:>8.3}  {:>8.1}",
                value,
                p.runs,
                100.0 * p.clean.rate,
                100.0 * p.clean.interval_95[0],
                100.0 * p.clean.interval_95[1],
                100.0 * p.came_free.rate,
                p.failed,
                p.mean_problem_points,
                p.mean_double_wall_cuts,
                p.go
                    .as_ref()
                    .map_or("–".to_string(), |g| format!("{:.0} %", 100.0 * g.rate)),
                p.mean_worst_damage,
                p.worst_damage,
                p.mean_cycle_time_s
            )?;
        }
        writeln!(f, "  recommendation: {}", self.recommendation)?;
        writeln!(
            f,
            "  table {}, plots {}",
            self.table_file.display(),
            self.plots
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run's row with what a recommendation reads: its problem points, worst damage,
    /// job risk and plan.
    fn row(index: usize, problems: usize, damage: f64, digest: &str) -> RunRow {
        let outcome = if problems > 0 { "problems" } else { "ok" };
        let class = if problems > 0 {
            "came_free_flagged"
        } else {
            "clean"
        };
        serde_json::from_value(serde_json::json!({
            "study": "s", "index": index, "study_runs": 12, "core": "typical",
            "pattern": "p", "block_seed": index, "outcome": outcome, "class": class,
            "problems": if problems > 0 { serde_json::json!({"double_wall": problems}) } else { serde_json::json!({}) },
            "violations": [], "cuts": 100, "double_wall_cuts": problems,
            "max_deviation_mm": 1.0, "min_node_distance_mm": 0.7, "mean_node_distance_mm": 0.8,
            "mean_damage": damage, "max_damage": damage, "unconverged": 0, "uncut_walls": 0,
            "cycle_time_s": 60.0,
            "risk": {"trials": 200, "go": true, "job_risk": 0.01, "riskiest_cut": 0.005,
                     "cuts_over_limit": 0, "min_node_margin_mm": 0.2},
            "plan_digest": digest, "message": null, "reproduce": "honeycut validate"
        }))
        .expect("row")
    }

    fn at(value: f64, rows: &[RunRow]) -> SweepPoint {
        SweepPoint {
            value,
            second_value: None,
            runs: rows.len(),
            clean: Rate::of(rows.iter(), |r| r.class == OutcomeClass::Clean),
            came_free: Rate::of(rows.iter(), |r| r.class != OutcomeClass::Failed),
            failed: 0,
            runs_with_problems: 0,
            mean_problem_points: 0.0,
            mean_double_wall_cuts: 0.0,
            go: None,
            mean_job_risk: 0.0,
            mean_worst_damage: 0.0,
            worst_damage: 0.0,
            mean_cycle_time_s: 0.0,
            summary_file: None,
        }
    }

    #[test]
    fn a_sweep_recommends_only_what_its_intervals_resolve() {
        let n = 12;
        // The same plans at every value: no effect, nothing recommended.
        let same: Vec<RunRow> = (0..n).map(|i| row(i, 3, 0.1, &format!("d{i}"))).collect();
        let c = recommend(
            "k",
            None,
            &[at(0.0, &same), at(10.0, &same)],
            &[same.clone(), same.clone()],
        );
        assert!(c.no_effect && c.recommended.is_none(), "{}", c.text);
        assert!(c.text.contains("never took effect"), "{}", c.text);
        // Other plans but the same figures, give or take one point: nothing resolved.
        let noisy: Vec<RunRow> = (0..n)
            .map(|i| row(i, 2 + (i % 3), 0.1, &format!("e{i}")))
            .collect();
        let c = recommend(
            "k",
            None,
            &[at(0.0, &same), at(10.0, &noisy)],
            &[same.clone(), noisy],
        );
        assert!(!c.no_effect && c.recommended.is_none(), "{}", c.text);
        assert!(c.text.contains("no value was resolved"), "{}", c.text);
        // Fewer problem points at 10 on every block (resolved), though more damage: 10 is
        // recommended, 0 set aside for its problem points, and the trade-off named.
        let fewer: Vec<RunRow> = (0..n)
            .map(|i| row(i, 1, 0.2 + 0.001 * i as f64, &format!("f{i}")))
            .collect();
        let c = recommend(
            "k",
            None,
            &[at(0.0, &same), at(10.0, &fewer)],
            &[same.clone(), fewer.clone()],
        );
        assert_eq!(c.recommended, Some((10.0, None)), "{}", c.text);
        assert!(
            c.text.contains("k = 0 has more problem points"),
            "{}",
            c.text
        );
        assert!(
            c.text.contains("trade-off: k = 0 has less worst damage"),
            "{}",
            c.text
        );
        // Two values alike and one worse: the two are named as not told apart.
        let c = recommend(
            "k",
            None,
            &[at(0.0, &same), at(10.0, &fewer), at(20.0, &fewer)],
            &[same.clone(), fewer.clone(), fewer.clone()],
        );
        assert!(
            c.recommended.is_none() && c.not_worse == vec![(10.0, None), (20.0, None)],
            "{}",
            c.text
        );
        assert!(c.text.starts_with("not told apart"), "{}", c.text);
    }

    #[test]
    fn the_paired_interval_matches_its_closed_form() {
        // Differences 1, 2, 3: mean 2, s = 1, t(2) = 4.303: 2 ± 4.303/√3.
        let a: Vec<RunRow> = (0..3).map(|i| row(i, 2 + i, 0.1, "a")).collect();
        let b: Vec<RunRow> = (0..3).map(|i| row(i, 1, 0.1, "b")).collect();
        let d = paired(&a, &b, MEASURES[1].1);
        let half = 4.303 / 3f64.sqrt();
        assert!(
            (d.mean - 2.0).abs() < 1e-12 && (d.interval_95[1] - (2.0 + half)).abs() < 1e-9,
            "{d:?}"
        );
        assert!(!d.resolved(), "{d:?}");
    }

    #[test]
    fn ranges_and_lists_parse_and_bad_ones_are_refused() {
        let (k, v) = parse_sweep("cut.knife_angle_limit_deg=0:45:5").expect("range");
        assert_eq!(k, "cut.knife_angle_limit_deg");
        assert_eq!(v.len(), 10);
        assert_eq!((v[0], v[9]), (0.0, 45.0));
        assert_eq!(
            parse_sweep("cut.x=1,2.5,4").expect("list").1,
            vec![1.0, 2.5, 4.0]
        );
        for (bad, why) in [
            ("cut.x=5:1:1", "reversed"),
            ("cut.x=1:5:0", "positive"),
            ("cut.x=1:5", "FROM:TO:STEP"),
            ("cut.x=1,a", "not a number"),
            ("cut.x", "section.key="),
            ("cut.x=0:1e9:1", "at most 1000"),
        ] {
            let e = parse_sweep(bad).expect_err(bad).to_string();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }
}
