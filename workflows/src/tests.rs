//! The workflows called directly, as the console calls them: no binary, no clap.

use crate::generate::{generate, GenerateRequest};
use crate::machine::{run, RunRequest, Target};
use crate::plan::{plan, PlanRequest};
use crate::score::{score, ScoreRequest};
use crate::settings::SettingsSource;
use crate::simulate::{simulate, SimulateRequest};
use crate::{Cancel, Error, Quiet};
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("honeycut-workflows-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

/// A small typical block and a plan on it, with its program.
fn planned(dir: &std::path::Path) -> (PathBuf, PathBuf, PathBuf) {
    let quiet = Quiet::default();
    let block = dir.join("block.json");
    generate(
        &GenerateRequest {
            seed: 3,
            size_mm: [650.0, 560.0],
            output: block.clone(),
            ..Default::default()
        },
        &quiet,
    )
    .expect("generate");
    let (plan_file, gcode) = (dir.join("plan.json"), dir.join("part.nc"));
    let r = plan(
        &PlanRequest {
            block: block.clone().into(),
            pattern: "builtin:flange".into(),
            settings: SettingsSource {
                file: None,
                set: vec!["search.shifts=2".into()],
            },
            output: Some(plan_file.clone()),
            gcode: Some(gcode.clone()),
            ..Default::default()
        },
        &quiet,
    )
    .expect("plan");
    assert!(
        r.cuts > 20 && r.cycle_time_s.is_some_and(|t| t > 0.0),
        "{r}"
    );
    (block, plan_file, gcode)
}

#[test]
fn plan_score_and_simulate_compose_without_the_cli() {
    let dir = scratch("compose");
    let (block, plan_file, gcode) = planned(&dir);
    let quiet = Quiet::default();
    let s = score(
        &ScoreRequest {
            block: block.clone(),
            plan: plan_file.clone(),
            csv: Some(dir.join("scores.csv")),
            ..Default::default()
        },
        &quiet,
    )
    .expect("score");
    // Every cut simulated, but the second plunge on a wall cut at both ends, which meets
    // its wall severed by the first (and says so).
    let severed_before = s
        .failed
        .iter()
        .filter(|(_, why)| why.contains("was severed by cut"))
        .count();
    assert_eq!(s.simulated + severed_before, s.cuts, "{s}");
    assert_eq!(s.failed.len(), severed_before, "{s}");
    assert!(s.mean_damage > 0.0 && s.mean_damage.is_finite(), "{s}");
    // A planned part's cuts bend no wall past yield and open no bond.
    assert!(
        s.set_walls.is_empty() && s.opened_bonds.is_empty() && !s.independent,
        "{s}"
    );
    let damage = crate::score::read_damage(&dir.join("scores.csv")).expect("csv");
    assert_eq!(damage.len(), s.simulated);
    let sim = simulate(
        &SimulateRequest {
            gcode,
            plan: Some(plan_file.into()),
            block: Some(block.into()),
            ..Default::default()
        },
        &quiet,
    )
    .expect("simulate");
    assert_eq!(sim.plunges, s.cuts);
    assert!(sim.worst_plunge_error_mm.is_some_and(|e| e < 1e-3), "{sim}");
    // Each executed plunge on the block as the ones before left it: the same cuts in the
    // same order as `score`, so the same mean damage.
    let ph = sim.physics.expect("physics");
    assert_eq!(ph.walls_set, 0, "walls left set on a planned part");
    assert!(
        (ph.mean_damage - s.mean_damage).abs() < 1e-3,
        "{} vs {}",
        ph.mean_damage,
        s.mean_damage
    );
}

#[test]
fn a_cancelled_score_stops_and_says_so() {
    let dir = scratch("cancel-score");
    let (block, plan_file, _) = planned(&dir);
    let quiet = Quiet {
        stop: Cancel::new(),
    };
    quiet.stop.set();
    let e = score(
        &ScoreRequest {
            block,
            plan: plan_file,
            ..Default::default()
        },
        &quiet,
    )
    .expect_err("cancelled");
    assert!(matches!(e, Error::Cancelled { .. }), "{e}");
}

#[test]
fn a_stopped_twin_job_ends_knife_up_and_resumes_from_its_journal() {
    let dir = scratch("stop-resume");
    let (_, _, gcode) = planned(&dir);
    let quiet = Quiet::default();
    let stop = quiet.stop.clone();
    // At real time the job takes a minute; stop it after a moment, as the operator would.
    let stopper = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(1500));
        stop.set();
    });
    let journal = dir.join("job.journal.json");
    let mut r = RunRequest {
        target: Target::Twin {
            speed: 1.0,
            faults: Default::default(),
        },
        gcode: Some(gcode.clone()),
        journal: Some(journal.clone()),
        ..Default::default()
    };
    // A fresh twin is locked until homed, as a controller at power-on: without Home it
    // refuses, and nothing moves.
    let e = run(&r, &Quiet::default()).expect_err("locked");
    assert!(
        matches!(&e, Error::Run(driver::runner::RunError::MustHome { .. }))
            && e.to_string().contains("nothing has moved"),
        "{e}"
    );
    r.home = true;
    let e = run(&r, &quiet).expect_err("stopped");
    stopper.join().expect("stopper");
    match &e {
        Error::Run(driver::runner::RunError::Stopped {
            knife_up,
            cuts_done,
            cuts_total,
            ..
        }) => assert!(*knife_up && cuts_done < cuts_total, "{e}"),
        other => panic!("expected the safe stop, got {other}"),
    }
    let j = driver::journal::Journal::load(&journal).expect("journal");
    assert_eq!(j.knife_up, Some(true));
    let resumed = run(
        &RunRequest {
            target: Target::Twin {
                speed: 0.0,
                faults: Default::default(),
            },
            gcode: Some(gcode),
            resume: Some(journal),
            home: true,
            ..Default::default()
        },
        &Quiet::default(),
    )
    .expect("resume");
    assert_eq!(resumed.report.cuts_done, resumed.report.cuts_total);
    assert!(resumed.report.resumed_after.is_some());
}

#[test]
fn bad_settings_and_files_are_named() {
    let dir = scratch("bad");
    let (block, _, _) = planned(&dir);
    let quiet = Quiet::default();
    let e = plan(
        &PlanRequest {
            block: block.clone().into(),
            settings: SettingsSource {
                file: None,
                set: vec!["cut.knife_widht_mm=4".into()],
            },
            ..Default::default()
        },
        &quiet,
    )
    .expect_err("bad key");
    assert!(e.to_string().contains("knife_widht_mm"), "{e}");
    let e = score(
        &ScoreRequest {
            block,
            plan: dir.join("missing.json"),
            ..Default::default()
        },
        &quiet,
    )
    .expect_err("missing plan");
    assert!(e.to_string().contains("missing.json"), "{e}");
}

#[test]
fn requests_round_trip_through_json_and_take_their_defaults() {
    let r: PlanRequest =
        serde_json::from_str(r#"{"block": "b.json", "pattern": "builtin:flange"}"#)
            .expect("partial request");
    assert_eq!(r.scorer, crate::plan::Scorer::Geometric);
    assert_eq!(r.hold_down, crate::settings::HoldDownRequest::default());
    let back: PlanRequest =
        serde_json::from_str(&serde_json::to_string(&r).expect("json")).expect("parse");
    assert_eq!(back, r);
    assert!(serde_json::from_str::<PlanRequest>(r#"{"blok": "b.json"}"#).is_err());
}

/// A study of four runs (two presets, two blocks each) on a block the flange fits.
fn study(out: PathBuf) -> crate::validate::StudyRequest {
    crate::validate::StudyRequest {
        patterns: vec!["builtin:flange".into()],
        presets: vec![
            scenes::generate::Preset::Typical,
            scenes::generate::Preset::Harsh,
        ],
        seeds: 2,
        study_seed: 11,
        size_mm: [650.0, 560.0],
        settings: SettingsSource {
            file: None,
            set: vec!["search.shifts=2".into()],
        },
        out,
        ..Default::default()
    }
}

/// Stops the study after `after` runs.
struct StopAfter {
    after: u64,
    done: std::sync::atomic::AtomicU64,
}

impl crate::Progress for StopAfter {
    fn set(&self, done: u64) {
        self.done.store(done, std::sync::atomic::Ordering::Relaxed);
    }
    fn cancelled(&self) -> bool {
        self.done.load(std::sync::atomic::Ordering::Relaxed) >= self.after
    }
}

#[test]
fn a_study_is_the_same_however_it_is_sharded_or_stopped() {
    use crate::validate::{merge, read_rows, validate};
    let dir = scratch("study");
    let whole = validate(&study(dir.join("whole")), &Quiet::default()).expect("study");
    assert_eq!(whole.runs, 4);
    // The report opens offline: one page, its plots inline.
    let page =
        std::fs::read_to_string(whole.report_file.as_ref().expect("a report")).expect("report");
    assert!(
        page.matches("<svg").count() >= 8 && page.contains("4 runs"),
        "{page}"
    );
    // Rows come in the order runs finish; the study is the set of them.
    let sorted = |mut rows: Vec<crate::validate::RunRow>| {
        rows.sort_by_key(|r| r.index);
        rows
    };
    let rows = sorted(read_rows(&whole.rows_file).expect("rows"));
    assert_eq!(rows.len(), 4);
    // Every run is in one of the three classes, which the summary counts; every plan had
    // its Monte Carlo.
    assert!(rows
        .iter()
        .all(|r| r.study_runs == 4 && r.class == r.outcome.class()));
    assert_eq!(
        whole.clean.count + whole.came_free_flagged.count + whole.failed,
        4
    );
    assert!(rows.iter().all(|r| r
        .risk
        .as_ref()
        .is_some_and(|k| k.trials == crate::validate::DEFAULT_TRIALS)));
    assert_eq!(whole.go.as_ref().map(|g| g.runs), Some(4));
    assert!(page.contains("Came free with flagged problems") && page.contains("Clean"));
    // The rows as Parquet, read back with the parquet crate's own reader.
    {
        use arrow_array::cast::AsArray;
        let file = std::fs::File::open(dir.join("whole/runs.parquet")).expect("parquet");
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .expect("parquet")
            .build()
            .expect("reader");
        let batches: Vec<_> = reader.map(|b| b.expect("batch")).collect();
        assert_eq!(batches.iter().map(|b| b.num_rows()).sum::<usize>(), 4);
        let cuts: Vec<u64> = batches
            .iter()
            .flat_map(|b| {
                b.column_by_name("cuts")
                    .expect("cuts")
                    .as_primitive::<arrow_array::types::UInt64Type>()
                    .values()
                    .to_vec()
            })
            .collect();
        assert_eq!(cuts, rows.iter().map(|r| r.cuts as u64).collect::<Vec<_>>());
    }
    // Every run was planned, checked by the independent checker, scored and cut.
    for r in &rows {
        assert!(
            r.cuts > 100 && r.cycle_time_s > 0.0 && r.max_damage > 0.0,
            "{r:?}"
        );
        assert!(r.violations.is_empty(), "{:?}", r.violations);
        assert_eq!(
            r.uncut_walls, 0,
            "run {}: the part did not come free",
            r.index
        );
    }
    // In two shards, merged.
    let shards: Vec<PathBuf> = (0..2)
        .map(|i| {
            let r = crate::validate::StudyRequest {
                shard: Some((i, 2)),
                ..study(dir.join("sharded"))
            };
            validate(&r, &Quiet::default()).expect("shard").rows_file
        })
        .collect();
    // A shard writes only its rows: the study's summary and report are merge's.
    assert!(
        !dir.join("sharded/summary.json").exists() && !dir.join("sharded/report.html").exists()
    );
    let merged = merge(&shards, &dir.join("merged")).expect("merge");
    assert_eq!(sorted(read_rows(&merged.rows_file).expect("rows")), rows);
    assert_eq!(merged.clean, whole.clean);
    assert_eq!(merged.came_free, whole.came_free);
    assert_eq!(merged.study, whole.study);
    // A shard whose last run is missing (its rows file cut short): merge names the run.
    let cut_short = dir.join("cut-short.jsonl");
    let text = std::fs::read_to_string(&shards[1]).expect("shard");
    let mut lines: Vec<&str> = text.lines().collect();
    lines.sort_by_key(|l| {
        serde_json::from_str::<serde_json::Value>(l).expect("row")["index"].as_u64()
    });
    std::fs::write(&cut_short, lines[..lines.len() - 1].join("\n") + "\n").expect("write");
    let last = merge(&[shards[0].clone(), cut_short], &dir.join("m5")).expect_err("last missing");
    assert!(last.to_string().contains("(runs 3)"), "{last}");
    // Stopped after one run, then resumed.
    let stop = StopAfter {
        after: 1,
        done: Default::default(),
    };
    let e = validate(&study(dir.join("stopped")), &stop).expect_err("stopped");
    assert!(matches!(e, Error::Cancelled { .. }), "{e}");
    // The runs under way when the stop came finish and are kept (one a core).
    let kept = read_rows(&dir.join("stopped/runs.jsonl"))
        .expect("rows")
        .len();
    assert!((1..4).contains(&kept), "{kept} runs kept");
    let resumed = validate(
        &crate::validate::StudyRequest {
            resume: true,
            ..study(dir.join("stopped"))
        },
        &Quiet::default(),
    )
    .expect("resume");
    assert_eq!(resumed.resumed, kept);
    assert_eq!(sorted(read_rows(&resumed.rows_file).expect("rows")), rows);
    // What merge refuses: a shard given twice, a shard missing, another study's shard.
    let twice = merge(&[shards[0].clone(), shards[0].clone()], &dir.join("m2")).expect_err("twice");
    assert!(twice.to_string().contains("twice"), "{twice}");
    let missing = merge(&shards[1..], &dir.join("m3")).expect_err("missing");
    assert!(missing.to_string().contains("missing"), "{missing}");
    let other = validate(
        &crate::validate::StudyRequest {
            study_seed: 12,
            seeds: 1,
            presets: vec![scenes::generate::Preset::Typical],
            shard: Some((0, 2)),
            ..study(dir.join("other"))
        },
        &Quiet::default(),
    )
    .expect("other study");
    let mixed = merge(&[shards[0].clone(), other.rows_file], &dir.join("m4")).expect_err("mixed");
    assert!(mixed.to_string().contains("of study"), "{mixed}");
    // Resuming into another study's folder is refused.
    let wrong = validate(
        &crate::validate::StudyRequest {
            resume: true,
            study_seed: 99,
            ..study(dir.join("whole"))
        },
        &Quiet::default(),
    )
    .expect_err("another study");
    assert!(wrong.to_string().contains("not this one"), "{wrong}");
}

#[test]
fn with_machine_error_the_cuts_land_where_the_errors_put_them_and_the_checker_sees_it() {
    use crate::validate::{read_rows, validate, OutcomeClass};
    let dir = scratch("machine-error");
    // A machine whose positioning error (a 95 % bound) is 3 mm, its plans made for it:
    // cut exactly, the checker finds nothing; cut where the errors put the cuts, the same
    // plans' cuts land off their walls and in nodes' zones, and the checker says so.
    let exact = crate::validate::StudyRequest {
        presets: vec![scenes::generate::Preset::Typical],
        seeds: 1,
        trials: 0,
        settings: SettingsSource {
            file: None,
            set: vec![
                "search.shifts=2".into(),
                "cut.positioning_error_mm=3".into(),
            ],
        },
        ..study(dir.join("exact"))
    };
    let sloppy = crate::validate::StudyRequest {
        machine_error: true,
        out: dir.join("sloppy"),
        ..exact.clone()
    };
    let rows = |r: &crate::validate::StudyRequest| {
        read_rows(&validate(r, &Quiet::default()).expect("study").rows_file).expect("rows")
    };
    let (a, b) = (rows(&exact), rows(&sloppy));
    assert_eq!(a[0].plan_digest, b[0].plan_digest, "the same plan");
    assert!(a[0].violations.is_empty(), "{:?}", a[0].violations);
    assert_eq!(b[0].class, OutcomeClass::Failed, "{:?}", b[0]);
    assert!(
        b[0].violations.len() > 10
            && b[0]
                .violations
                .iter()
                .any(|v| v.contains("misses its wall") || v.contains("from a node")),
        "{:?}",
        b[0].violations
    );
    assert!(
        b[0].reproduce.contains("--machine-error"),
        "{}",
        b[0].reproduce
    );
}

#[test]
fn an_unknown_setting_lists_the_valid_ones() {
    let e = SettingsSource {
        file: None,
        set: vec!["cut.knife_angle=20".into()],
    }
    .load()
    .expect_err("unknown");
    let m = e.to_string();
    assert!(
        m.contains("knife_angle_limit_deg") && m.contains("node_clearance_mm"),
        "{m}"
    );
}

#[test]
fn a_sweep_runs_the_same_blocks_at_every_value_and_recommends_with_its_evidence() {
    let dir = scratch("sweep");
    let r = crate::sweep::SweepRequest {
        study: crate::validate::StudyRequest {
            presets: vec![scenes::generate::Preset::Typical],
            seeds: 1,
            ..study(dir.join("sweep"))
        },
        setting: "cut.max_deviation_mm".into(),
        values: vec![3.0, 5.0],
        second: None,
    };
    let s = crate::sweep::sweep(&r, &Quiet::default()).expect("sweep");
    assert_eq!(s.points.len(), 2);
    let seeds = |v: f64| -> Vec<Option<u64>> {
        crate::validate::read_rows(&dir.join(format!("sweep/cut.max_deviation_mm={v}/runs.jsonl")))
            .expect("rows")
            .iter()
            .map(|r| r.block_seed)
            .collect()
    };
    assert_eq!(seeds(3.0), seeds(5.0), "every value meets the same blocks");
    // One run a value resolves nothing: the sweep says so and recommends nothing.
    assert!(
        s.recommended.is_none()
            && (s.no_effect || s.recommendation.contains("no value was resolved")),
        "{}",
        s.recommendation
    );
    assert!(s
        .plots
        .iter()
        .all(|p| std::fs::read_to_string(p).is_ok_and(|t| t.contains("<svg"))));
    let csv = std::fs::read_to_string(&s.table_file).expect("csv");
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let bad = crate::sweep::sweep(
        &crate::sweep::SweepRequest {
            setting: "cut.no_such".into(),
            ..r.clone()
        },
        &Quiet::default(),
    )
    .expect_err("unknown setting");
    assert!(bad.to_string().contains("knife_width_mm"), "{bad}");
}

#[test]
fn a_plan_without_errors_is_a_go_and_a_coarse_scan_makes_it_a_no_go() {
    use crate::risk::{plan_risk, PlanRiskRequest};
    let dir = scratch("risk");
    let quiet = Quiet::default();
    let (block, _, _) = planned(&dir);
    let plan_file = dir.join("exact.json");
    plan(
        &PlanRequest {
            block: block.clone().into(),
            pattern: "builtin:flange".into(),
            settings: SettingsSource {
                file: None,
                set: vec![
                    "search.shifts=2".into(),
                    "cut.positioning_error_mm=0".into(),
                    "cut.angle_error_deg=0".into(),
                ],
            },
            output: Some(plan_file.clone()),
            ..Default::default()
        },
        &quiet,
    )
    .expect("plan");
    let exact = PlanRiskRequest {
        plan: plan_file.into(),
        block: block.into(),
        trials: 20,
        node_error_mm: Some(0.0),
        knife_width_tolerance_mm: Some(0.0),
        ..Default::default()
    };
    let r = plan_risk(&exact, &quiet).expect("risk");
    assert!(r.go && r.at_risk.is_empty() && r.job_risk == 0.0, "{r}");
    // A scan ten times coarser than a cut's distance from its node: cuts land in the node
    // zone, and the same seed gives the same answer.
    let coarse = PlanRiskRequest {
        node_error_mm: Some(0.5),
        ..exact
    };
    let r = plan_risk(&coarse, &quiet).expect("risk");
    assert!(!r.go && r.at_risk.iter().any(|c| c.node_zone > 0.0), "{r}");
    assert_eq!(
        plan_risk(&coarse, &quiet).expect("again").at_risk,
        r.at_risk
    );
}

#[test]
fn a_two_setting_sweep_runs_every_pair() {
    let dir = scratch("grid");
    let r = crate::sweep::SweepRequest {
        study: crate::validate::StudyRequest {
            presets: vec![scenes::generate::Preset::Typical],
            seeds: 1,
            ..study(dir.join("grid"))
        },
        setting: "cut.max_deviation_mm".into(),
        values: vec![3.0, 5.0],
        second: Some(("cut.node_clearance_mm".into(), vec![0.5, 0.7])),
    };
    let s = crate::sweep::sweep(&r, &Quiet::default()).expect("sweep");
    let pairs: Vec<(f64, Option<f64>)> =
        s.points.iter().map(|p| (p.value, p.second_value)).collect();
    assert_eq!(
        pairs,
        vec![
            (3.0, Some(0.5)),
            (3.0, Some(0.7)),
            (5.0, Some(0.5)),
            (5.0, Some(0.7))
        ]
    );
    assert!(s.recommended.is_none() && s.recommended_second.is_none());
    let csv = std::fs::read_to_string(&s.table_file).expect("csv");
    assert!(
        csv.starts_with("cut.max_deviation_mm,cut.node_clearance_mm,"),
        "{csv}"
    );
    // One line a value of the second setting in every plot.
    let plot = std::fs::read_to_string(&s.plots[2]).expect("plot");
    assert!(
        plot.contains("cut.node_clearance_mm = 0.5")
            && plot.contains("cut.node_clearance_mm = 0.7")
    );
}

#[test]
fn a_scanned_study_plans_on_the_camera_map_and_cuts_the_true_block() {
    use crate::validate::{read_rows, validate, Outcome};
    let dir = scratch("scanned-study");
    let part = dir.join("plate.json");
    std::fs::write(
        &part,
        r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[0,0],[90,0],[90,60],[0,60]]}]}"#,
    )
    .expect("write");
    let r = crate::validate::StudyRequest {
        patterns: vec![part.display().to_string()],
        presets: vec![
            scenes::generate::Preset::Typical,
            scenes::generate::Preset::Harsh,
        ],
        seeds: 1,
        study_seed: 5,
        size_mm: [180.0, 140.0],
        scan: true,
        out: dir.join("study"),
        ..Default::default()
    };
    let report = validate(&r, &Quiet::default()).expect("study");
    let rows = read_rows(&report.rows_file).expect("rows");
    assert_eq!(rows.len(), 2);
    for row in &rows {
        let s = row.scan.as_ref().expect("every run scanned");
        // The scan's own figures, as `honeycut scan --report` measures them (the scanning
        // tests hold the mean over many scans to 0.03 mm; one scan of a harsh block may
        // come near it).
        assert!(
            s.frames > 4 && s.node_rms_mm < 0.05 && s.wall_recall > 0.99,
            "{s:?}"
        );
        assert!(row.cuts > 10, "{row:?}");
        // Checked on the true block: every cut's edge crosses a true wall, clear of nodes.
        assert!(row.violations.is_empty(), "{:?}", row.violations);
        assert_eq!(row.uncut_walls, 0, "{row:?}");
        assert_ne!(row.outcome, Outcome::Failed, "{row:?}");
        assert!(row.reproduce.ends_with(" --scan"), "{}", row.reproduce);
    }
    let scans = report.scan_node_rms_mm.as_ref().expect("scan figures");
    assert!(scans.count == 2 && scans.max < 0.05, "{scans:?}");
    // The same study without the scan is another study (its rows cannot be resumed into it).
    let plain = crate::validate::StudyRequest {
        scan: false,
        resume: true,
        ..r.clone()
    };
    let e = validate(&plain, &Quiet::default()).expect_err("another study");
    assert!(e.to_string().contains("not this one"), "{e}");
}

#[test]
fn the_checker_finds_the_cuts_a_plan_misses_on_a_block_that_is_not_its_map() {
    // A plan made on a map checked against the block as it is: where the map is right,
    // nothing is broken; where the block lies 2 mm off the map (a scan off by that much),
    // cuts miss their walls or land in a node's zone, and the checker names them.
    let g =
        scenes::generate::generate(&scenes::generate::Preset::Typical.params(), 200.0, 160.0, 3)
            .expect("block");
    let pattern = scenes::pattern::from_json_str(
        r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[0,0],[90,0],[90,60],[0,60]]}]}"#,
        "plate",
        &Default::default(),
    )
    .expect("pattern");
    let settings = planner::Settings::default();
    let geometric = planner::scorer::GeometricScorer {
        optimal_node_distance_mm: settings.cut.optimal_node_distance_mm(),
    };
    let plan = planner::plan(&g.block, &pattern, &settings, &geometric).expect("plan");
    let clean = plan.cuts.iter().filter(|c| c.problems.is_empty()).count();
    assert!(clean > 10);
    assert!(crate::checker::check_rules(&g.block, &plan, &settings).is_empty());
    let mut moved = g.block.clone();
    let shift = scenes::geom::Vec2::new(2.0, 1.5);
    for n in &mut moved.nodes {
        *n = *n + shift;
    }
    for w in &mut moved.walls {
        for p in &mut w.points {
            *p = *p + shift;
        }
    }
    let broken = crate::checker::check_rules(&moved, &plan, &settings);
    assert!(
        broken.len() >= clean / 4
            && broken
                .iter()
                .any(|v| v.contains("misses its wall") || v.contains("from a node")),
        "{} of {clean} cuts: {broken:?}",
        broken.len()
    );
}

#[test]
fn a_row_with_measures_a_run_did_not_reach_reads_back() {
    // A part that does not fit has no deviation, no damage, no cycle time: NaN, which JSON
    // writes as null; the row must read back (resume and merge read every row).
    let dir = scratch("nan-row");
    let r = crate::validate::StudyRequest {
        patterns: vec!["builtin:flange".into()],
        seeds: 1,
        size_mm: [200.0, 200.0],
        out: dir.join("study"),
        ..Default::default()
    };
    let report = crate::validate::validate(&r, &Quiet::default()).expect("study");
    let rows = crate::validate::read_rows(&report.rows_file).expect("rows read back");
    assert_eq!(rows[0].outcome, crate::validate::Outcome::DoesNotFit);
    assert!(rows[0].max_deviation_mm.is_nan() && rows[0].cycle_time_s.is_nan());
    let again = crate::validate::validate(
        &crate::validate::StudyRequest { resume: true, ..r },
        &Quiet::default(),
    )
    .expect("resumed");
    assert_eq!(again.resumed, 1);
}

#[test]
fn a_held_link_keeps_the_twin_as_the_last_step_left_it_and_runs_the_job_there() {
    use crate::controller::{connect, connect_on, ConnectRequest, MachineAction};
    use crate::link::Link;
    let dir = scratch("held-link");
    let (_, _, gcode) = planned(&dir);
    let quiet = Quiet::default();
    let twin = Target::Twin {
        speed: 0.0,
        faults: Default::default(),
    };
    let ask = |action| ConnectRequest {
        target: twin.clone(),
        action,
        ..Default::default()
    };
    let mut link = Link::default();
    let homed = connect_on(&mut link, &ask(Some(MachineAction::Home)), &quiet).expect("home");
    let jog = MachineAction::Jog {
        axis: 1,
        distance: 40.0,
    };
    connect_on(&mut link, &ask(Some(jog)), &quiet).expect("jog");
    let now = connect_on(&mut link, &ask(None), &quiet).expect("status");
    assert!(link.connected());
    assert!(
        (now.work_mm[1] - homed.work_mm[1] - 40.0).abs() < 1e-6,
        "{:?} after {:?}",
        now.work_mm,
        homed.work_mm
    );
    // One step on a link of its own: a fresh twin, where it started.
    let fresh = connect(&ask(None)).expect("fresh");
    assert!(
        (fresh.work_mm[1] - now.work_mm[1]).abs() > 39.0,
        "{:?}",
        fresh.work_mm
    );
    // The job runs on the held twin, from where the jog left it, and the twin is kept.
    let report = crate::machine::run_on(
        &mut link,
        &RunRequest {
            target: twin.clone(),
            gcode: Some(gcode),
            journal: Some(dir.join("held.journal.json")),
            record: crate::machine::RecordRequest {
                save: Some(dir.join("held.rrd")),
                ..Default::default()
            },
            ..Default::default()
        },
        &quiet,
    )
    .expect("run");
    assert_eq!(report.report.cuts_done, report.report.cuts_total);
    // A clean twin job from where a jog left the head is no deviation from the twin's run
    // (the console warns at 0.5 mm): the approach is measured from where the head stood,
    // and the comparison follows the job's progress, not the clock.
    let worst = report.worst_deviation_mm.expect("a live comparison");
    assert!(
        worst < 0.05,
        "worst deviation {worst} mm on a clean twin job"
    );
    assert!(!report.report.homed, "the held twin was homed already");
    let after = connect_on(&mut link, &ask(None), &quiet).expect("status");
    assert!(
        report.machine_time_s.is_some_and(|t| t > 0.0),
        "{:?}",
        report.machine_time_s
    );
    assert_eq!(after.state.format(), "Idle");
    link.close();
    assert!(link.target().is_none());
}

#[test]
fn a_scan_on_a_held_link_carries_the_camera_on_that_machine() {
    use crate::controller::{connect_on, ConnectRequest, MachineAction};
    use crate::link::Link;
    use crate::scan::{scan, scan_on, ScanRequest, TwinScene};
    let dir = scratch("scan-on-link");
    let quiet = Quiet::default();
    let block = dir.join("block.json");
    generate(
        &GenerateRequest {
            seed: 2,
            size_mm: [120.0, 100.0],
            output: block.clone(),
            ..Default::default()
        },
        &quiet,
    )
    .expect("generate");
    let twin = Target::Twin {
        speed: 0.0,
        faults: Default::default(),
    };
    let ask = |action| ConnectRequest {
        target: twin.clone(),
        action,
        ..Default::default()
    };
    let request = ScanRequest {
        block: Some(block.clone()),
        region_mm: Some([10.0, 10.0, 50.0, 40.0]),
        output: Some(dir.join("map.json")),
        report: true,
        twin: TwinScene {
            optics: vision::twin::scene::Optics::Flat,
            ..Default::default()
        },
        ..Default::default()
    };
    // Without a connected link: a twin of its own, as the CLI's scan.
    let mut link = Link::default();
    let own = scan_on(&mut link, &request, &quiet).expect("scan");
    assert_eq!(own.moved_by, "the machine twin");
    assert!(link.target().is_none(), "the scan opened no link");
    // On the held twin: it carries the camera from where the operator left it (homed,
    // jogged 20 mm along X) and stays connected where the scan ended.
    connect_on(&mut link, &ask(Some(MachineAction::Home)), &quiet).expect("home");
    let jog = MachineAction::Jog {
        axis: 0,
        distance: 20.0,
    };
    let before = connect_on(&mut link, &ask(Some(jog)), &quiet).expect("jog");
    let held = scan_on(&mut link, &request, &quiet).expect("scan on the link");
    assert!(held.moved_by.contains("held link"), "{}", held.moved_by);
    assert_eq!(held.frames, own.frames);
    let after = connect_on(&mut link, &ask(None), &quiet).expect("status");
    assert!(link.connected());
    assert_eq!(after.state.format(), "Idle");
    let moved = ((after.work_mm[0] - before.work_mm[0]).powi(2)
        + (after.work_mm[1] - before.work_mm[1]).powi(2))
    .sqrt();
    assert!(
        moved > 5.0,
        "the held head did not move: {:?} then {:?}",
        before.work_mm,
        after.work_mm
    );
    // The same map either way (the same twin camera and seed).
    assert_eq!(held.nodes, own.nodes);
    // A port of its own while the link is held is refused, and says what to do.
    let e = scan_on(
        &mut link,
        &ScanRequest {
            port: Some("/dev/ttyUSB0".into()),
            ..request.clone()
        },
        &quiet,
    )
    .expect_err("two machines");
    assert!(e.to_string().contains("leave out --port"), "{e}");
    assert!(
        link.connected(),
        "a refused request leaves the link as it was"
    );
    let cli = scan(&request, &quiet).expect("scan");
    assert_eq!(cli.moved_by, "the machine twin");
}

/// One error budget, three readings: the planner's closed form of each cut's node-zone
/// chance is the Monte Carlo's within its sampling error, on cuts moved toward their nodes
/// to where the chance is large enough to measure; the plan the planner made passes the
/// rule checker, and the moved cuts it did not flag are named by it.
#[test]
fn the_planner_the_checker_and_the_monte_carlo_read_one_error_budget() {
    use crate::risk::{plan_risk, PlanRiskRequest};
    let dir = scratch("budget");
    let quiet = Quiet::default();
    let (block_file, plan_file, _) = planned(&dir);
    let block = scenes::Block::load(&block_file).expect("block");
    let plan = planner::plan::Plan::load(&plan_file).expect("plan");
    let settings = planner::Settings::from(&plan.settings);
    assert!(
        crate::checker::check_rules(&block, &plan, &settings).is_empty()
            && crate::checker::check_budget(&block, &plan, &settings).is_empty(),
        "the planner's own plan breaks a rule"
    );
    // Every cut the planner left unflagged is within the budget's share.
    let limits = settings.error_model().limits(plan.cuts.len());
    for c in plan.cuts.iter().filter(|c| c.problems.is_empty()) {
        assert!(
            c.node_zone_risk <= limits.node_zone_risk * 1.001
                && c.touch_risk <= limits.touch_risk * 1.001,
            "cut on wall {} risks {} / {} over the limits {limits:?}",
            c.wall,
            c.node_zone_risk,
            c.touch_risk
        );
    }
    // Move twelve square cuts on straight single walls along their walls to 0.50–0.61 mm from their
    // nearer node: chances from 50 % down to a few per cent.
    let model = settings.error_model();
    let mut moved = plan.clone();
    let mut picked = Vec::new();
    for (k, c) in moved.cuts.iter_mut().enumerate() {
        if picked.len() == 12 || c.double || c.angle_offset_deg > 0.01 || c.relocated {
            continue;
        }
        let w = &block.walls[c.wall];
        if w.length_mm() < 4.0 {
            continue;
        }
        let (a, b) = (block.nodes[w.a], block.nodes[w.b]);
        let at = scenes::geom::Vec2::new(c.x_mm, c.y_mm);
        // Along the wall, from its nearer end, the knife square to it there.
        let d = 0.50 + 0.01 * picked.len() as f64;
        let s = if at.dist(a) < at.dist(b) {
            d
        } else {
            w.length_mm() - d
        };
        let (p, tangent) = planner::cuts::point_at(&w.points, s);
        c.x_mm = p.x;
        c.y_mm = p.y;
        c.knife_deg = tangent.perp().angle().to_degrees().rem_euclid(180.0);
        c.node_zone_risk = model.node_zone_risk(&[p.dist(a), p.dist(b)], 0.0);
        picked.push(k);
    }
    assert_eq!(picked.len(), 12, "twelve single walls with square cuts");
    let broken = crate::checker::check_budget(&block, &moved, &settings);
    let zone_named = broken.iter().filter(|m| m.contains("error budget")).count();
    assert_eq!(zone_named, 12, "{broken:?}");
    let moved_file = dir.join("moved.json");
    moved.save(&moved_file).expect("save");
    let trials = 3000;
    let r = plan_risk(
        &PlanRiskRequest {
            plan: moved_file.into(),
            block: block_file.into(),
            trials,
            seed: 7,
            ..Default::default()
        },
        &quiet,
    )
    .expect("risk");
    for &k in &picked {
        let c = &moved.cuts[k];
        let mc = r
            .at_risk
            .iter()
            .find(|x| x.cut == k + 1)
            .map_or(0.0, |x| x.node_zone);
        let p = c.node_zone_risk;
        let sampling = (p * (1.0 - p) / trials as f64).sqrt();
        assert!(
            (mc - p).abs() <= 4.0 * sampling + 0.005,
            "cut {}: Monte Carlo {mc:.4}, closed form {p:.4} (σ {sampling:.4})",
            k + 1
        );
    }
}
