//! `demo`: the pipeline as far as it reaches today, on an embedded default: generate a
//! block, scan part of it with the twin camera, plan a bundled part on the recognised
//! map, score every cut, run the program on the twin against the true block (recorded),
//! draw the block, and end with a small validation study (24 runs). Composed of the other
//! workflows, nothing of its own.

use crate::generate::{generate, GenerateReport, GenerateRequest};
use crate::machine::RecordRequest;
use crate::picture::{render, RenderReport, RenderRequest};
use crate::plan::{plan, PlanReport, PlanRequest};
use crate::progress::Progress;
use crate::scan::{scan, ScanReport, ScanRequest};
use crate::score::{score, ScoreReport, ScoreRequest};
use crate::simulate::{simulate, SimulateReport, SimulateRequest};
use crate::validate::{validate, StudyReport, StudyRequest};
use crate::{Error, Result};
use scenes::generate::Preset;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Every step's report, in the order they ran.
#[derive(Clone, Debug, Serialize)]
pub struct DemoReport {
    pub folder: PathBuf,
    pub generate: GenerateReport,
    pub scan: ScanReport,
    pub plan: PlanReport,
    pub score: ScoreReport,
    pub simulate: SimulateReport,
    pub render: RenderReport,
    pub study: StudyReport,
}

/// The demo's requests for a folder and a block seed: what it runs, open to inspection.
pub struct DemoRequests {
    pub generate: GenerateRequest,
    pub scan: ScanRequest,
    pub plan: PlanRequest,
    pub score: ScoreRequest,
    pub simulate: SimulateRequest,
    pub render: RenderRequest,
    pub study: StudyRequest,
}

impl DemoRequests {
    pub fn new(dir: &Path, seed: u64) -> Self {
        let block = dir.join("block.json");
        let scanned = dir.join("scanned.json");
        let shape = format!("builtin:{}", scenes::shapes::DEFAULT_SHAPE);
        DemoRequests {
            generate: GenerateRequest {
                preset: Preset::Typical,
                params: None,
                seed,
                size_mm: [1000.0, 800.0],
                output: block.clone(),
            },
            // The paper's Scan step on the twin: the camera over the part of the block the
            // part needs (turned either way), recognised into a map in the block frame.
            // The plan is made on that map, not on the truth; the twin's knife then cuts
            // the true block.
            scan: ScanRequest {
                block: Some(block.clone()),
                region_mm: Some([0.0, 0.0, 640.0, 520.0]),
                output: Some(scanned.clone()),
                block_frame: true,
                report: true,
                picture: Some(dir.join("scan.png")),
                seed,
                position_error_mm: 0.05,
                ..ScanRequest::default()
            },
            plan: PlanRequest {
                block: scanned.clone().into(),
                pattern: shape.clone(),
                output: Some(dir.join("plan.json")),
                gcode: Some(dir.join("part.nc")),
                pictures: vec![dir.join("plan.svg"), dir.join("plan.png")],
                ..PlanRequest::default()
            },
            score: ScoreRequest {
                block: scanned,
                plan: dir.join("plan.json"),
                worst: 3,
                csv: Some(dir.join("scores.csv")),
                picture: Some(dir.join("plunge.svg")),
                ..ScoreRequest::default()
            },
            // The part on the twin, through the same job runner as a real machine, recorded.
            simulate: SimulateRequest {
                gcode: dir.join("part.nc"),
                plan: Some(dir.join("plan.json").into()),
                block: Some(block.clone().into()),
                scores: Some(dir.join("scores.csv")),
                record: RecordRequest {
                    save: Some(dir.join("run.rrd")),
                    ..RecordRequest::default()
                },
                ..SimulateRequest::default()
            },
            render: RenderRequest {
                block: Some(block),
                pattern: Some(shape.clone()),
                at_mm: Some([40.0, 40.0]),
                outputs: vec![dir.join("block.svg"), dir.join("block.png")],
                ..RenderRequest::default()
            },
            // A small study of the planner on blocks of both irregular presets: how often
            // the part is cut free with no problem point, and where it is not.
            study: StudyRequest {
                patterns: vec![shape],
                presets: vec![Preset::Typical, Preset::Harsh],
                seeds: 12,
                study_seed: seed,
                out: dir.join("study"),
                ..StudyRequest::default()
            },
        }
    }
}

/// Runs the demo into `dir` (created if missing). `each` sees every step's report as
/// soon as the step is done (the CLI prints it).
pub fn demo(
    dir: &Path,
    seed: u64,
    progress: &dyn Progress,
    each: &mut dyn FnMut(&dyn std::fmt::Display),
) -> Result<DemoReport> {
    std::fs::create_dir_all(dir).map_err(|source| Error::File {
        path: dir.to_path_buf(),
        what: "cannot create the demo folder",
        source,
    })?;
    let r = DemoRequests::new(dir, seed);
    let generate = generate(&r.generate, progress)?;
    each(&generate);
    let scan = scan(&r.scan, progress)?;
    each(&scan);
    // Double walls that no placement avoids are reported problem points; the demo shows
    // them rather than stopping.
    let plan = plan(&r.plan, progress)?;
    each(&plan);
    let score = score(&r.score, progress)?;
    each(&score);
    let simulate = simulate(&r.simulate, progress)?;
    each(&simulate);
    let render = render(&r.render, progress)?;
    each(&render);
    let study = validate(&r.study, progress)?;
    each(&study);
    Ok(DemoReport {
        folder: dir.to_path_buf(),
        generate,
        scan,
        plan,
        score,
        simulate,
        render,
        study,
    })
}
