//! Registration of the frames of a scan: where the machine really was when it took each
//! frame. The commanded positions place the frames to within the machine's positioning
//! error; phase correlation (OpenCV) measures how each pair of overlapping frames is
//! offset against that, and a least-squares fit of all pairs (held to the commanded
//! positions on average) gives each frame's correction.

use crate::camera::CameraModel;
use crate::recognise::VisionError;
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
    /// Take the corrections' growth across the scan as the features' scale
    /// ([`Registration::scale`]) where it stands out of the machine's scatter; off, the
    /// camera's scale stands and the growth stays in the corrections.
    pub scale_from_moves: bool,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        RegistrationOptions {
            min_overlap_mm: 10.0,
            min_overlap_share: 0.25,
            max_window_px: 384,
            max_offset_mm: 2.0,
            min_response: 0.05,
            scale_from_moves: true,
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
    /// How much larger the recognised features are than the camera's scale says
    /// (dimensionless; 0 when not taken): the corrections' growth with the distance from
    /// the scan's centre, taken out of them ([`fit_growth`]). Map the frames' pixels with
    /// the camera's scale times (1 + this).
    pub scale: f64,
    /// The uncertainty of that growth (one standard deviation), whether taken or not.
    pub scale_sigma: f64,
    /// Whether `scale` is the camera's ([`CameraModel::walls_scale`], from a larger scan)
    /// because this scan's own growth did not stand out of the machine's scatter.
    pub scale_from_camera: bool,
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
/// ([`crate::recognise::recognise_evened`]: undistorted, the light evened out, so vignetting,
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
    // The overlaps fix the frames against one another but not the scale: a map grown
    // about its centre gives every pair the same offsets as a machine whose moves grow
    // with the distance (the perspective twin's recognised walls lean out from each
    // frame's axis by about 1.2 × 10⁻⁴ of their distance from it: the faces beside the
    // top edges), so the fit above turns a scale of the features into corrections that
    // grow across the scan. The machine's moves are the scale (the map is in its frame,
    // where its positioning error has no growth): the growth is taken out of the
    // corrections and given to the features, where it stands out of their scatter.
    let used: Vec<usize> = (0..n).filter(|&f| !incident[f].is_empty()).collect();
    let samples: Vec<(Vec2, Vec2)> = used.iter().map(|&f| (commanded[f], e[f])).collect();
    let growth = fit_growth(&samples);
    let sigma = growth.map_or(f64::INFINITY, |g| g.sigma);
    // Where this scan cannot measure it, a larger scan's (the camera's) stands: the
    // growth it puts into the corrections is taken out the same way.
    let (scale, centre, scale_from_camera) = match growth {
        Some(g) if opts.scale_from_moves && g.scale.abs() > 3.0 * g.sigma => {
            (g.scale, g.centre, false)
        }
        _ if opts.scale_from_moves && model.walls_scale.is_finite() && !used.is_empty() => {
            let centre = growth.map_or_else(
                || {
                    used.iter().fold(Vec2::ZERO, |c, &f| c + commanded[f])
                        * (1.0 / used.len() as f64)
                },
                |g| g.centre,
            );
            (model.walls_scale, centre, model.walls_scale != 0.0)
        }
        _ => (0.0, Vec2::ZERO, false),
    };
    for &f in &used {
        e[f] = e[f] - (commanded[f] - centre) * scale;
    }
    let residual = if edges.is_empty() {
        0.0
    } else {
        (edges
            .iter()
            // The pairs measured the features' growth too: it is the scale's now.
            .map(|&(i, j, d, _)| {
                let grown = (commanded[j] - commanded[i]) * scale;
                (e[j] - e[i] + grown - d).norm().powi(2)
            })
            .sum::<f64>()
            / edges.len() as f64)
            .sqrt()
    };
    Ok(Registration {
        corrections: e,
        pairs: edges.len(),
        rejected,
        residual_rms_mm: residual,
        scale,
        scale_sigma: sigma,
        scale_from_camera,
    })
}

/// Vectors `v` at points `p` fitted as a shift plus a growth about the points' centre,
/// v ≈ shift + scale·(p − centre), by least squares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Growth {
    pub centre: Vec2,
    pub shift: Vec2,
    /// The growth (dimensionless).
    pub scale: f64,
    /// Its standard deviation, from what the fit leaves.
    pub sigma: f64,
    /// The RMS length of what the fit leaves.
    pub rms_left: f64,
}

/// [`Growth`] of `(p, v)` samples; None with fewer than three or no spread.
pub fn fit_growth(samples: &[(Vec2, Vec2)]) -> Option<Growth> {
    if samples.len() < 3 {
        return None;
    }
    let n = samples.len() as f64;
    let centre = samples
        .iter()
        .fold(Vec2::ZERO, |c, (p, _)| c + *p * (1.0 / n));
    let shift = samples
        .iter()
        .fold(Vec2::ZERO, |c, (_, v)| c + *v * (1.0 / n));
    let (mut num, mut den) = (0.0, 0.0);
    for (p, v) in samples {
        let r = *p - centre;
        num += r.dot(*v - shift);
        den += r.dot(r);
    }
    if den <= 0.0 {
        return None;
    }
    let scale = num / den;
    let left: f64 = samples
        .iter()
        .map(|(p, v)| (*v - shift - (*p - centre) * scale).norm().powi(2))
        .sum();
    // Two coordinates a sample, three parameters (the shift and the growth).
    let dof = (2 * samples.len() - 3) as f64;
    Some(Growth {
        centre,
        shift,
        scale,
        sigma: (left / dof).sqrt() / den.sqrt(),
        rms_left: (left / n).sqrt(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_growth_of_the_corrections_is_found_where_it_stands_out_of_the_scatter() {
        // A 6 × 5 grid of frames 40 mm apart; corrections grown by 120 ppm about the
        // grid's centre, plus a shift, plus a scatter of ±0.01 mm (fixed pattern).
        let commanded: Vec<Vec2> = (0..30)
            .map(|k| Vec2::new(40.0 * (k % 6) as f64, 40.0 * (k / 6) as f64))
            .collect();
        let centre = commanded
            .iter()
            .fold(Vec2::ZERO, |a, p| a + *p * (1.0 / 30.0));
        let wobble = |k: usize| {
            let s = [1.0, -1.0, 0.5, -0.5, 0.0][k % 5];
            Vec2::new(0.01 * s, -0.01 * [0.5, 1.0, -1.0, 0.0, -0.5][k % 5])
        };
        let grown: Vec<(Vec2, Vec2)> = commanded
            .iter()
            .enumerate()
            .map(|(k, &p)| (p, (p - centre) * 1.2e-4 + Vec2::new(0.03, 0.02) + wobble(k)))
            .collect();
        let g = fit_growth(&grown).expect("a fit");
        assert!((g.scale - 1.2e-4).abs() < 3.0 * g.sigma, "{g:?}");
        assert!(g.scale > 3.0 * g.sigma, "stands out: {g:?}");
        assert!((g.shift - Vec2::new(0.03, 0.02)).norm() < 0.005, "{g:?}");
        // Exactly a growth: found exactly, nothing left.
        let exact: Vec<(Vec2, Vec2)> = commanded
            .iter()
            .map(|&p| (p, (p - centre) * 1.2e-4))
            .collect();
        let g = fit_growth(&exact).expect("a fit");
        assert!(
            (g.scale - 1.2e-4).abs() < 1e-12 && g.rms_left < 1e-12,
            "{g:?}"
        );
        // A sample-by-sample error is what is left.
        let mut one_off = exact.clone();
        one_off[7].1.x += 0.05;
        let g = fit_growth(&one_off).expect("a fit");
        assert!(g.rms_left > 0.008 && g.rms_left < 0.0095, "{g:?}");
        // The scatter alone: no growth that stands out.
        let scatter: Vec<(Vec2, Vec2)> = (0..30).map(|k| (commanded[k], wobble(k))).collect();
        let g = fit_growth(&scatter).expect("a fit");
        assert!(g.scale.abs() < 3.0 * g.sigma, "{g:?}");
        // Too few to tell.
        assert!(fit_growth(&grown[..2]).is_none());
    }
}
