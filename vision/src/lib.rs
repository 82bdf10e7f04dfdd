//! # vision — seeing the block
//!
//! Everything between a camera's pixels and a block map, apart from opening a real camera
//! device (the driver's):
//!
//! - what a camera gives: [`camera`] (the [`camera::Camera`] trait, the grey frame, the
//!   [`camera::CameraModel`], picture files), [`optics`] (the pinhole and its pose),
//!   [`height`] (where the camera stands over a block, the parallax), [`lighting`] (the
//!   light and the foil);
//! - cameras that are not devices: [`twin`] (renders a block map as a camera on the head
//!   sees it, flat or in perspective through a CPU ray caster) and [`recorded`] (frames on
//!   disk: saved as they are taken, played back);
//! - what is done with frames: [`recognise`] (one frame's nodes and walls, OpenCV),
//!   [`registration`] (where each frame really was), [`scan`] (the frames grabbed, moved,
//!   recognised on every core and merged), [`map`] (the merged scan as a block map, double
//!   walls told), [`accuracy`] (a scan against the block it looked at), [`panorama`] (the
//!   picture of a scan), [`calibrate`] (a lens and pose from a checkerboard).
//!
//! Only this crate and the driver link OpenCV.

pub mod accuracy;
pub mod calibrate;
pub mod camera;
pub mod height;
pub mod lighting;
pub mod map;
pub mod optics;
pub mod panorama;
pub mod recognise;
pub mod recorded;
pub mod registration;
pub mod scan;
pub mod twin;
