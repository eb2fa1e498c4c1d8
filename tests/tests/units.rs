//! Reduced results do not depend on the units a scene is given in: the
//! default scene in reduced units (sigma = 1, m = 1, gdot = 1) and in SI
//! (3 mm glass-like spheres of density 2500 kg/m^3 at gdot = 100 /s, K1
//! scaled by m gdot^2) give the same reduced stresses and temperature within
//! their error bars. (A constant added to the virial, in force x length,
//! shows here: it is ~1e-2 of p_yy* in reduced units but 3e3 times p_yy* in
//! SI.)

use shearcell_tests::{default_scene_with, quantity, run_scene};

#[test]
fn reduced_stresses_are_the_same_in_reduced_and_in_si_units() {
    let run = [("warmup_strain", "2.0"), ("production_strain", "20.0")];
    let reduced = run_scene(&default_scene_with(&run));
    // m = rho pi sigma^3 / 6 = 3.5343e-5 kg; K1 = 1e6 m gdot^2.
    let mass = 2500.0 * std::f64::consts::PI * 0.003f64.powi(3) / 6.0;
    let k1 = format!("{:e}", 1e6 * mass * 100.0 * 100.0);
    let si = run_scene(&default_scene_with(
        &[
            ("diameter", "0.003"),
            ("mass", &format!("{mass:e}")),
            ("shear_rate", "100.0"),
            ("k1", &k1),
        ]
        .into_iter()
        .chain(run)
        .collect::<Vec<_>>(),
    ));
    for name in [
        "p_xx_reduced",
        "p_yy_reduced",
        "p_zz_reduced",
        "p_xy_reduced",
        "temperature_reduced",
    ] {
        let (a, sa) = quantity(&reduced, name);
        let (b, sb) = quantity(&si, name);
        assert!(
            a.is_finite() && b.is_finite() && sa > 0.0 && sb > 0.0,
            "{name}"
        );
        let z = (a - b) / (sa * sa + sb * sb).sqrt();
        assert!(
            z.abs() < 5.0,
            "{name}: {a} ± {sa} (reduced) against {b} ± {sb} (SI)"
        );
    }
}
