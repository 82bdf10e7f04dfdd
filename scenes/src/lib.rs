//! # scenes — the world honeycut works on
//!
//! Honeycomb block maps ([`block::Block`]), their procedural generator ([`generate`]),
//! the cells of a map ([`cells`]) and its statistics ([`stats`]), the parts to cut
//! ([`pattern`]) with the paper's bundled test shapes ([`shapes`]), the spatial indexes
//! every crate queries ([`index`]: the walls crossed by a segment, the indexed block) and
//! the machine every crate shares ([`machine`]: the knife, the gantry, the head's
//! kinematics).
//!
//! This crate does no I/O beyond reading and writing the files it is asked to, and depends
//! on no other honeycut crate: everything else builds on it.

pub mod block;
pub mod cells;
pub mod crossings;
pub mod generate;
pub mod geom;
pub mod index;
mod json;
pub mod machine;
pub mod pattern;
pub mod shapes;
pub mod stats;

pub use block::{Block, BlockError, BlockProblem, Material, Wall};
pub use geom::Vec2;
