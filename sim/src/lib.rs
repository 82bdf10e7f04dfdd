//! # sim — the digital twin
//!
//! [`machine`] is the machine twin: it executes G-code as a GRBL-family controller would
//! (per-axis rates and accelerations, junction deviation, look-ahead, trapezoidal
//! profiles), and reports the cycle time, the path and every plunge. The honeycomb
//! physics (rapier2d walls, knife contact, compression, the physics scorer) comes with the
//! rest of its issue.

pub mod machine;
