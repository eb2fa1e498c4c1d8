//! # shearcell-spring-dashpot
//!
//! A linear spring-dashpot, the normal part of LAMMPS's `gran/hooke`, written
//! outside shearcell's own `models/` crate the way a user would add a law. It
//! needs nothing from shearcell but the public [`ContactLaw`] and [`LawSpec`]
//! traits, and one line in `apps/src/registry.rs` that links it.
//!
//! ## The law
//!
//! With overlap `alpha = (r_i + r_j) - r` (positive in contact) and approach
//! speed `v_n = d alpha / dt` (positive while closing), the normal force is
//!
//! `F = k_n alpha + gamma_n v_n`  (positive pushes the pair apart),
//!
//! a damped oscillator `m* alpha'' = -k_n alpha - gamma_n alpha'` for the
//! pair's reduced mass `m* = m_i m_j / (m_i + m_j)`. A head-on collision at
//! approach speed `v0` follows `alpha(t) = (v0/omega) exp(-zeta t) sin(omega t)`,
//! `zeta = gamma_n / (2 m*)`, `omega^2 = k_n/m* - zeta^2`, and ends when the
//! spheres separate geometrically (`alpha = 0`) at `t_c = pi/omega`, leaving at
//! `e v0` with `e = exp(-zeta t_c)`. So, from a contact time `t_c` and a
//! restitution `e` in (0, 1]:
//!
//! * `k_n = m* (pi^2 + ln^2 e) / t_c^2`,
//! * `gamma_n = -2 m* ln e / t_c`.
//!
//! Both are taken per pair from its reduced mass, so every pair, of any
//! masses, has the same `t_c` and `e` (LAMMPS likewise scales its damping by
//! the pair's mass; its stiffness is a fixed number instead).
//!
//! **Time-centred dashpot.** The pair loop hands the law the approach speed
//! of the drift, half a step behind the positions (velocity Verlet). Using it
//! as is (as LAMMPS does) makes the damping lag and lowers the restitution by
//! about `1.5 ln^2 e (dt / t_c)` (0.15 % at `e = 0.8`, 1.4 % at `e = 0.5` with
//! 50 steps per contact). Instead the dashpot acts on the approach speed at
//! the end of the step, `v_n' = v_n - (dt / 2m*) F`, which the second half-kick
//! gives an isolated pair: solving `F = k_n alpha + gamma_n v_n'` gives
//! `F = (k_n alpha + gamma_n v_n) / (1 + gamma_n dt / (2 m*))`. The restitution
//! is then within 0.02 % of `e` at `e = 0.5` (0.1 % at `e = 0.2`); as
//! `dt -> 0` both forms are the same law.
//!
//! **Tension.** Near the end of a contact the dashpot term outweighs the
//! spring and `F` turns slightly attractive (at `alpha -> 0`, `F -> -gamma_n e v0`).
//! This law keeps that tension, as LAMMPS's `gran/hooke` does: it is what makes
//! the restitution exactly the `e` above. Clamping `F >= 0` would end the
//! contact early and raise the restitution a little.
//!
//! **Energy.** The spring stores `k_n alpha^2 / 2` (reported as the pair's
//! energy). The dashpot force `gamma_n v_n` acts against the approach, so its
//! power is `gamma_n v_n'^2`; over one step it takes `gamma_n v_n'^2 dt`, which
//! is what each step reports as dissipated. Summed over a collision this is the
//! rectangle rule for `integral gamma_n v_n^2 dt = (1 - e^2) m* v0^2 / 2`, true
//! to the time-step error (0.1 % at 50 steps per contact).
//!
//! **History.** None: `History = ()` stores nothing per pair. A new contact is
//! recognised from the approach alone: the pair is new when its overlap one
//! step earlier, `alpha - v_n dt`, was not positive (the loop hands the law the
//! drift velocity of the step, so this is the previous overlap to first order
//! in `dt`).
//!
//! ## In a scene
//!
//! ```toml
//! [law]
//! type = "spring_dashpot"
//! contact_time = 3.0e-3   # t_c, time units
//! e = 0.8                 # restitution
//! ```
//!
//! The time step is then chosen from `t_c` like for any law (`run.steps_per_contact`).

use serde::{Deserialize, Serialize};
use shearcell_core::engine::Simulation;
use shearcell_core::error::{ConfigError, positive, restitution};
use shearcell_core::law::{ContactLaw, PairForce, PairState};
use shearcell_core::law_spec::{LawSpec, Setup};
use std::f64::consts::PI;

/// The linear spring-dashpot with contact time `t_c` and restitution `e`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringDashpot {
    contact_time: f64,
    /// `k_n / m* = (pi^2 + ln^2 e) / t_c^2`.
    stiffness_per_mass: f64,
    /// `gamma_n / m* = -2 ln e / t_c`.
    damping_per_mass: f64,
}

impl SpringDashpot {
    /// The law whose binary collisions last `contact_time` and have restitution `e`.
    pub fn new(contact_time: f64, e: f64) -> Self {
        let ln_e = e.ln();
        Self {
            contact_time,
            stiffness_per_mass: (PI * PI + ln_e * ln_e) / (contact_time * contact_time),
            damping_per_mass: -2.0 * ln_e / contact_time,
        }
    }

    /// Normal stiffness `k_n` for a pair of reduced mass `m*` (force per length).
    pub fn stiffness(&self, reduced_mass: f64) -> f64 {
        self.stiffness_per_mass * reduced_mass
    }

    /// Normal damping `gamma_n` for a pair of reduced mass `m*` (force per speed).
    pub fn damping(&self, reduced_mass: f64) -> f64 {
        self.damping_per_mass * reduced_mass
    }
}

impl ContactLaw for SpringDashpot {
    type History = ();
    const NEEDS_VELOCITY: bool = true;

    fn name(&self) -> &'static str {
        "spring_dashpot"
    }

    #[inline(always)]
    fn range(&self, sum_radii: f64) -> f64 {
        sum_radii
    }

    fn contact_time(&self, _reduced_mass: f64, _max_approach_speed: f64) -> Option<f64> {
        Some(self.contact_time)
    }

    /// Called only for pairs within [`range`](Self::range), so `alpha > 0`.
    #[inline(always)]
    fn interact(&self, pair: &PairState, _history: &mut ()) -> PairForce {
        let k_n = self.stiffness(pair.reduced_mass);
        let gamma_n = self.damping(pair.reduced_mass);
        let (alpha, v_n) = (pair.overlap, pair.approach_speed);
        // The dashpot sees the end-of-step approach speed v_n - (dt / 2m*) F (crate docs).
        let force = (k_n * alpha + gamma_n * v_n) / (1.0 + 0.5 * self.damping_per_mass * pair.dt);
        let v_end = v_n - 0.5 * pair.dt * force / pair.reduced_mass;
        PairForce {
            force,
            energy: 0.5 * k_n * alpha * alpha,
            dissipated: gamma_n * v_end * v_end * pair.dt,
            new_contact: alpha - v_n * pair.dt <= 0.0,
            ..PairForce::default()
        }
    }
}

/// Scene parameters of `[law] type = "spring_dashpot"`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringDashpotSpec {
    /// Binary contact duration `t_c` (time units), the same for every pair.
    pub contact_time: f64,
    /// Coefficient of restitution `e` in (0, 1].
    pub e: f64,
}

#[typetag::serde(name = "spring_dashpot")]
impl LawSpec for SpringDashpotSpec {
    fn instantiate(&self, setup: Setup) -> Result<Box<dyn Simulation>, ConfigError> {
        let t_c = positive("law.contact_time", self.contact_time)?;
        let e = restitution("law.e", self.e)?;
        setup.into_engine(SpringDashpot::new(t_c, e))
    }

    fn restitution(&self) -> Option<f64> {
        Some(self.e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_give_the_damped_oscillator_of_the_contact_time_and_restitution() {
        let (t_c, e, m) = (2e-3, 0.6, 0.5);
        let law = SpringDashpot::new(t_c, e);
        let zeta = law.damping(m) / (2.0 * m);
        let omega = (law.stiffness(m) / m - zeta * zeta).sqrt();
        assert!((PI / omega - t_c).abs() < 1e-12 * t_c);
        assert!(((-zeta * t_c).exp() - e).abs() < 1e-12);
        // e = 1: an undamped spring of half-period t_c.
        let elastic = SpringDashpot::new(t_c, 1.0);
        assert_eq!(elastic.damping(m), 0.0);
        assert!((elastic.stiffness(m) - m * (PI / t_c).powi(2)).abs() < 1e-9);
    }

    #[test]
    fn the_dashpot_acts_on_the_end_of_step_approach_speed() {
        let law = SpringDashpot::new(2e-3, 0.5);
        let pair = PairState {
            distance: 0.999,
            overlap: 1e-3,
            approach_speed: -0.7,
            reduced_mass: 0.5,
            dt: 4e-5,
            ..PairState::default()
        };
        let out = law.interact(&pair, &mut ());
        let v_end = pair.approach_speed - 0.5 * pair.dt * out.force / pair.reduced_mass;
        let expected = law.stiffness(0.5) * pair.overlap + law.damping(0.5) * v_end;
        assert!((out.force - expected).abs() < 1e-12 * expected.abs());
        assert_eq!(out.dissipated, law.damping(0.5) * v_end * v_end * pair.dt);
        // Separating: not a new contact.
        assert!(!out.new_contact);
        let closing = PairState {
            approach_speed: 30.0,
            ..pair
        };
        assert!(law.interact(&closing, &mut ()).new_contact);
    }
}
