//! # workflows — honeycut's application layer
//!
//! One function per workflow, each taking a typed request (plain data, `serde`, defaults
//! in one place: its `Default`) and returning a typed report (what `--json` prints; its
//! `Display` is the text for people):
//!
//! | workflow | request → report |
//! |---|---|
//! | [`generate::generate`] | [`generate::GenerateRequest`] → [`generate::GenerateReport`] |
//! | [`inspect::inspect`], [`inspect::shapes`] | a file → [`inspect::InspectReport`] |
//! | [`picture::render`] | [`picture::RenderRequest`] → [`picture::RenderReport`] |
//! | [`plan::plan`] | [`plan::PlanRequest`] → [`plan::PlanReport`] |
//! | [`score::score`] | [`score::ScoreRequest`] → [`score::ScoreReport`] |
//! | [`simulate::simulate`] | [`simulate::SimulateRequest`] → [`simulate::SimulateReport`] |
//! | [`machine::run`] (and resume) | [`machine::RunRequest`] → [`machine::RunSummary`] |
//! | [`controller::connect`] | [`controller::ConnectRequest`] → [`controller::ControllerReport`] |
//! | [`machine::twin_serve`] | [`machine::TwinServeRequest`] → [`machine::TwinServeReport`] |
//! | [`scan::scan`], [`scan::calibrate`] | [`scan::ScanRequest`] → [`scan::ScanReport`], … |
//! | [`compress::compress`] | [`compress::CompressRequest`] → [`compress::CompressReport`] |
//! | [`demo::demo`] | a folder and a seed → [`demo::DemoReport`] (the others composed) |
//!
//! Progress and stopping go through [`Progress`]: the CLI draws indicatif bars, the
//! console its own widgets; a workflow asks [`Progress::cancelled`] between its steps.
//! The CLI and the console differ only in how they ask and how they show.

pub mod checker;
pub mod compress;
pub mod controller;
pub mod demo;
mod error;
pub mod generate;
pub mod input;
pub mod inspect;
pub mod link;
pub mod live;
pub mod machine;
pub mod node_distance;
pub mod physics_scorer;
pub mod picture;
pub mod plan;
pub mod progress;
pub mod risk;
pub mod scan;
pub mod score;
pub mod settings;
pub mod simulate;
pub mod statistics;
pub mod sweep;
mod table;
mod target;
mod text;
pub mod validate;

pub use error::{in_words, Error, Result};
pub use progress::{Cancel, Progress, Quiet};

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;
