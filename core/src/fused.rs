//! The kick, the drift and the pair loop of a step in one team job.
//!
//! Each member kicks and drifts its own particles (the block of chunks it
//! also owns in the pair loop), and, once every member has moved its
//! particles, runs the pair loop over its own rows, then adds the reactions
//! spilled onto its particles. One job per step instead of two: the helpers
//! are handed work once, and there is one hand-over of the results fewer.
//! When the drift has made the inner neighbour list stale, the job stops
//! after it, and the caller rebuilds the list and runs the pair loop alone
//! ([`forces::accumulate`](crate::forces::accumulate)).
//!
//! The per-particle and per-pair arithmetic and its order are those of
//! [`integrate`] and [`crate::forces`]: the same bits as a kick-drift followed by a
//! separate pair loop, on any number of threads.

use crate::cell::LeesEdwardsCell;
use crate::forces::{CHUNK, Columns, ForcePass, PairScratch, PairTotals};
use crate::integrate::{self, Moved};
use crate::law::ContactLaw;
use crate::neighbour::VerletList;
use crate::particles::Particles;
use crate::team::Team;
use crate::team::lock;
use glam::DVec3;
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

/// What a fused step did.
#[derive(Clone, Copy, Debug)]
pub struct Stepped {
    /// Largest movements of the drift.
    pub moved: Moved,
    /// The pair sums, or `None` when the list went stale and the pair loop
    /// did not run.
    pub pairs: Option<PairTotals>,
    /// When the calling thread finished its drift, if `timed` (for the phase
    /// timings).
    pub drifted: Option<Instant>,
}

/// Kick by `h` and drift by `dt` (as [`integrate::kick_drift_rows`]), then, unless
/// `stale(moved)`, zero the forces and add every listed pair's force (as
/// [`forces::accumulate`](crate::forces::accumulate)).
///
/// `displacement` is the list's peculiar-displacement column, lent out here
/// because the pair loop reads the rest of the list, and whether its entries
/// count as zero (see [`VerletList::fresh`]).
#[allow(clippy::too_many_arguments)]
pub fn kick_drift_forces<L: ContactLaw, const TALLY: bool>(
    law: &L,
    particles: &mut Particles,
    (cell, list): (&LeesEdwardsCell, &VerletList),
    (displacement, fresh): (&mut [DVec3], bool),
    history: &mut [L::History],
    (h, dt): (f64, f64),
    stale: &(dyn Fn(Moved) -> bool + Sync),
    timed: bool,
    (scratch, team): (&mut PairScratch, &mut Team),
) -> Stepped {
    let (position, velocity, columns) = Columns::split(particles);
    let (n, mass) = (position.len(), columns.mass);
    let pass = ForcePass::<L, TALLY>::new(law, columns, (cell, list), history, dt, scratch, team);
    // Each member's largest movements folded in (the largest of all does
    // not depend on the order).
    let moved = Mutex::new(Moved::default());
    let drifted = OnceLock::new();
    let all_moved = || *lock(&moved);
    team.run_lending(
        [position, velocity, displacement],
        CHUNK,
        &|rank, [r, v, d]| {
            let chunks = pass.chunks(rank);
            let base = chunks.start * CHUNK;
            let mut most = Moved::default();
            for c in chunks {
                let rows = c * CHUNK - base..((c + 1) * CHUNK).min(n) - base;
                let part = pass.force_of(c);
                let (r, v, d) = (&mut r[rows.clone()], &mut v[rows.clone()], &mut d[rows]);
                let m = &mass[c * CHUNK..];
                most = most.max(integrate::kick_drift_rows(
                    r,
                    v,
                    (d, fresh),
                    part.0,
                    m,
                    cell,
                    h,
                    dt,
                ));
            }
            let mut all = lock(&moved);
            *all = all.max(most);
            drop(all);
            if rank == 0 && timed {
                let _ = drifted.set(Instant::now());
            }
        },
        &[
            &|rank, [r, v, _]| {
                if stale(all_moved()) {
                    return false;
                }
                pass.rows(rank, r, v);
                true
            },
            &|rank, _| {
                pass.add_spills(rank);
                true
            },
        ],
    );
    let moved = all_moved();
    let totals = pass.finish(scratch);
    Stepped {
        moved,
        pairs: (!stale(moved)).then_some(totals),
        drifted: drifted.into_inner(),
    }
}
