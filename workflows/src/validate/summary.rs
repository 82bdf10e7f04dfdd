//! A study's summary from its rows: the three classes with their intervals, per core and
//! per pattern, the flagged problems by kind, the plans' risk, the distributions.

use super::output::{erased, report_page, write_parquet};
use super::{
    GroupRates, KindCount, OutcomeClass, Rate, RunRisk, RunRow, ScanFigures, StudyReport, LISTED,
};
use crate::error::write_file;
use crate::{Error, Result};
use scenes::stats::Distribution;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The study's summary from its rows; with `out`, written there with the report and the
/// Parquet table (a shard's summary is not written: `merge` writes the study's).
pub(super) fn summarise(
    id: String,
    mut rows: Vec<RunRow>,
    rows_path: PathBuf,
    out: Option<&Path>,
    study_runs: usize,
    shard: Option<(usize, usize)>,
    resumed: usize,
) -> Result<StudyReport> {
    rows.sort_by_key(|r| r.index);
    let mut by_outcome = BTreeMap::new();
    let mut failed_by_outcome = BTreeMap::new();
    let mut flagged_by_kind: BTreeMap<String, KindCount> = BTreeMap::new();
    for r in &rows {
        let k = erased::Tag::tag(&r.outcome);
        *by_outcome.entry(k.clone()).or_insert(0) += 1;
        match r.class {
            OutcomeClass::Failed => *failed_by_outcome.entry(k).or_insert(0) += 1,
            OutcomeClass::CameFreeFlagged => {
                for (kind, &n) in &r.problems {
                    let c = flagged_by_kind.entry(kind.clone()).or_default();
                    c.runs += 1;
                    c.points += n;
                }
            }
            OutcomeClass::Clean => {}
        }
    }
    let clean = |r: &RunRow| r.class == OutcomeClass::Clean;
    let came_free = |r: &RunRow| r.class != OutcomeClass::Failed;
    let group = |key: &dyn Fn(&RunRow) -> String| -> BTreeMap<String, GroupRates> {
        let keys: BTreeSet<String> = rows.iter().map(key).collect();
        keys.into_iter()
            .map(|k| {
                let of = || rows.iter().filter(|r| key(r) == k);
                let rates = GroupRates {
                    runs: of().count(),
                    clean: Rate::of(of(), clean),
                    came_free: Rate::of(of(), came_free),
                };
                (k, rates)
            })
            .collect()
    };
    let dist = |f: &dyn Fn(&RunRow) -> f64| {
        Distribution::of(
            &rows
                .iter()
                .filter(|r| r.cuts > 0)
                .map(f)
                .filter(|v| v.is_finite())
                .collect::<Vec<_>>(),
        )
    };
    let risky: Vec<&RunRow> = rows.iter().filter(|r| r.risk.is_some()).collect();
    let risk_dist = |f: &dyn Fn(&RunRisk) -> f64| {
        (!risky.is_empty()).then(|| {
            Distribution::of(
                &risky
                    .iter()
                    .filter_map(|r| r.risk.as_ref().map(f))
                    .filter(|v| v.is_finite())
                    .collect::<Vec<_>>(),
            )
        })
    };
    let listed = |keep: &dyn Fn(&RunRow) -> bool,
                  order: &dyn Fn(&RunRow, &RunRow) -> std::cmp::Ordering,
                  n: usize| {
        let mut v: Vec<RunRow> = rows.iter().filter(|r| keep(r)).cloned().collect();
        v.sort_by(|a, b| order(a, b).then(a.index.cmp(&b.index)));
        v.truncate(n);
        v
    };
    let points = |r: &RunRow| r.problems.values().sum::<usize>();
    let failed_runs = listed(
        &|r| r.class == OutcomeClass::Failed,
        &|a, b| b.outcome.cmp(&a.outcome),
        LISTED,
    );
    let flagged_runs = listed(
        &|r| r.class == OutcomeClass::CameFreeFlagged,
        &|a, b| points(b).cmp(&points(a)),
        LISTED,
    );
    let riskiest_runs = listed(
        &|r| r.risk.is_some(),
        &|a, b| {
            let (x, y) = (a.risk.as_ref(), b.risk.as_ref());
            let go = |r: Option<&RunRisk>| r.is_some_and(|r| r.go);
            let job = |r: Option<&RunRisk>| r.map_or(0.0, |r| r.job_risk);
            go(x).cmp(&go(y)).then(job(y).total_cmp(&job(x)))
        },
        5,
    );
    let worst = listed(
        &|r| r.class != OutcomeClass::Failed && r.max_damage.is_finite(),
        &|a, b| b.max_damage.total_cmp(&a.max_damage),
        5,
    );
    let report = StudyReport {
        study: id,
        runs: rows.len(),
        study_runs,
        shard,
        clean: Rate::of(rows.iter(), clean),
        came_free: Rate::of(rows.iter(), came_free),
        came_free_flagged: Rate::of(rows.iter(), |r| r.class == OutcomeClass::CameFreeFlagged),
        failed: rows
            .iter()
            .filter(|r| r.class == OutcomeClass::Failed)
            .count(),
        failed_by_outcome,
        flagged_by_kind,
        by_outcome,
        by_core: group(&|r| r.core.clone()),
        by_pattern: group(&|r| r.pattern.clone()),
        go: (!risky.is_empty()).then(|| {
            Rate::of(risky.iter().copied(), |r| {
                r.risk.as_ref().is_some_and(|k| k.go)
            })
        }),
        riskiest_cut: risk_dist(&|k| k.riskiest_cut),
        job_risk: risk_dist(&|k| k.job_risk),
        min_node_margin_mm: dist(&|r| r.risk.as_ref().map_or(f64::NAN, |k| k.min_node_margin_mm)),
        cuts: dist(&|r| r.cuts as f64),
        problem_points: dist(&|r| points(r) as f64),
        double_wall_cuts: dist(&|r| r.double_wall_cuts as f64),
        max_deviation_mm: dist(&|r| r.max_deviation_mm),
        min_node_distance_mm: dist(&|r| r.min_node_distance_mm),
        max_damage: dist(&|r| r.max_damage),
        cycle_time_s: dist(&|r| r.cycle_time_s),
        scan_node_rms_mm: scan_dist(&rows, |s| s.node_rms_mm),
        scan_wall_recall: scan_dist(&rows, |s| s.wall_recall),
        failed_runs,
        flagged_runs,
        riskiest_runs,
        worst_damage: worst,
        rows_file: rows_path,
        summary_file: out.map(|o| o.join("summary.json")),
        report_file: out.map(|o| o.join("report.html")),
        resumed,
    };
    if let Some(out) = out {
        write_file(&out.join("report.html"), report_page(&report, &rows))?;
        write_parquet(&rows, &out.join("runs.parquet"))?;
        let json =
            serde_json::to_string_pretty(&report).map_err(|e| Error::Request(e.to_string()))?;
        write_file(&out.join("summary.json"), json + "\n")?;
    }
    Ok(report)
}

/// A scan figure over the runs that scanned (none when no run did).
fn scan_dist(rows: &[RunRow], f: impl Fn(&ScanFigures) -> f64) -> Option<Distribution> {
    let v: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.scan.as_ref().map(&f))
        .filter(|v| v.is_finite())
        .collect();
    (!v.is_empty()).then(|| Distribution::of(&v))
}
