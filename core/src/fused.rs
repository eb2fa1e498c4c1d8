//! Steps of a run in one team job: kick, drift and pair loop, step after step.
//!
//! Each member kicks and drifts its own particles (the block of chunks it
//! also owns in the pair loop; and kicks their spins, for a law that has
//! them); once every member has moved its particles,
//! it runs the pair loop over its own rows; once every member is done with
//! that, it adds the reactions spilled onto its particles and goes on to the
//! next step's kick, with no barrier in between ([`Team::run_cycles`]). So a
//! stretch of steps nobody observes is one job: the helpers are handed work
//! once, and the caller has nothing to do alone between the steps. After a
//! drift that made the inner neighbour list stale, each member builds its
//! own chunks' inner rows again from the outer list, in place
//! ([`VerletList::refilter_chunk`]), and goes on to the pair loop. The job
//! ends early after a drift that made the outer list stale too (the caller
//! rebuilds both lists from the grid and runs that step's pair loop,
//! [`forces::accumulate`](crate::forces::accumulate)), and after a step that
//! a run-time guard stops at.
//!
//! The per-particle and per-pair arithmetic and its order are those of
//! [`integrate`] and [`crate::forces`], and each member advances the cell and
//! the list's age as stepping one by one does: the same bits as a kick-drift
//! followed by a separate pair loop, step after step, on any number of
//! threads.

use crate::cell::LeesEdwardsCell;
use crate::engine::PhaseSeconds;
use crate::forces::{ChunkOut, Columns, ForcePass, Motion, PairScratch, PairTotals, totals};
use crate::integrate::{self, Moved};
use crate::law::ContactLaw;
use crate::neighbour::{InnerRows, VerletList};
use crate::particles::Particles;
use crate::team::{Cycle, Next, Team, lock};
use glam::DVec3;
use std::sync::Mutex;
use std::time::Instant;

/// What the steps of a fused job start from, and when they end.
pub struct Plan<'a> {
    /// Steps at most.
    pub steps: usize,
    /// The cell and the list's age before the first step (each step
    /// advances both by `dt`).
    pub start: (&'a LeesEdwardsCell, f64),
    /// The first step's kick; later ones kick by `dt` (the last step's
    /// second half kick and this one's first).
    pub first_kick: f64,
    /// Time step.
    pub dt: f64,
    /// Energy dissipated so far, to which each step's is added in turn.
    pub dissipated: f64,
    /// Whether the list's displacements count as zero before the first drift
    /// (see [`VerletList::fresh`]).
    pub fresh: bool,
    /// Whether a drift of these largest movements leaves the inner list
    /// stale at this age. The members then build its rows again, each its
    /// own chunks', if the list is [`in_spans`](VerletList::in_spans) and
    /// the outer list still serves; otherwise the step's pair loop is left
    /// to the caller.
    pub stale: &'a (dyn Fn(Moved, f64) -> bool + Sync),
    /// Whether the run stops after a step with these largest movements and
    /// this largest overlap (of one member's pairs: any member's counts).
    pub stop_after: &'a (dyn Fn(Moved, f64) -> bool + Sync),
    /// Time the caller's phases.
    pub timed: bool,
}

/// What a fused job did.
#[derive(Clone, Debug)]
pub struct Stepped {
    /// Steps done, pair loop and all.
    pub steps: usize,
    /// The drift of one more step made the inner list stale and the outer
    /// one with it (or the list was not in spans); its pair loop did not run.
    pub stale: bool,
    /// The cell and the list's age after the last drift (or inner build).
    pub end: (LeesEdwardsCell, f64),
    /// Largest movements of the last drift.
    pub moved: Moved,
    /// The inner builds in the job, and the list's bookkeeping after them.
    pub built: Built,
    /// The pair sums of the last step done.
    pub pairs: PairTotals,
    /// Energy dissipated, with the steps done added in turn.
    pub dissipated: f64,
    /// Contacts begun in the steps done.
    pub new_contacts: u64,
    /// The largest approach speed of those contacts.
    pub fastest_impact: f64,
    /// If timed: seconds of the caller to the ends of its drifts
    /// (integration), in its inner builds (neighbour) and from there to the
    /// ends of its steps (forces), and the instant of the last of these.
    pub phases: (PhaseSeconds, Option<Instant>),
}

/// The inner builds of a job.
#[derive(Clone, Copy, Debug, Default)]
pub struct Built {
    /// How many.
    pub builds: u64,
    /// The outer list's drift after them (see
    /// [`VerletList::outer_drift_after`]).
    pub outer_drift: f64,
    /// Whether the job ended with one: the displacements count as zero.
    pub fresh: bool,
}

/// Where a member is in the steps: its copy of the cell and the list's age
/// and inner builds.
#[derive(Clone)]
struct Clock {
    cell: LeesEdwardsCell,
    age: f64,
    built: Built,
}

/// Up to `plan.steps` steps: kick and drift (as [`integrate::kick_drift_rows`]),
/// then, if that left the list stale, build the inner rows again (as
/// [`VerletList::rebuild_inner`]) when the outer list still serves, and
/// then, unless the list was left stale, zero the forces and add every listed
/// pair's force (as [`forces::accumulate`](crate::forces::accumulate)).
///
/// `rows`, the inner list's rows, and `displacement`, the list's
/// peculiar-displacement column, are lent out here: the members write them,
/// and read the rest of the list.
pub fn kick_drift_forces<L: ContactLaw, const TALLY: bool>(
    law: &L,
    particles: &mut Particles,
    (list, rows, displacement): (&VerletList, &mut InnerRows, &mut [DVec3]),
    history: &mut [L::History],
    plan: &Plan<'_>,
    (scratch, team): (&mut PairScratch, &mut Team),
) -> Stepped {
    let ([position, velocity, spin], columns) = Columns::split(particles);
    let (mass, radius, dt) = (columns.mass, columns.radius, plan.dt);
    let pass = ForcePass::<L, TALLY>::new(law, columns, (rows, history), dt, team);
    let moving = Moving { mass, radius };
    if L::SPINS {
        let lent = [position, velocity, displacement, spin];
        rounds(&pass, list, moving, lent, plan, (scratch, team))
    } else {
        let lent = [position, velocity, displacement];
        rounds(&pass, list, moving, lent, plan, (scratch, team))
    }
}

/// The masses and radii of the particles a kick moves.
#[derive(Clone, Copy)]
struct Moving<'a> {
    mass: &'a [f64],
    radius: &'a [f64],
}

/// The steps of [`kick_drift_forces`] over the lent columns: positions,
/// velocities, the list's displacements and (for a law that spins) spins.
fn rounds<L: ContactLaw, const TALLY: bool, const K: usize>(
    pass: &ForcePass<'_, L, TALLY>,
    list: &VerletList,
    Moving { mass, radius }: Moving<'_>,
    lent: [&mut [DVec3]; K],
    plan: &Plan<'_>,
    (scratch, team): (&mut PairScratch, &mut Team),
) -> Stepped {
    let dt = plan.dt;
    let members = team.members();
    let start = Clock {
        cell: plan.start.0.clone(),
        age: plan.start.1,
        built: Built {
            builds: 0,
            outer_drift: list.outer_drift,
            fresh: plan.fresh,
        },
    };
    let clocks: Vec<_> = (0..members).map(|_| Mutex::new(start.clone())).collect();
    let moved: Vec<_> = (0..members).map(|_| Mutex::new(Moved::default())).collect();
    let all_moved = || moved.iter().fold(Moved::default(), |a, m| a.max(*lock(m)));
    // Kept by the caller (member 0) alone.
    let stepped = Mutex::new(Stepped {
        steps: 0,
        stale: false,
        end: (start.cell.clone(), start.age),
        moved: Moved::default(),
        built: start.built,
        pairs: PairTotals::default(),
        dissipated: plan.dissipated,
        new_contacts: 0,
        fastest_impact: 0.0,
        phases: (PhaseSeconds::default(), plan.timed.then(Instant::now)),
    });
    let lap = |phase: fn(&mut PhaseSeconds) -> &mut f64| {
        let mut s = lock(&stepped);
        if let Some(last) = s.phases.1 {
            let now = Instant::now();
            *phase(&mut s.phases.0) += now.saturating_duration_since(last).as_secs_f64();
            s.phases.1 = Some(now);
        }
    };
    let own = |rank: usize, c: usize, columns: [&mut [DVec3]; K]| {
        let mut columns = columns.into_iter();
        let mut next = || columns.next().unwrap_or_default();
        let (r, v, d, w) = (next(), next(), next(), next());
        let (clock, fresh) = {
            let mut clock = lock(&clocks[rank]);
            clock.cell.advance(dt);
            clock.age += dt;
            let fresh = std::mem::take(&mut clock.built.fresh);
            (clock.clone(), fresh)
        };
        let kick = if c == 0 { plan.first_kick } else { dt };
        let first = pass.rows_of(rank).start;
        let own = pass.own(rank);
        let m = &mass[first..first + r.len()];
        *lock(&moved[rank]) =
            integrate::kick_drift_rows(r, v, (d, fresh), own.force, m, &clock.cell, kick, dt);
        if L::SPINS {
            let radius = &radius[first..first + r.len()];
            integrate::kick_spin_rows(w, own.torque, m, radius, kick);
        }
        if rank == 0 {
            lap(|p| &mut p.integration);
        }
    };
    let read = |rank: usize, _, lent: [&[DVec3]; K], mine: &mut [ChunkOut]| {
        let most = all_moved();
        let mut clock = lock(&clocks[rank]).clone();
        // The caller keeps where the steps stand after this drift (and build).
        let record = |clock: &Clock, stale: bool| {
            if rank == 0 {
                let mut s = lock(&stepped);
                (s.stale, s.moved, s.built) = (stale, most, clock.built);
                s.end = (clock.cell.clone(), clock.age);
            }
        };
        // Every member decides alike (the same movements, folded in rank
        // order, the same age and outer drift): a member going on alone
        // would run the pair loop over a stale list.
        if (plan.stale)(most, clock.age) {
            let (d2, shear_rate) = (most.displacement_sq, clock.cell.shear_rate);
            let drift = list
                .outer_drift_after(d2, clock.age, shear_rate, clock.built.outer_drift)
                .filter(|_| list.in_spans);
            let Some(outer_drift) = drift else {
                record(&clock, true);
                return Next::Stop;
            };
            pass.refilter(rank, list, (&clock.cell, lent[0]));
            clock.age = 0.0;
            clock.built = Built {
                builds: clock.built.builds + 1,
                outer_drift,
                fresh: true,
            };
            *lock(&clocks[rank]) = clock.clone();
            if rank == 0 {
                lap(|p| &mut p.neighbour);
            }
        }
        record(&clock, false);
        pass.rows(rank, &clock.cell, Motion::lent::<L>(&lent), mine);
        let overlap = mine.iter().map(|d| d.max_overlap()).fold(0.0, f64::max);
        if (plan.stop_after)(most, overlap) {
            Next::Finish
        } else {
            Next::Go
        }
    };
    let tail = |rank: usize, c: usize, all: &[ChunkOut]| {
        pass.add_spills(rank, all);
        if rank == 0 {
            let pairs = totals(all);
            let mut s = lock(&stepped);
            s.steps = c + 1;
            s.pairs = pairs;
            s.dissipated += pairs.dissipated;
            s.new_contacts += pairs.new_contacts;
            s.fastest_impact = s.fastest_impact.max(pairs.fastest_impact);
            drop(s);
            lap(|p| &mut p.forces);
        }
    };
    team.run_cycles(
        (lent, pass.chunk_len()),
        scratch.records(pass.chunk_count()),
        plan.steps,
        Cycle {
            own: Some(&own),
            read: &read,
            tail: &tail,
        },
    );
    stepped.into_inner().unwrap_or_else(|e| e.into_inner())
}
