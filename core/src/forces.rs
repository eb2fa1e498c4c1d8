//! The pair loop, generic over the contact law.
//!
//! `accumulate::<L, TALLY>` is compiled once per law and per tally flag: on
//! steps nobody observes (`TALLY = false`) the virial and stored-energy sums are
//! not in the code at all.

use crate::cell::LeesEdwardsCell;
use crate::law::{ContactLaw, PairState};
use crate::neighbour::{InnerRows, RowsMut, VerletList};
use crate::particles::Particles;
use crate::team::{Cycle, Next, Team, lock};
use glam::{DMat3, DVec3};
use std::ops::Range;
use std::sync::Mutex;

/// Sums over pairs from one force evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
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
    /// The largest approach speed of the contacts that began (every step:
    /// the summary compares it with the speed `dt` was chosen for).
    pub fastest_impact: f64,
}

impl Default for PairTotals {
    /// The sums of no pairs: all zero (not derived: glam's `DMat3::default()`
    /// is the identity).
    fn default() -> Self {
        Self {
            dissipated: 0.0,
            new_contacts: 0,
            virial: DMat3::ZERO,
            stored_energy: 0.0,
            active_pairs: 0,
            max_overlap: (0.0, 0, 0),
            fastest_impact: 0.0,
        }
    }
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
        self.fastest_impact = self.fastest_impact.max(o.fastest_impact);
    }
}

/// Most particles in a chunk of a pass (see [`chunk_len`]).
pub const CHUNK: usize = 1024;

/// Fewest particles for which the per-particle passes (integration, list
/// building) run in parallel.
pub const PARALLEL_MIN: usize = 4 * CHUNK;

/// Particles per chunk of the passes over `n` particles. It depends on `n`
/// alone, not on the number of threads, so neither do the sums: a run gives
/// the same bits on 1 or 2 threads.
///
/// Below [`PARALLEL_MIN`] it is [`CHUNK`] (up to 1024 particles are one
/// chunk). From there on it cuts `n` into a multiple of four chunks of at
/// most [`CHUNK`], all of one length but the last, which is shorter by less
/// than the number of chunks: so the blocks of a team of two or four differ
/// by a few rows. (At 8000 particles: 8 chunks of 1000. Chunks of 1024 gave
/// 7 and one of 832, and the caller's block was 4096 rows against the
/// helper's 3904: the helper waited about 1 us per step.) That holds up to
/// 1 044 480 particles; beyond, the last chunk can come out so short that
/// there are up to three chunks fewer than the multiple of four, and the
/// blocks differ by a chunk: a thousandth of a block.
pub fn chunk_len(n: usize) -> usize {
    if n < PARALLEL_MIN {
        return CHUNK;
    }
    n.div_ceil(4 * n.div_ceil(4 * CHUNK))
}

/// What a chunk of the pair loop leaves for the others: its sums, and its
/// reactions on other chunks' particles.
#[derive(Clone, Debug, Default)]
pub struct ChunkOut {
    totals: PairTotals,
    spill: Spill,
    /// The torques on other chunks' particles (to subtract, like `spill`;
    /// empty without spins).
    torque_spill: Spill,
    /// The particles `spill` falls on.
    targets: Range<usize>,
}

impl ChunkOut {
    /// The largest overlap of the chunk's pairs.
    pub fn max_overlap(&self) -> f64 {
        self.totals.max_overlap.0
    }
}

/// Reused buffers of the pair loop: a [`ChunkOut`] per chunk.
#[derive(Clone, Debug, Default)]
pub struct PairScratch {
    chunks: Vec<ChunkOut>,
}

impl PairScratch {
    /// The records of a pass of this many chunks (their spill lists keep
    /// their room from pass to pass).
    pub fn records(&mut self, chunks: usize) -> &mut [ChunkOut] {
        self.chunks.resize_with(chunks, ChunkOut::default);
        &mut self.chunks
    }
}

/// The read-only inputs of the pair loop, apart from the cell, the positions
/// and the velocities (which change from step to step of a fused run).
struct Inputs<'a, L> {
    law: &'a L,
    mass: &'a [f64],
    radius: &'a [f64],
    dt: f64,
}

/// Zero the forces, then add every listed pair's force: a [`ForcePass`] on
/// the team, in one round of [`Team::run_cycles`].
pub fn accumulate<L: ContactLaw, const TALLY: bool>(
    law: &L,
    particles: &mut Particles,
    cell: &LeesEdwardsCell,
    (rows, history): (&mut InnerRows, &mut [L::History]),
    dt: f64,
    (scratch, team): (&mut PairScratch, &mut Team),
) -> PairTotals {
    let (moving, columns) = Columns::split(particles);
    let pass = ForcePass::<L, TALLY>::new(law, columns, (rows, history), dt, team);
    let [position, velocity, spin] = moving;
    let records = scratch.records(pass.chunk_count());
    if L::SPINS {
        pair_round(&pass, cell, [position, velocity, spin], records, team);
    } else {
        pair_round(&pass, cell, [position, velocity], records, team);
    }
    totals(&scratch.chunks)
}

/// One round of the pair loop over the lent columns: positions, velocities
/// and (for a law that spins) spins.
fn pair_round<L: ContactLaw, const TALLY: bool, const K: usize>(
    pass: &ForcePass<'_, L, TALLY>,
    cell: &LeesEdwardsCell,
    columns: [&mut [DVec3]; K],
    records: &mut [ChunkOut],
    team: &mut Team,
) {
    team.run_cycles(
        (columns, pass.chunk_len()),
        records,
        1,
        Cycle {
            own: None,
            read: &|rank, _, lent, mine| {
                pass.rows(rank, cell, Motion::lent::<L>(&lent), mine);
                Next::Go
            },
            tail: &|rank, _, all| pass.add_spills(rank, all),
        },
    );
}

/// Where the particles are and how they move, as the pair loop reads it.
#[derive(Clone, Copy)]
pub struct Motion<'a> {
    /// Positions.
    pub position: &'a [DVec3],
    /// Velocities.
    pub velocity: &'a [DVec3],
    /// Spins (empty for a law that does not spin).
    pub spin: &'a [DVec3],
}

impl<'a> Motion<'a> {
    /// From lent columns: positions and velocities first, spins last (read
    /// only for a law that spins).
    pub fn lent<L: ContactLaw>(columns: &[&'a [DVec3]]) -> Self {
        Self {
            position: columns[0],
            velocity: columns[1],
            spin: if L::SPINS {
                columns[columns.len() - 1]
            } else {
                &[]
            },
        }
    }
}

/// The particle columns a [`ForcePass`] writes or reads besides positions,
/// velocities and spins.
pub struct Columns<'a> {
    /// Forces, written.
    pub force: &'a mut [DVec3],
    /// Torques, written (empty without spins).
    pub torque: &'a mut [DVec3],
    /// Masses.
    pub mass: &'a [f64],
    /// Radii.
    pub radius: &'a [f64],
}

impl<'a> Columns<'a> {
    /// The particles' positions, velocities and spins (empty without), and
    /// the rest for a pass.
    pub fn split(p: &'a mut Particles) -> ([&'a mut [DVec3]; 3], Self) {
        let Particles {
            position,
            velocity,
            force,
            mass,
            radius,
            spin,
            torque,
            ..
        } = p;
        let rest = Columns {
            force,
            torque,
            mass,
            radius,
        };
        ([position, velocity, spin], rest)
    }
}

/// A member's own rows of the forces (and torques), of the inner list, and
/// its rows' pair history.
pub struct Own<'a, H> {
    /// Forces on the member's particles.
    pub force: &'a mut [DVec3],
    /// Torques on the member's particles (empty without spins).
    pub torque: &'a mut [DVec3],
    /// The member's rows of the inner list.
    rows: RowsMut<'a>,
    /// The histories of their slots.
    history: &'a mut [H],
}

/// The pair loop over a team, once or once per step of a fused run.
///
/// Rows of the half list are processed in fixed chunks of particles
/// ([`chunk_len`]), each member taking its block of chunks (see
/// [`Team::chunks_of`]). Inside a chunk, the reaction on a partner in the same
/// chunk is added at once; a reaction on another chunk's particle is spilled
/// into the chunk's [`ChunkOut`], and added once all chunks are done, in
/// chunk order, by the member that owns the particle
/// ([`add_spills`](Self::add_spills), after a barrier): so every particle's
/// sum runs in the same order on any number of threads and whichever member
/// runs which chunk, and no thread writes another's force lines.
pub struct ForcePass<'a, L: ContactLaw, const TALLY: bool> {
    inputs: Inputs<'a, L>,
    /// Each member's forces and history (lent out for the pass), locked by
    /// that member only.
    own: Vec<Mutex<Own<'a, L::History>>>,
    /// Each member's block of chunks ([`Team::chunks_of`]).
    blocks: Vec<Range<usize>>,
    /// Particles in all, and per chunk ([`chunk_len`]).
    n: usize,
    len: usize,
}

impl<'a, L: ContactLaw, const TALLY: bool> ForcePass<'a, L, TALLY> {
    /// Lend out the forces, the inner list's rows and their histories,
    /// member by member.
    pub fn new(
        law: &'a L,
        columns: Columns<'a>,
        (list, history): (&'a mut InnerRows, &'a mut [L::History]),
        dt: f64,
        team: &Team,
    ) -> Self {
        let n = columns.force.len();
        let len = chunk_len(n);
        let blocks: Vec<_> = (0..team.members())
            .map(|rank| team.chunks_of(rank, n, len))
            .collect();
        let bounds: Vec<_> = blocks
            .iter()
            .map(|b| list.first_slot(rows_of(b.clone(), n, len).start))
            .chain([list.partner.len()])
            .collect();
        let (mut force, mut torque, mut history) = (columns.force, columns.torque, history);
        let mut rest = list.lend();
        let own = blocks
            .iter()
            .zip(bounds.windows(2))
            .map(|(b, slots)| {
                let rows = rows_of(b.clone(), n, len);
                let slots = slots[1] - slots[0];
                let (f, f_rest) = std::mem::take(&mut force).split_at_mut(rows.len());
                let spun = if torque.is_empty() { 0 } else { rows.len() };
                let (t, t_rest) = std::mem::take(&mut torque).split_at_mut(spun);
                let (h, h_rest) = std::mem::take(&mut history).split_at_mut(slots);
                (force, torque, history) = (f_rest, t_rest, h_rest);
                Mutex::new(Own {
                    force: f,
                    torque: t,
                    rows: rest.split_off_front(rows.len(), slots),
                    history: h,
                })
            })
            .collect();
        Self {
            inputs: Inputs {
                law,
                mass: columns.mass,
                radius: columns.radius,
                dt,
            },
            own,
            blocks,
            n,
            len,
        }
    }

    /// Particles per chunk of the pass ([`chunk_len`]).
    pub fn chunk_len(&self) -> usize {
        self.len
    }

    /// Chunks of the pass: one record each.
    pub fn chunk_count(&self) -> usize {
        self.n.div_ceil(self.len)
    }

    /// The chunks of member `rank`, in order.
    pub fn chunks(&self, rank: usize) -> Range<usize> {
        self.blocks[rank].clone()
    }

    /// The particles of member `rank`'s chunks.
    pub fn rows_of(&self, rank: usize) -> Range<usize> {
        rows_of(self.chunks(rank), self.n, self.len)
    }

    /// Member `rank`'s forces as they stand (before a pass: the last
    /// pass's), for a kick on that member.
    pub fn own(&self, rank: usize) -> std::sync::MutexGuard<'_, Own<'a, L::History>> {
        lock(&self.own[rank])
    }

    /// The pair loop over member `rank`'s rows in `cell`, at this motion,
    /// into the records of its chunks (`mine`).
    pub fn rows(&self, rank: usize, cell: &LeesEdwardsCell, at: Motion, mine: &mut [ChunkOut]) {
        let first_row = self.rows_of(rank).start;
        let mut own = self.own(rank);
        let Own {
            force,
            torque,
            rows: list,
            history,
        } = &mut *own;
        debug_assert_eq!(mine.len(), self.blocks[rank].len(), "a record per chunk");
        for (c, out) in self.chunks(rank).zip(mine) {
            let rows = rows_of(c..c + 1, self.n, self.len);
            let slots = list.slots_of(rows.clone());
            let local = rows.start - first_row..rows.end - first_row;
            let f = &mut force[local.clone()];
            let t = if L::SPINS {
                &mut torque[local]
            } else {
                &mut []
            };
            let pairs = (
                &list.owner[slots.clone()],
                &list.partner[slots.clone()],
                &mut history[slots],
            );
            out.totals = chunk::<L, TALLY>(&self.inputs, cell, at, rows.start, (f, t), pairs, out);
            out.targets = targets(&out.spill);
        }
    }

    /// Build member `rank`'s chunks' rows of the inner list again from the
    /// outer list at these positions, in place
    /// ([`VerletList::refilter_chunk`]).
    pub fn refilter(&self, rank: usize, list: &VerletList, at: (&LeesEdwardsCell, &[DVec3])) {
        let mut own = self.own(rank);
        let Own { rows, history, .. } = &mut *own;
        for c in self.chunks(rank) {
            list.refilter_chunk(at, c, rows, history);
        }
    }

    /// On member `rank` once every member has run [`rows`](Self::rows): the
    /// spilled reactions onto its own particles (from the chunks whose lists
    /// reach them: with the particles in spatial order, a chunk spills onto
    /// the next few, so each member reads about its share of the lists
    /// instead of all of them; the last chunks also spill across the
    /// periodic wrap onto the first, and every member reads theirs).
    pub fn add_spills(&self, rank: usize, all: &[ChunkOut]) {
        if all.iter().all(|d| d.spill.is_empty()) {
            return;
        }
        let particles = self.rows_of(rank);
        let mut mine = self.own(rank);
        // (A torque spill falls on particles of its chunk's force spill.)
        let reaching = || {
            all.iter()
                .filter(|d| d.targets.start < particles.end && particles.start < d.targets.end)
        };
        let first = particles.start;
        let forces = reaching().map(|d| &d.spill);
        add_spills(forces, particles.clone(), |j, f| mine.force[j - first] -= f);
        if L::SPINS {
            let torques = reaching().map(|d| &d.torque_spill);
            add_spills(torques, particles.clone(), |j, t| {
                mine.torque[j - first] -= t
            });
        }
    }
}

/// The particles of `chunks` (of `len` rows), of `n` in all: an empty range
/// for a member with no chunk (more members than chunks).
fn rows_of(chunks: Range<usize>, n: usize, len: usize) -> Range<usize> {
    (chunks.start * len).min(n)..(chunks.end * len).min(n)
}

/// The sums of a pass, chunk by chunk in chunk order.
pub fn totals(all: &[ChunkOut]) -> PairTotals {
    let mut totals = PairTotals::default();
    for d in all {
        totals.merge(&d.totals);
    }
    totals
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

/// One chunk of rows, starting at particle `base`: `force` and `torque`
/// (empty without spins) are the chunk's own slices, `owners` and `partners`
/// its pairs and `history` theirs; the reactions on other chunks' particles
/// go to `out`'s spill lists. The chunk's pairs are visited in one flat loop.
fn chunk<L: ContactLaw, const TALLY: bool>(
    inp: &Inputs<'_, L>,
    cell: &LeesEdwardsCell,
    at: Motion,
    base: usize,
    (force, torque): (&mut [DVec3], &mut [DVec3]),
    (owners, partners, history): (&[u32], &[u32], &mut [L::History]),
    out: &mut ChunkOut,
) -> PairTotals {
    let (position, velocity, spin) = (at.position, at.velocity, at.spin);
    let (mass, radius) = (inp.mass, inp.radius);
    let law = inp.law;
    force.fill(DVec3::ZERO);
    torque.fill(DVec3::ZERO);
    let (spill, torque_spill) = (&mut out.spill, &mut out.torque_spill);
    spill.clear();
    torque_spill.clear();
    let end = base + force.len();
    let mut totals = PairTotals::default();
    let jump = cell.image_velocity();
    let images = cell.images();
    for ((&i, &j), h) in owners.iter().zip(partners).zip(history) {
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
        let overlap = sum_radii - r;
        let (mut approach_speed, mut normal, mut sliding_velocity) =
            (0.0, DVec3::ZERO, DVec3::ZERO);
        // Lever arms from the centres to the contact point.
        let (arm_i, arm_j) = (radius[i] - 0.5 * overlap, radius[j] - 0.5 * overlap);
        if L::NEEDS_VELOCITY || L::SPINS {
            let mut dv = velocity[i] - velocity[j];
            dv.x -= image_row * jump;
            approach_speed = -dv.dot(d) / r;
            if L::SPINS {
                normal = d / r;
                let contact = dv - (spin[i] * arm_i + spin[j] * arm_j).cross(normal);
                sliding_velocity = contact - normal * contact.dot(normal);
            }
        }
        let (mi, mj) = (mass[i], mass[j]);
        let pair = PairState {
            distance: r,
            overlap,
            approach_speed,
            reduced_mass: mi * mj / (mi + mj),
            dt: inp.dt,
            normal,
            sliding_velocity,
        };
        let out = law.interact(&pair, h);
        totals.dissipated += out.dissipated;
        totals.new_contacts += out.new_contact as u64;
        if out.new_contact {
            let speed = if L::NEEDS_VELOCITY || L::SPINS {
                approach_speed
            } else {
                impact_speed([velocity[i], velocity[j]], image_row * jump, (d, r))
            };
            totals.fastest_impact = totals.fastest_impact.max(speed);
        }
        let sliding = L::SPINS && out.tangential != DVec3::ZERO;
        if out.force != 0.0 || sliding {
            let mut f = d * (out.force / r);
            let inside = (base..end).contains(&j);
            if sliding {
                f += out.tangential;
                // The torque of the tangential force about each centre:
                // (-arm_i n) x F_t on i, (arm_j n) x (-F_t) on j.
                let turn = out.tangential.cross(normal);
                torque[i - base] += turn * arm_i;
                if inside {
                    torque[j - base] += turn * arm_j;
                } else {
                    torque_spill.push((j as u32, -(turn * arm_j)));
                }
            }
            force[i - base] += f;
            if inside {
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
        if overlap > totals.max_overlap.0 {
            totals.max_overlap = (pair.overlap, i as u32, j as u32);
        }
    }
    totals
}

/// The approach speed of a pair with these velocities, the image's jump in
/// x velocity, and the vector from j to i and its length (the same
/// arithmetic as for a law that reads velocities): for a law that does not,
/// on the rare first step of a contact, out of the loop.
#[cold]
#[inline(never)]
fn impact_speed([vi, vj]: [DVec3; 2], jump: f64, (d, r): (DVec3, f64)) -> f64 {
    let mut dv = vi - vj;
    dv.x -= jump;
    -dv.dot(d) / r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::team::block_of_rows;

    #[test]
    fn chunks_cut_large_counts_into_fours_of_equal_length() {
        assert_eq!(chunk_len(125), CHUNK);
        assert_eq!(chunk_len(PARALLEL_MIN - 1), CHUNK);
        assert_eq!(chunk_len(4096), 1024);
        assert_eq!(chunk_len(8000), 1000);
        assert_eq!(chunk_len(64000), 1000);
        for n in [4096, 4913, 8000, 10_007, 64000, 1_000_000, 1_044_480] {
            let len = chunk_len(n);
            let chunks = n.div_ceil(len);
            assert!(len <= CHUNK, "{n}");
            assert_eq!(chunks % 4, 0, "{n}: {chunks} chunks");
            assert!(
                chunks * len - n < chunks,
                "{n}: the last chunk is too short"
            );
            // The blocks of two or four members differ by fewer rows than
            // there are chunks.
            for m in [2, 4] {
                let rows: Vec<usize> = (0..m)
                    .map(|r| rows_of(block_of_rows(r, m, n, len), n, len).len())
                    .collect();
                let spread = rows.iter().max().unwrap() - rows.iter().min().unwrap();
                assert!(spread < chunks, "{n} on {m}: {rows:?}");
            }
        }
    }
}
