//! A head-on binary collision: the basic experiment on a contact law.

use crate::cell::LeesEdwardsCell;
use crate::engine::{Engine, Simulation, World};
use crate::law::ContactLaw;
use crate::particles::Particles;
use glam::DVec3;

/// What a head-on binary collision gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Collision {
    /// Separation speed over approach speed.
    pub restitution: f64,
    /// How long the pair felt a non-zero force.
    pub force_duration: f64,
    /// Largest overlap reached.
    pub max_overlap: f64,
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
    let world = World::new(particles, LeesEdwardsCell::new(DVec3::splat(10.0), 0.0));
    let mut engine =
        Engine::new(law, world, dt, (0.2, 0.2), None).expect("a 10^3 cell fits two spheres");
    let (mut force_steps, mut max_overlap) = (0u64, 0.0f64);
    let limit = (100.0 / (v0 * dt)) as u64;
    for _ in 0..limit {
        engine.step(false);
        let p = &engine.world().particles;
        if p.force[0].length() > 0.0 {
            force_steps += 1;
        }
        let gap = p.position[1].x - p.position[0].x;
        max_overlap = max_overlap.max(1.0 - gap);
        if gap > 1.0 + 1e-6 && p.velocity[1].x > p.velocity[0].x {
            break;
        }
    }
    let p = &engine.world().particles;
    Collision {
        restitution: (p.velocity[1].x - p.velocity[0].x) / v0,
        force_duration: force_steps as f64 * dt,
        max_overlap,
    }
}
