//! Scanning: cameras ([`camera`]), recognition of each frame ([`vision`]), registration
//! of the frames against each other ([`registration`]), and the scan of a block:
//! boustrophedon passes of the camera, every frame recognised, placed where registration
//! says it was taken and merged into one map in machine coordinates ([`to_block`]: the
//! outline follows the cells recognised whole, other faces inside it are unknown); the
//! panorama picture ([`panorama`]), lens calibration ([`calibrate`]), and the accuracy of
//! a scan against a known block ([`accuracy`]).
//!
//! Nodes are the junctions of three or more walls and the corners of two; the ends of
//! walls cut by the block's outline are not in the map.

pub mod calibrate;
pub mod camera;
pub mod optics;
pub mod panorama;
pub mod recorded;
pub mod registration;
pub mod scene;
pub mod vision;

use camera::{Camera, CameraError};
use scenes::geom::Vec2;
use scenes::Block;
use serde::Serialize;
use std::collections::HashMap;
use vision::{recognise_evened, VisionError, VisionOptions};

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
    Machine(#[from] crate::MachineError),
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
    pub registration: Option<registration::RegistrationOptions>,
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
            registration: Some(registration::RegistrationOptions::default()),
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
    model: &camera::CameraModel,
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

/// What a scan found, machine frame.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ScanMap {
    pub nodes: Vec<Vec2>,
    /// (node, node, width mm, double)
    pub walls: Vec<(usize, usize, f64, bool)>,
    pub frames: usize,
    /// Frames left out because they were out of focus (their area is unknown unless
    /// another frame saw it).
    pub out_of_focus: Vec<usize>,
    /// How the frames were registered (corrections all zero when registration is off).
    #[serde(skip)]
    pub registration: registration::Registration,
    /// The area covered by frames (where nodes are trusted: with
    /// [`ScanOptions::take_within_mm`], the squares inside the frames' discs), machine frame.
    pub covered_lo: Vec2,
    pub covered_hi: Vec2,
}

/// Scans: the camera at each position (moved there by `mover`, if any), each frame
/// recognised, detections merged.
pub fn scan(
    camera: &mut dyn Camera,
    positions: &[Vec2],
    opts: &ScanOptions,
    mover: Option<&mut dyn FnMut(Vec2) -> Result<(), crate::MachineError>>,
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
    mut mover: Option<&mut dyn FnMut(Vec2) -> Result<(), crate::MachineError>>,
    progress: &mut dyn FnMut(usize, usize),
    watch: &mut dyn FnMut(usize, Vec2, &camera::GrayImage, &vision::FrameDetection),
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
    type Seen = Result<(camera::GrayImage, vision::FrameDetection, opencv::core::Mat), VisionError>;
    let mut detections: Vec<Option<Seen>> = (0..positions.len()).map(|_| None).collect();
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let grabbed = rayon::in_place_scope(|scope| -> Result<(), ScanError> {
        for (f, &centre) in positions.iter().enumerate() {
            if cancelled() {
                return Err(ScanError::Cancelled { frames: f });
            }
            if let Some(m) = mover.as_mut() {
                m(centre)?;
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
            registration::register(&evened, positions, &model, ro)
                .map_err(ScanError::Registration)?
        }
        // Placed where commanded; the features at the camera's walls' scale.
        None => registration::Registration {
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
    let model = camera::CameraModel {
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

/// Which walls (node, node, width mm) are double. Of a cell's six walls the two along L
/// are double (two foils bonded), and all the bond lines between the same two strips are
/// collinear: double walls lie on straight lines along L, alternating with cells. So a
/// wall along L (within 20°) that is collinear with another wall along L (the line
/// between their midpoints within 4° of both, within 50 mm) is on a bond line and double,
/// however wide it was seen: matte foil under a dome glows on a double wall's faces as on
/// a single one's, and the widths of the two kinds overlap. A wall along L with no such
/// partner in view (the end of a bond line at the edge of the scan) is double only when it
/// is plainly as wide as two foils (1.6× the typical width).
pub fn classify_double(
    nodes: &[Vec2],
    walls: &[(usize, usize, f64)],
    ribbon_deg: f64,
) -> Vec<bool> {
    let mut widths: Vec<f64> = walls.iter().map(|w| w.2).collect();
    widths.sort_by(f64::total_cmp);
    // Most walls are single: a third of the way up the widths is a single wall's.
    let single = widths.get(widths.len() / 3).copied().unwrap_or(0.0);
    let ribbon = Vec2::from_angle(ribbon_deg.to_radians());
    let dir = |k: usize| (nodes[walls[k].1] - nodes[walls[k].0]).normalized();
    let mid = |k: usize| nodes[walls[k].0].lerp(nodes[walls[k].1], 0.5);
    let along: Vec<bool> = (0..walls.len())
        .map(|k| dir(k).dot(ribbon).abs() > 20f64.to_radians().cos())
        .collect();
    // The walls along L by a coarse grid of their midpoints, to find partners nearby.
    let cell = 50.0;
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for k in (0..walls.len()).filter(|&k| along[k]) {
        let m = mid(k);
        grid.entry(((m.x / cell).floor() as i64, (m.y / cell).floor() as i64))
            .or_default()
            .push(k);
    }
    let limit = 4f64.to_radians().sin();
    let on_a_bond_line = |k: usize| {
        let (m, d) = (mid(k), dir(k));
        let (gx, gy) = ((m.x / cell).floor() as i64, (m.y / cell).floor() as i64);
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                grid.get(&(gx + dx, gy + dy))
                    .into_iter()
                    .flatten()
                    .any(|&o| {
                        let between = mid(o) - m;
                        let far = between.norm();
                        o != k
                            && far > 1.0
                            && far < cell
                            && d.cross(dir(o)).abs() < limit
                            && d.cross(between * (1.0 / far)).abs() < limit
                    })
            })
        })
    };
    (0..walls.len())
        .map(|k| along[k] && (on_a_bond_line(k) || walls[k].2 > 1.6 * single))
        .collect()
}

/// The scan against the block it looked at.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Accuracy {
    /// Truth nodes (junctions of three walls, corners of two) inside the covered area, away
    /// from its edge.
    pub truth_nodes: usize,
    pub found_nodes: usize,
    pub matched_nodes: usize,
    pub node_rms_mm: f64,
    pub node_p99_mm: f64,
    pub node_max_mm: f64,
    /// How much larger than the block the map is (a scale error, dimensionless: the found
    /// nodes' errors fitted as a shift plus an isotropic scale about their centre), and the
    /// node RMS that fit leaves. A scale error across the whole map is not a node-by-node
    /// error: a lens or height calibration, or a bias the registration cannot see.
    pub scale_error: f64,
    pub node_rms_after_scale_mm: f64,
    pub wall_recall: f64,
    pub wall_precision: f64,
    /// Matched walls whose single/double class is right (of those whose truth is one
    /// class: a chain through a bend may join a double and a single wall).
    pub double_accuracy: f64,
    /// Truth walls the scan missed, and walls it saw that are not there (machine frame,
    /// each by its two ends), for pictures and diagnosis.
    pub missed_walls: Vec<(Vec2, Vec2)>,
    pub false_walls: Vec<(Vec2, Vec2)>,
    /// The matched node farthest from its truth: where the block has it and where the
    /// scan found it (machine frame), for diagnosis (`None` with none matched).
    pub worst_node: Option<(Vec2, Vec2)>,
}

/// Compares a scan with the block (placed at `origin` in the machine frame).
pub fn accuracy(scan: &ScanMap, truth: &Block, origin: Vec2, edge_mm: f64) -> Accuracy {
    let mut degree = vec![0usize; truth.nodes.len()];
    for w in &truth.walls {
        degree[w.a] += 1;
        degree[w.b] += 1;
    }
    let within = |p: Vec2, edge: f64| {
        p.x > scan.covered_lo.x + edge
            && p.x < scan.covered_hi.x - edge
            && p.y > scan.covered_lo.y + edge
            && p.y < scan.covered_hi.y - edge
    };
    let inside = |p: Vec2| within(p, edge_mm);
    let truth_m: Vec<Vec2> = truth.nodes.iter().map(|p| *p + origin).collect();
    // Where two walls meet at a sharp angle (the third torn off at a ragged edge) the
    // camera sees a corner, a node; where they go on nearly straight, one bent wall.
    let mut leaving: Vec<Vec<Vec2>> = vec![Vec::new(); truth.nodes.len()];
    for w in &truth.walls {
        for (node, pts) in [
            (w.a, w.points.clone()),
            (w.b, w.points.iter().rev().copied().collect::<Vec<_>>()),
        ] {
            let from = pts[0];
            let far = pts
                .iter()
                .find(|p| p.dist(from) >= 1.5)
                .or(pts.last())
                .copied()
                .unwrap_or(from);
            if far.dist(from) > 0.0 {
                leaving[node].push((far - from).normalized());
            }
        }
    }
    let corner: Vec<bool> = leaving
        .iter()
        .enumerate()
        .map(|(i, d)| {
            degree[i] == 2 && d.len() == 2 && d[0].dot(d[1]) > -(40f64.to_radians().cos())
        })
        .collect();
    let eligible: Vec<bool> = (0..truth.nodes.len())
        .map(|i| (degree[i] >= 3 || corner[i]) && inside(truth_m[i]))
        .collect();
    // Nearest truth node for every found node (grid).
    let cell = 2.0;
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in truth_m.iter().enumerate() {
        grid.entry(((p.x / cell).floor() as i64, (p.y / cell).floor() as i64))
            .or_default()
            .push(i);
    }
    let nearest = |p: Vec2| {
        let (kx, ky) = ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
        let mut best: Option<(usize, f64)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &i in grid.get(&(kx + dx, ky + dy)).into_iter().flatten() {
                    let d = truth_m[i].dist(p);
                    if best.is_none_or(|b| d < b.1) {
                        best = Some((i, d));
                    }
                }
            }
        }
        best
    };
    let mut to_truth: Vec<Option<usize>> = vec![None; scan.nodes.len()];
    let mut errors = Vec::new();
    // (truth, found − truth) of the matched eligible nodes, for the scale fit.
    let mut matched: Vec<(Vec2, Vec2)> = Vec::new();
    let mut found_inside = 0;
    let mut worst_node: Option<(f64, Vec2, Vec2)> = None;
    for (k, p) in scan.nodes.iter().enumerate() {
        // Found nodes are matched a little beyond the edge band, so a node found a hair
        // across the band's edge still meets its truth node (which alone decides).
        if !within(*p, edge_mm - 1.0) {
            continue;
        }
        found_inside += usize::from(inside(*p));
        if let Some((i, d)) = nearest(*p) {
            if d <= 1.0 {
                to_truth[k] = Some(i);
                if eligible[i] {
                    errors.push(d);
                    matched.push((truth_m[i], *p - truth_m[i]));
                    if worst_node.is_none_or(|w| d > w.0) {
                        worst_node = Some((d, truth_m[i], *p));
                    }
                }
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    let p99 = errors
        .get(((errors.len() as f64 * 0.99).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(f64::NAN);
    // Walls between eligible nodes, through nodes where only two walls meet (a bend is
    // no junction: the camera sees one wall there).
    let mut adjacent: Vec<Vec<usize>> = vec![Vec::new(); truth.nodes.len()];
    for (k, w) in truth.walls.iter().enumerate() {
        adjacent[w.a].push(k);
        adjacent[w.b].push(k);
    }
    // (node, node) → the class, when every wall of the chain has the same one.
    let mut truth_walls: HashMap<(usize, usize), Option<bool>> = HashMap::new();
    for (start, _) in eligible.iter().enumerate().filter(|(_, e)| **e) {
        for &first in &adjacent[start] {
            let (mut at, mut k) = (start, first);
            let mut class: Option<Option<bool>> = None;
            for _ in 0..truth.walls.len() {
                let w = &truth.walls[k];
                class = Some(match class {
                    None => Some(w.double),
                    Some(Some(c)) if c == w.double => Some(c),
                    Some(_) => None,
                });
                let other = if w.a == at { w.b } else { w.a };
                if degree[other] == 2 && !corner[other] {
                    match adjacent[other].iter().find(|&&kk| kk != k) {
                        Some(&kk) => {
                            at = other;
                            k = kk;
                            continue;
                        }
                        None => break,
                    }
                }
                if eligible[other] && other != start {
                    truth_walls.insert((start.min(other), start.max(other)), class.flatten());
                }
                break;
            }
        }
    }
    let (mut hit, mut classed, mut class_known, mut seen) = (0usize, 0usize, 0usize, 0usize);
    let mut found_pairs = std::collections::HashSet::new();
    let mut false_walls = Vec::new();
    for &(a, b, _, double) in &scan.walls {
        let (Some(ta), Some(tb)) = (to_truth[a], to_truth[b]) else {
            continue;
        };
        if !(eligible[ta] && eligible[tb]) {
            continue;
        }
        seen += 1;
        if let Some(&d) = truth_walls.get(&(ta.min(tb), ta.max(tb))) {
            hit += 1;
            found_pairs.insert((ta.min(tb), ta.max(tb)));
            if let Some(d) = d {
                class_known += 1;
                if d == double {
                    classed += 1;
                }
            }
        } else {
            false_walls.push((scan.nodes[a], scan.nodes[b]));
        }
    }
    let mut missed_walls: Vec<(Vec2, Vec2)> = truth_walls
        .keys()
        .filter(|k| !found_pairs.contains(*k))
        .map(|&(a, b)| (truth_m[a], truth_m[b]))
        .collect();
    missed_walls.sort_by(|p, q| {
        (p.0.x, p.0.y)
            .partial_cmp(&(q.0.x, q.0.y))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let (scale_error, node_rms_after_scale_mm) =
        registration::fit_growth(&matched).map_or((f64::NAN, f64::NAN), |g| (g.scale, g.rms_left));
    Accuracy {
        truth_nodes: eligible.iter().filter(|&&e| e).count(),
        found_nodes: found_inside,
        matched_nodes: errors.len(),
        node_rms_mm: rms,
        node_p99_mm: p99,
        node_max_mm: errors.last().copied().unwrap_or(f64::NAN),
        scale_error,
        node_rms_after_scale_mm,
        wall_recall: hit as f64 / truth_walls.len().max(1) as f64,
        wall_precision: hit as f64 / seen.max(1) as f64,
        double_accuracy: classed as f64 / class_known.max(1) as f64,
        missed_walls,
        false_walls,
        worst_node: worst_node.map(|(_, truth, found)| (truth, found)),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::camera::{CameraModel, Imaging, TwinCamera};
    use super::*;

    #[test]
    fn double_walls_lie_along_l_on_a_line_with_another_or_alone_twice_as_wide() {
        // A bond line at y = 0 (walls 0–1, 2–3, wide), a single wall across (4–5), a wide
        // wall along L alone at y = 7 (6–7, 1.4× wide: no partner, not wide enough alone),
        // one alone but twice as wide (8–9), and a wall seen no wider than a single one on
        // the bond line at y = 0 (10–11: matte foil under a dome).
        let nodes = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.2),
            Vec2::new(30.0, 0.6),
            Vec2::new(40.0, 0.8),
            Vec2::new(15.0, 2.0),
            Vec2::new(20.0, 10.0),
            Vec2::new(60.0, 7.0),
            Vec2::new(70.0, 7.0),
            Vec2::new(60.0, 30.0),
            Vec2::new(70.0, 30.0),
            Vec2::new(55.0, 1.2),
            Vec2::new(65.0, 1.4),
        ];
        let mut walls = vec![
            (0, 1, 0.2),
            (2, 3, 0.21),
            (4, 5, 0.1),
            (6, 7, 0.14),
            (8, 9, 0.2),
            (10, 11, 0.1),
        ];
        // Enough single walls to set the typical width.
        for _ in 0..10 {
            walls.push((4, 5, 0.1));
        }
        let d = classify_double(&nodes, &walls, 0.0);
        assert_eq!(&d[..6], &[true, true, false, false, true, true]);
        // Alone, the same narrow wall along L is single.
        let alone = [(0, 1, 0.1), (4, 5, 0.1), (4, 5, 0.1)];
        assert_eq!(classify_double(&nodes, &alone, 0.0), vec![false; 3]);
        // Turned 30°: nothing lies along L any more.
        assert!(classify_double(&nodes, &walls, 30.0).iter().all(|x| !x));
    }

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

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("the scanned map is not a valid block map: {0}")]
    Invalid(String),
    #[error("the scan recognised no whole cell ({nodes} nodes, {walls} walls): scan a larger region, or check the light and focus")]
    NoCells { nodes: usize, walls: usize },
}

/// The scan as a block map (the generator's JSON), in machine coordinates: straight walls
/// between the nodes found. The outline is the boundary of the cells recognised whole
/// (following their walls); faces inside it that are not cells (a wall or a frame not
/// recognised) are the map's unknown regions. Nodes and walls outside the outline, and the
/// ends of walls cut by the block's edge, are not in the map.
///
/// `frame_origin` is the machine position of the map's origin: zero for a map in machine
/// coordinates, the block origin for one in the block frame.
pub fn to_block(
    map: &ScanMap,
    height_mm: f64,
    foil_mm: f64,
    frame_origin: Vec2,
) -> Result<Block, MapError> {
    let mut map = map.clone();
    for p in &mut map.nodes {
        *p = *p - frame_origin;
    }
    map.covered_lo = map.covered_lo - frame_origin;
    map.covered_hi = map.covered_hi - frame_origin;
    let map = &map;
    let (lo, hi) = (map.covered_lo, map.covered_hi);
    let wall = |a: usize, b: usize, double: bool| scenes::Wall {
        a,
        b,
        double,
        points: vec![map.nodes[a].rounded(1e-4), map.nodes[b].rounded(1e-4)],
        thickness_mm: if double { 2.0 * foil_mm } else { foil_mm },
    };
    let mut all = Block {
        nodes: map.nodes.iter().map(|p| p.rounded(1e-4)).collect(),
        walls: map
            .walls
            .iter()
            .map(|&(a, b, _, double)| wall(a, b, double))
            .collect(),
        height_mm,
        foil_mm,
        ..Block::empty(vec![lo, Vec2::new(hi.x, lo.y), hi, Vec2::new(lo.x, hi.y)])
    };
    // Faces much larger than a cell are two or more cells with a wall not seen: unknown.
    let mut cells = scenes::cells::cells_with_degree(&all, 2);
    let mut areas: Vec<f64> = cells.iter().map(|c| c.area_mm2).collect();
    areas.sort_by(f64::total_cmp);
    let typical = areas.get(areas.len() / 2).copied().unwrap_or(0.0);
    cells.retain(|c| c.area_mm2 <= 1.6 * typical);
    let rings = scenes::cells::cell_cover(&all, &cells);
    let outline = rings
        .iter()
        .filter(|r| scenes::geom::signed_area(r) > 0.0)
        .max_by(|a, b| scenes::geom::signed_area(a).total_cmp(&scenes::geom::signed_area(b)))
        .cloned()
        .ok_or(MapError::NoCells {
            nodes: map.nodes.len(),
            walls: map.walls.len(),
        })?;
    let unknown: Vec<Vec<Vec2>> = rings
        .into_iter()
        .filter(|r| scenes::geom::signed_area(r) < 0.0)
        .filter(|r| scenes::geom::point_in_polygon(scenes::geom::centroid(r), &outline))
        .map(|mut r| {
            r.reverse();
            r
        })
        .collect();
    // Keep what lies on or inside the outline.
    let on_or_in = |p: Vec2| {
        scenes::geom::point_in_polygon(p, &outline)
            || scenes::geom::distance_to_polygon_boundary(p, &outline) <= 1e-6
    };
    let keep_node: Vec<bool> = all.nodes.iter().map(|p| on_or_in(*p)).collect();
    let walls: Vec<(usize, usize, bool)> = map
        .walls
        .iter()
        .filter(|w| {
            keep_node[w.0] && keep_node[w.1] && on_or_in(all.nodes[w.0].lerp(all.nodes[w.1], 0.5))
        })
        .map(|w| (w.0, w.1, w.3))
        .collect();
    let mut used = vec![false; map.nodes.len()];
    for &(a, b, _) in &walls {
        used[a] = true;
        used[b] = true;
    }
    let mut index = vec![usize::MAX; map.nodes.len()];
    let mut nodes = Vec::new();
    for i in (0..map.nodes.len()).filter(|&i| used[i]) {
        index[i] = nodes.len();
        nodes.push(map.nodes[i].rounded(1e-4));
    }
    all.walls = walls
        .iter()
        .map(|&(a, b, double)| scenes::Wall {
            a: index[a],
            b: index[b],
            ..wall(a, b, double)
        })
        .collect();
    all.nodes = nodes;
    all.outline = outline.iter().map(|p| p.rounded(1e-4)).collect();
    all.unknown = unknown
        .into_iter()
        .map(|r| r.iter().map(|p| p.rounded(1e-4)).collect())
        .collect();
    all.source = Some(serde_json::json!({ "scanned": {
        "frames": map.frames,
        "covered_mm": [[lo.x, lo.y], [hi.x, hi.y]],
    } }));
    let problems = all.problems();
    if let Some(p) = problems.first() {
        return Err(MapError::Invalid(format!(
            "{p} ({} problems)",
            problems.len()
        )));
    }
    Ok(all)
}
