//! Contact laws for shearcell, each registered by name for scene files.
//!
//! | name | law | parameters |
//! |---|---|---|
//! | `latching_spring` | [`latching_spring`] with `K2 = K1/e^2` | `k1`, `e` |
//! | `variable_e` | [`latching_spring`] with `K2 = K1 + S F_max` | `k1`, `s` |
//! | `latching_friction` | [`friction`]: `latching_spring` along the line of centres, a tangential spring `kt` with Coulomb slip at `mu`, and spins | `k1`, `e`, `mu`, `kt` (default `(2/7) k1`) |
//! | `power_law` | [`power_law`]: `phi = eps (sigma/r)^n`, truncated at `cutoff` | `n`, `eps`, `sigma`, `cutoff` |
//!
//! To add a law: implement [`shearcell_core::law::ContactLaw`], add a spec
//! struct implementing [`shearcell_core::law_spec::LawSpec`] with
//! `#[typetag::serde(name = "...")]`, and add a row to this table and to the
//! registry test (`tests/tests/registry.rs`).

pub mod friction;
pub mod latching_spring;
pub mod power_law;
