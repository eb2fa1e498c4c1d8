//! Total momentum is conserved without shear.

use shearcell_core::config::Scene;
use shearcell_core::prepare::prepare;
use shearcell_core::run::run;
use shearcell_tests::default_scene_with;

#[test]
fn total_momentum_is_conserved_without_shear() {
    let text = default_scene_with(&[
        ("shear_rate", "0.0"),
        ("warmup_strain", "0.0"),
        ("production_strain", "0.0"),
    ])
    .replace("warmup_strain = 0.0", "warmup_time = 0.0")
    .replace("production_strain = 0.0", "production_time = 10.0");
    let scene = Scene::from_toml(&text).unwrap();
    let mut p = prepare(scene).unwrap();
    let before = p.sim.world().particles.momentum();
    let outcome = run(&mut p, &mut |_| {});
    let world = p.sim.world();
    assert!(
        world.collisions > 1000,
        "only {} collisions",
        world.collisions
    );
    assert!(outcome.steps > 10_000);
    let after = world.particles.momentum();
    assert!((after - before).length() < 1e-10, "{before} -> {after}");
}

#[test]
fn particles_are_reordered_in_memory_but_keep_their_ids() {
    let text = default_scene_with(&[("warmup_strain", "0.0"), ("production_strain", "5.0")]);
    let mut p = prepare(Scene::from_toml(&text).unwrap()).unwrap();
    let before = p.sim.world().particles.clone();
    run(&mut p, &mut |_| {});
    let after = &p.sim.world().particles;
    assert!(
        p.sim.list_builds().0 > 40,
        "only {} list builds",
        p.sim.list_builds().0
    );
    assert_ne!(after.id, before.id, "the engine never sorted the particles");
    let mut ids = after.id.clone();
    ids.sort_unstable();
    assert_eq!(ids, before.id, "ids are a permutation of the original ones");
}
