//! Energy densities, the collision rate and the energy budget under shear.
//!
//! * `kinetic_energy_density = (1/V) sum (1/2) m c^2` and
//!   `potential_energy_density = (1/V) sum_pairs U` (energy per volume; `U` is
//!   the energy a pair stores: recoverable spring energy or potential);
//!   `total_energy_per_particle = (KE + KE_rot + U) / N`; with a law that
//!   spins the spheres, also `rotational_energy_density = (1/V) sum (1/2) I
//!   w^2`.
//! * `collision_rate`: collisions each particle undergoes per unit time
//!   (twice the contacts begun, per particle; the Enskog collision frequency).
//! * In steady shear without a thermostat the shear work rate per volume,
//!   `-p_yx gdot` (see [`EnergyBooks`](crate::stress::EnergyBooks)), equals the dissipation rate per volume. Both are reported
//!   (`shear_work_rate`, `dissipation_rate`), and their relative difference
//!   `energy_budget_closure = (work - dissipation) / work`, with an error
//!   that accounts for the energy the run holds ([`budget_closure`]).
//! * `contacts_per_particle`: pairs with a non-zero force per particle (half
//!   the mean coordination number: each contact touches two particles).
//! * `largest_overlap_over_diameter`: the largest pair overlap over all samples,
//!   in diameters (how close the run is to the rigid limit).

use crate::blocking::{Blocked, blocked_coarsest, derived, mean};
use crate::record::Columns;
use crate::stress::energy_books;
use serde::{Deserialize, Serialize};
use shearcell_core::observer::{Estimate, Observer, ObserverContext, ObserverSpec, Report, Sample};

/// Scene entry `[[observers]] type = "energy"`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnergySpec {
    /// Sample every this many steps (default: the run's `sample_every`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u64>,
}

/// The column of the rotational energy density, recorded only with spins.
const ROTATIONAL: &str = "rotational_energy_density";

/// The per-sample columns, each reported as a mean with its error (and
/// [`ROTATIONAL`] after them with spins).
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
            columns: Columns::new(RECORDED.into_iter().chain(ctx.spins.then_some(ROTATIONAL))),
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
        let books = energy_books(s, v);
        self.largest_overlap = self.largest_overlap.max(s.pairs.max_overlap.0);
        let (t0, d0, c0) = self
            .last
            .replace((s.time, s.dissipated, s.collisions))
            .unwrap_or_default();
        let span = s.time - t0;
        let dissipation = (s.dissipated - d0) / (span * v);
        // Each contact is a collision for both of its particles.
        let collisions = 2.0 * (s.collisions - c0) as f64 / (span * n);
        let row = [
            books.kinetic / v,
            s.pairs.stored_energy / v,
            -books.p_yx * self.ctx.shear_rate,
            dissipation,
            collisions,
            s.pairs.active_pairs as f64 / n,
            books.rotational / v,
        ];
        self.columns
            .push(&row[..RECORDED.len() + self.ctx.spins as usize]);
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
        for name in c.names() {
            r.quantities.insert(name.into(), c.estimate(name));
        }
        let per_particle = self.ctx.volume / self.ctx.particles as f64;
        r.quantities.insert(
            "total_energy_per_particle".into(),
            derived(&held_columns(c), |m| m.iter().sum::<f64>() * per_particle),
        );
        if self.ctx.shear_rate > 0.0 {
            let span = self.every as f64 * self.ctx.dt;
            r.quantities
                .insert("energy_budget_closure".into(), budget_closure(c, span));
        }
        r.extra.insert(
            "largest_overlap_over_diameter".into(),
            serde_json::json!(self.largest_overlap / self.ctx.diameter),
        );
        c.export(r);
    }
}

/// `(<w> - <d>) / <w>` of the shear work rate `w` (at each sample) and the
/// dissipation rate `d` (over the `span` before it), with its error.
///
/// The difference does not fluctuate like a stationary series: over each
/// span, the work done minus the energy dissipated is the change of the
/// energy held, `e = (kinetic + stored + rotational) / V`, so `w - d`
/// telescopes, and
/// blocking it as it stands reads the largest error of its levels, about
/// five times the seed-to-seed spread of the default scene (an audit, four
/// seeds: closures 0.0013, 0.0009, -0.0003, -0.0019 against +-0.0078 each).
/// So it is split into the residual of each span's balance,
/// `r_t = w_t - d_t - (e_t - e_{t-1}) / span` (the work sampled at an
/// instant against its mean over the span, and the integrator's error), and
/// the change of `e`
/// from the first sample to the last, whose error is that of two
/// independent draws, `sqrt(2 var(e))`, over the time between them. The
/// residual is anti-correlated from span to span (in the default scene its
/// blocked errors fall from 3.3e-3 to 1.5e-4 over eleven levels), so its
/// coarsest level is read ([`blocked_coarsest`]). Four seeds of the default
/// scene: 0.0013, 0.0009, -0.0003, -0.0019, each +- 0.0008 to 0.0012.
///
/// It assumes production starts in the steady state (the warm-up's job):
/// from an energy twice its steady value the closure is biased by several
/// of these errors (a helper's simulation: -0.012 against +- 0.003). And a
/// drift of the residual slower than the coarsest blocks is missed, as for
/// any blocked error; the residual's falling blocking curve reads as a
/// plateau all the same.
pub fn budget_closure(c: &Columns, span: f64) -> Estimate {
    let (w, d) = (c.get("shear_work_rate"), c.get("dissipation_rate"));
    let held = held_columns(c);
    let e: Vec<f64> = (0..w.len())
        .map(|t| held.iter().map(|col| col[t]).sum())
        .collect();
    let (work, value) = (mean(w), (mean(w) - mean(d)) / mean(w));
    if e.len() < 3 {
        return Estimate {
            mean: value,
            stderr: f64::INFINITY,
            plateau: false,
        };
    }
    // The closure's change per unit of w - d, as the delta method has it:
    // (1 - closure) w - d, over the work.
    let residual: Vec<f64> = (1..e.len())
        .map(|t| (w[t] - d[t] - (e[t] - e[t - 1]) / span - value * w[t]) / work)
        .collect();
    let Blocked { stderr, plateau } = blocked_coarsest(&residual);
    let held = (e.len() - 1) as f64 * span * work;
    let ends = (2.0 * variance(&e)).sqrt() / held;
    Estimate {
        mean: value,
        stderr: stderr.hypot(ends),
        plateau,
    }
}

/// The columns of the energy held per volume: kinetic, stored, and
/// rotational when recorded.
fn held_columns(c: &Columns) -> Vec<&[f64]> {
    let mut held = vec![
        c.get("kinetic_energy_density"),
        c.get("potential_energy_density"),
    ];
    if c.names().any(|n| n == ROTATIONAL) {
        held.push(c.get(ROTATIONAL));
    }
    held
}

fn variance(x: &[f64]) -> f64 {
    let m = mean(x);
    x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs of a made-up steady shear whose budget closes up to a residual:
    /// the energy held follows an AR(1) process (correlated over 20
    /// samples), the work fluctuates around 2, and each span's dissipation is
    /// the work less the change of the energy held and a residual that is
    /// part white, part anti-correlated from span to span (`a_t - a_{t-1}`,
    /// as the work sampled at an instant is against its mean over a span).
    /// The residual's error dominates: blocking it at its finest level, or
    /// leaving it out, or not dividing by the work, is off by 1.7, 0.3 or 2.
    fn run(seed: u64, n: usize, span: f64) -> Columns {
        let mut s = seed;
        let mut normal = || {
            let mut g = -6.0;
            for _ in 0..12 {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                g += (s >> 11) as f64 / (1u64 << 53) as f64;
            }
            g
        };
        let mut c = Columns::new(RECORDED);
        // Drawn from its steady spread, as production starts in steady shear.
        let (a, innovation) = (0.95f64, 0.002f64);
        let mut held = (innovation.powi(2) / (1.0 - a * a)).sqrt() * normal();
        let mut jitter = 0.05 * normal();
        for _ in 0..n {
            let before = (held, jitter);
            held = a * held + innovation * normal();
            jitter = 0.05 * normal();
            let residual = jitter - before.1 + 0.05 * normal();
            let work = 2.0 + 0.3 * normal();
            let dissipation = work - (held - before.0) / span - residual;
            c.push(&[0.5 + held, 0.01, work, dissipation, 0.0, 0.0]);
        }
        c
    }

    #[test]
    fn the_budget_closures_error_matches_the_spread_of_independent_runs() {
        let (runs, n, span) = (200, 4096, 0.01);
        let got: Vec<Estimate> = (1..=runs)
            .map(|k| budget_closure(&run(k, n, span), span))
            .collect();
        let closures: Vec<f64> = got.iter().map(|e| e.mean).collect();
        let spread = variance(&closures).sqrt();
        let mut errors: Vec<f64> = got.iter().map(|e| e.stderr).collect();
        errors.sort_by(f64::total_cmp);
        let typical = errors[runs as usize / 2];
        // The spread of 200 runs is known to about 5 %; each error to about
        // 9 % (its coarsest level has 63 blocks), their median better.
        assert!(
            (typical / spread - 1.0).abs() < 0.2,
            "error {typical} against a spread of {spread}"
        );
        // Blocking w - d as it stands (the delta method on the two means)
        // reads several times the spread.
        let c = run(1, n, span);
        let naive = derived(
            &[c.get("shear_work_rate"), c.get("dissipation_rate")],
            |m| (m[0] - m[1]) / m[0],
        );
        assert!(naive.stderr > 3.0 * spread, "{} vs {spread}", naive.stderr);
    }
}
