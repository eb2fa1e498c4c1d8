//! `coordination`: an observer of this example's own, which the `shearcell`
//! binary does not link (so scene files know its name only through
//! `my-shearcell`): the mean coordination number `z = 2 C / N`, C the pairs
//! with a non-zero force, N the particles, with its block-averaged error.
//!
//! ```toml
//! [[observers]]
//! type = "coordination"
//! every = 20        # steps between samples (default: the run's sample_every)
//! ```

use serde::{Deserialize, Serialize};
use shearcell_core::observer::{Observer, ObserverContext, ObserverSpec, Report, Sample};
use shearcell_diagnostics::record::Columns;

/// Scene entry `[[observers]] type = "coordination"`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoordinationSpec {
    /// Steps between samples.
    pub every: Option<u64>,
}

#[typetag::serde(name = "coordination")]
impl ObserverSpec for CoordinationSpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        Box::new(Coordination {
            every: self.every.unwrap_or(ctx.sample_every).max(1),
            particles: ctx.particles as f64,
            z: Columns::new(["coordination_number"]),
        })
    }
}

/// Samples `z = 2 C / N`.
pub struct Coordination {
    every: u64,
    particles: f64,
    z: Columns,
}

impl Observer for Coordination {
    fn name(&self) -> &str {
        "coordination"
    }

    fn every(&self) -> u64 {
        self.every
    }

    fn observe(&mut self, s: &Sample<'_>) {
        self.z
            .push(&[2.0 * s.pairs.active_pairs as f64 / self.particles]);
    }

    fn report(&self, r: &mut Report) {
        if !self.z.is_empty() {
            let z = self.z.estimate("coordination_number");
            r.quantities.insert("coordination_number".into(), z);
        }
    }

    fn save(&self) -> Option<serde_json::Value> {
        self.z.save()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        self.z.restore_json(state)
    }
}
