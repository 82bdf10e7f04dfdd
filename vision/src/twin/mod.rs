//! The twin camera: renders what a real camera on the head sees of a block map — flat
//! bright bands (the walls' top edges, orthographic), or the block's walls in perspective,
//! lit, through the 3-D scene of [`scene`] — with the lens's distortion, blur, sensor
//! noise, vignetting and uneven light, and faults on request (a lens cap, frames out of
//! focus, the machine's positioning error).

pub mod scene;

use crate::camera::{bilinear, check_frame, Camera, CameraError, CameraModel, Frame, GrayImage};
use crate::optics::Pinhole;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scene::{Item, Optics, Scene};
use scenes::geom::Vec2;
use scenes::Block;
use serde::{Deserialize, Serialize};

/// What the twin camera adds to the ideal picture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Imaging {
    /// Grey level of the cell bottoms and of the wall tops (in perspective: of a top edge
    /// on the optical axis under the ring light, the scene's light doing the rest).
    pub background: f64,
    pub wall: f64,
    /// Glue fillet radius at nodes, mm (0: none).
    pub fillet_mm: f64,
    /// Gaussian blur, pixels (the lens and focus).
    pub blur_px: f64,
    /// Sensor noise, grey levels (standard deviation).
    pub noise: f64,
    /// Brightness at the corners relative to the centre (vignetting), 0..1.
    pub vignetting: f64,
    /// Uneven light: brightness change across the frame along X, relative.
    pub light_gradient: f64,
    pub seed: u64,
    /// Flat bands (the top edges, orthographic) or the walls in perspective ([`Scene`]).
    pub optics: Optics,
    /// What the perspective camera sees: the walls' height, the light, the foil, the
    /// camera's true pose. Unused by the flat camera.
    pub scene: Scene,
}

impl Default for Imaging {
    fn default() -> Self {
        Imaging {
            background: 35.0,
            wall: 220.0,
            fillet_mm: 0.25,
            blur_px: 0.8,
            noise: 4.0,
            vignetting: 0.25,
            light_gradient: 0.15,
            seed: 1,
            optics: Optics::Flat,
            scene: Scene::default(),
        }
    }
}

/// The twin camera: renders a block map (in the machine frame through `block_origin_mm`).
pub struct TwinCamera {
    pub model: CameraModel,
    pub imaging: Imaging,
    block: Block,
    origin: Vec2,
    /// Wall segments (machine frame) with their thickness, on a 10 mm grid.
    grid: std::collections::HashMap<(i64, i64), Vec<usize>>,
    segments: Vec<(Vec2, Vec2, f64)>,
    frames: u64,
    /// Faults: frames from this number on are blank (a lens cap).
    pub blank_after: Option<u64>,
    /// Frames (numbered from 1 in the order grabbed) taken out of focus, with this blur
    /// in pixels instead of the imaging's: a test of out-of-focus detection.
    pub defocused: Vec<(u64, f64)>,
    /// The machine's positioning error at each frame (standard deviation per axis, mm,
    /// seeded): the frame is taken that far from where it was commanded.
    pub position_error_mm: f64,
    /// Where each frame was really taken (machine frame), in the order grabbed.
    pub taken_at: Vec<Vec2>,
    /// For each image pixel, the ideal pixel it sees (the lens, computed once).
    lens_map: Vec<Vec2>,
    /// What the perspective camera can see (machine frame), and how far across a cell
    /// is (median wall × √3, for the dome's light into the cells).
    items: Vec<Item>,
    cell_mm: f64,
}

const GRID_MM: f64 = 10.0;

impl TwinCamera {
    pub fn new(block: &Block, block_origin_mm: Vec2, model: CameraModel, imaging: Imaging) -> Self {
        let mut segments = Vec::new();
        for w in &block.walls {
            for s in w.points.windows(2) {
                segments.push((
                    s[0] + block_origin_mm,
                    s[1] + block_origin_mm,
                    w.thickness_mm,
                ));
            }
        }
        let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
        for (i, (a, b, _)) in segments.iter().enumerate() {
            let (lo, hi) = (
                Vec2::new(a.x.min(b.x), a.y.min(b.y)),
                Vec2::new(a.x.max(b.x), a.y.max(b.y)),
            );
            for gx in (lo.x / GRID_MM).floor() as i64..=(hi.x / GRID_MM).floor() as i64 {
                for gy in (lo.y / GRID_MM).floor() as i64..=(hi.y / GRID_MM).floor() as i64 {
                    grid.entry((gx, gy)).or_default().push(i);
                }
            }
        }
        let mut items: Vec<Item> = segments
            .iter()
            .map(|&(a, b, t)| Item {
                a,
                b,
                half_mm: 0.5 * t,
                value: 1.0,
                wall: true,
            })
            .collect();
        if imaging.fillet_mm > 0.0 {
            items.extend(block.nodes.iter().map(|p| Item {
                a: *p + block_origin_mm,
                b: *p + block_origin_mm,
                half_mm: imaging.fillet_mm,
                value: 0.8,
                wall: false,
            }));
        }
        let mut lengths: Vec<f64> = block
            .walls
            .iter()
            .map(|w| block.nodes[w.a].dist(block.nodes[w.b]))
            .filter(|l| *l > 0.0)
            .collect();
        lengths.sort_by(f64::total_cmp);
        let cell_mm = lengths
            .get(lengths.len() / 2)
            .map_or(10.0, |l| l * 3f64.sqrt());
        TwinCamera {
            items,
            cell_mm,
            imaging,
            block: block.clone(),
            origin: block_origin_mm,
            grid,
            segments,
            frames: 0,
            blank_after: None,
            defocused: Vec::new(),
            position_error_mm: 0.0,
            taken_at: Vec::new(),
            lens_map: (0..model.height_px)
                .flat_map(|y| (0..model.width_px).map(move |x| (x, y)))
                .map(|(x, y)| model.undistort(Vec2::new(x as f64, y as f64)))
                .collect(),
            model,
        }
    }

    /// The ideal picture (no distortion, blur, noise or light effects): coverage 0..1.
    fn coverage(&self, centre: Vec2) -> Vec<f32> {
        let m = &self.model;
        let (w, h) = (m.width_px, m.height_px);
        let mut cov = vec![0f32; w * h];
        // The ideal image seen through the lens reaches a little beyond the frame's
        // corners when k1 < 0; render a margin.
        let half = m.view_mm() * 0.6;
        let (lo, hi) = (centre - half, centre + half);
        let mut seen = std::collections::BTreeSet::new();
        for gx in (lo.x / GRID_MM).floor() as i64..=(hi.x / GRID_MM).floor() as i64 {
            for gy in (lo.y / GRID_MM).floor() as i64..=(hi.y / GRID_MM).floor() as i64 {
                if let Some(v) = self.grid.get(&(gx, gy)) {
                    seen.extend(v.iter().copied());
                }
            }
        }
        let ppm = m.px_per_mm;
        let mut stamp = |a: Vec2, b: Vec2, half_t: f64, value: f32| {
            let (pa, pb) = (
                m.ideal_px_from_machine(centre, a),
                m.ideal_px_from_machine(centre, b),
            );
            let r = half_t * ppm + 1.5;
            let x0 = (pa.x.min(pb.x) - r).floor().max(0.0) as usize;
            let x1 = (pa.x.max(pb.x) + r).ceil().min(w as f64 - 1.0);
            let y0 = (pa.y.min(pb.y) - r).floor().max(0.0) as usize;
            let y1 = (pa.y.max(pb.y) + r).ceil().min(h as f64 - 1.0);
            if x1 < 0.0 || y1 < 0.0 {
                return;
            }
            for y in y0..=y1 as usize {
                for x in x0..=x1 as usize {
                    let p = Vec2::new(x as f64, y as f64);
                    let (d, _) = scenes::geom::point_segment_distance(p, pa, pb);
                    // Area coverage of a pixel by an edge at distance d (a 1-pixel ramp).
                    let c = (half_t * ppm - d + 0.5).clamp(0.0, 1.0) as f32 * value;
                    let slot = &mut cov[y * w + x];
                    if c > *slot {
                        *slot = c;
                    }
                }
            }
        };
        for &i in &seen {
            let (a, b, t) = self.segments[i];
            stamp(a, b, 0.5 * t, 1.0);
        }
        if self.imaging.fillet_mm > 0.0 {
            for p in &self.block.nodes {
                let q = *p + self.origin;
                if (q.x - centre.x).abs() < half.x && (q.y - centre.y).abs() < half.y {
                    stamp(q, q, self.imaging.fillet_mm, 0.8);
                }
            }
        }
        cov
    }

    /// Renders the frame centred on `centre` (machine frame).
    pub fn render(&self, centre: Vec2, frame_no: u64) -> GrayImage {
        match self.imaging.optics {
            Optics::Flat => self.finish(&self.coverage(centre), frame_no, self.imaging.background),
            Optics::Perspective => {
                let seen = crate::twin::scene::radiance(
                    &self.items,
                    &self.model,
                    &self.imaging.scene,
                    centre,
                    self.cell_mm,
                );
                self.finish(&seen, frame_no, 0.0)
            }
        }
    }

    /// A twin camera looking at no block: for what is rendered on purpose (a
    /// checkerboard for calibration).
    pub fn without_block(model: CameraModel, imaging: Imaging) -> Self {
        let outline = vec![Vec2::ZERO, Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0)];
        TwinCamera::new(&Block::empty(outline), Vec2::ZERO, model, imaging)
    }

    /// A checkerboard of `cols` × `rows` squares of `square_mm` lying on the plane `z_mm`
    /// (the block's top face is 0, the table −height), its corner at `corner_mm` from
    /// where the optical axis meets the top face, turned by `angle_deg`, as this camera
    /// sees it (for calibration; the perspective camera from its true pose).
    #[allow(clippy::too_many_arguments)]
    pub fn render_checkerboard(
        &self,
        cols: usize,
        rows: usize,
        square_mm: f64,
        corner_mm: Vec2,
        angle_deg: f64,
        z_mm: f64,
        frame_no: u64,
    ) -> GrayImage {
        let m = &self.model;
        let (w, h) = (m.width_px, m.height_px);
        let c = m.centre_px();
        let rot = -angle_deg.to_radians();
        let scene = &self.imaging.scene;
        let pin = Pinhole::new(
            c,
            m.focal_px,
            m.working_distance_mm() + scene.height_error_mm,
            &scene.pose,
        );
        let perspective = self.imaging.optics == Optics::Perspective;
        let mut cov = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                // 3 × 3 samples a pixel.
                let mut acc = 0.0;
                for sy in 0..3 {
                    for sx in 0..3 {
                        let px = Vec2::new(
                            x as f64 + (sx as f64 - 1.0) / 3.0,
                            y as f64 + (sy as f64 - 1.0) / 3.0,
                        );
                        let mm = if perspective {
                            match pin.on_plane(Vec2::ZERO, px, z_mm) {
                                Some(p) => p,
                                None => continue,
                            }
                        } else {
                            Vec2::new((px.x - c.x) / m.px_per_mm, -(px.y - c.y) / m.px_per_mm)
                        };
                        let b = (mm - corner_mm).rotated(rot) * (1.0 / square_mm);
                        let (i, j) = (b.x.floor(), b.y.floor());
                        let inside = i >= 0.0 && j >= 0.0 && i < cols as f64 && j < rows as f64;
                        acc += if !inside {
                            0.5
                        } else if (i as i64 + j as i64) % 2 == 0 {
                            1.0
                        } else {
                            0.0
                        };
                    }
                }
                cov[y * w + x] = acc / 9.0;
            }
        }
        self.finish(&cov, frame_no, self.imaging.background)
    }

    /// The lens, blur, light and noise applied to an ideal picture (0..1: from `black`
    /// to the imaging's wall grey).
    fn finish(&self, cov: &[f32], frame_no: u64, black: f64) -> GrayImage {
        let m = &self.model;
        let im = &self.imaging;
        let (w, h) = (m.width_px, m.height_px);
        // Seen through the lens: each image pixel looks at an ideal one.
        let img: Vec<f32> = self
            .lens_map
            .iter()
            .map(|&p| bilinear(cov, w, h, p) as f32)
            .collect();
        let sigma = self
            .defocused
            .iter()
            .find(|d| d.0 == frame_no)
            .map_or(im.blur_px, |d| d.1);
        let img = blur(&img, w, h, sigma);
        let mut rng =
            ChaCha8Rng::seed_from_u64(im.seed ^ frame_no.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let c = m.centre_px();
        let rmax = c.norm();
        let mut out = GrayImage::new(w, h, 0);
        // Box–Muller noise: each pair of uniforms gives two independent normals.
        let mut spare: Option<f64> = None;
        let mut normal = || {
            if let Some(n) = spare.take() {
                return n;
            }
            let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random());
            let (sin, cos) = (std::f64::consts::TAU * u2).sin_cos();
            let rad = (-2.0 * u1.ln()).sqrt();
            spare = Some(rad * sin);
            rad * cos
        };
        for y in 0..h {
            for x in 0..w {
                let r = Vec2::new(x as f64, y as f64).dist(c) / rmax;
                let light = (1.0 - im.vignetting * r * r)
                    * (1.0 + im.light_gradient * ((x as f64 / w as f64) - 0.5));
                let v = black + (im.wall - black) * f64::from(img[y * w + x]);
                out.data[y * w + x] =
                    (v * light + im.noise * normal()).round().clamp(0.0, 255.0) as u8;
            }
        }
        out
    }
}

/// Separable Gaussian blur (sigma in pixels; 0: none).
fn blur(src: &[f32], w: usize, h: usize, sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return src.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let sum: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / sum).collect();
    // Along rows (each row padded with its edge values), then along columns (whole rows
    // at a time, so the inner loops run over contiguous memory).
    let mut rows = vec![0f32; w * h];
    let mut padded = vec![0f32; w + 2 * r as usize];
    for y in 0..h {
        let line = &src[y * w..(y + 1) * w];
        for (i, slot) in padded.iter_mut().enumerate() {
            *slot = line[(i as isize - r).clamp(0, w as isize - 1) as usize];
        }
        for (x, out) in rows[y * w..(y + 1) * w].iter_mut().enumerate() {
            *out = k.iter().zip(&padded[x..]).map(|(kv, v)| kv * v).sum();
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        let row = &mut out[y * w..(y + 1) * w];
        for (j, kv) in k.iter().enumerate() {
            let sy = (y as isize + j as isize - r).clamp(0, h as isize - 1) as usize;
            for (o, v) in row.iter_mut().zip(&rows[sy * w..(sy + 1) * w]) {
                *o += kv * v;
            }
        }
    }
    out
}

impl Camera for TwinCamera {
    fn model(&self) -> &CameraModel {
        &self.model
    }

    fn grab(&mut self, centre_in_machine: Vec2) -> Result<Frame, CameraError> {
        self.frames += 1;
        let mut actual = centre_in_machine;
        if self.position_error_mm > 0.0 {
            let mut rng = ChaCha8Rng::seed_from_u64(
                self.imaging.seed
                    ^ 0x005e_ed0f_e770
                    ^ self.frames.wrapping_mul(0x2545_F491_4F6C_DD1D),
            );
            let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random());
            let (sin, cos) = (std::f64::consts::TAU * u2).sin_cos();
            let r = (-2.0 * u1.ln()).sqrt() * self.position_error_mm;
            actual = actual + Vec2::new(r * cos, r * sin);
        }
        self.taken_at.push(actual);
        let image = if self.blank_after.is_some_and(|n| self.frames > n) {
            GrayImage::new(self.model.width_px, self.model.height_px, 3)
        } else {
            self.render(actual, self.frames)
        };
        check_frame(&image, "twin")?;
        Ok(Frame {
            image,
            centre_in_machine,
        })
    }
}
