//! # physics — the honeycomb physics
//!
//! Walls as elastic beams, the knife's plunge and what it does to the block around the cut
//! wall, and the compression test. The fast model ([`fast`]: a linear plane frame of
//! twelve rings on the hold-down's friction foundation) scores every candidate; rapier2d
//! multibody models of a region ([`network`], [`region`], [`plunge`]) and of the
//! compression test ([`compress`]) are its references, each checked against closed forms
//! ([`beam`]). [`scorer`] ranks cuts and scores whole plans by simulated damage; the
//! application layer hands it to the planner. Depends on `scenes` only.
//!
//! Units: millimetres, grams, milliseconds (force in N, moment in N·mm, stress in MPa).
//! Time only carries the quasi-static solve to equilibrium: a wall's first vibration
//! period is microseconds, so with 1 ms steps each step acts as a static solve.

pub mod around;
pub mod beam;
pub mod compress;
pub mod fast;
pub mod frame;
pub mod material;
pub mod network;
pub mod plunge;
pub mod region;
pub mod scorer;
pub mod skyline;

pub use material::{Material, Section};
pub use network::{Foundation, Network, NetworkError, NetworkSpec, NodeSpec, Support, WallSpec};
