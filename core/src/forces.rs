//! The pair loop, generic over the contact law.
//!
//! `accumulate::<L, TALLY>` is compiled once per law and per tally flag: on
//! steps nobody observes (`TALLY = false`) the virial and stored-energy sums are
//! not in the code at all.

use crate::cell::LeesEdwardsCell;
use crate::law::{ContactLaw, PairState};
use crate::neighbour::VerletList;
use crate::particles::Particles;
use crate::team::{Team, block_of_rows, lock};
use glam::{DMat3, DVec3};
use std::ops::Range;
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

/// The read-only inputs of the pair loop, apart from the positions and
/// velocities (which a fused pass lends out for the drift first).
struct Inputs<'a, L> {
    law: &'a L,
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

/// Zero the forces, then add every listed pair's force: a [`ForcePass`] on
/// the team, in two halves.
pub fn accumulate<L: ContactLaw, const TALLY: bool>(
    law: &L,
    particles: &mut Particles,
    cell: &LeesEdwardsCell,
    list: &VerletList,
    history: &mut [L::History],
    dt: f64,
    (scratch, team): (&mut PairScratch, &mut Team),
) -> PairTotals {
    let (position, velocity, columns) = Columns::split(particles);
    let pass = ForcePass::<L, TALLY>::new(law, columns, (cell, list), history, dt, scratch, team);
    team.run_in_two(&|rank| pass.rows(rank, position, velocity), &|rank| {
        pass.add_spills(rank)
    });
    pass.finish(scratch)
}

/// The particle columns a [`ForcePass`] writes or reads besides positions
/// and velocities.
pub struct Columns<'a> {
    /// Forces, written.
    pub force: &'a mut [DVec3],
    /// Masses.
    pub mass: &'a [f64],
    /// Radii.
    pub radius: &'a [f64],
}

impl<'a> Columns<'a> {
    /// The particles' positions, velocities, and the rest for a pass.
    pub fn split(p: &'a mut Particles) -> (&'a mut [DVec3], &'a mut [DVec3], Self) {
        let Particles {
            position,
            velocity,
            force,
            mass,
            radius,
            ..
        } = p;
        let rest = Columns {
            force,
            mass,
            radius,
        };
        (position, velocity, rest)
    }
}

/// A chunk's own slices: its forces, its pairs' history, its spilled
/// reactions.
type Part<'a, H> = (&'a mut [DVec3], &'a mut [H], Spill);

/// One evaluation of the pair loop, spread over a team.
///
/// Rows of the half list are processed in fixed chunks of [`CHUNK`]
/// particles, each member taking its block of chunks (see
/// [`block_of_rows`]). Inside a chunk, the reaction on a partner in the same
/// chunk is added at once; a reaction on another chunk's particle is spilled,
/// and added once all chunks are done, in chunk order, by the member that owns
/// the particle ([`add_spills`](Self::add_spills), after a barrier): so every
/// particle's sum runs in the same order on any number of threads, and no
/// thread writes another's force lines.
pub struct ForcePass<'a, L: ContactLaw, const TALLY: bool> {
    inputs: Inputs<'a, L>,
    /// Each chunk's slices (lent out for the pass), locked by the member that
    /// owns the chunk: nobody else touches them.
    parts: Vec<Mutex<Part<'a, L::History>>>,
    /// What each chunk leaves for the others, published once it is done:
    /// its sums, its spilled reactions and the particles they fall on.
    done: Vec<OnceLock<(PairTotals, Spill, Range<usize>)>>,
    /// Members of the team (each takes its [`block_of_rows`] of chunks).
    members: usize,
    n: usize,
}

impl<'a, L: ContactLaw, const TALLY: bool> ForcePass<'a, L, TALLY> {
    /// Lend out the forces and the history for one pass, chunk by chunk.
    pub fn new(
        law: &'a L,
        columns: Columns<'a>,
        (cell, list): (&'a LeesEdwardsCell, &'a VerletList),
        history: &'a mut [L::History],
        dt: f64,
        scratch: &mut PairScratch,
        team: &Team,
    ) -> Self {
        let n = columns.force.len();
        let chunks = n.div_ceil(CHUNK);
        scratch.spill.resize_with(chunks, Vec::new);
        let mut parts = Vec::with_capacity(chunks);
        let mut h_rest = history;
        for (f, spill) in columns.force.chunks_mut(CHUNK).zip(&mut scratch.spill) {
            let (h, hs) = h_rest.split_at_mut(pairs_of(list, parts.len(), n));
            h_rest = hs;
            parts.push(Mutex::new((f, h, std::mem::take(spill))));
        }
        Self {
            inputs: Inputs {
                law,
                mass: columns.mass,
                radius: columns.radius,
                cell,
                list,
                dt,
            },
            parts,
            done: (0..chunks).map(|_| OnceLock::new()).collect(),
            members: team.members(),
            n,
        }
    }

    /// The chunks of member `rank`, in order.
    pub fn chunks(&self, rank: usize) -> Range<usize> {
        block_of_rows(rank, self.members, self.n, CHUNK)
    }

    /// The forces of chunk `c` as they stand (before this pass: the last
    /// pass's), for a kick on the same member before its pair loop.
    pub fn force_of(&self, c: usize) -> std::sync::MutexGuard<'_, Part<'a, L::History>> {
        lock(&self.parts[c])
    }

    /// First half, on member `rank`: the pair loop over its rows.
    pub fn rows(&self, rank: usize, position: &[DVec3], velocity: &[DVec3]) {
        for c in self.chunks(rank) {
            let mut part = lock(&self.parts[c]);
            let (f, h, spill) = &mut *part;
            let sums =
                chunk::<L, TALLY>(&self.inputs, (position, velocity), c * CHUNK, f, h, spill);
            let targets = targets(spill);
            self.done[c]
                .set((sums, std::mem::take(spill), targets))
                .expect("each chunk is done once");
        }
    }

    /// Second half, on member `rank` once every member is done with the
    /// first: the spilled reactions onto its own particles (from the chunks
    /// whose lists reach them: with the particles in spatial order, a chunk
    /// spills onto the next few, so each member reads about its share of
    /// the lists instead of all of them; the last chunks also spill across
    /// the periodic wrap onto the first, and every member reads theirs).
    pub fn add_spills(&self, rank: usize) {
        if self.done.iter().all(|d| published(d).1.is_empty()) {
            return;
        }
        let own = self.chunks(rank);
        let mut mine: Vec<_> = own.clone().map(|c| lock(&self.parts[c])).collect();
        let particles = own.start * CHUNK..(own.end * CHUNK).min(self.n);
        let spills = self
            .done
            .iter()
            .map(published)
            .filter(|d| d.2.start < particles.end && particles.start < d.2.end)
            .map(|d| &d.1);
        add_spills(spills, particles.clone(), |j, f| {
            mine[j / CHUNK - own.start].0[j % CHUNK] -= f;
        });
    }

    /// The sums of the pass, in chunk order (nothing if the pass did not
    /// run); the spill buffers go back to `scratch` for the next pass.
    pub fn finish(self, scratch: &mut PairScratch) -> PairTotals {
        let mut totals = PairTotals::default();
        for ((d, part), kept) in self
            .done
            .into_iter()
            .zip(self.parts)
            .zip(&mut scratch.spill)
        {
            *kept = match d.into_inner() {
                Some((sums, spill, _)) => {
                    totals.merge(&sums);
                    spill
                }
                None => part.into_inner().unwrap_or_else(|e| e.into_inner()).2,
            };
        }
        totals
    }
}

/// A chunk's reactions on other chunks' particles: `(j, f)`, to subtract.
type Spill = Vec<(u32, DVec3)>;

/// The particles a spill list falls on, from the lowest to the highest
/// (empty for an empty list).
fn targets(spill: &Spill) -> Range<usize> {
    let (low, high) = spill.iter().fold((u32::MAX, 0), |(low, high), &(j, _)| {
        (low.min(j), high.max(j))
    });
    low as usize..(high as usize + 1).max(low as usize)
}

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
    (position, velocity): (&[DVec3], &[DVec3]),
    base: usize,
    force: &mut [DVec3],
    history: &mut [L::History],
    spill: &mut Vec<(u32, DVec3)>,
) -> PairTotals {
    let (mass, radius) = (inp.mass, inp.radius);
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
