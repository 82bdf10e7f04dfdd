//! # sim — the digital twin
//!
//! [`machine`] is the machine twin: it executes G-code as a GRBL-family controller would
//! (per-axis rates and accelerations, junction deviation, look-ahead, trapezoidal
//! profiles), and reports the cycle time, the path and every plunge. [`physics`] is the
//! honeycomb physics: walls as elastic beams, the knife's plunge and the physics scorer
//! for the planner on the fast model (a linear plane frame of twelve rings on the
//! hold-down's friction foundation, `physics::fast`), with rapier2d multibody models of a
//! region and of the compression test as references (`physics::network`, `region`,
//! `plunge`, `compress`).

pub mod machine;
pub mod physics;
