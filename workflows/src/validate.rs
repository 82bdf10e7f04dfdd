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

use crate::checker::{check_budget, check_rules, still_attached};
use crate::error::{refuse, write_file};
use crate::progress::{Progress, Step};
use crate::settings::SettingsSource;
use crate::statistics::wilson;
use crate::{Error, Result};
use driver::emulator::Faults;
use driver::runner::{self, RunOptions};
use physics::scorer::{PhysicsScorer, PlungeAt, PlungeModel};
use planner::plan::Plan;
use scenes::generate::Preset;
use scenes::geom::Vec2;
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

/// What one run needs.
struct RunSpec<'a> {
    study: &'a str,
    study_runs: usize,
    index: usize,
    core: &'a Core,
    pattern: &'a str,
    block_seed: Option<u64>,
    request: &'a StudyRequest,
    settings: &'a planner::Settings,
    scratch: &'a Path,
}

/// One run: generate, plan, check, score, cut on the twin. Never fails: what went wrong
/// is the row's outcome.
fn one_run(s: &RunSpec, pattern: &scenes::pattern::Pattern) -> RunRow {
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

/// The study's summary from its rows; with `out`, written there with the report and the
/// Parquet table (a shard's summary is not written: `merge` writes the study's).
fn summarise(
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

mod erased {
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
fn report_page(r: &StudyReport, rows: &[RunRow]) -> String {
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
fn why(r: &RunRow) -> String {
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
