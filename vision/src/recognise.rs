//! Recognition of one frame (OpenCV for the image processing): lens distortion removed,
//! uneven light removed by a white top-hat, Otsu threshold, Zhang–Suen thinning; then on
//! the skeleton: junctions (nodes), the branches between them (walls), each node placed
//! to sub-pixel precision as the least-squares meeting point of its walls' centre lines
//! (each refined across the line on the grey image), each wall's thickness from the
//! distance transform.

use crate::camera::{CameraModel, GrayImage};
use crate::lighting::{Light, Surface};
use opencv::core::{self, Mat, Point, Size, CV_32F, CV_64F};
use opencv::prelude::*;
use opencv::{calib3d, imgproc};
use scenes::geom::Vec2;

#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("the frame is {got} bytes for {width} × {height} pixels")]
    Size {
        got: usize,
        width: usize,
        height: usize,
    },
}

/// A node seen in a frame, in ideal (undistorted) pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct SeenNode {
    pub px: Vec2,
    /// Walls meeting there.
    pub degree: usize,
    /// Distance to the frame's border, pixels.
    pub border_px: f64,
}

/// A wall seen between two nodes of the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SeenWall {
    pub a: usize,
    pub b: usize,
    /// Width of the bright line, mm (median along the wall).
    pub width_mm: f64,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameDetection {
    pub nodes: Vec<SeenNode>,
    pub walls: Vec<SeenWall>,
    /// Foreground share of the frame (0 for an empty one).
    pub foreground: f64,
    /// How sharp the walls are: the mean magnitude of the Laplacian on the walls over
    /// their mean brightness (both after the top-hat), per pixel². A blur of σ pixels
    /// lowers it about as 1/σ²; 0 for a frame without walls.
    pub sharpness: f64,
    /// Walls were seen but too blurred to measure ([`VisionOptions::min_sharpness`]): no
    /// nodes or walls are reported.
    pub out_of_focus: bool,
}

/// Options of the recognition.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct VisionOptions {
    /// Part of each wall near a node left out of the line fit (the glue fillet), mm.
    pub skip_near_node_mm: f64,
    /// Length of wall fitted near each node, mm.
    pub fit_length_mm: f64,
    /// Walls must stand out from the cell bottoms by this many grey levels (after the
    /// light is evened out): else the frame holds no lattice.
    pub min_contrast: f64,
    /// Frames whose walls are less sharp than this ([`FrameDetection::sharpness`]) are out
    /// of focus: nothing is taken from them (measured on the twin: 1.1 at the default
    /// 0.8 px blur, 0.94 at 1 px, 0.67 at 1.5 px, where double walls can no longer be told
    /// by their width).
    pub min_sharpness: f64,
    /// The white top-hat's kernel, mm: what is narrower stays (walls, double walls, glue
    /// fillets), what is wider (uneven light, and a camera in perspective's view of the
    /// walls' faces) goes.
    pub tophat_mm: f64,
    /// The top-hat whose walls' widths tell double walls from single ones, mm, when not
    /// [`tophat_mm`](Self::tophat_mm): a narrow kernel finds matte walls whose faces
    /// glow nearly as bright as their edges, but it trims a double wall to its own width.
    pub width_tophat_mm: Option<f64>,
}

impl Default for VisionOptions {
    fn default() -> Self {
        VisionOptions {
            skip_near_node_mm: 0.6,
            fit_length_mm: 2.5,
            min_contrast: 30.0,
            min_sharpness: 0.8,
            tophat_mm: 0.8,
            width_tophat_mm: None,
        }
    }
}

impl VisionOptions {
    /// For matte foil (aramid) under a diffuse dome, whose faces' upper parts glow
    /// nearly as bright as the edges: a 0.5 mm top-hat finds the walls, the 0.8 mm one
    /// gives their widths.
    pub fn matte() -> VisionOptions {
        VisionOptions {
            tophat_mm: 0.5,
            width_tophat_mm: Some(0.8),
            ..VisionOptions::default()
        }
    }

    /// Whether these find walls as [`matte`](Self::matte) does: a top-hat of 0.5 mm or
    /// less, the widths from 0.8 mm or more.
    pub fn finds_matte_walls(&self) -> bool {
        self.tophat_mm <= 0.5 && self.width_tophat_mm.is_some_and(|w| w >= 0.8)
    }

    /// How far a wall's foot may appear from its top edge (mm on the top face, at the
    /// farthest place nodes are taken) with recognition (these options) still within its
    /// targets (node RMS ≤ 0.03 mm, every wall found), as measured on the twin camera with
    /// `honeycut scan --report --camera` on the typical 150 × 120 mm block (seed
    /// 3) and lenses of 4, 8, 16 and 32 mm, with the default recognition: under the ring
    /// light 26.3 mm (the 4 mm lens: RMS 0.0088 mm); under the dome, aluminium 13.2 mm
    /// (the 8 mm lens: 0.0088 mm). Matte aramid under the dome shows its faces' upper
    /// parts nearly as bright as the edges: the default 0.8 mm top-hat misses walls at
    /// every lens (3.3 mm, the 32 mm lens: 98.95 % of the walls), so none. The matte-foil
    /// recognition ([`VisionOptions::matte`]: a 0.5 mm top-hat to find the walls, widths
    /// from 0.8 mm) finds them all there at 3.3 mm and 6.6 mm; over 6 seeds × 3 presets
    /// it finds 99.73 % at 3.3 mm (the 32 mm lens, `scanning::recognition_in_perspective_…`)
    /// and, in a one-off study, 98.75 % at 6.6 mm: 3.3 mm.
    pub fn parallax_handled_mm(&self, light: Light, surface: Surface) -> f64 {
        match (light, surface) {
            (Light::Ring, _) => 26.3,
            (Light::Diffuse, Surface::Aluminium) => 13.2,
            (Light::Diffuse, Surface::Aramid) if self.finds_matte_walls() => 3.3,
            (Light::Diffuse, Surface::Aramid) => 0.0,
        }
    }
}

fn to_mat(img: &GrayImage) -> Result<Mat, VisionError> {
    if img.data.len() != img.width * img.height {
        return Err(VisionError::Size {
            got: img.data.len(),
            width: img.width,
            height: img.height,
        });
    }
    let m = Mat::new_rows_cols_with_data(img.height as i32, img.width as i32, &img.data)?;
    Ok(m.try_clone()?)
}

/// The image without lens distortion (OpenCV's model, the same as the twin's).
pub fn undistort(img: &GrayImage, model: &CameraModel) -> Result<Mat, VisionError> {
    let src = to_mat(img)?;
    let c = model.centre_px();
    let k = Mat::from_slice_2d(&[
        [model.focal_px, 0.0, c.x],
        [0.0, model.focal_px, c.y],
        [0.0, 0.0, 1.0],
    ])?;
    let coeffs = [model.k1, model.k2, 0.0, 0.0];
    let d = Mat::from_slice(&coeffs)?;
    let mut dst = Mat::default();
    calib3d::undistort(&src, &mut dst, &k, &d, &core::no_array())?;
    Ok(dst)
}

/// The frame without lens distortion and without uneven light and vignetting: a white
/// top-hat keeps what is narrower than its kernel (0.8 mm: walls and fillets).
pub fn evened(img: &GrayImage, model: &CameraModel, tophat_mm: f64) -> Result<Mat, VisionError> {
    let ideal = undistort(img, model)?;
    let k = ((tophat_mm * model.px_per_mm).round() as i32) | 1;
    let kernel = imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(k, k),
        Point::new(-1, -1),
    )?;
    let mut tophat = Mat::default();
    imgproc::morphology_ex(
        &ideal,
        &mut tophat,
        imgproc::MORPH_TOPHAT,
        &kernel,
        Point::new(-1, -1),
        1,
        core::BORDER_REPLICATE,
        imgproc::morphology_default_border_value()?,
    )?;
    Ok(tophat)
}

/// Walls from the cell bottoms: Otsu's level and the binary image it splits.
fn otsu(evened: &Mat) -> Result<(f64, Mat), VisionError> {
    let mut binary = Mat::default();
    let level = imgproc::threshold(
        evened,
        &mut binary,
        0.0,
        255.0,
        imgproc::THRESH_BINARY | imgproc::THRESH_OTSU,
    )?;
    Ok((level, binary))
}

/// Recognises nodes and walls in one frame.
pub fn recognise(
    img: &GrayImage,
    model: &CameraModel,
    opts: &VisionOptions,
) -> Result<FrameDetection, VisionError> {
    recognise_evened(img, model, opts).map(|(d, _)| d)
}

/// [`recognise`], also giving the frame as it was evened out ([`evened`]), for
/// [`crate::registration::register`].
pub fn recognise_evened(
    img: &GrayImage,
    model: &CameraModel,
    opts: &VisionOptions,
) -> Result<(FrameDetection, Mat), VisionError> {
    let ppm = model.px_per_mm;
    let tophat = evened(img, model, opts.tophat_mm)?;
    let (level, binary) = otsu(&tophat)?;
    // Otsu splits any image in two, noise included: without walls brighter than the
    // cell bottoms by a clear margin there is nothing to recognise (never invent walls).
    if level < opts.min_contrast {
        return Ok((FrameDetection::default(), tophat));
    }
    let (w, h) = (img.width, img.height);
    let skel = thin(binary.data_bytes()?, w, h);
    let mut dist = Mat::default();
    match opts.width_tophat_mm.filter(|&k| k != opts.tophat_mm) {
        None => imgproc::distance_transform(&binary, &mut dist, imgproc::DIST_L2, 3, CV_32F)?,
        Some(k) => {
            // The walls' widths from a wider top-hat: the narrow one trims a double
            // wall's glow to a single wall's width.
            let (_, wide_binary) = otsu(&evened(img, model, k)?)?;
            imgproc::distance_transform(&wide_binary, &mut dist, imgproc::DIST_L2, 3, CV_32F)?
        }
    }
    let mut grey = Mat::default();
    tophat.convert_to(&mut grey, CV_64F, 1.0, 0.0)?;

    let dist: Vec<f32> = dist.data_typed::<f32>()?.to_vec();
    let grey: Vec<f64> = grey.data_typed::<f64>()?.to_vec();
    let foreground =
        binary.data_bytes()?.iter().filter(|&&v| v > 0).count() as f64 / (w * h) as f64;
    let mut lap = Mat::default();
    imgproc::laplacian(
        &tophat,
        &mut lap,
        CV_32F,
        3,
        1.0,
        0.0,
        core::BORDER_REPLICATE,
    )?;
    let sharpness = {
        let (lap, mask) = (lap.data_typed::<f32>()?, binary.data_bytes()?);
        let (mut l, mut g, mut n) = (0.0f64, 0.0f64, 0usize);
        for i in 0..w * h {
            if mask[i] > 0 {
                l += f64::from(lap[i]).abs();
                g += grey[i];
                n += 1;
            }
        }
        if n > 0 && g > 0.0 {
            l / g
        } else {
            0.0
        }
    };
    if sharpness < opts.min_sharpness {
        return Ok((
            FrameDetection {
                foreground,
                sharpness,
                out_of_focus: true,
                ..FrameDetection::default()
            },
            tophat,
        ));
    }
    let mut det = analyse(&skel, &dist, &grey, w, h, ppm, opts);
    det.foreground = foreground;
    det.sharpness = sharpness;
    Ok((det, tophat))
}

/// Zhang–Suen thinning (the algorithm of OpenCV's `ximgproc::thinning`, on the
/// foreground pixels only: the frame is mostly background, and OpenCV's pass over every
/// pixel was two thirds of the recognition time). Pixels on the frame's edge stay.
pub fn thin(binary: &[u8], w: usize, h: usize) -> Vec<bool> {
    let mut on: Vec<bool> = binary.iter().map(|&v| v > 0).collect();
    let mut live: Vec<usize> = (0..w * h)
        .filter(|&i| on[i] && i % w != 0 && i % w != w - 1 && i / w != 0 && i / w != h - 1)
        .collect();
    let mut remove = Vec::new();
    loop {
        let mut changed = false;
        for pass in 0..2 {
            remove.clear();
            for &i in &live {
                // P2..P9: N, NE, E, SE, S, SW, W, NW.
                let p = [
                    on[i - w],
                    on[i - w + 1],
                    on[i + 1],
                    on[i + w + 1],
                    on[i + w],
                    on[i + w - 1],
                    on[i - 1],
                    on[i - w - 1],
                ];
                let b = p.iter().filter(|&&v| v).count();
                if !(2..=6).contains(&b) {
                    continue;
                }
                let a = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
                if a != 1 {
                    continue;
                }
                let (p2, p4, p6, p8) = (p[0], p[2], p[4], p[6]);
                let keep = if pass == 0 {
                    p4 && p6 && (p2 || p8)
                } else {
                    p2 && p8 && (p4 || p6)
                };
                if !keep {
                    remove.push(i);
                }
            }
            for &i in &remove {
                on[i] = false;
            }
            changed |= !remove.is_empty();
            live.retain(|&i| on[i]);
        }
        if !changed {
            break;
        }
    }
    on
}

/// A run of skeleton pixels: (from cluster, to cluster if it reached one, pixels).
type Branch = (usize, Option<usize>, Vec<(usize, usize)>);

const N8: [(isize, isize); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// The thinned walls of a frame, `w × h` pixels.
struct Skeleton<'s> {
    skel: &'s [bool],
    w: usize,
    h: usize,
}

impl Skeleton<'_> {
    /// Whether (x, y) is inside the frame and on the skeleton.
    fn on(&self, x: isize, y: isize) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.w
            && (y as usize) < self.h
            && self.skel[y as usize * self.w + x as usize]
    }
}

/// Junction pixels: three or more separate runs of skeleton cross the border of the
/// 7 × 7 square around the pixel (a staircase on a slanted line crosses it twice).
fn junction_pixels(sk: &Skeleton) -> Vec<bool> {
    let (w, h) = (sk.w, sk.h);
    let on = |x: isize, y: isize| sk.on(x, y);
    let square: Vec<(isize, isize)> = {
        let mut v = Vec::new();
        for x in -3..=3 {
            v.push((x, -3));
        }
        for y in -2..=3 {
            v.push((3, y));
        }
        for x in (-3..=2).rev() {
            v.push((x, 3));
        }
        for y in (-2..=2).rev() {
            v.push((-3, y));
        }
        v
    };
    let mut junction = vec![false; w * h];
    for y in 3..h as isize - 3 {
        for x in 3..w as isize - 3 {
            if !on(x, y) {
                continue;
            }
            let count = N8.iter().filter(|(dx, dy)| on(x + dx, y + dy)).count();
            if count < 3 {
                continue;
            }
            let ring: Vec<bool> = square.iter().map(|(dx, dy)| on(x + dx, y + dy)).collect();
            let runs = (0..ring.len())
                .filter(|&i| ring[i] && !ring[(i + ring.len() - 1) % ring.len()])
                .count();
            if runs >= 3 {
                junction[y as usize * w + x as usize] = true;
            }
        }
    }
    junction
}

/// Junction pixels within 3 px of each other clustered into nodes (pixels of each).
fn junction_clusters(junction: &[bool], w: usize, h: usize) -> Vec<Vec<(usize, usize)>> {
    let mut label = vec![usize::MAX; w * h];
    let mut clusters: Vec<Vec<(usize, usize)>> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if !junction[y * w + x] || label[y * w + x] != usize::MAX {
                continue;
            }
            let id = clusters.len();
            let mut members = vec![(x, y)];
            label[y * w + x] = id;
            let mut k = 0;
            while k < members.len() {
                let (cx, cy) = members[k];
                k += 1;
                for dy in -3isize..=3 {
                    for dx in -3isize..=3 {
                        let (nx, ny) = (cx as isize + dx, cy as isize + dy);
                        if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                            continue;
                        }
                        let i = ny as usize * w + nx as usize;
                        if junction[i] && label[i] == usize::MAX {
                            label[i] = id;
                            members.push((nx as usize, ny as usize));
                        }
                    }
                }
            }
            clusters.push(members);
        }
    }
    clusters
}

/// A node's zone: the skeleton pixels within 2 px of its junction pixels (the cluster's
/// index for each pixel, `usize::MAX` outside every zone).
fn node_zones(sk: &Skeleton, clusters: &[Vec<(usize, usize)>]) -> Vec<usize> {
    let (w, h) = (sk.w, sk.h);
    let on = |x: isize, y: isize| sk.on(x, y);
    let mut zone = vec![usize::MAX; w * h];
    for (id, members) in clusters.iter().enumerate() {
        for &(x, y) in members {
            for dy in -2isize..=2 {
                for dx in -2isize..=2 {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    if on(nx, ny) {
                        zone[ny as usize * w + nx as usize] = id;
                    }
                }
            }
        }
    }
    zone
}

/// Branches: walked from each zone's boundary along the skeleton to another zone or to
/// the skeleton's end.
fn trace_branches(sk: &Skeleton, clusters: &[Vec<(usize, usize)>], zone: &[usize]) -> Vec<Branch> {
    let (w, h) = (sk.w, sk.h);
    let on = |x: isize, y: isize| sk.on(x, y);
    let mut visited = vec![false; w * h];
    // (node, other node or None, pixels from the node outwards)
    let mut branches: Vec<Branch> = Vec::new();
    for (id, members) in clusters.iter().enumerate() {
        let mut starts = Vec::new();
        for &(x, y) in members {
            for dy in -3isize..=3 {
                for dx in -3isize..=3 {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    if on(nx, ny) && zone[ny as usize * w + nx as usize] != id {
                        // A skeleton pixel just outside the zone, touching it.
                        let touches = N8.iter().any(|(ex, ey)| {
                            let (px, py) = (nx + ex, ny + ey);
                            on(px, py) && zone[py as usize * w + px as usize] == id
                        });
                        if touches {
                            starts.push((nx as usize, ny as usize));
                        }
                    }
                }
            }
        }
        starts.sort();
        starts.dedup();
        let c_start = {
            let n = members.len() as f64;
            Vec2::new(
                members.iter().map(|m| m.0 as f64).sum::<f64>() / n,
                members.iter().map(|m| m.1 as f64).sum::<f64>() / n,
            )
        };
        for s in starts {
            if visited[s.1 * w + s.0] {
                continue;
            }
            let mut path = vec![s];
            visited[s.1 * w + s.0] = true;
            let mut cur = s;
            let mut end = None;
            loop {
                // Of the unvisited neighbours, the one that goes on most nearly in the
                // direction so far (a staircase offers two; the wrong one turns back).
                let back = path.len().saturating_sub(4);
                let heading = Vec2::new(
                    cur.0 as f64 - path[back].0 as f64,
                    cur.1 as f64 - path[back].1 as f64,
                );
                let heading = if heading.norm() > 0.0 {
                    heading
                } else {
                    Vec2::new(cur.0 as f64, cur.1 as f64) - c_start
                };
                let mut next: Option<((usize, usize), f64)> = None;
                for (dx, dy) in N8 {
                    let (nx, ny) = (cur.0 as isize + dx, cur.1 as isize + dy);
                    if !on(nx, ny) {
                        continue;
                    }
                    let i = ny as usize * w + nx as usize;
                    if zone[i] != usize::MAX && zone[i] != id {
                        end = Some(zone[i]);
                        break;
                    }
                    if zone[i] == usize::MAX && !visited[i] {
                        let score = Vec2::new(dx as f64, dy as f64).normalized().dot(heading);
                        if next.is_none_or(|(_, s)| score > s) {
                            next = Some(((nx as usize, ny as usize), score));
                        }
                    }
                }
                let next = next.map(|n| n.0);
                if end.is_some() {
                    break;
                }
                match next {
                    Some(n) => {
                        visited[n.1 * w + n.0] = true;
                        path.push(n);
                        cur = n;
                    }
                    None => {
                        break;
                    }
                }
            }
            if path.len() >= 3 {
                branches.push((id, end, path));
            }
        }
    }
    branches
}

/// Which junction clusters are nodes. Spurs and staircase kinks make junctions that are
/// not nodes: a node has three or more branches longer than half a millimetre (its long
/// degree; a junction with two is passed through), or is a corner. Returns each cluster's
/// long degree and whether it is a corner.
fn node_kinds(
    clusters: &[Vec<(usize, usize)>],
    branches: &[Branch],
    ppm: f64,
) -> (Vec<usize>, Vec<bool>) {
    let long = (0.5 * ppm) as usize;
    let mut long_degree = vec![0usize; clusters.len()];
    for (a, b, path) in branches {
        if path.len() >= long || b.is_some() {
            long_degree[*a] += 1;
            if let Some(b) = b {
                long_degree[*b] += 1;
            }
        }
    }
    // A junction of two branches that turn sharply is a corner: two walls meeting whose
    // third wall is out of sight (cut by the frame's edge, or a spur here because of it).
    // It ends walls like a node, or a chain would join two walls across a cell.
    let corner: Vec<bool> = (0..clusters.len())
        .map(|c| {
            if long_degree[c] != 2 {
                return false;
            }
            let centre = centre_of(&clusters[c]);
            let headings: Vec<Vec2> = branches
                .iter()
                .filter(|(a, b, path)| {
                    (*a == c || *b == Some(c)) && (path.len() >= long || b.is_some())
                })
                .filter_map(|(a, _, path)| {
                    let reach = (1.5 * ppm) as usize;
                    let far = if *a == c {
                        path[path.len().min(reach) - 1]
                    } else {
                        path[path.len().saturating_sub(reach)]
                    };
                    let d = Vec2::new(far.0 as f64, far.1 as f64) - centre;
                    (d.norm() > 0.0).then(|| d.normalized())
                })
                .collect();
            // Walls going straight through point opposite ways (a dot product of −1).
            headings.len() == 2 && headings[0].dot(headings[1]) > -(40f64.to_radians().cos())
        })
        .collect();
    (long_degree, corner)
}

/// The mean of a cluster's pixels.
fn centre_of(members: &[(usize, usize)]) -> Vec2 {
    let n = members.len() as f64;
    Vec2::new(
        members.iter().map(|m| m.0 as f64).sum::<f64>() / n,
        members.iter().map(|m| m.1 as f64).sum::<f64>() / n,
    )
}

/// A wall seen from a node: (node, pixels in order away from it, node reached).
type Chain = (usize, Vec<(usize, usize)>, Option<usize>);

/// Every chain of branches from a node, through pass-through junctions, to the node it
/// reaches (if any).
fn wall_chains(
    clusters: &[Vec<(usize, usize)>],
    branches: &[Branch],
    long_degree: &[usize],
    corner: &[bool],
    long: usize,
) -> Vec<Chain> {
    let is_node = |c: usize| long_degree[c] >= 3 || corner[c];
    // Edges between clusters: (other end, branch index) per cluster.
    let mut edges: Vec<Vec<(Option<usize>, usize)>> = vec![Vec::new(); clusters.len()];
    for (k, (a, b, _)) in branches.iter().enumerate() {
        edges[*a].push((*b, k));
        if let Some(b) = b {
            edges[*b].push((Some(*a), k));
        }
    }
    // From a node along a branch, through pass-through junctions: the pixels in order
    // away from the node, and the node reached (if any).
    let follow = |start: usize, first: usize| -> (Vec<(usize, usize)>, Option<usize>) {
        let mut pixels = Vec::new();
        let (mut at, mut k) = (start, first);
        for _ in 0..64 {
            let (a, b, path) = &branches[k];
            let forward = *a == at;
            if forward {
                pixels.extend(path.iter().copied());
            } else {
                pixels.extend(path.iter().rev().copied());
            }
            let other = if forward { *b } else { Some(*a) };
            match other {
                Some(o) if is_node(o) => return (pixels, Some(o)),
                Some(o) if long_degree[o] == 2 => {
                    let next = edges[o]
                        .iter()
                        .find(|(_, kk)| *kk != k && branches[*kk].2.len() >= long.min(3));
                    match next {
                        Some(&(_, kk)) => {
                            pixels.extend(clusters[o].iter().copied());
                            at = o;
                            k = kk;
                        }
                        None => return (pixels, None),
                    }
                }
                _ => return (pixels, None),
            }
        }
        (pixels, None)
    };
    let mut chains: Vec<Chain> = Vec::new();
    for (c, out) in edges.iter().enumerate() {
        if !is_node(c) {
            continue;
        }
        for &(_, k) in out {
            let (pixels, end) = follow(c, k);
            chains.push((c, pixels, end));
        }
    }
    chains
}

/// The skeleton analysis (pure Rust).
fn analyse(
    skel: &[bool],
    dist: &[f32],
    grey: &[f64],
    w: usize,
    h: usize,
    ppm: f64,
    opts: &VisionOptions,
) -> FrameDetection {
    let sk = Skeleton { skel, w, h };
    let clusters = junction_clusters(&junction_pixels(&sk), w, h);
    let zone = node_zones(&sk, &clusters);
    let branches = trace_branches(&sk, &clusters, &zone);
    // Each node: fit the centre line of every incident branch near it, refined across
    // the line on the grey image, and meet them.
    let sample = |p: Vec2| crate::camera::bilinear(grey, w, h, p);
    let long = (0.5 * ppm) as usize;
    let (long_degree, corner) = node_kinds(&clusters, &branches, ppm);
    let is_node = |c: usize| long_degree[c] >= 3 || corner[c];
    let chains = wall_chains(&clusters, &branches, &long_degree, &corner, long);
    let mut node_of = vec![usize::MAX; clusters.len()];
    let mut nodes = Vec::new();
    let mut walls = Vec::new();
    // The centre line of a wall near a point on it: the skeleton pixels between
    // `skip_near_node_mm` and `skip + fit_length_mm` from it, refined across the line on the
    // grey image (the grey-level centroid of the profile).
    let centre_line = |path: &mut dyn Iterator<Item = &(usize, usize)>, from: Vec2| {
        let pts: Vec<Vec2> = path
            .map(|&(x, y)| Vec2::new(x as f64, y as f64))
            .filter(|p| {
                let d = p.dist(from) / ppm;
                d >= opts.skip_near_node_mm && d <= opts.skip_near_node_mm + opts.fit_length_mm
            })
            .collect();
        if pts.len() < 5 {
            return None;
        }
        let (p0, dir) = fit_line(&pts)?;
        let n = dir.perp();
        let refined: Vec<Vec2> = pts
            .iter()
            .map(|&p| {
                let q = p0 + dir * (p - p0).dot(dir);
                let (mut sw, mut so) = (0.0, 0.0);
                let prof: Vec<(f64, f64)> = (-8..=8)
                    .map(|i| {
                        let o = i as f64 * 0.5;
                        (o, sample(q + n * o))
                    })
                    .collect();
                // Above 65 % of the peak only: a camera in perspective sees a wall's
                // face beside its top edge, a shoulder on one side that a plain
                // centroid would lean towards (measured on the perspective twin,
                // aluminium under the ring light: node RMS 0.012 mm with the plain
                // centroid, 0.006 above half the peak, 0.0054 above 65 %).
                let base = prof.iter().map(|v| v.1).fold(f64::INFINITY, f64::min);
                let peak = prof.iter().map(|v| v.1).fold(f64::NEG_INFINITY, f64::max);
                let half = base + 0.65 * (peak - base);
                for (o, v) in prof {
                    let wgt = (v - half).max(0.0);
                    sw += wgt;
                    so += wgt * o;
                }
                if sw > 0.0 {
                    q + n * (so / sw)
                } else {
                    q
                }
            })
            .collect();
        fit_line(&refined)
    };
    let border_of = |px: Vec2| {
        px.x.min(px.y)
            .min(w as f64 - 1.0 - px.x)
            .min(h as f64 - 1.0 - px.y)
    };
    for (c, members) in clusters.iter().enumerate() {
        if !is_node(c) {
            continue;
        }
        let c0 = centre_of(members);
        // Each wall's centre line, and whether the fit had its length: a wall cut short
        // (a stub the block's edge cut, under a millimetre, its end swollen) gives a
        // line of a few pixels whose direction is a guess.
        let fitted: Vec<((Vec2, Vec2), bool)> = chains
            .iter()
            .filter(|ch| ch.0 == c)
            .filter_map(|(_, path, end)| {
                let reach = path
                    .last()
                    .map_or(0.0, |q| Vec2::new(q.0 as f64, q.1 as f64).dist(c0) / ppm);
                let whole =
                    end.is_some() || reach >= opts.skip_near_node_mm + 0.5 * opts.fit_length_mm;
                centre_line(&mut path.iter(), c0).map(|l| (l, whole))
            })
            .collect();
        let lines: Vec<(Vec2, Vec2)> = fitted.iter().map(|f| f.0).collect();
        let whole: Vec<(Vec2, Vec2)> = fitted.iter().filter(|f| f.1).map(|f| f.0).collect();
        let px = match (whole.as_slice(), lines.len()) {
            // Along one whole wall with only stubs beside it, the stubs' lines would
            // place the node anywhere along it (measured: 0.5 mm off, aramid under the
            // dome, a junction by the block's edge whose two other walls are 0.85 mm
            // stubs): the junction's own pixels place it, across the line by the fit.
            ([(p0, dir)], _) => *p0 + *dir * (c0 - *p0).dot(*dir),
            (_, 2..) => meet(&lines).unwrap_or(c0),
            _ => c0,
        };
        node_of[c] = nodes.len();
        nodes.push(SeenNode {
            px,
            degree: long_degree[c],
            border_px: border_of(px),
        });
    }
    let width_of = |pixels: &[(usize, usize)]| {
        let mut widths: Vec<f32> = pixels.iter().map(|&(x, y)| dist[y * w + x]).collect();
        widths.sort_by(f32::total_cmp);
        let median = widths.get(widths.len() / 2).copied().unwrap_or(0.0);
        2.0 * f64::from(median) / ppm
    };
    for (c, path, end) in &chains {
        let Some(e) = end else { continue };
        let (a, b) = (node_of[*c], node_of[*e]);
        // Each chain between two nodes is found from both ends: take it once.
        if a >= b || b == usize::MAX {
            continue;
        }
        // A sharp turn along the chain is a corner where no junction was seen (two walls
        // whose third wall is torn off or out of sight): a node of two walls.
        let mut ends = vec![(0usize, a)];
        for i in sharp_turns(path, ppm) {
            let at = Vec2::new(path[i].0 as f64, path[i].1 as f64);
            let before = centre_line(&mut path[..i].iter().rev(), at);
            let after = centre_line(&mut path[i + 1..].iter(), at);
            let px = match (before, after) {
                (Some(l0), Some(l1)) => meet(&[l0, l1]).filter(|p| p.dist(at) < ppm).unwrap_or(at),
                _ => at,
            };
            ends.push((i, nodes.len()));
            nodes.push(SeenNode {
                px,
                degree: 2,
                border_px: border_of(px),
            });
        }
        ends.push((path.len(), b));
        for pair in ends.windows(2) {
            let ((i0, n0), (i1, n1)) = (pair[0], pair[1]);
            walls.push(SeenWall {
                a: n0.min(n1),
                b: n0.max(n1),
                width_mm: width_of(&path[i0..i1.max(i0 + 1).min(path.len())]),
            });
        }
    }
    walls.sort_by_key(|x| (x.a, x.b));
    walls.dedup_by_key(|x| (x.a, x.b));
    FrameDetection {
        nodes,
        walls,
        foreground: 0.0,
        sharpness: 0.0,
        out_of_focus: false,
    }
}

/// Where a run of skeleton pixels turns by more than 40° within a millimetre or so (the
/// sharpest pixel of each such stretch): no wall does (a bent wall turns gently), but two
/// walls meeting at a corner do.
fn sharp_turns(path: &[(usize, usize)], ppm: f64) -> Vec<usize> {
    let k = (ppm as usize).max(2);
    let at = |i: usize| Vec2::new(path[i].0 as f64, path[i].1 as f64);
    let limit = 40f64.to_radians().cos();
    let mut out = Vec::new();
    let mut stretch: Option<(usize, f64)> = None;
    for i in k..path.len().saturating_sub(k) {
        let (before, after) = (at(i) - at(i - k), at(i + k) - at(i));
        let cos = if before.norm() > 0.0 && after.norm() > 0.0 {
            before.normalized().dot(after.normalized())
        } else {
            1.0
        };
        if cos < limit {
            if stretch.is_none_or(|(_, c)| cos < c) {
                stretch = Some((i, cos));
            }
        } else if let Some((j, _)) = stretch.take() {
            out.push(j);
        }
    }
    out.extend(stretch.map(|(j, _)| j));
    out
}

/// Total least squares line through points: (centroid, unit direction).
fn fit_line(pts: &[Vec2]) -> Option<(Vec2, Vec2)> {
    let n = pts.len() as f64;
    if n < 2.0 {
        return None;
    }
    let c = Vec2::new(
        pts.iter().map(|p| p.x).sum::<f64>() / n,
        pts.iter().map(|p| p.y).sum::<f64>() / n,
    );
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let d = *p - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some((c, Vec2::from_angle(angle)))
}

/// The point nearest to all lines (least squares).
fn meet(lines: &[(Vec2, Vec2)]) -> Option<Vec2> {
    let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (p, d) in lines {
        let n = d.perp();
        a11 += n.x * n.x;
        a12 += n.x * n.y;
        a22 += n.y * n.y;
        let c = n.dot(*p);
        b1 += n.x * c;
        b2 += n.y * c;
    }
    let det = a11 * a22 - a12 * a12;
    if det.abs() < 1e-9 {
        return None;
    }
    Some(Vec2::new(
        (a22 * b1 - a12 * b2) / det,
        (a11 * b2 - a12 * b1) / det,
    ))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The thinning here gives OpenCV's own Zhang–Suen skeleton.
    #[test]
    fn thinning_matches_opencv() {
        let (w, h) = (160usize, 120usize);
        let mut img = vec![0u8; w * h];
        // Thick strokes at several angles, a junction, a blob.
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f64, y as f64);
                let d1 = ((fy - 0.4 * fx - 20.0) / (1.0f64 + 0.16).sqrt()).abs();
                let d2 = (fx - 80.0).abs();
                let d3 = ((fx - 40.0).powi(2) + (fy - 90.0).powi(2)).sqrt();
                if d1 < 2.5 || (d2 < 1.6 && fy > 30.0) || d3 < 7.0 {
                    img[y * w + x] = 255;
                }
            }
        }
        let mine = thin(&img, w, h);
        let m = Mat::new_rows_cols_with_data(h as i32, w as i32, &img).unwrap();
        let mut theirs = Mat::default();
        opencv::ximgproc::thinning(&m, &mut theirs, opencv::ximgproc::THINNING_ZHANGSUEN).unwrap();
        let theirs: Vec<bool> = theirs
            .data_bytes()
            .unwrap()
            .iter()
            .map(|&v| v > 0)
            .collect();
        let differ = mine.iter().zip(&theirs).filter(|(a, b)| a != b).count();
        let on = theirs.iter().filter(|&&v| v).count();
        assert!(on > 100);
        assert_eq!(differ, 0, "{differ} of {on} skeleton pixels differ");
    }
}
