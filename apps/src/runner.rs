//! Run one scene: prepare, step with progress, gather the summary, write files.

use crate::output::{timeseries_csv, write_atomic};
use anyhow::{Context, Result};
use serde_json::{Value, json};
use shearcell_core::config::Scene;
use shearcell_core::observer::Estimate;
use shearcell_core::prepare::{Prepared, prepare};
use shearcell_core::run::{Progress, RunOutcome, report, run};
use shearcell_diagnostics::theory::{RadialDistribution, lun_simple_shear};
use std::path::{Path, PathBuf};

/// The scene `shearcell run` uses when given none.
pub const DEFAULT_SCENE: &str = include_str!("../../scenes/default.toml");

/// Read and parse a scene file, or the embedded default.
pub fn load_scene(path: Option<&Path>) -> Result<Scene> {
    let text = match path {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?
        }
        None => DEFAULT_SCENE.to_string(),
    };
    let name = path.map_or("the default scene".into(), |p| p.display().to_string());
    Scene::from_toml(&text).with_context(|| format!("in {name}"))
}

/// How to show progress.
pub trait ProgressSink {
    /// Called every so many steps.
    fn update(&mut self, p: Progress);
}

impl<F: FnMut(Progress)> ProgressSink for F {
    fn update(&mut self, p: Progress) {
        self(p)
    }
}

/// Prepare and run a scene; returns the summary (as written to `summary.json`)
/// and the run's time series as CSV.
pub fn execute(scene: Scene, progress: &mut dyn ProgressSink) -> Result<(Value, String)> {
    let mut prepared = prepare(scene)?;
    tracing::info!(
        law = prepared.sim.law_name(),
        dt = prepared.sim.dt(),
        warmup_steps = prepared.plan.warmup_steps,
        production_steps = prepared.plan.production_steps,
        "prepared"
    );
    let outcome = run(&mut prepared, &mut |p| progress.update(p));
    Ok(summarize(&prepared, &outcome))
}

/// The summary of a finished run.
pub fn summarize(p: &Prepared, outcome: &RunOutcome) -> (Value, String) {
    let mut rep = report(p);
    let nu = p.scene.system.solids_fraction;
    rep.quantities.insert(
        "solids_fraction".into(),
        Estimate {
            mean: nu,
            stderr: 0.0,
        },
    );
    let sim = p.sim.as_ref();
    let mut config = serde_json::to_value(&p.scene).unwrap_or(Value::Null);
    config["resolved"] = json!({
        "dt": sim.dt(),
        "contact_time": sim.contact_time(),
        "steps_per_contact": sim.contact_time().map(|t| t / sim.dt()),
        "cell_edge": sim.world().cell.length.x,
        "mass": p.context.mass,
        "material_density": p.context.material_density,
        "warmup_steps": p.plan.warmup_steps,
        "production_steps": p.plan.production_steps,
    });
    let mut summary = json!({
        "shearcell_version": env!("CARGO_PKG_VERSION"),
        "config": config,
        "complete": true,
        "steps": outcome.steps,
        "simulated_time": outcome.simulated_time,
        "production_time": outcome.production_time,
        "wall_seconds": outcome.wall_seconds,
        "particle_steps_per_second": outcome.steps as f64 * p.context.particles as f64 / outcome.wall_seconds.max(1e-9),
        "neighbour_list_builds": sim.list_builds(),
        "history_bytes": sim.history_bytes(),
        "quantities": rep.quantities,
        "tensors": rep.tensors,
    });
    for (k, v) in &rep.extra {
        summary[k] = v.clone();
    }
    if let Some(e) = p
        .scene
        .law
        .restitution()
        .filter(|_| p.scene.system.shear_rate > 0.0)
    {
        let t = lun_simple_shear(e, nu, RadialDistribution::CarnahanStarling);
        summary["theory"] = json!({
            "model": "Lun et al. (1984), Carnahan-Starling g0",
            "restitution": e,
            "p_yy_reduced": t.p_yy_reduced,
            "p_xy_reduced": t.p_xy_reduced,
            "pressure_reduced": t.pressure_reduced,
            "friction_ratio": t.friction_ratio,
            "velocity_ratio": t.velocity_ratio,
            "temperature_reduced": t.temperature_reduced,
        });
    }
    (summary, timeseries_csv(&rep))
}

/// Default output folder for a scene: `out/<name>/`.
pub fn default_out_dir(scene: &Scene) -> PathBuf {
    PathBuf::from("out").join(&scene.name)
}

/// Write `summary.json` and `timeseries.csv` into `dir`.
pub fn write_outputs(dir: &Path, summary: &Value, timeseries: &str) -> Result<()> {
    write_atomic(
        &dir.join("summary.json"),
        serde_json::to_string_pretty(summary)?.as_bytes(),
    )?;
    write_atomic(&dir.join("timeseries.csv"), timeseries.as_bytes())?;
    Ok(())
}
