//! The pair loop, generic over the contact law.
//!
//! `accumulate::<L, TALLY>` is compiled once per law and per tally flag: on
//! steps nobody observes (`TALLY = false`) the virial and stored-energy sums are
//! not in the code at all.

use crate::cell::LeesEdwardsCell;
use crate::law::{ContactLaw, PairState};
use crate::neighbour::VerletList;
use crate::particles::Particles;
use glam::{DMat3, DVec3};

/// Sums over pairs from one force evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairTotals {
    /// Energy dissipated by all pairs in this evaluation.
    pub dissipated: f64,
    /// Contacts that began in this evaluation.
    pub new_contacts: u64,
    /// Tallied only when asked: `sum_{pairs} r_ij (x) F_ij` (row a, column b is `r_a F_b`).
    pub virial: DMat3,
    /// Tallied only when asked: energy stored in all pairs.
    pub stored_energy: f64,
    /// Tallied only when asked: pairs with a non-zero force.
    pub active_pairs: u64,
    /// Tallied only when asked: the largest overlap over all pairs, and the pair.
    pub max_overlap: (f64, u32, u32),
}

/// Zero the forces, then add every listed pair's force.
pub fn accumulate<L: ContactLaw, const TALLY: bool>(
    law: &L,
    particles: &mut Particles,
    cell: &LeesEdwardsCell,
    list: &VerletList,
    history: &mut [L::History],
    dt: f64,
) -> PairTotals {
    let Particles {
        position,
        velocity,
        force,
        mass,
        radius,
    } = particles;
    force.iter_mut().for_each(|f| *f = DVec3::ZERO);
    let mut totals = PairTotals::default();
    let jump = cell.image_velocity();
    for i in 0..position.len() {
        let (ri, vi, mi, ai) = (position[i], velocity[i], mass[i], radius[i]);
        let mut fi = DVec3::ZERO;
        let row = list.start[i] as usize..list.start[i + 1] as usize;
        for (&j, h) in list.partner[row.clone()].iter().zip(&mut history[row]) {
            let j = j as usize;
            let sum_radii = ai + radius[j];
            let range = law.range(sum_radii);
            let (d, row) = cell.minimum_image(ri - position[j]);
            let r2 = d.length_squared();
            if r2 >= range * range {
                *h = L::History::default();
                continue;
            }
            let r = r2.sqrt();
            let approach_speed = if L::NEEDS_VELOCITY {
                let mut dv = vi - velocity[j];
                dv.x -= row * jump;
                -dv.dot(d) / r
            } else {
                0.0
            };
            let mj = mass[j];
            let pair = PairState {
                distance: r,
                overlap: sum_radii - r,
                approach_speed,
                reduced_mass: mi * mj / (mi + mj),
                dt,
            };
            let out = law.interact(&pair, h);
            totals.dissipated += out.dissipated;
            totals.new_contacts += out.new_contact as u64;
            let f = d * (out.force / r);
            fi += f;
            force[j] -= f;
            if TALLY {
                totals.virial += DMat3::from_cols(d * f.x, d * f.y, d * f.z);
                totals.stored_energy += out.energy;
                totals.active_pairs += (out.force != 0.0) as u64;
                if pair.overlap > totals.max_overlap.0 {
                    totals.max_overlap = (pair.overlap, i as u32, j as u32);
                }
            }
        }
        force[i] += fi;
    }
    totals
}
