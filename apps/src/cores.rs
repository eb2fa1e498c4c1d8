//! `shearcell bench --cores`: how fast each core runs the engine's kick-drift
//! right now, alone and with all cores busy, and so what speed-up the cores
//! allow a step that splits its particles among them.
//!
//! On a shared virtual machine the cores need not run at one speed: here one
//! of the two often ran the same loop 1.5 to 2.5 times slower than the other
//! for seconds at a time (which one, and by how much, changed from run to
//! run). A step on `T` threads goes at the pace its slowest member allows, so
//! such a host caps the speed-up below `T` whatever the code does. This probe
//! measures that cap next to the benchmark (`bench/lammps/run.sh` runs it
//! after each many-thread run).
//!
//! Each burst times one thread drifting all the spheres, then `T` threads at
//! once, each drifting its own `N / T` (on columns of its own: no thread reads
//! another's lines), with a barrier after every round, as the step's job has.
//! The order of the two alternates from burst to burst. Per burst, with `s`
//! the one-thread time per sphere and `a_k` thread k's:
//! - balanced: `s * sum_k 1 / a_k`, the speed-up if each thread's share of the
//!   spheres matched its speed;
//! - even: `T * s / max_k a_k`, with equal shares (the step's blocks before its
//!   balance moves them).
//!
//! The figures are medians over the bursts.

use crate::bench::quantile;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use shearcell_core::cell::LeesEdwardsCell;
use shearcell_core::integrate::kick_drift_rows;
use shearcell_core::{DVec3, Rng};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Spheres drifted per round (all threads together), as the benchmark at N = 8000.
pub const SPHERES: usize = 8000;
/// Bursts of each kind.
pub const BURSTS: usize = 40;
/// Rounds per burst.
pub const ROUNDS: usize = 400;

/// What the probe measured (medians over the bursts).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Cores {
    /// Threads of the busy bursts.
    pub threads: usize,
    /// Spheres per round, all threads together.
    pub spheres: usize,
    /// Bursts of each kind.
    pub bursts: usize,
    /// Rounds per burst.
    pub rounds: usize,
    /// One thread alone: nanoseconds per sphere.
    pub alone_ns: f64,
    /// All threads at once, the fastest and the slowest of each burst:
    /// nanoseconds per sphere.
    pub busy_ns: [f64; 2],
    /// Speed-up over one thread with shares matched to the threads' speeds.
    pub balanced: f64,
    /// Speed-up over one thread with equal shares.
    pub even: f64,
}

/// The columns one thread drifts: spheres spread over the cell, slow enough
/// that they seldom cross a face.
struct Columns {
    r: Vec<DVec3>,
    v: Vec<DVec3>,
    d: Vec<DVec3>,
    f: Vec<DVec3>,
    m: Vec<f64>,
}

impl Columns {
    fn new(n: usize, cell: &LeesEdwardsCell, seed: u64) -> Self {
        let mut rng = Rng::seed_from_u64(seed);
        let mut uniform = || DVec3::new(rng.random(), rng.random(), rng.random());
        let mut c = Self {
            r: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            d: vec![DVec3::ZERO; n],
            f: Vec::with_capacity(n),
            m: vec![1.0; n],
        };
        for _ in 0..n {
            c.r.push(uniform() * cell.length);
            // Slow, and nearly unforced: few spheres cross a face in the
            // probe's 16000 drifts.
            let w = uniform() - 0.5;
            c.v.push(w);
            c.f.push(w * 0.01);
        }
        c
    }

    /// One kick-drift of every sphere; seconds.
    fn drift(&mut self, cell: &LeesEdwardsCell) -> f64 {
        let start = Instant::now();
        let (r, v, d) = (&mut self.r, &mut self.v, &mut self.d);
        std::hint::black_box(kick_drift_rows(
            r,
            v,
            (d, false),
            &self.f,
            &self.m,
            cell,
            DT,
            DT,
        ));
        start.elapsed().as_secs_f64()
    }
}

/// Time step of the probe's drifts (the benchmark's: t_c / 50).
const DT: f64 = 1e-4;

/// The median of `v` (NaN when empty).
fn median(v: &mut [f64]) -> f64 {
    quantile(v, 0.5)
}

/// A spinning barrier for `members` threads; returns the next count to wait for.
fn barrier(arrived: &AtomicUsize, members: usize, passed: usize) -> usize {
    arrived.fetch_add(1, Ordering::AcqRel);
    let target = (passed + 1) * members;
    while arrived.load(Ordering::Acquire) < target {
        std::hint::spin_loop();
    }
    passed + 1
}

/// Each of `columns` drifted by its own thread, `rounds` times, a barrier
/// after each round: every thread's median seconds per round.
fn busy(columns: &mut [Columns], cell: &LeesEdwardsCell, rounds: usize) -> Vec<f64> {
    let arrived = AtomicUsize::new(0);
    let members = columns.len();
    std::thread::scope(|scope| {
        let threads: Vec<_> = columns
            .iter_mut()
            .map(|c| {
                let arrived = &arrived;
                scope.spawn(move || {
                    // All start together.
                    let mut passed = barrier(arrived, members, 0);
                    let mut times: Vec<f64> = (0..rounds)
                        .map(|_| {
                            let t = c.drift(cell);
                            passed = barrier(arrived, members, passed);
                            t
                        })
                        .collect();
                    median(&mut times)
                })
            })
            .collect();
        threads
            .into_iter()
            .map(|t| t.join().expect("a probe thread panicked"))
            .collect()
    })
}

/// Run the probe on `threads` threads (2 or more, and no more than the
/// cores: the barrier spins).
pub fn measure(threads: usize, bursts: usize, rounds: usize) -> Cores {
    assert!((2..=SPHERES).contains(&threads), "{threads} probe threads");
    let length = (SPHERES as f64 * std::f64::consts::PI / 6.0 / 0.3).cbrt();
    let cell = LeesEdwardsCell::new(DVec3::splat(length), 1.0);
    let share = SPHERES / threads;
    let mut alone = Columns::new(share * threads, &cell, 1);
    let mut shares: Vec<_> = (0..threads)
        .map(|k| Columns::new(share, &cell, 2 + k as u64))
        .collect();
    let (mut s, mut fastest, mut slowest, mut balanced, mut even) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for burst in 0..bursts {
        // Seconds per sphere.
        let one = |alone: &mut Columns| {
            let mut t: Vec<f64> = (0..rounds).map(|_| alone.drift(&cell)).collect();
            median(&mut t) / (share * threads) as f64
        };
        let (one_s, many) = if burst % 2 == 0 {
            let a = one(&mut alone);
            (a, busy(&mut shares, &cell, rounds))
        } else {
            let m = busy(&mut shares, &cell, rounds);
            (one(&mut alone), m)
        };
        let per_sphere: Vec<f64> = many.iter().map(|t| t / share as f64).collect();
        let low = per_sphere.iter().copied().fold(f64::INFINITY, f64::min);
        let high = per_sphere.iter().copied().fold(0.0, f64::max);
        s.push(one_s * 1e9);
        fastest.push(low * 1e9);
        slowest.push(high * 1e9);
        balanced.push(one_s * per_sphere.iter().map(|a| 1.0 / a).sum::<f64>());
        even.push(threads as f64 * one_s / high);
    }
    Cores {
        threads,
        spheres: share * threads,
        bursts,
        rounds,
        alone_ns: median(&mut s),
        busy_ns: [median(&mut fastest), median(&mut slowest)],
        balanced: median(&mut balanced),
        even: median(&mut even),
    }
}

/// The probe's report, a few lines.
pub fn report(c: &Cores) -> String {
    format!(
        "The engine's kick-drift of {} spheres, {} bursts of {} rounds (medians over the bursts):\n\
         \x20 one thread alone      {:6.2} ns/sphere\n\
         \x20 {} threads at once     {:6.2} (fastest) / {:.2} (slowest) ns/sphere\n\
         \x20 speed-up these cores allow: {:.3} with shares matched to their speeds, {:.3} with equal shares\n",
        c.spheres,
        c.bursts,
        c.rounds,
        c.alone_ns,
        c.threads,
        c.busy_ns[0],
        c.busy_ns[1],
        c.balanced,
        c.even
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_reports_positive_times_and_consistent_speed_ups() {
        let c = measure(2, 2, 5);
        assert_eq!((c.threads, c.spheres, c.bursts, c.rounds), (2, 8000, 2, 5));
        assert!(c.alone_ns > 0.0 && c.busy_ns[0] > 0.0);
        assert!(c.busy_ns[0] <= c.busy_ns[1]);
        // Matching the shares to the speeds never does worse than equal ones.
        assert!(c.balanced >= c.even * (1.0 - 1e-12), "{c:?}");
        assert!(report(&c).contains("ns/sphere"));
    }
}
