//! The console driven as an operator drives it, through AccessKit (buttons found by their
//! labels and clicked) on the machine twin: Load, Plan, Simulate, Validate, Start, Stop,
//! Resume; the states checked at each step and what the twin's knife did to the block;
//! the main screens rendered (wgpu on lavapipe) and compared with stored snapshots.

#![allow(clippy::unwrap_used)]

use console::{Console, ConsoleOptions};
use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;
use std::path::PathBuf;
use std::time::{Duration, Instant};

const PLATE: &str = r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[0,0],[90,0],[90,60],[0,60]]}]}"#;

fn session(name: &str) -> (PathBuf, ConsoleOptions) {
    let dir = std::env::temp_dir().join(format!(
        "honeycut-console-test-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let part = dir.join("plate.json");
    std::fs::write(&part, PLATE).unwrap();
    let options = ConsoleOptions {
        dir: dir.join("session"),
        seed: 3,
        pattern: part.display().to_string(),
        ..ConsoleOptions::default()
    };
    (dir, options)
}

fn harness(options: ConsoleOptions) -> Harness<'static, Console> {
    harness_sized(options, 860.0)
}

fn harness_sized(options: ConsoleOptions, height: f32) -> Harness<'static, Console> {
    let mut console = Console::new(options);
    console.size_mm = [220.0, 170.0];
    Harness::builder()
        .with_size([1280.0, height])
        .build_ui_state(|ui, c: &mut Console| c.ui(ui), console)
}

/// Steps the window (as its frames would) until `done` holds; fails with the log.
fn run_until(h: &mut Harness<'_, Console>, what: &str, done: impl Fn(&Console) -> bool) {
    let t = Instant::now();
    let seen = h.state().log.len();
    while !done(h.state()) {
        let log: Vec<String> = h.state().log.iter().map(|l| l.1.clone()).collect();
        let running = h
            .state()
            .running
            .as_ref()
            .map(|r| format!("{} {:?}", r.what, r.step))
            .unwrap_or_else(|| "nothing".into());
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "waited 120 s for {what}, running {running}; the log:\n{}",
            log.join("\n")
        );
        assert!(
            !h.state().log[seen.min(h.state().log.len())..]
                .iter()
                .any(|l| l.0 == console::Level::Error)
                || what.contains("stop"),
            "{what}: the console logged an error:\n{}",
            log.join("\n")
        );
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
    h.step();
}

fn button<'h>(h: &'h Harness<'_, Console>, label: &'h str) -> egui_kittest::Node<'h> {
    h.get_by_role_and_label(eframe::egui::accesskit::Role::Button, label)
}

fn click(h: &mut Harness<'_, Console>, label: &str) {
    let node = button(h, label);
    assert!(!node.accesskit_node().is_disabled(), "{label} is disabled");
    // AccessKit's own click (as a screen reader gives it), wherever the button is
    // scrolled to.
    node.click_accesskit();
    // One frame takes the click, the next draws what it changed.
    h.step();
    h.step();
}

fn type_reason(h: &mut Harness<'_, Console>, text: &str) {
    use eframe::egui::accesskit::Role;
    h.get_by_role_and_label(Role::TextInput, "reason").focus();
    h.step();
    h.get_by_role_and_label(Role::TextInput, "reason")
        .type_text(text);
    h.step();
}

fn disabled(h: &Harness<'_, Console>, label: &str) -> bool {
    button(h, label).accesskit_node().is_disabled()
}

/// Generate, Load pattern, Plan; the number of cuts planned.
fn load_and_plan(h: &mut Harness<'_, Console>) -> usize {
    click(h, "Generate block");
    run_until(h, "the block", |c| c.session.block.is_some() && !c.busy());
    click(h, "Load pattern");
    run_until(h, "the pattern", |c| {
        c.session.pattern.is_some() && !c.busy()
    });
    assert!(disabled(h, "Start"), "Start before a plan");
    click(h, "Plan");
    run_until(h, "the plan", |c| c.session.plan.is_some() && !c.busy());
    h.state()
        .session
        .plan
        .as_ref()
        .map_or(0, |p| p.report.plan.cuts.len())
}

#[test]
fn an_operator_plans_simulates_validates_and_cuts_a_part_on_the_twin() {
    let (_dir, options) = session("whole");
    let mut h = harness(options);
    let cuts = load_and_plan(&mut h);
    assert!(cuts > 10, "{cuts} cuts");
    // Start stays off until the plan on screen is simulated and validated.
    assert!(disabled(&h, "Start"));
    click(&mut h, "Simulate");
    run_until(&mut h, "the simulation", |c| {
        c.session.current_simulation().is_some() && !c.busy()
    });
    let sim = h.state().session.current_simulation().unwrap();
    assert_eq!(sim.run.plunges.len(), cuts, "one plunge a cut");
    // The simulation's plunges, on the physics, sever the walls the plan cuts.
    let simulated: std::collections::BTreeSet<usize> = sim
        .physics
        .as_ref()
        .unwrap()
        .per_plunge
        .iter()
        .flat_map(|p| p.0.iter().copied())
        .collect();
    let plan = &h.state().session.plan.as_ref().unwrap().report.plan;
    assert!(plan.cuts.iter().all(|c| simulated.contains(&c.wall)));
    assert!(
        h.state().playback.is_some_and(|p| p.playing),
        "the simulation plays"
    );
    assert!(disabled(&h, "Start"), "Start before a validation");
    click(&mut h, "Validate");
    run_until(&mut h, "the validation", |c| {
        c.session.current_validation().is_some() && !c.busy()
    });
    let go = h.state().session.current_validation().unwrap().go;
    if !go {
        // A no-go plan can still be started with a reason, which is recorded.
        type_reason(&mut h, "trial on scrap");
        click(&mut h, "Override validation");
        h.step();
    }
    assert!(
        !disabled(&h, "Start"),
        "Start after simulation and validation"
    );
    h.state_mut().twin_speed = 200.0;
    // The program checked in the controller's check mode ($C) before it cuts.
    h.get_by_role_and_label(
        eframe::egui::accesskit::Role::CheckBox,
        "Check in the controller ($C) first",
    )
    .click_accesskit();
    h.step();
    assert!(h.state().check_first, "the check box took the click");
    click(&mut h, "Start");
    run_until(&mut h, "the job", |c| {
        c.session.job.as_ref().is_some_and(|j| j.summary.is_some()) && !c.busy()
    });
    let c = h.state();
    let job = c.session.job.as_ref().unwrap();
    let summary = job.summary.as_ref().unwrap();
    assert!(
        summary.report.checked_lines.is_some_and(|n| n > cuts),
        "checked {:?} lines",
        summary.report.checked_lines
    );
    assert_eq!(summary.report.cuts_done, cuts);
    assert_eq!(job.cuts_done as usize, cuts, "cut k of n reached n");
    assert_eq!(summary.plunges_on_twin, Some(cuts));
    // The walls the plan cuts are the walls the twin's knife severed.
    let plan = &c.session.plan.as_ref().unwrap().report.plan;
    let severed: std::collections::BTreeSet<usize> = summary
        .twin_plunges
        .iter()
        .flat_map(|p| p.severed_walls.iter().copied())
        .collect();
    for cut in &plan.cuts {
        assert!(
            severed.contains(&cut.wall),
            "wall {} of a cut not severed",
            cut.wall
        );
    }
    // The live view saw the machine move: positions reported while it ran.
    assert!(job.trail.len() > 5, "{} positions", job.trail.len());
    assert!(!c.deviation.is_empty());
}

#[test]
fn a_stopped_job_ends_knife_up_and_resumes_from_its_journal() {
    let (_dir, options) = session("stop");
    let mut h = harness(options);
    let cuts = load_and_plan(&mut h);
    click(&mut h, "Simulate");
    run_until(&mut h, "the simulation", |c| {
        c.session.current_simulation().is_some() && !c.busy()
    });
    // Validation skipped, on purpose: the override asks for a reason first.
    assert!(
        disabled(&h, "Override validation"),
        "an override without a reason"
    );
    type_reason(&mut h, "testing the stop");
    click(&mut h, "Override validation");
    assert!(!disabled(&h, "Start"));
    // Slow enough to stop in the middle: real time × 2.
    h.state_mut().twin_speed = 2.0;
    click(&mut h, "Start");
    run_until(&mut h, "the first cuts", |c| {
        c.session.job.as_ref().is_some_and(|j| j.cuts_done >= 2)
    });
    click(&mut h, "Stop (knife up)");
    run_until(&mut h, "the stop", |c| !c.busy());
    let job = h.state().session.job.clone().unwrap();
    let done_before = job.cuts_done as usize;
    assert!(job.fault.is_some(), "a stop is reported as the job's end");
    assert!(done_before < cuts, "stopped at {done_before} of {cuts}");
    assert!(job.journal.exists(), "the journal is kept");
    // The journal says how the safe stop left the knife, and what was done.
    let journal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&job.journal).unwrap()).unwrap();
    assert_eq!(journal["knife_up"], true, "{journal}");
    assert_eq!(journal["cuts_done"], done_before as u64, "{journal}");
    let overrides = std::fs::read_to_string(h.state().session.dir.join("overrides.log")).unwrap();
    assert!(overrides.contains("testing the stop"), "{overrides}");
    h.state_mut().twin_speed = 200.0;
    click(&mut h, "Resume from journal");
    run_until(&mut h, "the resumed job", |c| {
        c.session.job.as_ref().is_some_and(|j| j.summary.is_some()) && !c.busy()
    });
    let summary = h
        .state()
        .session
        .job
        .as_ref()
        .unwrap()
        .summary
        .clone()
        .unwrap();
    assert_eq!(summary.report.cuts_done, cuts, "every cut done in the end");
    assert!(summary.report.resumed_after.is_some());
    assert_eq!(
        summary.plunges_on_twin,
        Some(cuts - summary.report.resumed_after.unwrap()),
        "the resume cuts only what was left"
    );
}

#[test]
fn the_main_screens_look_as_they_did() {
    // Fixed paths: the window shows the pattern's and the session's.
    let dir = std::env::temp_dir().join("honeycut-console-snapshots");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("plate.json"), PLATE).unwrap();
    let options = ConsoleOptions {
        dir: dir.join("session"),
        seed: 3,
        pattern: dir.join("plate.json").display().to_string(),
        ..ConsoleOptions::default()
    };
    // Tall enough for every step down to Start.
    let mut h = harness_sized(options, 1300.0);
    load_and_plan(&mut h);
    h.state_mut().log.clear();
    h.step();
    h.snapshot("planned");
    click(&mut h, "Simulate");
    run_until(&mut h, "the simulation", |c| {
        c.session.current_simulation().is_some() && !c.busy()
    });
    // In the middle of the playback, stopped there so the picture is the same each time.
    let half = h
        .state()
        .session
        .current_simulation()
        .unwrap()
        .run
        .cycle_time_s
        * 0.5;
    h.state_mut().playback = Some(console::Playback {
        t_s: half,
        speed: 20.0,
        playing: false,
    });
    h.state_mut().log.clear();
    h.step();
    h.step();
    h.snapshot("simulating");
}
