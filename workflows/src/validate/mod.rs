//! `validate`: a study of the planner on blocks of core. Each run generates a block (from
//! a preset or the user's generator parameters, its seed derived from the study's seed
//! and the run's index) or takes a recorded map, plans a part on it, checks the plan by
//! an independent geometric checker, runs the plan's Monte Carlo over the error budget,
//! scores every cut on the physics and runs the program on the twin against the block;
//! the outcome is one row, in one of three classes: clean, came free with flagged
//! problems, failed. Rows are appended to `runs.jsonl` as runs finish, so a stopped study
//! keeps every finished run and `resume` finishes it; `--shard I/N` writes only its share
//! of the rows, into its own file, and [`merge`] combines the shards into the same study a
//! single process would have made (refusing a study with any run missing).

mod output;
mod run;
mod summary;

pub use output::write_parquet;
use output::{erased, why};
use run::{one_run, RunSpec};
pub use run::{plan_digest, with_machine_error};
use summary::summarise;

use crate::error::{refuse, write_file};
use crate::progress::{Progress, Step};
use crate::settings::SettingsSource;
use crate::statistics::wilson;
use crate::{Error, Result};
use scenes::generate::Preset;
use scenes::stats::Distribution;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// A study: every pattern on every preset, `seeds` blocks each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudyRequest {
    /// Parts to plan (files or `builtin:NAME`).
    pub patterns: Vec<String>,
    pub presets: Vec<Preset>,
    /// Generator parameter files (as `generate --params`): the user's own core, each run
    /// like a preset.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub params: Vec<PathBuf>,
    /// Recorded block maps (a scanned block, a generated one): one run each per pattern.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub blocks: Vec<PathBuf>,
    /// Blocks per pattern and preset (or parameter file).
    pub seeds: usize,
    /// The study's seed: every block's seed is derived from it and the run's index.
    pub study_seed: u64,
    pub size_mm: [f64; 2],
    pub settings: SettingsSource,
    /// Scan each block with the twin camera and plan on the recognised map (the plan is
    /// then checked, scored and cut on the true block).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub scan: bool,
    /// Trials of each run's Monte Carlo over the error budget (0: none).
    pub trials: usize,
    /// The twin executes each cut where the machine's errors put it: its position and
    /// knife angle drawn from the error budget's model (the run's own seed), and the
    /// checker, the physics and the twin meet the cuts where they land.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub machine_error: bool,
    /// Run only this one block seed (reproduces one run of a study alone).
    pub block_seed: Option<u64>,
    /// This process's share: (index, count) — runs whose index ≡ index (mod count).
    pub shard: Option<(usize, usize)>,
    /// Where rows, the summary and the report go.
    pub out: PathBuf,
    /// Finish a stopped study in `out` (its finished runs are kept, not rerun).
    pub resume: bool,
}

impl Default for StudyRequest {
    fn default() -> Self {
        StudyRequest {
            patterns: vec![format!("builtin:{}", scenes::shapes::DEFAULT_SHAPE)],
            presets: vec![Preset::Typical],
            params: Vec::new(),
            blocks: Vec::new(),
            seeds: 10,
            study_seed: 1,
            size_mm: [1000.0, 800.0],
            settings: SettingsSource::default(),
            scan: false,
            trials: DEFAULT_TRIALS,
            machine_error: false,
            block_seed: None,
            shard: None,
            out: PathBuf::from("study"),
            resume: false,
        }
    }
}

/// Trials of each run's Monte Carlo by default: enough to tell a plan at the 5 % job limit
/// from one at 15 % (200 trials: ±3 points at 5 %), at ~5 % of a run's time.
pub const DEFAULT_TRIALS: usize = 200;

/// What a run's outcome means for the part: the three classes a study counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutcomeClass {
    /// No problem point: every rule kept, the part came free, every cut settled.
    Clean,
    /// The part came free, every rule kept but for problem points the plan flagged.
    CameFreeFlagged,
    /// A rule broken unflagged, the part still attached, a plunge unsettled, the part
    /// does not fit, or an error.
    #[default]
    Failed,
}

impl OutcomeClass {
    /// The class in words.
    pub fn describe(self) -> &'static str {
        match self {
            OutcomeClass::Clean => "clean",
            OutcomeClass::CameFreeFlagged => "came free with flagged problems",
            OutcomeClass::Failed => "failed",
        }
    }
}

/// How a run ended, worst first when several apply.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Every rule kept, the part came free on the twin, every cut settled.
    Ok,
    /// The planner left problem points (listed by kind).
    Problems,
    /// A cut's plunge did not settle on the physics.
    PhysicsUnconverged,
    /// The part did not come free on the twin: unsevered walls still join it to the
    /// rest of the block.
    WallsUncut,
    /// The independent checker found a rule broken that the plan did not flag.
    RuleViolated,
    /// The part does not fit the block.
    DoesNotFit,
    /// Something else failed (the message says what).
    Failed,
}

impl Outcome {
    /// The class the outcome is in.
    pub fn class(self) -> OutcomeClass {
        match self {
            Outcome::Ok => OutcomeClass::Clean,
            Outcome::Problems => OutcomeClass::CameFreeFlagged,
            _ => OutcomeClass::Failed,
        }
    }
}

/// One run of a study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// The study this row belongs to (a hash of its request, shards and resume aside).
    pub study: String,
    pub index: usize,
    /// How many runs the whole study has (every shard's rows say it: merge checks that
    /// none is missing).
    #[serde(default)]
    pub study_runs: usize,
    /// The core: a preset's name, `params:FILE` or `block:FILE`.
    #[serde(alias = "preset")]
    pub core: String,
    pub pattern: String,
    /// The generated block's seed (none for a recorded block).
    pub block_seed: Option<u64>,
    pub outcome: Outcome,
    /// The outcome's class.
    #[serde(default)]
    pub class: OutcomeClass,
    /// Problem points by kind.
    pub problems: BTreeMap<String, usize>,
    /// What the independent checker found (rules the plan broke without flagging).
    pub violations: Vec<String>,
    pub cuts: usize,
    pub double_wall_cuts: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub max_deviation_mm: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub min_node_distance_mm: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub mean_node_distance_mm: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub mean_damage: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub max_damage: f64,
    pub unconverged: usize,
    /// Nodes of the block's rest still joined to the part after the twin's plunges.
    pub uncut_walls: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub cycle_time_s: f64,
    /// The plan's Monte Carlo over the error budget (none with `trials` 0, or when no plan
    /// was made).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub risk: Option<RunRisk>,
    /// A digest of the plan's cuts (positions to a micrometre, knife angles to a
    /// hundredth of a degree, walls): equal digests, the same plan.
    #[serde(default)]
    pub plan_digest: String,
    /// With `--scan`: what the twin camera's map got right, against the true block.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scan: Option<ScanFigures>,
    pub message: Option<String>,
    /// The one command that reproduces this run alone.
    pub reproduce: String,
}

/// A run's plan under the error budget: its Monte Carlo's verdict and figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRisk {
    pub trials: usize,
    /// The verdict against the budget's limits.
    pub go: bool,
    /// The share of trials in which a cut went wrong.
    #[serde(deserialize_with = "nan_if_null")]
    pub job_risk: f64,
    /// The riskiest cut's share of trials gone wrong.
    #[serde(deserialize_with = "nan_if_null")]
    pub riskiest_cut: f64,
    /// Cuts over the budget's per-cut limit.
    pub cuts_over_limit: usize,
    /// The closest cut's distance from a node less the node clearance, mm.
    #[serde(deserialize_with = "nan_if_null")]
    pub min_node_margin_mm: f64,
}

/// A run's scan against its true block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanFigures {
    pub frames: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub node_rms_mm: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub node_p99_mm: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_recall: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub double_accuracy: f64,
}

/// JSON has no NaN: serde_json writes a measure a run did not reach (a part that does not
/// fit has no deviation) as null, read back here as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A share of runs with its 95 % interval.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rate {
    pub runs: usize,
    /// The runs counted.
    pub count: usize,
    pub rate: f64,
    /// Wilson score interval, 95 %.
    pub interval_95: [f64; 2],
}

impl Rate {
    /// The share of `rows` for which `counted` holds.
    pub fn of<'r>(
        rows: impl Iterator<Item = &'r RunRow>,
        counted: impl Fn(&RunRow) -> bool,
    ) -> Rate {
        let (mut runs, mut count) = (0, 0);
        for r in rows {
            runs += 1;
            count += usize::from(counted(r));
        }
        Rate {
            runs,
            count,
            rate: count as f64 / runs.max(1) as f64,
            interval_95: wilson(count, runs, 1.959_963_985),
        }
    }

    /// "12 (14.3 %, 8.1–23.9 %)".
    pub fn describe(&self) -> String {
        format!(
            "{} ({:.1} %, 95 % interval {:.1}–{:.1} %)",
            self.count,
            100.0 * self.rate,
            100.0 * self.interval_95[0],
            100.0 * self.interval_95[1]
        )
    }
}

/// A group's shares: clean, and came free (clean or with flagged problems).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroupRates {
    pub runs: usize,
    pub clean: Rate,
    pub came_free: Rate,
}

/// The runs with flagged problems of one kind, and the problem points they hold.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct KindCount {
    pub runs: usize,
    pub points: usize,
}

/// What a study found.
#[derive(Clone, Debug, Serialize)]
pub struct StudyReport {
    pub study: String,
    /// Runs summed up here (a shard's own, or the whole study's).
    pub runs: usize,
    /// The runs the whole study has.
    pub study_runs: usize,
    /// This process's share, when it ran one (its summary is the shard's alone: the
    /// study's is written by `merge`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shard: Option<(usize, usize)>,
    /// Runs with no problem point.
    pub clean: Rate,
    /// Runs in which the part came free: clean, or with the problems the plan flagged.
    pub came_free: Rate,
    /// Runs that came free with flagged problems.
    pub came_free_flagged: Rate,
    /// Runs that failed, by outcome.
    pub failed: usize,
    pub failed_by_outcome: BTreeMap<String, usize>,
    /// The flagged problems of the runs that came free, by kind.
    pub flagged_by_kind: BTreeMap<String, KindCount>,
    pub by_outcome: BTreeMap<String, usize>,
    pub by_core: BTreeMap<String, GroupRates>,
    pub by_pattern: BTreeMap<String, GroupRates>,
    /// Runs whose plan the Monte Carlo calls a go (of the runs that had one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub go: Option<Rate>,
    /// The riskiest cut's share of trials gone wrong, run by run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub riskiest_cut: Option<Distribution>,
    /// The job risk (a trial with any cut gone wrong), run by run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job_risk: Option<Distribution>,
    /// The closest cut's distance from a node less the clearance, run by run, mm.
    pub min_node_margin_mm: Distribution,
    pub cuts: Distribution,
    pub problem_points: Distribution,
    pub double_wall_cuts: Distribution,
    pub max_deviation_mm: Distribution,
    pub min_node_distance_mm: Distribution,
    pub max_damage: Distribution,
    pub cycle_time_s: Distribution,
    /// With `--scan`: the scans' node error (RMS) and wall recall, run by run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scan_node_rms_mm: Option<Distribution>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scan_wall_recall: Option<Distribution>,
    /// The failed runs (up to [`LISTED`]), worst outcome first, each with its command.
    pub failed_runs: Vec<RunRow>,
    /// The runs that came free with the most flagged problem points (up to [`LISTED`]).
    pub flagged_runs: Vec<RunRow>,
    /// The runs with the riskiest plans (a no-go first, then by job risk; up to 5).
    pub riskiest_runs: Vec<RunRow>,
    /// The runs with the worst damage among those that did not fail (up to 5).
    pub worst_damage: Vec<RunRow>,
    pub rows_file: PathBuf,
    /// The study's summary and report (none for a shard: `merge` writes them).
    pub summary_file: Option<PathBuf>,
    /// The report: a page of plots and tables (HTML, the SVGs inline: it opens offline).
    pub report_file: Option<PathBuf>,
    /// Runs carried over from an earlier, stopped call.
    pub resumed: usize,
}

/// The placement search's time budget in a study's runs, s: in effect none (see
/// [`validate`]).
pub const STUDY_TIME_BUDGET_S: f64 = 1e6;

/// How many runs a report's lists hold at most.
pub const LISTED: usize = 20;

/// A kind of block a study runs on.
enum Core {
    /// Generated from parameters (a preset's or a file's), `seeds` blocks each.
    Generated {
        label: String,
        flag: String,
        params: scenes::generate::GeneratorParams,
    },
    /// A recorded map: one run per pattern.
    Recorded {
        label: String,
        flag: String,
        block: Block,
    },
}

impl Core {
    fn label(&self) -> &str {
        match self {
            Core::Generated { label, .. } | Core::Recorded { label, .. } => label,
        }
    }
    fn flag(&self) -> &str {
        match self {
            Core::Generated { flag, .. } | Core::Recorded { flag, .. } => flag,
        }
    }
}

/// The study's cores, in the order of its runs: the presets, the parameter files, the
/// recorded maps — each file read and checked before any run starts.
fn load_cores(r: &StudyRequest) -> Result<Vec<Core>> {
    let mut cores: Vec<Core> = r
        .presets
        .iter()
        .map(|p| Core::Generated {
            label: p.to_string(),
            flag: format!("--preset {p}"),
            params: p.params(),
        })
        .collect();
    for f in &r.params {
        let params: scenes::generate::GeneratorParams =
            crate::error::read_json(f, "generator parameters")?;
        params.check().map_err(|e| Error::Content {
            path: f.clone(),
            message: format!("{e} (`honeycut generate --print-params` shows every field)"),
        })?;
        cores.push(Core::Generated {
            label: format!("params:{}", f.display()),
            flag: format!("--params {}", f.display()),
            params,
        });
    }
    for f in &r.blocks {
        cores.push(Core::Recorded {
            label: format!("block:{}", f.display()),
            flag: format!("--block {}", f.display()),
            block: crate::error::load_block(f)?,
        });
    }
    Ok(cores)
}

/// One run of the study, before it runs.
struct PlannedRun {
    index: usize,
    /// Into the study's cores ([`load_cores`]).
    core: usize,
    pattern: String,
    block_seed: Option<u64>,
}

/// What each run of the study is: the generated cores × patterns, `seeds` blocks each
/// (the run's index cycling over the pairs), then each recorded map × pattern once.
fn plan_runs(r: &StudyRequest) -> Vec<PlannedRun> {
    let generated = r.presets.len() + r.params.len();
    let combos: Vec<(usize, &String)> = (0..generated)
        .flat_map(|c| r.patterns.iter().map(move |p| (c, p)))
        .collect();
    let blocks = if r.block_seed.is_some() { 1 } else { r.seeds };
    let mut runs: Vec<PlannedRun> = (0..blocks * combos.len())
        .map(|i| {
            let (core, pattern) = combos[i % combos.len()];
            PlannedRun {
                index: i,
                core,
                pattern: pattern.clone(),
                block_seed: Some(r.block_seed.unwrap_or_else(|| block_seed(r.study_seed, i))),
            }
        })
        .collect();
    for b in 0..r.blocks.len() {
        for p in &r.patterns {
            runs.push(PlannedRun {
                index: runs.len(),
                core: generated + b,
                pattern: p.clone(),
                block_seed: None,
            });
        }
    }
    runs
}

/// A run's block seed: the study's seed and the run's index mixed (splitmix64).
pub fn block_seed(study_seed: u64, index: usize) -> u64 {
    let mut z = study_seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) % 1_000_000_000
}

/// The study's identity: what it runs, not how it is split or resumed (FNV-1a of its
/// request as JSON).
fn study_id(r: &StudyRequest) -> String {
    let key = StudyRequest {
        shard: None,
        resume: false,
        out: PathBuf::new(),
        ..r.clone()
    };
    let text = serde_json::to_string(&key).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn rows_file(r: &StudyRequest) -> PathBuf {
    match r.shard {
        Some((i, n)) => r.out.join(format!("runs.shard-{i}-of-{n}.jsonl")),
        None => r.out.join("runs.jsonl"),
    }
}

/// Reads a rows file (JSON lines), naming the line of a row that does not read.
pub fn read_rows(path: &Path) -> Result<Vec<RunRow>> {
    let text = crate::error::read_text(path, "cannot read the study's rows")?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| Error::Content {
                path: path.to_path_buf(),
                message: format!("line {}: not a study row: {e}", i + 1),
            })
        })
        .collect()
}

/// Runs the study (or this process's shard of it), appending a row as each run finishes.
pub fn validate(r: &StudyRequest, progress: &dyn Progress) -> Result<StudyReport> {
    if r.patterns.is_empty() {
        refuse!("give at least one --pattern");
    }
    if r.presets.is_empty() && r.params.is_empty() && r.blocks.is_empty() {
        refuse!("give at least one core: --preset, --params FILE or --block FILE");
    }
    if r.seeds == 0 && r.block_seed.is_none() && r.blocks.is_empty() {
        refuse!("--seeds 0: give at least one block per pattern and preset");
    }
    if let Some((i, n)) = r.shard {
        if n == 0 || i >= n {
            refuse!("--shard {i}/{n}: give I/N with 0 ≤ I < N");
        }
    }
    let mut settings = r.settings.load()?;
    // A run must not depend on how loaded the machine is: the placement search's wall-clock
    // budget (a guard for interactive planning) would stop it at a point that does, so a
    // study's runs search to the end (the same plans in shards, on a cluster, resumed).
    settings.search.time_budget_s = STUDY_TIME_BUDGET_S;
    // Every pattern loads before any run starts.
    let patterns: BTreeMap<&String, scenes::pattern::Pattern> = r
        .patterns
        .iter()
        .map(|p| Ok((p, scenes::shapes::load_any(p, &Default::default())?)))
        .collect::<Result<_>>()?;
    let cores = load_cores(r)?;
    std::fs::create_dir_all(&r.out).map_err(|source| Error::File {
        path: r.out.clone(),
        what: "cannot create the study folder",
        source,
    })?;
    let id = study_id(r);
    let path = rows_file(r);
    let mut done: Vec<RunRow> = if r.resume && path.exists() {
        read_rows(&path)?
    } else {
        Vec::new()
    };
    if let Some(other) = done.iter().find(|row| row.study != id) {
        refuse!(
            "{}: its rows are of study {}, not this one ({id}): resume with the same patterns, presets, seeds, size and settings, or use another --out",
            path.display(),
            other.study
        );
    }
    let resumed = done.len();
    let finished: BTreeSet<usize> = done.iter().map(|row| row.index).collect();
    let runs = plan_runs(r);
    let study_runs = runs.len();
    let todo: Vec<PlannedRun> = runs
        .into_iter()
        .filter(|p| r.shard.is_none_or(|(k, n)| p.index % n == k) && !finished.contains(&p.index))
        .collect();
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(r.resume)
        .write(true)
        .truncate(!r.resume)
        .open(&path)
        .map_err(|source| Error::File {
            path: path.clone(),
            what: "cannot write the study's rows",
            source,
        })?;
    // Each process its own scratch folder: the shards of a study share --out.
    let scratch = r.out.join(format!(".scratch-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).map_err(|source| Error::File {
        path: scratch.clone(),
        what: "cannot create a scratch folder",
        source,
    })?;
    let step = Step::new(progress, "validating", Some(todo.len() as u64));
    // Runs on rayon's pool (one run a core: the study's memory is a run per core plus its
    // rows); each finished row comes back here and is written and flushed before the next,
    // so a stop or a full disk loses nothing that finished.
    let write_failed = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<RunRow>();
    let mut write_error = None;
    std::thread::scope(|scope| {
        let (todo, patterns, cores, settings, id, scratch, write_failed) = (
            &todo,
            &patterns,
            &cores,
            &settings,
            &id,
            &scratch,
            &write_failed,
        );
        scope.spawn(move || {
            use rayon::prelude::*;
            todo.par_iter().for_each_with(tx, |tx, planned| {
                if progress.cancelled() || write_failed.load(std::sync::atomic::Ordering::Relaxed) {
                    return;
                }
                let run = RunSpec {
                    study: id,
                    study_runs,
                    index: planned.index,
                    core: &cores[planned.core],
                    pattern: &planned.pattern,
                    block_seed: planned.block_seed,
                    request: r,
                    settings,
                    scratch,
                };
                // The receiver outlives the pool: a send cannot fail.
                let _ = tx.send(one_run(&run, &patterns[&planned.pattern]));
            });
        });
        for row in rx {
            if write_error.is_some() {
                continue;
            }
            let line = serde_json::to_string(&row).unwrap_or_default();
            match writeln!(file, "{line}").and_then(|()| file.flush()) {
                Ok(()) => {
                    done.push(row);
                    step.set((done.len() - resumed) as u64);
                }
                Err(source) => {
                    write_failed.store(true, std::sync::atomic::Ordering::Relaxed);
                    write_error = Some(Error::File {
                        path: path.clone(),
                        what: "cannot write the study's rows (the runs before are kept; free the disk and --resume)",
                        source,
                    });
                }
            }
        }
    });
    if let Some(e) = write_error {
        return Err(e);
    }
    drop(step);
    let _ = std::fs::remove_dir_all(&scratch);
    if done.len() < resumed + todo.len() {
        return Err(Error::Cancelled {
            what: format!(
                "{} of {} runs are in {}; finish with --resume",
                done.len(),
                resumed + todo.len(),
                path.display()
            ),
        });
    }
    summarise(
        id,
        done,
        path,
        r.shard.is_none().then_some(r.out.as_path()),
        study_runs,
        r.shard,
        resumed,
    )
}

/// Combines the shards of one study (their rows files) into the study: refuses shards of
/// another study, a run found twice and runs missing, naming them.
pub fn merge(shards: &[PathBuf], out: &Path) -> Result<StudyReport> {
    let mut rows: Vec<RunRow> = Vec::new();
    let mut seen: BTreeMap<usize, PathBuf> = BTreeMap::new();
    let mut id: Option<String> = None;
    for p in shards {
        for row in read_rows(p)? {
            match &id {
                None => id = Some(row.study.clone()),
                Some(i) if *i != row.study => refuse!(
                    "{}: run {} is of study {}, the others of {i}: merge the shards of one study",
                    p.display(),
                    row.index,
                    row.study
                ),
                Some(_) => {}
            }
            if let Some(first) = seen.insert(row.index, p.clone()) {
                refuse!(
                    "run {} is in {} and in {}: a shard given twice?",
                    row.index,
                    first.display(),
                    p.display()
                );
            }
            rows.push(row);
        }
    }
    let Some(id) = id else {
        refuse!("the shards hold no runs")
    };
    // Every row says how many runs the study has; rows of older versions (0) fall back to
    // the highest index seen.
    let counts: BTreeSet<usize> = rows.iter().map(|r| r.study_runs).collect();
    if counts.len() > 1 {
        refuse!("the shards disagree on how many runs the study has ({counts:?}): merge the shards of one study");
    }
    let study_runs = match counts.first() {
        Some(&n) if n > 0 => n,
        _ => seen.keys().max().map_or(0, |m| m + 1),
    };
    if let Some(beyond) = seen.keys().find(|&&i| i >= study_runs) {
        refuse!(
            "run {beyond} is beyond the study's {study_runs} runs: merge the shards of one study"
        );
    }
    let missing: Vec<usize> = (0..study_runs).filter(|i| !seen.contains_key(i)).collect();
    if !missing.is_empty() {
        let listed: Vec<String> = missing.iter().take(20).map(|i| i.to_string()).collect();
        refuse!(
            "{} of the study's {study_runs} runs are in none of the {} shard(s) (runs {}{}): a shard is missing or unfinished (finish it with --resume)",
            missing.len(),
            shards.len(),
            listed.join(", "),
            if missing.len() > 20 { ", …" } else { "" }
        );
    }
    std::fs::create_dir_all(out).map_err(|source| Error::File {
        path: out.to_path_buf(),
        what: "cannot create the study folder",
        source,
    })?;
    let rows_path = out.join("runs.jsonl");
    let mut text = String::new();
    let mut sorted = rows;
    sorted.sort_by_key(|r| r.index);
    for r in &sorted {
        text += &serde_json::to_string(r).map_err(|e| Error::Request(e.to_string()))?;
        text.push('\n');
    }
    write_file(&rows_path, text)?;
    summarise(id, sorted, rows_path, Some(out), study_runs, None, 0)
}

impl std::fmt::Display for StudyReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let shard = match self.shard {
            Some((i, n)) => format!(
                ", shard {i}/{n} of a study of {} runs (its rows only: `honeycut merge` writes the study)",
                self.study_runs
            ),
            None => String::new(),
        };
        writeln!(
            f,
            "study {}: {} runs{shard}{}",
            self.study,
            self.runs,
            if self.resumed > 0 {
                format!(" ({} carried over)", self.resumed)
            } else {
                String::new()
            }
        )?;
        writeln!(
            f,
            "  clean (no problem point)         {}",
            self.clean.describe()
        )?;
        let kinds: Vec<String> = self
            .flagged_by_kind
            .iter()
            .map(|(k, c)| format!("{k} in {} runs ({} points)", c.runs, c.points))
            .collect();
        writeln!(
            f,
            "  came free with flagged problems  {}{}",
            self.came_free_flagged.describe(),
            if kinds.is_empty() {
                String::new()
            } else {
                format!(": {}", kinds.join(", "))
            }
        )?;
        let failed: Vec<String> = self
            .failed_by_outcome
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        writeln!(
            f,
            "  failed                           {}{}",
            self.failed,
            if failed.is_empty() {
                String::new()
            } else {
                format!(": {}", failed.join(", "))
            }
        )?;
        writeln!(
            f,
            "  the part came free in            {}",
            self.came_free.describe()
        )?;
        if let Some(go) = &self.go {
            writeln!(f, "  go under the error budget        {}", go.describe())?;
        }
        for (name, table) in [("core", &self.by_core), ("pattern", &self.by_pattern)] {
            for (k, g) in table {
                writeln!(
                    f,
                    "  {name:<7} {k:<24} {:>4} runs  clean {:>5.1} % ({:.1}–{:.1} %)  came free {:>5.1} %",
                    g.runs,
                    100.0 * g.clean.rate,
                    100.0 * g.clean.interval_95[0],
                    100.0 * g.clean.interval_95[1],
                    100.0 * g.came_free.rate,
                )?;
            }
        }
        let d = |name: &str, x: &Distribution, unit: &str, places: usize| {
            format!(
                "  {name:<20} median {:.p$}{unit}, p5 {:.p$}, p95 {:.p$}, max {:.p$}\n",
                x.p50,
                x.p05,
                x.p95,
                x.max,
                p = places
            )
        };
        f.write_str(&d("cuts", &self.cuts, "", 0))?;
        f.write_str(&d("problem points", &self.problem_points, "", 0))?;
        f.write_str(&d("double-wall cuts", &self.double_wall_cuts, "", 0))?;
        f.write_str(&d("largest deviation", &self.max_deviation_mm, " mm", 2))?;
        f.write_str(&d("closest node", &self.min_node_distance_mm, " mm", 3))?;
        if let Some(x) = &self.riskiest_cut {
            f.write_str(&d("riskiest cut", x, "", 4))?;
        }
        if let Some(x) = &self.job_risk {
            f.write_str(&d("job risk", x, "", 4))?;
        }
        f.write_str(&d("worst damage", &self.max_damage, "", 3))?;
        f.write_str(&d("cycle time", &self.cycle_time_s, " s", 1))?;
        if let Some(x) = &self.scan_node_rms_mm {
            f.write_str(&d("scan node RMS", x, " mm", 4))?;
        }
        if let Some(x) = &self.scan_wall_recall {
            f.write_str(&d("scan wall recall", x, "", 4))?;
        }
        for (title, list, of) in [
            ("failed", &self.failed_runs, self.failed),
            (
                "came free, the most flagged problems",
                &self.flagged_runs,
                self.came_free_flagged.count,
            ),
        ] {
            if list.is_empty() {
                continue;
            }
            writeln!(f, "  {title} ({} of {of} shown):", list.len().min(5))?;
            for r in list.iter().take(5) {
                writeln!(
                    f,
                    "    run {} {} ({}): {}",
                    r.index,
                    erased::Tag::tag(&r.outcome),
                    why(r),
                    r.reproduce
                )?;
            }
        }
        let mut files = format!("  rows {}", self.rows_file.display());
        if let Some(p) = &self.summary_file {
            files += &format!(", summary {}", p.display());
        }
        if let Some(p) = &self.report_file {
            files += &format!(", report {}", p.display());
        }
        writeln!(f, "{files}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_seeds_depend_on_the_study_and_the_index_only() {
        assert_eq!(block_seed(1, 5), block_seed(1, 5));
        let seeds: BTreeSet<u64> = (0..1000).map(|i| block_seed(1, i)).collect();
        assert_eq!(seeds.len(), 1000);
        assert_ne!(block_seed(1, 5), block_seed(2, 5));
    }
}
