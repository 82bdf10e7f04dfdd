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

/// Home, and wait until the controller says it is idle.
fn home(h: &mut Harness<'_, Console>) {
    click(h, "Home");
    run_until(h, "homing", |c| {
        c.controller
            .as_ref()
            .is_some_and(|r| r.state.format() == "Idle")
            && !c.busy()
    });
}

/// Ticks a check box, as the operator clicks it.
fn tick(h: &mut Harness<'_, Console>, label: &str) {
    h.get_by_role_and_label(eframe::egui::accesskit::Role::CheckBox, label)
        .click_accesskit();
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
    // The console opens saying what to do first, by the controls' names.
    assert_eq!(h.state().log[0].1, console::FIRST_STEPS);
    // Connect first: the twin at power-on is locked until homed.
    click(&mut h, "Connect");
    run_until(&mut h, "the controller", |c| {
        c.controller.is_some() && !c.busy()
    });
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
    // The planner's plan passes its own validation: no override on the normal flow (the
    // override is tested on its own below).
    let v = h.state().session.current_validation().unwrap();
    assert!(v.go, "the plan on screen is a no-go: {}", v.verdict);
    // Locked, and Home before Start not ticked: Start stays off and says why; homing
    // moves the machine, so only the operator asks for it.
    assert!(disabled(&h, "Start"), "Start on a machine in alarm");
    h.get_by_label(
        "Start is off: the machine is in alarm; press Home above, or tick Home before Start",
    );
    tick(&mut h, "Home before Start");
    assert!(h.state().home_first, "the check box took the click");
    assert!(
        !disabled(&h, "Start"),
        "Start after simulation and validation"
    );
    h.state_mut().twin_speed = 200.0;
    // The program checked in the controller's check mode ($C) before it cuts.
    tick(&mut h, "Check in the controller ($C) first");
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
fn a_fault_on_a_twin_serve_link_stops_the_job_knife_up_and_the_resume_finishes_it() {
    // The console on a serial port: `twin-serve`'s workflow on a pseudo-terminal, which
    // refuses the 50th line of the job (error:20, latched as grblHAL does). The job stops
    // with the safe stop, the journal says what ran; Resume finishes it over the link.
    let (dir, options) = session("serve-fault");
    let (link, stop, server) = serve_twin(&dir, driver_faults(50), 100.0);
    let mut h = harness(options);
    let cuts = load_and_plan(&mut h);
    h.state_mut().target = console::TargetChoice::Port;
    h.state_mut().port = link.display().to_string();
    // The port's fields move the buttons below them: a frame first, so that the clicks
    // reach the buttons as drawn now.
    h.step();
    h.step();
    click(&mut h, "Simulate");
    run_until(&mut h, "the simulation", |c| {
        c.session.current_simulation().is_some() && !c.busy()
    });
    type_reason(&mut h, "testing a fault on the link");
    click(&mut h, "Override validation");
    tick(&mut h, "Home before Start");
    click(&mut h, "Start");
    run_until(&mut h, "the stop by the fault", |c| {
        c.session.job.as_ref().is_some_and(|j| j.fault.is_some()) && !c.busy()
    });
    let job = h.state().session.job.clone().unwrap();
    let fault = job.fault.clone().unwrap();
    assert!(fault.contains("error:20"), "{fault}");
    let journal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&job.journal).unwrap()).unwrap();
    assert_eq!(journal["knife_up"], true, "{journal}");
    let done_before = journal["cuts_done"].as_u64().unwrap() as usize;
    assert!(done_before > 0 && done_before < cuts, "{journal}");
    let summary = resume_to_the_end(&mut h);
    assert_eq!(summary.report.cuts_done, cuts, "every cut done in the end");
    assert_eq!(summary.report.resumed_after, Some(done_before));
    stop.set();
    let served = server.join().unwrap().unwrap();
    // Every plunge once over the link: those before the fault and the rest.
    assert_eq!(served.plunges, cuts, "{served:?}");
}

/// Resume from journal, and the job's summary when it is done.
/// `twin-serve`'s workflow on a pseudo-terminal in `dir` (with `faults`, for `for_s`
/// seconds at most): the link's path, its stop flag and the serving thread.
fn serve_twin(
    dir: &std::path::Path,
    faults: workflows::machine::Faults,
    for_s: f64,
) -> (
    PathBuf,
    workflows::progress::Cancel,
    std::thread::JoinHandle<Result<workflows::machine::TwinServeReport, String>>,
) {
    let link = dir.join("tty");
    let stop = workflows::progress::Cancel::new();
    let server = {
        let request = workflows::machine::TwinServeRequest {
            link: link.clone(),
            baud: 0,
            speed: 0.0,
            serve_for_s: Some(for_s),
            faults,
            ..Default::default()
        };
        let quiet = workflows::progress::Quiet { stop: stop.clone() };
        std::thread::spawn(move || {
            workflows::machine::twin_serve(&request, &quiet).map_err(|e| format!("{e:#}"))
        })
    };
    let t = Instant::now();
    while !link.exists() {
        assert!(t.elapsed() < Duration::from_secs(10), "no link");
        std::thread::sleep(Duration::from_millis(20));
    }
    (link, stop, server)
}

fn resume_to_the_end(h: &mut Harness<'_, Console>) -> workflows::machine::RunSummary {
    click(h, "Resume from journal");
    run_until(h, "the resumed job", |c| {
        c.session.job.as_ref().is_some_and(|j| j.summary.is_some()) && !c.busy()
    });
    let job = h.state().session.job.as_ref().unwrap();
    job.summary.clone().unwrap()
}

/// The emulator's faults: `error:20` on line `line` of what it receives.
fn driver_faults(line: usize) -> workflows::machine::Faults {
    workflows::machine::Faults {
        error_on_line: Some((line, 20)),
        ..Default::default()
    }
}

#[test]
fn the_machine_step_says_what_the_controller_is_and_homes_it() {
    // Connect: the twin at power-on is locked, and the panel says what to do; Home: idle,
    // with the position in the machine's own frame (negative) and in work coordinates.
    let (_dir, options) = session("connect");
    let mut h = harness(options);
    h.step();
    click(&mut h, "Connect");
    run_until(&mut h, "the controller", |c| {
        c.controller.is_some() && !c.busy()
    });
    let c = h.state().controller.clone().unwrap();
    assert_eq!(c.state.format(), "Alarm");
    // The panel's own lines (the log below repeats the whole report).
    let advice = c.advice.clone().unwrap();
    assert!(
        advice.contains("nothing moves until it is homed"),
        "{advice}"
    );
    h.get_by_label(&advice);
    h.get_by_label("GrblHal 1.1f · axes XYZA · Alarm");
    home(&mut h);
    h.get_by_label("machine X-1500.000 Y-1200.000 Z0.000 A0.000");
    h.get_by_label("work    X0.000 Y0.000 Z100.000 A0.000");
    assert!(h.query_by_label(&advice).is_none(), "homed: no advice");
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
    tick(&mut h, "Home before Start");
    click(&mut h, "Start");
    run_until(&mut h, "the first cuts", |c| {
        c.session.job.as_ref().is_some_and(|j| j.cuts_done >= 2)
    });
    // The machine bar, never scrolled away, says what the machine does.
    assert!(h.query_by_label("RUN").is_some(), "the bar says RUN");
    // Feed hold by its key (Space): once it has taken (the twin notices it at the next
    // line), nothing more is cut while held, and the bar says HOLD and what it asks;
    // Resume motion goes on.
    h.key_press(eframe::egui::Key::Space);
    h.step();
    assert!(disabled(&h, "Feed hold") && !disabled(&h, "Resume motion"));
    let cuts_done = |h: &Harness<'_, Console>| h.state().session.job.as_ref().unwrap().cuts_done;
    let pause = |h: &mut Harness<'_, Console>, ms: u64| {
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(ms) {
            h.step();
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    pause(&mut h, 500);
    let held_at = cuts_done(&h);
    pause(&mut h, 800);
    assert_eq!(cuts_done(&h), held_at, "cut while held");
    assert!(h.query_by_label("HOLD").is_some(), "the bar says HOLD");
    h.get_by_label("held: Resume motion (Space), or Stop, knife up (Esc)");
    click(&mut h, "Resume motion");
    run_until(&mut h, "a cut after the hold", |c| {
        c.session
            .job
            .as_ref()
            .is_some_and(|j| j.cuts_done > held_at)
    });
    // Stop by its key (Esc): the safe stop, knife up.
    h.key_press(eframe::egui::Key::Escape);
    run_until(&mut h, "the stop", |c| !c.busy());
    // The bar reads the machine as the stop left it, not the last report from the job.
    let r = h.state().reading.unwrap();
    assert!(
        r.work_mm[2] >= 5.0 - 1e-6 && r.state.format() == "Idle",
        "after the stop: {r:?}"
    );
    assert!(h.query_by_label("IDLE").is_some(), "the bar says IDLE");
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
    // Stamped readably: "2026-12-25 09:14:03 UTC plan …".
    let stamp = overrides.split(" plan ").next().unwrap_or_default();
    assert!(
        stamp.len() == 23 && stamp.ends_with(" UTC") && stamp.as_bytes()[4] == b'-',
        "{overrides}"
    );
    h.state_mut().twin_speed = 200.0;
    let summary = resume_to_the_end(&mut h);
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

#[test]
fn a_scan_shows_its_frames_as_they_are_taken_and_the_plan_is_made_on_its_map() {
    let (_dir, options) = session("scan");
    let mut h = harness(options);
    click(&mut h, "Generate block");
    run_until(&mut h, "the block", |c| {
        c.session.block.is_some() && !c.busy()
    });
    click(&mut h, "Load pattern");
    run_until(&mut h, "the pattern", |c| {
        c.session.pattern.is_some() && !c.busy()
    });
    click(&mut h, "Scan (twin camera)");
    // While the scan runs, its frames come in one by one (the window is drawn between).
    let mut seen_while_running = Vec::new();
    run_until(&mut h, "a frame", |c| {
        c.frames_seen > 0 || c.session.map.is_some()
    });
    while h.state().busy() {
        if let Some(f) = &h.state().live_frame {
            if seen_while_running.last() != Some(&f.info.frame) {
                seen_while_running.push(f.info.frame);
            }
        }
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
    h.step();
    let c = h.state();
    let map = c.session.map.as_ref().expect("the scanned map");
    assert!(
        map.block.walls.len() > 50,
        "{} walls",
        map.block.walls.len()
    );
    let f = c.live_frame.as_ref().expect("the last frame");
    assert_eq!(c.frames_seen, f.info.total, "every frame shown");
    assert_eq!(f.info.frame, f.info.total);
    assert!(
        seen_while_running.len() >= 2,
        "frames seen while scanning: {seen_while_running:?}"
    );
    // A picture of the block (a quarter of the camera's 1280 × 960), not a blank one.
    assert_eq!((f.width, f.height), (320, 240));
    let mean = f.grey.iter().map(|&v| f64::from(v)).sum::<f64>() / f.grey.len() as f64;
    let sd = (f
        .grey
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / f.grey.len() as f64)
        .sqrt();
    assert!(sd > 10.0, "frame grey {mean:.0} ± {sd:.1}");
    let label = format!("frame {} of {}", f.info.total, f.info.total);
    assert!(
        h.query_by_label_contains(&label).is_some(),
        "no label {label:?}"
    );
    // The same frames, saved in the session, recognised again without the twin: the
    // same map.
    let walls = map.block.walls.len();
    h.get_by_role_and_label(eframe::egui::accesskit::Role::RadioButton, "saved frames")
        .click_accesskit();
    h.step();
    h.step();
    click(&mut h, "Scan (saved frames)");
    run_until(&mut h, "the saved frames' scan", |c| !c.busy());
    let again = h.state().session.map.as_ref().expect("the map again");
    assert_eq!(again.block.walls.len(), walls, "the saved frames' map");
    // The plan is made on the recognised map.
    click(&mut h, "Plan");
    run_until(&mut h, "the plan", |c| {
        c.session.plan.is_some() && !c.busy()
    });
    assert!(h
        .state()
        .session
        .plan
        .as_ref()
        .is_some_and(|p| !p.report.plan.cuts.is_empty()));
}

#[test]
fn the_scan_step_picks_the_twin_cameras_light_and_foil_and_the_matte_foil_recognition() {
    use eframe::egui::accesskit::Role;
    use workflows::scan::{Light, Surface, VisionOptions};
    let (_dir, options) = session("scan-scene");
    let mut h = harness(options);
    click(&mut h, "Generate block");
    run_until(&mut h, "the block", |c| {
        c.session.block.is_some() && !c.busy()
    });
    let pick = |h: &mut Harness<'_, Console>, role: Role, label: &str| {
        h.get_by_role_and_label(role, label).click_accesskit();
        h.step();
        h.step();
    };
    let scan = |h: &Harness<'_, Console>| match h.state().scan_task() {
        Some(console::worker::Task::Scan(r)) => r,
        _ => panic!("no scan to start with a block loaded"),
    };
    let r = scan(&h);
    assert_eq!(
        (r.twin.light, r.twin.surface),
        (Light::Ring, Surface::Aluminium)
    );
    assert_eq!(r.vision, VisionOptions::default());
    // The twin camera's frames are kept in the session, for a scan of saved frames.
    let kept = h.state().options.dir.join(console::SCAN_FRAMES);
    assert_eq!(r.camera, workflows::scan::ScanCamera::Twin);
    assert_eq!(r.save_frames.as_ref(), Some(&kept));
    assert!(r.region_mm.is_some());
    pick(&mut h, Role::RadioButton, "dome light");
    pick(&mut h, Role::RadioButton, "aramid foil");
    pick(&mut h, Role::CheckBox, "matte-foil recognition");
    let r = scan(&h);
    assert_eq!(
        (r.twin.light, r.twin.surface),
        (Light::Diffuse, Surface::Aramid)
    );
    assert_eq!(r.vision, VisionOptions::matte());
    // And back: the ring light, the default recognition.
    pick(&mut h, Role::RadioButton, "ring light");
    pick(&mut h, Role::CheckBox, "matte-foil recognition");
    let r = scan(&h);
    assert_eq!(
        (r.twin.light, r.twin.surface),
        (Light::Ring, Surface::Aramid)
    );
    assert_eq!(r.vision, VisionOptions::default());
    // A real camera names its device; saved frames say where the scan is.
    pick(&mut h, Role::RadioButton, "real camera");
    assert!(h.query_by_label("Scan (camera /dev/video0)").is_some());
    let r = scan(&h);
    assert_eq!(
        r.camera,
        workflows::scan::ScanCamera::Device("/dev/video0".into())
    );
    assert!(r.save_frames.is_none());
    pick(&mut h, Role::RadioButton, "saved frames");
    let r = scan(&h);
    assert_eq!(r.camera, workflows::scan::ScanCamera::Frames(kept));
    assert!(r.region_mm.is_none() && r.save_frames.is_none() && r.report);
}

#[test]
fn the_jog_buttons_move_a_controller_on_a_link_with_the_knife_up() {
    let (dir, options) = session("jog");
    let (link, stop, server) = serve_twin(&dir, Default::default(), 60.0);
    let mut h = harness(options);
    h.step();
    h.state_mut().target = console::TargetChoice::Port;
    h.state_mut().port = link.display().to_string();
    h.state_mut().baud = 115_200;
    h.step();
    home(&mut h);
    h.get_by_label("work    X0.000 Y0.000 Z100.000 A0.000");
    h.state_mut().jog_step_mm = 10.0;
    h.step();
    for (label, want) in [
        ("X+", "work    X10.000 Y0.000 Z100.000 A0.000"),
        ("Y+", "work    X10.000 Y10.000 Z100.000 A0.000"),
        ("A−", "work    X10.000 Y10.000 Z100.000 A-10.000"),
        ("X−", "work    X0.000 Y10.000 Z100.000 A-10.000"),
    ] {
        click(&mut h, label);
        run_until(&mut h, label, |c| !c.busy());
        assert!(
            h.query_by_label(want).is_some(),
            "after {label}: {:?}",
            h.state().controller.as_ref().map(|c| c.work_mm)
        );
    }
    // The console holds the port between steps: another sender is told so, until the
    // console lets it go.
    let other = workflows::controller::ConnectRequest {
        target: workflows::machine::Target::Port {
            port: link.display().to_string(),
            baud: 115_200,
        },
        ..Default::default()
    };
    let e = workflows::controller::connect(&other).expect_err("held by the console");
    assert!(
        format!("{e:#}").contains("another program holds it open"),
        "{e:#}"
    );
    click(&mut h, "Disconnect");
    run_until(&mut h, "disconnect", |c| {
        !c.busy() && c.controller.is_none()
    });
    let report = workflows::controller::connect(&other).expect("the port is free");
    assert_eq!(
        report.work_mm,
        [0.0, 10.0, 100.0, -10.0],
        "the same controller"
    );
    stop.set();
    let _ = server.join();
}

#[test]
fn the_in_process_twin_stays_between_steps_and_a_held_jog_moves_until_let_go() {
    // One link for the session: what Home and a jog did to the twin is still there at the
    // next step (a fresh twin would stand at its start again).
    let (_dir, options) = session("jog-held");
    let mut h = harness(options);
    h.step();
    home(&mut h);
    h.get_by_label("work    X0.000 Y0.000 Z100.000 A0.000");
    h.state_mut().jog_step_mm = 10.0;
    h.step();
    click(&mut h, "Y+");
    run_until(&mut h, "Y+", |c| !c.busy());
    click(&mut h, "Connect");
    run_until(&mut h, "connect", |c| !c.busy());
    h.get_by_label("work    X0.000 Y10.000 Z100.000 A0.000");
    // Held: the twin moves in real time (2000 mm/min) while the button is down, and
    // stops where it stands when it is let go.
    h.state_mut().jog_hold = true;
    h.step();
    let at = button(&h, "X+").rect().center();
    h.event(eframe::egui::Event::PointerMoved(at));
    h.event(eframe::egui::Event::PointerButton {
        pos: at,
        button: eframe::egui::PointerButton::Primary,
        pressed: true,
        modifiers: eframe::egui::Modifiers::default(),
    });
    let x = |c: &Console| c.controller.as_ref().map_or(0.0, |r| r.work_mm[0]);
    run_until(&mut h, "the head moving", |c| c.busy() && x(c) > 2.0);
    let moving_at = x(h.state());
    std::thread::sleep(Duration::from_millis(300));
    h.event(eframe::egui::Event::PointerButton {
        pos: at,
        button: eframe::egui::PointerButton::Primary,
        pressed: false,
        modifiers: eframe::egui::Modifiers::default(),
    });
    run_until(&mut h, "the held jog to stop", |c| !c.busy());
    let c = h.state().controller.clone().expect("report");
    assert_eq!(c.state.format(), "Idle");
    assert!(
        c.work_mm[0] > moving_at && c.work_mm[0] < 100.0,
        "stopped at X {} (moving at {moving_at})",
        c.work_mm[0]
    );
    assert!((c.work_mm[1] - 10.0).abs() < 1e-6 && (c.work_mm[2] - 100.0).abs() < 1e-6);
    assert!(
        c.action
            .as_deref()
            .is_some_and(|a| a.contains("jog cancel")),
        "{:?}",
        c.action
    );
    // And it stays there.
    click(&mut h, "Connect");
    run_until(&mut h, "connect", |c| !c.busy());
    let again = h.state().controller.clone().expect("report");
    assert!(
        (again.work_mm[0] - c.work_mm[0]).abs() < 1e-6,
        "{:?}",
        again.work_mm
    );
    // A scan goes over the same link: the held twin carries the camera (not a twin of
    // the scan's own), and stands where the scan left it.
    click(&mut h, "Generate block");
    run_until(&mut h, "the block", |c| {
        c.session.block.is_some() && !c.busy()
    });
    click(&mut h, "Load pattern");
    run_until(&mut h, "the pattern", |c| {
        c.session.pattern.is_some() && !c.busy()
    });
    click(&mut h, "Scan (twin camera)");
    run_until(&mut h, "the scan", |c| c.session.map.is_some() && !c.busy());
    let source = h.state().session.map.as_ref().expect("map").source.clone();
    assert!(source.contains("held link"), "{source}");
    click(&mut h, "Connect");
    run_until(&mut h, "connect", |c| !c.busy());
    let after = h.state().controller.clone().expect("report");
    assert!(
        (after.work_mm[0] - again.work_mm[0]).abs() > 1.0,
        "the held twin did not carry the camera: {:?}",
        after.work_mm
    );
}

#[test]
fn a_pattern_with_no_closed_contour_is_refused_and_the_plan_is_kept() {
    // An SVG whose only path is open: nothing to cut. Loading it must not discard the
    // pattern and plan on screen, and the log says where the contour breaks, in words.
    let (dir, options) = session("open-pattern");
    let mut h = harness(options);
    load_and_plan(&mut h);
    let open = dir.join("open.svg");
    std::fs::write(
        &open,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="100mm" viewBox="0 0 100 100"><path d="M 10 10 L 90 10 L 90 90" fill="none" stroke="black"/></svg>"#,
    )
    .unwrap();
    let before = h.state().session.pattern.as_ref().unwrap().0.clone();
    h.state_mut().pattern_spec = open.display().to_string();
    h.step();
    let seen = h.state().log.len();
    click(&mut h, "Load pattern");
    run_until(&mut h, "the refusal", |c| !c.busy());
    let c = h.state();
    assert_eq!(
        c.session.pattern.as_ref().unwrap().0,
        before,
        "the pattern kept"
    );
    assert!(c.session.plan.is_some(), "the plan kept");
    let said: Vec<&(console::Level, String)> = c.log[seen..].iter().collect();
    assert!(
        said.iter().any(|(l, t)| matches!(l, console::Level::Error)
            && t.contains("no closed contour")
            && t.contains("open contour")
            && !t.contains("OpenChain")),
        "{said:?}"
    );
}

#[test]
fn a_contour_with_a_small_gap_loads_once_close_gaps_is_set() {
    // A rectangle drawn with a 0.5 mm gap: refused as open, with advice that names the
    // console's own control; with "close gaps up to" 1 mm it loads, one closed contour.
    let (dir, options) = session("gap-pattern");
    let mut h = harness(options);
    let gap = dir.join("gap.svg");
    std::fs::write(
        &gap,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="100mm" viewBox="0 0 100 100"><path d="M 10 10 L 90 10 L 90 90 L 10 90 L 10 10.5" fill="none" stroke="black"/></svg>"#,
    )
    .unwrap();
    h.state_mut().pattern_spec = gap.display().to_string();
    h.step();
    let seen = h.state().log.len();
    click(&mut h, "Load pattern");
    run_until(&mut h, "the refusal", |c| !c.busy());
    assert!(h.state().session.pattern.is_none());
    let said: Vec<&(console::Level, String)> = h.state().log[seen..].iter().collect();
    assert!(
        said.iter()
            .any(|(l, t)| matches!(l, console::Level::Error)
                && t.contains("close gaps in the console")),
        "{said:?}"
    );
    h.state_mut().close_gaps_mm = 1.0;
    h.step();
    click(&mut h, "Load pattern");
    run_until(&mut h, "the pattern", |c| !c.busy());
    let (_, p) = h.state().session.pattern.as_ref().expect("loaded");
    assert_eq!(p.contours.len(), 1, "one closed contour");
}
