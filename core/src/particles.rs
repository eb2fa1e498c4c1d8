//! Particle state as structure-of-arrays columns.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Spheres stored column by column: the hot loops read only the columns they need.
#[derive(Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    /// Centre positions inside the cell.
    pub position: Vec<DVec3>,
    /// Laboratory-frame velocities (mean flow included).
    pub velocity: Vec<DVec3>,
    /// Total force from the last force evaluation.
    pub force: Vec<DVec3>,
    /// Masses.
    pub mass: Vec<f64>,
    /// Radii.
    pub radius: Vec<f64>,
    /// Stable identity of each sphere (its index in the initial state); the
    /// engine reorders particles in memory for locality, ids stay.
    pub id: Vec<u32>,
    /// Angular velocities (radians per time), for a law that spins the
    /// spheres ([`ContactLaw::SPINS`](crate::law::ContactLaw::SPINS));
    /// empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub spin: Vec<DVec3>,
    /// Torques from the last force evaluation; empty without spins.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub torque: Vec<DVec3>,
}

crate::refill::refilled_clone!(Particles {
    position,
    velocity,
    force,
    mass,
    radius,
    id,
    spin,
    torque
});

impl Particles {
    /// `n` equal spheres at the origin, at rest.
    pub fn uniform(n: usize, diameter: f64, mass: f64) -> Self {
        Self {
            position: vec![DVec3::ZERO; n],
            velocity: vec![DVec3::ZERO; n],
            force: vec![DVec3::ZERO; n],
            mass: vec![mass; n],
            radius: vec![0.5 * diameter; n],
            id: (0..n as u32).collect(),
            spin: Vec::new(),
            torque: Vec::new(),
        }
    }

    /// Give every sphere a spin and a torque column (zero at first) when
    /// `spins`, or drop them: a scene holds them only for a law that spins.
    pub fn keep_spins(&mut self, spins: bool) {
        let n = if spins { self.len() } else { 0 };
        for column in [&mut self.spin, &mut self.torque] {
            column.resize(n, DVec3::ZERO);
            column.shrink_to_fit();
        }
    }

    /// Rotational kinetic energy `sum (1/2) I w^2`, `I = (2/5) m R^2` (zero
    /// without spins).
    pub fn rotational_kinetic_energy(&self) -> f64 {
        self.spin
            .iter()
            .zip(self.mass.iter().zip(&self.radius))
            .map(|(w, (m, r))| 0.5 * moment_of_inertia(*m, *r) * w.length_squared())
            .sum()
    }

    /// Total angular momentum about the origin, `sum (r_i x m_i v_i + I_i w_i)`.
    pub fn angular_momentum(&self) -> DVec3 {
        let orbital: DVec3 = (self.position.iter().zip(&self.velocity).zip(&self.mass))
            .map(|((r, v), m)| r.cross(*v * *m))
            .sum();
        let spin: DVec3 = (self.spin.iter().zip(self.mass.iter().zip(&self.radius)))
            .map(|(w, (m, r))| *w * moment_of_inertia(*m, *r))
            .sum();
        orbital + spin
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Total momentum `sum m_i v_i`.
    pub fn momentum(&self) -> DVec3 {
        self.velocity
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| *v * *m)
            .sum()
    }

    /// Bytes held by the columns (capacity, not length), for memory reports.
    pub fn heap_bytes(&self) -> usize {
        let v3 = std::mem::size_of::<DVec3>();
        (self.position.capacity()
            + self.velocity.capacity()
            + self.force.capacity()
            + self.spin.capacity()
            + self.torque.capacity())
            * v3
            + (self.mass.capacity() + self.radius.capacity()) * std::mem::size_of::<f64>()
            + self.id.capacity() * std::mem::size_of::<u32>()
    }

    /// Reorder: particle `k` afterwards is particle `order[k]` before.
    pub fn permute(&mut self, order: &[u32]) {
        fn gather<T: Copy>(column: &mut Vec<T>, order: &[u32]) {
            if !column.is_empty() {
                *column = order.iter().map(|&o| column[o as usize]).collect();
            }
        }
        gather(&mut self.position, order);
        gather(&mut self.velocity, order);
        gather(&mut self.force, order);
        gather(&mut self.mass, order);
        gather(&mut self.radius, order);
        gather(&mut self.id, order);
        gather(&mut self.spin, order);
        gather(&mut self.torque, order);
    }
}

/// Moment of inertia of a solid sphere, `(2/5) m R^2`.
#[inline(always)]
pub fn moment_of_inertia(mass: f64, radius: f64) -> f64 {
    0.4 * mass * radius * radius
}
