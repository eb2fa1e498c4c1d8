//! Thermostats, chosen in the scene file under `[thermostat]`.

use crate::engine::World;
use serde::{Deserialize, Serialize};

/// A thermostat acting on the peculiar velocities after each step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Thermostat {
    /// Constant kinetic energy: after each step the peculiar velocities
    /// `c_i = v_i - shear_rate * y_i * e_x` are scaled so that
    /// `(1/N) sum (1/2) m_i c_i^2 = kinetic_energy` (energy units per particle).
    /// Translations only: spins (of a law that has them) are left as they
    /// are, unlike LAMMPS's `temp/sphere`, which counts them.
    Isokinetic {
        /// Target peculiar kinetic energy per particle.
        kinetic_energy: f64,
    },
}

impl Thermostat {
    /// Apply to the world's velocities.
    pub fn apply(&self, world: &mut World) {
        match *self {
            Thermostat::Isokinetic { kinetic_energy } => {
                let n = world.particles.len() as f64;
                let current = world.peculiar_kinetic_energy();
                if current <= 0.0 {
                    return;
                }
                let scale = (kinetic_energy * n / current).sqrt();
                // The energy the thermostat takes out is a sink like contact
                // dissipation, for the energy budget.
                world.dissipated += current - kinetic_energy * n;
                let gdot = world.cell.shear_rate;
                let p = &mut world.particles;
                for (r, v) in p.position.iter().zip(p.velocity.iter_mut()) {
                    let stream = gdot * r.y;
                    v.x = stream + (v.x - stream) * scale;
                    v.y *= scale;
                    v.z *= scale;
                }
            }
        }
    }
}
