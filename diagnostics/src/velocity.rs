//! The deviatoric (peculiar) velocity: `<c^2>` total and per component.
//!
//! `<v^2> = < (1/N) sum |c_i|^2 >` with `c_i = v_i - gdot y_i e_x` (velocity^2
//! units). Derived: `rms_velocity = <v^2>^(1/2)`, the velocity ratio
//! `R = sigma gdot / <v^2>^(1/2)`, the granular temperature `T = <v^2>/3` and
//! `T* = T / (sigma^2 gdot^2)`.
//!
//! With a law that spins the spheres, also the mean spin `mean_spin_{x,y,z}
//! = <(1/N) sum w_i>` and `spin_sq = <(1/N) sum |w_i|^2>` (radians^2 per
//! time^2), and `mean_spin_z_reduced = <w_z> / gdot`: a sheared assembly
//! turns, on average, with half the flow's vorticity, `-1/2`.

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
            columns: Columns::new(
                RECORDED
                    .into_iter()
                    .chain(SPIN.into_iter().filter(|_| ctx.spins)),
            ),
        })
    }
}

/// The columns recorded after [`RECORDED`] with spins.
const SPIN: [&str; 4] = ["mean_spin_x", "mean_spin_y", "mean_spin_z", "spin_sq"];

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
        let mut row = vec![sq.x, sq.y, sq.z, sum.x, sum.y, sum.z];
        if self.ctx.spins {
            let spin = &s.particles.spin;
            let mean = spin.iter().sum::<shearcell_core::DVec3>() / n;
            let sq = spin.iter().map(|w| w.length_squared()).sum::<f64>() / n;
            row.extend([mean.x, mean.y, mean.z, sq]);
        }
        self.columns.push(&row);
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
        for name in c.names() {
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
            if self.ctx.spins {
                r.quantities.insert(
                    "mean_spin_z_reduced".into(),
                    derived(&[c.get("mean_spin_z")], |m| m[0] / gdot),
                );
            }
        }
        c.export(r);
    }
}
