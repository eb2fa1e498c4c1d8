//! The energy balance of a sheared run, step by step.
//!
//! Under Lees-Edwards shear the peculiar energy `E = sum (1/2) m c^2 + sum
//! (1/2) I w^2 + U` (spins only for a law that has them) obeys `dE/dt =
//! -gdot V p_yx - dD/dt` exactly, `D` the energy dissipated by contacts and
//! `p_yx` the x momentum flux across planes of constant y (`p_xy` for
//! central forces). This observer samples `p_yx` every step, integrates the
//! shear work `W = -gdot V int p_yx dt` (trapezoid rule) over production and reports
//! the relative residual `energy_balance_residual = (W - dD - dE) / W`. It is
//! not a statistical estimate: it measures how well the integrator keeps the
//! books (it shrinks with the time step), in runs of any length.

use crate::stress::energy_books;
use serde::{Deserialize, Serialize};
use shearcell_core::observer::{Estimate, Observer, ObserverContext, ObserverSpec, Report, Sample};

/// Scene entry `[[observers]] type = "energy_balance"`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnergyBalanceSpec {}

#[typetag::serde(name = "energy_balance")]
impl ObserverSpec for EnergyBalanceSpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        Box::new(EnergyBalance {
            volume: ctx.volume,
            shear_rate: ctx.shear_rate,
            books: Books::default(),
        })
    }
}

/// Running sums of the balance.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct Books {
    /// Energy and dissipation at the first sample.
    first: Option<(f64, f64)>,
    /// Energy and dissipation at the last sample.
    last: (f64, f64),
    /// Time and p_yx at the last sample.
    previous: Option<(f64, f64)>,
    /// Shear work so far.
    work: f64,
}

/// Integrates the shear work and compares it with dissipation and energy change.
pub struct EnergyBalance {
    volume: f64,
    shear_rate: f64,
    books: Books,
}

impl Observer for EnergyBalance {
    fn name(&self) -> &str {
        "energy_balance"
    }

    fn every(&self) -> u64 {
        1
    }

    fn observe(&mut self, s: &Sample<'_>) {
        let books = energy_books(s, self.volume);
        let held = books.kinetic + books.rotational + s.pairs.stored_energy;
        let now = (held, s.dissipated);
        let b = &mut self.books;
        if let Some((t0, p0)) = b.previous {
            b.work -= self.shear_rate * self.volume * 0.5 * (p0 + books.p_yx) * (s.time - t0);
        }
        b.first.get_or_insert(now);
        b.last = now;
        b.previous = Some((s.time, books.p_yx));
    }

    fn report(&self, r: &mut Report) {
        let b = &self.books;
        let Some((e0, d0)) = b.first else { return };
        let (e1, d1) = b.last;
        let exact = Estimate::exact;
        r.quantities.insert("shear_work".into(), exact(b.work));
        r.quantities
            .insert("energy_dissipated".into(), exact(d1 - d0));
        r.quantities.insert("energy_change".into(), exact(e1 - e0));
        if b.work != 0.0 {
            let residual = (b.work - (d1 - d0) - (e1 - e0)) / b.work;
            r.quantities
                .insert("energy_balance_residual".into(), exact(residual));
        }
    }

    fn save(&self) -> Option<serde_json::Value> {
        serde_json::to_value(self.books).ok()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        self.books = serde_json::from_value(state).map_err(|e| e.to_string())?;
        Ok(())
    }
}
