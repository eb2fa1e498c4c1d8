//! # shearcell-core
//!
//! The engine of shearcell: equal spheres in a fully periodic cell held in
//! uniform shear by Lees-Edwards boundaries ([`cell`]), stored as
//! structure-of-arrays columns ([`particles`]), with an O(N) Verlet list that
//! knows the shifted image rows ([`neighbour`]), a pair loop compiled once per
//! contact law ([`forces`], [`law`]), velocity-Verlet stepping ([`engine`])
//! on a team of threads ([`team`]), step events for observers ([`observer`])
//! and scene files whose names are turned into laws, initial states and
//! observers through typetag ([`config`], [`law_spec`], [`initial`]).
//!
//! Conventions (see `PHYSICS.md`): flow x, gradient y, vorticity z; mean flow
//! `u_x = shear_rate * y`; stress is compressive-positive,
//! `P = (1/V) [sum m c c + sum_{pairs} r_ij F_ij]`.

pub mod balance;
pub mod cell;
pub mod collision;
pub mod config;
pub mod engine;
pub mod error;
pub mod forces;
pub mod fused;
pub mod initial;
pub mod integrate;
pub mod law;
pub mod law_spec;
pub mod neighbour;
pub mod observer;
pub mod particles;
pub mod prefetch;
pub mod prepare;
mod refill;
pub mod run;
pub mod team;
pub mod thermostat;

/// The seeded random-number generator used everywhere.
pub type Rng = rand_xoshiro::Xoshiro256PlusPlus;

pub use glam::{DMat3, DVec3};
