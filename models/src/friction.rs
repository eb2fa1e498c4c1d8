//! Friction with rotations: the partially-latching spring along the line of
//! centres, and a tangential spring with Coulomb slip across it (the
//! spring-and-slider of Cundall & Strack (1979); Walton's frictional model
//! with a constant tangential stiffness).
//!
//! With `n` the unit vector from `j` to `i` and `v_t` the sliding velocity
//! of `i`'s surface over `j`'s at the contact point (spins included, see
//! [`PairState::sliding_velocity`]):
//!
//! * normal force `F_n n`: the latching spring of
//!   [`latching_spring`](crate::latching_spring), `K2 = K1 / e^2`;
//! * tangential spring `s` (a length, kept per contact): each step it is
//!   first turned into the current tangent plane, its length kept, then
//!   stretched by `v_t dt`; the tangential force on `i` is `F_t = -K_t s`;
//! * Coulomb slip: when `|F_t| > mu F_n`, `F_t` is cut to `mu F_n` along the
//!   same direction and the spring to `s = -F_t / K_t` (the contact slides);
//! * a latched contact (`F_n = 0`) carries no tangential force, and a new
//!   contact starts with `s = 0`.
//!
//! Each sphere feels the torque of `F_t` about its centre, at the lever arm
//! `R - alpha/2`. `K_t` is a stiffness (force per length, `m / t^2` in
//! reduced units), `mu` a number.
//!
//! Against LAMMPS's `gran/hooke/history`: no tangential dashpot (its
//! `gamma_t`; a sticking contact here oscillates undamped, and loses energy
//! only by sliding), the spring turned into the tangent plane with its length
//! kept (as `pair granular` does; `hooke/history` projects it and rescales
//! only at the Coulomb limit), the normal force the latching spring's rather
//! than a spring-dashpot, and no rolling or twisting resistance. Walton's own
//! model softens `K_t` as `|F_t|` nears `mu F_n` (Mindlin-Deresiewicz); here
//! it is constant.
//!
//! Energy bookkeeping: the pair stores `K2 (alpha - alpha0)^2 / 2 + |F_t|^2
//! / (2 K_t)`. The tangential spring's dissipation in a step is the work
//! done on it, `-(F_t(before) + F_t(after))/2 . v_t dt` (trapezoid rule),
//! less the change of its stored energy: exactly zero while the contact
//! sticks, the Coulomb work while it slides, and the spring's energy when
//! the normal force falls to zero. A contact that parts still holding
//! tangential energy takes it away uncounted; it is small, since `F_n` and
//! with it `|F_t|` fall to zero before the spheres part.
//!
//! The contact time is the normal contact's; the time step resolves the
//! faster of it and the tangential oscillation of a sticking contact, whose
//! half period is
//! `pi sqrt(m_t / K_t)` with `m_t = (2/7) m*` for equal solid spheres
//! (`1/m_t = 1/m* + l_i^2/I_i + l_j^2/I_j`). With `K_t = (2/7) K1`, the
//! default (LAMMPS's `gran/hooke/history` default as well), a sticking
//! contact turns over tangentially in the time the normal spring takes to
//! load.

use crate::latching_spring::{ConstantRestitution, Latch, LatchingSpring};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use shearcell_core::engine::Simulation;
use shearcell_core::error::{ConfigError, non_negative, positive, restitution};
use shearcell_core::law::{ContactLaw, PairForce, PairState};
use shearcell_core::law_spec::{LawSpec, Setup};
use std::f64::consts::PI;

/// `K_t / K1` when a scene gives no `kt`.
pub const DEFAULT_KT_OVER_K1: f64 = 2.0 / 7.0;

/// Per-contact memory: the normal spring's largest overlap and the
/// tangential spring.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrictionalContact {
    /// The normal latching spring's history.
    pub latch: Latch,
    /// The tangential spring's stretch `s` (length units).
    pub spring: DVec3,
}

/// The latching spring with a tangential spring `kt` and Coulomb slip at
/// `mu`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatchingFriction {
    /// The normal part.
    pub normal: LatchingSpring<ConstantRestitution>,
    /// Tangential stiffness `K_t` (force per length).
    pub kt: f64,
    /// Coulomb friction coefficient `mu`.
    pub mu: f64,
}

impl LatchingFriction {
    /// Normal stiffness `k1` and restitution `e`, tangential stiffness `kt`,
    /// friction coefficient `mu`.
    pub fn new(k1: f64, e: f64, kt: f64, mu: f64) -> Self {
        Self {
            normal: LatchingSpring::constant(k1, e),
            kt,
            mu,
        }
    }
}

impl ContactLaw for LatchingFriction {
    type History = FrictionalContact;
    const SPINS: bool = true;

    fn name(&self) -> &'static str {
        "latching_friction"
    }

    #[inline(always)]
    fn range(&self, sum_radii: f64) -> f64 {
        sum_radii
    }

    /// The normal contact's duration (the latching spring's).
    fn contact_time(&self, reduced_mass: f64, max_approach_speed: f64) -> Option<f64> {
        self.normal.contact_time(reduced_mass, max_approach_speed)
    }

    /// The shorter of the normal contact and a sticking contact's
    /// tangential half period.
    fn resolved_time(&self, reduced_mass: f64, max_approach_speed: f64) -> Option<f64> {
        let normal = self.contact_time(reduced_mass, max_approach_speed)?;
        let sticking = PI * (2.0 / 7.0 * reduced_mass / self.kt).sqrt();
        Some(normal.min(sticking))
    }

    /// The spring is the stretch of `i`'s surface over `j`'s: seen from `j`,
    /// its opposite.
    fn swapped(h: FrictionalContact) -> FrictionalContact {
        FrictionalContact {
            spring: -h.spring,
            ..h
        }
    }

    #[inline(always)]
    fn interact(&self, pair: &PairState, h: &mut FrictionalContact) -> PairForce {
        let mut out = self.normal.interact(pair, &mut h.latch);
        let n = pair.normal;
        // Turned into the tangent plane, its length kept.
        let old = h.spring;
        let flat = old - n * old.dot(n);
        let flat_sq = flat.length_squared();
        let turned = if flat_sq > 0.0 {
            flat * (old.length_squared() / flat_sq).sqrt()
        } else {
            DVec3::ZERO
        };
        let before = turned * -self.kt;
        let mut spring = turned + pair.sliding_velocity * pair.dt;
        let mut force = spring * -self.kt;
        let limit = self.mu * out.force;
        let size_sq = force.length_squared();
        if size_sq > limit * limit {
            force *= limit / size_sq.sqrt();
            spring = force / -self.kt;
        }
        h.spring = spring;
        let stored = |f: DVec3| 0.5 * f.length_squared() / self.kt;
        let work = -0.5 * (before + force).dot(pair.sliding_velocity) * pair.dt;
        out.dissipated += work - (stored(force) - stored(before));
        out.energy += stored(force);
        out.tangential = force;
        out
    }
}

/// Scene parameters of `latching_friction`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatchingFrictionSpec {
    /// Loading stiffness `K1` (force per length).
    pub k1: f64,
    /// Normal coefficient of restitution `e` in (0, 1]; `K2 = K1 / e^2`.
    pub e: f64,
    /// Coulomb friction coefficient `mu >= 0` (`0`: smooth spheres that
    /// still carry spins).
    pub mu: f64,
    /// Tangential stiffness `K_t` (force per length); default `(2/7) K1`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kt: Option<f64>,
}

#[typetag::serde(name = "latching_friction")]
impl LawSpec for LatchingFrictionSpec {
    fn instantiate(&self, setup: Setup) -> Result<Box<dyn Simulation>, ConfigError> {
        let k1 = positive("law.k1", self.k1)?;
        let e = restitution("law.e", self.e)?;
        let mu = non_negative("law.mu", self.mu)?;
        let kt = match self.kt {
            Some(kt) => positive("law.kt", kt)?,
            None => DEFAULT_KT_OVER_K1 * k1,
        };
        setup.into_engine(LatchingFriction::new(k1, e, kt, mu))
    }

    // No `restitution`: the kinetic theory the run's table compares with,
    // Lun et al. (1984), is for smooth spheres (rough spheres: Lun 1991, not
    // built in).
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sliding(overlap: f64, v_t: DVec3) -> PairState {
        PairState {
            distance: 1.0 - overlap,
            overlap,
            reduced_mass: 0.5,
            dt: 1e-3,
            normal: DVec3::X,
            sliding_velocity: v_t,
            ..PairState::default()
        }
    }

    #[test]
    fn a_sticking_contact_is_a_spring_and_a_sliding_one_is_capped_at_mu_fn() {
        let law = LatchingFriction::new(1e4, 1.0, 2e3, 0.5);
        let mut h = FrictionalContact::default();
        // Sticks: F_t = -K_t v_t dt, nothing dissipated.
        let out = law.interact(&sliding(1e-3, DVec3::new(0.0, 0.1, 0.0)), &mut h);
        assert!((out.tangential - DVec3::new(0.0, -0.2, 0.0)).length() < 1e-12);
        assert!(out.dissipated.abs() < 1e-15, "{}", out.dissipated);
        // Slides: |F_t| = mu F_n = 5, the spring cut to match.
        let out = law.interact(&sliding(1e-3, DVec3::new(0.0, 0.0, 100.0)), &mut h);
        assert!((out.tangential.length() - 0.5 * out.force).abs() < 1e-12);
        assert!((h.spring * -law.kt - out.tangential).length() < 1e-12);
        assert!(out.dissipated > 0.0);
    }

    #[test]
    fn the_pair_seen_from_its_other_sphere_gives_the_opposite_force() {
        // After a few steps of a sticking contact, the same pair with i and j
        // exchanged (normal and sliding velocity reversed, the history
        // swapped) must go on with the opposite tangential force, as the
        // engine's sort in space exchanges them.
        let law = LatchingFriction::new(1e4, 0.8, 3e3, 10.0);
        let v_t = DVec3::new(0.0, 0.3, -0.2);
        let mut h = FrictionalContact::default();
        for _ in 0..5 {
            law.interact(&sliding(1e-3, v_t), &mut h);
        }
        let mut seen_from_j = LatchingFriction::swapped(h);
        let from_i = law.interact(&sliding(1e-3, v_t), &mut h);
        let mut flipped = sliding(1e-3, -v_t);
        flipped.normal = -flipped.normal;
        let from_j = law.interact(&flipped, &mut seen_from_j);
        assert!(from_i.tangential.length() > 0.0);
        assert!((from_i.tangential + from_j.tangential).length() < 1e-12);
        assert_eq!(from_i.force, from_j.force);
    }

    #[test]
    fn the_spring_is_turned_into_the_new_tangent_plane_with_its_length() {
        let law = LatchingFriction::new(1e4, 1.0, 2e3, 10.0);
        let mut h = FrictionalContact {
            latch: Latch { alpha_max: 1e-3 },
            spring: DVec3::new(0.0, 1e-4, 0.0),
        };
        let mut pair = sliding(1e-3, DVec3::ZERO);
        pair.normal = DVec3::new(1.0, 1.0, 0.0).normalize();
        law.interact(&pair, &mut h);
        assert!(h.spring.dot(pair.normal).abs() < 1e-18);
        assert!((h.spring.length() - 1e-4).abs() < 1e-15);
    }

    #[test]
    fn a_sliding_contact_dissipates_coulomb_work_and_a_sticking_one_nothing() {
        // At a fixed overlap, loaded already: the normal spring neither
        // stores more nor loses.
        let law = LatchingFriction::new(1e4, 0.8, 3e3, 0.3);
        let loaded = FrictionalContact {
            latch: Latch { alpha_max: 1e-3 },
            spring: DVec3::ZERO,
        };
        let f_n = law
            .interact(&sliding(1e-3, DVec3::ZERO), &mut loaded.clone())
            .force;
        // Dragged at a constant 2 along y: once the spring has reached mu
        // F_n, each step dissipates mu F_n |v_t| dt, the Coulomb work.
        let mut h = loaded;
        let v_t = DVec3::new(0.0, 2.0, 0.0);
        let mut steps = Vec::new();
        for _ in 0..50 {
            steps.push(law.interact(&sliding(1e-3, v_t), &mut h));
        }
        let coulomb = 0.3 * f_n * 2.0 * 1e-3;
        let last = steps.last().unwrap();
        assert!(
            (last.dissipated / coulomb - 1.0).abs() < 1e-12,
            "{}",
            last.dissipated
        );
        assert!((last.tangential.length() - 0.3 * f_n).abs() < 1e-12);
        // Back and forth inside the limit (stretches up to 0.67, so |F_t| up
        // to 2000 against mu F_n = 1e4): it sticks, and loses nothing but
        // rounding over 20000 steps, against a stored energy of up to 667.
        let sticky = LatchingFriction { mu: 1000.0, ..law };
        let mut h = loaded;
        let mut lost = 0.0;
        for k in 0..20_000 {
            let t = k as f64 * 1e-3;
            let v_t = DVec3::new(0.0, (3.0 * t).sin(), 0.5 * (5.0 * t).cos());
            lost += sticky.interact(&sliding(1e-3, v_t), &mut h).dissipated;
        }
        assert!(lost.abs() < 1e-9, "{lost}");
        // The normal force let go (latched: 0 < alpha < alpha0): the spring's
        // stored energy is dissipated, and no force is left.
        let stored = 0.5 * (h.spring * sticky.kt).length_squared() / sticky.kt;
        let out = sticky.interact(&sliding(1e-4, DVec3::ZERO), &mut h);
        assert_eq!((out.force, out.tangential), (0.0, DVec3::ZERO));
        assert!(stored > 0.0 && (out.dissipated / stored - 1.0).abs() < 1e-12);
    }
}
