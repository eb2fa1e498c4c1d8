//! Energy densities, the collision rate and the energy budget under shear.
//!
//! * `kinetic_energy_density = (1/V) sum (1/2) m c^2` and
//!   `potential_energy_density = (1/V) sum_pairs U` (energy per volume; `U` is
//!   the energy a pair stores: recoverable spring energy or potential);
//!   `total_energy_per_particle = (KE + U) / N`.
//! * `collision_rate`: collisions each particle undergoes per unit time
//!   (twice the contacts begun, per particle; the Enskog collision frequency).
//! * In steady shear without a thermostat the shear work rate per volume,
//!   `-p_xy gdot`, equals the dissipation rate per volume. Both are reported
//!   (`shear_work_rate`, `dissipation_rate`), and their relative difference
//!   `energy_budget_closure = (work - dissipation) / work`.
//! * `contacts_per_particle`: pairs with a non-zero force per particle (half
//!   the mean coordination number: each contact touches two particles).
//! * `largest_overlap_over_diameter`: the largest pair overlap over all samples,
//!   in diameters (how close the run is to the rigid limit).

use crate::blocking::derived;
use crate::record::Columns;
use crate::stress::shear_stress_and_kinetic_energy;
use serde::{Deserialize, Serialize};
use shearcell_core::observer::{Observer, ObserverContext, ObserverSpec, Report, Sample};

/// Scene entry `[[observers]] type = "energy"`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnergySpec {
    /// Sample every this many steps (default: the run's `sample_every`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u64>,
}

/// The per-sample columns, each reported as a mean with its error.
const RECORDED: [&str; 6] = [
    "kinetic_energy_density",
    "potential_energy_density",
    "shear_work_rate",
    "dissipation_rate",
    "collision_rate",
    "contacts_per_particle",
];

#[typetag::serde(name = "energy")]
impl ObserverSpec for EnergySpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        Box::new(EnergyObserver {
            every: self.every.unwrap_or(ctx.sample_every),
            ctx: ctx.clone(),
            columns: Columns::new(RECORDED),
            last: None,
            largest_overlap: 0.0,
        })
    }
}

/// Records energies and rates at each sample.
pub struct EnergyObserver {
    every: u64,
    ctx: ObserverContext,
    columns: Columns,
    /// Time, dissipated energy and collisions at the previous sample (or at
    /// the start of production).
    last: Option<(f64, f64, u64)>,
    /// Largest overlap seen on any sample.
    largest_overlap: f64,
}

impl Observer for EnergyObserver {
    fn name(&self) -> &str {
        "energy"
    }

    fn every(&self) -> u64 {
        self.every
    }

    fn begin(&mut self, s: &Sample<'_>) {
        self.last = Some((s.time, s.dissipated, s.collisions));
    }

    fn observe(&mut self, s: &Sample<'_>) {
        let v = self.ctx.volume;
        let n = self.ctx.particles as f64;
        let (p_xy, ke) = shear_stress_and_kinetic_energy(s, v);
        self.largest_overlap = self.largest_overlap.max(s.pairs.max_overlap.0);
        let (t0, d0, c0) = self
            .last
            .replace((s.time, s.dissipated, s.collisions))
            .unwrap_or_default();
        let span = s.time - t0;
        let dissipation = (s.dissipated - d0) / (span * v);
        // Each contact is a collision for both of its particles.
        let collisions = 2.0 * (s.collisions - c0) as f64 / (span * n);
        self.columns.push(&[
            ke / v,
            s.pairs.stored_energy / v,
            -p_xy * self.ctx.shear_rate,
            dissipation,
            collisions,
            s.pairs.active_pairs as f64 / n,
        ]);
    }

    fn save(&self) -> Option<serde_json::Value> {
        let saved = (&self.columns, self.last, self.largest_overlap);
        serde_json::to_value(saved).ok()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        let (columns, last, largest): (Columns, Option<(f64, f64, u64)>, f64) =
            serde_json::from_value(state).map_err(|e| e.to_string())?;
        self.columns.restore(columns)?;
        self.last = last;
        self.largest_overlap = largest;
        Ok(())
    }

    fn report(&self, r: &mut Report) {
        if self.columns.is_empty() {
            return;
        }
        let c = &self.columns;
        for name in RECORDED {
            r.quantities.insert(name.into(), c.estimate(name));
        }
        let per_particle = self.ctx.volume / self.ctx.particles as f64;
        r.quantities.insert(
            "total_energy_per_particle".into(),
            derived(
                &[
                    c.get("kinetic_energy_density"),
                    c.get("potential_energy_density"),
                ],
                |m| (m[0] + m[1]) * per_particle,
            ),
        );
        if self.ctx.shear_rate > 0.0 {
            r.quantities.insert(
                "energy_budget_closure".into(),
                derived(
                    &[c.get("shear_work_rate"), c.get("dissipation_rate")],
                    |m| (m[0] - m[1]) / m[0],
                ),
            );
        }
        r.extra.insert(
            "largest_overlap_over_diameter".into(),
            serde_json::json!(self.largest_overlap / self.ctx.diameter),
        );
        c.export(r);
    }
}
