//! Run-time guards stop a run that cannot give meaningful numbers, with a
//! reason that names the step and the particles.

use shearcell_core::config::Scene;
use shearcell_core::prepare::prepare;
use shearcell_core::run::{Abort, run};
use shearcell_tests::{FRICTION_SCENE, default_scene_with, scene_with};

fn stop_of(
    text: &str,
    tweak: impl FnOnce(&mut shearcell_core::prepare::Prepared),
) -> Option<Abort> {
    let mut p = prepare(Scene::from_toml(text).unwrap()).unwrap();
    tweak(&mut p);
    run(&mut p, &mut |_| {}).aborted
}

#[test]
fn elastic_spheres_under_shear_have_no_steady_state() {
    let text = default_scene_with(&[
        ("e", "1.0"),
        ("warmup_strain", "0.0"),
        ("production_strain", "200.0"),
    ]);
    let stop = stop_of(&text, |_| {});
    assert!(matches!(stop, Some(Abort::Runaway { .. })), "{stop:?}");
    let message = stop.unwrap().to_string();
    assert!(
        message.contains("no steady state") && message.contains("e < 1"),
        "{message}"
    );
}

#[test]
fn inelastic_spheres_under_shear_pass_every_guard() {
    let text = default_scene_with(&[("warmup_strain", "0.0"), ("production_strain", "60.0")]);
    assert_eq!(stop_of(&text, |_| {}), None);
}

#[test]
fn a_non_finite_velocity_stops_the_run_and_names_the_particle() {
    let text = default_scene_with(&[("production_strain", "1.0"), ("warmup_strain", "0.0")]);
    let stop = stop_of(&text, |p| {
        p.sim.world_mut().particles.velocity[17].y = f64::NAN
    });
    match stop {
        Some(Abort::NonFinite { particle: 17, .. }) | Some(Abort::Jump { particle: 17, .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_non_finite_spin_stops_the_run_and_names_it() {
    // Dilute, so that the sphere meets no other before the check (a contact
    // would spread the infinity into forces, velocities and positions).
    let text = scene_with(
        FRICTION_SCENE,
        &[
            ("production_strain", "1.0"),
            ("warmup_strain", "0.0"),
            ("solids_fraction", "0.01"),
        ],
    );
    let stop = stop_of(&text, |p| {
        p.sim.world_mut().particles.spin[23].z = f64::INFINITY
    });
    match stop {
        Some(Abort::NonFinite {
            particle: 23,
            what: "spin",
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_time_step_far_too_coarse_when_forced_is_stopped() {
    let text = default_scene_with(&[("steps_per_contact", "50")])
        .replace("[run]", "[run]\ndt = 2.0e-3\nallow_coarse_dt = true");
    let stop = stop_of(&text, |_| {});
    assert!(
        matches!(
            stop,
            Some(Abort::Overlap { .. } | Abort::Jump { .. } | Abort::NonFinite { .. })
        ),
        "{stop:?}"
    );
}

#[test]
fn a_jump_past_the_skin_in_one_step_is_stopped() {
    // A dilute gas with a huge step: particles cross the skin before they touch.
    let text = default_scene_with(&[("solids_fraction", "0.002"), ("shear_rate", "0.0")])
        .replace("warmup_strain = 20.0", "warmup_time = 0.0")
        .replace("production_strain = 100.0", "production_time = 10.0")
        .replace("[run]", "[run]\ndt = 0.5\nallow_coarse_dt = true");
    let stop = stop_of(&text, |_| {});
    assert!(
        matches!(stop, Some(Abort::Jump { step: 1, .. })),
        "{stop:?}"
    );
}
