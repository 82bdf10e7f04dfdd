//! driver: honeycut's hardware side (see ARCHITECTURE.md). One [`Machine`] interface for
//! the in-process twin and for GRBL-family controllers on a serial port; an emulated
//! grblHAL controller that serves the twin behind a pseudo-terminal; jobs, journals, the
//! safe stop and resume; the real camera on the head ([`camera`], a V4L2 device through
//! OpenCV's videoio: what is done with its frames is the vision crate's); Rerun
//! recordings. Only this crate links serial ports, camera devices and Rerun.

pub mod camera;
pub mod emulator;
pub mod grbl;
pub mod job;
pub mod journal;
pub mod machine;
pub mod pty;
pub mod record;
pub mod runner;
pub mod serial;
pub mod twin;

pub use machine::{Machine, MachineError};
