//! The run loop: warm-up, then production with observers.

use crate::engine::Simulation;
use crate::observer::{Observer, Report, Sample};
use crate::prepare::Prepared;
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
    /// Wall-clock seconds in all.
    pub wall_seconds: f64,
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

/// Run warm-up and production, feeding due observers.
pub fn run(p: &mut Prepared, progress: &mut dyn FnMut(Progress)) -> RunOutcome {
    let start = Instant::now();
    let total = p.plan.warmup_steps + p.plan.production_steps;
    let mut done = 0;
    for _ in 0..p.plan.warmup_steps {
        p.sim.step(false);
        done += 1;
        if done % PROGRESS_EVERY == 0 {
            progress(Progress { done, total });
        }
    }
    let production_start = p.sim.world().time;
    {
        let sample = sample_of(p.sim.as_ref(), &start);
        p.observers.iter_mut().for_each(|o| o.begin(&sample));
    }
    for k in 1..=p.plan.production_steps {
        let due = |o: &dyn Observer| k % o.every() == 0;
        let tally = p
            .observers
            .iter()
            .any(|o| due(o.as_ref()) && o.needs_pairs());
        p.sim.step(tally);
        if p.observers.iter().any(|o| due(o.as_ref())) {
            let sample = sample_of(p.sim.as_ref(), &start);
            for o in p.observers.iter_mut().filter(|o| due(o.as_ref())) {
                o.observe(&sample);
            }
        }
        done += 1;
        if done % PROGRESS_EVERY == 0 {
            progress(Progress { done, total });
        }
    }
    progress(Progress { done, total });
    let world = p.sim.world();
    RunOutcome {
        steps: world.step,
        simulated_time: world.time,
        production_time: world.time - production_start,
        wall_seconds: start.elapsed().as_secs_f64(),
    }
}

fn sample_of<'a>(sim: &'a dyn Simulation, start: &Instant) -> Sample<'a> {
    let world = sim.world();
    Sample {
        step: world.step,
        time: world.time,
        wall_seconds: start.elapsed().as_secs_f64(),
        cell: &world.cell,
        particles: &world.particles,
        pairs: sim.pairs(),
        dissipated: world.dissipated,
        collisions: world.collisions,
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
