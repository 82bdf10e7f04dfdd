//! `scan` and `calibrate`: the camera over the block (the twin camera, or a real one
//! carried by the machine), frames recognised into a block map; the lens from pictures
//! of a checkerboard.

use crate::error::{load_block, read_json, refuse, write_file};
use crate::link::Link;
use crate::machine::{twin_controller, RecordRequest};
use crate::progress::{Progress, Step, WarnOnce};
use crate::settings::SettingsSource;
use crate::{Error, Result};
use driver::emulator::Faults;
use driver::machine::Machine;
use driver::serial::{SerialConfig, SerialMachine};
use driver::twin::TwinMachine;
use scenes::geom::Vec2;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use vision::accuracy::accuracy;
use vision::camera::CameraModel;
use vision::map::to_block;
use vision::scan::{positions_covering, ScanOptions};
use vision::twin::{Imaging, TwinCamera};

/// A camera's model from JSON (`calibrate` writes it), checked the same way wherever it
/// is read.
pub fn load_camera(path: &Path) -> Result<CameraModel> {
    let m: CameraModel = read_json(path, "a camera (JSON from `honeycut calibrate`)")?;
    if !(m.px_per_mm > 0.0 && m.focal_px > 0.0 && m.width_px >= 64 && m.height_px >= 64) {
        return Err(Error::Content {
            path: path.to_path_buf(),
            message: "the camera needs px_per_mm and focal_px > 0 and at least 64 × 64 px".into(),
        });
    }
    Ok(m)
}

/// Which camera scans.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScanCamera {
    /// The twin camera, looking at the request's block.
    Twin,
    /// A real V4L2 camera (/dev/video0, or its number), moved by the controller on `port`.
    Device(String),
    /// Frames saved earlier (`save_frames`, here or on another machine): recognised again
    /// without a machine, at the positions their manifest gives.
    Frames(PathBuf),
}

/// What to scan, and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScanRequest {
    pub camera: ScanCamera,
    /// Move the camera with the controller on this serial port (default: the twin).
    pub port: Option<String>,
    pub baud: u32,
    /// Home the machine before the scan. Without it a controller in alarm is refused
    /// (homing moves the machine: only the operator asks for it); one that is not scans
    /// from where it stands. A twin of the scan's own is homed as it powers on locked.
    pub home: bool,
    /// The block the twin camera looks at (and the truth for `report`).
    pub block: Option<PathBuf>,
    /// Region to scan, block frame: x0, y0, x1, y1 mm (default: the whole block).
    pub region_mm: Option<[f64; 4]>,
    /// Where to write the recognised map.
    pub output: Option<PathBuf>,
    /// Write the map in the block frame instead of machine coordinates.
    pub block_frame: bool,
    /// Compare with the block (node error, wall recall and precision, double walls).
    pub report: bool,
    /// The panorama with what was recognised drawn over it (.png).
    pub picture: Option<PathBuf>,
    /// Sensor noise of the twin camera, grey levels, and its seed.
    pub noise: f64,
    pub seed: u64,
    /// The twin machine's positioning error at each frame, mm (sd per axis).
    pub position_error_mm: f64,
    /// Register the frames against each other (else place them where commanded).
    pub registration: bool,
    /// The camera (JSON from `calibrate`); without one the default camera (for the
    /// perspective twin a 16 mm lens on 3.75 µm pixels, 20 px/mm at the top face).
    pub camera_model: Option<PathBuf>,
    /// Write the camera with the walls' scale this scan measured from the machine's
    /// moves (`walls_scale`), for scans too small to measure their own.
    pub save_camera: Option<PathBuf>,
    /// What the twin camera sees: flat bands, or the walls in perspective (the default),
    /// their light, foil and the camera's true pose.
    pub twin: TwinScene,
    /// Save every frame (a PNG each and a manifest of where it was taken) into this folder.
    pub save_frames: Option<PathBuf>,
    pub settings: SettingsSource,
    pub record: RecordRequest,
    /// How frames are recognised (the top-hats' kernels and the rest).
    #[serde(default)]
    pub vision: vision::recognise::VisionOptions,
}

impl Default for ScanRequest {
    fn default() -> Self {
        ScanRequest {
            camera: ScanCamera::Twin,
            port: None,
            baud: 115_200,
            home: false,
            block: None,
            region_mm: None,
            output: None,
            block_frame: false,
            report: false,
            picture: None,
            noise: 4.0,
            seed: 1,
            position_error_mm: 0.0,
            registration: true,
            camera_model: None,
            save_camera: None,
            twin: TwinScene::default(),
            save_frames: None,
            settings: SettingsSource::default(),
            record: RecordRequest::default(),
            vision: Default::default(),
        }
    }
}

pub use vision::recognise::VisionOptions;
/// The twin scene's light and foil, and how frames are recognised: the console picks them.
pub use vision::twin::scene::{Light, Surface};

/// How the twin camera sees the block (the real camera sees what it sees).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwinScene {
    pub optics: vision::twin::scene::Optics,
    pub light: vision::twin::scene::Light,
    pub surface: vision::twin::scene::Surface,
    /// How the twin camera really sits on the head: a camera model whose pose differs
    /// (an uncalibrated one, pose zero) maps the block off by what it does not know.
    pub pose: vision::optics::Pose,
}

impl Default for TwinScene {
    fn default() -> Self {
        TwinScene {
            optics: vision::twin::scene::Optics::Perspective,
            light: Default::default(),
            surface: Default::default(),
            pose: Default::default(),
        }
    }
}

/// What a scan found.
#[derive(Clone, Debug, Serialize)]
pub struct ScanReport {
    /// The twin camera's optics, and for one in perspective where it stands over the
    /// block and the parallax where nodes are taken.
    pub optics: Option<vision::twin::scene::Optics>,
    pub height: Option<vision::height::ScanHeight>,
    pub frames: usize,
    pub seconds: f64,
    pub area_mm2: f64,
    pub nodes: usize,
    pub walls: usize,
    pub double_walls: usize,
    pub unknown_regions: usize,
    /// Frames left out as out of focus.
    pub out_of_focus_frames: Vec<usize>,
    /// Frame pairs registered by phase correlation, the largest correction and what the
    /// fit leaves, mm.
    pub registered_pairs: usize,
    pub largest_correction_mm: f64,
    pub registration_residual_mm: f64,
    /// The recognised features' scale against the camera's, from the machine's moves
    /// (dimensionless; 0 when not taken) and its uncertainty.
    pub feature_scale: f64,
    pub feature_scale_sigma: f64,
    /// Whether `feature_scale` is the camera file's (`walls_scale`, from a larger scan)
    /// rather than this scan's own.
    pub feature_scale_from_camera: bool,
    /// Where the camera with this scan's walls' scale was written (`save_camera`; `None`
    /// when not asked, or when this scan could not measure it).
    pub saved_camera: Option<PathBuf>,
    pub accuracy: Option<vision::accuracy::Accuracy>,
    pub output: Option<PathBuf>,
    pub frame: &'static str,
    pub picture: Option<PathBuf>,
    /// What carried the camera: the machine twin, the controller on a port, the link a
    /// session holds, or none (saved frames).
    pub moved_by: String,
    /// The radius around each frame's centre nodes were taken within, mm (None: whole
    /// frames, less their border).
    pub take_within_mm: Option<f64>,
    /// The recognised map.
    #[serde(skip)]
    pub map: Block,
    #[serde(skip)]
    what: String,
}

/// Scans the block (the CLI's `scan`: a machine of its own, homed first).
pub fn scan(r: &ScanRequest, progress: &dyn Progress) -> Result<ScanReport> {
    scan_with(None, r, progress)
}

/// [`scan`] on the machine a session holds ([`Link`], the console's connection). Where
/// the link has connected, the camera is carried by that machine: the held twin, or the
/// controller on its port, which is not opened again (an Arduino's GRBL would restart and
/// forget it was homed). It is homed only if it is locked (in alarm), as a job's runner
/// does; the request then gives no `port` of its own. Without a connected link it is
/// [`scan`]. A step that fails on a machine that no longer answers closes a port's link.
pub fn scan_on(link: &mut Link, r: &ScanRequest, progress: &dyn Progress) -> Result<ScanReport> {
    let result = scan_with(Some(link), r, progress);
    if result.is_err() {
        crate::link::settle(link);
    }
    result
}

fn scan_with(
    link: Option<&mut Link>,
    r: &ScanRequest,
    progress: &dyn Progress,
) -> Result<ScanReport> {
    let link = link.filter(|l| l.connected());
    refuse_what_cannot_scan(r, link.as_deref())?;
    let m = r.settings.load()?.machine;
    let block = r.block.as_deref().map(load_block).transpose()?;
    let origin = m.machine_from_block();
    let recorded = match &r.camera {
        ScanCamera::Frames(dir) => Some(vision::recorded::RecordedCamera::open(
            dir,
            r.camera_model.as_deref().map(load_camera).transpose()?,
        )?),
        _ => None,
    };
    let (lo, hi) = scan_area(r, recorded.as_ref(), block.as_ref(), origin)?;
    let perspective = r.twin.optics == vision::twin::scene::Optics::Perspective;
    let model = match &r.camera_model {
        Some(p) => load_camera(p)?,
        None if perspective => CameraModel::on_lens(16.0, 3.75),
        None => CameraModel::default(),
    };
    let wall_height_mm = block.as_ref().map_or(40.0, |b| b.height_mm);
    let scene = vision::twin::scene::Scene {
        wall_height_mm,
        light: r.twin.light,
        surface: r.twin.surface,
        pose: r.twin.pose,
        ..Default::default()
    };
    let height = plan_height(r, &model, &scene, progress);
    let imaging = Imaging {
        noise: r.noise,
        seed: r.seed,
        optics: r.twin.optics,
        scene,
        ..Imaging::default()
    };
    let ribbon_deg = match (&block, &recorded) {
        (Some(b), _) => b.ribbon_deg,
        (None, Some(rec)) => rec.manifest().ribbon_deg,
        (None, None) => 0.0,
    };
    let frame_positions = recorded.as_ref().map(|rec| rec.positions());
    let frames_take_within_mm = recorded
        .as_ref()
        .and_then(|rec| rec.manifest().take_within_mm);
    let mut camera: Box<dyn vision::camera::Camera> = match (&r.camera, &block) {
        (ScanCamera::Frames(_), _) => Box::new(recorded.expect("opened above")),
        (ScanCamera::Device(device), _) => {
            Box::new(driver::camera::RealCamera::open(device, model)?)
        }
        (ScanCamera::Twin, Some(b)) => {
            let mut c = TwinCamera::new(b, origin, model, imaging);
            c.position_error_mm = r.position_error_mm;
            Box::new(c)
        }
        (ScanCamera::Twin, None) => {
            refuse!("give --twin --block block.json, or --device and --port")
        }
    };
    let opts = ScanOptions {
        ribbon_deg,
        registration: r.registration.then(Default::default),
        vision: r.vision.clone(),
        // As planned for the twin's height; saved frames are read as their scan took them.
        take_within_mm: height
            .as_ref()
            .and_then(|h| h.take_within_mm)
            .or(frames_take_within_mm),
        ..ScanOptions::default()
    };
    let positions = match frame_positions {
        Some(p) => p,
        None => positions_covering(lo + origin, hi + origin, camera.model(), &opts),
    };
    // The head carries the camera over each position through the Machine trait: the
    // machine twin in process, or the controller on the port; saved frames need no machine.
    let mut twin;
    let mut serial;
    let mut lent;
    let moved_by = match (&link, &r.port, &r.camera) {
        (_, _, ScanCamera::Frames(_)) => "none (saved frames)".to_string(),
        (Some(l), _, _) => format!(
            "the held link ({})",
            l.target().map_or_else(String::new, describe_target)
        ),
        (None, Some(port), _) => format!("the controller on {port}"),
        (None, None, _) => "the machine twin".to_string(),
    };
    let from_link = link.is_some() && !matches!(r.camera, ScanCamera::Frames(_));
    let machine: Option<&mut dyn Machine> = match (link, &r.port, &r.camera) {
        (_, _, ScanCamera::Frames(_)) => None,
        (Some(l), _, _) => {
            let held = l
                .held_mut()
                .ok_or_else(|| Error::Request("the link holds no machine".into()))?;
            lent = held.connected()?;
            Some(&mut lent)
        }
        (None, port, camera) => match (port, camera) {
            (Some(port), _) => {
                let mut cfg = SerialConfig::new(port);
                cfg.baud = r.baud;
                serial = SerialMachine::new(cfg);
                Some(&mut serial)
            }
            (None, _) => {
                twin = TwinMachine::new(twin_controller(
                    &m,
                    Default::default(),
                    None,
                    Faults::default(),
                ));
                Some(&mut twin)
            }
        },
    };
    let ms = &m;
    let mut mover = match machine {
        Some(machine) => {
            machine.connect()?;
            // A machine the operator drives moves only as asked: homed when asked, refused
            // in alarm, else it carries the camera from where it stands. The scan's own
            // twin (no link, no port) is homed: it powers on locked and nobody else moves it.
            let own_twin = !from_link && r.port.is_none();
            if r.home || own_twin {
                machine.home()?;
            } else if machine.status()?.state == driver::grbl::State::Alarm {
                return Err(driver::runner::RunError::MustHome {
                    machine: machine.name(),
                    why: "the controller is in alarm (locked until homed)".into(),
                    again: "scan",
                }
                .into());
            }
            Some(move |centre: Vec2| -> Result<(), vision::scan::MoveError> {
                let head = ms.head_for_camera(centre, 0.0);
                machine
                    .command(&planner::gcode::rapid_to(head, ms.safe_z_mm, 0.0))
                    .map_err(Into::into)
            })
        }
        None => None,
    };
    let mut saving;
    let camera: &mut dyn vision::camera::Camera = match &r.save_frames {
        Some(dir) => {
            saving = vision::recorded::FrameRecorder::new(
                camera.as_mut(),
                dir,
                ribbon_deg,
                opts.take_within_mm,
            )?;
            &mut saving
        }
        None => camera.as_mut(),
    };
    let mut shown = Shown {
        camera,
        progress,
        frames: 0,
        total: positions.len(),
    };
    let camera: &mut dyn vision::camera::Camera = &mut shown;
    let rec = r.record.recorder(&m)?;
    let warn = WarnOnce::new(progress, "the recording");
    if let (Some(rec), Some(b)) = (&rec, &block) {
        warn.check(rec.block(b));
    }
    let model = camera.model().clone();
    let mut panorama = match &r.picture {
        Some(_) => Some(panorama_for(&positions, &model)?),
        None => None,
    };
    let mut picture_error = None;
    let step = Step::new(progress, "scanning", Some(positions.len() as u64));
    let t = std::time::Instant::now();
    let map = vision::scan::scan_watched(
        camera,
        &positions,
        &opts,
        mover
            .as_mut()
            .map(|m| m as &mut dyn FnMut(Vec2) -> Result<(), vision::scan::MoveError>),
        &mut |done, _| step.set(done as u64),
        &mut |f, centre, image, det| {
            if let Some(rec) = &rec {
                let px: Vec<Vec2> = det.nodes.iter().map(|n| model.distort(n.px)).collect();
                warn.check(rec.camera_frame(f, image.width, image.height, &image.data, &px));
            }
            if let Some(p) = panorama.as_mut() {
                if let Err(e) = p.add(image, &model, centre) {
                    picture_error.get_or_insert(e);
                }
            }
        },
        &|| progress.cancelled(),
    )?;
    drop(step);
    if let Some(e) = picture_error {
        return Err(e.into());
    }
    if let Some(rec) = &rec {
        let walls: Vec<(usize, usize, bool)> = map.walls.iter().map(|w| (w.0, w.1, w.3)).collect();
        warn.check(rec.scanned(&map.nodes, &walls));
        rec.flush();
    }
    let seconds = t.elapsed().as_secs_f64();
    let frame_origin = if r.block_frame { origin } else { Vec2::ZERO };
    let defaults = Block::empty(Vec::new());
    let (height_mm, foil_mm) = block
        .as_ref()
        .map_or((defaults.height_mm, defaults.foil_mm), |b| {
            (b.height_mm, b.foil_mm)
        });
    let scanned = to_block(&map, height_mm, foil_mm, frame_origin)?;
    if let Some(p) = &r.output {
        scanned.save(p)?;
    }
    let acc = block
        .as_ref()
        .filter(|_| r.report)
        .map(|b| accuracy(&map, b, origin, 5.0));
    let saved_camera = save_camera(r, &map, &model, progress)?;
    if let (Some(p), Some(path)) = (&panorama, &r.picture) {
        let (missed, false_walls) = match &acc {
            Some(acc) => (acc.missed_walls.clone(), acc.false_walls.clone()),
            None => (Vec::new(), Vec::new()),
        };
        p.save_with(&map, &missed, &false_walls, path)?;
    }
    Ok(ScanReport {
        optics: (r.camera == ScanCamera::Twin).then_some(r.twin.optics),
        height,
        frames: map.frames,
        seconds,
        area_mm2: (hi.x - lo.x) * (hi.y - lo.y),
        nodes: scanned.nodes.len(),
        walls: scanned.walls.len(),
        double_walls: scanned.walls.iter().filter(|w| w.double).count(),
        unknown_regions: scanned.unknown.len(),
        out_of_focus_frames: map.out_of_focus.clone(),
        registered_pairs: map.registration.pairs,
        largest_correction_mm: map
            .registration
            .corrections
            .iter()
            .map(|c| c.norm())
            .fold(0.0, f64::max),
        registration_residual_mm: map.registration.residual_rms_mm,
        feature_scale: map.registration.scale,
        feature_scale_sigma: map.registration.scale_sigma,
        feature_scale_from_camera: map.registration.scale_from_camera,
        saved_camera,
        accuracy: acc,
        output: r.output.clone(),
        frame: if r.block_frame {
            "block frame"
        } else {
            "machine coordinates"
        },
        picture: r.picture.clone(),
        moved_by,
        take_within_mm: opts.take_within_mm,
        map: scanned,
        what: match (&r.camera, &r.block) {
            (ScanCamera::Frames(d), _) => format!("the frames saved in {}", d.display()),
            (ScanCamera::Device(d), _) => format!("the block under camera {d}"),
            (ScanCamera::Twin, Some(b)) => format!("{} with the twin camera", b.display()),
            (ScanCamera::Twin, None) => "the block".into(),
        },
    })
}

/// Where to scan, block frame: the saved frames' own area, the region asked for, or the
/// block's outline.
fn scan_area(
    r: &ScanRequest,
    recorded: Option<&vision::recorded::RecordedCamera>,
    block: Option<&Block>,
    origin: Vec2,
) -> Result<(Vec2, Vec2)> {
    Ok(match (recorded, r.region_mm) {
        // The frames' own area, block frame.
        (Some(rec), _) => {
            let half = rec.manifest().camera.view_mm() * 0.5;
            let (lo, hi) = scenes::geom::bounding_box(rec.positions())
                .ok_or_else(|| Error::Request("the saved scan has no frames".into()))?;
            (lo - half - origin, hi + half - origin)
        }
        (None, region) => match region {
            Some(v) => {
                if !(v.iter().all(|x| x.is_finite()) && v[2] > v[0] && v[3] > v[1]) {
                    refuse!("--region {v:?}: give X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0");
                }
                (Vec2::new(v[0], v[1]), Vec2::new(v[2], v[3]))
            }
            None => match block {
                Some(b) => scenes::geom::bounding_box(b.outline.iter().copied())
                    .ok_or_else(|| Error::Request("the block has no outline".into()))?,
                None => refuse!("--region X0,Y0,X1,Y1: where to scan (block frame, mm)"),
            },
        },
    })
}

/// Where the twin camera in perspective stands for the block's height, taking nodes only
/// near each frame's centre where the walls' feet would appear farther out than
/// recognition handles; warns when even that is more than it handles.
fn plan_height(
    r: &ScanRequest,
    model: &CameraModel,
    scene: &vision::twin::scene::Scene,
    progress: &dyn Progress,
) -> Option<vision::height::ScanHeight> {
    let border_mm = ScanOptions::default().border_mm;
    let perspective = r.twin.optics == vision::twin::scene::Optics::Perspective;
    let height = (r.camera == ScanCamera::Twin && perspective).then(|| {
        let h = vision::height::ScanHeight::plan(
            model,
            scene.wall_height_mm,
            border_mm,
            r.vision.parallax_handled_mm(scene.light, scene.surface),
        );
        // Feet farther out than recognition handles: take nodes only near each frame's
        // centre, where they are within it, and stand the frames closer (more of them),
        // when that still leaves room for a wall.
        let half = model.view_mm() * 0.5;
        let radius_mm = h.radius_handled_mm().min(half.x.min(half.y) - border_mm);
        if !h.within() && radius_mm >= ScanOptions::LEAST_TAKE_WITHIN_MM {
            h.taking_within(radius_mm)
        } else {
            h
        }
    });
    if let Some(h) = height.as_ref().filter(|h| !h.within()) {
        let handled = if h.parallax_handled_mm > 0.0 {
            format!(
                "{:.1} mm): a longer lens (the camera higher), or the ring light",
                h.parallax_handled_mm
            )
        } else {
            // Only matte foil under the dome has no limit, and only with the default top-hat.
            let matte = vision::recognise::VisionOptions::matte();
            format!(
                "none with this top-hat: it missed its targets at every lens tried): use the ring light, or the matte-foil recognition (--tophat-mm {} --width-tophat-mm {}), which handles {:.1} mm: the scan then takes nodes only where the feet stay within that, near each frame's centre (more frames)",
                matte.tophat_mm,
                matte.width_tophat_mm.unwrap_or(matte.tophat_mm),
                matte.parallax_handled_mm(scene.light, scene.surface)
            )
        };
        progress.warn(&format!(
            "the walls' feet appear up to {:.1} mm from their top edges where nodes are taken, more than recognition was measured to handle with this light and foil ({handled}",
            h.parallax_mm
        ));
    }
    height
}

/// Writes the camera with this scan's walls' scale where the request asks, when the scan
/// measured it (else says why not): the file later scans take the scale from.
fn save_camera(
    r: &ScanRequest,
    map: &vision::map::ScanMap,
    model: &CameraModel,
    progress: &dyn Progress,
) -> Result<Option<PathBuf>> {
    Ok(match &r.save_camera {
        Some(p) if map.registration.scale != 0.0 && !map.registration.scale_from_camera => {
            let camera = CameraModel {
                walls_scale: map.registration.scale,
                ..model.clone()
            };
            let text =
                serde_json::to_string_pretty(&camera).map_err(|e| Error::Request(e.to_string()))?;
            write_file(p, text + "\n")?;
            Some(p.clone())
        }
        Some(p) => {
            progress.warn(&format!(
                "--save-camera {}: not written: {} (scan a larger area, or with less scatter in the moves)",
                p.display(),
                if !r.registration {
                    "the frames were not registered, so the walls' scale was not measured".to_string()
                } else if map.registration.scale_from_camera {
                    format!(
                        "this scan took the camera's walls' scale ({:+.1} ppm); its own growth (± {:.1} ppm) did not stand out of the machine's scatter",
                        map.registration.scale * 1e6,
                        map.registration.scale_sigma * 1e6
                    )
                } else {
                    format!(
                        "the walls' growth across this scan did not stand out of the machine's scatter (± {:.1} ppm)",
                        map.registration.scale_sigma * 1e6
                    )
                }
            ));
            None
        }
        None => None,
    })
}

/// Refuses a scan request that cannot be carried out, before anything is read or moved:
/// what each camera needs (a block for the twin, a port for a real camera, no machine and
/// no region for saved frames), the files' kinds, the twin's pose and error in range.
fn refuse_what_cannot_scan(r: &ScanRequest, link: Option<&Link>) -> Result<()> {
    for (what, mm) in [
        ("--tophat-mm", Some(r.vision.tophat_mm)),
        ("--width-tophat-mm", r.vision.width_tophat_mm),
    ] {
        if let Some(mm) = mm.filter(|mm| !(mm.is_finite() && *mm > 0.0 && *mm <= 5.0)) {
            refuse!("{what} {mm}: a top-hat's kernel is a width in mm, above 0 and at most 5 (walls are 0.1-0.3 mm wide; the default is 0.8)");
        }
    }
    if let (Some(l), Some(port)) = (link, &r.port) {
        refuse!(
            "--port {port}: the scan goes over the link the session holds ({}); leave out --port, or disconnect first",
            l.target().map_or_else(String::new, describe_target)
        );
    }
    let held_port = link
        .and_then(|l| l.target())
        .is_some_and(|t| matches!(t, crate::machine::Target::Port { .. }));
    if r.camera == ScanCamera::Twin && r.block.is_none() {
        refuse!("--twin: give the block the twin camera looks at (--block block.json)");
    }
    if r.report && r.block.is_none() {
        refuse!("--report compares with the block: give it (--block block.json)");
    }
    if matches!(r.camera, ScanCamera::Device(_)) && r.port.is_none() && !held_port {
        refuse!(
            "--device: a real camera is carried by the real machine; give its controller's --port"
        );
    }
    if let ScanCamera::Frames(dir) = &r.camera {
        if r.port.is_some() {
            refuse!(
                "--frames {}: saved frames are recognised without a machine; leave out --port",
                dir.display()
            );
        }
        if r.region_mm.is_some() {
            refuse!(
                "--frames {}: the saved frames decide where the scan is; leave out --region",
                dir.display()
            );
        }
        if r.save_frames.is_some() {
            refuse!(
                "--frames {}: the frames are saved already; leave out --save-frames",
                dir.display()
            );
        }
    }
    if let Some(p) = &r.save_camera {
        if p.extension().and_then(|e| e.to_str()) != Some("json") {
            refuse!(
                "--save-camera {}: the camera is written as JSON; name it .json",
                p.display()
            );
        }
    }
    if let Some(p) = &r.picture {
        if p.extension().and_then(|e| e.to_str()) != Some("png") {
            refuse!(
                "--picture {}: the panorama is written as PNG; name it .png",
                p.display()
            );
        }
    }
    for (what, v) in [
        ("tilt X", r.twin.pose.tilt_x_deg),
        ("tilt Y", r.twin.pose.tilt_y_deg),
        ("roll", r.twin.pose.roll_deg),
    ] {
        if !(v.is_finite() && v.abs() <= 10.0) {
            refuse!("the twin camera's {what} {v}°: give −10° to 10°");
        }
    }
    if !(r.position_error_mm >= 0.0 && r.position_error_mm <= 1.0) {
        refuse!(
            "--position-error {}: give a standard deviation from 0 to 1 mm",
            r.position_error_mm
        );
    }
    Ok(())
}

/// The machine a link holds, in words.
fn describe_target(t: &crate::machine::Target) -> String {
    match t {
        crate::machine::Target::Twin { .. } => "the machine twin".into(),
        crate::machine::Target::Port { port, baud } => format!("{port} at {baud} baud"),
    }
}

/// A camera whose every frame is also handed to [`Progress::camera_frame`] as it is
/// taken (the console shows it).
struct Shown<'a> {
    camera: &'a mut dyn vision::camera::Camera,
    progress: &'a dyn Progress,
    frames: usize,
    total: usize,
}

impl vision::camera::Camera for Shown<'_> {
    fn model(&self) -> &CameraModel {
        self.camera.model()
    }

    fn grab(
        &mut self,
        centre_in_machine: Vec2,
    ) -> std::result::Result<vision::camera::Frame, vision::camera::CameraError> {
        let f = self.camera.grab(centre_in_machine)?;
        self.frames += 1;
        let view = self.camera.model().view_mm();
        self.progress.camera_frame(&crate::progress::CameraFrame {
            info: crate::progress::FrameInfo {
                frame: self.frames,
                total: self.total,
                axis_at_mm: [centre_in_machine.x, centre_in_machine.y],
                view_mm: [view.x, view.y],
            },
            width: f.image.width,
            height: f.image.height,
            grey: &f.image.data,
        });
        Ok(f)
    }
}

/// A panorama covering every frame, at most ~3000 px across (a large scan's picture
/// stays a few MB).
fn panorama_for(positions: &[Vec2], model: &CameraModel) -> Result<vision::panorama::Panorama> {
    let half = model.view_mm() * 0.5;
    let lo = positions
        .iter()
        .fold(Vec2::new(f64::INFINITY, f64::INFINITY), |l, p| {
            Vec2::new(l.x.min(p.x), l.y.min(p.y))
        })
        - half;
    let hi = positions
        .iter()
        .fold(Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY), |l, p| {
            Vec2::new(l.x.max(p.x), l.y.max(p.y))
        })
        + half;
    let ppm = (3000.0 / (hi.x - lo.x).max(hi.y - lo.y)).clamp(1.0, 10.0);
    Ok(vision::panorama::Panorama::new(lo, hi, ppm)?)
}

impl std::fmt::Display for ScanReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "scanned {:.0} mm² of {}: {} frames in {:.1} s; {} nodes, {} walls ({} double), {} unknown region(s)",
            self.area_mm2,
            self.what,
            self.frames,
            self.seconds,
            self.nodes,
            self.walls,
            self.double_walls,
            self.unknown_regions
        )?;
        writeln!(f, "  the camera carried by {}", self.moved_by)?;
        match (&self.optics, &self.height) {
            (_, Some(h)) => writeln!(
                f,
                "  twin camera in perspective: {:.1} mm over the top face, {:.1} mm over the table for a {:.0} mm block; the walls' feet appear up to {:.1} mm from their top edges where nodes are taken ({})",
                h.over_top_mm,
                h.over_table_mm,
                h.block_height_mm,
                h.parallax_mm,
                if let (true, Some(r)) = (h.within(), h.take_within_mm) {
                    format!("recognition handles {:.1} mm with this light and foil: nodes taken within {r:.1} mm of each frame's centre, the frames closer", h.parallax_handled_mm)
                } else if h.within() {
                    format!("recognition handles {:.0} mm with this light", h.parallax_handled_mm)
                } else {
                    format!("more than the {:.1} mm recognition was measured to handle with this light and foil", h.parallax_handled_mm)
                }
            )?,
            (Some(vision::twin::scene::Optics::Flat), None) => {
                writeln!(f, "  twin camera: flat (the walls' top edges only, orthographic)")?
            }
            _ => {}
        }
        if let (None, Some(r)) = (&self.height, self.take_within_mm) {
            writeln!(
                f,
                "  nodes taken within {r:.1} mm of each frame's centre (as the scan that saved the frames took them)"
            )?;
        }
        if self.registered_pairs > 0 {
            writeln!(
                f,
                "  frames registered: {} overlapping pairs by phase correlation, corrections up to {:.4} mm, residual {:.4} mm",
                self.registered_pairs, self.largest_correction_mm, self.registration_residual_mm
            )?;
            if self.feature_scale_from_camera {
                writeln!(
                    f,
                    "  the walls seen {:+.1} ppm larger than the camera's scale: the camera file's (a larger scan's), this scan's own growth (± {:.1} ppm) not standing out of the machine's scatter",
                    self.feature_scale * 1e6,
                    self.feature_scale_sigma * 1e6
                )?;
            } else if self.feature_scale != 0.0 {
                writeln!(
                    f,
                    "  the walls seen {:+.1} ppm larger than the camera's scale (± {:.1}; taken from the machine's moves, out of the corrections)",
                    self.feature_scale * 1e6,
                    self.feature_scale_sigma * 1e6
                )?;
            } else if self.feature_scale_sigma.is_finite() {
                writeln!(
                    f,
                    "  the walls' scale against the camera's: none that stands out of the machine's scatter (± {:.1} ppm)",
                    self.feature_scale_sigma * 1e6
                )?;
            }
        }
        if !self.out_of_focus_frames.is_empty() {
            writeln!(
                f,
                "  out of focus, left out: frame(s) {:?} (their area is unknown unless a neighbour saw it)",
                self.out_of_focus_frames
            )?;
        }
        if let Some(acc) = self.accuracy.as_ref().filter(|a| a.matched_nodes == 0) {
            writeln!(
                f,
                "  against the block: none of its {} junctions was found within 1 mm: the map is off as a whole (is the camera calibrated: its pose, --camera; the camera offset and the block origin in the settings?)",
                acc.truth_nodes
            )?;
        } else if let Some(acc) = &self.accuracy {
            writeln!(
                f,
                "  against the block: node error RMS {:.4} mm, p99 {:.4} mm, max {:.4} mm ({} of {} junctions found); the map's scale {:+.1} ppm from the block's (RMS {:.4} mm without it)\n  walls: recall {:.2} %, precision {:.2} %; single/double right {:.2} %",
                acc.node_rms_mm,
                acc.node_p99_mm,
                acc.node_max_mm,
                acc.matched_nodes,
                acc.truth_nodes,
                acc.scale_error * 1e6,
                acc.node_rms_after_scale_mm,
                100.0 * acc.wall_recall,
                100.0 * acc.wall_precision,
                100.0 * acc.double_accuracy
            )?;
            if let Some((truth, found)) = acc.worst_node {
                writeln!(
                    f,
                    "  the worst node: found at ({:.2}, {:.2}), {:.4} mm from the block's at ({:.2}, {:.2}) (machine frame)",
                    found.x,
                    found.y,
                    found.dist(truth),
                    truth.x,
                    truth.y
                )?;
            }
        }
        if let Some(p) = &self.output {
            writeln!(f, "wrote {} ({})", p.display(), self.frame)?;
        }
        if let Some(p) = &self.picture {
            writeln!(f, "wrote {} (panorama and detections)", p.display())?;
        }
        if let Some(p) = &self.saved_camera {
            writeln!(
                f,
                "wrote {} (the camera, the walls {:+.1} ppm larger than its scale)",
                p.display(),
                self.feature_scale * 1e6
            )?;
        }
        Ok(())
    }
}

/// A lens calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrateRequest {
    /// Pictures of the checkerboard taken by the camera, at least 3.
    pub images: Vec<PathBuf>,
    /// Calibrate the twin camera from six views it renders itself (a check of the
    /// procedure), with this lens (k1, k2).
    pub twin_lens: Option<[f64; 2]>,
    /// Squares of the board, columns × rows.
    pub board: [i32; 2],
    pub square_mm: f64,
    /// The camera's known intrinsics (JSON); the default camera without one.
    pub camera: Option<PathBuf>,
    /// Where to write the calibrated camera (JSON).
    pub output: Option<PathBuf>,
    /// How far below the block's top face the board lies, mm: 0 on the top face, the
    /// block's height on the table. The camera's height over the top face (so its scale
    /// there) is the measured height over the board less this.
    pub board_depth_mm: f64,
    /// For the twin: how its camera really sits (what the calibration should find).
    pub twin_pose: vision::optics::Pose,
}

impl Default for CalibrateRequest {
    fn default() -> Self {
        CalibrateRequest {
            images: Vec::new(),
            twin_lens: None,
            board: [9, 7],
            square_mm: 4.0,
            camera: None,
            output: None,
            board_depth_mm: 0.0,
            twin_pose: Default::default(),
        }
    }
}

/// The lens found.
#[derive(Clone, Debug, Serialize)]
pub struct CalibrateReport {
    pub views: usize,
    pub k1: f64,
    pub k2: f64,
    pub reprojection_rms_px: f64,
    pub corner_shift_px: f64,
    pub corner_error_px: Option<f64>,
    /// The camera's pose (extrinsics): its height over the board (and how the views
    /// spread), over the block's top face, the scale there, its tilt and roll.
    pub height_over_board_mm: f64,
    pub height_spread_mm: f64,
    pub height_over_top_mm: f64,
    pub px_per_mm: f64,
    pub pose: vision::optics::Pose,
    /// For the twin: its true height over the top face and pose.
    pub twin_height_over_top_mm: Option<f64>,
    pub twin_pose: Option<vision::optics::Pose>,
    pub output: Option<PathBuf>,
    #[serde(skip)]
    board: [i32; 2],
    #[serde(skip)]
    square_mm: f64,
    #[serde(skip)]
    truth: Option<[f64; 2]>,
}

/// Calibrates the camera's lens.
pub fn calibrate(r: &CalibrateRequest, progress: &dyn Progress) -> Result<CalibrateReport> {
    use vision::calibrate::{calibrate as run_calibration, CalibrationError};
    use vision::camera::read_image;
    let [cols, rows] = r.board;
    if cols < 3 || rows < 3 {
        refuse!("--board {cols}x{rows}: give the squares as COLSxROWS, each at least 3 (e.g. 9x7)");
    }
    if !(r.square_mm > 0.0 && r.square_mm.is_finite()) {
        refuse!(
            "--square-mm {}: give the side of a square in mm",
            r.square_mm
        );
    }
    let guess = match &r.camera {
        Some(p) => load_camera(p)?,
        None => CameraModel::default(),
    };
    let guess = CameraModel {
        k1: 0.0,
        k2: 0.0,
        ..guess
    };
    if !(r.board_depth_mm.is_finite()
        && r.board_depth_mm >= 0.0
        && r.board_depth_mm < guess.working_distance_mm())
    {
        refuse!(
            "--board-depth {}: give how far below the block's top face the board lies, from 0 (on the top face) to less than the camera's height ({:.0} mm)",
            r.board_depth_mm,
            guess.working_distance_mm()
        );
    }
    let _step = Step::new(progress, "calibrating", None);
    let (views, truth) = match r.twin_lens {
        Some([k1, k2]) => {
            let lens = CameraModel {
                k1,
                k2,
                ..guess.clone()
            };
            (
                twin_checkerboard_views(
                    &lens,
                    cols,
                    rows,
                    r.square_mm,
                    r.board_depth_mm,
                    &r.twin_pose,
                ),
                Some(lens),
            )
        }
        None => {
            if r.images.len() < 3 {
                refuse!(
                    "give at least 3 pictures of the checkerboard (or --twin); got {}",
                    r.images.len()
                );
            }
            let mut views = Vec::new();
            for p in &r.images {
                let v = read_image(p)?;
                if (v.width, v.height) != (guess.width_px, guess.height_px) {
                    return Err(Error::Content {
                        path: p.clone(),
                        message: format!(
                            "the picture is {} × {} px but the camera is {} × {} (give its intrinsics with --camera)",
                            v.width, v.height, guess.width_px, guess.height_px
                        ),
                    });
                }
                views.push(v);
            }
            (views, None)
        }
    };
    let c = run_calibration(&views, (cols - 1, rows - 1), r.square_mm, &guess).map_err(
        |e| match e {
            CalibrationError::NoBoard { view, .. } if r.twin_lens.is_none() => Error::Content {
                path: r.images[view].clone(),
                message: e.to_string(),
            },
            e => e.into(),
        },
    )?;
    let over_top = c.height_mm - r.board_depth_mm;
    if over_top.is_nan() || over_top <= 0.0 {
        refuse!(
            "the board was seen {:.1} mm from the camera, no more than the {} mm given with --board-depth: check where the board lay",
            c.height_mm,
            r.board_depth_mm
        );
    }
    let model = CameraModel {
        k1: c.k1,
        k2: c.k2,
        px_per_mm: guess.focal_px / over_top,
        pose: c.pose,
        ..guess.clone()
    };
    // How far the measured lens moves the image corner, and how far off that is from the
    // twin's own lens.
    let corner = Vec2::new(0.0, 0.0);
    let corner_shift = model.distort(corner).dist(corner);
    let corner_error = truth
        .as_ref()
        .map(|t| model.distort(corner).dist(t.distort(corner)));
    if let Some(p) = &r.output {
        let text =
            serde_json::to_string_pretty(&model).map_err(|e| Error::Request(e.to_string()))?;
        write_file(p, text + "\n")?;
    }
    Ok(CalibrateReport {
        views: c.views,
        k1: c.k1,
        k2: c.k2,
        reprojection_rms_px: c.rms_px,
        corner_shift_px: corner_shift,
        corner_error_px: corner_error,
        height_over_board_mm: c.height_mm,
        height_spread_mm: c.height_spread_mm,
        height_over_top_mm: over_top,
        px_per_mm: model.px_per_mm,
        pose: c.pose,
        twin_height_over_top_mm: truth.as_ref().map(|t| t.working_distance_mm()),
        twin_pose: r.twin_lens.map(|_| r.twin_pose),
        output: r.output.clone(),
        board: r.board,
        square_mm: r.square_mm,
        truth: truth.map(|t| [t.k1, t.k2]),
    })
}

/// Six views of a board the twin camera renders: centred, in the four corners, turned.
fn twin_checkerboard_views(
    lens: &CameraModel,
    cols: i32,
    rows: i32,
    square_mm: f64,
    depth_mm: f64,
    pose: &vision::optics::Pose,
) -> Vec<vision::camera::GrayImage> {
    let mut imaging = Imaging {
        optics: vision::twin::scene::Optics::Perspective,
        ..Imaging::default()
    };
    imaging.scene.pose = *pose;
    let cam = TwinCamera::without_block(lens.clone(), imaging);
    let size = Vec2::new(cols as f64, rows as f64) * square_mm;
    // The view on the board's plane (wider the lower it lies).
    let half = lens.view_mm()
        * (0.5 * (lens.working_distance_mm() + depth_mm) / lens.working_distance_mm());
    [
        (0.5, 0.5, 0.0),
        (0.05, 0.05, 3.0),
        (0.95, 0.05, -4.0),
        (0.05, 0.95, 5.0),
        (0.95, 0.95, -2.0),
        (0.5, 0.5, 25.0),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(fx, fy, angle))| {
        let corner = Vec2::new(
            -half.x + fx * (2.0 * half.x - size.x),
            -half.y + fy * (2.0 * half.y - size.y),
        );
        cam.render_checkerboard(
            cols as usize,
            rows as usize,
            square_mm,
            corner,
            angle,
            -depth_mm,
            i as u64,
        )
    })
    .collect()
}

impl std::fmt::Display for CalibrateReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "calibrated from {} views of a {} × {} board of {} mm squares: k1 {:.5}, k2 {:.5}, reprojection {:.3} px RMS\n  the lens moves the image corner by {:.2} px",
            self.views, self.board[0], self.board[1], self.square_mm, self.k1, self.k2, self.reprojection_rms_px, self.corner_shift_px
        )?;
        if let (Some(e), Some(t)) = (self.corner_error_px, self.truth) {
            writeln!(
                f,
                "  the twin's own lens: k1 {:.5}, k2 {:.5}; the calibrated one is {:.2} px off it at the corner",
                t[0], t[1], e
            )?;
        }
        writeln!(
            f,
            "  the camera: {:.2} mm over the board (the views within {:.2} mm), {:.2} mm over the block's top face, {:.4} px/mm there; optical axis tilted {:.3}° toward X, {:.3}° toward Y, image turned {:.3}°",
            self.height_over_board_mm,
            self.height_spread_mm,
            self.height_over_top_mm,
            self.px_per_mm,
            self.pose.tilt_x_deg,
            self.pose.tilt_y_deg,
            self.pose.roll_deg
        )?;
        if let (Some(h), Some(p)) = (self.twin_height_over_top_mm, self.twin_pose) {
            writeln!(
                f,
                "  the twin's own: {:.2} mm over the top face; tilted {:.3}° toward X, {:.3}° toward Y, turned {:.3}°",
                h, p.tilt_x_deg, p.tilt_y_deg, p.roll_deg
            )?;
        }
        if let Some(p) = &self.output {
            writeln!(
                f,
                "wrote {} (camera intrinsics, lens and pose)",
                p.display()
            )?;
        }
        Ok(())
    }
}
