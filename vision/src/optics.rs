//! The camera as a pinhole over the block: its pose (height over the block's top face,
//! tilt of the optical axis, roll about it) and the mapping between ideal (undistorted)
//! pixels and points on a horizontal plane.
//!
//! Frames: the machine frame with z up and z = 0 at the block's top face (the table at
//! z = −block height). The camera's own frame has x along the image's columns, y along
//! its rows (down the image) and z along the optical axis (down). Looking straight down
//! with no roll, the image's x runs with the machine's X and its y against Y.
//!
//! A pinhole looking straight down sees a horizontal plane as an exact similarity, so the
//! flat camera's mapping (`px_per_mm` at the top face) is the pinhole's at zero pose; a
//! tilt makes it a homography, which is why the pose is calibrated (extrinsics).

use nalgebra::{Matrix3, Rotation3, Vector3};
use scenes::geom::Vec2;

/// How the camera sits on the head, degrees: the optical axis tilted toward +X and +Y,
/// and the image turned about the axis (counter-clockwise seen from above).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Pose {
    pub tilt_x_deg: f64,
    pub tilt_y_deg: f64,
    pub roll_deg: f64,
}

impl Pose {
    pub fn is_straight(&self) -> bool {
        self.tilt_x_deg == 0.0 && self.tilt_y_deg == 0.0 && self.roll_deg == 0.0
    }

    /// The rotation from the nominal camera (straight down) to this one, machine frame:
    /// the roll about the camera's own axis, then the tilts (about −Y for X, about X
    /// for Y), so the tilts say where the optical axis leans in the machine's axes.
    fn turn(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::y_axis(), -self.tilt_x_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), self.tilt_y_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::z_axis(), self.roll_deg.to_radians())
    }

    /// The pose of a camera whose rotation from the nominal one is `turn` (the inverse
    /// of [`Self::turn`] for angles below 90°).
    pub fn from_turn(turn: &Matrix3<f64>) -> Pose {
        // turn = Ry(−tx) · Rx(ty) · Rz(r): its third column is (cos ty sin(−tx), −sin ty,
        // cos ty cos tx), its second row (cos ty sin r, cos ty cos r, −sin ty).
        let ty = (-turn[(1, 2)]).clamp(-1.0, 1.0).asin();
        let tx = -turn[(0, 2)].atan2(turn[(2, 2)]);
        let r = turn[(1, 0)].atan2(turn[(1, 1)]);
        Pose {
            tilt_x_deg: tx.to_degrees(),
            tilt_y_deg: ty.to_degrees(),
            roll_deg: r.to_degrees(),
        }
    }
}

/// The nominal camera's axes in the machine frame (columns): x → X, y → −Y, z → −Z.
fn nominal() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
}

/// A pinhole camera over the block, placed by where its optical axis meets the block's
/// top face (a frame's centre, as the camera's offset on the head is calibrated): a tilt
/// then changes only how the view is drawn out (keystone), not where it is.
#[derive(Clone, Debug)]
pub struct Pinhole {
    /// Principal point and focal length, pixels.
    pub centre_px: Vec2,
    pub focal_px: f64,
    /// The pinhole's height over the block's top face, mm.
    pub height_mm: f64,
    /// Machine from camera.
    machine_from_camera: Matrix3<f64>,
    /// Where the optical axis meets the top face from straight under the pinhole.
    axis_offset: Vec2,
}

impl Pinhole {
    pub fn new(centre_px: Vec2, focal_px: f64, height_mm: f64, pose: &Pose) -> Pinhole {
        let machine_from_camera = pose.turn().matrix() * nominal();
        let axis = machine_from_camera * Vector3::z();
        let s = if axis.z < 0.0 {
            -height_mm / axis.z
        } else {
            0.0
        };
        Pinhole {
            centre_px,
            focal_px,
            height_mm,
            machine_from_camera,
            axis_offset: Vec2::new(s * axis.x, s * axis.y),
        }
    }

    /// The direction of the ray through an ideal pixel, machine frame (not unit length).
    pub fn ray(&self, px: Vec2) -> Vector3<f64> {
        self.machine_from_camera
            * Vector3::new(
                (px.x - self.centre_px.x) / self.focal_px,
                (px.y - self.centre_px.y) / self.focal_px,
                1.0,
            )
    }

    /// Where the ray through an ideal pixel meets the plane z = `z_mm`, for a camera whose
    /// optical axis meets the top face at `axis_at` (machine frame, mm); `None` if it
    /// never does (looking up).
    pub fn on_plane(&self, axis_at: Vec2, px: Vec2, z_mm: f64) -> Option<Vec2> {
        let nadir = self.nadir(axis_at);
        let d = self.ray(px);
        if d.z >= 0.0 {
            return None;
        }
        let s = (z_mm - self.height_mm) / d.z;
        Some(Vec2::new(nadir.x + s * d.x, nadir.y + s * d.y))
    }

    /// The point of the top face straight under the pinhole, for a camera whose optical
    /// axis meets the top face at `axis_at`.
    pub fn nadir(&self, axis_at: Vec2) -> Vec2 {
        axis_at - self.axis_offset
    }

    /// The ideal pixel that sees the point (`p`, z), for a camera whose optical axis
    /// meets the top face at `axis_at`; `None` behind the camera.
    pub fn project(&self, axis_at: Vec2, p: Vec2, z_mm: f64) -> Option<Vec2> {
        let nadir = self.nadir(axis_at);
        let q = self.machine_from_camera.transpose()
            * Vector3::new(p.x - nadir.x, p.y - nadir.y, z_mm - self.height_mm);
        if q.z <= 1e-9 {
            return None;
        }
        Some(Vec2::new(
            self.centre_px.x + self.focal_px * q.x / q.z,
            self.centre_px.y + self.focal_px * q.y / q.z,
        ))
    }

    /// The pose of a camera that sees a board lying flat on a horizontal plane with the
    /// rotation `camera_from_board` (OpenCV's rotation of a view), the board's first axis
    /// along the machine's X or Y (either sign: the corner order a detector picks is
    /// arbitrary, and the roll is folded into ±45°).
    pub fn pose_from_board(camera_from_board: &Matrix3<f64>) -> Pose {
        // The plane's normal and the board's axis in the camera's frame.
        let mut up = camera_from_board.column(2).into_owned();
        // The normal that points at the camera (the camera looks along +z).
        if up.z > 0.0 {
            up = -up;
        }
        let axis = camera_from_board.column(0).into_owned();
        // In the nominal camera's machine-aligned frame: nominal · v.
        let n = nominal();
        let up_t = n * up;
        let along = n * axis;
        let across = up_t.cross(&along);
        // Of ±axis and ±(up × axis), the one nearest the machine's X.
        let x = [along, -along, across, -across]
            .into_iter()
            .max_by(|a, b| a.x.total_cmp(&b.x))
            .unwrap_or(along);
        let x = (x - up_t * x.dot(&up_t)).normalize();
        let y = up_t.cross(&x);
        // The rows of turn are the machine axes seen in the turned camera's nominal
        // frame: turnᵀ = [x y up].
        let turn_t = Matrix3::from_columns(&[x, y, up_t]);
        Pose::from_turn(&turn_t.transpose())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_pinhole_is_the_flat_cameras_similarity_and_a_turned_one_round_trips() {
        let c = Vec2::new(639.5, 479.5);
        let straight = Pinhole::new(c, 4000.0, 200.0, &Pose::default());
        let nadir = Vec2::new(100.0, 50.0);
        let px = Vec2::new(1000.0, 100.0);
        let p = straight.on_plane(nadir, px, 0.0).expect("down");
        // 20 px/mm at the top face: (px − c)/20, y flipped.
        assert!((p.x - (100.0 + 360.5 / 20.0)).abs() < 1e-9, "{p:?}");
        assert!((p.y - (50.0 + 379.5 / 20.0)).abs() < 1e-9, "{p:?}");
        // The table 40 mm further down: seen closer to the axis by 200/240.
        let q = straight.on_plane(nadir, px, -40.0).expect("down");
        assert!((q.x - (100.0 + 360.5 / 20.0 * 240.0 / 200.0)).abs() < 1e-9);
        let pose = Pose {
            tilt_x_deg: 1.5,
            tilt_y_deg: -0.7,
            roll_deg: 2.0,
        };
        let turned = Pinhole::new(c, 4000.0, 200.0, &pose);
        for z in [0.0, -40.0] {
            let p = turned.on_plane(nadir, px, z).expect("down");
            let back = turned.project(nadir, p, z).expect("in front");
            assert!(back.dist(px) < 1e-9, "{back:?}");
        }
        // The frame is placed by its optical axis; the pinhole stands D·tan(tilt) back.
        let axis = turned.on_plane(nadir, c, 0.0).expect("down");
        assert!(axis.dist(nadir) < 1e-9, "{axis:?}");
        let d = nadir - turned.nadir(nadir);
        assert!(
            (d.x - 200.0 * 1.5f64.to_radians().tan()).abs() < 0.05,
            "{d:?}"
        );
        assert!(
            (d.y + 200.0 * 0.7f64.to_radians().tan()).abs() < 0.05,
            "{d:?}"
        );
        let back = Pose::from_turn(turned_turn(&pose).matrix());
        assert!((back.tilt_x_deg - 1.5).abs() < 1e-9, "{back:?}");
        assert!((back.tilt_y_deg + 0.7).abs() < 1e-9, "{back:?}");
        assert!((back.roll_deg - 2.0).abs() < 1e-9, "{back:?}");
    }

    fn turned_turn(p: &Pose) -> Rotation3<f64> {
        p.turn()
    }

    #[test]
    fn the_pose_comes_back_from_a_board_seen_with_any_corner_order() {
        let pose = Pose {
            tilt_x_deg: -0.8,
            tilt_y_deg: 1.1,
            roll_deg: -3.0,
        };
        let camera_from_machine = (pose.turn().matrix() * nominal()).transpose();
        // A board along X (its normal up), then the same board with its axes swapped
        // and flipped, as a detector may order its corners.
        let boards = [
            Matrix3::identity(),
            Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0),
            Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0),
        ];
        for machine_from_board in boards {
            let camera_from_board = camera_from_machine * machine_from_board;
            let back = Pinhole::pose_from_board(&camera_from_board);
            assert!((back.tilt_x_deg - pose.tilt_x_deg).abs() < 1e-9, "{back:?}");
            assert!((back.tilt_y_deg - pose.tilt_y_deg).abs() < 1e-9, "{back:?}");
            assert!((back.roll_deg - pose.roll_deg).abs() < 1e-9, "{back:?}");
        }
    }
}
