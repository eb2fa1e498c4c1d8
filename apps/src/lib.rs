//! # shearcell (command line)
//!
//! `shearcell run [SCENE.toml]` runs a scene (the embedded default when none
//! is given), prints a table of results with errors and writes
//! `summary.json` and `timeseries.csv` into `out/<scene-name>/`.
//! `shearcell validate hoover` checks the engine against Hoover's soft-sphere
//! shear flow ([`validate`]).
//! `shearcell check stability` runs stiff and extreme scenes ([`check`]);
//! `shearcell bench` measures speed ([`bench`](mod@bench); with `--cores`, how
//! fast each core runs now: [`cores`]).
//! `shearcell sweep SWEEP.toml` runs a parameter study in parallel, resumably
//! ([`sweep`]); `shearcell report DIR` draws the Walton & Braun figures and
//! writes `report.md` from its `results.csv` ([`report`], figures by [`plot`]).

pub mod bench;
pub mod check;
pub mod cli;
pub mod cores;
pub mod output;
pub mod plot;
pub mod registry;
pub mod report;
pub mod runner;
pub mod sweep;
pub mod table;
pub mod validate;
