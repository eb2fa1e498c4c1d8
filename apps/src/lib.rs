//! # shearcell (command line)
//!
//! `shearcell run [SCENE.toml]` runs a scene (the embedded default when none
//! is given), prints a table of results with errors and writes
//! `summary.json` and `timeseries.csv` into `out/<scene-name>/`.
//! `shearcell validate hoover` checks the engine against Hoover's soft-sphere
//! shear flow ([`validate`]).
//! `shearcell check stability` runs stiff and extreme scenes ([`check`]);
//! `shearcell bench` measures speed ([`bench`]).

pub mod bench;
pub mod check;
pub mod output;
pub mod plot;
pub mod registry;
pub mod runner;
pub mod table;
pub mod validate;
