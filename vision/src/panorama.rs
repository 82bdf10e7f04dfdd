//! The panorama of a scan: every frame, lens distortion removed, pasted where it was
//! taken (machine frame) at a reduced scale; and a picture of what was recognised drawn
//! over it (OpenCV drawing, PNG).

use crate::camera::{CameraModel, GrayImage};
use crate::map::ScanMap;
use crate::recognise::{undistort, VisionError};
use opencv::core::{self, Mat, Point, Rect, Scalar, Size};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use scenes::geom::Vec2;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum PanoramaError {
    #[error(transparent)]
    Vision(#[from] VisionError),
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("{path}: cannot write the picture (is the folder there, is it .png?)")]
    Write { path: String },
}

/// A grey panorama of `lo..hi` (machine frame), `px_per_mm` pixels a millimetre, row 0 at
/// `hi.y` (the picture's y runs down, the machine's up).
pub struct Panorama {
    pub lo: Vec2,
    pub hi: Vec2,
    pub px_per_mm: f64,
    image: Mat,
}

impl Panorama {
    pub fn new(lo: Vec2, hi: Vec2, px_per_mm: f64) -> Result<Panorama, PanoramaError> {
        let w = (((hi.x - lo.x) * px_per_mm).ceil() as i32).max(1);
        let h = (((hi.y - lo.y) * px_per_mm).ceil() as i32).max(1);
        let image = Mat::new_rows_cols_with_default(h, w, core::CV_8UC1, Scalar::all(0.0))?;
        Ok(Panorama {
            lo,
            hi,
            px_per_mm,
            image,
        })
    }

    /// Picture pixel of a machine position.
    pub fn px(&self, p: Vec2) -> Vec2 {
        Vec2::new(
            (p.x - self.lo.x) * self.px_per_mm,
            (self.hi.y - p.y) * self.px_per_mm,
        )
    }

    /// Pastes a frame taken with its centre at `centre` (machine frame).
    pub fn add(
        &mut self,
        image: &GrayImage,
        model: &CameraModel,
        centre: Vec2,
    ) -> Result<(), PanoramaError> {
        let ideal = undistort(image, model)?;
        let scale = self.px_per_mm / model.px_per_mm;
        let mut small = Mat::default();
        imgproc::resize(
            &ideal,
            &mut small,
            Size::new(0, 0),
            scale,
            scale,
            imgproc::INTER_AREA,
        )?;
        let corner = self.px(model.machine_from_ideal_px(centre, Vec2::ZERO));
        let (x0, y0) = (corner.x.round() as i32, corner.y.round() as i32);
        // The part of the frame inside the panorama.
        let (fw, fh) = (small.cols(), small.rows());
        let (pw, ph) = (self.image.cols(), self.image.rows());
        let (sx, sy) = ((-x0).max(0), (-y0).max(0));
        let (ex, ey) = (fw.min(pw - x0), fh.min(ph - y0));
        if ex <= sx || ey <= sy {
            return Ok(());
        }
        let src = Mat::roi(&small, Rect::new(sx, sy, ex - sx, ey - sy))?;
        let mut dst = Mat::roi_mut(
            &mut self.image,
            Rect::new(x0 + sx, y0 + sy, ex - sx, ey - sy),
        )?;
        src.copy_to(&mut dst)?;
        Ok(())
    }

    /// Writes the panorama with the scan drawn over it: single walls green, double walls
    /// blue, nodes red; `missed` walls (against a truth) magenta, `false_walls` orange.
    pub fn save_with(
        &self,
        map: &ScanMap,
        missed: &[(Vec2, Vec2)],
        false_walls: &[(Vec2, Vec2)],
        path: &Path,
    ) -> Result<(), PanoramaError> {
        let mut colour = Mat::default();
        imgproc::cvt_color_def(&self.image, &mut colour, imgproc::COLOR_GRAY2BGR)?;
        let pt = |p: Vec2| {
            let q = self.px(p);
            Point::new(q.x.round() as i32, q.y.round() as i32)
        };
        let thick = ((self.px_per_mm * 0.25).round() as i32).max(1);
        let line = |img: &mut Mat, a: Vec2, b: Vec2, c: Scalar, t: i32| {
            imgproc::line(img, pt(a), pt(b), c, t, imgproc::LINE_AA, 0)
        };
        for &(a, b, _, double) in &map.walls {
            let c = if double {
                Scalar::new(255.0, 120.0, 30.0, 0.0)
            } else {
                Scalar::new(60.0, 200.0, 60.0, 0.0)
            };
            line(&mut colour, map.nodes[a], map.nodes[b], c, thick)?;
        }
        for &(a, b) in missed {
            line(
                &mut colour,
                a,
                b,
                Scalar::new(255.0, 0.0, 255.0, 0.0),
                2 * thick,
            )?;
        }
        for &(a, b) in false_walls {
            line(
                &mut colour,
                a,
                b,
                Scalar::new(0.0, 140.0, 255.0, 0.0),
                2 * thick,
            )?;
        }
        let r = ((self.px_per_mm * 0.4).round() as i32).max(1);
        for p in &map.nodes {
            imgproc::circle(
                &mut colour,
                pt(*p),
                r,
                Scalar::new(40.0, 40.0, 230.0, 0.0),
                -1,
                imgproc::LINE_AA,
                0,
            )?;
        }
        let name = path.display().to_string();
        let ok = imgcodecs::imwrite(&name, &colour, &core::Vector::new()).unwrap_or(false);
        if !ok {
            return Err(PanoramaError::Write { path: name });
        }
        Ok(())
    }
}
