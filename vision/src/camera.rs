//! What a camera is and gives: the [`Camera`] trait, the grey frame and where it was
//! taken, the [`CameraModel`] (intrinsics, distortion, the calibrated pose), and frames
//! read from and written to picture files (OpenCV's imgcodecs). The cameras themselves:
//! the twin camera ([`crate::twin`]), a saved scan played back ([`crate::recorded`]), a
//! real one (the driver's, through OpenCV's videoio).
//!
//! Frames are grey (8-bit). A camera is described by its intrinsics: pixels per mm at the
//! block's top face, the principal point, and radial lens distortion (Brown, k1 and k2,
//! in normalised coordinates as OpenCV uses them). The image's x runs with the machine's X,
//! its y against the machine's Y (image rows go down), when the head is at A = 0.

use crate::optics::{Pinhole, Pose};
use scenes::geom::Vec2;
use serde::{Deserialize, Serialize};

/// An 8-bit grey image, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct GrayImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl GrayImage {
    pub fn new(width: usize, height: usize, value: u8) -> Self {
        GrayImage {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// Mean and standard deviation of the grey levels.
    pub fn mean_sd(&self) -> (f64, f64) {
        let n = self.data.len().max(1) as f64;
        let mean = self.data.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = self
            .data
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        (mean, var.sqrt())
    }
}

/// Bilinear sample of a row-major `w` × `h` image at `p` (pixels); 0 outside.
pub fn bilinear<T: Copy + Into<f64>>(data: &[T], w: usize, h: usize, p: Vec2) -> f64 {
    let (x, y) = (p.x.floor(), p.y.floor());
    if !(x >= 0.0 && y >= 0.0 && x < (w as f64 - 1.0) && y < (h as f64 - 1.0)) {
        return 0.0;
    }
    let (fx, fy) = (p.x - x, p.y - y);
    let (x, y) = (x as usize, y as usize);
    let v = |xx: usize, yy: usize| -> f64 { data[yy * w + xx].into() };
    v(x, y) * (1.0 - fx) * (1.0 - fy)
        + v(x + 1, y) * fx * (1.0 - fy)
        + v(x, y + 1) * (1.0 - fx) * fy
        + v(x + 1, y + 1) * fx * fy
}

/// Camera intrinsics and the camera's place on the head.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraModel {
    pub width_px: usize,
    pub height_px: usize,
    /// Scale at the block's top face.
    pub px_per_mm: f64,
    /// Radial distortion (normalised by the focal length in pixels).
    pub k1: f64,
    pub k2: f64,
    /// Focal length in pixels: the normalisation of the distortion and, for a camera in
    /// perspective, the pinhole's (its height over the top face is `focal_px /
    /// px_per_mm`, [`Self::working_distance_mm`]).
    pub focal_px: f64,
    /// How the camera sits on the head (extrinsics, from `calibrate`): zero looks
    /// straight down with the image's x along X.
    pub pose: Pose,
    /// How much larger the recognised walls appear than `px_per_mm` says (dimensionless;
    /// 0: not measured), as a scan large enough to measure it found it from the
    /// machine's moves ([`crate::registration::Registration::scale`]; `honeycut scan
    /// --save-camera`). In perspective the faces beside the walls' top edges lean them out
    /// from the camera's axis. A scan too small to measure its own takes this one.
    pub walls_scale: f64,
}

impl Default for CameraModel {
    fn default() -> Self {
        CameraModel {
            width_px: 1280,
            height_px: 960,
            px_per_mm: 20.0,
            k1: -0.05,
            k2: 0.01,
            focal_px: 1600.0,
            pose: Pose::default(),
            walls_scale: 0.0,
        }
    }
}

impl CameraModel {
    pub fn centre_px(&self) -> Vec2 {
        Vec2::new(
            0.5 * (self.width_px as f64 - 1.0),
            0.5 * (self.height_px as f64 - 1.0),
        )
    }

    /// Field of view at the block, mm.
    pub fn view_mm(&self) -> Vec2 {
        Vec2::new(
            self.width_px as f64 / self.px_per_mm,
            self.height_px as f64 / self.px_per_mm,
        )
    }

    /// Where an ideal (undistorted) pixel appears in the image.
    pub fn distort(&self, ideal: Vec2) -> Vec2 {
        let c = self.centre_px();
        let (x, y) = (
            (ideal.x - c.x) / self.focal_px,
            (ideal.y - c.y) / self.focal_px,
        );
        let r2 = x * x + y * y;
        let s = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        Vec2::new(c.x + x * s * self.focal_px, c.y + y * s * self.focal_px)
    }

    /// The ideal pixel seen at image pixel `seen` (the inverse of [`Self::distort`], by
    /// fixed-point iteration).
    pub fn undistort(&self, seen: Vec2) -> Vec2 {
        let c = self.centre_px();
        let (xd, yd) = (
            (seen.x - c.x) / self.focal_px,
            (seen.y - c.y) / self.focal_px,
        );
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let s = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
            x = xd / s;
            y = yd / s;
        }
        Vec2::new(c.x + x * self.focal_px, c.y + y * self.focal_px)
    }

    /// The default sensor (1280 × 960 pixels of `pixel_um`) behind a lens of `focal_mm`,
    /// at the default scale on the top face, its distortion moving each pixel as the
    /// default camera's does: a camera to render in perspective.
    pub fn on_lens(focal_mm: f64, pixel_um: f64) -> CameraModel {
        let d = CameraModel::default();
        let focal_px = focal_mm * 1000.0 / pixel_um;
        let s = (focal_px / d.focal_px).powi(2);
        CameraModel {
            focal_px,
            k1: d.k1 * s,
            k2: d.k2 * s * s,
            ..d
        }
    }

    /// The pinhole's height over the block's top face, mm.
    pub fn working_distance_mm(&self) -> f64 {
        self.focal_px / self.px_per_mm
    }

    /// The camera as a pinhole at its pose.
    pub fn pinhole(&self) -> Pinhole {
        Pinhole::new(
            self.centre_px(),
            self.focal_px,
            self.working_distance_mm(),
            &self.pose,
        )
    }

    /// Machine position on the block's top face of an ideal pixel, for a frame whose
    /// optical axis meets the top face at `centre_in_machine`.
    pub fn machine_from_ideal_px(&self, centre_in_machine: Vec2, px: Vec2) -> Vec2 {
        if !self.pose.is_straight() {
            if let Some(p) = self.pinhole().on_plane(centre_in_machine, px, 0.0) {
                return p;
            }
        }
        let c = self.centre_px();
        centre_in_machine
            + Vec2::new(
                (px.x - c.x) / self.px_per_mm,
                -(px.y - c.y) / self.px_per_mm,
            )
    }

    /// Ideal pixel of a machine position.
    pub fn ideal_px_from_machine(&self, centre_in_machine: Vec2, p: Vec2) -> Vec2 {
        if !self.pose.is_straight() {
            if let Some(px) = self.pinhole().project(centre_in_machine, p, 0.0) {
                return px;
            }
        }
        let c = self.centre_px();
        let d = p - centre_in_machine;
        Vec2::new(c.x + d.x * self.px_per_mm, c.y - d.y * self.px_per_mm)
    }
}

/// One frame and where it was taken.
#[derive(Clone, Debug)]
pub struct Frame {
    pub image: GrayImage,
    /// The camera's optical axis on the block's top face, machine frame, mm.
    pub centre_in_machine: Vec2,
}

#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("cannot open camera {device}: {why}")]
    Open { device: String, why: String },
    #[error("camera {device}: {why}")]
    Read { device: String, why: String },
    #[error("camera {device}: the frame is blank (grey levels {mean:.0} ± {sd:.1}): lens cap on, light off, or the camera is not looking at the block")]
    Blank { device: String, mean: f64, sd: f64 },
}

/// A camera on the head.
pub trait Camera {
    fn model(&self) -> &CameraModel;
    /// Grabs a frame with the camera's optical axis at `centre_in_machine`.
    fn grab(&mut self, centre_in_machine: Vec2) -> Result<Frame, CameraError>;
}

impl GrayImage {
    /// Writes the frame as a picture (the format from the name's extension: .png, .jpg, …).
    pub fn save(&self, path: &std::path::Path) -> Result<(), CameraError> {
        let name = path.display().to_string();
        let err = |why: String| CameraError::Read {
            device: name.clone(),
            why,
        };
        let m = opencv::core::Mat::new_rows_cols_with_data(
            self.height as i32,
            self.width as i32,
            &self.data,
        )
        .map_err(|e| err(e.to_string()))?;
        match opencv::imgcodecs::imwrite(&name, &m, &opencv::core::Vector::new()) {
            Ok(true) => Ok(()),
            Ok(false) => Err(err(
                "cannot write a picture there (folder, extension?)".into()
            )),
            Err(e) => Err(err(e.to_string())),
        }
    }
}

/// Reads a picture (PNG, JPEG, … anything OpenCV's imgcodecs reads) as a grey frame.
pub fn read_image(path: &std::path::Path) -> Result<GrayImage, CameraError> {
    use opencv::prelude::*;
    let name = path.display().to_string();
    let err = |why: String| CameraError::Read {
        device: name.clone(),
        why,
    };
    if !path.is_file() {
        return Err(err("no such file".into()));
    }
    let m = opencv::imgcodecs::imread(&name, opencv::imgcodecs::IMREAD_GRAYSCALE)
        .map_err(|e| err(e.to_string()))?;
    if m.empty() {
        return Err(err(
            "not a picture OpenCV can read (PNG, JPEG, TIFF, …)".into()
        ));
    }
    let data = m.data_bytes().map_err(|e| err(e.to_string()))?.to_vec();
    Ok(GrayImage {
        width: m.cols() as usize,
        height: m.rows() as usize,
        data,
    })
}

/// Refuses blank frames (a lens cap, no light).
pub fn check_frame(image: &GrayImage, device: &str) -> Result<(), CameraError> {
    let (mean, sd) = image.mean_sd();
    if sd < 2.0 {
        return Err(CameraError::Blank {
            device: device.to_string(),
            mean,
            sd,
        });
    }
    Ok(())
}
