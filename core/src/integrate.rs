//! The velocity-Verlet updates of the particle columns: the half kick
//! `v += f h / m`, and the first half kick fused with the drift
//! `r += v dt` (with the Lees-Edwards wrap), so that a step reads and writes
//! the columns in two passes, not three.
//!
//! The kick runs over fixed chunks ([`chunk_len`]) of particles, spread over a
//! [`Team`] when it has helpers; the kick-drift runs on each member's rows
//! inside the steps' team job ([`fused`](crate::fused)). The per-particle
//! arithmetic does not depend on the chunking, so neither do the results.

use crate::cell::LeesEdwardsCell;
use crate::forces::chunk_len;
use crate::particles::{Particles, moment_of_inertia};
use crate::prefetch;
use crate::team::Team;
use glam::DVec3;

/// How many particles ahead of a pass its stores are prefetched (see
/// [`prefetch`]; 12 to 32 measured the same).
const AHEAD: usize = 16;

/// Largest squared movements of a drift.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Moved {
    /// Largest squared peculiar displacement since the neighbour list was built.
    pub displacement_sq: f64,
    /// Largest squared distance moved in this step.
    pub step_sq: f64,
}

impl Moved {
    /// The larger of each.
    pub fn max(self, o: Moved) -> Moved {
        Moved {
            displacement_sq: larger(self.displacement_sq, o.displacement_sq),
            step_sq: larger(self.step_sq, o.step_sq),
        }
    }
}

/// `a.max(b)` without the NaN handling of `f64::max` (a NaN is caught by the
/// run's non-finite guard, not here).
#[inline(always)]
fn larger(a: f64, b: f64) -> f64 {
    if b > a { b } else { a }
}

/// Half kick: `v_i += f_i h / m_i` for every particle, and `w_i += t_i h /
/// I_i` for every spin (when the particles have spins).
pub fn kick(p: &mut Particles, h: f64, team: &mut Team) {
    let rows = |(v, (f, m)): (&mut [DVec3], (&[DVec3], &[f64]))| kick_rows(v, f, m, h);
    let chunk = chunk_len(p.len());
    let items = p
        .velocity
        .chunks_mut(chunk)
        .zip(p.force.chunks(chunk).zip(p.mass.chunks(chunk)))
        .collect();
    team.map(items, rows);
    kick_spin_rows(&mut p.spin, &p.torque, &p.mass, &p.radius, h);
}

/// Kick these spins by `h`: `w_i += t_i h / I_i`, `I_i = (2/5) m_i R_i^2`
/// (nothing for no spins).
pub fn kick_spin_rows(w: &mut [DVec3], t: &[DVec3], m: &[f64], radius: &[f64], h: f64) {
    for (w, (t, (m, r))) in w.iter_mut().zip(t.iter().zip(m.iter().zip(radius))) {
        *w += *t * (h / moment_of_inertia(*m, *r));
    }
}

#[inline(always)]
fn kick_rows(v: &mut [DVec3], f: &[DVec3], m: &[f64], h: f64) {
    let n = v.len();
    let (f, m) = (&f[..n], &m[..n]);
    let mut per_mass = PerMass::new(h);
    for i in 0..n {
        prefetch::for_write(v, i + AHEAD);
        v[i] += f[i] * per_mass.of(m[i]);
    }
}

/// `h / m`, divided again only when the mass differs from the last one (equal
/// spheres: once per chunk instead of once per particle; same bits either way),
/// kept in all three components (the product with a force needs no broadcast
/// per particle).
struct PerMass {
    h: f64,
    mass: f64,
    value: DVec3,
}

impl PerMass {
    #[inline(always)]
    fn new(h: f64) -> Self {
        Self {
            h,
            mass: f64::NAN,
            value: DVec3::NAN,
        }
    }

    #[inline(always)]
    fn of(&mut self, m: f64) -> DVec3 {
        if m != self.mass {
            self.change(m);
        }
        self.value
    }

    /// Out of line, so that the compiler keeps the branch instead of
    /// dividing on every particle and selecting the result.
    #[cold]
    #[inline(never)]
    fn change(&mut self, m: f64) {
        self.mass = m;
        self.value = DVec3::splat(self.h / m);
    }
}

/// `0 <= x < l` for `l > 0`, on the bit patterns: non-negative doubles order
/// like their bits, and a negative `x` (sign bit set) compares above any
/// positive `l`. A `-0.0` or a NaN counts as outside (the wrap leaves them be).
#[inline(always)]
fn within(x: f64, l: f64) -> bool {
    x.to_bits() < l.to_bits()
}

/// Kick by `h` (zero for none), then drift each of these rows by `dt`, wrap
/// it into the cell and add its peculiar displacement to `d` (or store it
/// there, if `fresh`: the entries count as zero); the largest movements. (On the team, [`fused`](crate::fused) runs it on each member's
/// rows.)
///
/// The peculiar displacement takes the mean flow at the mid-step height,
/// `dr_x - shear_rate (y + dy/2) dt`.
///
/// Not inlined: compiled on its own, the loop keeps its values in registers
/// (inlined into the team job's closure it spilled them to the stack, and a
/// kick-drift at N = 8000 took 40 us instead of 30).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub fn kick_drift_rows(
    r: &mut [DVec3],
    v: &mut [DVec3],
    (d, fresh): (&mut [DVec3], bool),
    f: &[DVec3],
    m: &[f64],
    cell: &LeesEdwardsCell,
    h: f64,
    dt: f64,
) -> Moved {
    let n = r.len();
    let (v, d, f, m) = (&mut v[..n], &mut d[..n], &f[..n], &m[..n]);
    let flow = cell.shear_rate * dt;
    let length = cell.length;
    let mut moved = Moved::default();
    let mut per_mass = PerMass::new(h);
    for i in 0..n {
        prefetch::for_write(r, i + AHEAD);
        prefetch::for_write(v, i + AHEAD);
        let vi = v[i] + f[i] * per_mass.of(m[i]);
        let ri = r[i];
        let step = vi * dt;
        let mut peculiar = step;
        peculiar.x -= flow * (ri.y + 0.5 * step.y);
        let di = if fresh { peculiar } else { d[i] + peculiar };
        let moved_to = ri + step;
        r[i] = moved_to;
        v[i] = vi;
        d[i] = di;
        if !(within(moved_to.x, length.x)
            & within(moved_to.y, length.y)
            & within(moved_to.z, length.z))
        {
            wrap(cell, &mut r[i], &mut v[i]);
        }
        moved.displacement_sq = larger(moved.displacement_sq, di.length_squared());
        moved.step_sq = larger(moved.step_sq, step.length_squared());
    }
    moved
}

/// The rare path of the drift, kept out of the loop so that its registers
/// stay free.
#[cold]
#[inline(never)]
fn wrap(cell: &LeesEdwardsCell, r: &mut DVec3, v: &mut DVec3) {
    cell.wrap(r, v);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forces::PARALLEL_MIN;

    /// Spheres with distinct masses, forces and velocities, some about to
    /// leave the cell through each face.
    fn spheres(n: usize, cell: &LeesEdwardsCell) -> Particles {
        let mut p = Particles::uniform(n, 1.0, 1.0);
        for i in 0..n {
            let t = i as f64;
            let u = DVec3::new((t * 0.37).fract(), (t * 0.61).fract(), (t * 0.83).fract());
            p.position[i] = u * cell.length;
            p.velocity[i] = DVec3::new((t * 1.3).sin(), (t * 1.7).cos(), (t * 0.7).sin()) * 40.0;
            p.force[i] = DVec3::new((t * 2.1).cos(), (t * 0.3).sin(), (t * 1.1).cos()) * 100.0;
            p.mass[i] = 1.0 + (t * 0.13).fract();
        }
        p
    }

    /// The textbook update, one particle at a time.
    fn by_hand(p: &mut Particles, d: &mut [DVec3], cell: &LeesEdwardsCell, h: f64, dt: f64) {
        for (i, d) in d.iter_mut().enumerate() {
            p.velocity[i] += p.force[i] * h / p.mass[i];
            let (r, v) = (p.position[i], p.velocity[i]);
            *d += v * dt - DVec3::X * cell.shear_rate * (r.y + 0.5 * v.y * dt) * dt;
            p.position[i] += v * dt;
            let (mut r, mut v) = (p.position[i], p.velocity[i]);
            cell.wrap(&mut r, &mut v);
            (p.position[i], p.velocity[i]) = (r, v);
        }
    }

    #[test]
    fn kick_drift_equals_kick_then_drift_from_old_or_fresh_displacements() {
        let mut cell = LeesEdwardsCell::new(DVec3::new(30.0, 20.0, 25.0), 2.0);
        cell.offset = 7.3;
        let n = 300;
        for fresh in [false, true] {
            let mut fused = spheres(n, &cell);
            let mut plain = fused.clone();
            let mut d_fused = vec![DVec3::splat(0.01); n];
            // Fresh entries count as zero, whatever they hold.
            let mut d_plain = vec![DVec3::splat(if fresh { 0.0 } else { 0.01 }); n];
            let p = &mut fused;
            let moved = kick_drift_rows(
                &mut p.position,
                &mut p.velocity,
                (&mut d_fused, fresh),
                &p.force,
                &p.mass,
                &cell,
                0.05,
                0.1,
            );
            by_hand(&mut plain, &mut d_plain, &cell, 0.05, 0.1);
            for i in 0..n {
                assert!((fused.position[i] - plain.position[i]).length() < 1e-12);
                assert!((fused.velocity[i] - plain.velocity[i]).length() < 1e-12);
                assert!((d_fused[i] - d_plain[i]).length() < 1e-12, "{fresh} {i}");
            }
            let inside = |r: &DVec3| r.cmpge(DVec3::ZERO).all() && r.cmplt(cell.length).all();
            assert!(fused.position.iter().all(inside));
            let most = d_plain
                .iter()
                .map(|d| d.length_squared())
                .fold(0.0, f64::max);
            assert_eq!(moved.displacement_sq, most);
        }
    }

    #[test]
    fn kick_adds_force_over_mass() {
        let cell = LeesEdwardsCell::new(DVec3::splat(10.0), 0.0);
        for (n, members) in [10, PARALLEL_MIN + 5]
            .into_iter()
            .flat_map(|n| [(n, 1), (n, 2)])
        {
            let mut p = spheres(n, &cell);
            let before = p.velocity.clone();
            kick(&mut p, 0.25, &mut Team::new(members));
            for (i, v0) in before.iter().enumerate() {
                let expect = *v0 + p.force[i] * 0.25 / p.mass[i];
                assert!((p.velocity[i] - expect).length() < 1e-12);
            }
        }
    }
}
