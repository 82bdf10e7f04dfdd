//! Plane geometry shared by every crate: points, polygons, segment tests.
//!
//! All coordinates are millimetres in whatever frame the caller names; angles are radians
//! inside code (degrees only at interfaces).

use serde::{Deserialize, Serialize};
use std::ops::{Add, Mul, Neg, Sub};

/// A point or vector in the plane, in millimetres. Serialised as `[x, y]`.
#[derive(Copy, Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "[f64; 2]", into = "[f64; 2]")]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl From<[f64; 2]> for Vec2 {
    fn from(a: [f64; 2]) -> Self {
        Vec2 { x: a[0], y: a[1] }
    }
}
impl From<Vec2> for [f64; 2] {
    fn from(v: Vec2) -> Self {
        [v.x, v.y]
    }
}

impl Vec2 {
    pub const ZERO: Vec2 = Vec2 { x: 0.0, y: 0.0 };
    pub const fn new(x: f64, y: f64) -> Self {
        Vec2 { x, y }
    }
    /// Unit vector at `angle_rad` from +x, counter-clockwise.
    pub fn from_angle(angle_rad: f64) -> Self {
        Vec2::new(angle_rad.cos(), angle_rad.sin())
    }
    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// z of the 3-D cross product: positive when `o` is counter-clockwise of `self`.
    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }
    pub fn norm(self) -> f64 {
        // Plain sqrt: millimetre values never come near overflow, and hypot is 5× slower.
        (self.x * self.x + self.y * self.y).sqrt()
    }
    pub fn dist(self, o: Vec2) -> f64 {
        (self - o).norm()
    }
    pub fn normalized(self) -> Vec2 {
        let n = self.norm();
        if n > 0.0 {
            self * (1.0 / n)
        } else {
            Vec2::ZERO
        }
    }
    /// Rotated by +90° (counter-clockwise).
    pub fn perp(self) -> Vec2 {
        Vec2::new(-self.y, self.x)
    }
    pub fn angle(self) -> f64 {
        self.y.atan2(self.x)
    }
    pub fn rotated(self, angle_rad: f64) -> Vec2 {
        let (s, c) = angle_rad.sin_cos();
        Vec2::new(c * self.x - s * self.y, s * self.x + c * self.y)
    }
    pub fn lerp(self, o: Vec2, t: f64) -> Vec2 {
        self + (o - self) * t
    }
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
    /// Rounded to a grid of `step` millimetres (used to make saved files canonical).
    pub fn rounded(self, step: f64) -> Vec2 {
        Vec2::new(
            (self.x / step).round() * step,
            (self.y / step).round() * step,
        )
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}
impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}
impl Mul<f64> for Vec2 {
    type Output = Vec2;
    fn mul(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}
impl Neg for Vec2 {
    type Output = Vec2;
    fn neg(self) -> Vec2 {
        Vec2::new(-self.x, -self.y)
    }
}

/// A 2-D affine transform `p ↦ M·p + t`, named by its frames at use sites
/// (`machine_from_block`, `world_from_insert`).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Affine2 {
    /// Row-major 2×2 linear part.
    pub m: [[f64; 2]; 2],
    pub t: Vec2,
}

impl Default for Affine2 {
    fn default() -> Self {
        Affine2::IDENTITY
    }
}

impl Affine2 {
    pub const IDENTITY: Affine2 = Affine2 {
        m: [[1.0, 0.0], [0.0, 1.0]],
        t: Vec2::ZERO,
    };
    pub fn translation(t: Vec2) -> Self {
        Affine2 {
            t,
            ..Affine2::IDENTITY
        }
    }
    pub fn rotation(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Affine2 {
            m: [[c, -s], [s, c]],
            t: Vec2::ZERO,
        }
    }
    pub fn scale(sx: f64, sy: f64) -> Self {
        Affine2 {
            m: [[sx, 0.0], [0.0, sy]],
            t: Vec2::ZERO,
        }
    }
    /// `self ∘ other`: apply `other` first, then `self`.
    pub fn then_from(self, other: Affine2) -> Affine2 {
        let a = self.m;
        let b = other.m;
        Affine2 {
            m: [
                [
                    a[0][0] * b[0][0] + a[0][1] * b[1][0],
                    a[0][0] * b[0][1] + a[0][1] * b[1][1],
                ],
                [
                    a[1][0] * b[0][0] + a[1][1] * b[1][0],
                    a[1][0] * b[0][1] + a[1][1] * b[1][1],
                ],
            ],
            t: self.apply(other.t),
        }
    }
    pub fn apply(&self, p: Vec2) -> Vec2 {
        Vec2::new(
            self.m[0][0] * p.x + self.m[0][1] * p.y + self.t.x,
            self.m[1][0] * p.x + self.m[1][1] * p.y + self.t.y,
        )
    }
    pub fn det(&self) -> f64 {
        self.m[0][0] * self.m[1][1] - self.m[0][1] * self.m[1][0]
    }
    /// Mean linear scale factor (sqrt of |det|): how lengths grow on average.
    pub fn mean_scale(&self) -> f64 {
        self.det().abs().sqrt()
    }
}

/// Signed area of a closed polygon (counter-clockwise positive), shoelace formula.
pub fn signed_area(poly: &[Vec2]) -> f64 {
    if poly.len() < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        s += a.cross(b);
    }
    0.5 * s
}

/// Centroid of a closed polygon; the vertex mean for degenerate ones.
pub fn centroid(poly: &[Vec2]) -> Vec2 {
    let a = signed_area(poly);
    if a.abs() < 1e-12 {
        let n = poly.len().max(1) as f64;
        let s = poly.iter().fold(Vec2::ZERO, |acc, p| acc + *p);
        return s * (1.0 / n);
    }
    let mut c = Vec2::ZERO;
    for i in 0..poly.len() {
        let p = poly[i];
        let q = poly[(i + 1) % poly.len()];
        let k = p.cross(q);
        c = c + (p + q) * k;
    }
    c * (1.0 / (6.0 * a))
}

/// Even-odd point-in-polygon test (the polygon is implicitly closed).
pub fn point_in_polygon(p: Vec2, poly: &[Vec2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let mut j = n - 1;
    for i in 0..n {
        let a = poly[i];
        let b = poly[j];
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from `p` to the segment `a`–`b`, and the parameter of the closest point.
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> (f64, f64) {
    let ab = b - a;
    let len2 = ab.dot(ab);
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.dist(a + ab * t), t)
}

/// Distance from `p` to the boundary of a closed polygon.
pub fn distance_to_polygon_boundary(p: Vec2, poly: &[Vec2]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| point_segment_distance(p, poly[i], poly[(i + 1) % n]).0)
        .fold(f64::INFINITY, f64::min)
}

/// Where two segments `p1–p2` and `q1–q2` meet.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum SegmentHit {
    /// They meet at one point: parameters along each segment and the point.
    Point { t: f64, u: f64, at: Vec2 },
    /// They are collinear and overlap over a length; `at` is a point of the overlap.
    Overlap { at: Vec2 },
}

/// Intersection of two closed segments, `None` when they do not meet.
pub fn segment_intersection(p1: Vec2, p2: Vec2, q1: Vec2, q2: Vec2) -> Option<SegmentHit> {
    let r = p2 - p1;
    let s = q2 - q1;
    let denom = r.cross(s);
    let qp = q1 - p1;
    let scale = (r.norm() * s.norm()).max(1e-300);
    if denom.abs() <= 1e-12 * scale {
        // Parallel: collinear overlap?
        if qp.cross(r).abs() > 1e-9 * r.norm().max(1e-300) {
            return None;
        }
        let rr = r.dot(r);
        if rr == 0.0 {
            return None;
        }
        let t0 = qp.dot(r) / rr;
        let t1 = t0 + s.dot(r) / rr;
        let (lo, hi) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
        let lo = lo.max(0.0);
        let hi = hi.min(1.0);
        if lo > hi {
            return None;
        }
        if (hi - lo) * rr.sqrt() < 1e-9 {
            let at = p1 + r * lo;
            return Some(SegmentHit::Point {
                t: lo,
                u: if s.dot(s) > 0.0 {
                    (at - q1).dot(s) / s.dot(s)
                } else {
                    0.0
                },
                at,
            });
        }
        return Some(SegmentHit::Overlap {
            at: p1 + r * (0.5 * (lo + hi)),
        });
    }
    let t = qp.cross(s) / denom;
    let u = qp.cross(r) / denom;
    if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
        Some(SegmentHit::Point {
            t,
            u,
            at: p1 + r * t,
        })
    } else {
        None
    }
}

/// Length of a polyline.
pub fn polyline_length(points: &[Vec2]) -> f64 {
    points.windows(2).map(|w| w[0].dist(w[1])).sum()
}

/// Axis-aligned bounding box `(min, max)` of a point set; `None` when empty.
pub fn bounding_box(points: impl IntoIterator<Item = Vec2>) -> Option<(Vec2, Vec2)> {
    let mut it = points.into_iter();
    let first = it.next()?;
    let mut lo = first;
    let mut hi = first;
    for p in it {
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    Some((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_area_and_orientation() {
        let sq = [
            Vec2::new(0.0, 0.0),
            Vec2::new(2.0, 0.0),
            Vec2::new(2.0, 3.0),
            Vec2::new(0.0, 3.0),
        ];
        assert_eq!(signed_area(&sq), 6.0);
        let mut rev = sq;
        rev.reverse();
        assert_eq!(signed_area(&rev), -6.0);
        assert!(point_in_polygon(Vec2::new(1.0, 1.0), &sq));
        assert!(!point_in_polygon(Vec2::new(3.0, 1.0), &sq));
        let c = centroid(&sq);
        assert!((c.x - 1.0).abs() < 1e-12 && (c.y - 1.5).abs() < 1e-12);
    }

    #[test]
    fn segments_cross_touch_and_overlap() {
        let o = Vec2::new(0.0, 0.0);
        let hit = segment_intersection(
            o,
            Vec2::new(2.0, 2.0),
            Vec2::new(0.0, 2.0),
            Vec2::new(2.0, 0.0),
        );
        match hit {
            Some(SegmentHit::Point { at, .. }) => assert!((at.x - 1.0).abs() < 1e-12),
            other => panic!("expected a crossing, got {other:?}"),
        }
        assert!(segment_intersection(
            o,
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0)
        )
        .is_none());
        assert!(matches!(
            segment_intersection(
                o,
                Vec2::new(2.0, 0.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(3.0, 0.0)
            ),
            Some(SegmentHit::Overlap { .. })
        ));
    }

    #[test]
    fn affine_composition_applies_right_first() {
        let t = Affine2::translation(Vec2::new(1.0, 0.0));
        let r = Affine2::rotation(std::f64::consts::FRAC_PI_2);
        // rotate then translate
        let p = t.then_from(r).apply(Vec2::new(1.0, 0.0));
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
    }
}
