//! The twin camera's 3-D scene: the block as walls of its height standing on the table,
//! seen in perspective through a pinhole ([`crate::optics`]) and lit by a ring light
//! round the lens or by a diffuse dome — a CPU ray caster.
//!
//! Each ideal pixel's ray meets the block's top face; where it lands on a wall's top edge
//! (the foil's cut edge, `thickness` wide) the pixel sees the edge, with coverage from the
//! distance to the wall's centre line (a one-pixel ramp, as the flat camera draws). Past
//! the top face the ray goes down into a cell: its track over the table runs from where
//! it crossed the top face to where it reaches the table, and the first wall that track
//! crosses is the face the camera sees, at the depth where it crossed; if it crosses
//! none the camera sees the table (the cell's bottom).
//!
//! Light (radiance relative to an edge on the optical axis under the ring light):
//! - ring light (a ring of LEDs round the lens): Lambert's cosine averaged round the
//!   ring and the inverse square of the distance, and the share of the ring's light that
//!   reaches depth d past the opposite wall, 1 − d·tan α / w for light coming down at
//!   tan α = ring radius / height into a cell w across; a vertical face is lit by the
//!   ring's far side at a grazing angle, so faces are darker than the cells' bottoms,
//!   which the ring lights through the opening;
//! - diffuse dome: the share of the sky a point sees — all of it from a top edge, from a
//!   face at depth d in a cell w across (1 − sin β)/2 with tan β = d/w, from the cell's
//!   bottom the sky through the opening.
//!
//! Aluminium's top edges glint (the rolled foil's cut edge reflects the light back), its
//! faces are darker; aramid (Nomex) is matte, edges and faces alike. Not modelled: light
//! bounced between walls, the depth of field (faces and the table below the focused top
//! face are as sharp as the edges), the glue fillet's shape below the top face.

use crate::camera::CameraModel;
pub use crate::lighting::{Light, Surface};
use crate::optics::{Pinhole, Pose};
use rayon::prelude::*;
use scenes::geom::Vec2;
use serde::{Deserialize, Serialize};

/// How the twin camera sees the block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Optics {
    /// An orthographic top view of flat bright bands (the walls' top edges only): the
    /// first twin camera, kept for comparison.
    #[default]
    Flat,
    /// The block as walls of its height in perspective from the camera's pose, lit.
    Perspective,
}

/// A surface's (top edge, face) reflectance under a light, relative to an aluminium
/// edge's glint.
fn reflectance(surface: Surface, light: Light) -> (f64, f64) {
    {
        match (surface, light) {
            (Surface::Aluminium, Light::Ring) => (1.0, 0.35),
            // The dome's glint off the edge is weaker than the ring's straight back.
            (Surface::Aluminium, Light::Diffuse) => (0.85, 0.35),
            (Surface::Aramid, _) => (0.6, 0.6),
        }
    }
}

/// The 3-D scene the perspective twin camera renders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scene {
    /// The block's height (the walls' height over the table), mm.
    pub wall_height_mm: f64,
    pub light: Light,
    pub surface: Surface,
    /// Reflectance of the table (the cells' bottoms).
    pub table: f64,
    /// The ring light's radius round the lens, mm.
    pub ring_radius_mm: f64,
    /// How the camera really sits on the head (what calibration should find).
    pub pose: Pose,
    /// The camera really is this much higher over the block's top face than the model
    /// says (a block thicker or thinner than its nominal height), mm.
    pub height_error_mm: f64,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            wall_height_mm: 40.0,
            light: Light::Ring,
            surface: Surface::Aluminium,
            table: 0.25,
            ring_radius_mm: 40.0,
            pose: Pose::default(),
            height_error_mm: 0.0,
        }
    }
}

/// What a pixel of the top face can hit: a wall's centre line `a`–`b` of half width
/// `half_mm` (a node's glue fillet is a zero-length one), drawn with `value`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Item {
    pub a: Vec2,
    pub b: Vec2,
    pub half_mm: f64,
    pub value: f32,
    /// A wall (has faces below the top); fillets only show at the top.
    pub wall: bool,
}

/// Items binned on a square grid over one frame's reach.
struct Bins {
    lo: Vec2,
    cell: f64,
    nx: usize,
    ny: usize,
    items: Vec<Vec<u32>>,
}

impl Bins {
    fn new(items: &[Item], lo: Vec2, hi: Vec2, cell: f64) -> Bins {
        let nx = (((hi.x - lo.x) / cell).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y) / cell).ceil() as usize).max(1);
        let mut bins = Bins {
            lo,
            cell,
            nx,
            ny,
            items: vec![Vec::new(); nx * ny],
        };
        for (i, it) in items.iter().enumerate() {
            let r = it.half_mm + 0.1;
            let (x0, y0) = bins.index(Vec2::new(it.a.x.min(it.b.x) - r, it.a.y.min(it.b.y) - r));
            let (x1, y1) = bins.index(Vec2::new(it.a.x.max(it.b.x) + r, it.a.y.max(it.b.y) + r));
            if x1 < 0 || y1 < 0 || x0 >= nx as i64 || y0 >= ny as i64 {
                continue;
            }
            for y in y0.max(0)..=y1.min(ny as i64 - 1) {
                for x in x0.max(0)..=x1.min(nx as i64 - 1) {
                    bins.items[y as usize * nx + x as usize].push(i as u32);
                }
            }
        }
        bins
    }

    fn index(&self, p: Vec2) -> (i64, i64) {
        (
            ((p.x - self.lo.x) / self.cell).floor() as i64,
            ((p.y - self.lo.y) / self.cell).floor() as i64,
        )
    }

    fn at(&self, x: i64, y: i64) -> &[u32] {
        if x < 0 || y < 0 || x >= self.nx as i64 || y >= self.ny as i64 {
            return &[];
        }
        &self.items[y as usize * self.nx + x as usize]
    }
}

/// The first crossing of the track `p`→`q` with the segment `a`–`b`: the track's
/// parameter (0..1).
fn crossing(p: Vec2, q: Vec2, a: Vec2, b: Vec2) -> Option<f64> {
    let r = q - p;
    let s = b - a;
    let den = r.x * s.y - r.y * s.x;
    if den.abs() < 1e-12 {
        return None;
    }
    let ap = a - p;
    let t = (ap.x * s.y - ap.y * s.x) / den;
    let u = (ap.x * r.y - ap.y * r.x) / den;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then_some(t)
}

/// The ideal image (radiance per ideal pixel, 1 = an aluminium edge on the axis under the
/// ring light) of the scene for a camera whose optical axis meets the top face at
/// `axis_at` (machine frame): `cell_mm` is how far across a cell is (for the dome's
/// light into it).
pub(crate) fn radiance(
    items: &[Item],
    model: &CameraModel,
    scene: &Scene,
    axis_at: Vec2,
    cell_mm: f64,
) -> Vec<f32> {
    let (w, h) = (model.width_px, model.height_px);
    let height = model.working_distance_mm() + scene.height_error_mm;
    let pin = Pinhole::new(model.centre_px(), model.focal_px, height, &scene.pose);
    let depth = scene.wall_height_mm.max(0.0);
    // The frame's reach on the top face and on the table (the ideal image reaches a
    // little past the frame's corners when the lens barrels): 10 % margin.
    let (mut lo, mut hi) = (
        Vec2::new(f64::INFINITY, f64::INFINITY),
        Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    let (mx, my) = (0.1 * w as f64, 0.1 * h as f64);
    for (x, y) in [
        (-mx, -my),
        (w as f64 + mx, -my),
        (-mx, h as f64 + my),
        (w as f64 + mx, h as f64 + my),
    ] {
        for z in [0.0, -depth] {
            if let Some(p) = pin.on_plane(axis_at, Vec2::new(x, y), z) {
                lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
                hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
            }
        }
    }
    if !(lo.x.is_finite() && hi.x.is_finite()) {
        return vec![0.0; w * h];
    }
    let margin = Vec2::new(1.0, 1.0);
    let bins = Bins::new(items, lo - margin, hi + margin, 1.0);
    let (top_r, face_r) = reflectance(scene.surface, scene.light);
    let ppm = model.focal_px / height;
    let under = pin.nadir(axis_at);
    let lens = nalgebra::Vector3::new(under.x, under.y, height);
    let ring = scene.ring_radius_mm.max(0.0);
    // The ring's light comes down at tan α = ring / height into a cell `cell_mm` across:
    // at depth d the opposite wall shades all but 1 − d·tan α / cell of it.
    let lit = |d: f64| (1.0 - d * ring / (height + d) / cell_mm).clamp(0.0, 1.0);
    let bottom = match scene.light {
        Light::Ring => scene.table * (height / (height + depth)).powi(2) * lit(depth),
        Light::Diffuse => {
            let half = 0.5 * cell_mm;
            scene.table * half / (half * half + depth * depth).sqrt()
        }
    };
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, slot) in row.iter_mut().enumerate() {
            let px = Vec2::new(x as f64, y as f64);
            let (Some(top), Some(floor)) = (
                pin.on_plane(axis_at, px, 0.0),
                pin.on_plane(axis_at, px, -depth),
            ) else {
                continue;
            };
            // The top face: the wall edges (and fillets) under this pixel.
            let (bx, by) = bins.index(top);
            let mut cover = 0f32;
            for &i in bins.at(bx, by) {
                let it = &items[i as usize];
                let (d, _) = scenes::geom::point_segment_distance(top, it.a, it.b);
                let c = (((it.half_mm - d) * ppm + 0.5).clamp(0.0, 1.0)) as f32 * it.value;
                cover = cover.max(c);
            }
            if cover >= 1.0 {
                *slot = top_r as f32;
                continue;
            }
            // Down into the cell: the first wall the ray's track crosses.
            let mut best: Option<(f64, usize)> = None;
            let track = floor - top;
            let steps = (track.norm() / bins.cell).ceil() as usize + 1;
            let (mut last_x, mut last_y) = (i64::MIN, i64::MIN);
            for k in 0..=steps {
                let t_here = k as f64 / steps as f64;
                if best.is_some_and(|(t, _)| t + 1.5 / steps as f64 <= t_here) {
                    break;
                }
                let (cx, cy) = bins.index(top + track * t_here);
                // Cells round the track's point (a track that cuts a bin's corner).
                for (ox, oy) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
                    let (gx, gy) = (cx + ox, cy + oy);
                    if (ox, oy) == (0, 0) && (gx, gy) == (last_x, last_y) {
                        continue;
                    }
                    for &i in bins.at(gx, gy) {
                        let it = &items[i as usize];
                        if !it.wall {
                            continue;
                        }
                        if let Some(t) = crossing(top, floor, it.a, it.b) {
                            if best.is_none_or(|(b, _)| t < b) {
                                best = Some((t, i as usize));
                            }
                        }
                    }
                }
                (last_x, last_y) = (cx, cy);
            }
            let below = match best {
                None => bottom,
                Some((t, i)) => {
                    let it = &items[i];
                    let at = top + track * t;
                    let d = depth * t;
                    let along = (it.b - it.a).normalized();
                    let mut normal = Vec2::new(-along.y, along.x);
                    if normal.dot(top - at) < 0.0 {
                        normal = normal * -1.0;
                    }
                    let light = match scene.light {
                        Light::Ring => {
                            let to_lens = lens - nalgebra::Vector3::new(at.x, at.y, -d);
                            let dist = to_lens.norm();
                            // Lambert's cosine averaged round the ring: the face sees the
                            // ring's points at p + R cos φ across its normal.
                            let p = (normal.x * to_lens.x + normal.y * to_lens.y).max(0.0);
                            let across = if p >= ring {
                                p
                            } else {
                                (p * (-p / ring).acos() + (ring * ring - p * p).sqrt())
                                    / std::f64::consts::PI
                            };
                            across / dist * (height / dist).powi(2) * lit(d)
                        }
                        Light::Diffuse => 0.5 * (1.0 - d / (d * d + cell_mm * cell_mm).sqrt()),
                    };
                    face_r * light
                }
            };
            *slot = cover * top_r as f32 + (1.0 - cover) * below as f32;
        }
    });
    out
}
