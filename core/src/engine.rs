//! The simulation state and the velocity-Verlet step, generic over the law.

use crate::cell::LeesEdwardsCell;
use crate::forces::{PairTotals, accumulate};
use crate::law::ContactLaw;
use crate::neighbour::{CellTooSmall, VerletList};
use crate::particles::Particles;
use crate::thermostat::Thermostat;
use serde::{Deserialize, Serialize};

/// Everything that evolves in a run, apart from the law's per-pair history.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct World {
    /// The particles.
    pub particles: Particles,
    /// The sheared cell.
    pub cell: LeesEdwardsCell,
    /// Simulated time.
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Energy dissipated by contacts so far.
    pub dissipated: f64,
    /// Contacts begun so far.
    pub collisions: u64,
}

impl World {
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
    /// Take one step; tally pair sums when `tally` is set.
    fn step(&mut self, tally: bool);
    /// The state.
    fn world(&self) -> &World;
    /// Pair sums of the last step.
    fn pairs(&self) -> &PairTotals;
    /// Time step.
    fn dt(&self) -> f64;
    /// Name of the contact law.
    fn law_name(&self) -> &'static str;
    /// Bytes held by the per-pair history store.
    fn history_bytes(&self) -> usize;
    /// Neighbour-list builds so far.
    fn list_builds(&self) -> u64;
    /// Shortest binary contact duration of the law, if it has one.
    fn contact_time(&self) -> Option<f64>;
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
    pub(crate) contact_time: Option<f64>,
}

impl<L: ContactLaw> Engine<L> {
    /// Set up the neighbour list and the first forces.
    ///
    /// `skin` is the extra neighbour-list distance beyond the law's range.
    pub fn new(
        law: L,
        world: World,
        dt: f64,
        skin: f64,
        thermostat: Option<Thermostat>,
    ) -> Result<Self, CellTooSmall> {
        let max_sum_radii = 2.0 * world.particles.radius.iter().copied().fold(0.0, f64::max);
        let list = VerletList::new(law.range(max_sum_radii), skin);
        list.check_fits(&world.cell)?;
        let mut engine = Self {
            law,
            world,
            list,
            history: Vec::new(),
            dt,
            thermostat,
            last: PairTotals::default(),
            contact_time: None,
        };
        engine.list.rebuild(
            &engine.world.cell,
            &engine.world.particles.position,
            &mut engine.history,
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

    fn forces(&mut self, tally: bool) -> PairTotals {
        let w = &mut self.world;
        if tally {
            accumulate::<L, true>(
                &self.law,
                &mut w.particles,
                &w.cell,
                &self.list,
                &mut self.history,
                self.dt,
            )
        } else {
            accumulate::<L, false>(
                &self.law,
                &mut w.particles,
                &w.cell,
                &self.list,
                &mut self.history,
                self.dt,
            )
        }
    }

    fn kick(&mut self) {
        let p = &mut self.world.particles;
        let half = 0.5 * self.dt;
        for ((v, f), m) in p.velocity.iter_mut().zip(&p.force).zip(&p.mass) {
            *v += *f * (half / m);
        }
    }

    fn drift(&mut self) {
        let dt = self.dt;
        let cell = &self.world.cell;
        let gdot = cell.shear_rate;
        let p = &mut self.world.particles;
        for ((r, v), d) in p
            .position
            .iter_mut()
            .zip(p.velocity.iter_mut())
            .zip(self.list.displacement.iter_mut())
        {
            // Peculiar displacement, with the mean flow at the mid-step height.
            let mut step = *v * dt;
            step.x -= gdot * (r.y + 0.5 * step.y) * dt;
            *d += step;
            *r += *v * dt;
            cell.wrap(r, v);
        }
        self.list.age += dt;
    }
}

impl<L: ContactLaw> Simulation for Engine<L> {
    fn step(&mut self, tally: bool) {
        self.kick();
        self.world.cell.advance(self.dt);
        self.drift();
        if self.list.is_stale(self.world.cell.shear_rate) {
            self.list.rebuild(
                &self.world.cell,
                &self.world.particles.position,
                &mut self.history,
            );
        }
        self.last = self.forces(tally);
        self.kick();
        if let Some(t) = &self.thermostat {
            t.apply(&mut self.world);
        }
        let w = &mut self.world;
        w.time += self.dt;
        w.step += 1;
        w.dissipated += self.last.dissipated;
        w.collisions += self.last.new_contacts;
    }

    fn world(&self) -> &World {
        &self.world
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

    fn list_builds(&self) -> u64 {
        self.list.builds
    }

    fn contact_time(&self) -> Option<f64> {
        self.contact_time
    }
}
