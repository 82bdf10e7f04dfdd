//! A study's files beside its rows: the Parquet table and the report page.

use super::{GroupRates, OutcomeClass, Rate, RunRisk, RunRow, ScanFigures, StudyReport};
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// Every row as a Parquet file (the same columns as the JSON lines; `problems` as JSON
/// text, `violations` counted), for dataframes and notebooks.
pub fn write_parquet(rows: &[RunRow], path: &Path) -> Result<()> {
    use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray, UInt64Array};
    use std::sync::Arc;
    let text = |f: &dyn Fn(&RunRow) -> String| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let count = |f: &dyn Fn(&RunRow) -> u64| -> ArrayRef {
        Arc::new(UInt64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let real = |f: &dyn Fn(&RunRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let columns: Vec<(&str, ArrayRef)> = vec![
        ("study", text(&|r| r.study.clone())),
        ("index", count(&|r| r.index as u64)),
        ("study_runs", count(&|r| r.study_runs as u64)),
        ("core", text(&|r| r.core.clone())),
        ("pattern", text(&|r| r.pattern.clone())),
        (
            "block_seed",
            Arc::new(UInt64Array::from(
                rows.iter().map(|r| r.block_seed).collect::<Vec<_>>(),
            )),
        ),
        ("outcome", text(&|r| erased::Tag::tag(&r.outcome))),
        ("class", text(&|r| erased::Tag::tag(&r.class))),
        (
            "problems",
            text(&|r| serde_json::to_string(&r.problems).unwrap_or_default()),
        ),
        ("violations", count(&|r| r.violations.len() as u64)),
        ("cuts", count(&|r| r.cuts as u64)),
        ("double_wall_cuts", count(&|r| r.double_wall_cuts as u64)),
        ("max_deviation_mm", real(&|r| r.max_deviation_mm)),
        ("min_node_distance_mm", real(&|r| r.min_node_distance_mm)),
        ("mean_node_distance_mm", real(&|r| r.mean_node_distance_mm)),
        ("mean_damage", real(&|r| r.mean_damage)),
        ("max_damage", real(&|r| r.max_damage)),
        ("unconverged", count(&|r| r.unconverged as u64)),
        ("uncut_walls", count(&|r| r.uncut_walls as u64)),
        ("cycle_time_s", real(&|r| r.cycle_time_s)),
        (
            "risk_go",
            text(&|r| {
                r.risk
                    .as_ref()
                    .map_or(String::new(), |k| if k.go { "go" } else { "no-go" }.into())
            }),
        ),
        (
            "job_risk",
            real(&|r| r.risk.as_ref().map_or(f64::NAN, |k| k.job_risk)),
        ),
        (
            "riskiest_cut",
            real(&|r| r.risk.as_ref().map_or(f64::NAN, |k| k.riskiest_cut)),
        ),
        ("plan_digest", text(&|r| r.plan_digest.clone())),
        (
            "scan_frames",
            count(&|r| r.scan.as_ref().map_or(0, |s| s.frames as u64)),
        ),
        (
            "scan_node_rms_mm",
            real(&|r| r.scan.as_ref().map_or(f64::NAN, |s| s.node_rms_mm)),
        ),
        (
            "scan_wall_recall",
            real(&|r| r.scan.as_ref().map_or(f64::NAN, |s| s.wall_recall)),
        ),
        ("message", text(&|r| r.message.clone().unwrap_or_default())),
        ("reproduce", text(&|r| r.reproduce.clone())),
    ];
    let batch = RecordBatch::try_from_iter(columns)
        .map_err(|e| Error::Request(format!("the study's Parquet table: {e}")))?;
    let file = std::fs::File::create(path).map_err(|source| Error::File {
        path: path.to_path_buf(),
        what: "cannot write",
        source,
    })?;
    let bad = |e: parquet::errors::ParquetError| Error::Content {
        path: path.to_path_buf(),
        message: format!("cannot write Parquet: {e}"),
    };
    let mut w = parquet::arrow::ArrowWriter::try_new(file, batch.schema(), None).map_err(bad)?;
    w.write(&batch).map_err(bad)?;
    w.close().map_err(bad)?;
    Ok(())
}

pub(super) mod erased {
    /// The serde name of a unit enum variant (`problems`, `walls_uncut`, …).
    pub trait Tag {
        fn tag(&self) -> String;
    }
    impl<T: serde::Serialize> Tag for T {
        fn tag(&self) -> String {
            serde_json::to_value(self)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default()
        }
    }
}

/// The study as one HTML page that opens offline: the three classes, the flagged problems
/// by kind, the shares per core and per pattern with their intervals, the plans' risk,
/// histograms of the measures (counts binned by whole numbers), and the failed, flagged
/// and riskiest runs with their commands.
pub(super) fn report_page(r: &StudyReport, rows: &[RunRow]) -> String {
    use render::plot::{bar_chart_svg, count_histogram_svg, histogram_svg, Bar};
    let esc = |t: &str| {
        t.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let pct = |x: &Rate| {
        (
            100.0 * x.rate,
            (100.0 * x.interval_95[0], 100.0 * x.interval_95[1]),
        )
    };
    let (clean, flagged) = (pct(&r.clean), pct(&r.came_free_flagged));
    let failed_rate = Rate::of(rows.iter(), |x| x.class == OutcomeClass::Failed);
    let failed = pct(&failed_rate);
    let classes: Vec<Bar> = vec![
        ("clean", clean.0, Some(clean.1)),
        ("came free, flagged", flagged.0, Some(flagged.1)),
        ("failed", failed.0, Some(failed.1)),
    ];
    let group_bars = |title: &str,
                      t: &BTreeMap<String, GroupRates>,
                      f: &dyn Fn(&GroupRates) -> &Rate,
                      colour: &str| {
        let v: Vec<(String, f64, (f64, f64))> = t
            .iter()
            .map(|(k, g)| {
                let (x, i) = pct(f(g));
                (k.clone(), x, i)
            })
            .collect();
        let b: Vec<Bar> = v
            .iter()
            .map(|(k, x, i)| (k.as_str(), *x, Some(*i)))
            .collect();
        bar_chart_svg(title, "% of runs", &b, colour)
    };
    let mut page = format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>honeycut study {id}</title>\
         <style>body{{font-family:DejaVu Sans,sans-serif;margin:2em}}svg{{margin:0.5em}}td,th{{padding:0.2em 0.8em;text-align:left}}</style></head><body>\
         <h1>Study {id}</h1><p>{runs} runs. <b>Clean</b> (no problem point): {clean}. \
         <b>Came free with flagged problems</b>: {flagged}. <b>Failed</b>: {failed}. \
         The part came free in {came_free}.</p>",
        id = r.study,
        runs = r.runs,
        clean = r.clean.describe(),
        flagged = r.came_free_flagged.describe(),
        failed = failed_rate.describe(),
        came_free = r.came_free.describe(),
    );
    page += "<h2>Outcomes</h2>";
    page += &bar_chart_svg(
        "runs by class (95 % interval)",
        "% of runs",
        &classes,
        "#2b83ba",
    );
    if !r.flagged_by_kind.is_empty() {
        page += "<h3>Flagged problems of the runs that came free, by kind</h3><table><tr><th>kind</th><th>runs</th><th>problem points</th></tr>";
        for (k, c) in &r.flagged_by_kind {
            page += &format!(
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(k),
                c.runs,
                c.points
            );
        }
        page += "</table>";
    }
    if !r.failed_by_outcome.is_empty() {
        page += "<h3>Failed runs, by outcome</h3><table><tr><th>outcome</th><th>runs</th></tr>";
        for (k, n) in &r.failed_by_outcome {
            page += &format!("<tr><td>{}</td><td>{n}</td></tr>", esc(k));
        }
        page += "</table>";
    }
    page += "<h2>Per core and per pattern</h2>";
    for (name, table) in [("core", &r.by_core), ("pattern", &r.by_pattern)] {
        type Share = (&'static str, fn(&GroupRates) -> &Rate, &'static str);
        let shares: [Share; 2] = [
            ("clean", |g| &g.clean, "#1a9641"),
            ("came free", |g| &g.came_free, "#a6d96a"),
        ];
        for (share, of, colour) in shares {
            page += &group_bars(
                &format!("{share}, per {name} (95 % interval)"),
                table,
                &of,
                colour,
            );
        }
    }
    if let Some(go) = &r.go {
        page += &format!(
            "<h2>Risk under the error budget</h2><p>Each plan's Monte Carlo (as <code>validate --plan</code>): go in {}.</p>",
            go.describe()
        );
        let risky: Vec<&RunRisk> = rows.iter().filter_map(|x| x.risk.as_ref()).collect();
        let riskiest: Vec<f64> = risky.iter().map(|k| 100.0 * k.riskiest_cut).collect();
        let job: Vec<f64> = risky.iter().map(|k| 100.0 * k.job_risk).collect();
        let margin: Vec<f64> = risky.iter().map(|k| k.min_node_margin_mm).collect();
        page += &histogram_svg(
            "the riskiest cut a run",
            "% of trials gone wrong",
            &riskiest,
            10,
            "#d7191c",
        );
        page += &histogram_svg(
            "job risk a run",
            "% of trials with a cut gone wrong",
            &job,
            10,
            "#d7191c",
        );
        page += &histogram_svg(
            "closest cut's margin over the node clearance a run",
            "mm",
            &margin,
            10,
            "#fdae61",
        );
    }
    page += "<h2>Measures</h2>";
    let counted = |f: &dyn Fn(&RunRow) -> usize| -> Vec<usize> {
        rows.iter().filter(|x| x.cuts > 0).map(f).collect()
    };
    page += &count_histogram_svg(
        "problem points a run",
        "problem points",
        &counted(&|x| x.problems.values().sum()),
        30,
        "#fdae61",
    );
    page += &count_histogram_svg(
        "double-wall cuts a run",
        "double-wall cuts",
        &counted(&|x| x.double_wall_cuts),
        30,
        "#fdae61",
    );
    page += &count_histogram_svg("cuts a run", "cuts", &counted(&|x| x.cuts), 20, "#fdae61");
    let measure = |f: &dyn Fn(&RunRow) -> f64| -> Vec<f64> {
        rows.iter().filter(|x| x.cuts > 0).map(f).collect()
    };
    for (title, unit, v) in [
        (
            "closest node a run",
            "mm",
            measure(&|x| x.min_node_distance_mm),
        ),
        ("worst damage a run", "damage", measure(&|x| x.max_damage)),
        ("cycle time", "s", measure(&|x| x.cycle_time_s)),
    ] {
        page += &histogram_svg(title, unit, &v, 10, "#fdae61");
    }
    if r.scan_node_rms_mm.is_some() {
        let scans: Vec<&ScanFigures> = rows.iter().filter_map(|x| x.scan.as_ref()).collect();
        page += "<h2>Scans (the twin camera's map against the true block)</h2>";
        let rms: Vec<f64> = scans.iter().map(|s| s.node_rms_mm).collect();
        let recall: Vec<f64> = scans.iter().map(|s| 100.0 * s.wall_recall).collect();
        page += &histogram_svg("node error (RMS) a scan", "mm", &rms, 10, "#abd9e9");
        page += &histogram_svg("walls found a scan", "%", &recall, 10, "#abd9e9");
    }
    let table = |page: &mut String, title: &str, listed: &[RunRow], of: usize| {
        if of == 0 {
            return;
        }
        *page += &format!(
            "<h2>{title} ({} of {of} shown)</h2><table><tr><th>run</th><th>core</th><th>pattern</th><th>outcome</th><th>what</th><th>reproduce</th></tr>",
            listed.len()
        );
        for f in listed {
            *page += &format!(
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td><code>{}</code></td></tr>",
                f.index,
                esc(&f.core),
                esc(&f.pattern),
                esc(&erased::Tag::tag(&f.outcome)),
                esc(&why(f)),
                esc(&f.reproduce)
            );
        }
        *page += "</table>";
    };
    table(&mut page, "Failed runs", &r.failed_runs, r.failed);
    table(
        &mut page,
        "Runs that came free with flagged problems, the most problem points first",
        &r.flagged_runs,
        r.came_free_flagged.count,
    );
    if let Some(go) = &r.go {
        table(
            &mut page,
            "The riskiest plans, no-go first",
            &r.riskiest_runs,
            go.runs,
        );
    }
    page += "</body></html>\n";
    page
}

/// What a run's row says went wrong, in words: its error, its first violation, its
/// flagged problems by kind, or its plan's risk.
pub(super) fn why(r: &RunRow) -> String {
    if let Some(m) = r.message.clone().or_else(|| r.violations.first().cloned()) {
        return m;
    }
    let mut parts: Vec<String> = r.problems.iter().map(|(k, n)| format!("{n} {k}")).collect();
    if r.uncut_walls > 0 {
        parts.push(format!("{} nodes still attached", r.uncut_walls));
    }
    if r.unconverged > 0 {
        parts.push(format!("{} plunges unsettled", r.unconverged));
    }
    if let Some(k) = &r.risk {
        parts.push(format!(
            "{}: job risk {:.1} %, riskiest cut {:.1} %",
            if k.go { "go" } else { "no-go" },
            100.0 * k.job_risk,
            100.0 * k.riskiest_cut
        ));
    }
    if parts.is_empty() {
        "clean".into()
    } else {
        parts.join(", ")
    }
}
