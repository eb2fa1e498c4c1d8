//! Kinetic-theory predictions for comparison with the simulations.
//!
//! Lun, Savage, Jeffrey & Chepurniy (1984), *J. Fluid Mech.* 140, 223: smooth, slightly
//! inelastic spheres at Navier-Stokes order, specialised to steady simple shear
//! (`u_x = gdot y`). Notation follows `PHYSICS.md` section 5:
//!
//! - `e` is the normal coefficient of restitution and `eta = (1 + e)/2`;
//! - `nu` is the solids fraction, `nu = N (pi/6) sigma^3 / V`;
//! - `g0(nu)` is the radial distribution function at contact ([`RadialDistribution`]);
//! - `T = <c^2>/3` is the granular temperature (velocity squared, per unit mass).
//!
//! The three dimensionless transport functions are
//!
//! - `f1 = nu (1 + 4 eta nu g0)`, with pressure `p = rho_p T f1`;
//! - `f2 = (5 sqrt(pi)/96) [ (1 + (8/5) eta nu g0)(1 + (8/5) eta (3 eta - 2) nu g0)
//!   / (eta (2 - eta) g0) + (768/(25 pi)) eta nu^2 g0 ]`,
//!   with shear viscosity `mu = rho_p sigma T^(1/2) f2`;
//! - `f5 = (48/sqrt(pi)) eta (1 - eta) nu^2 g0`, with dissipation rate per unit volume
//!   `rho_p T^(3/2) f5 / sigma`,
//!
//! where `rho_p = m / (pi sigma^3 / 6)` is the material density of the particles and
//! `sigma` their diameter. In steady simple shear the viscous heating balances the
//! dissipation, `mu gdot^2 = rho_p T^(3/2) f5 / sigma`, which fixes the temperature and
//! from it every stress. Reduced quantities are made dimensionless with `sigma`, `gdot`
//! and `rho_p`: `T* = T / (sigma^2 gdot^2)` and `p_ij* = p_ij / (rho_p sigma^2 gdot^2)`.
//!
//! The theory gives an isotropic normal stress (no normal-stress differences), so
//! `p_xx* = p_yy* = p_zz*` equals the reduced pressure.
//!
//! The Navier-Stokes-order predictions of Garzó & Dufty (1999) are not implemented here.

use std::f64::consts::PI;

/// Radial distribution function at contact, `g0(nu)`, as a function of the solids
/// fraction `nu` (dimensionless, `0 <= nu < 1`).
///
/// Serialised with an internal `type` tag in snake case, e.g.
/// `{"type": "carnahan_starling"}` or `{"type": "lun_savage", "nu_star": 0.64}`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum RadialDistribution {
    /// Carnahan-Starling: `g0 = (2 - nu) / (2 (1 - nu)^3)`.
    ///
    /// Accurate for the hard-sphere fluid; stays finite up to `nu = 1`, so it does not
    /// capture the divergence at random close packing.
    CarnahanStarling,
    /// Lun-Savage: `g0 = (1 - nu/nu_star)^(-2.5 nu_star)`.
    ///
    /// Diverges as `nu -> nu_star`; close to Carnahan-Starling at low `nu` (within about
    /// 4 % for `nu <= 0.2`, 11 % at `nu = 0.3` with `nu_star = 0.64`) and several times
    /// larger at `nu = 0.6`.
    LunSavage {
        /// Solids fraction at which `g0` diverges (random close packing), typically
        /// 0.64-0.65. Dimensionless.
        nu_star: f64,
    },
}

impl RadialDistribution {
    /// `g0(nu)`, the radial distribution function at contact (dimensionless) at solids
    /// fraction `nu` (dimensionless).
    ///
    /// - Carnahan-Starling: `(2 - nu) / (2 (1 - nu)^3)`;
    /// - Lun-Savage: `(1 - nu/nu_star)^(-2.5 nu_star)`.
    ///
    /// Both give `g0(0) = 1`. Outside the physical range (`nu >= 1`, or `nu >= nu_star`
    /// for Lun-Savage) the result is infinite, negative or NaN.
    #[must_use]
    pub fn at(&self, nu: f64) -> f64 {
        match *self {
            Self::CarnahanStarling => (2.0 - nu) / (2.0 * (1.0 - nu).powi(3)),
            Self::LunSavage { nu_star } => (1.0 - nu / nu_star).powf(-2.5 * nu_star),
        }
    }
}

impl Default for RadialDistribution {
    /// Carnahan-Starling, the default of `PHYSICS.md`.
    fn default() -> Self {
        Self::CarnahanStarling
    }
}

/// Steady simple-shear prediction of Lun et al. (1984) in reduced units.
///
/// All fields are dimensionless: temperatures are reduced by `sigma^2 gdot^2` and stresses
/// by `rho_p sigma^2 gdot^2`, with `sigma` the particle diameter, `gdot` the shear rate and
/// `rho_p = m / (pi sigma^3 / 6)` the material density.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ShearPrediction {
    /// Reduced granular temperature `T* = T / (sigma^2 gdot^2) = f2 / f5`, with
    /// `T = <c^2>/3`.
    pub temperature_reduced: f64,
    /// Reduced normal stress `p_yy* = p_yy / (rho_p sigma^2 gdot^2) = f1 f2 / f5`.
    pub p_yy_reduced: f64,
    /// Magnitude of the reduced shear stress,
    /// `|p_xy*| = |p_xy| / (rho_p sigma^2 gdot^2) = f2 (f2 / f5)^(1/2)`.
    ///
    /// Positive; the signed `p_xy` is negative in this shear (compressive positive).
    pub p_xy_reduced: f64,
    /// Reduced pressure `p* = (p_xx* + p_yy* + p_zz*) / 3`. The theory has no normal-stress
    /// differences, so this equals `p_yy*` (and `p_xx*`, `p_zz*`).
    pub pressure_reduced: f64,
    /// Dynamic friction `|p_xy / p_yy| = (f2 f5)^(1/2) / f1`.
    pub friction_ratio: f64,
    /// Velocity ratio `R = sigma gdot / <c^2>^(1/2) = 1 / (3 T*)^(1/2) = (f5 / (3 f2))^(1/2)`.
    pub velocity_ratio: f64,
    /// Radial distribution at contact `g0(nu)` used for the prediction.
    pub g0: f64,
}

/// Lun et al. (1984) prediction for steady simple shear of smooth inelastic spheres.
///
/// - `e`: normal coefficient of restitution (dimensionless, `0 <= e < 1`);
/// - `nu`: solids fraction (dimensionless, `0 < nu`, below close packing);
/// - `g0`: the radial distribution function at contact to use.
///
/// With `eta = (1 + e)/2` and `g0 = g0(nu)`:
///
/// - `f1 = nu (1 + 4 eta nu g0)`;
/// - `f2 = (5 sqrt(pi)/96) [ (1 + (8/5) eta nu g0)(1 + (8/5) eta (3 eta - 2) nu g0)
///   / (eta (2 - eta) g0) + (768/(25 pi)) eta nu^2 g0 ]`;
/// - `f5 = (48/sqrt(pi)) eta (1 - eta) nu^2 g0`;
///
/// and `T* = f2/f5`, `p_yy* = p* = f1 f2/f5`, `|p_xy*| = f2 (f2/f5)^(1/2)`,
/// `|p_xy/p_yy| = (f2 f5)^(1/2)/f1`, `R = (f5/(3 f2))^(1/2)`.
///
/// Elastic spheres (`e = 1`) have no dissipation and no steady state: the temperature and
/// stresses come out infinite and `R` zero. `nu = 0` gives NaN.
#[must_use]
pub fn lun_simple_shear(e: f64, nu: f64, g0: RadialDistribution) -> ShearPrediction {
    let eta = 0.5 * (1.0 + e);
    let g0 = g0.at(nu);
    let sqrt_pi = PI.sqrt();
    let eng = eta * nu * g0;

    let f1 = nu * (1.0 + 4.0 * eng);
    let f2 = 5.0 * sqrt_pi / 96.0
        * ((1.0 + 1.6 * eng) * (1.0 + 1.6 * (3.0 * eta - 2.0) * eng) / (eta * (2.0 - eta) * g0)
            + 768.0 / (25.0 * PI) * eta * nu * nu * g0);
    let f5 = 48.0 / sqrt_pi * eta * (1.0 - eta) * nu * nu * g0;

    let temperature = f2 / f5;
    let p_yy = f1 * temperature;
    ShearPrediction {
        temperature_reduced: temperature,
        p_yy_reduced: p_yy,
        p_xy_reduced: f2 * temperature.sqrt(),
        pressure_reduced: p_yy,
        friction_ratio: (f2 * f5).sqrt() / f1,
        velocity_ratio: (f5 / (3.0 * f2)).sqrt(),
        g0,
    }
}

/// Dilute limit (`nu -> 0`) of the Lun et al. dynamic friction in simple shear,
/// `|p_xy / p_yy| -> [5 (1 - e^2) / (8 eta (2 - eta))]^(1/2)` with `eta = (1 + e)/2`.
///
/// `e` is the normal coefficient of restitution (dimensionless, `0 <= e <= 1`); the result
/// is dimensionless, e.g. 0.247, 0.477, 0.646 for `e` = 0.95, 0.8, 0.6.
#[must_use]
pub fn dilute_friction_ratio(e: f64) -> f64 {
    let eta = 0.5 * (1.0 + e);
    (5.0 * (1.0 - e * e) / (8.0 * eta * (2.0 - eta))).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_close(actual: f64, expected: f64, tol: f64, what: &str) {
        assert!(
            (actual - expected).abs() <= tol,
            "{what}: got {actual}, expected {expected} +/- {tol}"
        );
    }

    /// Check values of PHYSICS.md section 5, given to 3 significant figures.
    #[test]
    fn physics_md_check_values_e08_nu03() {
        let p = lun_simple_shear(0.8, 0.3, RadialDistribution::CarnahanStarling);
        assert_close(p.g0, 2.478, 0.0006, "g0");
        assert_close(p.temperature_reduced, 0.584, 0.0006, "T*");
        assert_close(p.p_yy_reduced, 0.644, 0.0006, "p_yy*");
        assert_close(p.p_xy_reduced, 0.243, 0.0006, "p_xy*");
        assert_close(p.velocity_ratio, 0.755, 0.0006, "R");
    }

    #[test]
    fn default_is_carnahan_starling() {
        assert_eq!(
            RadialDistribution::default(),
            RadialDistribution::CarnahanStarling
        );
        let a = lun_simple_shear(0.8, 0.3, RadialDistribution::default());
        let b = lun_simple_shear(0.8, 0.3, RadialDistribution::CarnahanStarling);
        assert_eq!(a, b);
    }

    #[test]
    fn dilute_friction_ratio_values() {
        for (e, expected) in [(0.95, 0.247), (0.8, 0.477), (0.6, 0.646)] {
            assert_close(dilute_friction_ratio(e), expected, 0.0006, "dilute ratio");
        }
        assert_eq!(dilute_friction_ratio(1.0), 0.0);
    }

    #[test]
    fn dilute_limit_of_lun_simple_shear() {
        for (e, expected) in [(0.95, 0.247), (0.8, 0.477), (0.6, 0.646)] {
            for g0 in [
                RadialDistribution::CarnahanStarling,
                RadialDistribution::LunSavage { nu_star: 0.64 },
            ] {
                let p = lun_simple_shear(e, 1e-6, g0);
                assert_close(p.friction_ratio, expected, 0.001, "friction at nu = 1e-6");
                assert_close(
                    p.friction_ratio,
                    dilute_friction_ratio(e),
                    1e-5,
                    "friction vs dilute formula",
                );
            }
        }
    }

    #[test]
    fn radial_distributions_at_zero_are_one() {
        assert_eq!(RadialDistribution::CarnahanStarling.at(0.0), 1.0);
        assert_eq!(RadialDistribution::LunSavage { nu_star: 0.64 }.at(0.0), 1.0);
    }

    /// Lun-Savage / Carnahan-Starling with `nu_star = 0.64`: 1.0016 (0.05), 1.0071 (0.1),
    /// 1.036 (0.2), 1.065 (0.25), 1.110 (0.3), 1.90 (0.5), 7.72 (0.6).
    #[test]
    fn lun_savage_vs_carnahan_starling() {
        let cs = RadialDistribution::CarnahanStarling;
        let ls = RadialDistribution::LunSavage { nu_star: 0.64 };
        let ratio = |nu: f64| ls.at(nu) / cs.at(nu);
        for nu in [0.01, 0.05, 0.1, 0.15, 0.2] {
            let r = ratio(nu);
            assert!((1.0..1.04).contains(&r), "nu = {nu}: ratio {r}");
        }
        let r = ratio(0.3);
        assert!((1.10..1.12).contains(&r), "nu = 0.3: ratio {r}");
        let r = ratio(0.6);
        assert!((7.5..8.0).contains(&r), "nu = 0.6: ratio {r}");
    }

    #[test]
    fn self_consistency() {
        for g0 in [
            RadialDistribution::CarnahanStarling,
            RadialDistribution::LunSavage { nu_star: 0.64 },
        ] {
            for e in [0.6, 0.8, 0.95, 0.99] {
                for nu in [0.025, 0.1, 0.3, 0.5, 0.6] {
                    let p = lun_simple_shear(e, nu, g0);
                    let t = p.temperature_reduced;
                    assert!(t > 0.0 && t.is_finite(), "T* = {t}");
                    let rel = |a: f64, b: f64| ((a - b) / b).abs();
                    assert!(rel(p.friction_ratio, p.p_xy_reduced / p.p_yy_reduced) < 1e-12);
                    assert!(rel(p.velocity_ratio, 1.0 / (3.0 * t).sqrt()) < 1e-12);
                    assert_eq!(p.pressure_reduced, p.p_yy_reduced);
                    assert_eq!(p.g0, g0.at(nu));
                }
            }
        }
    }

    #[test]
    fn radial_distribution_serde_tags() {
        let json = serde_json::to_string(&RadialDistribution::LunSavage { nu_star: 0.64 })
            .expect("serialise");
        assert_eq!(json, r#"{"type":"lun_savage","nu_star":0.64}"#);
        let back: RadialDistribution =
            serde_json::from_str(r#"{"type":"carnahan_starling"}"#).expect("deserialise");
        assert_eq!(back, RadialDistribution::CarnahanStarling);
    }
}
