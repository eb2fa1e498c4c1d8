//! The partially-latching spring of Walton & Braun (1986), with a constant or
//! an impact-velocity dependent unloading slope.
//!
//! With overlap `alpha` (length) and `alpha_max` its largest value so far in
//! the contact:
//!
//! * loading (`alpha >= alpha_max`): `F = K1 alpha`, and `alpha_max = alpha`;
//! * unloading and reloading (`alpha < alpha_max`): `F = K2 (alpha - alpha0)`,
//!   `alpha0 = alpha_max (1 - K1/K2)`, so both lines meet at `alpha_max`;
//! * `F >= 0`: while `0 < alpha < alpha0` the contact is latched (no force, but
//!   its history stays); it ends only when the spheres separate (`alpha <= 0`).
//!
//! Stiffnesses are in force per length (`m / t^2` in reduced units).
//!
//! * `latching_spring` (parameters `k1`, `e`): `K2 = K1 / e^2`, so a binary
//!   collision has restitution `e = (K1/K2)^(1/2)` at any speed, and lasts
//!   `t_c = (pi/2) (sqrt(m*/K1) + sqrt(m*/K2))`, `m* = m_i m_j / (m_i + m_j)`.
//! * `variable_e` (parameters `k1`, `s`): `K2 = K1 + S F_max` with
//!   `F_max = K1 alpha_max` (`S` in inverse length units, since `S F_max` is a stiffness), so a head-on
//!   collision at approach speed `v0` has `e(v0) = [omega0 / (S v0 + omega0)]^(1/2)`,
//!   `omega0 = sqrt(K1/m*)`: harder impacts lose more.
//!
//! Energy bookkeeping: the pair's stored energy is what unloading would give
//! back, `K2 (alpha - alpha0)^2 / 2`; the rest of the work done on the loading
//! line, `D(alpha_max) = (K1 alpha_max^2 / 2)(1 - K1/K2)`, is counted as
//! dissipated as `alpha_max` grows, so work in = stored + dissipated exactly.

use serde::{Deserialize, Serialize};
use shearcell_core::engine::Simulation;
use shearcell_core::error::{ConfigError, positive, restitution};
use shearcell_core::law::{ContactLaw, PairForce, PairState};
use shearcell_core::law_spec::{LawSpec, Setup};
use std::f64::consts::FRAC_PI_2;

/// How the unloading slope `K2` follows from `K1` and the contact's `alpha_max`.
pub trait UnloadingSlope: Copy + Send + Sync + std::fmt::Debug + 'static {
    /// Registered name of the law with this slope.
    const NAME: &'static str;
    /// `K2` for a contact whose largest overlap was `alpha_max`.
    fn k2(&self, k1: f64, alpha_max: f64) -> f64;
}

/// `K2 = K1 / e^2`: constant restitution `e`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantRestitution {
    /// `K2`.
    pub k2: f64,
}

impl UnloadingSlope for ConstantRestitution {
    const NAME: &'static str = "latching_spring";
    #[inline(always)]
    fn k2(&self, _k1: f64, _alpha_max: f64) -> f64 {
        self.k2
    }
}

/// `K2 = K1 + S K1 alpha_max`: restitution falling with impact speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceDependent {
    /// `S`, inverse length units.
    pub s: f64,
}

impl UnloadingSlope for ForceDependent {
    const NAME: &'static str = "variable_e";
    #[inline(always)]
    fn k2(&self, k1: f64, alpha_max: f64) -> f64 {
        k1 + self.s * k1 * alpha_max
    }
}

/// Per-contact memory: the largest overlap so far (zero when not in contact).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Latch {
    /// Largest overlap reached in this contact.
    pub alpha_max: f64,
}

/// The partially-latching spring with loading stiffness `k1` and unloading slope `S`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatchingSpring<S: UnloadingSlope> {
    /// Loading stiffness `K1`.
    pub k1: f64,
    /// The unloading slope rule.
    pub slope: S,
}

impl<S: UnloadingSlope> LatchingSpring<S> {
    /// `D(alpha_max)`: energy lost by a contact whose largest overlap is `alpha_max`.
    #[inline(always)]
    fn lost(&self, alpha_max: f64) -> f64 {
        let k2 = self.slope.k2(self.k1, alpha_max);
        0.5 * self.k1 * alpha_max * alpha_max * (1.0 - self.k1 / k2)
    }
}

impl LatchingSpring<ConstantRestitution> {
    /// Constant restitution `e` in (0, 1].
    pub fn constant(k1: f64, e: f64) -> Self {
        Self {
            k1,
            slope: ConstantRestitution { k2: k1 / (e * e) },
        }
    }
}

impl LatchingSpring<ForceDependent> {
    /// Restitution falling with impact speed; `s` in inverse length units.
    pub fn variable(k1: f64, s: f64) -> Self {
        Self {
            k1,
            slope: ForceDependent { s },
        }
    }

    /// Head-on restitution at approach speed `v0`: `[omega0 / (S v0 + omega0)]^(1/2)`.
    pub fn restitution_at(&self, reduced_mass: f64, v0: f64) -> f64 {
        let omega0 = (self.k1 / reduced_mass).sqrt();
        (omega0 / (self.slope.s * v0 + omega0)).sqrt()
    }
}

impl<S: UnloadingSlope> ContactLaw for LatchingSpring<S> {
    type History = Latch;

    fn name(&self) -> &'static str {
        S::NAME
    }

    #[inline(always)]
    fn range(&self, sum_radii: f64) -> f64 {
        sum_radii
    }

    fn contact_time(&self, reduced_mass: f64, max_approach_speed: f64) -> Option<f64> {
        // The largest overlap of the hardest head-on impact gives the stiffest unloading.
        let alpha_max = max_approach_speed / (self.k1 / reduced_mass).sqrt();
        let k2 = self.slope.k2(self.k1, alpha_max);
        Some(FRAC_PI_2 * ((reduced_mass / self.k1).sqrt() + (reduced_mass / k2).sqrt()))
    }

    #[inline(always)]
    fn interact(&self, pair: &PairState, h: &mut Latch) -> PairForce {
        let alpha = pair.overlap;
        if alpha <= 0.0 {
            *h = Latch::default();
            return PairForce::default();
        }
        let new_contact = h.alpha_max == 0.0;
        let mut dissipated = 0.0;
        if alpha >= h.alpha_max {
            dissipated = self.lost(alpha) - self.lost(h.alpha_max);
            h.alpha_max = alpha;
        }
        let k2 = self.slope.k2(self.k1, h.alpha_max);
        let alpha0 = h.alpha_max * (1.0 - self.k1 / k2);
        let stretch = (alpha - alpha0).max(0.0);
        PairForce {
            force: k2 * stretch,
            energy: 0.5 * k2 * stretch * stretch,
            dissipated,
            new_contact,
            ..PairForce::default()
        }
    }
}

/// Scene parameters of `latching_spring`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatchingSpringSpec {
    /// Loading stiffness `K1` (force per length).
    pub k1: f64,
    /// Coefficient of restitution `e` in (0, 1]; `K2 = K1 / e^2`.
    pub e: f64,
}

#[typetag::serde(name = "latching_spring")]
impl LawSpec for LatchingSpringSpec {
    fn instantiate(&self, setup: Setup) -> Result<Box<dyn Simulation>, ConfigError> {
        let k1 = positive("law.k1", self.k1)?;
        let e = restitution("law.e", self.e)?;
        setup.into_engine(LatchingSpring::constant(k1, e))
    }

    fn restitution(&self) -> Option<f64> {
        Some(self.e)
    }
}

/// Scene parameters of `variable_e`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariableESpec {
    /// Loading stiffness `K1` (force per length).
    pub k1: f64,
    /// `S` in `K2 = K1 + S F_max` (inverse length units), >= 0; `S = 0` is elastic.
    pub s: f64,
}

#[typetag::serde(name = "variable_e")]
impl LawSpec for VariableESpec {
    fn instantiate(&self, setup: Setup) -> Result<Box<dyn Simulation>, ConfigError> {
        let k1 = positive("law.k1", self.k1)?;
        let s = shearcell_core::error::non_negative("law.s", self.s)?;
        setup.into_engine(LatchingSpring::variable(k1, s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(overlap: f64) -> PairState {
        PairState {
            distance: 1.0 - overlap,
            overlap,
            approach_speed: 0.0,
            reduced_mass: 0.5,
            dt: 1e-3,
            ..PairState::default()
        }
    }

    #[test]
    fn partial_unload_then_reapproach_follows_the_unloading_line() {
        let law = LatchingSpring::constant(100.0, 0.5); // K2 = 400
        let mut h = Latch::default();
        assert!((law.interact(&pair(0.01), &mut h).force - 1.0).abs() < 1e-12);
        // Back off to 0.009: the unloading line K2 (alpha - alpha0), alpha0 = 0.0075.
        let f = law.interact(&pair(0.009), &mut h).force;
        assert!((f - 400.0 * (0.009 - 0.0075)).abs() < 1e-12, "{f}");
        // Re-approach to 0.0095: still on the unloading line, not K1 alpha.
        let f = law.interact(&pair(0.0095), &mut h).force;
        assert!((f - 400.0 * (0.0095 - 0.0075)).abs() < 1e-12, "{f}");
        // Latched below alpha0: no force, history kept.
        assert_eq!(law.interact(&pair(0.005), &mut h).force, 0.0);
        assert_eq!(h.alpha_max, 0.01);
        // Reloading past alpha_max returns to the loading line.
        assert!((law.interact(&pair(0.012), &mut h).force - 1.2).abs() < 1e-12);
        // Only geometric separation drops the history.
        law.interact(&pair(0.0), &mut h);
        assert_eq!(h, Latch::default());
    }

    #[test]
    fn work_in_equals_stored_plus_dissipated() {
        let law = LatchingSpring::variable(1000.0, 0.3);
        let mut h = Latch::default();
        let (mut work, mut lost, mut last_f, mut last_a) = (0.0, 0.0, 0.0, 0.0);
        let path: Vec<f64> = (0..=200_000)
            .map(|k| 0.02 * (k as f64 / 200_000.0 * 5.0).sin().abs())
            .collect();
        let mut stored = 0.0;
        for &a in &path[1..] {
            let out = law.interact(&pair(a), &mut h);
            // Trapezoid rule on a fine path: the force is piecewise linear in alpha.
            work += 0.5 * (out.force + last_f) * (a - last_a);
            lost += out.dissipated;
            stored = out.energy;
            last_f = out.force;
            last_a = a;
        }
        assert!(
            (work - (stored + lost)).abs() < 1e-6 * work.abs().max(1e-12),
            "{work} {stored} {lost}"
        );
    }
}
