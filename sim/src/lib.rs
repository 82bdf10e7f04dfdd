//! # sim — the digital twin
//!
//! [`machine`] is the machine twin: it executes G-code as a GRBL-family controller would
//! (per-axis rates and accelerations, junction deviation, look-ahead, trapezoidal
//! profiles), and reports the cycle time, the path and every plunge. [`physics`] is the
//! honeycomb physics in rapier2d: walls as elastic beams, the knife's plunge, the
//! compression test and the physics scorer for the planner.

pub mod machine;
pub mod physics;
