//! Camera calibration from a checkerboard (OpenCV's `findChessboardCornersSB` and
//! `calibrateCamera`). The board lies on the block's top face, seen square-on, so the
//! focal length and principal point are taken as given and the lens distortion (k1, k2)
//! is what is measured.

use super::camera::{CameraModel, GrayImage};
use opencv::calib3d;
use opencv::core::{self, Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("view {view}: no {cols} × {rows} checkerboard corners found (is the whole board in view, in focus and lit?)")]
    NoBoard { view: usize, cols: i32, rows: i32 },
    #[error("calibration needs at least 3 views, got {0}")]
    TooFew(usize),
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Calibration {
    pub k1: f64,
    pub k2: f64,
    /// Reprojection error, pixels (RMS).
    pub rms_px: f64,
    pub views: usize,
}

/// Calibrates from views of a board with `inner` corners (columns, rows) `square_mm`
/// apart. `guess` gives the image size, focal length and principal point.
pub fn calibrate(
    views: &[GrayImage],
    inner: (i32, i32),
    square_mm: f64,
    guess: &CameraModel,
) -> Result<Calibration, CalibrationError> {
    if views.len() < 3 {
        return Err(CalibrationError::TooFew(views.len()));
    }
    let pattern = Size::new(inner.0, inner.1);
    let mut object: Vector<Vector<Point3f>> = Vector::new();
    let mut image: Vector<Vector<Point2f>> = Vector::new();
    let board: Vector<Point3f> = (0..inner.1)
        .flat_map(|j| (0..inner.0).map(move |i| (i, j)))
        .map(|(i, j)| {
            Point3f::new(
                (i as f64 * square_mm) as f32,
                (j as f64 * square_mm) as f32,
                0.0,
            )
        })
        .collect();
    for (k, v) in views.iter().enumerate() {
        let m = Mat::new_rows_cols_with_data(v.height as i32, v.width as i32, &v.data)?;
        let mut corners: Vector<Point2f> = Vector::new();
        let found = calib3d::find_chessboard_corners_sb(&m, pattern, &mut corners, 0)?;
        if !found || corners.len() != (inner.0 * inner.1) as usize {
            return Err(CalibrationError::NoBoard {
                view: k,
                cols: inner.0,
                rows: inner.1,
            });
        }
        object.push(board.clone());
        image.push(corners);
    }
    let c = guess.centre_px();
    let mut k = Mat::from_slice_2d(&[
        [guess.focal_px, 0.0, c.x],
        [0.0, guess.focal_px, c.y],
        [0.0, 0.0, 1.0],
    ])?;
    let mut dist = Mat::zeros(1, 5, core::CV_64F)?.to_mat()?;
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let flags = calib3d::CALIB_USE_INTRINSIC_GUESS
        | calib3d::CALIB_FIX_FOCAL_LENGTH
        | calib3d::CALIB_FIX_PRINCIPAL_POINT
        | calib3d::CALIB_FIX_ASPECT_RATIO
        | calib3d::CALIB_ZERO_TANGENT_DIST
        | calib3d::CALIB_FIX_K3;
    let rms = calib3d::calibrate_camera(
        &object,
        &image,
        Size::new(guess.width_px as i32, guess.height_px as i32),
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        flags,
        TermCriteria::new(
            core::TermCriteria_COUNT + core::TermCriteria_EPS,
            200,
            1e-12,
        )?,
    )?;
    Ok(Calibration {
        k1: *dist.at::<f64>(0)?,
        k2: *dist.at::<f64>(1)?,
        rms_px: rms,
        views: views.len(),
    })
}
