//! The simulation state and the velocity-Verlet step, generic over the law.

use crate::cell::LeesEdwardsCell;
use crate::forces::{PairScratch, PairTotals, accumulate};
use crate::fused::{self, Stepped};
use crate::integrate::{self, Moved};
use crate::law::ContactLaw;
use crate::neighbour::{CellTooSmall, VerletList};
use crate::particles::Particles;
use crate::run::StepGuard;
use crate::team::{MemberTime, Team};
use crate::thermostat::Thermostat;
use serde::{Deserialize, Serialize};

/// Reorder particles in memory by position every this many list builds.
const SORT_EVERY: u64 = 20;

/// Everything that evolves in a run, apart from the law's per-pair history.
#[derive(Debug, Serialize, Deserialize)]
pub struct World {
    /// The particles.
    pub particles: Particles,
    /// The sheared cell.
    pub cell: LeesEdwardsCell,
    /// Simulated time.
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Energy dissipated by contacts, or taken out by a thermostat, so far.
    pub dissipated: f64,
    /// Contacts begun so far.
    pub collisions: u64,
    /// The largest approach speed at the start of a contact so far (the
    /// pair's normal relative speed on the contact's first step).
    #[serde(default)]
    pub fastest_impact: f64,
}

crate::refill::refilled_clone!(World {
    particles,
    cell,
    time,
    step,
    dissipated,
    collisions,
    fastest_impact
});

impl World {
    /// A world at time zero, nothing dissipated yet.
    pub fn new(particles: Particles, cell: LeesEdwardsCell) -> Self {
        Self {
            particles,
            cell,
            time: 0.0,
            step: 0,
            dissipated: 0.0,
            collisions: 0,
            fastest_impact: 0.0,
        }
    }

    /// Peculiar kinetic energy `sum (1/2) m c^2`.
    pub fn peculiar_kinetic_energy(&self) -> f64 {
        let p = &self.particles;
        p.position
            .iter()
            .zip(&p.velocity)
            .zip(&p.mass)
            .map(|((r, v), m)| 0.5 * m * self.cell.peculiar(*r, *v).length_squared())
            .sum()
    }
}

/// A running simulation, seen without its law's type: one virtual call per
/// step, never per pair.
pub trait Simulation: Send {
    /// Take one step; tally pair sums when `tally` is set. Afterwards the
    /// velocities are those of the full step.
    fn step(&mut self, tally: bool);
    /// Take up to `steps` steps nobody looks at, fewer when `guard` trips
    /// after one (the last one taken); returns the steps taken. No tally, and
    /// each step's last half kick is left pending, to be fused into the first
    /// half kick of the next step (one pass over the particles instead of
    /// two). Until then `world()` shows velocities half a kick behind, `v - f
    /// dt / 2m`; positions are exact. [`step`](Self::step),
    /// [`world_mut`](Self::world_mut) and a saved state all account for it.
    /// Without a thermostat the steps run as few team jobs ([`fused`]).
    fn steps_unobserved(&mut self, steps: u64, guard: &StepGuard) -> u64;
    /// Complete a pending half kick (see
    /// [`steps_unobserved`](Self::steps_unobserved)): the velocities are then
    /// those of the full step, as at the end of a run.
    fn complete_kick(&mut self);
    /// The state.
    fn world(&self) -> &World;
    /// The state, to change from outside (tests, tools). Forces and the
    /// neighbour list are brought up to date at the next step. The number of
    /// particles must stay as it is.
    fn world_mut(&mut self) -> &mut World;
    /// Pair sums of the last step.
    fn pairs(&self) -> &PairTotals;
    /// Time step.
    fn dt(&self) -> f64;
    /// Name of the contact law.
    fn law_name(&self) -> &'static str;
    /// Bytes held by the per-pair history store.
    fn history_bytes(&self) -> usize;
    /// Neighbour-list builds so far: from the grid, and of the inner list
    /// (each grid build also builds the inner list).
    fn list_builds(&self) -> (u64, u64);
    /// Shortest binary contact duration of the law, if it has one.
    fn contact_time(&self) -> Option<f64>;
    /// The time the step must resolve ([`ContactLaw::resolved_time`]): the
    /// contact time, or a faster motion in contact; what `dt` is chosen from.
    fn resolved_time(&self) -> Option<f64>;
    /// The fastest impact so far ([`World::fastest_impact`], the warm-up
    /// included) against the one `dt` was chosen for, with the law's contact
    /// time at each (for a law whose contacts shorten with the impact); none
    /// before a contact has begun, or for a law without a contact time.
    fn fastest_impact(&self) -> Option<Impacts>;
    /// Largest distance any particle moved in the last step.
    fn largest_step(&self) -> f64;
    /// Skin of the list the pair loop reads, the inner one (length units).
    fn inner_skin(&self) -> f64;
    /// Start (or stop) timing the phases of each step.
    fn set_profiling(&mut self, on: bool);
    /// Seconds spent in each phase since profiling started.
    fn phase_seconds(&self) -> PhaseSeconds;
    /// Where each thread's time in the parallel passes went since profiling
    /// started, the calling thread first (see [`Team::member_times`]).
    fn member_seconds(&self) -> Vec<MemberTime>;
    /// The whole evolving state: world, neighbour list and contact history.
    fn save_state(&self) -> serde_json::Value;
    /// Continue from a state written by [`save_state`](Self::save_state).
    fn restore_state(&mut self, state: serde_json::Value) -> Result<(), String>;
    /// Bytes held by the particle columns, the neighbour list and the history.
    fn heap_bytes(&self) -> usize;
    /// Keep a copy of the current state as the last good one.
    fn remember_good(&mut self);
    /// The last good state (as [`save_state`](Self::save_state) writes it), if kept.
    fn good_state(&self) -> Option<serde_json::Value>;
}

/// Wall-clock seconds spent in each phase of the step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseSeconds {
    /// Neighbour-list rebuilds.
    pub neighbour: f64,
    /// The pair loop.
    pub forces: f64,
    /// Kicks, drifts, boundary wraps and the thermostat.
    pub integration: f64,
}

/// Adds the time since the last lap to a phase, when profiling.
struct Stopwatch(Option<std::time::Instant>);

impl Stopwatch {
    fn lap(&mut self, phase: &mut f64) {
        if let Some(last) = self.0 {
            let now = std::time::Instant::now();
            *phase += now.saturating_duration_since(last).as_secs_f64();
            self.0 = Some(now);
        }
    }
}

/// The part of an engine that a checkpoint holds.
#[derive(Clone, Serialize, Deserialize)]
struct EngineState<H> {
    world: World,
    list: VerletList,
    history: Vec<H>,
    /// The last half kick is still to be applied.
    #[serde(default)]
    kick_pending: bool,
}

/// The fastest impact of a run against the one its time step was chosen for
/// (`run.max_approach_speed`), with the law's binary contact time at each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Impacts {
    /// The largest approach speed at the start of a contact so far.
    pub seen: f64,
    /// The approach speed `dt` was chosen for.
    pub assumed: f64,
    /// The contact time at `seen`.
    pub contact_time_seen: f64,
    /// The contact time at `assumed`.
    pub contact_time_assumed: f64,
}

/// A world stepped with law `L`.
pub struct Engine<L: ContactLaw> {
    law: L,
    world: World,
    list: VerletList,
    history: Vec<L::History>,
    dt: f64,
    thermostat: Option<Thermostat>,
    last: PairTotals,
    scratch: PairScratch,
    pub(crate) contact_time: Option<f64>,
    pub(crate) resolved_time: Option<f64>,
    /// A pair's reduced mass and the approach speed `dt` was chosen for.
    pub(crate) impact_setup: Option<(f64, f64)>,
    largest_step_sq: f64,
    profile: Option<PhaseSeconds>,
    good: Option<EngineState<L::History>>,
    /// The last step's second half kick is still to be applied.
    kick_pending: bool,
    /// The threads of the parallel passes.
    team: Team,
}

impl<L: ContactLaw> Engine<L> {
    /// Set up the neighbour list and the first forces.
    ///
    /// `skins` are the extra distances beyond the law's range of the
    /// neighbour list and of the inner list of pairs near contact.
    pub fn new(
        law: L,
        mut world: World,
        dt: f64,
        skins: (f64, f64),
        thermostat: Option<Thermostat>,
    ) -> Result<Self, CellTooSmall> {
        world.particles.keep_spins(L::SPINS);
        let max_sum_radii = 2.0 * world.particles.radius.iter().copied().fold(0.0, f64::max);
        let list = VerletList::new(law.range(max_sum_radii), skins.0, skins.1);
        let world_len = world.particles.len();
        list.check_fits(&world.cell)?;
        let mut engine = Self {
            law,
            world,
            list,
            history: Vec::new(),
            dt,
            thermostat,
            last: PairTotals::default(),
            scratch: PairScratch::default(),
            contact_time: None,
            resolved_time: None,
            impact_setup: None,
            largest_step_sq: 0.0,
            profile: None,
            good: None,
            kick_pending: false,
            team: Team::for_particles(world_len),
        };
        engine.list.rebuild(
            &engine.world.cell,
            &engine.world.particles.position,
            &mut engine.history,
            &mut engine.team,
        );
        engine.last = engine.forces(true);
        Ok(engine)
    }

    /// The law.
    pub fn law(&self) -> &L {
        &self.law
    }

    /// The per-pair history, parallel to the neighbour list.
    pub fn history(&self) -> &[L::History] {
        &self.history
    }

    /// Reorder the particles by grid bin (ids stay with the spheres).
    fn sort_in_space(&mut self) {
        let order = self
            .list
            .spatial_order(&self.world.cell, &self.world.particles.position);
        let mut new_of = vec![0u32; order.len()];
        for (k, &o) in order.iter().enumerate() {
            new_of[o as usize] = k as u32;
        }
        self.list.renumber(&new_of, &mut self.history, L::swapped);
        self.world.particles.permute(&order);
    }

    fn state(&self) -> EngineState<L::History> {
        EngineState {
            world: self.world.clone(),
            list: self.list.clone(),
            history: self.history.clone(),
            kick_pending: self.kick_pending,
        }
    }

    fn forces(&mut self, tally: bool) -> PairTotals {
        let pass = if tally {
            accumulate::<L, true>
        } else {
            accumulate::<L, false>
        };
        let w = &mut self.world;
        pass(
            &self.law,
            &mut w.particles,
            &w.cell,
            (&mut self.list.inner, &mut self.history),
            self.dt,
            (&mut self.scratch, &mut self.team),
        )
    }

    /// Up to `steps` velocity-Verlet steps fused in team jobs ([`fused`]),
    /// the first kicking by `first_kick`: fewer when `stop_after(moved,
    /// overlap)` says so after one. The last second half kick is left to the
    /// caller.
    fn fused_steps(
        &mut self,
        steps: usize,
        first_kick: f64,
        tally: bool,
        stop_after: &(dyn Fn(Moved, f64) -> bool + Sync),
    ) -> usize {
        // Particles set from outside (`world_mut`, a restored state) may
        // have come without.
        self.world.particles.keep_spins(L::SPINS);
        let (mut done, mut kick) = (0, first_kick);
        while done < steps {
            let stepped = self.fused_job(steps - done, kick, tally, stop_after);
            done += stepped.steps;
            let (job, last) = stepped.phases;
            let mut clock = Stopwatch(last);
            let mut phases = self.profile.unwrap_or_default();
            phases.integration += job.integration;
            phases.neighbour += job.neighbour;
            phases.forces += job.forces;
            if stepped.stale {
                // The step's pair loop, after a rebuild of the list.
                self.rebuild_lists();
                clock.lap(&mut phases.neighbour);
                self.last = self.forces(tally);
                clock.lap(&mut phases.forces);
                let w = &mut self.world;
                w.time += self.dt;
                w.step += 1;
                w.dissipated += self.last.dissipated;
                w.collisions += self.last.new_contacts;
                w.fastest_impact = w.fastest_impact.max(self.last.fastest_impact);
                done += 1;
            }
            if self.profile.is_some() {
                self.profile = Some(phases);
            }
            let stopped = match stepped.stale {
                true => stop_after(stepped.moved, self.last.max_overlap.0),
                false => done < steps,
            };
            if stopped {
                break;
            }
            kick = self.dt;
        }
        done
    }

    /// One job of [`fused_steps`](Self::fused_steps): the steps up to one
    /// whose drift makes the outer list stale (or the inner one, when its
    /// rows are not in the outer one's spans), or one to stop after. Keeps
    /// the world's and the neighbour list's bookkeeping.
    fn fused_job(
        &mut self,
        steps: usize,
        first_kick: f64,
        tally: bool,
        stop_after: &(dyn Fn(Moved, f64) -> bool + Sync),
    ) -> Stepped {
        let pass = if tally {
            fused::kick_drift_forces::<L, true>
        } else {
            fused::kick_drift_forces::<L, false>
        };
        let fresh = std::mem::take(&mut self.list.fresh);
        let mut displacement = std::mem::take(&mut self.list.displacement);
        let mut rows = std::mem::take(&mut self.list.inner);
        let w = &mut self.world;
        let (list, shear_rate) = (&self.list, w.cell.shear_rate);
        let plan = fused::Plan {
            steps,
            start: (&w.cell, list.age),
            first_kick,
            dt: self.dt,
            dissipated: w.dissipated,
            fresh,
            stale: &|moved, age| list.stale_after(moved.displacement_sq, age, shear_rate),
            stop_after,
            timed: self.profile.is_some(),
        };
        let stepped = pass(
            &self.law,
            &mut w.particles,
            (list, &mut rows, &mut displacement),
            &mut self.history,
            &plan,
            (&mut self.scratch, &mut self.team),
        );
        self.list.displacement = displacement;
        self.list.inner = rows;
        let built = stepped.built;
        self.list.inner_builds += built.builds;
        self.list.outer_drift = built.outer_drift;
        self.list.fresh = built.fresh;
        self.list.largest_displacement_sq = match built.fresh {
            true => 0.0,
            false => stepped.moved.displacement_sq,
        };
        (w.cell, self.list.age) = stepped.end.clone();
        self.largest_step_sq = stepped.moved.step_sq;
        for _ in 0..stepped.steps {
            w.time += self.dt;
        }
        w.step += stepped.steps as u64;
        w.dissipated = stepped.dissipated;
        w.collisions += stepped.new_contacts;
        w.fastest_impact = w.fastest_impact.max(stepped.fastest_impact);
        if stepped.steps > 0 {
            self.last = stepped.pairs;
        }
        stepped
    }

    /// Rebuild the neighbour lists (the inner one from the outer one when
    /// that still serves; now and then reordering the particles first).
    fn rebuild_lists(&mut self) {
        let shear_rate = self.world.cell.shear_rate;
        let grid = self.list.needs_grid(shear_rate);
        if grid && self.list.builds.is_multiple_of(SORT_EVERY) {
            self.sort_in_space();
        }
        let (cell, position) = (&self.world.cell, &self.world.particles.position);
        if grid {
            self.list
                .rebuild(cell, position, &mut self.history, &mut self.team);
        } else {
            self.list
                .rebuild_inner(cell, position, &mut self.history, &mut self.team);
        }
    }

    /// One velocity-Verlet step; the second half kick is left pending unless
    /// `sync` (or a thermostat, which needs full-step velocities).
    fn advance(&mut self, tally: bool, sync: bool) {
        let half = 0.5 * self.dt;
        let mut clock = Stopwatch(self.profile.map(|_| std::time::Instant::now()));
        let mut kicks = 0.0;
        // The thermostat acts after each half kick, so that the drift uses
        // velocities already held at the target (after the whole step only,
        // the error under shear is first order in dt). Without one, the first
        // half kick (and a pending one of the last step) goes with the drift.
        let kick = if let Some(t) = &self.thermostat {
            integrate::kick(&mut self.world.particles, half, &mut self.team);
            t.apply(&mut self.world);
            0.0
        } else if self.kick_pending {
            self.dt
        } else {
            half
        };
        clock.lap(&mut kicks);
        self.kick_pending = false;
        let dissipated = self.world.dissipated;
        self.fused_steps(1, kick, tally, &|_, _| false);
        let mut clock = Stopwatch(self.profile.map(|_| std::time::Instant::now()));
        if let Some(t) = &self.thermostat {
            integrate::kick(&mut self.world.particles, half, &mut self.team);
            // The thermostat's share of the step before the pairs', as
            // always (the same sum in the same order).
            self.world.dissipated = dissipated;
            t.apply(&mut self.world);
            self.world.dissipated += self.last.dissipated;
        } else if sync {
            integrate::kick(&mut self.world.particles, half, &mut self.team);
        } else {
            self.kick_pending = true;
        }
        clock.lap(&mut kicks);
        if let Some(p) = &mut self.profile {
            p.integration += kicks;
        }
    }
}

impl<L: ContactLaw> Simulation for Engine<L> {
    fn step(&mut self, tally: bool) {
        self.advance(tally, true);
    }

    fn steps_unobserved(&mut self, steps: u64, guard: &StepGuard) -> u64 {
        let skin = self.list.inner_skin;
        if self.thermostat.is_some() {
            // Its kicks come between the drifts: a step at a time.
            for k in 1..=steps {
                self.advance(false, false);
                if guard.trips(self.largest_step(), skin, self.last.max_overlap.0) {
                    return k;
                }
            }
            return steps;
        }
        if steps == 0 {
            return 0;
        }
        let kick = if self.kick_pending {
            self.dt
        } else {
            0.5 * self.dt
        };
        let stop_after = |moved: Moved, overlap| guard.trips(moved.step_sq.sqrt(), skin, overlap);
        let done = self.fused_steps(steps as usize, kick, false, &stop_after);
        self.kick_pending = true;
        done as u64
    }

    fn complete_kick(&mut self) {
        if self.kick_pending {
            integrate::kick(&mut self.world.particles, 0.5 * self.dt, &mut self.team);
            self.kick_pending = false;
        }
    }

    fn world(&self) -> &World {
        &self.world
    }

    fn world_mut(&mut self) -> &mut World {
        self.complete_kick();
        self.list.invalidate();
        &mut self.world
    }

    fn pairs(&self) -> &PairTotals {
        &self.last
    }

    fn dt(&self) -> f64 {
        self.dt
    }

    fn law_name(&self) -> &'static str {
        self.law.name()
    }

    fn history_bytes(&self) -> usize {
        self.history.capacity() * std::mem::size_of::<L::History>()
    }

    fn list_builds(&self) -> (u64, u64) {
        (self.list.builds, self.list.inner_builds)
    }

    fn contact_time(&self) -> Option<f64> {
        self.contact_time
    }

    fn resolved_time(&self) -> Option<f64> {
        self.resolved_time
    }

    fn fastest_impact(&self) -> Option<Impacts> {
        let (reduced_mass, assumed) = self.impact_setup?;
        if self.world.collisions == 0 {
            return None;
        }
        let seen = self.world.fastest_impact;
        Some(Impacts {
            seen,
            assumed,
            contact_time_seen: self.law.contact_time(reduced_mass, seen)?,
            contact_time_assumed: self.law.contact_time(reduced_mass, assumed)?,
        })
    }

    fn largest_step(&self) -> f64 {
        self.largest_step_sq.sqrt()
    }

    fn inner_skin(&self) -> f64 {
        self.list.inner_skin
    }

    fn set_profiling(&mut self, on: bool) {
        self.profile = on.then(PhaseSeconds::default);
        self.team.set_timed(on);
    }

    fn phase_seconds(&self) -> PhaseSeconds {
        self.profile.unwrap_or_default()
    }

    fn member_seconds(&self) -> Vec<MemberTime> {
        self.team.member_times()
    }

    fn save_state(&self) -> serde_json::Value {
        serde_json::to_value(self.state()).unwrap_or(serde_json::Value::Null)
    }

    fn remember_good(&mut self) {
        // Refilled in place (see `refill`).
        match &mut self.good {
            Some(good) => {
                // Exhaustive: a field added to the state must be kept here too.
                let EngineState {
                    world,
                    list,
                    history,
                    kick_pending,
                } = good;
                world.clone_from(&self.world);
                list.clone_from(&self.list);
                history.clone_from(&self.history);
                *kick_pending = self.kick_pending;
            }
            None => self.good = Some(self.state()),
        }
    }

    fn good_state(&self) -> Option<serde_json::Value> {
        self.good
            .as_ref()
            .and_then(|s| serde_json::to_value(s).ok())
    }

    fn restore_state(&mut self, state: serde_json::Value) -> Result<(), String> {
        let s: EngineState<L::History> =
            serde_json::from_value(state).map_err(|e| e.to_string())?;
        if s.world.particles.len() != self.world.particles.len()
            || s.history.len() != s.list.slots()
        {
            return Err("the checkpoint does not match this scene".into());
        }
        s.list
            .check_fits(&s.world.cell)
            .map_err(|e| e.to_string())?;
        let cell = &s.world.cell;
        if !(0.0..cell.length.x).contains(&cell.offset) {
            return Err(format!(
                "the checkpoint's image offset {} is outside [0, Lx = {})",
                cell.offset, cell.length.x
            ));
        }
        self.world = s.world;
        self.list = s.list;
        self.list.index_owners();
        self.history = s.history;
        self.kick_pending = s.kick_pending;
        Ok(())
    }

    fn heap_bytes(&self) -> usize {
        self.world.particles.heap_bytes() + self.list.heap_bytes() + self.history_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::initial::thermal_velocities;
    use crate::law::{PairForce, PairState};
    use crate::neighbour::as_held;
    use glam::{DMat3, DVec3};

    /// A linear spring with a one-value history, enough to drive a dense
    /// sheared packing.
    #[derive(Clone, Copy)]
    struct Spring;

    impl ContactLaw for Spring {
        type History = f64;
        fn name(&self) -> &'static str {
            "test_spring"
        }
        fn range(&self, sum_radii: f64) -> f64 {
            sum_radii
        }
        fn contact_time(&self, _: f64, _: f64) -> Option<f64> {
            None
        }
        fn interact(&self, pair: &PairState, h: &mut f64) -> PairForce {
            *h = h.max(pair.overlap);
            PairForce {
                force: 1.6e5 * pair.overlap.max(0.0),
                ..PairForce::default()
            }
        }
    }

    #[test]
    fn a_sphere_moved_from_outside_meets_its_new_neighbour_at_the_next_step() {
        let cell = LeesEdwardsCell::new(DVec3::splat(10.0), 0.0);
        let mut p = Particles::uniform(2, 1.0, 1.0);
        p.position = vec![DVec3::new(2.0, 5.0, 5.0), DVec3::new(7.0, 5.0, 5.0)];
        let mut e =
            Engine::new(Spring, World::new(p, cell), 1e-4, (0.3, 0.02), None).expect("fits");
        e.step(false);
        assert_eq!(e.world().particles.force[0], DVec3::ZERO);
        // Far outside both lists' skins: only a rebuild can find the pair.
        e.world_mut().particles.position[1] = DVec3::new(2.9, 5.0, 5.0);
        e.step(false);
        let f = &e.world().particles.force;
        assert!(f[0].x < 0.0 && f[1].x == -f[0].x, "{f:?}");
        assert!((e.pairs().max_overlap.0 - 0.1).abs() < 1e-3);
    }

    /// 512 spheres at nu = 0.5 on a cubic lattice, hot and sheared.
    fn dense_sheared() -> Engine<Spring> {
        dense_sheared_with(Spring)
    }

    /// [`dense_sheared`] with another law.
    fn dense_sheared_with<L: ContactLaw>(law: L) -> Engine<L> {
        let n_side = 8;
        let edge = (512.0 * std::f64::consts::PI / 6.0 / 0.5f64).cbrt();
        let cell = LeesEdwardsCell::new(DVec3::splat(edge), 5.0);
        let mut p = Particles::uniform(512, 1.0, 1.0);
        let a = edge / n_side as f64;
        for (k, r) in p.position.iter_mut().enumerate() {
            let (x, y, z) = (k % n_side, (k / n_side) % n_side, k / (n_side * n_side));
            *r = (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * a;
        }
        p.velocity = thermal_velocities(3, &p.position, &cell, 3.0);
        let world = World::new(p, cell);
        Engine::new(law, world, 1e-4, (0.3, 0.02), None).expect("fits")
    }

    /// The test spring with a tangential spring and no Coulomb limit: its
    /// history, the stretch of `i`'s surface over `j`'s, has a direction.
    #[derive(Clone, Copy)]
    struct Sticky;

    impl ContactLaw for Sticky {
        type History = DVec3;
        const SPINS: bool = true;
        fn name(&self) -> &'static str {
            "sticky"
        }
        fn range(&self, sum_radii: f64) -> f64 {
            sum_radii
        }
        fn contact_time(&self, _: f64, _: f64) -> Option<f64> {
            None
        }
        fn interact(&self, pair: &PairState, h: &mut DVec3) -> PairForce {
            *h += pair.sliding_velocity * pair.dt;
            PairForce {
                force: 1.6e5 * pair.overlap.max(0.0),
                tangential: *h * -4e4,
                ..PairForce::default()
            }
        }
        fn swapped(h: DVec3) -> DVec3 {
            -h
        }
    }

    #[test]
    fn sorting_the_particles_in_space_keeps_each_spheres_force_and_torque() {
        // A pair whose spheres change places in the list has its oriented
        // history turned round (ContactLaw::swapped): without that, the
        // tangential force on both spheres of such a pair flips.
        let mut sorted = dense_sheared_with(Sticky);
        for _ in 0..300 {
            sorted.step(false);
        }
        let mut kept = dense_sheared_with(Sticky);
        kept.restore_state(sorted.save_state()).expect("same scene");
        sorted.sort_in_space();
        assert_ne!(sorted.world.particles.id, kept.world.particles.id);
        for e in [&mut sorted, &mut kept] {
            let w = &e.world;
            e.list
                .rebuild(&w.cell, &w.particles.position, &mut e.history, &mut e.team);
            e.last = e.forces(true);
        }
        let by_id = |e: &Engine<Sticky>| {
            let p = &e.world.particles;
            let mut rows = vec![(DVec3::ZERO, DVec3::ZERO); p.len()];
            for (k, &id) in p.id.iter().enumerate() {
                rows[id as usize] = (p.force[k], p.torque[k]);
            }
            rows
        };
        let (a, b) = (by_id(&sorted), by_id(&kept));
        let largest = b
            .iter()
            .map(|(f, t)| f.length().max(t.length()))
            .fold(0.0, f64::max);
        assert!(kept.pairs().active_pairs > 100 && largest > 0.0);
        for (id, ((fa, ta), (fb, tb))) in a.iter().zip(&b).enumerate() {
            // The same sums in another order: equal to rounding.
            assert!(
                (*fa - *fb).length() < 1e-9 * largest && (*ta - *tb).length() < 1e-9 * largest,
                "sphere {id}: force {fa} against {fb}, torque {ta} against {tb}"
            );
        }
    }

    #[test]
    fn a_checkpoint_whose_cell_is_too_small_for_the_list_is_refused() {
        let mut e = dense_sheared();
        let mut state = e.save_state();
        let good = state.clone();
        // A cell edge under twice the list range (1 + 0.3).
        state["world"]["cell"]["length"] = serde_json::json!([2.5, 2.5, 2.5]);
        let refused = e.restore_state(state).expect_err("too small a cell");
        assert!(refused.contains("half the smallest cell edge"), "{refused}");
        // An image offset outside [0, Lx), which the grid's stencil assumes.
        let mut state = good.clone();
        state["world"]["cell"]["offset"] = state["world"]["cell"]["length"][0].clone();
        let refused = e.restore_state(state).expect_err("offset of Lx");
        assert!(refused.contains("image offset"), "{refused}");
        e.restore_state(good).expect("the state as it was");
    }

    #[test]
    fn the_last_good_state_is_the_state_as_it_was_kept_also_when_kept_again_in_place() {
        let mut e = dense_sheared();
        let (mut kept, mut pairs, mut buffers) = (Vec::new(), Vec::new(), Vec::new());
        for round in 0..4 {
            for _ in 0..200 {
                e.steps_unobserved(1, &StepGuard::default());
            }
            // Every other round ends on a full step: no half kick pending.
            if round % 2 == 1 {
                e.step(false);
            }
            e.remember_good();
            kept.push(e.save_state());
            assert_eq!(e.good_state().as_ref(), kept.last(), "round {round}");
            let good = e.good.as_ref().expect("kept");
            pairs.push(good.list.pairs());
            buffers.push(good.world.particles.position.as_ptr());
        }
        // The lists were rebuilt in between and changed length, the states
        // differ, and the kept particles stayed in the buffer of the first
        // copy.
        assert!(e.list.inner_builds > 4, "{}", e.list.inner_builds);
        assert!(pairs.windows(2).any(|w| w[0] != w[1]), "{pairs:?}");
        assert_ne!(kept[2], kept[3]);
        assert!(buffers.iter().all(|&b| b == buffers[0]));
    }

    #[test]
    fn every_overlapping_pair_is_in_the_inner_list_on_every_step_of_a_dense_sheared_run() {
        let mut e = dense_sheared();
        let mut inner_builds = 0;
        for step in 0..3000 {
            if step % 3 == 0 {
                e.step(false);
            } else {
                e.steps_unobserved(1, &StepGuard::default());
            }
            let (cell, pos) = (&e.world.cell, &e.world.particles.position);
            let n = pos.len();
            for i in 0..n {
                for j in i + 1..n {
                    let (d, _) = cell.minimum_image(pos[i] - pos[j]);
                    let (row, other) = as_held(i, j, n);
                    if d.length_squared() < 1.0 {
                        assert!(
                            e.list.partners(row).contains(&(other as u32)),
                            "step {step}: pair ({i}, {j}) missed"
                        );
                    }
                }
            }
            inner_builds = e.list.inner_builds;
        }
        // Both levels were exercised.
        assert!(
            e.list.builds >= 2 && inner_builds > 2 * e.list.builds,
            "{} {inner_builds}",
            e.list.builds
        );
    }

    /// 4913 spheres at nu = 0.5 on a cubic lattice, hot and sheared: enough
    /// for the team to share them out.
    fn dense_sheared_large(members: usize) -> Engine<Spring> {
        let n_side = 17;
        let n = n_side * n_side * n_side;
        let edge = (n as f64 * std::f64::consts::PI / 6.0 / 0.5f64).cbrt();
        let cell = LeesEdwardsCell::new(DVec3::splat(edge), 5.0);
        let mut p = Particles::uniform(n, 1.0, 1.0);
        let a = edge / n_side as f64;
        for (k, r) in p.position.iter_mut().enumerate() {
            let (x, y, z) = (k % n_side, (k / n_side) % n_side, k / (n_side * n_side));
            *r = (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * a;
        }
        p.velocity = thermal_velocities(5, &p.position, &cell, 3.0);
        let mut e =
            Engine::new(Spring, World::new(p, cell), 1e-4, (0.3, 0.02), None).expect("fits");
        e.team = Team::new(members);
        e
    }

    /// The virial `sum_pairs r_ij (x) F_ij` summed directly over every pair
    /// of spheres that overlap (the test spring's force).
    fn direct_virial(e: &Engine<Spring>) -> DMat3 {
        let w = e.world();
        let r = &w.particles.position;
        let mut sum = DMat3::ZERO;
        for i in 0..r.len() {
            for j in i + 1..r.len() {
                let (d, _) = w.cell.minimum_image(r[i] - r[j]);
                let overlap = 1.0 - d.length();
                if overlap > 0.0 {
                    let f = d * (1.6e5 * overlap / d.length());
                    sum += DMat3::from_cols(d * f.x, d * f.y, d * f.z);
                }
            }
        }
        sum
    }

    #[test]
    fn the_virial_is_the_sum_of_r_ij_times_f_ij_over_touching_pairs() {
        // Two spheres apart: no pair force, so no virial (the sums must start
        // from the zero tensor: glam's `DMat3::default()` is the identity).
        let cell = LeesEdwardsCell::new(DVec3::splat(10.0), 0.0);
        let mut p = Particles::uniform(2, 1.0, 1.0);
        p.position = vec![DVec3::new(2.0, 5.0, 5.0), DVec3::new(7.0, 5.0, 5.0)];
        let e = Engine::new(Spring, World::new(p, cell.clone()), 1e-4, (0.3, 0.02), None).unwrap();
        assert_eq!(e.pairs().virial, DMat3::ZERO);
        // Touching along x, 0.1 deep: r_ij = -0.9 x, F_ij = -1.6e4 x.
        let mut p = Particles::uniform(2, 1.0, 1.0);
        p.position = vec![DVec3::new(2.0, 5.0, 5.0), DVec3::new(2.9, 5.0, 5.0)];
        let e = Engine::new(Spring, World::new(p, cell), 1e-4, (0.3, 0.02), None).unwrap();
        let v = e.pairs().virial;
        assert!((v.x_axis.x - 0.9 * 1.6e4).abs() < 1e-6, "{v}");
        assert_eq!(
            [v.y_axis.x, v.z_axis.x, v.x_axis.y, v.y_axis.y],
            [0.0; 4],
            "{v}"
        );
        // A dense sheared packing of several chunks, on one and on two
        // threads, after some steps: against the direct sum.
        for members in [1, 2] {
            let mut e = dense_sheared_large(members);
            for _ in 0..40 {
                e.step(false);
            }
            e.step(true);
            let (tallied, direct) = (e.pairs().virial, direct_virial(&e));
            let scale = direct.x_axis.x.abs();
            assert!(scale > 0.0);
            for (a, b) in tallied.to_cols_array().iter().zip(direct.to_cols_array()) {
                assert!(
                    (a - b).abs() < 1e-9 * scale,
                    "{members}: {tallied} against {direct}"
                );
            }
        }
    }

    /// Everything a step changes, as bits: the particles, the sums, and each
    /// inner row's partners with their histories.
    #[allow(clippy::type_complexity)]
    fn state_bits(e: &Engine<Spring>) -> (Vec<[u64; 9]>, [u64; 4], u64, Vec<(u32, u64)>) {
        let p = &e.world.particles;
        let bits = |v: DVec3| v.to_array().map(f64::to_bits);
        let rows = (0..p.len())
            .map(|i| {
                let [a, b, c] = bits(p.position[i]);
                let [d, f, g] = bits(p.velocity[i]);
                let [h, k, l] = bits(p.force[i]);
                [a, b, c, d, f, g, h, k, l]
            })
            .collect();
        let w = &e.world;
        let totals = [w.time, w.dissipated, w.cell.offset, e.last.dissipated].map(f64::to_bits);
        let inner = &e.list.inner;
        let pairs = (0..p.len())
            .flat_map(|i| inner.start[i] as usize..inner.end[i] as usize)
            .map(|k| (inner.partner[k], e.history[k].to_bits()))
            .collect();
        (rows, totals, w.collisions, pairs)
    }

    #[test]
    fn a_stretch_of_fused_steps_gives_the_bits_of_steps_taken_one_by_one() {
        // Many steps in one call on a team, against one call per step on the
        // caller alone, and against one call per step whose inner builds are
        // left to the caller between jobs (`in_spans` cleared before each);
        // the inner list goes stale many times on the way (the team's
        // members rebuilding their chunks' rows inside the job). Thirteen
        // members for eight chunks leave some with none.
        for (members, steps) in [(3, 300), (13, 30)] {
            let mut fused = dense_sheared_large(members);
            let mut single = dense_sheared_large(1);
            let mut between = dense_sheared_large(1);
            let guard = StepGuard::default();
            let builds = fused.list.inner_builds;
            assert_eq!(fused.steps_unobserved(steps, &guard), steps);
            for _ in 0..steps {
                assert_eq!(single.steps_unobserved(1, &guard), 1);
                between.list.in_spans = false;
                assert_eq!(between.steps_unobserved(1, &guard), 1);
            }
            assert!(fused.list.inner_builds > builds + steps / 30, "{members}");
            assert_eq!(fused.world.step, single.world.step);
            assert_eq!(fused.list.inner_builds, single.list.inner_builds);
            assert_eq!(fused.list.inner_builds, between.list.inner_builds);
            assert_eq!(fused.list.outer_drift, between.list.outer_drift);
            let differ = format!("{members} members: the runs differ");
            assert!(state_bits(&fused) == state_bits(&single), "{differ}");
            assert!(state_bits(&fused) == state_bits(&between), "{differ}");
            // And a full step after each, synchronising the velocities.
            fused.step(true);
            single.step(true);
            assert!(state_bits(&fused) == state_bits(&single), "{differ}");
            assert_eq!(fused.pairs(), single.pairs());
        }
    }

    #[test]
    fn uneven_blocks_of_chunks_give_the_bits_of_one_thread() {
        // 4913 spheres in eight chunks (615 rows, the last 608), the members'
        // bounds set by hand (the balance may move them further on the way).
        assert_eq!(4913usize.div_ceil(crate::forces::chunk_len(4913)), 8);
        // The last bounds leave the second member no chunk.
        for bounds in [
            vec![0, 1, 8],
            vec![0, 7, 8],
            vec![0, 1, 3, 8],
            vec![0, 8, 8],
        ] {
            let mut fused = dense_sheared_large(1);
            fused.team = Team::with_bounds(bounds.clone());
            let mut single = dense_sheared_large(1);
            let guard = StepGuard::default();
            assert_eq!(fused.steps_unobserved(200, &guard), 200);
            assert_eq!(single.steps_unobserved(200, &guard), 200);
            assert!(state_bits(&fused) == state_bits(&single), "{bounds:?}");
        }
    }

    #[test]
    fn fused_steps_stop_after_the_first_step_a_guard_trips_on() {
        // The overlap limit is passed some steps in: a fused stretch stops
        // right after that step, as a run checking after each step would.
        let mut probe = dense_sheared_large(1);
        let mut largest = Vec::new();
        for _ in 0..60 {
            probe.steps_unobserved(1, &StepGuard::default());
            largest.push(probe.last.max_overlap.0);
        }
        let limit = 0.5 * (largest[0] + largest.iter().copied().fold(0.0, f64::max));
        let first = largest.iter().position(|&o| o > limit).expect("trips") + 1;
        assert!(first > 1, "{largest:?}");
        let guard = StepGuard {
            overlap_limit: Some(limit),
        };
        for members in [1, 2] {
            let mut e = dense_sheared_large(members);
            assert_eq!(e.steps_unobserved(60, &guard), first as u64, "{members}");
            assert!(guard.overlapped(e.pairs().max_overlap.0));
            assert_eq!(e.world.step, first as u64);
        }
    }
}
