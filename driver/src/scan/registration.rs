//! Registration of the frames of a scan: where the machine really was when it took each
//! frame. The commanded positions place the frames to within the machine's positioning
//! error; phase correlation (OpenCV) measures how each pair of overlapping frames is
//! offset against that, and a least-squares fit of all pairs (held to the commanded
//! positions on average) gives each frame's correction.

use super::camera::CameraModel;
use super::vision::VisionError;
use opencv::core::{self, Mat, Point, Rect, Size, CV_32F};
use opencv::imgproc;
use opencv::prelude::*;
use scenes::geom::Vec2;

/// Options of the registration.
#[derive(Clone, Debug, PartialEq)]
pub struct RegistrationOptions {
    /// Pairs overlapping less than this in either direction are not compared, mm.
    pub min_overlap_mm: f64,
    /// Nor pairs sharing less than this share of a frame (diagonal neighbours: they add
    /// little that the straight ones do not, at the cost of a comparison each).
    pub min_overlap_share: f64,
    /// Side of the largest square compared in each overlap, pixels (speed).
    pub max_window_px: i32,
    /// A measured offset larger than this is a mismatch (the lattice repeats), mm.
    pub max_offset_mm: f64,
    /// Phase correlation peaks weaker than this are not trusted.
    pub min_response: f64,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        RegistrationOptions {
            min_overlap_mm: 10.0,
            min_overlap_share: 0.25,
            max_window_px: 384,
            max_offset_mm: 2.0,
            min_response: 0.05,
        }
    }
}

/// Each frame's correction: the machine really took frame `f` at
/// `commanded[f] + corrections[f]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Registration {
    pub corrections: Vec<Vec2>,
    /// Pairs compared and trusted.
    pub pairs: usize,
    /// Pairs compared but not trusted (weak peak or too large an offset).
    pub rejected: usize,
    /// RMS of what the fit leaves of the measured pair offsets, mm.
    pub residual_rms_mm: f64,
}

/// The offset of frame `j` against frame `i` (true minus commanded, `j` less `i`), mm,
/// and the strength of the match; `None` when they overlap too little.
fn pair_offset(
    a: &Mat,
    b: &Mat,
    ci: Vec2,
    cj: Vec2,
    model: &CameraModel,
    opts: &RegistrationOptions,
) -> Result<Option<(Vec2, f64)>, VisionError> {
    let half = model.view_mm() * 0.5;
    let lo = Vec2::new(
        (ci.x - half.x).max(cj.x - half.x),
        (ci.y - half.y).max(cj.y - half.y),
    );
    let hi = Vec2::new(
        (ci.x + half.x).min(cj.x + half.x),
        (ci.y + half.y).min(cj.y + half.y),
    );
    if hi.x - lo.x < opts.min_overlap_mm || hi.y - lo.y < opts.min_overlap_mm {
        return Ok(None);
    }
    // A square window in the middle of the overlap (margin for the offset itself).
    let ppm = model.px_per_mm;
    let margin = opts.max_offset_mm * ppm;
    let mid = lo.lerp(hi, 0.5);
    let side_w = (((hi.x - lo.x) * ppm - 2.0 * margin) as i32).min(opts.max_window_px);
    let side_h = (((hi.y - lo.y) * ppm - 2.0 * margin) as i32).min(opts.max_window_px);
    if side_w < 32 || side_h < 32 {
        return Ok(None);
    }
    // Each window at whole pixels, and how far that is from where it should start.
    let window = |c: Vec2| {
        let p = model.ideal_px_from_machine(c, mid)
            - Vec2::new(side_w as f64 / 2.0, side_h as f64 / 2.0);
        let r = Rect::new(p.x.round() as i32, p.y.round() as i32, side_w, side_h);
        (r, Vec2::new(r.x as f64 - p.x, r.y as f64 - p.y))
    };
    let ((ra, da), (rb, db)) = (window(ci), window(cj));
    // Window b starting δ further on than it should makes its content seem δ back.
    let rounding = db - da;
    let inside = |r: &Rect| {
        r.x >= 0
            && r.y >= 0
            && r.x + r.width <= model.width_px as i32
            && r.y + r.height <= model.height_px as i32
    };
    if !inside(&ra) || !inside(&rb) {
        return Ok(None);
    }
    let float = |m: &Mat, r: Rect| -> Result<Mat, VisionError> {
        let mut f = Mat::default();
        Mat::roi(m, r)?.convert_to(&mut f, CV_32F, 1.0, 0.0)?;
        Ok(f)
    };
    let wa = float(a, ra)?;
    let mut hann = Mat::default();
    imgproc::create_hanning_window(&mut hann, Size::new(side_w, side_h), CV_32F)?;
    // Twice: the second time the window of `b` is moved by the whole pixels found, so the
    // sub-pixel peak is read where it is least biased (within half a pixel of zero).
    let (mut shift, mut response) = (Point::new(0, 0), 0.0);
    let mut s = core::Point2d::new(0.0, 0.0);
    for _ in 0..2 {
        let r = Rect::new(rb.x + shift.x, rb.y + shift.y, side_w, side_h);
        if !inside(&r) {
            return Ok(None);
        }
        let wb = float(b, r)?;
        let sub = imgproc::phase_correlate(&wa, &wb, &hann, Some(&mut response))?;
        s = core::Point2d::new(shift.x as f64 + sub.x, shift.y as f64 + sub.y);
        shift = Point::new(s.x.round() as i32, s.y.round() as i32);
    }
    // Content at a machine point shows in frame j shifted by −(e_j − e_i)·ppm in x and
    // +(e_j − e_i)·ppm in y (the picture's y runs down); phase correlation returns the
    // shift of the second window's content against the first's.
    let (sx, sy) = (s.x + rounding.x, s.y + rounding.y);
    Ok(Some((Vec2::new(-sx / ppm, sy / ppm), response)))
}

/// Registers the frames, given as recognition evened them
/// ([`super::vision::recognise_evened`]: undistorted, the light evened out, so vignetting,
/// which does not move with the block, does not pull the match); `None` for a frame not
/// to be used (out of focus, empty).
pub fn register(
    prepared_frames: &[Option<&Mat>],
    commanded: &[Vec2],
    model: &CameraModel,
    opts: &RegistrationOptions,
) -> Result<Registration, VisionError> {
    let n = commanded.len();
    let images = prepared_frames;
    let view = model.view_mm();
    // Candidate pairs: frames that overlap.
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let d = commanded[j] - commanded[i];
            if images[i].is_some()
                && images[j].is_some()
                && view.x - d.x.abs() >= opts.min_overlap_mm
                && view.y - d.y.abs() >= opts.min_overlap_mm
                && (view.x - d.x.abs()) * (view.y - d.y.abs())
                    >= opts.min_overlap_share * view.x * view.y
            {
                pairs.push((i, j));
            }
        }
    }
    // Compare the pairs on every core.
    let measured = on_every_core(pairs.len(), |k| {
        let (i, j) = pairs[k];
        match (prepared_frames[i], prepared_frames[j]) {
            (Some(a), Some(b)) => {
                pair_offset(a, b, commanded[i], commanded[j], model, opts).transpose()
            }
            _ => None,
        }
    })?;
    let mut edges: Vec<(usize, usize, Vec2, f64)> = Vec::new();
    let mut rejected = 0;
    for (&(i, j), m) in pairs.iter().zip(&measured) {
        match m {
            Some((d, r)) if *r >= opts.min_response && d.norm() <= opts.max_offset_mm => {
                edges.push((i, j, *d, *r))
            }
            Some(_) => rejected += 1,
            None => {}
        }
    }
    // Least squares: Σ w (e_j − e_i − d)² + λ Σ e² (λ small: the mean offset cannot be
    // seen, so it stays at zero), by Gauss–Seidel.
    let lambda = 1e-3;
    let mut e = vec![Vec2::ZERO; n];
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, &(i, j, _, _)) in edges.iter().enumerate() {
        incident[i].push(k);
        incident[j].push(k);
    }
    for _ in 0..500 {
        let mut change: f64 = 0.0;
        for f in 0..n {
            let (mut sum, mut wsum) = (Vec2::ZERO, lambda);
            for &k in &incident[f] {
                let (i, j, d, w) = edges[k];
                if f == j {
                    sum = sum + (e[i] + d) * w;
                } else {
                    sum = sum + (e[j] - d) * w;
                }
                wsum += w;
            }
            let new = sum * (1.0 / wsum);
            change = change.max(new.dist(e[f]));
            e[f] = new;
        }
        if change < 1e-6 {
            break;
        }
    }
    let residual = if edges.is_empty() {
        0.0
    } else {
        (edges
            .iter()
            .map(|&(i, j, d, _)| (e[j] - e[i] - d).norm().powi(2))
            .sum::<f64>()
            / edges.len() as f64)
            .sqrt()
    };
    Ok(Registration {
        corrections: e,
        pairs: edges.len(),
        rejected,
        residual_rms_mm: residual,
    })
}

/// `job(k)` for k in 0..n on rayon's pool, in order; the first error, if any.
fn on_every_core<T: Send>(
    n: usize,
    job: impl Fn(usize) -> Option<Result<T, VisionError>> + Sync,
) -> Result<Vec<Option<T>>, VisionError> {
    use rayon::prelude::*;
    (0..n)
        .into_par_iter()
        .map(|k| job(k).transpose())
        .collect::<Vec<_>>()
        .into_iter()
        .collect()
}
