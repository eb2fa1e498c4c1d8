//! `shearcell validate hoover`: the check Walton & Braun (1986, section 3 and
//! Table 1) made of their integrator and stress averaging, against Hoover's
//! non-equilibrium MD of soft spheres (`phi = (sigma/r)^12`) in plane Couette
//! flow at constant peculiar kinetic energy (`PHYSICS.md` section 6).
//!
//! * `shearcell validate hoover [--time T] [--json FILE] [--out DIR]` runs the
//!   embedded `scenes/hoover.toml` with a production time `T` (default 100)
//!   and prints Table 1 side by side: our kinetic (`stress_kinetic`) and
//!   potential (`stress_collisional`) components with their block-averaged
//!   standard errors, Walton & Braun's values, Hoover's, and our deviation from
//!   Hoover in combined standard errors `sqrt(stderr^2 + sigma_H^2)`, with
//!   Hoover's stated `sigma_H` (0.002 kinetic, 0.005 potential); then the total
//!   energy per particle (Hoover's uncertainty for it from
//!   [`hoover_energy_sigma`]). A row passes within [`PASS_SIGMAS`] combined errors.
//!   `--json` writes the same numbers ([`Validation`]); `--out` keeps the run's
//!   `summary.json` and `timeseries.csv`.
//! * `--convergence` shows what accuracy costs, as two tables printed and
//!   written as CSV and plots into `--out` (default `out/hoover-convergence/`):
//!   * statistical ([`Statistical`]): independent runs of production time
//!     [`PRODUCTION_TIMES`] at the paper's time step; the standard error and
//!     the deviation from Hoover of the potential diagonal and of the total
//!     `p_xy`, against the wall time each took, and the fitted exponent of
//!     stderr against run time (1/sqrt(T) gives -0.5);
//!   * systematic ([`Systematic`]): time steps [`TIME_STEPS`] integrate the
//!     same run time; the change of the mean total energy per particle and
//!     of the stress trace relative to the finest step, against wall time,
//!     with the observed order of convergence.
//!
//! The systematic changes are far smaller than the statistical error of an
//! affordable run (at dt = 0.006 the total energy moves by about 0.001, while a
//! run of length 50 has a standard error near 0.003), so independent runs
//! cannot resolve them. Instead each time step integrates the same segments:
//! one reference trajectory at the finest step is cut into
//! [`SEGMENTS`] segments of [`SEGMENT_SAMPLES`] samples, and every coarser step
//! restarts from the start of each segment. Trajectories started together stay
//! close for about a time unit, so the per-segment differences carry little
//! noise; the first [`SKIPPED_SAMPLES`] samples of each segment are left out
//! while the coarse step's steady state establishes itself (about 0.2 time
//! units). The mean difference is the change of the steady-state average,
//! with a standard error from its spread over segments.
//!
//! The observed order is `log2[(X(dt) - X(dt/2)) / (X(dt/2) - X(dt/4))]`,
//! which is exactly `p` when `X(dt) = X(0) + c dt^p`; the ratio of changes
//! relative to the finest step would overstate it (2.3 instead of 2 for dt =
//! 0.006) because the finest step has an error of its own.
//!
//! What to expect: velocity Verlet alone is of second order (without shear
//! the same measurement gives 2.0). The thermostat rescales the velocities
//! after each half kick; with it only after the whole step, the positions were
//! drifted with velocities not yet cooled for that step's shear heating, and
//! the energy error at dt = 0.006 was 0.0028 (now 0.0009). The observed order
//! under shear is still between 1 and 2 (about 1.3-1.4). For `phi ~ r^-12` the virial is 12 times the
//! potential energy, so the trace changes by exactly `12 N/V` times the total
//! energy per particle and both give the same order.

use crate::output::write_atomic;
use crate::plot::{Figure, Series, save};
use crate::runner::{self, ProgressSink};
use crate::table::{NO_PLATEAU_NOTE, with_error, with_error_marked};
use anyhow::{Context, Result, ensure};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use shearcell_core::config::Scene;
use shearcell_core::engine::{Simulation, World};
use shearcell_core::law_spec::Setup;
use shearcell_core::observer::Estimate;
use shearcell_core::prepare::{Prepared, prepare};
use shearcell_core::run::Progress;
use shearcell_diagnostics::blocking::{derived, estimate};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The validation scene, embedded so the command works from any folder.
pub const HOOVER_SCENE: &str = include_str!("../../scenes/hoover.toml");

/// Hoover's stated uncertainty of the kinetic stress components.
pub const KINETIC_SIGMA: f64 = 0.002;
/// Hoover's stated uncertainty of the potential stress components.
pub const POTENTIAL_SIGMA: f64 = 0.005;
/// A row passes when our value is within this many combined standard errors of Hoover's.
pub const PASS_SIGMAS: f64 = 3.0;
/// Hoover's total energy per particle.
pub const HOOVER_ENERGY: f64 = 3.656;
/// The uncertainty of Hoover's total energy per particle, which he does not
/// state, from his stated potential-stress uncertainty: for `phi = r^-12`
/// the virial is `12 U`, so `U/N = (V/N) tr(P_pot) / 12`, and three diagonal
/// components each uncertain by [`POTENTIAL_SIGMA`] give
/// `(V/N) sqrt(3) POTENTIAL_SIGMA / 12` (number density `0.6 sqrt 2`); the
/// kinetic part is held fixed by the thermostat.
pub fn hoover_energy_sigma() -> f64 {
    let volume_per_particle = 1.0 / (0.6 * std::f64::consts::SQRT_2);
    volume_per_particle * 3f64.sqrt() * POTENTIAL_SIGMA / 12.0
}
/// Walton & Braun's total energy per particle.
pub const WALTON_BRAUN_ENERGY: f64 = 3.654;
/// Production times of the statistical convergence table.
pub const PRODUCTION_TIMES: [f64; 6] = [12.5, 25.0, 50.0, 100.0, 200.0, 500.0];
/// Time steps of the systematic convergence table, coarsest first; each is
/// twice the next, and the coarsest is a whole multiple of the others.
pub const TIME_STEPS: [f64; 4] = [0.012, 0.006, 0.003, 0.0015];
/// Segments each time step of the systematic table integrates.
pub const SEGMENTS: usize = 40;
/// Samples per segment, one every coarsest step: a segment lasts 1.2 time units.
pub const SEGMENT_SAMPLES: usize = 100;
/// Samples at the start of each segment left out of its mean (0.3 time units).
pub const SKIPPED_SAMPLES: usize = 25;
/// Default output folder of `--convergence`.
pub const CONVERGENCE_DIR: &str = "out/hoover-convergence";

/// Which validation case to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Case {
    /// Hoover's soft spheres in plane Couette flow (Table 1 of the paper).
    Hoover,
}

/// Arguments of `shearcell validate`.
#[derive(Clone, Debug, clap::Args)]
pub struct ValidateArgs {
    /// The validation case.
    #[arg(value_enum)]
    pub case: Case,
    /// Production time (time units) of the run.
    #[arg(long, default_value_t = 100.0, conflicts_with = "convergence")]
    pub time: f64,
    /// Write the comparison as JSON to this file.
    #[arg(long, conflicts_with = "convergence")]
    pub json: Option<PathBuf>,
    /// Show how the error falls with run time and with the time step instead.
    #[arg(long)]
    pub convergence: bool,
    /// Output folder: the convergence tables and plots (default
    /// out/hoover-convergence/), or the run's summary.json and timeseries.csv.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Run `shearcell validate`, write its files and return the tables to print,
/// and whether every row passed (always, for `--convergence`, which has no
/// verdict).
pub fn command(args: &ValidateArgs, progress: &mut dyn ProgressSink) -> Result<(String, bool)> {
    let Case::Hoover = args.case;
    if args.convergence {
        let dir = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(CONVERGENCE_DIR));
        let statistical = Statistical::run(progress)?;
        let systematic = Systematic::run(progress)?;
        statistical.write(&dir)?;
        systematic.write(&dir)?;
        let tables = format!(
            "{}\n{}\ntables (CSV) and plots (SVG, PNG) in {}\n",
            statistical.render(),
            systematic.render(),
            dir.display()
        );
        return Ok((tables, true));
    }
    ensure!(
        args.time.is_finite() && args.time > 0.0,
        "--time {}: the production time must be a finite number > 0 (time units)",
        args.time
    );
    let (summary, series) = run_hoover(hoover_scene(args.time)?, progress)?;
    let validation = Validation::from_summary(&summary)?;
    if let Some(dir) = &args.out {
        runner::write_outputs(dir, &summary, &series)?;
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&validation)?;
        write_atomic(path, text.as_bytes())?;
    }
    Ok((validation.render(), validation.passes()))
}

/// The embedded Hoover scene with the given production time.
pub fn hoover_scene(production_time: f64) -> Result<Scene> {
    let mut scene = Scene::from_toml(HOOVER_SCENE).context("in the embedded scenes/hoover.toml")?;
    scene.run.production_strain = None;
    scene.run.production_time = Some(production_time);
    Ok(scene)
}

/// Run a Hoover scene; returns its summary and time series as [`runner::execute`] does.
pub fn run_hoover(scene: Scene, progress: &mut dyn ProgressSink) -> Result<(Value, String)> {
    runner::execute(scene, progress).context("running the Hoover validation case")
}

/// One stress component of Table 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// Name, e.g. `kinetic_xx`.
    pub name: &'static str,
    /// The summary tensor it is read from.
    pub tensor: &'static str,
    /// Row (0 = x) of the component.
    pub row: usize,
    /// Column of the component.
    pub col: usize,
    /// Walton & Braun's value.
    pub walton_braun: f64,
    /// Hoover's value.
    pub hoover: f64,
    /// Hoover's stated uncertainty.
    pub hoover_sigma: f64,
}

const fn kinetic(name: &'static str, row: usize, col: usize, wb: f64, h: f64) -> Reference {
    Reference {
        name,
        tensor: "stress_kinetic",
        row,
        col,
        walton_braun: wb,
        hoover: h,
        hoover_sigma: KINETIC_SIGMA,
    }
}

const fn potential(name: &'static str, row: usize, col: usize, wb: f64, h: f64) -> Reference {
    Reference {
        name,
        tensor: "stress_collisional",
        row,
        col,
        walton_braun: wb,
        hoover: h,
        hoover_sigma: POTENTIAL_SIGMA,
    }
}

/// Table 1 of the paper: kinetic and potential stress components (compressive
/// positive, so `xy < 0`).
pub const TABLE_1: [Reference; 10] = [
    kinetic("kinetic_xx", 0, 0, 0.844, 0.848),
    kinetic("kinetic_yy", 1, 1, 0.829, 0.827),
    kinetic("kinetic_zz", 2, 2, 0.813, 0.812),
    kinetic("kinetic_xy", 0, 1, -0.104, -0.105),
    potential("potential_xx", 0, 0, 7.419, 7.443),
    potential("potential_yy", 1, 1, 7.499, 7.502),
    potential("potential_zz", 2, 2, 7.377, 7.355),
    potential("potential_xy", 0, 1, -1.106, -1.125),
    potential("potential_xz", 0, 2, 0.002, 0.000),
    potential("potential_yz", 1, 2, -0.013, 0.000),
];

/// The total shear stress `p_xy` (kinetic plus potential), with both parts'
/// uncertainties combined.
pub fn total_shear_stress() -> Reference {
    let (k, p) = (TABLE_1[3], TABLE_1[7]);
    Reference {
        name: "p_xy",
        tensor: "stress",
        row: 0,
        col: 1,
        walton_braun: k.walton_braun + p.walton_braun,
        hoover: k.hoover + p.hoover,
        hoover_sigma: k.hoover_sigma.hypot(p.hoover_sigma),
    }
}

/// Our value of one component beside the references.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Component {
    /// Name, e.g. `kinetic_xx`.
    pub name: String,
    /// Our mean.
    pub ours: f64,
    /// Our standard error.
    pub stderr: f64,
    /// Whether our error levelled off (else it is a lower bound and the
    /// deviation an upper one).
    pub plateau: bool,
    /// Hoover's value.
    pub hoover: f64,
    /// Walton & Braun's value.
    pub walton_braun: f64,
    /// `(ours - hoover) / sqrt(stderr^2 + sigma_H^2)`.
    pub deviation_sigmas: f64,
}

impl Component {
    /// Read a reference's component from a run summary.
    pub fn from_summary(r: &Reference, summary: &Value) -> Result<Self> {
        let t = &summary["tensors"][r.tensor];
        let entry = |k: &str| t[k][r.row][r.col].as_f64();
        let (Some(ours), Some(stderr)) = (entry("mean"), entry("stderr")) else {
            anyhow::bail!(
                "the run's summary has no {}[{}][{}] (is the stress observer on?)",
                r.tensor,
                r.row,
                r.col
            );
        };
        Ok(Self {
            name: r.name.to_string(),
            ours,
            stderr,
            plateau: t["plateau"][r.row][r.col].as_bool().unwrap_or(true),
            hoover: r.hoover,
            walton_braun: r.walton_braun,
            deviation_sigmas: (ours - r.hoover) / stderr.hypot(r.hoover_sigma),
        })
    }

    /// Within [`PASS_SIGMAS`] combined standard errors of Hoover's value.
    pub fn passes(&self) -> bool {
        self.deviation_sigmas.abs() <= PASS_SIGMAS
    }
}

/// The total energy per particle beside the references.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Energy {
    /// Our mean.
    pub ours: f64,
    /// Our standard error.
    pub stderr: f64,
    /// Whether our error levelled off.
    pub plateau: bool,
    /// Hoover's value.
    pub hoover: f64,
    /// Walton & Braun's value.
    pub walton_braun: f64,
    /// `(ours - hoover)` over the combined error of ours and
    /// [`hoover_energy_sigma`].
    pub deviation_sigmas: f64,
}

impl Energy {
    /// Within [`PASS_SIGMAS`] combined standard errors of Hoover's value.
    pub fn passes(&self) -> bool {
        self.deviation_sigmas.abs() <= PASS_SIGMAS
    }
}

/// Table 1 side by side, as `--json` writes it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Validation {
    /// The stress components of [`TABLE_1`], in order.
    pub components: Vec<Component>,
    /// Total (kinetic plus potential) energy per particle.
    pub total_energy_per_particle: Energy,
    /// Production time simulated.
    pub time: f64,
    /// Wall-clock seconds of the whole run.
    pub wall_seconds: f64,
}

impl Validation {
    /// Compare a run summary with Table 1.
    pub fn from_summary(summary: &Value) -> Result<Self> {
        let components = TABLE_1
            .iter()
            .map(|r| Component::from_summary(r, summary))
            .collect::<Result<Vec<_>>>()?;
        let e = quantity(summary, "total_energy_per_particle")?;
        Ok(Self {
            components,
            total_energy_per_particle: Energy {
                ours: e.mean,
                stderr: e.stderr,
                plateau: e.plateau,
                hoover: HOOVER_ENERGY,
                walton_braun: WALTON_BRAUN_ENERGY,
                deviation_sigmas: (e.mean - HOOVER_ENERGY) / e.stderr.hypot(hoover_energy_sigma()),
            },
            time: number(summary, "production_time")?,
            wall_seconds: number(summary, "wall_seconds")?,
        })
    }

    /// Every row passes.
    pub fn passes(&self) -> bool {
        self.components.iter().all(Component::passes) && self.total_energy_per_particle.passes()
    }

    /// The table as printed.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "Hoover's soft spheres in plane Couette flow (Walton & Braun 1986, Table 1): \
             production time {:.2}, wall time {:.1} s",
            self.time, self.wall_seconds
        );
        let _ = writeln!(
            out,
            "{:<26} {:>20} {:>9} {:>9} {:>12}",
            "component", "ours ± stderr", "W&B", "Hoover", "dev (sigma)"
        );
        let verdict = |pass: bool| if pass { "PASS" } else { "FAIL" };
        for c in &self.components {
            let _ = writeln!(
                out,
                "{:<26} {:>20} {:>9.3} {:>9.3} {:>+12.2}  {}",
                c.name,
                with_error_marked(c.ours, c.stderr, c.plateau),
                c.walton_braun,
                c.hoover,
                c.deviation_sigmas,
                verdict(c.passes())
            );
        }
        let e = &self.total_energy_per_particle;
        let _ = writeln!(
            out,
            "{:<26} {:>20} {:>9.3} {:>9.3} {:>+12.2}  {}",
            "total energy per particle",
            with_error_marked(e.ours, e.stderr, e.plateau),
            e.walton_braun,
            e.hoover,
            e.deviation_sigmas,
            verdict(e.passes())
        );
        let failed =
            self.components.iter().filter(|c| !c.passes()).count() + usize::from(!e.passes());
        let _ = writeln!(
            out,
            "overall: {} ({failed} of {} rows beyond {PASS_SIGMAS} sigma; sigma combines our \
             standard error with Hoover's {KINETIC_SIGMA} kinetic, {POTENTIAL_SIGMA} potential, \
             and {:.5} for the energy, from his potential-stress error by the virial theorem)",
            verdict(self.passes()),
            self.components.len() + 1,
            hoover_energy_sigma()
        );
        if !(e.plateau && self.components.iter().all(|c| c.plateau)) {
            let _ = writeln!(out, "{NO_PLATEAU_NOTE}");
        }
        out
    }
}

fn number(summary: &Value, key: &str) -> Result<f64> {
    summary[key]
        .as_f64()
        .with_context(|| format!("the run's summary has no `{key}`"))
}

fn quantity(summary: &Value, name: &str) -> Result<Estimate> {
    Estimate::deserialize(&summary["quantities"][name])
        .with_context(|| format!("the run's summary has no quantity `{name}`"))
}

/// Components tracked in the statistical convergence table.
fn tracked() -> [Reference; 4] {
    [TABLE_1[4], TABLE_1[5], TABLE_1[6], total_shear_stress()]
}

/// One run of the statistical table.
#[derive(Clone, Debug, PartialEq)]
pub struct StatisticalRow {
    /// Production time.
    pub time: f64,
    /// Wall-clock seconds of the run, warm-up included.
    pub wall_seconds: f64,
    /// `potential_xx`, `potential_yy`, `potential_zz`, `p_xy`, in order.
    pub components: Vec<Component>,
}

/// Standard error and deviation from Hoover against run time and wall time.
#[derive(Clone, Debug, PartialEq)]
pub struct Statistical {
    /// One row per entry of [`PRODUCTION_TIMES`].
    pub rows: Vec<StatisticalRow>,
}

impl Statistical {
    /// Run the Hoover scene once per production time.
    pub fn run(progress: &mut dyn ProgressSink) -> Result<Self> {
        let rows = PRODUCTION_TIMES
            .iter()
            .map(|&time| {
                tracing::info!(time, "statistical convergence: running");
                let (summary, _) = run_hoover(hoover_scene(time)?, progress)?;
                let components = tracked()
                    .iter()
                    .map(|r| Component::from_summary(r, &summary))
                    .collect::<Result<_>>()?;
                Ok(StatisticalRow {
                    time,
                    wall_seconds: number(&summary, "wall_seconds")?,
                    components,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self { rows })
    }

    /// Least-squares slope of `ln stderr` against `ln T`, per tracked component.
    pub fn stderr_exponents(&self) -> Vec<f64> {
        (0..tracked().len())
            .map(|k| {
                let points: Vec<(f64, f64)> = self
                    .rows
                    .iter()
                    .map(|r| (r.time.ln(), r.components[k].stderr.ln()))
                    .collect();
                slope(&points)
            })
            .collect()
    }

    /// The table as printed.
    pub fn render(&self) -> String {
        let mut out = String::from(
            "statistical error against run time (dt = 0.005988); each cell: ours ± stderr, \
             deviation from Hoover\n",
        );
        let _ = write!(out, "{:>9} {:>9}", "time", "wall s");
        for r in tracked() {
            let _ = write!(out, " {:>32}", format!("{} (Hoover {})", r.name, r.hoover));
        }
        out.push('\n');
        for row in &self.rows {
            let _ = write!(out, "{:>9} {:>9.2}", row.time, row.wall_seconds);
            for c in &row.components {
                let cell = format!("{} {:+.4}", with_error(c.ours, c.stderr), c.ours - c.hoover);
                let _ = write!(out, " {cell:>32}");
            }
            out.push('\n');
        }
        let _ = write!(out, "{:>19}", "stderr ~ T^");
        for p in self.stderr_exponents() {
            let _ = write!(out, " {:>32}", format!("{p:.2}"));
        }
        out.push_str("   (1/sqrt(T) is -0.50)\n");
        out
    }

    /// `statistical.csv` and the plot `statistical.svg`/`.png` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let mut csv = String::from("time,wall_seconds");
        for r in tracked() {
            let _ = write!(
                csv,
                ",{0}_mean,{0}_stderr,{0}_deviation,{0}_deviation_sigmas",
                r.name
            );
        }
        csv.push('\n');
        for row in &self.rows {
            let _ = write!(csv, "{},{}", row.time, row.wall_seconds);
            for c in &row.components {
                let _ = write!(
                    csv,
                    ",{},{},{},{}",
                    c.ours,
                    c.stderr,
                    c.ours - c.hoover,
                    c.deviation_sigmas
                );
            }
            csv.push('\n');
        }
        write_atomic(&dir.join("statistical.csv"), csv.as_bytes())?;
        let mut series: Vec<Series> = tracked()
            .iter()
            .enumerate()
            .map(|(k, r)| Series {
                label: format!("{} stderr", r.name),
                points: self
                    .rows
                    .iter()
                    .map(|row| (row.wall_seconds, row.components[k].stderr, 0.0))
                    .collect(),
                line: false,
            })
            .collect();
        series.push(reference_line(
            &series[0].points,
            -0.5,
            "∝ (wall time)^-1/2",
        ));
        let fig = Figure {
            title: "Statistical error against cost (production 12.5 ... 500)".into(),
            x_label: "wall time (s)".into(),
            y_label: "standard error".into(),
            log_x: true,
            log_y: true,
            series,
        };
        save(&fig, &dir.join("statistical"))
    }
}

/// A line of slope `power` on log-log axes through the first of `points`, at their x.
fn reference_line(points: &[(f64, f64, f64)], power: f64, label: &str) -> Series {
    let (x0, y0, _) = points[0];
    Series {
        label: label.into(),
        points: points
            .iter()
            .map(|&(x, _, _)| (x, y0 * (x / x0).powf(power), 0.0))
            .collect(),
        line: true,
    }
}

/// Least-squares slope of `y` against `x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    sxy / sxx
}

/// One time step of the systematic table.
#[derive(Clone, Debug, PartialEq)]
pub struct SystematicRow {
    /// Time step.
    pub dt: f64,
    /// Steps taken over all segments.
    pub steps: u64,
    /// Wall-clock seconds spent integrating its segments.
    pub wall_seconds: f64,
    /// Total energy per particle minus the finest step's.
    pub energy_change: Estimate,
    /// Stress trace `p_xx + p_yy + p_zz` minus the finest step's.
    pub trace_change: Estimate,
    /// Observed order of the energy change from dt, dt/2, dt/4 (when all three ran).
    pub energy_order: Option<Estimate>,
    /// Observed order of the trace change.
    pub trace_order: Option<Estimate>,
}

/// The time-step error of the steady-state averages, from paired segments.
#[derive(Clone, Debug, PartialEq)]
pub struct Systematic {
    /// Run time each time step integrates (all its segments).
    pub run_time: f64,
    /// The finest step's own averages (total energy per particle, stress trace).
    pub finest: (Estimate, Estimate),
    /// One row per entry of [`TIME_STEPS`].
    pub rows: Vec<SystematicRow>,
}

/// Per-segment means of the total energy per particle and the stress trace.
#[derive(Clone, Debug, Default)]
struct SegmentMeans {
    energy: Vec<f64>,
    trace: Vec<f64>,
    steps: u64,
    wall_seconds: f64,
}

impl Systematic {
    /// Run the reference trajectory at the finest step and every coarser step
    /// from the start of each of its segments.
    pub fn run(progress: &mut dyn ProgressSink) -> Result<Self> {
        let finest_dt = TIME_STEPS[TIME_STEPS.len() - 1];
        let interval = TIME_STEPS[0];
        let mut scene = hoover_scene(1.0)?;
        scene.run.dt = Some(finest_dt);
        let mut reference = prepare(scene).context("preparing the Hoover case")?;
        let steps_per_sample: Vec<u64> = TIME_STEPS
            .iter()
            .map(|dt| (interval / dt).round() as u64)
            .collect();
        let total = reference.plan.warmup_steps
            + SEGMENTS as u64 * SEGMENT_SAMPLES as u64 * steps_per_sample.iter().sum::<u64>();
        let mut done = 0;
        let mut tick = |n: u64| {
            done += n;
            progress.update(Progress { done, total });
        };
        for _ in 0..reference.plan.warmup_steps {
            reference.sim.step(false);
        }
        tick(reference.plan.warmup_steps);
        let mut means = vec![SegmentMeans::default(); TIME_STEPS.len()];
        for _ in 0..SEGMENTS {
            let start = reference.sim.world().clone();
            for (k, (&dt, &every)) in TIME_STEPS.iter().zip(&steps_per_sample).enumerate() {
                let clock = Instant::now();
                let (e, t) = if k + 1 == TIME_STEPS.len() {
                    segment(reference.sim.as_mut(), every)
                } else {
                    segment(restart(&reference, &start, dt)?.as_mut(), every)
                };
                let m = &mut means[k];
                m.energy.push(e);
                m.trace.push(t);
                m.steps += every * SEGMENT_SAMPLES as u64;
                m.wall_seconds += clock.elapsed().as_secs_f64();
                tick(every * SEGMENT_SAMPLES as u64);
            }
        }
        Ok(Self::from_segments(&means))
    }

    fn from_segments(means: &[SegmentMeans]) -> Self {
        let finest = &means[means.len() - 1];
        // Per-segment changes relative to the finest step, for each step.
        let changes = |pick: fn(&SegmentMeans) -> &[f64]| -> Vec<Vec<f64>> {
            means
                .iter()
                .map(|m| {
                    pick(m)
                        .iter()
                        .zip(pick(finest))
                        .map(|(x, y)| x - y)
                        .collect()
                })
                .collect()
        };
        let energy = changes(|m| &m.energy);
        let trace = changes(|m| &m.trace);
        let order = |changes: &[Vec<f64>], k: usize| {
            (k + 2 < changes.len()).then(|| {
                derived(&[&changes[k], &changes[k + 1], &changes[k + 2]], |m| {
                    ((m[0] - m[1]) / (m[1] - m[2])).log2()
                })
            })
        };
        let rows = means
            .iter()
            .zip(TIME_STEPS)
            .enumerate()
            .map(|(k, (m, dt))| SystematicRow {
                dt,
                steps: m.steps,
                wall_seconds: m.wall_seconds,
                energy_change: estimate(&energy[k]),
                trace_change: estimate(&trace[k]),
                energy_order: order(&energy, k),
                trace_order: order(&trace, k),
            })
            .collect();
        Self {
            run_time: SEGMENTS as f64 * SEGMENT_SAMPLES as f64 * TIME_STEPS[0],
            finest: (estimate(&finest.energy), estimate(&finest.trace)),
            rows,
        }
    }

    /// The table as printed.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "systematic error against time step: each step integrates {} paired segments, run \
             time {}; change relative to dt = {} (total energy per particle {}, stress trace {})",
            SEGMENTS,
            self.run_time,
            TIME_STEPS[TIME_STEPS.len() - 1],
            with_error(self.finest.0.mean, self.finest.0.stderr),
            with_error(self.finest.1.mean, self.finest.1.stderr),
        );
        let _ = writeln!(
            out,
            "{:>8} {:>8} {:>9} {:>24} {:>12} {:>24} {:>12}",
            "dt", "steps", "wall s", "energy change", "order", "trace change", "order"
        );
        let order = |o: &Option<Estimate>| {
            o.map_or_else(|| "-".to_string(), |o| with_error(o.mean, o.stderr))
        };
        for r in &self.rows {
            let _ = writeln!(
                out,
                "{:>8} {:>8} {:>9.2} {:>24} {:>12} {:>24} {:>12}",
                r.dt,
                r.steps,
                r.wall_seconds,
                with_error(r.energy_change.mean, r.energy_change.stderr),
                order(&r.energy_order),
                with_error(r.trace_change.mean, r.trace_change.stderr),
                order(&r.trace_order),
            );
        }
        out.push_str(
            "order = log2[(X(dt) - X(dt/2)) / (X(dt/2) - X(dt/4))]: 2 for an error ~ dt^2, 1 for ~ dt\n",
        );
        out
    }

    /// `systematic.csv` and the plot `systematic.svg`/`.png` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let mut csv = String::from(
            "dt,steps,wall_seconds,energy_change,energy_change_stderr,energy_order,\
             energy_order_stderr,trace_change,trace_change_stderr,trace_order,trace_order_stderr\n",
        );
        let order = |o: &Option<Estimate>| {
            o.map_or(",".to_string(), |o| format!("{},{}", o.mean, o.stderr))
        };
        for r in &self.rows {
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{}",
                r.dt,
                r.steps,
                r.wall_seconds,
                r.energy_change.mean,
                r.energy_change.stderr,
                order(&r.energy_order),
                r.trace_change.mean,
                r.trace_change.stderr,
                order(&r.trace_order),
            );
        }
        write_atomic(&dir.join("systematic.csv"), csv.as_bytes())?;
        let coarse = &self.rows[..self.rows.len() - 1];
        let finest = TIME_STEPS[TIME_STEPS.len() - 1];
        let points = |f: fn(&SystematicRow) -> Estimate| -> Vec<(f64, f64, f64)> {
            coarse
                .iter()
                .map(|r| (r.dt, f(r).mean.abs(), f(r).stderr))
                .collect()
        };
        // What an error of a single order p would give for the change
        // relative to the finest step, c (dt^p - finest^p), through the
        // coarsest energy point.
        let law = |p: i32, label: &str| {
            let (dt0, y0) = (coarse[0].dt, coarse[0].energy_change.mean.abs());
            let c = y0 / (dt0.powi(p) - finest.powi(p));
            // From the finest plotted step to the coarsest, evenly on the log axis.
            let low = coarse[coarse.len() - 1].dt;
            let grid = (0..=40).map(|k| low * (dt0 / low).powf(f64::from(k) / 40.0));
            Series {
                label: label.into(),
                points: grid
                    .map(|dt| (dt, c * (dt.powi(p) - finest.powi(p)), 0.0))
                    .collect(),
                line: true,
            }
        };
        let fig = Figure {
            title: format!("Time-step error, relative to dt = {finest}"),
            x_label: "time step dt (wall times in systematic.csv)".into(),
            y_label: "|change of the steady-state mean|".into(),
            log_x: true,
            log_y: true,
            series: vec![
                Series {
                    label: "total energy per particle".into(),
                    points: points(|r| r.energy_change),
                    line: false,
                },
                law(2, "energy if error ~ dt^2"),
                law(1, "energy if error ~ dt"),
                Series {
                    label: "stress trace".into(),
                    points: points(|r| r.trace_change),
                    line: false,
                },
            ],
        };
        save(&fig, &dir.join("systematic"))
    }
}

/// A new simulation at time step `dt` from `start`, set up as `reference` was.
fn restart(reference: &Prepared, start: &World, dt: f64) -> Result<Box<dyn Simulation>> {
    let run = &reference.scene.run;
    let setup = Setup {
        world: start.clone(),
        dt: Some(dt),
        steps_per_contact: run.steps_per_contact,
        allow_coarse_dt: run.allow_coarse_dt,
        skin: run.skin * reference.context.diameter,
        inner_skin: run.inner_skin() * reference.context.diameter,
        thermostat: reference.scene.thermostat.clone(),
        reduced_mass: 0.5 * reference.context.mass,
        // Read only for a law's contact time; the Hoover law has none.
        max_approach_speed: run.max_approach_speed.unwrap_or(f64::INFINITY),
    };
    let sim = reference.scene.law.instantiate(setup)?;
    ensure!(
        sim.dt() == dt,
        "the restarted engine chose dt = {}",
        sim.dt()
    );
    Ok(sim)
}

/// Step through one segment, sampling every `every` steps; the means of the
/// total energy per particle and of the stress trace over the samples after
/// the first [`SKIPPED_SAMPLES`].
fn segment(sim: &mut dyn Simulation, every: u64) -> (f64, f64) {
    let (mut energy, mut trace) = (0.0, 0.0);
    for k in 0..SEGMENT_SAMPLES {
        for _ in 1..every {
            sim.step(false);
        }
        sim.step(true);
        if k >= SKIPPED_SAMPLES {
            let w = sim.world();
            let pairs = sim.pairs();
            let kinetic = w.peculiar_kinetic_energy();
            let virial = pairs.virial;
            energy += (kinetic + pairs.stored_energy) / w.particles.len() as f64;
            // The trace of sum m c c is twice the kinetic energy.
            trace += (2.0 * kinetic + virial.x_axis.x + virial.y_axis.y + virial.z_axis.z)
                / w.cell.volume();
        }
    }
    let n = (SEGMENT_SAMPLES - SKIPPED_SAMPLES) as f64;
    (energy / n, trace / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A summary whose tensors hold Hoover's values plus `shift`, with error `stderr`.
    fn summary(shift: f64, stderr: f64) -> Value {
        let mut tensors = json!({});
        for name in ["stress_kinetic", "stress_collisional"] {
            let (mean, error) = ([[0.0f64; 3]; 3], [[stderr; 3]; 3]);
            tensors[name] = json!({"mean": mean, "stderr": error});
        }
        for r in &TABLE_1 {
            tensors[r.tensor]["mean"][r.row][r.col] = json!(r.hoover + shift);
        }
        json!({
            "tensors": tensors,
            "quantities": {"total_energy_per_particle": {"mean": 3.65, "stderr": 0.002}},
            "production_time": 100.0,
            "wall_seconds": 5.0,
        })
    }

    #[test]
    fn deviations_are_in_combined_standard_errors() {
        let v = Validation::from_summary(&summary(0.01, 0.003)).expect("complete summary");
        let kinetic = &v.components[0];
        assert!((kinetic.deviation_sigmas - 0.01 / 0.003f64.hypot(KINETIC_SIGMA)).abs() < 1e-12);
        let potential = &v.components[4];
        assert!(
            (potential.deviation_sigmas - 0.01 / 0.003f64.hypot(POTENTIAL_SIGMA)).abs() < 1e-12
        );
        // 0.01 is 2.8 combined sigmas for the kinetic parts, 1.7 for the potential.
        assert!(v.components.iter().all(Component::passes));
        let energy = (3.65 - HOOVER_ENERGY) / 0.002f64.hypot(hoover_energy_sigma());
        assert!((v.total_energy_per_particle.deviation_sigmas - energy).abs() < 1e-9);
        // The derived uncertainty: (V/N) sqrt(3) 0.005 / 12 at number density 0.6 sqrt 2.
        assert!((hoover_energy_sigma() - 0.000850).abs() < 1e-6);
        assert!(
            !Validation::from_summary(&summary(0.02, 0.003))
                .unwrap()
                .passes()
        );
    }

    #[test]
    fn a_component_whose_error_did_not_level_off_is_marked() {
        let clean = Validation::from_summary(&summary(0.01, 0.003)).unwrap();
        assert!(clean.components.iter().all(|c| c.plateau));
        assert!(!clean.render().contains(NO_PLATEAU_NOTE));
        let mut s = summary(0.01, 0.003);
        let first = &TABLE_1[0];
        s["tensors"][first.tensor]["plateau"] = serde_json::to_value([[true; 3]; 3]).unwrap();
        s["tensors"][first.tensor]["plateau"][first.row][first.col] = json!(false);
        let v = Validation::from_summary(&s).unwrap();
        assert!(!v.components[0].plateau && v.components[1..].iter().all(|c| c.plateau));
        let table = v.render();
        let row = table.lines().find(|l| l.starts_with(first.name)).unwrap();
        assert!(row.contains('†'), "{row}");
        assert!(table.contains(NO_PLATEAU_NOTE));
    }

    #[test]
    fn json_has_the_documented_shape() {
        let v = Validation::from_summary(&summary(0.0, 0.001)).unwrap();
        let j = serde_json::to_value(&v).unwrap();
        let names: Vec<&str> = j["components"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, TABLE_1.map(|r| r.name));
        for key in [
            "ours",
            "stderr",
            "hoover",
            "walton_braun",
            "deviation_sigmas",
        ] {
            assert!(j["components"][0][key].is_number(), "{key}");
        }
        for key in ["ours", "stderr", "hoover", "walton_braun"] {
            assert!(j["total_energy_per_particle"][key].is_number(), "{key}");
        }
        assert_eq!(j["time"], json!(100.0));
        assert_eq!(j["wall_seconds"], json!(5.0));
    }

    #[test]
    fn the_observed_order_is_exact_for_a_single_power() {
        for p in [1, 2] {
            // Segments whose means follow X(dt) = 3 + 50 dt^p, with noise common
            // to all steps (as in paired segments) that the differences cancel.
            let means: Vec<SegmentMeans> = TIME_STEPS
                .iter()
                .map(|dt| {
                    let x: Vec<f64> = (0..SEGMENTS)
                        .map(|k| 3.0 + 50.0 * dt.powi(p) + 0.01 * (k as f64).sin())
                        .collect();
                    SegmentMeans {
                        trace: x.iter().map(|v| 2.0 * v).collect(),
                        energy: x,
                        steps: 0,
                        wall_seconds: 0.0,
                    }
                })
                .collect();
            let s = Systematic::from_segments(&means);
            for r in &s.rows[..2] {
                let order = r.energy_order.expect("two finer steps");
                assert!((order.mean - f64::from(p)).abs() < 1e-9, "{p}: {order:?}");
                assert!(order.stderr < 1e-9);
                assert_eq!(r.trace_order.map(|o| o.mean.round()), Some(f64::from(p)));
            }
            assert!(s.rows[2].energy_order.is_none());
            let expected = 50.0 * (TIME_STEPS[0].powi(p) - TIME_STEPS[3].powi(p));
            assert!((s.rows[0].energy_change.mean - expected).abs() < 1e-12);
        }
    }

    #[test]
    fn the_fitted_exponent_of_a_power_law_is_its_power() {
        let points: Vec<(f64, f64)> = PRODUCTION_TIMES
            .iter()
            .map(|t| (t.ln(), (0.1 * t.powf(-0.5)).ln()))
            .collect();
        assert!((slope(&points) + 0.5).abs() < 1e-12);
    }
}
