//! Scanning with the twin camera: recognition against the generator's ground truth.

use vision::camera::CameraModel;

use scenes::generate::{generate, Preset};
use scenes::geom::Vec2;
use vision::accuracy::accuracy;
use vision::height::ScanHeight;
use vision::optics::Pose;
use vision::recognise::VisionOptions;
use vision::scan::{positions_covering, scan, scan_positions, ScanOptions};
use vision::twin::scene::{Light, Optics, Surface};
use vision::twin::{Imaging, TwinCamera};

/// Seeds per preset (`HONEYCUT_SCAN_SEEDS`, default 30).
fn seeds() -> u64 {
    std::env::var("HONEYCUT_SCAN_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(30)
}

/// What a study of scans over seeds and presets found.
#[derive(Debug)]
struct Study {
    scans: usize,
    rms: f64,
    worst_p99: f64,
    recall: f64,
    precision: f64,
    double: f64,
}

/// Scans `seeds` blocks of each preset with the twin camera (`imaging` for a seed, the
/// camera `model`) and pools the accuracy.
fn study(seeds: u64, model: &CameraModel, imaging: &(dyn Fn(u64) -> Imaging + Sync)) -> Study {
    study_with(seeds, model, &ScanOptions::default(), imaging)
}

/// [`study`] with the scan's options `opts`.
fn study_with(
    seeds: u64,
    model: &CameraModel,
    opts: &ScanOptions,
    imaging: &(dyn Fn(u64) -> Imaging + Sync),
) -> Study {
    let _every_core = crate::grblhal::loads_every_core();
    let origin = Vec2::new(50.0, 50.0);
    let size = Vec2::new(100.0, 75.0);
    let cases: Vec<(Preset, u64)> = Preset::ALL
        .iter()
        .flat_map(|&p| (0..seeds).map(move |s| (p, s)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..std::thread::available_parallelism().map_or(1, |n| n.get()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&(preset, seed)) = cases.get(i) else {
                    break;
                };
                let block = generate(&preset.params(), size.x, size.y, seed)
                    .expect("generate")
                    .block;
                let mut cam = TwinCamera::new(&block, origin, model.clone(), imaging(seed));
                // Frames that take nodes only near their centres stand closer.
                let pos = match opts.take_within_mm {
                    None => {
                        scan_positions(origin, origin + size, cam.model.view_mm(), opts.overlap)
                    }
                    Some(_) => positions_covering(origin, origin + size, &cam.model, opts),
                };
                let map = scan(&mut cam, &pos, opts, None, &mut |_, _| {}).expect("scan");
                let acc = accuracy(&map, &block, origin, 5.0);
                results.lock().expect("lock").push((preset, seed, acc));
            });
        }
    });
    let results = results.into_inner().expect("lock");
    let mut errors_sq = 0.0;
    let mut matched = 0usize;
    let (mut recall, mut precision, mut double) = (0.0, 0.0, 0.0);
    let mut worst_p99 = 0.0f64;
    let mut worst_scan = None;
    for (preset, seed, a) in &results {
        if worst_scan.is_none_or(|(_, _, p99)| a.node_p99_mm.is_nan() || a.node_p99_mm > p99) {
            worst_scan = Some((*preset, *seed, a.node_p99_mm));
        }
        errors_sq += a.node_rms_mm.powi(2) * a.matched_nodes as f64;
        matched += a.matched_nodes;
        worst_p99 = worst_p99.max(if a.node_p99_mm.is_nan() {
            f64::INFINITY
        } else {
            a.node_p99_mm
        });
        recall += a.wall_recall;
        precision += a.wall_precision;
        double += a.double_accuracy;
    }
    if let Some((preset, seed, p99)) = worst_scan {
        eprintln!("  the worst scan: {preset:?} seed {seed}, p99 {p99:.4} mm");
    }
    let n = results.len().max(1) as f64;
    Study {
        scans: results.len(),
        rms: (errors_sq / matched.max(1) as f64).sqrt(),
        worst_p99,
        recall: recall / n,
        precision: precision / n,
        double: double / n,
    }
}

fn assert_targets(what: &str, s: &Study) {
    eprintln!(
        "{what}: {} scans: node RMS {:.4} mm, worst per-scan p99 {:.4} mm, wall recall {:.4}, precision {:.4}, double/single {:.4}",
        s.scans, s.rms, s.worst_p99, s.recall, s.precision, s.double
    );
    assert!(s.rms <= 0.03, "{what}: node RMS {} mm", s.rms);
    assert!(s.worst_p99 <= 0.1, "{what}: p99 {} mm", s.worst_p99);
    assert!(
        s.recall >= 0.995 && s.precision >= 0.995,
        "{what}: walls: recall {}, precision {}",
        s.recall,
        s.precision
    );
    assert!(s.double >= 0.99, "{what}: double/single {}", s.double);
}

#[test]
fn recognition_meets_the_accuracy_targets_over_seeds_and_presets() {
    let flat = study(seeds(), &CameraModel::default(), &|seed| Imaging {
        seed,
        ..Imaging::default()
    });
    assert_targets("flat camera", &flat);
}

/// The twin camera in perspective over 40 mm walls (a 16 mm lens, 213 mm over the top
/// face): the faces inside the cells in view away from the axis, lit by a ring light
/// or a dome, aluminium or aramid.
fn perspective(seed: u64, light: Light, surface: Surface) -> Imaging {
    let mut im = Imaging {
        seed,
        optics: Optics::Perspective,
        ..Imaging::default()
    };
    im.scene.light = light;
    im.scene.surface = surface;
    im
}

#[test]
fn recognition_in_perspective_meets_the_accuracy_targets_over_seeds_and_presets() {
    let model = CameraModel::on_lens(16.0, 3.75);
    let al = study(seeds(), &model, &|seed| {
        perspective(seed, Light::Ring, Surface::Aluminium)
    });
    assert_targets("perspective, aluminium, ring light", &al);
    // The other light and foil on fewer seeds each.
    let few = seeds().div_ceil(3);
    let aramid = study(few, &model, &|seed| {
        perspective(seed, Light::Ring, Surface::Aramid)
    });
    assert_targets("perspective, aramid, ring light", &aramid);
    let dome = study(few, &model, &|seed| {
        perspective(seed, Light::Diffuse, Surface::Aluminium)
    });
    assert_targets("perspective, aluminium, diffuse light", &dome);
    // Matte aramid under the dome shows the faces' upper parts nearly as bright as the
    // edges: the matte-foil recognition (a narrower top-hat) through a longer lens (the
    // camera higher, less parallax) meets the targets; and the scan plan says which
    // lens and recognition are within what was measured.
    let matte = ScanOptions {
        vision: VisionOptions::matte(),
        ..ScanOptions::default()
    };
    let long_lens = CameraModel::on_lens(32.0, 3.75);
    let aramid_dome = study_with(seeds().div_ceil(5), &long_lens, &matte, &|seed| {
        perspective(seed, Light::Diffuse, Surface::Aramid)
    });
    assert_targets(
        "perspective, aramid, diffuse light, 32 mm lens, matte-foil recognition",
        &aramid_dome,
    );
    let within = |model: &CameraModel, light: Light, vision: &VisionOptions| {
        let scene = perspective(0, light, Surface::Aramid).scene;
        let plan = ScanHeight::plan(
            model,
            40.0,
            ScanOptions::default().border_mm,
            vision.parallax_handled_mm(scene.light, scene.surface),
        );
        plan.within()
    };
    let default = VisionOptions::default();
    assert!(!within(&model, Light::Diffuse, &default));
    assert!(!within(&long_lens, Light::Diffuse, &default));
    assert!(!within(&model, Light::Diffuse, &matte.vision));
    assert!(within(&long_lens, Light::Diffuse, &matte.vision));
    assert!(within(&model, Light::Ring, &default));
    let ring = perspective(0, Light::Ring, Surface::Aramid).scene;
    let plan = ScanHeight::plan(
        &model,
        40.0,
        ScanOptions::default().border_mm,
        default.parallax_handled_mm(ring.light, ring.surface),
    );
    // Where the camera stands: focused on the top face at 20 px/mm.
    assert!(
        (plan.over_top_mm - 16.0 / 0.00375 / 20.0).abs() < 1e-9,
        "{plan:?}"
    );
    assert!(
        (plan.over_table_mm - plan.over_top_mm - 40.0).abs() < 1e-9,
        "{plan:?}"
    );
}

/// Aramid under the dome through the default 16 mm lens: the feet at a frame's corners
/// are past what the matte-foil recognition handles, so the plan takes nodes only within
/// the radius where they are not (the frames closer, five times as many), and that meets
/// the targets on a tenth of the seeds (3 a preset), and on 30 a preset with
/// `HONEYCUT_SCAN_SEEDS=300` (the accuracy table of docs/scanning.md).
#[test]
fn recognition_of_aramid_under_a_dome_at_the_default_lens_meets_the_targets_near_the_frames_centres(
) {
    let model = CameraModel::on_lens(16.0, 3.75);
    let (plan, near, centred) = aramid_under_the_dome(&model);
    assert!(
        !plan.within()
            && near.within()
            && (near.parallax_mm - plan.parallax_handled_mm).abs() < 1e-9,
        "{plan:?} {near:?}"
    );
    let aramid_dome_near = study_with(seeds().div_ceil(10), &model, &centred, &|seed| {
        perspective(seed, Light::Diffuse, Surface::Aramid)
    });
    assert_targets(
        "perspective, aramid, diffuse light, 16 mm lens, matte-foil recognition, nodes near the frames' centres",
        &aramid_dome_near,
    );
}

/// Aramid under the dome through `model`, a 40 mm block: the plan for whole frames, the
/// plan taking nodes only within the radius recognition handles, and the scan's options
/// for that (the matte-foil recognition, nodes near the frames' centres).
fn aramid_under_the_dome(model: &CameraModel) -> (ScanHeight, ScanHeight, ScanOptions) {
    let vision = VisionOptions::matte();
    let dome = perspective(0, Light::Diffuse, Surface::Aramid).scene;
    let plan = ScanHeight::plan(
        model,
        40.0,
        ScanOptions::default().border_mm,
        vision.parallax_handled_mm(dome.light, dome.surface),
    );
    let near = plan.taking_within(plan.radius_handled_mm());
    let opts = ScanOptions {
        vision,
        take_within_mm: near.take_within_mm,
        ..ScanOptions::default()
    };
    (plan, near, opts)
}

/// The scan that failed the dome study over 30 seeds (harsh, seed 9): a junction 1.5 mm
/// from the block's ragged edge, its double wall whole and its two other walls 0.85 mm
/// stubs that the edge cut, with swollen ends. The stubs' few pixels gave lines whose
/// directions were guesses, and their meeting with the double wall put the junction
/// 0.5 mm along it in one frame, 0.27 mm in the map; placed by its own pixels along the
/// one whole wall, it is within the targets.
#[test]
fn a_junction_whose_other_walls_are_stubs_cut_by_the_blocks_edge_is_placed_on_its_whole_wall() {
    let origin = Vec2::new(50.0, 50.0);
    let size = Vec2::new(100.0, 75.0);
    let block = generate(&Preset::Harsh.params(), size.x, size.y, 9)
        .expect("generate")
        .block;
    let model = CameraModel::on_lens(16.0, 3.75);
    let (_, _, opts) = aramid_under_the_dome(&model);
    let dome = perspective(9, Light::Diffuse, Surface::Aramid);
    let mut cam = TwinCamera::new(&block, origin, model, dome);
    let pos = positions_covering(origin, origin + size, &cam.model, &opts);
    let map = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect("scan");
    let acc = accuracy(&map, &block, origin, 5.0);
    // That junction, in the machine frame: the block's node 1.5 mm from its right edge.
    let junction = origin + Vec2::new(98.46, 7.70);
    assert!(
        block
            .nodes
            .iter()
            .any(|n| (origin + *n).dist(junction) < 0.02),
        "the block has no node at {junction:?}: the generator changed, find the case again"
    );
    let found = map
        .nodes
        .iter()
        .map(|n| n.dist(junction))
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "harsh seed 9 under the dome: the junction by the edge found {found:.4} mm from the block's; node RMS {:.4} mm, p99 {:.4} mm, worst {:?}",
        acc.node_rms_mm, acc.node_p99_mm, acc.worst_node
    );
    assert!(found <= 0.05, "the junction found {found} mm off");
    assert!(acc.node_rms_mm <= 0.03 && acc.node_p99_mm <= 0.1, "{acc:?}");
}

#[test]
fn calibration_finds_the_cameras_pose_and_a_scan_is_true_only_with_it() {
    let lens = CameraModel::on_lens(16.0, 3.75);
    let pose = Pose {
        tilt_x_deg: 0.6,
        tilt_y_deg: -0.4,
        roll_deg: 0.5,
    };
    let mut imaging = perspective(1, Light::Ring, Surface::Aluminium);
    imaging.scene.pose = pose;
    // The board on the table, 40 mm under the block's top face: the first view square
    // to X, the others about the view.
    let (_, c) = calibrated(&lens, &imaging, -40.0);
    let over_table = lens.working_distance_mm() + 40.0;
    assert!(
        (c.height_mm - over_table).abs() < 0.2,
        "height {} for {over_table}",
        c.height_mm
    );
    assert!(
        (c.pose.tilt_x_deg - pose.tilt_x_deg).abs() < 0.06,
        "{:?}",
        c.pose
    );
    assert!(
        (c.pose.tilt_y_deg - pose.tilt_y_deg).abs() < 0.06,
        "{:?}",
        c.pose
    );
    assert!(
        (c.pose.roll_deg - pose.roll_deg).abs() < 0.02,
        "{:?}",
        c.pose
    );
    // A scan with the calibrated camera against one that believes it looks straight down.
    let block = generate(&Preset::Typical.params(), 100.0, 75.0, 3)
        .expect("generate")
        .block;
    let origin = Vec2::new(50.0, 50.0);
    let calibrated = CameraModel {
        pose: c.pose,
        px_per_mm: lens.focal_px / (c.height_mm - 40.0),
        ..lens.clone()
    };
    let opts = ScanOptions::default();
    let mut errors = Vec::new();
    for model in [calibrated, lens.clone()] {
        let mut cam = TwinCamera::new(&block, origin, model.clone(), imaging.clone());
        let pos = scan_positions(
            origin,
            origin + Vec2::new(100.0, 75.0),
            model.view_mm(),
            opts.overlap,
        );
        let map = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect("scan");
        let acc = accuracy(&map, &block, origin, 5.0);
        eprintln!("pose {:?}: {acc:?}", model.pose);
        errors.push(acc.node_rms_mm);
    }
    assert!(errors[0] <= 0.03, "calibrated: node RMS {} mm", errors[0]);
    assert!(errors[1] > 0.1, "uncalibrated: node RMS {} mm", errors[1]);
}

#[test]
fn blank_frames_and_a_block_without_lattice_are_clear_errors() {
    use vision::scan::ScanError;
    let origin = Vec2::new(50.0, 50.0);
    let block = generate(&Preset::Typical.params(), 100.0, 75.0, 1)
        .expect("generate")
        .block;
    // A lens cap from the second frame on.
    let mut cam = TwinCamera::new(&block, origin, CameraModel::default(), Imaging::default());
    cam.blank_after = Some(1);
    let opts = ScanOptions::default();
    let pos = scan_positions(
        origin,
        origin + Vec2::new(100.0, 75.0),
        cam.model.view_mm(),
        opts.overlap,
    );
    let e = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect_err("blank");
    assert!(
        matches!(e, ScanError::Camera(_)) && e.to_string().contains("lens cap"),
        "{e}"
    );
    // Nothing under the camera.
    let empty = scenes::Block::empty(block.outline.clone());
    let mut cam = TwinCamera::new(&empty, origin, CameraModel::default(), Imaging::default());
    let e = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect_err("no lattice");
    assert!(matches!(e, ScanError::NoLattice { .. }), "{e}");
    // No such camera.
    let e = driver::camera::RealCamera::open("/dev/video-none", CameraModel::default())
        .err()
        .expect("no device");
    assert!(e.to_string().contains("/dev/video-none"), "{e}");
}

#[test]
fn the_scan_command_writes_a_block_map_that_loads_and_reports_its_accuracy() {
    use crate::util::{honeycut, scratch};
    let dir = scratch("scan-cli");
    let block = dir.join("block.json");
    let out = dir.join("scanned.json");
    let (c, _, e) = honeycut(&[
        "generate",
        "--preset",
        "typical",
        "--seed",
        "4",
        "--size",
        "150x100",
        "-o",
        &block.to_string_lossy(),
    ]);
    assert_eq!(c, 0, "{e}");
    let (c, stdout, e) = honeycut(&[
        "--json",
        "scan",
        "--twin",
        "--block",
        &block.to_string_lossy(),
        "--report",
        "-o",
        &out.to_string_lossy(),
    ]);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    assert!(
        v["accuracy"]["node_rms_mm"]
            .as_f64()
            .is_some_and(|r| r < 0.03),
        "{v}"
    );
    assert!(v["walls"].as_u64().is_some_and(|w| w > 100), "{v}");
    // The worst node, where the block has it and where the scan found it, is as far
    // apart as the report's largest node error.
    let worst = &v["accuracy"]["worst_node"];
    let xy = |p: &serde_json::Value| {
        Vec2::new(
            p[0].as_f64().unwrap_or(f64::NAN),
            p[1].as_f64().unwrap_or(f64::NAN),
        )
    };
    let (truth, found) = (xy(&worst[0]), xy(&worst[1]));
    let max = v["accuracy"]["node_max_mm"].as_f64().expect("node_max_mm");
    assert!(
        (truth.dist(found) - max).abs() < 1e-9,
        "{worst} against {max}"
    );
    let scanned = scenes::Block::load(&out).expect("the scanned map loads and validates");
    assert_eq!(scanned.walls.len() as u64, v["walls"].as_u64().unwrap_or(0));
    // The scanned map is in machine coordinates: the block origin (50, 50) is added.
    assert!(scanned.nodes.iter().all(|p| p.x > 50.0 && p.y > 50.0));
    let (c, _, e) = honeycut(&[
        "scan",
        "--twin",
        "--block",
        &block.to_string_lossy(),
        "--region",
        "5,5,1",
    ]);
    assert_ne!(c, 0);
    assert!(e.contains("--region"), "{e}");
}

/// [`checkerboard_views`] calibrated (8 × 6 inner corners) from a camera like `model`
/// believed distortion-free: the views and what calibration found.
fn calibrated(
    model: &CameraModel,
    imaging: &Imaging,
    z_mm: f64,
) -> (
    Vec<vision::camera::GrayImage>,
    vision::calibrate::Calibration,
) {
    let views = checkerboard_views(model, imaging, z_mm);
    let guess = CameraModel {
        k1: 0.0,
        k2: 0.0,
        ..model.clone()
    };
    let c = vision::calibrate::calibrate(&views, (8, 6), 4.0, &guess).expect("calibrate");
    eprintln!("{c:?}");
    (views, c)
}

/// Six views of a 9 × 7 board of 4 mm squares at several places and angles, reaching the
/// corners of the view, by a camera with the lens of `model` seeing as `imaging` says,
/// the board on the plane `z_mm` (0: the top face; lower, the view on it is wider and the
/// board's places spread with it).
fn checkerboard_views(
    model: &CameraModel,
    imaging: &Imaging,
    z_mm: f64,
) -> Vec<vision::camera::GrayImage> {
    let cam = TwinCamera::without_block(model.clone(), imaging.clone());
    let spread = (model.working_distance_mm() - z_mm) / model.working_distance_mm();
    [
        (Vec2::new(-18.0, -14.0), 0.0),
        (Vec2::new(-31.0, -23.0), 3.0),
        (Vec2::new(-5.0, -23.0), -4.0),
        (Vec2::new(-31.0, -5.0), 5.0),
        (Vec2::new(-5.0, -5.0), -2.0),
        (Vec2::new(-16.0, -12.0), 25.0),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(corner, angle))| {
        cam.render_checkerboard(9, 7, 4.0, corner * spread, angle, z_mm, i as u64)
    })
    .collect()
}

#[test]
fn checkerboard_calibration_recovers_the_twin_cameras_distortion() {
    use vision::calibrate::calibrate;
    let model = CameraModel {
        k1: -0.08,
        k2: 0.02,
        ..CameraModel::default()
    };
    // Calibrated from a camera believed distortion-free.
    let (views, c) = calibrated(&model, &Imaging::default(), 0.0);
    let guess = CameraModel {
        k1: 0.0,
        k2: 0.0,
        ..model.clone()
    };
    assert!(
        (c.k1 - model.k1).abs() < 0.01,
        "k1 {} for {}",
        c.k1,
        model.k1
    );
    assert!(
        (c.k2 - model.k2).abs() < 0.03,
        "k2 {} for {}",
        c.k2,
        model.k2
    );
    assert!(c.rms_px < 0.3, "reprojection {} px", c.rms_px);
    // What matters: where the lens puts each pixel. Over the whole image the recovered
    // lens agrees with the true one to a fraction of a pixel (k1 and k2 trade off).
    let fitted = CameraModel {
        k1: c.k1,
        k2: c.k2,
        ..model.clone()
    };
    // Nodes are only taken 3.5 mm (70 px) inside a frame's border.
    let inset = (ScanOptions::default().border_mm * model.px_per_mm) as usize;
    let (mut worst, mut worst_inside) = (0.0f64, 0.0f64);
    for y in (0..model.height_px).step_by(20) {
        for x in (0..model.width_px).step_by(20) {
            let p = Vec2::new(x as f64, y as f64);
            let d = model.distort(p).dist(fitted.distort(p));
            worst = worst.max(d);
            if x >= inset && y >= inset && x + inset < model.width_px && y + inset < model.height_px
            {
                worst_inside = worst_inside.max(d);
            }
        }
    }
    let true_shift = model.distort(Vec2::new(0.0, 0.0)).dist(Vec2::new(0.0, 0.0));
    eprintln!(
        "lens shift at the corner {true_shift:.1} px; recovered within {worst_inside:.3} px where nodes are taken, {worst:.3} px at the very corners"
    );
    assert!(
        worst_inside < 0.6,
        "recovered lens off by {worst_inside} px"
    );
    assert!(
        worst < 1.0,
        "recovered lens off by {worst} px at the corners"
    );
    // A blank view is refused, naming it.
    let mut bad = views.clone();
    bad[2] = vision::camera::GrayImage::new(model.width_px, model.height_px, 40);
    let e = calibrate(&bad, (8, 6), 4.0, &guess).expect_err("no board");
    assert!(e.to_string().contains("view 2"), "{e}");
}

#[test]
fn an_out_of_focus_frame_leaves_its_area_unknown_and_a_blurred_scan_is_an_error() {
    use vision::map::to_block;
    use vision::scan::{positions_covering, ScanError};
    let origin = Vec2::new(50.0, 50.0);
    let size = Vec2::new(150.0, 120.0);
    let block = generate(&Preset::Typical.params(), size.x, size.y, 5)
        .expect("generate")
        .block;
    let opts = ScanOptions::default();
    let mut cam = TwinCamera::new(&block, origin, CameraModel::default(), Imaging::default());
    let pos = positions_covering(origin, origin + size, &cam.model, &opts);
    // The frame nearest the middle, out of focus (frames are numbered from 1 as grabbed).
    let middle = origin + size * 0.5;
    let (k, centre) = pos
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.dist(middle).total_cmp(&b.1.dist(middle)))
        .map(|(k, c)| (k, *c))
        .expect("positions");
    cam.defocused = vec![(k as u64 + 1, 2.5)];
    let map = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect("scan");
    assert_eq!(map.out_of_focus, vec![k]);
    let acc = accuracy(&map, &block, origin, 5.0);
    assert!(acc.wall_precision >= 0.999, "nothing invented: {acc:?}");
    let scanned = to_block(&map, block.height_mm, block.foil_mm, Vec2::ZERO).expect("map");
    // The frame's middle, seen by no other frame, is unknown (or outside the outline).
    let in_unknown = scanned
        .unknown
        .iter()
        .any(|r| scenes::geom::point_in_polygon(centre, r));
    let outside = !scenes::geom::point_in_polygon(centre, &scanned.outline);
    assert!(in_unknown || outside, "{:?}", scanned.unknown);
    assert!(!scanned.unknown.is_empty());
    // Every frame blurred: a clear error, not a map.
    let mut cam = TwinCamera::new(
        &block,
        origin,
        CameraModel::default(),
        Imaging {
            blur_px: 2.0,
            ..Imaging::default()
        },
    );
    let e = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect_err("blurred");
    assert!(
        matches!(e, ScanError::OutOfFocus { .. }) && e.to_string().contains("focus"),
        "{e}"
    );
}

#[test]
fn a_plan_made_on_the_scanned_map_cuts_the_true_block_free() {
    // Scan → map (block frame) → plan on the map → the machine twin cuts the *true* block:
    // every true wall the as-cut outline crosses must be severed.
    use crate::util::{honeycut, scratch};
    let dir = scratch("scan-plan-cut");
    let block = dir.join("block.json");
    let scanned = dir.join("scanned.json");
    let pattern = dir.join("disc.json");
    std::fs::write(
        &pattern,
        r#"{"format": "honeycut-pattern", "version": 1, "name": "disc", "units": "mm",
            "contours": [{"name": "outline", "points": [[-35, 0, 1.0], [35, 0, 1.0]]},
                         {"name": "bore", "points": [[-12, 0, 1.0], [12, 0, 1.0]]}]}"#,
    )
    .expect("write pattern");
    let run = |args: &[&str]| {
        let (c, o, e) = honeycut(args);
        assert_eq!(c, 0, "honeycut {args:?}: {e}");
        o
    };
    let b = block.to_str().expect("path");
    let s = scanned.to_str().expect("path");
    run(&[
        "generate", "--preset", "harsh", "--seed", "11", "--size", "160x140", "-o", b,
    ]);
    let scan: serde_json::Value = serde_json::from_str(&run(&[
        "scan",
        "--twin",
        "--block",
        b,
        "--block-frame",
        "-o",
        s,
        "--json",
    ]))
    .expect("json");
    assert_eq!(scan["frame"], "block frame");
    let plan = dir.join("plan.json");
    let gcode = dir.join("part.nc");
    run(&[
        "plan",
        "--block",
        s,
        "--pattern",
        pattern.to_str().expect("path"),
        "--allow-problems",
        "-o",
        plan.to_str().expect("path"),
        "--gcode",
        gcode.to_str().expect("path"),
    ]);
    let sim: serde_json::Value = serde_json::from_str(&run(&[
        "simulate",
        "--gcode",
        gcode.to_str().expect("path"),
        "--plan",
        plan.to_str().expect("path"),
        "--block",
        b,
        "--save",
        dir.join("run.rrd").to_str().expect("path"),
        "--json",
    ]))
    .expect("json");
    let severed = sim["severed_walls"].as_u64().expect("severed");
    assert!(severed >= 20, "{sim}");
    assert_eq!(sim["uncut_walls"], 0, "{sim}");
}

#[test]
fn registration_takes_the_walls_scale_from_the_machines_moves() {
    // In perspective each frame sees the walls a little larger than the camera's scale
    // (the faces beside the top edges lean them out from its axis), and the overlaps alone
    // turn that into corrections that grow across the scan: a map grown about its centre.
    // Taken from the machine's moves instead, the growth goes to the features' scale and
    // the map's own scale error falls to within its uncertainty.
    let origin = Vec2::new(50.0, 50.0);
    let size = Vec2::new(300.0, 200.0);
    let block = generate(&Preset::Typical.params(), size.x, size.y, 3)
        .expect("generate")
        .block;
    let model = CameraModel::on_lens(16.0, 3.75);
    let run = |take: bool| {
        let mut cam = TwinCamera::new(
            &block,
            origin,
            model.clone(),
            perspective(3, Light::Ring, Surface::Aluminium),
        );
        // A gantry's 0.02 mm scatter: over 300 × 200 mm the growth stands out of it (with
        // 0.05 mm it takes a larger scan: ± 67 ppm here, ± 12 ppm over 640 × 520 mm).
        cam.position_error_mm = 0.02;
        let opts = ScanOptions {
            registration: Some(vision::registration::RegistrationOptions {
                scale_from_moves: take,
                ..Default::default()
            }),
            ..ScanOptions::default()
        };
        let pos = scan_positions(origin, origin + size, cam.model.view_mm(), opts.overlap);
        let map = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect("scan");
        let acc = accuracy(&map, &block, origin, 5.0);
        (map.registration, acc)
    };
    let (kept, before) = run(false);
    let (taken, after) = run(true);
    eprintln!(
        "camera's scale kept: map scale {:+.1} ppm, node RMS {:.4} mm; taken from the moves ({:+.1} ± {:.1} ppm): map scale {:+.1} ppm, node RMS {:.4} mm",
        before.scale_error * 1e6,
        before.node_rms_mm,
        taken.scale * 1e6,
        taken.scale_sigma * 1e6,
        after.scale_error * 1e6,
        after.node_rms_mm
    );
    assert_eq!(kept.scale, 0.0);
    // The growth the overlaps saw is the map's scale error when it is kept.
    assert!(before.scale_error > 5e-5, "{before:?}");
    assert!(
        (taken.scale - before.scale_error).abs() < 3.0 * taken.scale_sigma + 1e-5,
        "{} against {}",
        taken.scale,
        before.scale_error
    );
    assert!(taken.scale > 3.0 * taken.scale_sigma);
    assert!(
        after.scale_error.abs() < 3.0 * taken.scale_sigma,
        "{after:?}"
    );
    assert!(after.node_rms_mm < before.node_rms_mm, "{after:?}");
    // A scan too small to measure its own growth (150 × 120 mm, 0.05 mm of scatter: its
    // σ is larger than the growth) takes the camera's, as the large scan measured it
    // (`scan --save-camera`, then `--camera`): its map's scale error falls.
    let small = |walls_scale: f64| {
        let mut cam = TwinCamera::new(
            &block,
            origin,
            CameraModel {
                walls_scale,
                ..model.clone()
            },
            perspective(3, Light::Ring, Surface::Aluminium),
        );
        cam.position_error_mm = 0.05;
        let opts = ScanOptions::default();
        let lo = origin + Vec2::new(60.0, 40.0);
        let pos = scan_positions(
            lo,
            lo + Vec2::new(150.0, 120.0),
            cam.model.view_mm(),
            opts.overlap,
        );
        let map = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect("scan");
        let acc = accuracy(&map, &block, origin, 5.0);
        (map.registration, acc)
    };
    let (own, alone) = small(0.0);
    let (lent, helped) = small(taken.scale);
    eprintln!(
        "150 × 120 mm scan: its own growth ± {:.1} ppm (not taken), map scale {:+.1} ppm, node RMS {:.4} mm; with the camera's walls' scale ({:+.1} ppm): map scale {:+.1} ppm, node RMS {:.4} mm",
        own.scale_sigma * 1e6,
        alone.scale_error * 1e6,
        alone.node_rms_mm,
        lent.scale * 1e6,
        helped.scale_error * 1e6,
        helped.node_rms_mm
    );
    assert_eq!(
        own.scale, 0.0,
        "the small scan measures no growth of its own: {own:?}"
    );
    assert!(!own.scale_from_camera);
    assert!(
        lent.scale_from_camera && lent.scale == taken.scale,
        "{lent:?}"
    );
    assert!(
        helped.scale_error.abs() < alone.scale_error.abs(),
        "{helped:?} against {alone:?}"
    );
}

#[test]
fn registration_absorbs_the_machines_positioning_error() {
    // Frames taken 0.15 mm (sd per axis) from where they were commanded: placed by the
    // commands alone the nodes are off by that; registered by phase correlation, each
    // frame's correction matches its true error and the nodes meet the accuracy target.
    let origin = Vec2::new(50.0, 50.0);
    let size = Vec2::new(150.0, 120.0);
    for (preset, seed) in [(Preset::Typical, 3), (Preset::Harsh, 4)] {
        let block = generate(&preset.params(), size.x, size.y, seed)
            .expect("generate")
            .block;
        let run = |register: bool| {
            let mut cam = TwinCamera::new(
                &block,
                origin,
                CameraModel::default(),
                Imaging {
                    seed,
                    ..Imaging::default()
                },
            );
            cam.position_error_mm = 0.15;
            let opts = ScanOptions {
                registration: register.then(Default::default),
                ..ScanOptions::default()
            };
            let pos = scan_positions(origin, origin + size, cam.model.view_mm(), opts.overlap);
            let map = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).expect("scan");
            let errors: Vec<Vec2> = cam
                .taken_at
                .iter()
                .zip(&pos)
                .map(|(t, c)| *t - *c)
                .collect();
            (map, errors)
        };
        let (plain, errors) = run(false);
        let plain = accuracy(&plain, &block, origin, 5.0);
        let (map, _) = run(true);
        // The frames' mean error cannot be seen (nothing in the block is fixed to the
        // machine): the whole map sits off by it. Compare corrections and errors with
        // their means taken out, and the nodes where the mean error puts the block.
        let mean = |v: &[Vec2]| v.iter().fold(Vec2::ZERO, |a, b| a + *b) * (1.0 / v.len() as f64);
        let (me, mc) = (mean(&errors), mean(&map.registration.corrections));
        let registered = accuracy(&map, &block, origin - (me - mc), 5.0);
        let worst = errors
            .iter()
            .zip(&map.registration.corrections)
            .map(|(e, c)| ((*e - me) - (*c - mc)).norm())
            .fold(0.0, f64::max);
        eprintln!(
            "{preset:?}: commanded positions only: RMS {:.4} mm p99 {:.4}; registered ({} pairs, {} rejected, residual {:.4} mm): RMS {:.4} p99 {:.4}, worst correction error {worst:.4} mm, mean error {:.4} mm",
            plain.node_rms_mm,
            plain.node_p99_mm,
            map.registration.pairs,
            map.registration.rejected,
            map.registration.residual_rms_mm,
            registered.node_rms_mm,
            registered.node_p99_mm,
            (me - mc).norm()
        );
        assert!(
            plain.node_rms_mm > 0.05,
            "the error shows without registration"
        );
        assert!(worst <= 0.01, "corrections off by {worst} mm");
        assert!(
            registered.node_rms_mm <= 0.03 && registered.node_p99_mm <= 0.1,
            "{registered:?}"
        );
    }
}

#[test]
fn the_calibrate_command_measures_a_lens_from_pictures_of_a_checkerboard() {
    use crate::util::{honeycut, scratch};
    let dir = scratch("calibrate-cli");
    // Pictures a camera with this lens took of a 9 × 7 board of 4 mm squares.
    let lens = CameraModel {
        k1: -0.06,
        k2: 0.015,
        ..CameraModel::default()
    };
    let mut pictures = Vec::new();
    for (i, view) in checkerboard_views(&lens, &Imaging::default(), 0.0)
        .iter()
        .enumerate()
    {
        let p = dir.join(format!("view{i}.png"));
        view.save(&p).expect("save");
        pictures.push(p.to_str().expect("path").to_string());
    }
    let out = dir.join("camera.json");
    let mut args = vec!["calibrate", "--json", "-o", out.to_str().expect("path")];
    args.extend(pictures.iter().map(String::as_str));
    let (c, o, e) = honeycut(&args);
    assert_eq!(c, 0, "{e}");
    let r: serde_json::Value = serde_json::from_str(&o).expect("json");
    let (k1, k2) = (r["k1"].as_f64().expect("k1"), r["k2"].as_f64().expect("k2"));
    assert!(
        (k1 - lens.k1).abs() < 0.01 && (k2 - lens.k2).abs() < 0.03,
        "{r}"
    );
    let written: CameraModel =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("read")).expect("camera");
    assert_eq!(written.k1, k1);
    // A picture without the board is named; too few pictures are refused.
    let blank = dir.join("blank.png");
    vision::camera::GrayImage::new(1280, 960, 40)
        .save(&blank)
        .expect("save");
    let mut args = vec!["calibrate"];
    args.extend(pictures[..2].iter().map(String::as_str));
    args.push(blank.to_str().expect("path"));
    let (c, _, e) = honeycut(&args);
    assert_eq!(c, 1);
    assert!(e.contains("blank.png") && e.contains("checkerboard"), "{e}");
    let (c, _, e) = honeycut(&["calibrate", &pictures[0]]);
    assert_eq!(c, 1);
    assert!(e.contains("at least 3"), "{e}");
}

#[test]
fn a_scan_moves_a_controller_on_a_serial_port_and_a_real_camera_is_named() {
    // The twin camera carried by a controller on a pseudo-terminal (`honeycut twin-serve`,
    // a separate process): every frame's move goes over the serial protocol.
    use crate::util::{honeycut, scratch};
    let dir = scratch("scan-serial");
    let block = dir.join("block.json");
    let b = block.to_str().expect("path");
    let (c, _, e) = honeycut(&["generate", "--seed", "2", "--size", "120x90", "-o", b]);
    assert_eq!(c, 0, "{e}");
    let link = dir.join("tty");
    let server = crate::util::twin_serve(&link, 30);
    let port = link.to_str().expect("path");
    // Locked at power-on: without --home the scan is refused, and says what to do.
    let (code0, _, stderr0) = honeycut(&["scan", "--twin", "--block", b, "--port", port]);
    let (code, stdout, stderr) = honeycut(&[
        "--json", "scan", "--twin", "--block", b, "--port", port, "--report", "--home",
    ]);
    // A real camera that is not there: named, before anything moves.
    let (code2, _, stderr2) = honeycut(&[
        "scan",
        "--device",
        "/dev/video-none",
        "--port",
        port,
        "--region",
        "0,0,50,50",
    ]);
    let s = crate::util::stop_twin_serve(server);
    assert_ne!(code0, 0);
    assert!(
        stderr0.contains("in alarm")
            && stderr0.contains("--home")
            && stderr0.contains("scan again"),
        "{stderr0}"
    );
    assert_eq!(code, 0, "{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    let frames = r["frames"].as_u64().expect("frames");
    assert!(frames >= 4, "{r}");
    assert!(
        r["accuracy"]["wall_precision"].as_f64().expect("precision") >= 0.99,
        "{r}"
    );
    // Connect and home, then one move a frame.
    assert!(s["lines"].as_u64().expect("lines") >= frames, "{s}");
    assert_eq!(code2, 1);
    assert!(stderr2.contains("/dev/video-none"), "{stderr2}");
    // A real camera needs the machine that carries it.
    let (c, _, e) = honeycut(&["scan", "--device", "/dev/video0", "--region", "0,0,50,50"]);
    assert_eq!(c, 1);
    assert!(e.contains("--port"), "{e}");
}

#[test]
fn saved_frames_are_recognised_again_without_a_machine_and_bad_ones_are_named() {
    use crate::util::{honeycut, scratch};
    let dir = scratch("scan-frames");
    let block = dir.join("block.json");
    let b = block.to_string_lossy().to_string();
    let (c, _, e) = honeycut(&[
        "generate", "--preset", "typical", "--seed", "4", "--size", "150x100", "-o", &b,
    ]);
    assert_eq!(c, 0, "{e}");
    // A scan on the twin (the machine off by 0.05 mm at each frame), every frame saved.
    let frames = dir.join("frames");
    let (live_map, replay_map) = (dir.join("live.json"), dir.join("replay.json"));
    let (c, live, e) = honeycut(&[
        "--json",
        "scan",
        "--twin",
        "--block",
        &b,
        "--region",
        "0,0,90,70",
        "--position-error",
        "0.05",
        "--report",
        "--save-frames",
        &frames.to_string_lossy(),
        "-o",
        &live_map.to_string_lossy(),
        "--save-camera",
        &dir.join("measured.json").to_string_lossy(),
    ]);
    assert_eq!(c, 0, "{e}");
    let live: serde_json::Value = serde_json::from_str(&live).expect("json");
    // Too small a scan, with too much scatter, to measure the walls' scale: the camera is
    // not written, and the scan says why (the map is written all the same).
    assert!(
        e.contains("--save-camera") && e.contains("not written") && e.contains("scatter"),
        "{e}"
    );
    assert!(!dir.join("measured.json").exists());
    assert_eq!(live["saved_camera"], serde_json::Value::Null, "{live}");
    assert_eq!(live["feature_scale"], 0.0, "{live}");
    let manifest: vision::recorded::FrameManifest = serde_json::from_str(
        &std::fs::read_to_string(frames.join("manifest.json")).expect("manifest"),
    )
    .expect("a frames manifest");
    assert_eq!(
        manifest.frames.len() as u64,
        live["frames"].as_u64().expect("frames")
    );
    // The same frames from disk, no machine: the same map, bit for bit, and the same figures.
    let replay = |d: &std::path::Path, out: Option<&std::path::Path>| {
        let mut args = vec![
            "--json".to_string(),
            "scan".into(),
            "--frames".into(),
            d.to_string_lossy().into(),
            "--block".into(),
            b.clone(),
            "--report".into(),
        ];
        if let Some(o) = out {
            args.extend(["-o".into(), o.to_string_lossy().into()]);
        }
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        honeycut(&refs)
    };
    let (c, again, e) = replay(&frames, Some(&replay_map));
    assert_eq!(c, 0, "{e}");
    let again: serde_json::Value = serde_json::from_str(&again).expect("json");
    assert_eq!(
        std::fs::read(&live_map).expect("live map"),
        std::fs::read(&replay_map).expect("replayed map")
    );
    for k in [
        "nodes",
        "walls",
        "double_walls",
        "frames",
        "largest_correction_mm",
    ] {
        assert_eq!(live[k], again[k], "{k}");
    }
    assert_eq!(live["accuracy"], again["accuracy"]);
    // The walls missed are listed, by their ends, as many as the recall says.
    let missed = live["accuracy"]["missed_walls"]
        .as_array()
        .expect("missed walls");
    assert_eq!(
        missed.is_empty(),
        live["accuracy"]["wall_recall"].as_f64() == Some(1.0),
        "{}",
        live["accuracy"]
    );
    // A camera that carries a larger scan's walls' scale (`--save-camera` there) lends it
    // to this scan, which cannot measure its own; a camera named other than .json is
    // refused before anything is scanned.
    let lent = dir.join("lent.json");
    std::fs::write(
        &lent,
        serde_json::to_string(&CameraModel {
            walls_scale: 1.0e-4,
            ..manifest.camera.clone()
        })
        .expect("camera json"),
    )
    .expect("write");
    let f = frames.to_string_lossy().to_string();
    let l = lent.to_string_lossy().to_string();
    let (c, o, e) = honeycut(&["--json", "scan", "--frames", &f, "--camera", &l]);
    assert_eq!(c, 0, "{e}");
    let o: serde_json::Value = serde_json::from_str(&o).expect("json");
    assert_eq!(o["feature_scale"], 1.0e-4, "{o}");
    assert_eq!(o["feature_scale_from_camera"], true, "{o}");
    let (c, _, e) = honeycut(&["scan", "--frames", &f, "--save-camera", "camera.txt"]);
    assert_eq!(c, 1);
    assert!(
        e.contains("--save-camera camera.txt") && e.contains(".json"),
        "{e}"
    );
    // A frame as JPEG is read too (lossy: close, not equal).
    let copy = |name: &str| {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).expect("mkdir");
        for f in std::fs::read_dir(&frames).expect("frames") {
            let f = f.expect("entry").path();
            std::fs::copy(&f, d.join(f.file_name().expect("name"))).expect("copy");
        }
        d
    };
    let jpeg = copy("jpeg");
    let first = &manifest.frames[0].file;
    let image = vision::camera::read_image(&jpeg.join(first)).expect("png");
    image.save(&jpeg.join("frame-0001.jpg")).expect("jpeg");
    let text = std::fs::read_to_string(jpeg.join("manifest.json")).expect("manifest");
    std::fs::write(
        jpeg.join("manifest.json"),
        text.replacen(first, "frame-0001.jpg", 1),
    )
    .expect("write");
    let (c, j, e) = replay(&jpeg, None);
    assert_eq!(c, 0, "{e}");
    let j: serde_json::Value = serde_json::from_str(&j).expect("json");
    let rms = |v: &serde_json::Value| v["accuracy"]["node_rms_mm"].as_f64().expect("rms");
    assert!(
        j["accuracy"]["wall_recall"] == live["accuracy"]["wall_recall"]
            && (rms(&j) - rms(&live)).abs() < 0.01,
        "JPEG {j}\nPNG {live}"
    );
    // Bad ones are named: a missing frame, a frame of another size, an unreadable one,
    // a manifest that is not one, and a machine or a region given with saved frames.
    let missing = copy("missing");
    std::fs::remove_file(missing.join(&manifest.frames[1].file)).expect("rm");
    let (c, _, e) = replay(&missing, None);
    assert_eq!(c, 1);
    assert!(
        e.contains("1 of") && e.contains(&format!("2 ({})", manifest.frames[1].file)),
        "{e}"
    );
    let small = copy("small");
    let half = vision::camera::GrayImage::new(image.width / 2, image.height / 2, 128);
    half.save(&small.join(&manifest.frames[1].file))
        .expect("save");
    let (c, _, e) = replay(&small, None);
    assert_eq!(c, 1);
    assert!(e.contains("frame 2") && e.contains("px, the camera"), "{e}");
    let garbled = copy("garbled");
    std::fs::write(garbled.join(first), b"not a picture").expect("write");
    let (c, _, e) = replay(&garbled, None);
    assert_eq!(c, 1);
    assert!(e.contains("frame 1") && e.contains("not a picture"), "{e}");
    let wrong = copy("wrong");
    std::fs::write(
        wrong.join("manifest.json"),
        "{\"format\": \"honeycut-frames\",\n \"frames\": 3}",
    )
    .expect("write");
    let (c, _, e) = replay(&wrong, None);
    assert_eq!(c, 1);
    assert!(e.contains("manifest.json") && e.contains("line 2"), "{e}");
    let f = frames.to_string_lossy().to_string();
    for extra in [["--port", "/dev/null"], ["--region", "0,0,10,10"]] {
        let (c, _, e) = honeycut(&["scan", "--frames", &f, extra[0], extra[1]]);
        assert_eq!(c, 1);
        assert!(e.contains(&format!("leave out {}", extra[0])), "{e}");
    }
}

#[test]
fn the_calibrate_command_finds_a_tilted_twins_pose_and_the_scan_maps_through_it() {
    use crate::util::{honeycut, scratch};
    let dir = scratch("scan-pose");
    let path = |name: &str| dir.join(name).display().to_string();
    std::fs::write(
        dir.join("lens.json"),
        r#"{"focal_px": 4266.67, "k1": -0.36, "k2": 0.5}"#,
    )
    .expect("write lens");
    let run = |args: &[&str]| {
        let (c, o, e) = honeycut(args);
        assert_eq!(c, 0, "honeycut {args:?}: {e}");
        (o, e)
    };
    let (b, lens, cam) = (path("block.json"), path("lens.json"), path("camera.json"));
    run(&[
        "generate", "--preset", "typical", "--seed", "3", "--size", "100x80", "-o", &b,
    ]);
    let (o, _) = run(&[
        "calibrate",
        "--twin",
        "--tilt",
        "0.5,-0.3",
        "--roll",
        "0.4",
        "--board-depth",
        "40",
        "--camera",
        &lens,
        "-o",
        &cam,
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&o).expect("json");
    let pose = &v["pose"];
    let close = |got: &serde_json::Value, want: f64, tol: f64| {
        let g = got.as_f64().expect("number");
        assert!((g - want).abs() < tol, "{g} for {want}: {v}");
    };
    close(&pose["tilt_x_deg"], 0.5, 0.06);
    close(&pose["tilt_y_deg"], -0.3, 0.06);
    close(&pose["roll_deg"], 0.4, 0.02);
    close(&v["height_over_top_mm"], 4266.67 / 20.0, 0.2);
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cam).expect("camera")).expect("json");
    close(&written["pose"]["roll_deg"], 0.4, 0.02);
    // The same tilted twin, scanned through the calibrated camera and through one that
    // believes it looks straight down.
    let rms = |camera: &str| {
        let (o, _) = run(&[
            "scan", "--twin", "--block", &b, "--report", "--tilt", "0.5,-0.3", "--roll", "0.4",
            "--camera", camera, "--json",
        ]);
        let v: serde_json::Value = serde_json::from_str(&o).expect("json");
        assert_eq!(v["optics"], "perspective", "{v}");
        v["accuracy"]["node_rms_mm"].as_f64().expect("rms")
    };
    let (good, bad) = (rms(&cam), rms(&lens));
    assert!(good <= 0.03, "calibrated: {good} mm");
    assert!(bad > 0.1, "uncalibrated: {bad} mm");
    // Matte aramid under the dome with this lens: the scan warns that the parallax is
    // beyond what recognition handles; under the ring light it does not.
    let dome_aramid = |extra: &[&str]| {
        let mut args = vec![
            "scan",
            "--twin",
            "--block",
            &b,
            "--report",
            "--light",
            "diffuse",
            "--surface",
            "aramid",
            "--json",
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let (o, e) = dome_aramid(&[]);
    assert!(
        e.contains("more than recognition was measured to handle"),
        "{e}"
    );
    assert!(e.contains("--tophat-mm 0.5 --width-tophat-mm 0.8"), "{e}");
    // With it the scan takes nodes only near each frame's centre, where the feet are
    // within what it handles: no warning, more frames.
    let frames = |v: &serde_json::Value| v["frames"].as_u64().expect("frames");
    let wide: serde_json::Value = serde_json::from_str(&o).expect("json");
    assert!(wide["height"].get("take_within_mm").is_none(), "{wide}");
    let (saved, live_map) = (path("near-frames"), path("near-live.json"));
    let matte = ["--tophat-mm", "0.5", "--width-tophat-mm", "0.8"];
    let (o, e) = dome_aramid(&[&matte[..], &["--save-frames", &saved, "-o", &live_map]].concat());
    assert!(!e.contains("more than recognition"), "{e}");
    let near: serde_json::Value = serde_json::from_str(&o).expect("json");
    // Its frames, saved and recognised again, are read as it read them: nodes near each
    // frame's centre (the manifest keeps the radius), the same map bit for bit.
    let replay_map = path("near-replay.json");
    let (o, e) = run(&[
        &[
            "scan", "--frames", &saved, "--block", &b, "--report", "--json",
        ][..],
        &matte[..],
        &["-o", &replay_map],
    ]
    .concat());
    let again: serde_json::Value = serde_json::from_str(&o).expect("json");
    assert_eq!(
        again["take_within_mm"], near["height"]["take_within_mm"],
        "{e}"
    );
    assert_eq!(
        std::fs::read(&live_map).expect("live map"),
        std::fs::read(&replay_map).expect("replayed map"),
        "the saved frames recognised again gave another map"
    );
    let h = &near["height"];
    let r = h["take_within_mm"].as_f64().expect("take_within_mm");
    close(
        &h["parallax_mm"],
        h["parallax_handled_mm"].as_f64().expect("handled"),
        1e-6,
    );
    close(
        &h["take_within_mm"],
        h["parallax_handled_mm"].as_f64().expect("handled")
            * h["over_top_mm"].as_f64().expect("over top")
            / 40.0,
        1e-6,
    );
    assert!(r > 10.0, "{h}");
    assert!(
        frames(&near) > frames(&wide),
        "{} against {}",
        frames(&near),
        frames(&wide)
    );
    let (_, e) = run(&[
        "scan",
        "--twin",
        "--block",
        &b,
        "--report",
        "--surface",
        "aramid",
    ]);
    assert!(!e.contains("more than recognition"), "{e}");
    // A top-hat that is no width is refused before anything moves.
    for bad in ["0", "-1", "NaN", "40"] {
        let (c, _, e) = honeycut(&["scan", "--twin", "--block", &b, "--tophat-mm", bad]);
        assert_ne!(c, 0, "--tophat-mm {bad}");
        assert!(
            e.contains("--tophat-mm") && e.contains("at most 5"),
            "{bad}: {e}"
        );
    }
}
