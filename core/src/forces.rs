//! The pair loop, generic over the contact law.
//!
//! `accumulate::<L, TALLY>` is compiled once per law and per tally flag: on
//! steps nobody observes (`TALLY = false`) the virial and stored-energy sums are
//! not in the code at all.

use crate::cell::LeesEdwardsCell;
use crate::law::{ContactLaw, PairState};
use crate::neighbour::VerletList;
use crate::particles::Particles;
use crate::team::{Team, lock};
use glam::{DMat3, DVec3};
use std::sync::{Mutex, OnceLock};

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
    /// The largest overlap over all pairs in range, and the pair (every step:
    /// the run-time guards read it).
    pub max_overlap: (f64, u32, u32),
}

impl PairTotals {
    /// Add another chunk's sums (chunks are combined in a fixed order).
    fn merge(&mut self, o: &PairTotals) {
        self.dissipated += o.dissipated;
        self.new_contacts += o.new_contacts;
        self.virial += o.virial;
        self.stored_energy += o.stored_energy;
        self.active_pairs += o.active_pairs;
        if o.max_overlap.0 > self.max_overlap.0 {
            self.max_overlap = o.max_overlap;
        }
    }
}

/// Particles per chunk of the pair loop. It does not depend on the number of
/// threads, so neither do the sums: a run gives the same bits on 1 or 2 threads.
pub const CHUNK: usize = 1024;

/// Fewest particles for which the per-particle passes (integration, list
/// building) run in parallel.
pub const PARALLEL_MIN: usize = 4 * CHUNK;

/// Reused buffers of the pair loop.
#[derive(Clone, Debug, Default)]
pub struct PairScratch {
    /// Per chunk: forces on particles outside the chunk, applied after all
    /// chunks in chunk order.
    spill: Vec<Vec<(u32, DVec3)>>,
}

/// The read-only inputs of the pair loop.
struct Inputs<'a, L> {
    law: &'a L,
    position: &'a [DVec3],
    velocity: &'a [DVec3],
    mass: &'a [f64],
    radius: &'a [f64],
    cell: &'a LeesEdwardsCell,
    list: &'a VerletList,
    dt: f64,
}

/// The number of inner-list pairs in rows of chunk `c`.
fn pairs_of(list: &VerletList, c: usize, n: usize) -> usize {
    let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(n));
    (list.start[hi] - list.start[lo]) as usize
}

/// Zero the forces, then add every listed pair's force.
///
/// Rows of the half list are processed in fixed chunks of [`CHUNK`] particles,
/// spread over the team when there is more than one. Inside a chunk, the reaction on a
/// partner in the same chunk is added at once; a reaction on another chunk's
/// particle is spilled, and added once all chunks are done, in chunk order:
/// so every particle's sum runs in the same order on any number of threads.
/// On a team, each member adds the spills onto its own particles (after a
/// barrier), so that no thread writes another's force lines.
pub fn accumulate<L: ContactLaw, const TALLY: bool>(
    law: &L,
    particles: &mut Particles,
    cell: &LeesEdwardsCell,
    list: &VerletList,
    history: &mut [L::History],
    dt: f64,
    (scratch, team): (&mut PairScratch, &mut Team),
) -> PairTotals {
    let Particles {
        position,
        velocity,
        force,
        mass,
        radius,
        ..
    } = particles;
    let n = position.len();
    let chunks = n.div_ceil(CHUNK);
    scratch.spill.resize_with(chunks, Vec::new);
    let inputs = Inputs {
        law,
        position,
        velocity,
        mass,
        radius,
        cell,
        list,
        dt,
    };
    let mut totals = PairTotals::default();
    if team.members() == 1 {
        let (mut f_rest, mut h_rest) = (&mut force[..], history);
        for (c, spill) in scratch.spill.iter_mut().enumerate() {
            let (f, fs) = f_rest.split_at_mut(CHUNK.min(f_rest.len()));
            let (h, hs) = h_rest.split_at_mut(pairs_of(list, c, n));
            (f_rest, h_rest) = (fs, hs);
            totals.merge(&chunk::<L, TALLY>(&inputs, c * CHUNK, f, h, spill));
        }
        add_spills(scratch.spill.iter(), 0..n, |j, f| force[j] -= f);
        return totals;
    }
    // Each chunk's force and history slices and its spill buffer (lent out
    // for the pass), locked by the member that owns the chunk: nobody else
    // touches them. What a chunk leaves for the others is published once it
    // is done.
    let mut parts = Vec::with_capacity(chunks);
    let mut h_rest = history;
    for (f, spill) in force.chunks_mut(CHUNK).zip(&mut scratch.spill) {
        let (h, hs) = h_rest.split_at_mut(pairs_of(list, parts.len(), n));
        h_rest = hs;
        parts.push(Mutex::new((f, h, std::mem::take(spill))));
    }
    let done: Vec<OnceLock<(PairTotals, Spill)>> = (0..chunks).map(|_| OnceLock::new()).collect();
    let blocks: Vec<_> = (0..team.members()).map(|r| team.block(r, chunks)).collect();
    team.run_in_two(
        &|rank| {
            for c in blocks[rank].clone() {
                let mut part = lock(&parts[c]);
                let (f, h, spill) = &mut *part;
                let sums = chunk::<L, TALLY>(&inputs, c * CHUNK, f, h, spill);
                done[c]
                    .set((sums, std::mem::take(spill)))
                    .expect("each chunk is done once");
            }
        },
        &|rank| {
            let own = blocks[rank].clone();
            let mut mine: Vec<_> = own.clone().map(|c| lock(&parts[c])).collect();
            let spills = done.iter().map(|d| &published(d).1);
            let particles = own.start * CHUNK..(own.end * CHUNK).min(n);
            add_spills(spills, particles, |j, f| {
                mine[j / CHUNK - own.start].0[j % CHUNK] -= f;
            });
        },
    );
    for (d, kept) in done.into_iter().zip(&mut scratch.spill) {
        let (sums, spill) = d.into_inner().expect("every chunk is done");
        totals.merge(&sums);
        *kept = spill;
    }
    totals
}

/// A chunk's reactions on other chunks' particles: `(j, f)`, to subtract.
type Spill = Vec<(u32, DVec3)>;

/// Subtract every spilled reaction on a particle in `particles`, going
/// through the chunks' lists in chunk order.
fn add_spills<'a>(
    spills: impl Iterator<Item = &'a Spill>,
    particles: std::ops::Range<usize>,
    mut subtract: impl FnMut(usize, DVec3),
) {
    for spill in spills {
        for &(j, f) in spill {
            let j = j as usize;
            if particles.contains(&j) {
                subtract(j, f);
            }
        }
    }
}

fn published<T>(cell: &OnceLock<T>) -> &T {
    cell.get()
        .expect("the first half of the pass is done on every member")
}

/// One chunk of rows, starting at particle `base`; `force` and `history` are
/// the chunk's own slices. The chunk's pairs are visited in one flat loop.
fn chunk<L: ContactLaw, const TALLY: bool>(
    inp: &Inputs<'_, L>,
    base: usize,
    force: &mut [DVec3],
    history: &mut [L::History],
    spill: &mut Vec<(u32, DVec3)>,
) -> PairTotals {
    let (position, velocity, mass, radius) = (inp.position, inp.velocity, inp.mass, inp.radius);
    let (law, cell, list) = (inp.law, inp.cell, inp.list);
    force.fill(DVec3::ZERO);
    spill.clear();
    let end = base + force.len();
    let pairs = list.start[base] as usize..list.start[end] as usize;
    let mut totals = PairTotals::default();
    let jump = cell.image_velocity();
    let images = cell.images();
    let owners = list.owner[pairs.clone()].iter();
    for ((&i, &j), h) in owners.zip(&list.partner[pairs]).zip(history) {
        let (i, j) = (i as usize, j as usize);
        let sum_radii = radius[i] + radius[j];
        let range = law.range(sum_radii);
        let (d, image_row) = images.minimum_image(position[i] - position[j]);
        let r2 = d.length_squared();
        if r2 >= range * range {
            *h = L::History::default();
            continue;
        }
        let r = r2.sqrt();
        let approach_speed = if L::NEEDS_VELOCITY {
            let mut dv = velocity[i] - velocity[j];
            dv.x -= image_row * jump;
            -dv.dot(d) / r
        } else {
            0.0
        };
        let (mi, mj) = (mass[i], mass[j]);
        let pair = PairState {
            distance: r,
            overlap: sum_radii - r,
            approach_speed,
            reduced_mass: mi * mj / (mi + mj),
            dt: inp.dt,
        };
        let out = law.interact(&pair, h);
        totals.dissipated += out.dissipated;
        totals.new_contacts += out.new_contact as u64;
        if out.force != 0.0 {
            let f = d * (out.force / r);
            force[i - base] += f;
            if (base..end).contains(&j) {
                force[j - base] -= f;
            } else {
                spill.push((j as u32, f));
            }
            if TALLY {
                totals.virial += DMat3::from_cols(d * f.x, d * f.y, d * f.z);
                totals.active_pairs += 1;
            }
        }
        if TALLY {
            totals.stored_energy += out.energy;
        }
        if pair.overlap > totals.max_overlap.0 {
            totals.max_overlap = (pair.overlap, i as u32, j as u32);
        }
    }
    totals
}
