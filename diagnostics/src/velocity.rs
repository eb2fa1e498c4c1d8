//! The deviatoric (peculiar) velocity: `<c^2>` total and per component.
//!
//! `<v^2> = < (1/N) sum |c_i|^2 >` with `c_i = v_i - gdot y_i e_x` (velocity^2
//! units). Derived: `rms_velocity = <v^2>^(1/2)`, the velocity ratio
//! `R = sigma gdot / <v^2>^(1/2)`, the granular temperature `T = <v^2>/3` and
//! `T* = T / (sigma^2 gdot^2)`.

use crate::blocking::derived;
use crate::record::Columns;
use serde::{Deserialize, Serialize};
use shearcell_core::observer::{Observer, ObserverContext, ObserverSpec, Report, Sample};

/// Scene entry `[[observers]] type = "velocity"`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocitySpec {
    /// Sample every this many steps (default: the run's `sample_every`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u64>,
}

/// The per-sample columns, each reported as a mean with its error.
const RECORDED: [&str; 6] = [
    "velocity_sq_x",
    "velocity_sq_y",
    "velocity_sq_z",
    "mean_peculiar_x",
    "mean_peculiar_y",
    "mean_peculiar_z",
];

#[typetag::serde(name = "velocity")]
impl ObserverSpec for VelocitySpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        Box::new(VelocityObserver {
            every: self.every.unwrap_or(ctx.sample_every),
            ctx: ctx.clone(),
            columns: Columns::new(RECORDED),
        })
    }
}

/// Records mean squared peculiar velocity components at each sample.
pub struct VelocityObserver {
    every: u64,
    ctx: ObserverContext,
    columns: Columns,
}

impl Observer for VelocityObserver {
    fn name(&self) -> &str {
        "velocity"
    }

    fn every(&self) -> u64 {
        self.every
    }

    fn needs_pairs(&self) -> bool {
        false
    }

    fn observe(&mut self, s: &Sample<'_>) {
        let sums = s.peculiar_sums();
        let n = s.particles.len() as f64;
        let (sq, sum) = (sums.squares / n, sums.sum / n);
        self.columns.push(&[sq.x, sq.y, sq.z, sum.x, sum.y, sum.z]);
    }

    fn save(&self) -> Option<serde_json::Value> {
        self.columns.save()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        self.columns.restore_json(state)
    }

    fn report(&self, r: &mut Report) {
        if self.columns.is_empty() {
            return;
        }
        let c = &self.columns;
        let (x, y, z) = (
            c.get("velocity_sq_x"),
            c.get("velocity_sq_y"),
            c.get("velocity_sq_z"),
        );
        for name in RECORDED {
            r.quantities.insert(name.into(), c.estimate(name));
        }
        let all = [x, y, z];
        r.quantities
            .insert("velocity_sq".into(), derived(&all, |m| m[0] + m[1] + m[2]));
        r.quantities.insert(
            "rms_velocity".into(),
            derived(&all, |m| (m[0] + m[1] + m[2]).sqrt()),
        );
        r.quantities.insert(
            "temperature".into(),
            derived(&all, |m| (m[0] + m[1] + m[2]) / 3.0),
        );
        let (sigma, gdot) = (self.ctx.diameter, self.ctx.shear_rate);
        if gdot > 0.0 {
            r.quantities.insert(
                "velocity_ratio".into(),
                derived(&all, |m| sigma * gdot / (m[0] + m[1] + m[2]).sqrt()),
            );
            r.quantities.insert(
                "temperature_reduced".into(),
                derived(&all, |m| {
                    (m[0] + m[1] + m[2]) / (3.0 * (sigma * gdot).powi(2))
                }),
            );
        }
        c.export(r);
    }
}
