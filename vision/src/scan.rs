//! The scan of a block: where the frames are taken (boustrophedon passes), the camera
//! moved and each frame grabbed in order, every frame recognised on every core, placed
//! where registration says it was taken and merged into one map in machine coordinates.
//!
//! Nodes are the junctions of three or more walls and the corners of two; the ends of
//! walls cut by the block's outline are not in the map.

use crate::camera::{Camera, CameraError};
use crate::map::{classify_double, ScanMap};
use crate::recognise::{recognise_evened, VisionError, VisionOptions};
use scenes::geom::Vec2;

use std::collections::HashMap;

/// What moving the camera failed with (the machine's error, as the caller's mover gives it).
pub type MoveError = Box<dyn std::error::Error + Send + Sync>;

#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error("frame {frame} at X {x:.1} Y {y:.1}: {source}")]
    Vision {
        frame: usize,
        x: f64,
        y: f64,
        #[source]
        source: VisionError,
    },
    #[error("the scan found no honeycomb: {frames} frames, no junctions of walls (is the block under the camera, is the light on, is the camera in focus at scan height?)")]
    NoLattice { frames: usize },
    #[error("every frame with walls in it is out of focus ({frames} frames, sharpness at most {best:.2} of the {limit:.2} needed): check the scan height and the lens focus")]
    OutOfFocus {
        frames: usize,
        best: f64,
        limit: f64,
    },
    #[error("moving the camera: {0}")]
    Move(#[source] MoveError),
    #[error("registering the frames: {0}")]
    Registration(#[source] VisionError),
    /// The caller asked the scan to stop (after `frames` frames).
    #[error("the scan was stopped after {frames} frame(s)")]
    Cancelled { frames: usize },
}

#[derive(Clone, Debug, PartialEq)]
pub struct ScanOptions {
    /// Overlap of neighbouring frames, share of the frame.
    pub overlap: f64,
    /// Nodes closer than this to a frame's border are left to the next frame, mm.
    pub border_mm: f64,
    /// Observations of one node from several frames lie within this, mm.
    pub merge_mm: f64,
    /// The ribbon direction (L) in the machine frame, degrees: double walls lie on
    /// straight bond lines along it.
    pub ribbon_deg: f64,
    pub vision: VisionOptions,
    /// Frames registered against each other (phase correlation) to absorb the machine's
    /// positioning error; `None`: placed by the commanded positions alone.
    pub registration: Option<crate::registration::RegistrationOptions>,
    /// Nodes farther than this from a frame's centre (top face, mm) are left to other
    /// frames: where the walls' feet would appear farther from their top edges than
    /// recognition handles ([`optics::ScanHeight::radius_handled_mm`]).
    /// [`positions_covering`] then stands the frames closer, so that every wall lies
    /// whole within this of some frame's centre. `None`: all of a frame but its border.
    pub take_within_mm: Option<f64>,
}

/// The longest wall a scan must see whole in one frame, mm: the paper's cell edge is
/// 10 mm, and the generator's deformed cells stretch it by up to a fifth.
pub const LONGEST_WALL_MM: f64 = 12.0;

impl Default for ScanOptions {
    fn default() -> Self {
        ScanOptions {
            overlap: 0.4,
            border_mm: 3.5,
            merge_mm: 0.6,
            ribbon_deg: 0.0,
            vision: VisionOptions::default(),
            registration: Some(crate::registration::RegistrationOptions::default()),
            take_within_mm: None,
        }
    }
}

impl ScanOptions {
    /// The least radius [`ScanOptions::take_within_mm`] may be: a wall, and a margin
    /// for the frames' placement, within it.
    pub const LEAST_TAKE_WITHIN_MM: f64 = LONGEST_WALL_MM / 2.0 + 2.0;

    /// How far apart neighbouring frames stand, mm: the overlap's step, or closer where
    /// nodes are taken only near each frame's centre: on a square grid of step s every
    /// point lies within s/√2 of a centre, so a wall centred anywhere lies whole within
    /// s/√2 + half a wall.
    pub fn frame_step_mm(&self, view_mm: Vec2) -> Vec2 {
        let step = view_mm * (1.0 - self.overlap.clamp(0.0, 0.9));
        match self.take_within_mm {
            Some(r) => {
                let s = (std::f64::consts::SQRT_2 * (r - LONGEST_WALL_MM / 2.0)).max(1.0);
                Vec2::new(step.x.min(s), step.y.min(s))
            }
            None => step,
        }
    }
}

/// Frame centres covering `lo..hi` (machine frame) in boustrophedon passes along X.
pub fn scan_positions(lo: Vec2, hi: Vec2, view_mm: Vec2, overlap: f64) -> Vec<Vec2> {
    scan_positions_stepped(lo, hi, view_mm, view_mm * (1.0 - overlap.clamp(0.0, 0.9)))
}

/// [`scan_positions`] with the frames `step` apart (mm, at most a view).
pub fn scan_positions_stepped(lo: Vec2, hi: Vec2, view_mm: Vec2, step: Vec2) -> Vec<Vec2> {
    let step = Vec2::new(
        step.x.clamp(0.1 * view_mm.x, view_mm.x),
        step.y.clamp(0.1 * view_mm.y, view_mm.y),
    );
    let half = view_mm * 0.5;
    let count = |span: f64, view: f64, step: f64| {
        if span <= view {
            1
        } else {
            ((span - view) / step).ceil() as usize + 1
        }
    };
    let (nx, ny) = (
        count(hi.x - lo.x, view_mm.x, step.x),
        count(hi.y - lo.y, view_mm.y, step.y),
    );
    let mut out = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        let y = (lo.y + half.y + j as f64 * step.y)
            .min(hi.y - half.y)
            .max(lo.y + half.y);
        for i in 0..nx {
            let i = if j % 2 == 0 { i } else { nx - 1 - i };
            let x = (lo.x + half.x + i as f64 * step.x)
                .min(hi.x - half.x)
                .max(lo.x + half.x);
            out.push(Vec2::new(x, y));
        }
    }
    out
}

/// Frame centres for scanning `lo..hi` (machine frame) whole: the frames reach beyond it
/// by the border band in which a frame's nodes are left to its neighbours, so nodes at
/// the region's edge are seen too.
pub fn positions_covering(
    lo: Vec2,
    hi: Vec2,
    model: &crate::camera::CameraModel,
    opts: &ScanOptions,
) -> Vec<Vec2> {
    let view = model.view_mm();
    let step = opts.frame_step_mm(view);
    let m = match opts.take_within_mm {
        // The first and last centres half a step inside the region: its edge within
        // s/√2 of them, as every point between.
        Some(_) => (view - step) * 0.5,
        None => Vec2::new(opts.border_mm + 0.5, opts.border_mm + 0.5),
    };
    scan_positions_stepped(lo - m, hi + m, view, step)
}

/// Scans: the camera at each position (moved there by `mover`, if any), each frame
/// recognised, detections merged.
pub fn scan(
    camera: &mut dyn Camera,
    positions: &[Vec2],
    opts: &ScanOptions,
    mover: Option<&mut dyn FnMut(Vec2) -> Result<(), MoveError>>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ScanMap, ScanError> {
    scan_watched(
        camera,
        positions,
        opts,
        mover,
        progress,
        &mut |_, _, _, _| {},
        &|| false,
    )
}

/// [`scan`], calling `watch` with every frame, where it was taken (registered, machine
/// frame) and what was recognised in it (in frame order, after the scan), for displays
/// and recordings. `cancelled` is asked before each frame: when it says so the scan stops
/// with [`ScanError::Cancelled`].
#[allow(clippy::too_many_arguments)]
pub fn scan_watched(
    camera: &mut dyn Camera,
    positions: &[Vec2],
    opts: &ScanOptions,
    mut mover: Option<&mut dyn FnMut(Vec2) -> Result<(), MoveError>>,
    progress: &mut dyn FnMut(usize, usize),
    watch: &mut dyn FnMut(
        usize,
        Vec2,
        &crate::camera::GrayImage,
        &crate::recognise::FrameDetection,
    ),
    cancelled: &dyn Fn() -> bool,
) -> Result<ScanMap, ScanError> {
    let model = camera.model().clone();
    let ppm = model.px_per_mm;
    let cell = opts.merge_mm;
    // Node clusters: sum of positions, count; grid of cluster ids.
    let mut sums: Vec<(Vec2, f64)> = Vec::new();
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let mut walls: HashMap<(usize, usize), Vec<f64>> = HashMap::new();
    let key = |p: Vec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let (mut lo, mut hi) = (
        Vec2::new(f64::INFINITY, f64::INFINITY),
        Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    // Frames are grabbed in order on this thread (the camera and the machine are one
    // at a time) and recognised on rayon's pool meanwhile; merged in frame order.
    type Seen = Result<
        (
            crate::camera::GrayImage,
            crate::recognise::FrameDetection,
            opencv::core::Mat,
        ),
        VisionError,
    >;
    let mut detections: Vec<Option<Seen>> = (0..positions.len()).map(|_| None).collect();
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let grabbed = rayon::in_place_scope(|scope| -> Result<(), ScanError> {
        for (f, &centre) in positions.iter().enumerate() {
            if cancelled() {
                return Err(ScanError::Cancelled { frames: f });
            }
            if let Some(m) = mover.as_mut() {
                m(centre).map_err(ScanError::Move)?;
            }
            let image = camera.grab(centre)?.image;
            let (done_tx, model, vopts) = (done_tx.clone(), &model, &opts.vision);
            scope.spawn(move |_| {
                let seen = recognise_evened(&image, model, vopts).map(|(d, e)| (image, d, e));
                // The receiver outlives the scope: a send cannot fail.
                let _ = done_tx.send((f, seen));
            });
            progress(f + 1, positions.len());
        }
        Ok(())
    });
    drop(done_tx);
    for (f, r) in done_rx {
        detections[f] = Some(r);
    }
    grabbed?;
    // Where each frame really was: registered against its neighbours.
    let registration = match &opts.registration {
        Some(ro) => {
            let evened: Vec<Option<&opencv::core::Mat>> = detections
                .iter()
                .map(|d| match d {
                    Some(Ok((_, det, evened))) if !det.out_of_focus && det.foreground > 0.0 => {
                        Some(evened)
                    }
                    _ => None,
                })
                .collect();
            crate::registration::register(&evened, positions, &model, ro)
                .map_err(ScanError::Registration)?
        }
        // Placed where commanded; the features at the camera's walls' scale.
        None => crate::registration::Registration {
            corrections: vec![Vec2::ZERO; positions.len()],
            scale: if model.walls_scale.is_finite() {
                model.walls_scale
            } else {
                0.0
            },
            scale_from_camera: model.walls_scale.is_finite() && model.walls_scale != 0.0,
            ..Default::default()
        },
    };
    // The frames' pixels at the scale the registration found for the features.
    let model = crate::camera::CameraModel {
        px_per_mm: model.px_per_mm * (1.0 + registration.scale),
        ..model
    };
    let mut out_of_focus: Vec<(usize, f64)> = Vec::new();
    for (f, &commanded) in positions.iter().enumerate() {
        let centre = commanded
            + registration
                .corrections
                .get(f)
                .copied()
                .unwrap_or(Vec2::ZERO);
        let det = match detections[f].take() {
            Some(Ok((image, d, _))) => {
                watch(f, centre, &image, &d);
                d
            }
            Some(Err(source)) => {
                return Err(ScanError::Vision {
                    frame: f,
                    x: centre.x,
                    y: centre.y,
                    source,
                })
            }
            None => continue,
        };
        if det.out_of_focus {
            out_of_focus.push((f, det.sharpness));
            continue;
        }
        // Where this frame's nodes are trusted: all of it, or, taking nodes only near its
        // centre, the square inside that disc (every point of it within the radius).
        let half = match opts.take_within_mm {
            Some(r) => {
                let h = model.view_mm() * 0.5;
                let s = r / std::f64::consts::SQRT_2;
                Vec2::new(h.x.min(s), h.y.min(s))
            }
            None => model.view_mm() * 0.5,
        };
        lo = Vec2::new(
            lo.x.min(commanded.x - half.x),
            lo.y.min(commanded.y - half.y),
        );
        hi = Vec2::new(
            hi.x.max(commanded.x + half.x),
            hi.y.max(commanded.y + half.y),
        );
        let mut local: Vec<Option<usize>> = Vec::with_capacity(det.nodes.len());
        for n in &det.nodes {
            if n.degree < 2 || n.border_px < opts.border_mm * ppm {
                local.push(None);
                continue;
            }
            let p = model.machine_from_ideal_px(centre, n.px);
            if opts.take_within_mm.is_some_and(|r| p.dist(centre) > r) {
                local.push(None);
                continue;
            }
            let (kx, ky) = key(p);
            let mut found = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    if let Some(ids) = grid.get(&(kx + dx, ky + dy)) {
                        for &id in ids {
                            let (s, c) = sums[id];
                            if (s * (1.0 / c)).dist(p) <= opts.merge_mm {
                                found = Some(id);
                                break 'search;
                            }
                        }
                    }
                }
            }
            let id = match found {
                Some(id) => {
                    sums[id].0 = sums[id].0 + p;
                    sums[id].1 += 1.0;
                    id
                }
                None => {
                    sums.push((p, 1.0));
                    grid.entry((kx, ky)).or_default().push(sums.len() - 1);
                    sums.len() - 1
                }
            };
            local.push(Some(id));
        }
        for w in &det.walls {
            if let (Some(Some(a)), Some(Some(b))) = (local.get(w.a), local.get(w.b)) {
                if a != b {
                    walls
                        .entry(((*a).min(*b), (*a).max(*b)))
                        .or_default()
                        .push(w.width_mm);
                }
            }
        }
        progress(f + 1, positions.len());
    }
    if sums.is_empty() {
        if !out_of_focus.is_empty() {
            return Err(ScanError::OutOfFocus {
                frames: out_of_focus.len(),
                best: out_of_focus.iter().map(|f| f.1).fold(0.0, f64::max),
                limit: opts.vision.min_sharpness,
            });
        }
        return Err(ScanError::NoLattice {
            frames: positions.len(),
        });
    }
    let nodes: Vec<Vec2> = sums.iter().map(|(s, c)| *s * (1.0 / c)).collect();
    let mut list: Vec<(usize, usize, f64)> = walls
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(f64::total_cmp);
            (k.0, k.1, v[v.len() / 2])
        })
        .collect();
    list.sort_by_key(|w| (w.0, w.1));
    let doubles = classify_double(&nodes, &list, opts.ribbon_deg);
    let walls = list
        .into_iter()
        .zip(doubles)
        .map(|((a, b, wd), d)| (a, b, wd, d))
        .collect();
    Ok(ScanMap {
        nodes,
        walls,
        frames: positions.len(),
        out_of_focus: out_of_focus.iter().map(|f| f.0).collect(),
        registration,
        covered_lo: lo,
        covered_hi: hi,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::accuracy::accuracy;
    use crate::camera::CameraModel;
    use crate::twin::{Imaging, TwinCamera};

    #[test]
    fn frames_taking_nodes_near_their_centres_stand_closer_and_hold_every_wall_whole() {
        let model = CameraModel::on_lens(16.0, 3.75);
        let (lo, hi) = (Vec2::new(10.0, 20.0), Vec2::new(130.0, 95.0));
        let wide = positions_covering(lo, hi, &model, &ScanOptions::default());
        let r = 17.6;
        let near = ScanOptions {
            take_within_mm: Some(r),
            ..ScanOptions::default()
        };
        let close = positions_covering(lo, hi, &model, &near);
        assert!(
            close.len() > 2 * wide.len(),
            "{} against {}",
            close.len(),
            wide.len()
        );
        // A wall centred anywhere in the region lies whole within r of some centre:
        // its midpoint within r − half the longest wall.
        let reach = r - LONGEST_WALL_MM / 2.0;
        for i in 0..=120 {
            for j in 0..=75 {
                let p = lo + Vec2::new(f64::from(i), f64::from(j));
                let nearest = close
                    .iter()
                    .map(|c| c.dist(p))
                    .fold(f64::INFINITY, f64::min);
                assert!(nearest <= reach + 1e-9, "{p:?}: {nearest} mm from a centre");
            }
        }
        // Without the rule the frames' step is the overlap's.
        let step = ScanOptions::default().frame_step_mm(model.view_mm());
        assert!((step.x - 0.6 * model.view_mm().x).abs() < 1e-9, "{step:?}");
    }

    #[test]
    fn a_small_scan_finds_the_nodes() {
        let block = scenes::generate::generate(
            &scenes::generate::Preset::Typical.params(),
            120.0,
            100.0,
            3,
        )
        .unwrap()
        .block;
        let origin = Vec2::new(50.0, 50.0);
        let mut cam = TwinCamera::new(&block, origin, CameraModel::default(), Imaging::default());
        let opts = ScanOptions::default();
        let pos = scan_positions(
            origin,
            origin + Vec2::new(120.0, 100.0),
            cam.model.view_mm(),
            opts.overlap,
        );
        let t = std::time::Instant::now();
        let map = scan(&mut cam, &pos, &opts, None, &mut |_, _| {}).unwrap();
        let acc = accuracy(&map, &block, origin, 5.0);
        eprintln!(
            "{} frames in {:.2} s: {acc:?}",
            pos.len(),
            t.elapsed().as_secs_f64()
        );
        assert!(acc.matched_nodes > 0);
    }
}
