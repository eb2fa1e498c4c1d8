//! The run loop: warm-up, then production with observers; run-time guards;
//! checkpoints.
//!
//! Guards, checked cheaply as the run goes, stop it with a [`Abort`] that
//! names the step, the particles and the likely cause:
//! * a non-finite position, velocity or force (every [`GUARD_EVERY`] steps);
//! * an overlap above `run.max_overlap` diameters (every step);
//! * a particle moving more than the neighbour skin in one step (every step);
//! * no steady state: under shear, the total energy rising window after
//!   window (each [`RUNAWAY_WINDOW_STRAIN`] of strain) while contacts
//!   dissipate little of the rise.

use crate::engine::Simulation;
use crate::observer::{Observer, Report, Sample};
use crate::prepare::Prepared;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How a run went.
#[derive(Clone, Debug, Default)]
pub struct RunOutcome {
    /// Steps taken in all.
    pub steps: u64,
    /// Simulated time in all.
    pub simulated_time: f64,
    /// Simulated production time.
    pub production_time: f64,
    /// Wall-clock seconds in all (including earlier legs of a resumed run).
    pub wall_seconds: f64,
    /// Why the run stopped early, if it did.
    pub aborted: Option<Abort>,
    /// The engine state at the last guard check that passed, when the run
    /// stopped early (for inspection; it holds no observer averages).
    pub last_good: Option<serde_json::Value>,
}

/// Progress of a run, for a progress bar.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Steps done.
    pub done: u64,
    /// Steps in all.
    pub total: u64,
}

/// Steps between progress reports.
const PROGRESS_EVERY: u64 = 1000;
/// Steps between the scans for non-finite values (each passed scan keeps a
/// copy of the state as the last good one).
pub const GUARD_EVERY: u64 = 1000;
/// Strain per window of the steady-state guard.
pub const RUNAWAY_WINDOW_STRAIN: f64 = 5.0;
/// Consecutive windows of runaway heating that stop a run.
pub const RUNAWAY_WINDOWS: u32 = 3;

/// The guards of every step: a jump past the inner skin and an overlap past
/// the limit (non-finite values are left to the scans every [`GUARD_EVERY`]
/// steps), in one place for the run loop and for an
/// engine that takes many steps in one go
/// ([`Simulation::steps_unobserved`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct StepGuard {
    /// The largest overlap allowed (length units), if any.
    pub overlap_limit: Option<f64>,
}

impl StepGuard {
    /// A step's largest move is past the skin of the list it reads.
    pub fn jumped(largest_step: f64, skin: f64) -> bool {
        largest_step > skin || largest_step.is_nan()
    }

    /// A pair overlaps past the limit.
    pub fn overlapped(&self, overlap: f64) -> bool {
        self.overlap_limit.is_some_and(|limit| overlap > limit)
    }

    /// The run stops after a step with this largest move and overlap.
    pub fn trips(&self, largest_step: f64, skin: f64, overlap: f64) -> bool {
        Self::jumped(largest_step, skin) || self.overlapped(overlap)
    }
}

/// Why a run stopped early.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Abort {
    /// A non-finite number in the state.
    #[error(
        "step {step}: particle {particle} has a non-finite {what}; the integration blew up. \
         Likely cause: a time step too coarse for the stiffness (lower run.dt or raise \
         run.steps_per_contact), or a NaN in the input"
    )]
    NonFinite {
        /// Step.
        step: u64,
        /// Particle index.
        particle: usize,
        /// `position`, `velocity` or `force`.
        what: &'static str,
    },
    /// Two particles overlap far more than a rigid-sphere model allows.
    #[error(
        "step {step}: particles {i} and {j} overlap by {overlap:.4} diameters, more than \
         run.max_overlap = {limit}. Likely cause: contacts too soft for this shear rate (raise \
         law.k1 or lower system.shear_rate) or a time step too coarse (lower run.dt)"
    )]
    Overlap {
        /// Step.
        step: u64,
        /// First particle.
        i: u32,
        /// Second particle.
        j: u32,
        /// Overlap in diameters.
        overlap: f64,
        /// The limit in diameters.
        limit: f64,
    },
    /// A particle moved more than the skin in one step.
    #[error(
        "step {step}: particle {particle} moved {distance:.4} in one step, more than the \
         skin {skin:.4} of the inner neighbour list; pairs may have been missed. Likely cause: a \
         time step far too coarse or an exploding force (lower run.dt); a larger run.inner_skin \
         only hides it"
    )]
    Jump {
        /// Step.
        step: u64,
        /// Particle.
        particle: usize,
        /// Distance moved.
        distance: f64,
        /// Skin.
        skin: f64,
    },
    /// The user asked the run to stop (Ctrl-C).
    #[error("step {step}: interrupted")]
    Interrupted {
        /// Step.
        step: u64,
    },
    /// The energy keeps rising: no steady state.
    #[error(
        "step {step}: no steady state: the total energy rose by {rise_percent:.0} % in each of the \
         last {RUNAWAY_WINDOWS} windows of {RUNAWAY_WINDOW_STRAIN} strain while contacts \
         dissipated only {dissipated_percent:.1} % of the rise. Elastic or nearly elastic spheres \
         (e = 1) heat up without bound under shear: use e < 1, or a thermostat"
    )]
    Runaway {
        /// Step.
        step: u64,
        /// Rise of the total energy in the last window, per cent.
        rise_percent: f64,
        /// Energy dissipated in the last window, per cent of the rise.
        dissipated_percent: f64,
    },
}

/// Everything needed to continue a run exactly where it stopped.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Version that wrote it.
    pub shearcell_version: String,
    /// The scene (as resolved by serde).
    pub scene: serde_json::Value,
    /// Steps of the plan already taken (warm-up and production together).
    pub steps_done: u64,
    /// Simulated time at which production began, once it has.
    pub production_start: Option<f64>,
    /// Wall-clock seconds spent so far.
    pub wall_seconds: f64,
    /// Steady-state guard: energy and dissipation at the start of the current
    /// window, and windows flagged in a row.
    pub runaway: RunawayWatch,
    /// Engine state (world, neighbour list, contact history).
    pub engine: serde_json::Value,
    /// Each observer's accumulated state, in scene order.
    pub observers: Vec<serde_json::Value>,
}

/// State of the steady-state guard.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunawayWatch {
    /// Total energy and dissipated energy at the start of the window.
    pub start: Option<(f64, f64)>,
    /// Consecutive flagged windows.
    pub flagged: u32,
}

/// What the caller wants besides the run itself.
pub struct Hooks<'a> {
    /// Called every so many steps.
    pub progress: &'a mut dyn FnMut(Progress),
    /// Write a checkpoint every this many steps (none when `None`).
    pub checkpoint_every: Option<u64>,
    /// Receives each checkpoint (and, with `checkpoint_every`, one more at
    /// an interrupt, and one at the end of a run that finished: the state a
    /// longer run goes on from).
    pub on_checkpoint: &'a mut dyn FnMut(&Checkpoint),
    /// Set (by a Ctrl-C handler, say) to stop the run at the next step or
    /// stretch of steps: it ends with [`Abort::Interrupted`].
    pub interrupt: Option<&'a AtomicBool>,
}

/// Where a run stands: fresh, or resumed from a checkpoint.
#[derive(Clone, Debug, Default)]
pub struct Resume {
    steps_done: u64,
    production_start: Option<f64>,
    wall_seconds: f64,
    runaway: RunawayWatch,
}

impl Prepared {
    /// Load a checkpoint's state into this freshly prepared scene. If that
    /// is refused, the observers undo what building them left behind
    /// ([`Observer::abandon`]).
    pub fn restore(&mut self, cp: Checkpoint) -> Result<Resume, String> {
        let restored = self.restore_parts(cp.engine, cp.observers);
        if restored.is_err() {
            self.observers.iter_mut().for_each(|o| o.abandon());
        }
        restored?;
        Ok(Resume {
            steps_done: cp.steps_done,
            production_start: cp.production_start,
            wall_seconds: cp.wall_seconds,
            runaway: cp.runaway,
        })
    }

    fn restore_parts(
        &mut self,
        engine: serde_json::Value,
        observers: Vec<serde_json::Value>,
    ) -> Result<(), String> {
        self.sim.restore_state(engine)?;
        if observers.len() != self.observers.len() {
            return Err("the checkpoint's observers do not match the scene's".into());
        }
        for (o, state) in self.observers.iter_mut().zip(observers) {
            o.restore(state)?;
        }
        Ok(())
    }

    /// The whole run's state, for `--checkpoint-every`.
    pub fn checkpoint(&self, r: &Resume) -> Result<Checkpoint, String> {
        let observers = self
            .observers
            .iter()
            .map(|o| {
                o.save()
                    .ok_or_else(|| format!("observer `{}` cannot be checkpointed", o.name()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Checkpoint {
            shearcell_version: env!("CARGO_PKG_VERSION").into(),
            scene: serde_json::to_value(&self.scene).map_err(|e| e.to_string())?,
            steps_done: r.steps_done,
            production_start: r.production_start,
            wall_seconds: r.wall_seconds,
            runaway: r.runaway,
            engine: self.sim.save_state(),
            observers,
        })
    }
}

/// Run warm-up and production from the start.
pub fn run(p: &mut Prepared, progress: &mut dyn FnMut(Progress)) -> RunOutcome {
    let hooks = Hooks {
        progress,
        checkpoint_every: None,
        on_checkpoint: &mut |_| {},
        interrupt: None,
    };
    run_from(p, Resume::default(), hooks)
}

/// Run (or continue) warm-up and production, feeding due observers, checking
/// the guards and writing checkpoints.
pub fn run_from(p: &mut Prepared, mut at: Resume, hooks: Hooks<'_>) -> RunOutcome {
    let start = Instant::now();
    let wall_before = at.wall_seconds;
    let (warmup, production) = (p.plan.warmup_steps, p.plan.production_steps);
    let total = warmup + production;
    let guard = StepGuard {
        overlap_limit: p.guards.max_overlap.map(|f| f * p.context.diameter),
    };
    let schedule = Schedule {
        warmup,
        total,
        window: p.guards.runaway_window_steps,
        checkpoint_every: hooks.checkpoint_every,
    };
    let mut aborted = None;
    p.observers.iter_mut().for_each(|o| o.start());
    // The state it starts from is good: a run stopped before its first scan
    // has that to restart from.
    p.sim.remember_good();
    while at.steps_done < total {
        if hooks.interrupt.is_some_and(|i| i.load(Ordering::Relaxed)) {
            aborted = Some(Abort::Interrupted {
                step: p.sim.world().step,
            });
            if hooks.checkpoint_every.is_some() {
                let wall = wall_before + start.elapsed().as_secs_f64();
                hand_checkpoint(p, &mut at, wall, hooks.on_checkpoint);
            }
            break;
        }
        let g = at.steps_done;
        if g == warmup {
            at.production_start = Some(p.sim.world().time);
            let sample = sample_of(p.sim.as_ref(), &start, wall_before);
            p.observers.iter_mut().for_each(|o| o.begin(&sample));
        }
        let step = schedule.step(&p.observers, g);
        if step.plain() {
            // The steps up to the next one with more to do than the guards
            // of every step, in one go.
            let plain = (g..total)
                .take_while(|&k| schedule.step(&p.observers, k).plain())
                .count() as u64;
            at.steps_done += p.sim.steps_unobserved(plain, &guard);
            if let Some(a) = check_every_step(p.sim.as_ref(), &guard) {
                aborted = Some(a);
                break;
            }
            continue;
        }
        if step.looked_at {
            p.sim.step(step.tally);
        } else {
            p.sim.steps_unobserved(1, &guard);
        }
        at.steps_done += 1;
        if step.observed {
            let sample = sample_of(p.sim.as_ref(), &start, wall_before);
            for o in p.observers.iter_mut().filter(|o| step.due(o.as_ref())) {
                o.observe(&sample);
            }
        }
        if let Some(a) = check_every_step(p.sim.as_ref(), &guard) {
            aborted = Some(a);
            break;
        }
        if let Some(a) = step
            .window_end
            .then(|| watch_runaway(p.sim.as_ref(), &mut at.runaway))
            .flatten()
        {
            aborted = Some(a);
            break;
        }
        if at.steps_done.is_multiple_of(GUARD_EVERY) {
            if let Some(a) = check_finite(p.sim.as_ref()) {
                aborted = Some(a);
                break;
            }
            p.sim.remember_good();
        }
        if schedule.checkpoint_after(at.steps_done) {
            let wall = wall_before + start.elapsed().as_secs_f64();
            hand_checkpoint(p, &mut at, wall, hooks.on_checkpoint);
        }
        if at.steps_done.is_multiple_of(PROGRESS_EVERY) {
            (hooks.progress)(Progress {
                done: at.steps_done,
                total,
            });
        }
    }
    (hooks.progress)(Progress {
        done: at.steps_done,
        total,
    });
    if aborted.is_none() && hooks.checkpoint_every.is_some() {
        // The run's end, to be run longer from (`--resume` with a longer
        // production): the state as a longer run carries it on, bit for bit.
        let wall = wall_before + start.elapsed().as_secs_f64();
        hand_checkpoint(p, &mut at, wall, hooks.on_checkpoint);
    }
    p.sim.complete_kick();
    let world = p.sim.world();
    RunOutcome {
        steps: world.step,
        simulated_time: world.time,
        production_time: at.production_start.map_or(0.0, |t0| world.time - t0),
        wall_seconds: wall_before + start.elapsed().as_secs_f64(),
        last_good: aborted
            .as_ref()
            .filter(|a| !matches!(a, Abort::Interrupted { .. }))
            .and_then(|_| p.sim.good_state()),
        aborted,
    }
}

/// Hand a checkpoint of the run as it stands, `wall_seconds` into it, to `on`.
fn hand_checkpoint(
    p: &Prepared,
    at: &mut Resume,
    wall_seconds: f64,
    on: &mut dyn FnMut(&Checkpoint),
) {
    at.wall_seconds = wall_seconds;
    if let Ok(cp) = p.checkpoint(at) {
        on(&cp);
    }
}

fn check_every_step(sim: &dyn Simulation, guard: &StepGuard) -> Option<Abort> {
    let step = sim.world().step;
    // A jump past the skin first: it is the cause of whatever else looks wrong.
    let distance = sim.largest_step();
    if StepGuard::jumped(distance, sim.inner_skin()) {
        let p = &sim.world().particles;
        let dt = sim.dt();
        let moved = |a: usize| (p.velocity[a] * dt).length();
        let particle = (0..p.len())
            .max_by(|&a, &b| moved(a).total_cmp(&moved(b)))
            .unwrap_or(0);
        return Some(Abort::Jump {
            step,
            particle,
            distance,
            skin: sim.inner_skin(),
        });
    }
    let (overlap, i, j) = sim.pairs().max_overlap;
    let limit = guard.overlap_limit.filter(|_| guard.overlapped(overlap))?;
    let d = 2.0 * sim.world().particles.radius[i as usize];
    Some(Abort::Overlap {
        step,
        i,
        j,
        overlap: overlap / d,
        limit: limit / d,
    })
}

/// When the run loop does what, step by step.
struct Schedule {
    warmup: u64,
    total: u64,
    /// Steps per window of the steady-state guard.
    window: Option<u64>,
    checkpoint_every: Option<u64>,
}

/// What the run does around one step.
struct StepPlan {
    /// The step's number, from 1 at the run's first step.
    number: u64,
    /// Production step k (1-based), if it is one.
    production: Option<u64>,
    /// Pair sums are tallied (an observer or the steady-state guard needs them).
    tally: bool,
    /// Some observer samples after it.
    observed: bool,
    /// Something reads the velocities after it.
    looked_at: bool,
    /// It ends a window of the steady-state guard (and so is tallied).
    window_end: bool,
    /// A scan for non-finite values, a checkpoint or a progress report
    /// follows it.
    after: bool,
}

impl Schedule {
    /// The step taken after `done` steps.
    fn step(&self, observers: &[Box<dyn Observer>], done: u64) -> StepPlan {
        let production = (done + 1).checked_sub(self.warmup).filter(|&k| k > 0);
        let mut plan = StepPlan {
            number: done + 1,
            production,
            tally: false,
            observed: false,
            looked_at: false,
            window_end: self.window.is_some_and(|w| (done + 1).is_multiple_of(w)),
            after: false,
        };
        let mut due = observers.iter().filter(|o| plan.due(o.as_ref()));
        let (observed, tally) = (due.clone().next().is_some(), due.any(|o| o.needs_pairs()));
        plan.observed = observed;
        plan.tally = plan.window_end || tally;
        // Steps after which something reads the velocities (observers, the
        // production start) complete their last half kick; on the others it
        // is fused into the next step's first. A checkpoint keeps a pending
        // kick as it is, so checkpointing does not change the steps. The
        // run's last step leaves it pending too, so that the checkpoint of
        // the end is the state a longer run has there; the run completes it
        // after that checkpoint.
        let after = done + 1;
        plan.looked_at = plan.tally || plan.observed || after == self.warmup;
        plan.after = after.is_multiple_of(GUARD_EVERY)
            || self.checkpoint_after(after)
            || after.is_multiple_of(PROGRESS_EVERY);
        plan
    }

    /// A checkpoint is written after `done` steps.
    fn checkpoint_after(&self, done: u64) -> bool {
        self.checkpoint_every
            .is_some_and(|every| done.is_multiple_of(every) && done < self.total)
    }
}

impl StepPlan {
    /// Observer `o` samples after the step: production step k samples
    /// observers with k % every == 0, warm-up step g those that sample the
    /// warm-up with g % every == 0.
    fn due(&self, o: &dyn Observer) -> bool {
        match self.production {
            Some(k) => k.is_multiple_of(o.every()),
            None => o.samples_warmup() && self.number.is_multiple_of(o.every()),
        }
    }

    /// Nothing around the step but the guards of every step.
    fn plain(&self) -> bool {
        !(self.looked_at || self.after)
    }
}

fn check_finite(sim: &dyn Simulation) -> Option<Abort> {
    let p = &sim.world().particles;
    let step = sim.world().step;
    for (what, column) in [
        ("position", &p.position),
        ("velocity", &p.velocity),
        ("force", &p.force),
        ("spin", &p.spin),
    ] {
        if let Some(particle) = column.iter().position(|v| !v.is_finite()) {
            return Some(Abort::NonFinite {
                step,
                particle,
                what,
            });
        }
    }
    None
}

fn watch_runaway(sim: &dyn Simulation, watch: &mut RunawayWatch) -> Option<Abort> {
    let w = sim.world();
    let energy = w.peculiar_kinetic_energy()
        + w.particles.rotational_kinetic_energy()
        + sim.pairs().stored_energy;
    let now = (energy, w.dissipated);
    let (e0, d0) = watch.start.replace(now)?;
    let (rise, lost) = (energy - e0, w.dissipated - d0);
    if rise > 0.05 * e0 && lost < 0.1 * rise {
        watch.flagged += 1;
    } else {
        watch.flagged = 0;
    }
    (watch.flagged >= RUNAWAY_WINDOWS).then(|| Abort::Runaway {
        step: w.step,
        rise_percent: 100.0 * rise / e0,
        dissipated_percent: 100.0 * lost / rise,
    })
}

fn sample_of<'a>(sim: &'a dyn Simulation, start: &Instant, wall_before: f64) -> Sample<'a> {
    let world = sim.world();
    Sample {
        step: world.step,
        time: world.time,
        wall_seconds: wall_before + start.elapsed().as_secs_f64(),
        cell: &world.cell,
        particles: &world.particles,
        pairs: sim.pairs(),
        dissipated: world.dissipated,
        collisions: world.collisions,
        peculiar: Default::default(),
    }
}

/// Collect every observer's results.
pub fn report(p: &Prepared) -> Report {
    let mut report = Report::default();
    for o in &p.observers {
        o.report(&mut report);
    }
    report
}
