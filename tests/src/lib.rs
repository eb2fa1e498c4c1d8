//! Shared helpers for the integration tests in `tests/tests/`.

use serde_json::Value;
use shearcell_core::DVec3;
use shearcell_core::cell::LeesEdwardsCell;
use shearcell_core::engine::{Engine, Simulation, World};
use shearcell_core::law::ContactLaw;
use shearcell_core::particles::Particles;

/// What a head-on binary collision gave.
#[derive(Clone, Copy, Debug)]
pub struct Collision {
    /// Separation speed over approach speed.
    pub restitution: f64,
    /// How long the pair felt a non-zero force.
    pub force_duration: f64,
}

/// Two unit spheres (diameter 1, mass 1) approaching head-on at relative speed
/// `v0` in a large unsheared cell, stepped with `dt` until they part.
pub fn head_on<L: ContactLaw>(law: L, v0: f64, dt: f64) -> Collision {
    let mut particles = Particles::uniform(2, 1.0, 1.0);
    particles.position = vec![DVec3::new(4.0, 5.0, 5.0), DVec3::new(5.0 + 1e-9, 5.0, 5.0)];
    particles.velocity = vec![
        DVec3::new(0.5 * v0, 0.0, 0.0),
        DVec3::new(-0.5 * v0, 0.0, 0.0),
    ];
    let world = World {
        particles,
        cell: LeesEdwardsCell::new(DVec3::splat(10.0), 0.0),
        time: 0.0,
        step: 0,
        dissipated: 0.0,
        collisions: 0,
    };
    let mut engine = Engine::new(law, world, dt, 0.2, None).expect("cell fits");
    let mut force_steps = 0u64;
    let limit = (100.0 / (v0 * dt)) as u64;
    for _ in 0..limit {
        engine.step(false);
        let p = &engine.world().particles;
        if p.force[0].length() > 0.0 {
            force_steps += 1;
        }
        let gap = p.position[1].x - p.position[0].x;
        if gap > 1.0 + 1e-6 && p.velocity[1].x > p.velocity[0].x {
            break;
        }
    }
    let p = &engine.world().particles;
    Collision {
        restitution: (p.velocity[1].x - p.velocity[0].x) / v0,
        force_duration: force_steps as f64 * dt,
    }
}

/// Run a scene given as TOML text and return its `summary.json` value.
pub fn run_scene(toml_text: &str) -> Value {
    let scene = shearcell_core::config::Scene::from_toml(toml_text).expect("scene parses");
    let (summary, _) = shearcell_app::runner::execute(scene, &mut |_| {}).expect("scene runs");
    summary
}

/// Mean and standard error of a quantity in a summary.
pub fn quantity(summary: &Value, name: &str) -> (f64, f64) {
    let q = &summary["quantities"][name];
    let get = |k: &str| {
        q[k].as_f64()
            .unwrap_or_else(|| panic!("summary has no {name}.{k}: {q}"))
    };
    (get("mean"), get("stderr"))
}

/// The default scene with some `key = value` lines replaced, for variants of it.
pub fn default_scene_with(replacements: &[(&str, &str)]) -> String {
    let mut text = shearcell_app::runner::DEFAULT_SCENE.to_string();
    for (key, value) in replacements {
        let line = text
            .lines()
            .find(|l| l.split('=').next().is_some_and(|k| k.trim() == *key))
            .unwrap_or_else(|| panic!("default scene has no key {key}"))
            .to_string();
        text = text.replace(&line, &format!("{key} = {value}"));
    }
    text
}
