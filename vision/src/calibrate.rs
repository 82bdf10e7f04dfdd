//! Camera calibration from a checkerboard (OpenCV's `findChessboardCornersSB` and
//! `calibrateCamera`). The board lies flat (on the table, or on the block's top face),
//! seen nearly square-on, so the focal length and principal point are taken as given and
//! the lens distortion (k1, k2) is what is measured — and, from where each view puts the
//! board, the camera's pose (extrinsics): its height over the board's plane and the tilt
//! of its optical axis (every view), and its roll (from the first view, whose board must
//! lie square to the machine's X axis, against the table's fence).

use crate::camera::{CameraModel, GrayImage};
use crate::optics::{Pinhole, Pose};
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
    /// The pinhole's height over the board's plane, mm (mean over the views), and how
    /// far the views' heights spread (max − min).
    pub height_mm: f64,
    pub height_spread_mm: f64,
    /// The camera's pose: tilts from every view (mean), roll from the first.
    pub pose: Pose,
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
    let (mut heights, mut poses) = (Vec::new(), Vec::new());
    for (r, t) in rvecs.iter().zip(tvecs.iter()) {
        let mut rot = Mat::default();
        calib3d::rodrigues(&r, &mut rot, &mut core::no_array())?;
        let m = |i: i32, j: i32| -> Result<f64, CalibrationError> { Ok(*rot.at_2d::<f64>(i, j)?) };
        let camera_from_board = nalgebra::Matrix3::new(
            m(0, 0)?,
            m(0, 1)?,
            m(0, 2)?,
            m(1, 0)?,
            m(1, 1)?,
            m(1, 2)?,
            m(2, 0)?,
            m(2, 1)?,
            m(2, 2)?,
        );
        let t = nalgebra::Vector3::new(*t.at::<f64>(0)?, *t.at::<f64>(1)?, *t.at::<f64>(2)?);
        // The board's plane is z = 0 in its own frame: the camera's distance to it.
        heights.push(camera_from_board.column(2).dot(&t).abs());
        poses.push(Pinhole::pose_from_board(&camera_from_board));
    }
    let n = heights.len().max(1) as f64;
    let height_mm = heights.iter().sum::<f64>() / n;
    let spread = heights.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - heights.iter().copied().fold(f64::INFINITY, f64::min);
    let pose = Pose {
        tilt_x_deg: poses.iter().map(|p| p.tilt_x_deg).sum::<f64>() / n,
        tilt_y_deg: poses.iter().map(|p| p.tilt_y_deg).sum::<f64>() / n,
        roll_deg: poses.first().map_or(0.0, |p| p.roll_deg),
    };
    Ok(Calibration {
        k1: *dist.at::<f64>(0)?,
        k2: *dist.at::<f64>(1)?,
        rms_px: rms,
        views: views.len(),
        height_mm,
        height_spread_mm: spread.max(0.0),
        pose,
    })
}
