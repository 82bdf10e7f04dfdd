//! Integration tests, one binary (see ARCHITECTURE.md, "Tests").
#![allow(clippy::field_reassign_with_default)]

mod util;

mod block_loader;
mod cli;
mod console_window;
mod generator;
mod grblhal;
mod machines;
mod patterns;
mod physics;
mod planning;
mod recording;
mod render;
mod robustness;
mod scanning;
mod slurm;
mod twin;
