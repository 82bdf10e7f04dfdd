//! Curves to polylines within a chordal tolerance: arcs, bulges, ellipses, B-splines,
//! Béziers.

use crate::geom::Vec2;
use std::f64::consts::TAU;

/// Segments needed for an arc of `radius` and `sweep_rad` with chord error ≤ `tol`.
pub fn arc_segments(radius: f64, sweep_rad: f64, tol: f64) -> usize {
    let r = radius.abs().max(1e-9);
    let chord_step = if tol >= r {
        std::f64::consts::FRAC_PI_2
    } else {
        2.0 * (1.0 - tol / r).acos()
    };
    // At most 2.8° a segment, so that small circles keep their area within 0.05 %.
    let max_step = chord_step.min(TAU / 128.0);
    ((sweep_rad.abs() / max_step.max(1e-6)).ceil() as usize).clamp(1, 100_000)
}

/// Points of an arc from `start_rad` sweeping `sweep_rad` (positive counter-clockwise),
/// both ends included.
pub fn arc(center: Vec2, radius: f64, start_rad: f64, sweep_rad: f64, tol: f64) -> Vec<Vec2> {
    let n = arc_segments(radius, sweep_rad, tol).max(2);
    (0..=n)
        .map(|i| {
            let a = start_rad + sweep_rad * i as f64 / n as f64;
            center + Vec2::from_angle(a) * radius
        })
        .collect()
}

/// A full circle as a closed polygon (last point not repeated).
pub fn circle(center: Vec2, radius: f64, tol: f64) -> Vec<Vec2> {
    let n = arc_segments(radius, TAU, tol).max(8);
    (0..n)
        .map(|i| center + Vec2::from_angle(TAU * i as f64 / n as f64) * radius)
        .collect()
}

/// The points strictly between `p` and `q` on the arc a polyline bulge describes
/// (bulge = tan(sweep/4), positive counter-clockwise). Empty for a straight segment.
pub fn bulge_points(p: Vec2, q: Vec2, bulge: f64, tol: f64) -> Vec<Vec2> {
    if bulge.abs() < 1e-12 || p.dist(q) < 1e-12 {
        return Vec::new();
    }
    let sweep = 4.0 * bulge.atan();
    let chord = q - p;
    let c = chord.norm();
    let radius = c / (2.0 * (sweep / 2.0).sin().abs());
    // Centre: from the chord midpoint, along the left normal by d (sign by bulge).
    let mid = p.lerp(q, 0.5);
    let d = radius * (sweep / 2.0).cos().abs();
    let left = chord.perp().normalized();
    let small = sweep.abs() <= std::f64::consts::PI;
    let sign = if (bulge > 0.0) == small { 1.0 } else { -1.0 };
    let center = mid + left * (d * sign);
    let start = (p - center).angle();
    let pts = arc(center, radius, start, sweep, tol);
    pts[1..pts.len() - 1].to_vec()
}

/// Points of an ellipse `c + cos t·major + sin t·minor` for `t` from `t0` to `t1`.
pub fn ellipse(center: Vec2, major: Vec2, minor: Vec2, t0: f64, t1: f64, tol: f64) -> Vec<Vec2> {
    let mut sweep = t1 - t0;
    while sweep <= 0.0 {
        sweep += TAU;
    }
    let n = arc_segments(major.norm().max(minor.norm()), sweep, tol).max(8);
    (0..=n)
        .map(|i| {
            let t = t0 + sweep * i as f64 / n as f64;
            center + major * t.cos() + minor * t.sin()
        })
        .collect()
}

/// Samples a (rational) B-spline given its degree, knots, control points and weights
/// (empty weights: all 1), with de Boor's algorithm.
pub fn bspline(
    degree: usize,
    knots: &[f64],
    ctrl: &[Vec2],
    weights: &[f64],
    tol: f64,
) -> Result<Vec<Vec2>, String> {
    let n = ctrl.len();
    if degree == 0 || n <= degree {
        return Err(format!(
            "{n} control points cannot make a degree-{degree} spline"
        ));
    }
    if knots.len() != n + degree + 1 {
        return Err(format!(
            "{} knots for {n} control points of degree {degree}; expected {}",
            knots.len(),
            n + degree + 1
        ));
    }
    if knots.windows(2).any(|w| w[1] < w[0]) || knots.iter().any(|k| !k.is_finite()) {
        return Err("knot values must be finite and non-decreasing".to_string());
    }
    let w: Vec<f64> = if weights.len() == n {
        weights.to_vec()
    } else {
        vec![1.0; n]
    };
    let (lo, hi) = (knots[degree], knots[n]);
    if hi <= lo {
        return Err("the spline's knot span is empty".to_string());
    }
    let poly_len: f64 = ctrl.windows(2).map(|p| p[0].dist(p[1])).sum();
    let samples =
        ((poly_len / tol.max(1e-6)).sqrt().ceil() as usize * 2).clamp(8 * (n - degree), 20_000);
    let eval = |t: f64| -> Vec2 {
        // Span index k with knots[k] <= t < knots[k+1].
        let mut k = degree;
        while k < n - 1 && knots[k + 1] <= t {
            k += 1;
        }
        let mut d: Vec<(Vec2, f64)> = (0..=degree)
            .map(|j| {
                let i = k + j - degree;
                (ctrl[i] * w[i], w[i])
            })
            .collect();
        for r in 1..=degree {
            for j in (r..=degree).rev() {
                let i = k + j - degree;
                let denom = knots[i + degree + 1 - r] - knots[i];
                let a = if denom.abs() < 1e-300 {
                    0.0
                } else {
                    (t - knots[i]) / denom
                };
                let (p0, w0) = d[j - 1];
                let (p1, w1) = d[j];
                d[j] = (p0 * (1.0 - a) + p1 * a, w0 * (1.0 - a) + w1 * a);
            }
        }
        let (p, wt) = d[degree];
        p * (1.0 / wt)
    };
    Ok((0..=samples)
        .map(|i| eval(lo + (hi - lo) * i as f64 / samples as f64))
        .collect())
}

/// Points of a cubic Bézier after `p0` (p0 excluded, p3 included).
pub fn cubic(p0: Vec2, p1: Vec2, p2: Vec2, p3: Vec2, tol: f64) -> Vec<Vec2> {
    let len = p0.dist(p1) + p1.dist(p2) + p2.dist(p3);
    // Enough segments for the chord tolerance, and at most 2.8° of turning per segment
    // (the control polygon's turning bounds the curve's), so areas stay accurate.
    let turn = |a: Vec2, b: Vec2| {
        if a.norm() < 1e-12 || b.norm() < 1e-12 {
            0.0
        } else {
            a.cross(b).atan2(a.dot(b)).abs()
        }
    };
    let turning = turn(p1 - p0, p2 - p1) + turn(p2 - p1, p3 - p2);
    let by_chord = (len / tol.max(1e-6)).sqrt() * 0.5;
    let by_turn = turning / (TAU / 128.0);
    let n = by_chord.max(by_turn).ceil().clamp(1.0, 2000.0) as usize;
    (1..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let u = 1.0 - t;
            p0 * (u * u * u) + p1 * (3.0 * u * u * t) + p2 * (3.0 * u * t * t) + p3 * (t * t * t)
        })
        .collect()
}

/// Points of a quadratic Bézier after `p0`.
pub fn quad(p0: Vec2, p1: Vec2, p2: Vec2, tol: f64) -> Vec<Vec2> {
    cubic(p0, p0.lerp(p1, 2.0 / 3.0), p2.lerp(p1, 2.0 / 3.0), p2, tol)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::signed_area;

    #[test]
    fn circle_area_converges() {
        let pts = circle(Vec2::ZERO, 20.0, 0.001);
        let a = signed_area(&pts);
        let exact = std::f64::consts::PI * 400.0;
        assert!((a - exact).abs() / exact < 1e-4, "{a} vs {exact}");
    }

    #[test]
    fn bulge_one_is_a_half_circle() {
        let p = Vec2::new(0.0, 0.0);
        let q = Vec2::new(2.0, 0.0);
        let mid = bulge_points(p, q, 1.0, 1e-4);
        // Counter-clockwise from p to q: the arc bulges below the chord (right of p→q).
        let lowest = mid.iter().map(|m| m.y).fold(f64::INFINITY, f64::min);
        assert!((lowest + 1.0).abs() < 1e-3, "{lowest}");
        for m in &mid {
            assert!((m.dist(Vec2::new(1.0, 0.0)) - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn clamped_quadratic_spline_hits_its_ends() {
        let ctrl = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 2.0),
            Vec2::new(2.0, 0.0),
        ];
        let pts =
            bspline(2, &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0], &ctrl, &[], 0.01).expect("valid spline");
        assert!(pts[0].dist(ctrl[0]) < 1e-12);
        assert!(pts[pts.len() - 1].dist(ctrl[2]) < 1e-12);
        // Its apex is at (1, 1) for this symmetric Bézier-equivalent spline.
        let top = pts.iter().map(|p| p.y).fold(0.0, f64::max);
        assert!((top - 1.0).abs() < 1e-3);
    }
}
