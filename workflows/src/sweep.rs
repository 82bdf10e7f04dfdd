//! `sweep`: a setting tuned from evidence. For each value of one setting, the same study
//! (the same blocks: every value meets the same seeds) is run with that value, and the
//! measures that matter are set side by side — success with its interval, problem
//! points, double-wall cuts, damage, cycle time — as a table, a plot per measure and a
//! recommendation stated with its evidence.

use crate::error::{refuse, write_file};
use crate::progress::Progress;
use crate::validate::{validate, Rate, StudyReport, StudyRequest};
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
    pub success: Rate,
    /// Runs that left problem points.
    pub runs_with_problems: usize,
    pub mean_double_wall_cuts: f64,
    pub mean_worst_damage: f64,
    pub worst_damage: f64,
    pub mean_cycle_time_s: f64,
    pub summary_file: PathBuf,
}

/// The sweep's table, plots and recommendation.
#[derive(Clone, Debug, Serialize)]
pub struct SweepReport {
    pub setting: String,
    pub second_setting: Option<String>,
    pub points: Vec<SweepPoint>,
    /// The value recommended (and the second setting's, in a grid) and why, in words.
    pub recommended: Option<f64>,
    pub recommended_second: Option<f64>,
    pub recommendation: String,
    pub table_file: PathBuf,
    pub plots: Vec<PathBuf>,
}

fn point(
    value: f64,
    second_value: Option<f64>,
    s: &StudyReport,
    rows: &[crate::validate::RunRow],
) -> SweepPoint {
    let mean = |f: &dyn Fn(&crate::validate::RunRow) -> f64| {
        let v: Vec<f64> = rows.iter().map(f).filter(|x| x.is_finite()).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    SweepPoint {
        value,
        second_value,
        success: s.success.clone(),
        runs_with_problems: rows.iter().filter(|r| !r.problems.is_empty()).count(),
        mean_double_wall_cuts: mean(&|r| r.double_wall_cuts as f64),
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
        }
    }
    let second_key = r.second.as_ref().map(|s| s.0.clone());
    let (recommended, recommended_second, recommendation) =
        recommend(&r.setting, second_key.as_deref(), &points);
    std::fs::create_dir_all(&r.study.out).map_err(|source| Error::File {
        path: r.study.out.clone(),
        what: "cannot create the sweep folder",
        source,
    })?;
    let mut csv = format!(
        "{}{},runs,ok,success,success_lo,success_hi,runs_with_problems,mean_double_wall_cuts,mean_worst_damage,worst_damage,mean_cycle_time_s\n",
        r.setting,
        second_key.as_ref().map(|k| format!(",{k}")).unwrap_or_default()
    );
    for p in &points {
        csv += &format!(
            "{}{},{},{},{:.4},{:.4},{:.4},{},{:.3},{:.4},{:.4},{:.2}\n",
            p.value,
            p.second_value.map(|w| format!(",{w}")).unwrap_or_default(),
            p.success.runs,
            p.success.ok,
            p.success.rate,
            p.success.interval_95[0],
            p.success.interval_95[1],
            p.runs_with_problems,
            p.mean_double_wall_cuts,
            p.mean_worst_damage,
            p.worst_damage,
            p.mean_cycle_time_s
        );
    }
    let table_file = r.study.out.join("sweep.csv");
    write_file(&table_file, csv)?;
    type Measure<'f> = (&'f str, &'f str, &'f dyn Fn(&SweepPoint) -> f64);
    let success: Measure = ("success", "#1a9641", &|p| 100.0 * p.success.rate);
    let low: Measure = ("95 % interval, low", "#a6d96a", &|p| {
        100.0 * p.success.interval_95[0]
    });
    let high: Measure = ("95 % interval, high", "#a6d96a", &|p| {
        100.0 * p.success.interval_95[1]
    });
    let mean_worst: Measure = ("worst in a run, mean", "#fdae61", &|p| p.mean_worst_damage);
    let worst: Measure = ("worst of all runs", "#d7191c", &|p| p.worst_damage);
    let double: Measure = ("mean", "#2b83ba", &|p| p.mean_double_wall_cuts);
    let cycle: Measure = ("mean", "#5e3c99", &|p| p.mean_cycle_time_s);
    let grid = r.second.is_some();
    let plots: Vec<(&str, &str, Vec<Measure>)> = vec![
        (
            "success",
            "success, % of runs",
            if grid {
                vec![success]
            } else {
                vec![success, low, high]
            },
        ),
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
        recommended,
        recommended_second,
        recommendation,
        table_file,
        plots: written,
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::Request(e.to_string()))?;
    write_file(&r.study.out.join("sweep.json"), json + "\n")?;
    Ok(report)
}

/// The value whose success rate is surely highest (the largest lower bound of its 95 %
/// interval); when no value gave a run without problem points, the one with the fewest
/// double-wall cuts (the problem points a placement can avoid); ties to the lower mean
/// worst damage, then the smaller value. Said with the evidence: its figures, and how the
/// damage and the double-wall cuts move over the range.
fn recommend(
    setting: &str,
    second: Option<&str>,
    points: &[SweepPoint],
) -> (Option<f64>, Option<f64>, String) {
    let all_zero = points.iter().all(|p| p.success.ok == 0);
    let best = points.iter().min_by(|a, b| {
        let first = if all_zero {
            a.mean_double_wall_cuts.total_cmp(&b.mean_double_wall_cuts)
        } else {
            b.success.interval_95[0].total_cmp(&a.success.interval_95[0])
        };
        first
            .then(a.mean_worst_damage.total_cmp(&b.mean_worst_damage))
            .then(a.value.total_cmp(&b.value))
            .then(
                a.second_value
                    .unwrap_or(0.0)
                    .total_cmp(&b.second_value.unwrap_or(0.0)),
            )
    });
    let Some(best) = best else {
        return (None, None, "no values".into());
    };
    let at = |p: &SweepPoint| match (second, p.second_value) {
        (Some(k), Some(w)) => format!("{setting} = {}, {k} = {w}", p.value),
        _ => format!("{setting} = {}", p.value),
    };
    let (first, last) = (&points[0], &points[points.len() - 1]);
    let short = |p: &SweepPoint| match p.second_value {
        Some(w) => format!("({}, {w})", p.value),
        None => p.value.to_string(),
    };
    let trend = format!(
        "from {} to {} the mean worst damage goes from {:.3} to {:.3} and the double-wall cuts from {:.1} to {:.1} a run",
        short(first),
        short(last),
        first.mean_worst_damage,
        last.mean_worst_damage,
        first.mean_double_wall_cuts,
        last.mean_double_wall_cuts
    );
    let why = if all_zero {
        format!(
            "no value gave a run without problem points, so the choice rests on the double walls cut: {} cuts the fewest, {:.1} a run (mean worst damage {:.3})",
            at(best),
            best.mean_double_wall_cuts,
            best.mean_worst_damage
        )
    } else {
        format!(
            "{} has the surest success: {:.1} % ({:.1}–{:.1} %, {} runs)",
            at(best),
            100.0 * best.success.rate,
            100.0 * best.success.interval_95[0],
            100.0 * best.success.interval_95[1],
            best.success.runs
        )
    };
    (
        Some(best.value),
        best.second_value,
        format!("{why}; {trend}"),
    )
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
            "sweep of {what}:\n  {:>10}  {:>5}  {:>15}  {:>8}  {:>7}  {:>8}  {:>8}  {:>8}",
            "value", "runs", "success (95 %)", "problems", "double", "damage", "worst", "cycle s"
        )?;
        for p in &self.points {
            let value = match p.second_value {
                Some(w) => format!("{}, {w}", p.value),
                None => p.value.to_string(),
            };
            writeln!(
                f,
                "  {:>10}  {:>5}  {:>5.1} ({:>3.0}–{:>3.0})  {:>8}  {:>7.1}  {:>8.3}  {:>8.3}  {:>8.1}",
                value,
                p.success.runs,
                100.0 * p.success.rate,
                100.0 * p.success.interval_95[0],
                100.0 * p.success.interval_95[1],
                p.runs_with_problems,
                p.mean_double_wall_cuts,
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
