//! The one place that links every crate whose names scene files may use.
//!
//! typetag keeps its registry in `inventory`, so a crate that nothing
//! references is not linked and its names vanish: each law and observer
//! crate is referenced here, and `tests/tests/registry.rs` checks that every
//! name below loads and that no other name is registered.

use shearcell_contact_g0 as _;
use shearcell_diagnostics as _;
use shearcell_models as _;
use shearcell_spring_dashpot as _;

/// Contact laws built in, as written after `[law] type =`.
pub const LAWS: &[&str] = &[
    "latching_friction",
    "latching_spring",
    "power_law",
    "spring_dashpot",
    "variable_e",
];
/// Initial states built in, as written after `[initial] type =`.
pub const INITIAL_STATES: &[&str] = &["lattice", "random"];
/// Observers built in, as written after `[[observers]] type =`.
pub const OBSERVERS: &[&str] = &[
    "contact_g0",
    "energy",
    "energy_balance",
    "extxyz",
    "lammps_dump",
    "stress",
    "thermo",
    "velocity",
];
