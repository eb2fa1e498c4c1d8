//! A fixed team of threads for the short parallel passes of a step.
//!
//! A step of a few thousand spheres has two or three parallel passes of 5 to
//! 30 microseconds each, with short serial stretches between them. A thread
//! pool whose idle threads go to sleep within microseconds pays a wake-up
//! (tens of microseconds on a virtual machine) for nearly every pass. The team
//! keeps its helper threads spinning for a while after each pass
//! ([`SPIN`]), and only then parks them, so that a run's passes find them
//! awake and an idle team costs nothing.
//!
//! Work is handed out in fixed contiguous blocks: with `m` members, item `k`
//! of `n` goes to member `k * m / n`, the caller being member 0 ([`block`]; the
//! step's job, whose chunks of rows may end in a short one, splits by rows
//! instead: [`block_of_rows`]; the kicks and list builds of [`Team::map`] go by
//! items, so a chunk on a block's edge may change member there). So the same
//! member touches the same particles pass after pass (their data stay in its
//! cache), and the results, returned in item order, do not depend on the
//! number of members.
//!
//! Timed ([`Team::set_timed`], as `shearcell bench` does), each member counts
//! its work and its waits in the jobs ([`Team::member_times`]): the figures
//! that show what a second thread costs and gains.
//!
//! One of two modules with `unsafe` code (the workspace denies it elsewhere;
//! the other is [`prefetch`](crate::prefetch)): a
//! job borrows the caller's data, so its lifetime is erased while the helpers
//! run it, and [`Team::run`] waits for all of them before it returns.
#![allow(unsafe_code)]

use crate::forces::PARALLEL_MIN;
use std::cell::UnsafeCell;
use std::ops::Range;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle helper spins before it parks.
pub const SPIN: Duration = Duration::from_millis(2);

/// A job as the helpers see it: its lifetime is erased, and [`Team::run`]
/// does not return before every helper is done with it.
type Job = *const (dyn Fn(usize) + Sync);

/// What the caller and the helpers share.
struct Shared {
    /// The current job, written by the caller before `generation` moves on.
    job: UnsafeCell<Option<Job>>,
    /// Bumped once per job; a helper runs a job when it sees a new value.
    generation: AtomicU64,
    /// Helpers still running the current job.
    remaining: AtomicUsize,
    /// A helper's part of the current job panicked.
    panicked: AtomicBool,
    /// The team is being dropped.
    stop: AtomicBool,
    /// Helpers parked (or about to park) on `wake`.
    sleepers: AtomicUsize,
    lock: Mutex<()>,
    wake: Condvar,
    /// Whether the members time their jobs ([`Team::set_timed`]).
    timed: AtomicBool,
    /// One per member.
    clocks: Box<[Clock]>,
}

/// A member's time counters, in nanoseconds, on cache lines of their own
/// (each member adds only to its own).
#[derive(Default)]
#[repr(align(128))]
struct Clock {
    /// Inside jobs: work and barriers.
    in_jobs: AtomicU64,
    /// At the barriers between a job's phases.
    at_barriers: AtomicU64,
    /// The caller, waiting for the helpers to finish a job.
    for_helpers: AtomicU64,
}

impl Clock {
    fn add(counter: &AtomicU64, since: Instant) {
        counter.fetch_add(since.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }
}

/// Where one member's time in the team's jobs went, since timing started
/// ([`Team::set_timed`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MemberTime {
    /// Seconds of work in the jobs (for the caller, with handing each job
    /// out: publishing it, waking parked helpers).
    pub working: f64,
    /// Seconds waiting inside jobs: at the barriers between phases, and (the
    /// caller) for the helpers to finish.
    pub waiting: f64,
}

impl Shared {
    /// [`Team::run`] with `helpers` helper threads; the caller holds the
    /// team mutably, so there is one job at a time.
    fn run(&self, helpers: usize, job: &(dyn Fn(usize) + Sync)) {
        if helpers == 0 {
            self.solo_job(|| job(0));
            return;
        }
        let started = self.clock_start();
        // SAFETY: only the lifetime is changed; the helpers stop using the
        // pointer before `remaining` reaches zero, and this function does not
        // return (or unwind) before that.
        let erased: Job = unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), Job>(job) };
        // SAFETY: no helper reads `job` now: the last job's `remaining` was 0.
        unsafe { *self.job.get() = Some(erased) };
        self.remaining.store(helpers, Ordering::Relaxed);
        self.generation.fetch_add(1, Ordering::SeqCst);
        if self.sleepers.load(Ordering::SeqCst) > 0 {
            let _held = lock(&self.lock);
            self.wake.notify_all();
        }
        let mine = catch_unwind(AssertUnwindSafe(|| job(0)));
        let done = started.map(|t| {
            Clock::add(&self.clocks[0].in_jobs, t);
            Instant::now()
        });
        wait_until(|| self.remaining.load(Ordering::Acquire) == 0);
        if let Some(t) = done {
            Clock::add(&self.clocks[0].for_helpers, t);
        }
        // Cleared whatever happened here, so that the next job starts clean.
        let helper_failed = self.panicked.swap(false, Ordering::AcqRel);
        if let Err(p) = mine {
            resume_unwind(p);
        }
        if helper_failed {
            panic!("a team thread panicked (message above)");
        }
    }

    /// When timed, the instant from which a stretch of time is counted.
    fn clock_start(&self) -> Option<Instant> {
        self.timed.load(Ordering::Relaxed).then(Instant::now)
    }

    /// `work()` as a job of the caller alone (a team without helpers),
    /// timed as its work when the team is timed.
    fn solo_job<R>(&self, work: impl FnOnce() -> R) -> R {
        let start = self.clock_start();
        let result = work();
        if let Some(t) = start {
            Clock::add(&self.clocks[0].in_jobs, t);
        }
        result
    }
}

// SAFETY: `job` is written only by the caller of `run` while no helper reads
// it (all have finished the previous job, `remaining == 0`), and read by
// helpers only after they observe the new `generation` (release/acquire).
unsafe impl Sync for Shared {}
// SAFETY: the job pointer is only dereferenced under the protocol above.
unsafe impl Send for Shared {}

/// A team of `members` threads: the caller and `members - 1` helpers.
pub struct Team {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Team({} members)", self.members())
    }
}

impl Team {
    /// A team of `members` threads (at least one: the caller).
    pub fn new(members: usize) -> Self {
        let shared = Arc::new(Shared {
            job: UnsafeCell::new(None),
            generation: AtomicU64::new(0),
            remaining: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            sleepers: AtomicUsize::new(0),
            lock: Mutex::new(()),
            wake: Condvar::new(),
            timed: AtomicBool::new(false),
            clocks: (0..members.max(1)).map(|_| Clock::default()).collect(),
        });
        let helpers = (1..members.max(1))
            .map(|rank| {
                let s = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("shearcell-team-{rank}"))
                    .spawn(move || helper(&s, rank))
                    .expect("spawning a team thread")
            })
            .collect();
        Self { shared, helpers }
    }

    /// The caller alone: no helper threads.
    pub fn solo() -> Self {
        Self::new(1)
    }

    /// The team for passes over `n` particles: as many members as the
    /// current rayon pool has threads (`--threads`) when there are at least
    /// [`PARALLEL_MIN`] particles, else the caller alone.
    pub fn for_particles(n: usize) -> Self {
        if n >= PARALLEL_MIN {
            Self::new(rayon::current_num_threads())
        } else {
            Self::solo()
        }
    }

    /// Number of members, the caller included.
    pub fn members(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Start or stop timing the members' jobs; either way every count
    /// starts again at zero. Timed, each member reads the clock a few times
    /// per job (some 25 ns each).
    pub fn set_timed(&mut self, on: bool) {
        let s = &*self.shared;
        for c in s.clocks.iter() {
            for counter in [&c.in_jobs, &c.at_barriers, &c.for_helpers] {
                counter.store(0, Ordering::Relaxed);
            }
        }
        s.timed.store(on, Ordering::Relaxed);
    }

    /// Each member's working and waiting time since timing started, the
    /// caller first.
    pub fn member_times(&self) -> Vec<MemberTime> {
        let seconds = |c: &AtomicU64| c.load(Ordering::Relaxed) as f64 * 1e-9;
        self.shared
            .clocks
            .iter()
            .map(|c| {
                let barriers = seconds(&c.at_barriers);
                MemberTime {
                    working: seconds(&c.in_jobs) - barriers,
                    waiting: barriers + seconds(&c.for_helpers),
                }
            })
            .collect()
    }

    /// Run `job(rank)` on every member, `rank` 0 on the calling thread, and
    /// return when all are done. A panic in any member is raised here.
    /// (`&mut`: one job at a time.)
    pub fn run(&mut self, job: &(dyn Fn(usize) + Sync)) {
        self.shared.run(self.helpers.len(), job);
    }

    /// `first(rank)` on every member, then, once every member is done with
    /// it, `then(rank)` on every member: one job with a barrier inside, for a
    /// pass whose second half reads what all members wrote in the first.
    /// If `first` panics anywhere, no member runs `then`, and the panic is
    /// raised here.
    pub fn run_in_two(&mut self, first: &(dyn Fn(usize) + Sync), then: &(dyn Fn(usize) + Sync)) {
        self.run_phases(&[
            &|rank| {
                first(rank);
                true
            },
            &|rank| {
                then(rank);
                true
            },
        ]);
    }

    /// One job in phases with a barrier between them: `phases[k](rank)` runs
    /// on every member once every member is done with phase `k - 1`. When a
    /// phase returns `false` or panics on any member, no member runs the
    /// phases after it (so members agree on where the job ends); a panic is
    /// raised here.
    pub fn run_phases(&mut self, phases: &[&(dyn Fn(usize) -> bool + Sync)]) {
        if self.helpers.is_empty() {
            // Stops at the first phase that ends the job.
            self.shared.solo_job(|| phases.iter().all(|phase| phase(0)));
            return;
        }
        let m = self.members();
        let s = &*self.shared;
        let timed = s.timed.load(Ordering::Relaxed);
        let arrived = AtomicUsize::new(0);
        // The first phase that any member ended (a member still at an
        // earlier barrier must not take a later phase's end for its own).
        let last_phase = AtomicUsize::new(usize::MAX);
        // `s.run`, not `self.run`: the job reads the clocks in `s` (one job
        // at a time still: this holds the team mutably).
        s.run(m - 1, &|rank| {
            for (k, phase) in phases.iter().enumerate() {
                let done = catch_unwind(AssertUnwindSafe(|| phase(rank)));
                if !matches!(done, Ok(true)) {
                    last_phase.fetch_min(k, Ordering::AcqRel);
                }
                if k + 1 < phases.len() {
                    // Every member arrives, also after a panic, so none waits
                    // forever.
                    let at = timed.then(Instant::now);
                    arrived.fetch_add(1, Ordering::AcqRel);
                    wait_until(|| arrived.load(Ordering::Acquire) >= m * (k + 1));
                    if let Some(t) = at {
                        Clock::add(&s.clocks[rank].at_barriers, t);
                    }
                }
                if let Err(p) = done {
                    resume_unwind(p);
                }
                if last_phase.load(Ordering::Acquire) <= k {
                    return;
                }
            }
        });
    }

    /// A job in phases over `columns` of equal length, cut into chunks of
    /// `unit` rows: in the first phase, `own(rank, mine)` gets member
    /// `rank`'s block of chunks (see [`block_of_rows`]) of every column
    /// to write; in each later phase, `after[k](rank, whole)` gets every
    /// column whole, to read (what all members wrote is there: a barrier
    /// comes between the phases). An `after` phase returning `false` ends the
    /// job as in [`run_phases`](Self::run_phases).
    ///
    /// This lends each member its own rows of columns that every member reads
    /// whole right after, within one job (a drift, then a pair loop over the
    /// moved positions), without a second job.
    pub fn run_lending<T: Send + Sync, const K: usize>(
        &mut self,
        columns: [&mut [T]; K],
        unit: usize,
        own: &(dyn Fn(usize, [&mut [T]; K]) + Sync),
        after: &[&Reader<'_, T, K>],
    ) {
        let len = columns.first().map_or(0, |c| c.len());
        assert!(
            columns.iter().all(|c| c.len() == len),
            "lent columns differ in length"
        );
        assert!(unit > 0, "lent rows come in chunks of at least one");
        if self.helpers.is_empty() {
            // The caller alone: nothing to lend.
            let mut columns = columns;
            self.shared.solo_job(|| {
                own(0, columns.each_mut().map(|c| &mut **c));
                let whole = columns.each_ref().map(|c| &**c);
                after.iter().all(|phase| phase(0, whole))
            });
            return;
        }
        let m = self.members();
        let lent = Lent {
            start: columns.map(|c| c.as_mut_ptr()),
            len,
        };
        let lent = &lent;
        let first = |rank: usize| {
            let b = block_of_rows(rank, m, len, unit);
            let rows = (b.start * unit).min(len)..(b.end * unit).min(len);
            // SAFETY: the rows of different members are disjoint (their
            // blocks are) and within the columns, which `lent` borrows
            // mutably for this call; no whole view exists in this phase, and
            // the slices cannot outlive the call of `own`.
            own(
                rank,
                lent.start.map(|p| unsafe {
                    std::slice::from_raw_parts_mut(p.add(rows.start), rows.len())
                }),
            );
            true
        };
        let later: Vec<_> = after
            .iter()
            .map(|phase| {
                move |rank: usize| {
                    // SAFETY: every member is past the first phase (the
                    // barrier of `run_phases`), so no mutable view exists;
                    // the slices cannot outlive the call of `phase`.
                    phase(
                        rank,
                        lent.start.map(|p| unsafe {
                            std::slice::from_raw_parts(p.cast_const(), lent.len)
                        }),
                    )
                }
            })
            .collect();
        let mut phases: Vec<&(dyn Fn(usize) -> bool + Sync)> = vec![&first];
        phases.extend(later.iter().map(|p| p as &(dyn Fn(usize) -> bool + Sync)));
        self.run_phases(&phases);
    }

    /// `work(item)` for every item, each member taking one contiguous block
    /// (see the module notes); the results in item order.
    pub fn map<I: Send, R: Send>(&mut self, items: Vec<I>, work: impl Fn(I) -> R + Sync) -> Vec<R> {
        let m = self.members();
        if m == 1 {
            return self
                .shared
                .solo_job(|| items.into_iter().map(work).collect());
        }
        let n = items.len();
        // One slot per item, in and out: three allocations in all, whatever
        // the team's size (the items, the slots, the results).
        let slots: Vec<Mutex<Slot<I, R>>> = items
            .into_iter()
            .map(|item| Mutex::new(Slot::In(item)))
            .collect();
        self.run(&|rank| {
            for slot in &slots[block(rank, m, n)] {
                let mut slot = lock(slot);
                if let Slot::In(item) = std::mem::replace(&mut *slot, Slot::Taken) {
                    *slot = Slot::Out(work(item));
                }
            }
        });
        slots
            .into_iter()
            .map(
                |slot| match slot.into_inner().unwrap_or_else(|e| e.into_inner()) {
                    Slot::Out(r) => r,
                    _ => unreachable!("run returns after every member has done its block"),
                },
            )
            .collect()
    }
}

/// A later phase of [`Team::run_lending`]: reads the lent columns whole.
pub type Reader<'a, T, const K: usize> = dyn Fn(usize, [&[T]; K]) -> bool + Sync + 'a;

/// The columns of [`Team::run_lending`], as pointers to their first rows.
struct Lent<T, const K: usize> {
    start: [*mut T; K],
    len: usize,
}

// SAFETY: members write only their own rows, and read whole columns only
// after every member has stopped writing (see `Team::run_lending`); `T: Send`
// for the writes from other threads, `T: Sync` for the shared reads.
unsafe impl<T: Send + Sync, const K: usize> Sync for Lent<T, K> {}

/// An item of [`Team::map`] before and after its work.
enum Slot<I, R> {
    In(I),
    Taken,
    Out(R),
}

impl Drop for Team {
    fn drop(&mut self) {
        let s = &*self.shared;
        s.stop.store(true, Ordering::SeqCst);
        {
            let _held = lock(&s.lock);
            s.wake.notify_all();
        }
        for h in self.helpers.drain(..) {
            let _ = h.join();
        }
    }
}

/// Lock `m`, also after a panic elsewhere poisoned it (the data behind the
/// team's locks stay consistent: a panicking part only leaves its own item
/// unfinished, and the panic is raised to the caller anyway).
pub fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The items of `n` that member `rank` of a team of `m` takes: those with
/// `k * m / n == rank`, a contiguous block (see the module notes).
pub fn block(rank: usize, m: usize, n: usize) -> Range<usize> {
    (rank * n).div_ceil(m)..((rank + 1) * n).div_ceil(m)
}

/// The chunks of `unit` rows (the last one may be short) that member `rank`
/// of `m` takes when `len` rows are shared out: chunk `c` goes to the member
/// whose share of the rows, `[r len / m, (r + 1) len / m)`, holds the
/// chunk's middle. Contiguous blocks, as even in rows as whole chunks allow:
/// 64000 rows in chunks of 1024 go 31 + 32 (31744 and 32256 rows), where
/// [`block`] over the 63 chunks gives 32 + 31 (32768 and 31232 rows, and the
/// second member waited for the first at every barrier).
pub fn block_of_rows(rank: usize, m: usize, len: usize, unit: usize) -> Range<usize> {
    let chunks = len.div_ceil(unit);
    // The first chunk whose middle is at or past member r's share (none, for
    // r = m: every middle is below `len`).
    let first = |r: usize| {
        (0..chunks)
            .find(|&c| (2 * c * unit + unit.min(len - c * unit)) * m >= 2 * r * len)
            .unwrap_or(chunks)
    };
    first(rank)..first(rank + 1)
}

/// Spin until `done()`, yielding now and then in case the thread we wait
/// for has no core (an oversubscribed machine).
fn wait_until(done: impl Fn() -> bool) {
    let mut spins = 0u32;
    while !done() {
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(1024) {
            std::thread::yield_now();
        } else {
            std::hint::spin_loop();
        }
    }
}

/// A helper's life: wait for a new job (spinning, then parked), run its part.
fn helper(s: &Shared, rank: usize) {
    let mut seen = 0u64;
    loop {
        let mut idle_since = None;
        let mut spins = 0u32;
        loop {
            let g = s.generation.load(Ordering::Acquire);
            if g != seen {
                seen = g;
                break;
            }
            if s.stop.load(Ordering::Acquire) {
                return;
            }
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(256) {
                std::hint::spin_loop();
                continue;
            }
            let since = *idle_since.get_or_insert_with(Instant::now);
            if since.elapsed() < SPIN {
                continue;
            }
            // Park until the generation moves on (or the team stops). The
            // caller reads `sleepers` after bumping the generation, and this
            // thread checks the generation after counting itself in, so one
            // of the two sees the other.
            let mut held = lock(&s.lock);
            s.sleepers.fetch_add(1, Ordering::SeqCst);
            while s.generation.load(Ordering::SeqCst) == seen && !s.stop.load(Ordering::SeqCst) {
                held = s.wake.wait(held).unwrap_or_else(|e| e.into_inner());
            }
            s.sleepers.fetch_sub(1, Ordering::SeqCst);
            drop(held);
            idle_since = None;
        }
        // SAFETY: published before the generation this thread just saw, and
        // kept alive by `run` until `remaining` reaches zero.
        let job = unsafe { (*s.job.get()).expect("a job is published with its generation") };
        let started = s.timed.load(Ordering::Relaxed).then(Instant::now);
        // SAFETY: see above.
        let part = catch_unwind(AssertUnwindSafe(|| unsafe { (*job)(rank) }));
        if let Some(t) = started {
            Clock::add(&s.clocks[rank].in_jobs, t);
        }
        if part.is_err() {
            s.panicked.store(true, Ordering::Release);
        }
        s.remaining.fetch_sub(1, Ordering::AcqRel);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_returns_results_in_item_order_for_any_team_size() {
        for members in [1, 2, 3, 5] {
            let mut team = Team::new(members);
            for n in [0, 1, 2, 7, 64] {
                let out = team.map((0..n).collect(), |k: u64| k * k);
                assert_eq!(
                    out,
                    (0..n).map(|k| k * k).collect::<Vec<_>>(),
                    "{members} {n}"
                );
            }
        }
    }

    #[test]
    fn every_member_runs_its_part_once_per_job_even_after_parking() {
        let mut team = Team::new(3);
        let count = AtomicUsize::new(0);
        for round in 0..200 {
            if round == 100 {
                // Long enough for the helpers to park.
                std::thread::sleep(SPIN * 3);
            }
            team.run(&|rank| {
                count.fetch_add(1 + rank * 1000, Ordering::Relaxed);
            });
        }
        assert_eq!(count.load(Ordering::Relaxed), 200 * (3 + 1000 + 2000));
    }

    #[test]
    fn the_second_half_sees_what_every_member_wrote_in_the_first() {
        for members in [1, 2, 3] {
            let mut team = Team::new(members);
            for round in 0..20 {
                let written: Vec<AtomicUsize> = (0..members).map(|_| AtomicUsize::new(0)).collect();
                let seen = AtomicUsize::new(0);
                team.run_in_two(
                    &|rank| {
                        if rank == members - 1 && round % 5 == 0 {
                            // The last member late: a second half that did not
                            // wait for it would miss its value.
                            std::thread::sleep(Duration::from_millis(2));
                        }
                        written[rank].store(rank + 1, Ordering::Relaxed);
                    },
                    &|_| {
                        let all: usize = written.iter().map(|w| w.load(Ordering::Relaxed)).sum();
                        seen.fetch_add(all, Ordering::Relaxed);
                    },
                );
                let all = members * (members + 1) / 2;
                assert_eq!(
                    seen.load(Ordering::Relaxed),
                    members * all,
                    "{members} {round}"
                );
            }
        }
    }

    #[test]
    fn a_panic_in_the_first_half_skips_the_second_and_reaches_the_caller() {
        let mut team = Team::new(2);
        let second = AtomicUsize::new(0);
        let then = |_: usize| {
            second.fetch_add(1, Ordering::Relaxed);
        };
        let caught = catch_unwind(AssertUnwindSafe(|| {
            team.run_in_two(&|rank| assert!(rank != 1, "helper fails"), &then);
        }));
        assert!(caught.is_err());
        assert_eq!(second.load(Ordering::Relaxed), 0);
        team.run_in_two(&|_| {}, &then);
        assert_eq!(second.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn a_timed_team_counts_each_members_work_and_its_waits() {
        // Three phases: member `last` works 60 ms in the first, the caller
        // 30 ms in the second, `last` 30 ms in the third. So the others wait
        // 60 ms at the first barrier, all but the caller 30 ms at the second,
        // and the caller 30 ms at the end for `last` (a helper, unless the
        // caller is alone).
        let ms = |t: f64| t * 1e3;
        let sleep = |ms| std::thread::sleep(Duration::from_millis(ms));
        for members in [1, 2, 3] {
            let mut team = Team::new(members);
            let last = members - 1;
            let first = |rank: usize| {
                if rank == last {
                    sleep(60);
                }
                true
            };
            let second = |rank: usize| {
                if rank == 0 {
                    sleep(30);
                }
                true
            };
            let third = |rank: usize| {
                if rank == last {
                    sleep(30);
                }
                true
            };
            team.set_timed(true);
            team.run_phases(&[&first, &second, &third]);
            let times = team.member_times();
            assert_eq!(times.len(), members);
            for (rank, t) in times.iter().enumerate() {
                let expect = match (rank == 0, rank == last) {
                    (true, true) => (120.0, 0.0),
                    (true, false) => (30.0, 90.0),
                    (false, true) => (90.0, 30.0),
                    (false, false) => (0.0, 90.0),
                };
                // A member may start late or be held up on a busy machine by
                // some ms; any of the sleeps counted on the wrong side is 30.
                let (work, wait) = (ms(t.working), ms(t.waiting));
                assert!(
                    (work - expect.0).abs() < 12.0 && (wait - expect.1).abs() < 12.0,
                    "{members} members, rank {rank}: working {work} ms, waiting {wait} ms, \
                     expected {expect:?}"
                );
            }
            // Untimed jobs add nothing.
            team.set_timed(false);
            team.run_phases(&[&first]);
            assert!(
                team.member_times()
                    .iter()
                    .all(|t| *t == MemberTime::default())
            );
        }
    }

    #[test]
    fn phases_wait_for_the_slowest_member_and_stop_together() {
        for members in [1, 2, 3] {
            let mut team = Team::new(members);
            for round in 0..30 {
                // Each member counts the phases it ran; member 0 is late in
                // every phase of some rounds, so that the others run ahead to
                // the next barrier (and, in phase 1, end the job) before it
                // has even left the last one.
                let ran: Vec<AtomicUsize> = (0..members).map(|_| AtomicUsize::new(0)).collect();
                let step = |k: usize| {
                    let ran = &ran;
                    move |rank: usize| {
                        if rank == 0 && round % 3 == 0 {
                            std::thread::sleep(Duration::from_micros(300));
                        }
                        // Every member has finished the phases before this one.
                        assert!(ran.iter().all(|r| r.load(Ordering::Acquire) >= k));
                        ran[rank].fetch_add(1, Ordering::AcqRel);
                        // Phase 1 ends the job on the last member only.
                        !(k == 1 && rank == members - 1 && round % 2 == 0)
                    }
                };
                let (p0, p1, p2) = (step(0), step(1), step(2));
                team.run_phases(&[&p0, &p1, &p2]);
                let expect = if round % 2 == 0 { 2 } else { 3 };
                for r in &ran {
                    assert_eq!(r.load(Ordering::Relaxed), expect, "{members} {round}");
                }
            }
        }
    }

    #[test]
    fn lent_rows_written_by_each_member_are_read_whole_by_all() {
        for members in [1, 2, 3] {
            let mut team = Team::new(members);
            for n in [0, 5, 64, 1000] {
                let (mut a, mut b) = (vec![0usize; n], vec![0usize; n]);
                let sums: Vec<AtomicUsize> = (0..members).map(|_| AtomicUsize::new(0)).collect();
                let block = |rank: usize| block_of_rows(rank, members, n, 16);
                team.run_lending(
                    [&mut a, &mut b],
                    16,
                    &|rank, [a, b]| {
                        let first = block(rank).start * 16;
                        assert_eq!(a.len(), (block(rank).end * 16).min(n).saturating_sub(first));
                        for (k, (a, b)) in a.iter_mut().zip(b).enumerate() {
                            (*a, *b) = (first + k, rank);
                        }
                    },
                    &[&|rank, [a, b]| {
                        assert!(a.iter().enumerate().all(|(k, &x)| x == k));
                        assert!(
                            b.iter()
                                .enumerate()
                                .all(|(k, &r)| block(r).contains(&(k / 16)))
                        );
                        sums[rank].store(a.iter().sum(), Ordering::Relaxed);
                        true
                    }],
                );
                for s in &sums {
                    assert_eq!(s.load(Ordering::Relaxed), n * n.saturating_sub(1) / 2);
                }
            }
        }
    }

    #[test]
    fn blocks_are_contiguous_and_cover_every_item_once() {
        for members in [1, 2, 3, 5] {
            for n in [0, 1, 7, 8, 63] {
                let blocks: Vec<_> = (0..members).map(|r| block(r, members, n)).collect();
                assert_eq!(blocks[0].start, 0);
                assert_eq!(blocks[members - 1].end, n);
                for (r, b) in blocks.iter().enumerate() {
                    assert!(b.clone().all(|k| k * members / n == r), "{members} {n} {r}");
                }
                assert!(blocks.windows(2).all(|w| w[0].end == w[1].start));
            }
        }
    }

    #[test]
    fn blocks_of_rows_cover_every_chunk_once_and_split_the_rows_evenly() {
        for members in [1, 2, 3, 5] {
            for (len, unit) in [(0, 16), (5, 16), (64000, 1024), (8000, 1024), (1000, 7)] {
                let blocks: Vec<_> = (0..members)
                    .map(|r| block_of_rows(r, members, len, unit))
                    .collect();
                assert_eq!(blocks[0].start, 0);
                assert_eq!(blocks[members - 1].end, len.div_ceil(unit));
                assert!(blocks.windows(2).all(|w| w[0].end == w[1].start));
                // Each member's rows are within a chunk of its even share.
                for b in &blocks {
                    let rows = (b.end * unit).min(len) - (b.start * unit).min(len);
                    let share = len as f64 / members as f64;
                    assert!(
                        (rows as f64 - share).abs() <= unit as f64,
                        "{members} {len} {b:?}"
                    );
                }
            }
        }
        assert_eq!(block_of_rows(0, 2, 64000, 1024), 0..31);
        assert_eq!(block_of_rows(0, 2, 8000, 1024), 0..4);
    }

    #[test]
    fn a_job_that_panics_everywhere_leaves_the_team_clean_for_the_next() {
        let mut team = Team::new(2);
        let caught = catch_unwind(AssertUnwindSafe(|| {
            team.run(&|_| panic!("every member fails"));
        }));
        assert!(caught.is_err());
        let ran = AtomicUsize::new(0);
        team.run(&|_| {
            ran.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(ran.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn a_panicking_helper_is_reported_to_the_caller() {
        let mut team = Team::new(2);
        let caught = catch_unwind(AssertUnwindSafe(|| {
            team.run(&|rank| assert!(rank != 1, "helper fails"));
        }));
        assert!(caught.is_err());
        // The team still works afterwards.
        let out = team.map(vec![1, 2, 3], |k: i32| k + 1);
        assert_eq!(out, vec![2, 3, 4]);
    }
}
