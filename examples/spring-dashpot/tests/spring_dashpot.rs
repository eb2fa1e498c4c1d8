//! The spring-dashpot in the real engine: a head-on binary collision gives the
//! restitution the law was built for, and a sheared run agrees with the
//! latching spring at the same `e` (both are hard spheres of constant
//! restitution in the rigid limit).

use shearcell_core::DVec3;
use shearcell_core::cell::LeesEdwardsCell;
use shearcell_core::config::Scene;
use shearcell_core::engine::World;
use shearcell_core::law_spec::{LawSpec, Setup};
use shearcell_core::observer::Estimate;
use shearcell_core::particles::Particles;
use shearcell_core::prepare::prepare;
use shearcell_core::run::{report, run};
use shearcell_spring_dashpot::SpringDashpotSpec;
// Link the crates whose names the sheared scenes use.
use shearcell_diagnostics as _;
use shearcell_models as _;

/// What a head-on collision of two spheres did.
struct Collision {
    restitution: f64,
    /// Energy the law reported dissipated, over the kinetic energy lost.
    dissipated_over_lost: f64,
    collisions: u64,
    /// Steps the contact lasted, over `t_c / dt`.
    duration_over_contact_time: f64,
}

/// Two spheres (masses `m1`, `m2`, diameter 1) meet head-on along x at approach speed `v0`.
fn collide(e: f64, masses: [f64; 2], v0: f64) -> Collision {
    let contact_time = 2e-3;
    let mut particles = Particles::uniform(2, 1.0, 1.0);
    particles.mass = masses.to_vec();
    particles.position = vec![DVec3::new(1.0, 2.5, 2.5), DVec3::new(2.05, 2.5, 2.5)];
    // Zero total momentum.
    let total = masses[0] + masses[1];
    particles.velocity = vec![
        DVec3::new(v0 * masses[1] / total, 0.0, 0.0),
        DVec3::new(-v0 * masses[0] / total, 0.0, 0.0),
    ];
    let kinetic = |p: &Particles| -> f64 {
        p.velocity
            .iter()
            .zip(&p.mass)
            .map(|(v, m)| 0.5 * m * v.length_squared())
            .sum()
    };
    let before = kinetic(&particles);
    let world = World::new(particles, LeesEdwardsCell::new(DVec3::splat(5.0), 0.0));
    let setup = Setup {
        world,
        dt: None,
        steps_per_contact: 50.0,
        allow_coarse_dt: false,
        skin: 0.1,
        inner_skin: 0.1,
        thermostat: None,
        reduced_mass: masses[0] * masses[1] / total,
        max_approach_speed: v0,
    };
    let spec = SpringDashpotSpec { contact_time, e };
    let mut sim = spec.instantiate(setup).expect("a valid law");
    let in_contact = |w: &World| (w.particles.position[1] - w.particles.position[0]).x < 1.0;
    let mut steps_in_contact = 0;
    for _ in 0..100_000 {
        sim.step(false);
        let w = sim.world();
        if in_contact(w) {
            steps_in_contact += 1;
        } else if steps_in_contact > 0 {
            break;
        }
    }
    let w = sim.world();
    let p = &w.particles;
    let separating = (p.velocity[1] - p.velocity[0]).x;
    Collision {
        restitution: separating / v0,
        dissipated_over_lost: w.dissipated / (before - kinetic(p)),
        collisions: w.collisions,
        duration_over_contact_time: steps_in_contact as f64 * sim.dt() / contact_time,
    }
}

#[test]
fn head_on_collision_has_the_restitution_it_was_built_for() {
    for e in [0.95, 0.8, 0.5, 0.2] {
        for (masses, v0) in [([1.0, 1.0], 1.0), ([1.0, 1.0], 7.0), ([1.0, 3.0], 2.0)] {
            let c = collide(e, masses, v0);
            let tag = format!("e = {e}, masses {masses:?}, v0 = {v0}");
            assert!(
                (c.restitution / e - 1.0).abs() < 5e-3,
                "{tag}: restitution {}",
                c.restitution
            );
            assert_eq!(c.collisions, 1, "{tag}");
            assert!(
                (c.duration_over_contact_time - 1.0).abs() < 0.05,
                "{tag}: lasted {} t_c",
                c.duration_over_contact_time
            );
            assert!(
                (c.dissipated_over_lost - 1.0).abs() < 5e-3,
                "{tag}: dissipated / lost = {}",
                c.dissipated_over_lost
            );
        }
    }
}

/// 125 spheres at nu = 0.3 sheared at rate 1 with `law` (a TOML `[law]` body);
/// returns p_yy* and p_xy*.
fn sheared(law: &str) -> (Estimate, Estimate) {
    let text = format!(
        r#"
name = "compare"
[system]
particles = 125
solids_fraction = 0.3
[law]
{law}
[initial]
type = "random"
[run]
warmup_strain = 10.0
production_strain = 60.0
[[observers]]
type = "stress"
"#
    );
    let mut p = prepare(Scene::from_toml(&text).expect("scene parses")).expect("scene prepares");
    run(&mut p, &mut |_| {});
    let q = report(&p).quantities;
    (q["p_yy_reduced"], q["p_xy_reduced"])
}

#[test]
fn sheared_run_agrees_with_the_latching_spring_in_the_rigid_limit() {
    let (e, t_c) = (0.8f64, 3e-3f64);
    // The latching spring of the same contact time: t_c = (pi/2) sqrt(m*/K1) (1 + e), m* = 1/2.
    let k1 = 0.5 * (std::f64::consts::FRAC_PI_2 * (1.0 + e) / t_c).powi(2);
    let latching = sheared(&format!("type = \"latching_spring\"\nk1 = {k1}\ne = {e}"));
    let dashpot = sheared(&format!(
        "type = \"spring_dashpot\"\ncontact_time = {t_c}\ne = {e}"
    ));
    for (name, a, b) in [
        ("p_yy*", latching.0, dashpot.0),
        ("p_xy*", latching.1, dashpot.1),
    ] {
        let combined = a.stderr.hypot(b.stderr);
        println!("{name}: latching {a:?}, spring-dashpot {b:?}");
        assert!(
            (a.mean - b.mean).abs() < 3.0 * combined,
            "{name}: latching {a:?}, spring-dashpot {b:?}"
        );
        // The error bars are meaningful: a few per cent, not the whole value.
        assert!(combined < 0.1 * a.mean.abs(), "{name}: {a:?} {b:?}");
    }
}
