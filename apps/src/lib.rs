//! # shearcell (command line)
//!
//! `shearcell run [SCENE.toml]` runs a scene (the embedded default when none
//! is given), prints a table of results with errors and writes
//! `summary.json` and `timeseries.csv` into `out/<scene-name>/`.

pub mod bench;
pub mod check;
pub mod output;
pub mod registry;
pub mod runner;
pub mod table;
