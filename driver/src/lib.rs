//! driver: honeycut's hardware side (see ARCHITECTURE.md). One [`Machine`] interface for
//! the in-process twin and for GRBL-family controllers on a serial port; an emulated
//! grblHAL controller that serves the twin behind a pseudo-terminal; jobs, journals, the
//! safe stop and resume; scanning a block with a camera (the twin camera or a V4L2 one)
//! into a block map ([`scan`]: OpenCV recognition, registration, calibration); Rerun
//! recordings. Only this crate links serial ports, cameras, OpenCV and Rerun.

pub mod emulator;
pub mod grbl;
pub mod job;
pub mod journal;
pub mod machine;
pub mod pty;
pub mod record;
pub mod runner;
pub mod scan;
pub mod serial;
pub mod twin;

pub use machine::{Machine, MachineError};
