//! The power-law soft-sphere law (`power_law`) is history-free: a scene that
//! uses it allocates no contact-history store, and its force is the one the
//! pair loop applies.

use glam::DVec3;
use shearcell_app::validate::hoover_scene;
use shearcell_core::cell::LeesEdwardsCell;
use shearcell_core::engine::{Engine, Simulation, World};
use shearcell_core::law::ContactLaw;
use shearcell_core::particles::Particles;
use shearcell_core::prepare::prepare;
use shearcell_models::power_law::PowerLaw;

#[test]
fn a_power_law_scene_allocates_no_history_store() {
    assert_eq!(size_of::<<PowerLaw as ContactLaw>::History>(), 0);
    let mut p = prepare(hoover_scene(1.0).expect("embedded scene")).expect("prepares");
    assert_eq!(p.sim.law_name(), "power_law");
    for _ in 0..50 {
        p.sim.step(false);
    }
    assert!(
        p.sim.list_builds().0 > 1,
        "the list was rebuilt during the steps"
    );
    assert_eq!(p.sim.history_bytes(), 0);
}

#[test]
fn the_engine_applies_the_power_law_force_along_the_line_of_centres() {
    let law = PowerLaw::new(12.0, 1.0, 1.0, 2.458);
    let mut particles = Particles::uniform(2, 1.0, 1.0);
    let r = 1.1;
    particles.position = vec![DVec3::new(3.0, 3.0, 3.0), DVec3::new(3.0 + r, 3.0, 3.0)];
    let world = World::new(particles, LeesEdwardsCell::new(DVec3::splat(8.0), 0.0));
    let engine = Engine::new(law, world, 1e-3, (0.4, 0.4), None).expect("cell fits");
    // Listed, but its history takes no memory.
    assert_eq!(engine.history().len(), 1);
    assert_eq!(engine.history_bytes(), 0);
    let expected = 12.0 / r.powi(13);
    let f = engine.world().particles.force[0];
    assert!(
        (f - DVec3::new(-expected, 0.0, 0.0)).length() < 1e-12 * expected,
        "{f}"
    );
    let u = engine.pairs().stored_energy;
    assert!((u - r.powi(-12)).abs() < 1e-12 * u, "{u}");
}
