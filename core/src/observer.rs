//! Step events and the observer interface.
//!
//! The run loop asks each observer, before a step, whether it is due; only
//! when a due observer needs pair sums does the step tally the virial and the
//! stored energy. After the step it hands due observers a [`Sample`].

use crate::cell::LeesEdwardsCell;
use crate::forces::PairTotals;
use crate::particles::Particles;
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};
use std::cell::OnceCell;
use std::collections::BTreeMap;
use std::fmt::Debug;
use std::path::PathBuf;

/// The state after a step, as observers see it.
pub struct Sample<'a> {
    /// Steps taken since the start of the run.
    pub step: u64,
    /// Simulated time.
    pub time: f64,
    /// Wall-clock seconds since the start of the run.
    pub wall_seconds: f64,
    /// The cell (with its current Lees-Edwards offset).
    pub cell: &'a LeesEdwardsCell,
    /// The particles.
    pub particles: &'a Particles,
    /// Pair sums of this step; the tallied fields are filled only when an
    /// observer due at this step asked for them.
    pub pairs: &'a PairTotals,
    /// Energy dissipated by contacts since the start of the run.
    pub dissipated: f64,
    /// Contacts begun since the start of the run.
    pub collisions: u64,
    /// The sums over the peculiar velocities, once
    /// [`peculiar_sums`](Self::peculiar_sums) has computed them (build a
    /// sample with it empty: `Default::default()`).
    pub peculiar: OnceCell<PeculiarSums>,
}

/// Sums over the particles' peculiar velocities `c_i = v_i - shear_rate y_i
/// e_x`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeculiarSums {
    /// The kinetic tensor `K = sum_i m_i c_i c_i` (mass times velocity
    /// squared; not divided by the volume).
    pub kinetic: DMat3,
    /// `sum_i c_i^2`, component by component (velocity squared).
    pub squares: DVec3,
    /// `sum_i c_i` (velocity).
    pub sum: DVec3,
}

impl PeculiarSums {
    /// Nothing summed yet (not `DMat3::default()`, which is the identity).
    pub const ZERO: Self = Self {
        kinetic: DMat3::ZERO,
        squares: DVec3::ZERO,
        sum: DVec3::ZERO,
    };
}

impl<'a> Sample<'a> {
    /// A sample of a state made by hand (in a test, a tool): at `step` and
    /// `time`, nothing dissipated or begun before it, no wall-clock time.
    pub fn of_state(
        (step, time): (u64, f64),
        cell: &'a LeesEdwardsCell,
        particles: &'a Particles,
        pairs: &'a PairTotals,
    ) -> Self {
        Self {
            step,
            time,
            wall_seconds: 0.0,
            cell,
            particles,
            pairs,
            dissipated: 0.0,
            collisions: 0,
            peculiar: OnceCell::new(),
        }
    }

    /// The sums over the peculiar velocities: one pass over the particles
    /// per sample, kept for every observer that asks (the stress, energy,
    /// thermo and balance observers need the kinetic tensor, the velocity
    /// observer the rest).
    pub fn peculiar_sums(&self) -> PeculiarSums {
        *self.peculiar.get_or_init(|| {
            let p = self.particles;
            let mut s = PeculiarSums::ZERO;
            for ((r, v), m) in p.position.iter().zip(&p.velocity).zip(&p.mass) {
                let c = self.cell.peculiar(*r, *v);
                s.kinetic += DMat3::from_cols(c * (m * c.x), c * (m * c.y), c * (m * c.z));
                s.squares += c * c;
                s.sum += c;
            }
            s
        })
    }

    /// The kinetic tensor of [`PeculiarSums`].
    pub fn kinetic_tensor(&self) -> DMat3 {
        self.peculiar_sums().kinetic
    }
}

/// A mean with its standard error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean.
    pub stderr: f64,
    /// Whether the error's estimate levelled off (the blocking analysis of
    /// `shearcell_diagnostics::blocking` found a plateau). When not, the
    /// series stays correlated over times not short against the run, and the
    /// error is a lower bound: run longer.
    #[serde(default = "levelled")]
    pub plateau: bool,
}

fn levelled() -> bool {
    true
}

impl Default for Estimate {
    /// Zero, exactly.
    fn default() -> Self {
        Self::exact(0.0)
    }
}

impl Estimate {
    /// A value known exactly (no error).
    pub fn exact(mean: f64) -> Self {
        Self {
            mean,
            stderr: 0.0,
            plateau: true,
        }
    }
}

/// Nine components with their standard errors, row-major (`[row][column]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TensorEstimate {
    /// Means.
    pub mean: [[f64; 3]; 3],
    /// Standard errors.
    pub stderr: [[f64; 3]; 3],
    /// Whether each error levelled off (see [`Estimate::plateau`]).
    #[serde(default = "all_levelled")]
    pub plateau: [[bool; 3]; 3],
}

fn all_levelled() -> [[bool; 3]; 3] {
    [[true; 3]; 3]
}

impl Default for TensorEstimate {
    /// Zero, exactly.
    fn default() -> Self {
        Self {
            mean: [[0.0; 3]; 3],
            stderr: [[0.0; 3]; 3],
            plateau: all_levelled(),
        }
    }
}

/// What observers contribute to a run's summary.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Report {
    /// Scalar results by name.
    pub quantities: BTreeMap<String, Estimate>,
    /// Tensor results by name.
    pub tensors: BTreeMap<String, TensorEstimate>,
    /// Per-sample series for `timeseries.csv`, by column name.
    pub series: BTreeMap<String, Vec<f64>>,
    /// Anything else, keyed by name at the top level of `summary.json`.
    pub extra: BTreeMap<String, serde_json::Value>,
    /// Small files of the observer's own (e.g. `g_of_r.csv`), by plain file
    /// name, with their contents; the command line writes them into the run's
    /// output folder beside `summary.json`. (Large files are streamed by the
    /// observer itself into [`ObserverContext::output_dir`].)
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub files: BTreeMap<String, String>,
}

/// A diagnostic that receives step events.
pub trait Observer: Send {
    /// Name used in reports and logs.
    fn name(&self) -> &str;
    /// Observe every this many steps: production step k (counted from 1 at
    /// the first production step) when k is a multiple of it, and, for an
    /// observer that [`samples_warmup`](Self::samples_warmup), warm-up step
    /// g (from 1 at the run's first step) when g is.
    fn every(&self) -> u64;
    /// Whether the observer also samples during the warm-up (a thermo log
    /// that shows the approach to the steady state, as LAMMPS prints one for
    /// every `run`); by default only production is observed.
    fn samples_warmup(&self) -> bool {
        false
    }
    /// Whether samples must carry pair sums (virial, stored energy).
    fn needs_pairs(&self) -> bool {
        true
    }
    /// The run goes on from where the observer stands: from its first step,
    /// or from the checkpoint it was [`restore`](Self::restore)d from. Bring
    /// the files it writes in line with that: a trajectory empties its file,
    /// or cuts it back to its length at the checkpoint (dropping what the run
    /// that stopped wrote after it). Done here, not when the scene is read or
    /// the checkpoint restored, so that a refused run or resume changes no
    /// file.
    fn start(&mut self) {}
    /// Production begins: the state just before the first production step.
    /// Pair sums in this sample are not tallied.
    fn begin(&mut self, _state: &Sample<'_>) {}
    /// Receive one sample.
    fn observe(&mut self, sample: &Sample<'_>);
    /// Add results to the report at the end of the run (or when it stops early).
    fn report(&self, report: &mut Report);
    /// Why the observer cannot do its job, if it cannot (an invalid parameter,
    /// a file it could not create or write). [`prepare`](crate::prepare) checks
    /// it once the observers are built, so such a scene fails before it runs;
    /// the command line checks it again after the run.
    fn failure(&self) -> Option<String> {
        None
    }
    /// The accumulated state, for checkpoints; `None` when this observer
    /// cannot be checkpointed (a run with it cannot be resumed).
    fn save(&self) -> Option<serde_json::Value> {
        None
    }
    /// The run this observer was built for was refused (another observer
    /// could not be built, or a resume could not be restored): undo what
    /// building it left behind (a trajectory removes the file it made, if it
    /// made one; the observer then reports a failure).
    fn abandon(&mut self) {}
    /// Continue from a state written by [`save`](Self::save).
    fn restore(&mut self, _state: serde_json::Value) -> Result<(), String> {
        Err(format!(
            "observer `{}` cannot resume from a checkpoint",
            self.name()
        ))
    }
}

/// Facts about the scene an observer may need when it is built.
#[derive(Clone, Debug)]
pub struct ObserverContext {
    /// Number of particles.
    pub particles: usize,
    /// Cell volume.
    pub volume: f64,
    /// Sphere diameter `sigma`.
    pub diameter: f64,
    /// Sphere mass `m`.
    pub mass: f64,
    /// Material density `rho_p = m / (pi sigma^3 / 6)`.
    pub material_density: f64,
    /// Shear rate.
    pub shear_rate: f64,
    /// Time step.
    pub dt: f64,
    /// The run's default sampling interval, in steps.
    pub sample_every: u64,
    /// Whether the spheres carry spins (a law with
    /// [`ContactLaw::SPINS`](crate::law::ContactLaw::SPINS)).
    pub spins: bool,
    /// The run's output folder, for observers that stream files of their own
    /// (trajectories); `None` when the caller keeps no files.
    pub output_dir: Option<PathBuf>,
}

/// An observer as named in a scene file (`[[observers]] type = "..."`).
#[typetag::serde(tag = "type")]
pub trait ObserverSpec: Debug + Send + Sync {
    /// Build the observer for a scene.
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer>;
    /// Whether the observer prints on stdout during the run (a thermo log);
    /// the command line then draws no progress bar, which would garble it.
    fn prints(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kinetic_tensor_sums_mass_times_peculiar_velocities_and_is_kept() {
        // Shear rate 2: at height y the flow is (2 y, 0, 0). Sphere 0 moves
        // with the flow (no peculiar velocity); sphere 1 (mass 3) has c =
        // (1, -2, 0) on top of it.
        let cell = LeesEdwardsCell::new(DVec3::splat(10.0), 2.0);
        let mut p = Particles::uniform(2, 1.0, 1.0);
        p.mass[1] = 3.0;
        p.position = vec![DVec3::new(1.0, 4.0, 2.0), DVec3::new(5.0, 1.5, 7.0)];
        p.velocity = vec![DVec3::new(8.0, 0.0, 0.0), DVec3::new(4.0, -2.0, 0.0)];
        let pairs = PairTotals::default();
        let s = Sample::of_state((0, 0.0), &cell, &p, &pairs);
        let k = s.kinetic_tensor();
        // Row a, column b: col(b)[a]. K = 3 (1, -2, 0)(1, -2, 0).
        let expected = [[3.0, -6.0, 0.0], [-6.0, 12.0, 0.0], [0.0, 0.0, 0.0]];
        for (a, row) in expected.iter().enumerate() {
            for (b, &e) in row.iter().enumerate() {
                assert_eq!(k.col(b)[a], e, "K[{a}][{b}]");
            }
        }
        let sums = s.peculiar.get().expect("kept for the next observer");
        assert_eq!(sums.kinetic, k);
        // c = 0 and (1, -2, 0).
        assert_eq!(sums.squares, DVec3::new(1.0, 4.0, 0.0));
        assert_eq!(sums.sum, DVec3::new(1.0, -2.0, 0.0));
    }
}
