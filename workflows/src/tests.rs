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
            block: block.clone(),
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
    assert_eq!(s.simulated, s.cuts, "{s}");
    assert!(s.mean_damage > 0.0 && s.mean_damage.is_finite(), "{s}");
    let damage = crate::score::read_damage(&dir.join("scores.csv")).expect("csv");
    assert_eq!(damage.len(), s.cuts);
    let sim = simulate(
        &SimulateRequest {
            gcode,
            plan: Some(plan_file),
            block: Some(block),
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
    let r = RunRequest {
        target: Target::Twin {
            speed: 1.0,
            faults: Default::default(),
        },
        gcode: Some(gcode.clone()),
        journal: Some(journal.clone()),
        ..Default::default()
    };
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
            block: block.clone(),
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
