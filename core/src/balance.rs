//! Moving the members' blocks of a step's job towards the faster members.
//!
//! [`Team::run_cycles`](crate::team::Team::run_cycles) gives each member a
//! contiguous block of chunks: it drifts their particles and runs their rows
//! of the pair loop, and every member waits for the slowest at the two
//! barriers of each step. Halves of equal work are not halves of equal time
//! on a shared machine: here one core often ran 20-50 % slower than the
//! other for seconds at a time (in the benchmark at N = 8000 one member
//! worked 82.7 us per step and the other 104).
//!
//! So after each job of [`MIN_ROUNDS`] rounds or more, the team compares how
//! long the members waited at the barriers: on each side of a bound between
//! two blocks, the member that waited longer was faster. When the difference
//! per round, smoothed over jobs, exceeds [`LEAN`] times one chunk's work
//! (a move shifts two chunks' worth of difference, so a smaller step would
//! swing back and forth), the bound moves one chunk towards the slower
//! member. A move never empties a block.
//!
//! Which member runs a chunk changes nothing in the results: each chunk's
//! sums and the order in which its reactions reach other chunks' particles
//! are fixed by the chunks alone, so the bits are those of one thread
//! whatever the bounds.

use std::ops::Range;

/// Fewest rounds in a job for its waits to count.
pub const MIN_ROUNDS: usize = 8;

/// How many chunks' work the smoothed difference in waits per round must
/// exceed before a bound moves.
pub const LEAN: f64 = 1.5;

/// The bounds between the members' blocks of chunks, and what moves them.
#[derive(Debug, Default)]
pub struct Balance {
    /// Member `r` takes chunks `bounds[r]..bounds[r + 1]` (none yet: the
    /// blocks are the even ones).
    bounds: Vec<usize>,
    /// For each bound, how much longer per round the member below it waited
    /// than the one above (seconds), smoothed over jobs.
    lean: Vec<f64>,
}

/// What a job of [`Team::run_cycles`](crate::team::Team::run_cycles) tells
/// the balance.
#[derive(Debug)]
pub struct Job<'a> {
    /// Each member's block of chunks in the job, in rank order.
    pub blocks: &'a [Range<usize>],
    /// Each member's seconds at the barriers.
    pub waited: &'a [f64],
    /// Seconds the job took.
    pub elapsed: f64,
    /// Rounds it ran.
    pub rounds: usize,
}

impl Balance {
    /// Member `rank`'s block of `chunks` chunks, or `None` while the bounds
    /// are not for this many chunks and members (the caller then takes the
    /// even blocks).
    pub fn block(&self, rank: usize, members: usize, chunks: usize) -> Option<Range<usize>> {
        (self.bounds.last() == Some(&chunks) && self.bounds.len() == members + 1)
            .then(|| self.bounds[rank]..self.bounds[rank + 1])
    }

    /// Bounds set by hand (tests of what the blocks change).
    #[cfg(test)]
    pub fn with_bounds(bounds: Vec<usize>) -> Self {
        Self {
            lean: vec![0.0; bounds.len()],
            bounds,
        }
    }

    /// Learn from a job; moves at most one chunk across each bound.
    pub fn learn(&mut self, job: &Job<'_>) {
        let m = job.blocks.len();
        let chunks = job.blocks.last().map_or(0, |b| b.end);
        if job.rounds < MIN_ROUNDS || m < 2 || chunks == 0 {
            return;
        }
        if self.block(0, m, chunks).is_none() {
            self.bounds = job.blocks.iter().map(|b| b.start).chain([chunks]).collect();
            self.lean = vec![0.0; m + 1];
        }
        let rounds = job.rounds as f64;
        let work: f64 = job.waited.iter().map(|w| job.elapsed - w).sum();
        let per_chunk = work / rounds / chunks as f64;
        for b in 1..m {
            let lean = &mut self.lean[b];
            *lean = 0.5 * *lean + 0.5 * (job.waited[b - 1] - job.waited[b]) / rounds;
            let (below, above) = (self.bounds[b - 1], self.bounds[b + 1]);
            let at = &mut self.bounds[b];
            let moved = if *lean > LEAN * per_chunk && *at + 1 < above {
                *at += 1;
                true
            } else if *lean < -LEAN * per_chunk && *at > below + 1 {
                *at -= 1;
                true
            } else {
                false
            };
            if moved {
                *lean = 0.0;
                tracing::debug!(bounds = ?self.bounds, "team blocks moved");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A job of `rounds` rounds over these blocks, 1 ms long, with these
    /// waits per round.
    fn job(balance: &mut Balance, blocks: &[Range<usize>], per_round: &[f64], rounds: usize) {
        let waited: Vec<f64> = per_round.iter().map(|w| w * rounds as f64).collect();
        balance.learn(&Job {
            blocks,
            waited: &waited,
            elapsed: 1e-3,
            rounds,
        });
    }

    /// The blocks the balance hands out now.
    fn blocks(b: &Balance, members: usize, chunks: usize) -> Vec<Range<usize>> {
        (0..members)
            .map(|r| b.block(r, members, chunks).expect("bounds set"))
            .collect()
    }

    #[test]
    fn a_bound_moves_towards_the_member_that_waits_less_and_stops_at_one_chunk() {
        let mut b = Balance::default();
        let even = [0..4, 4..8];
        // Jobs of 1 ms and 10 rounds over 8 chunks; member 0 waits 50 us per
        // round: the work is 1.5 ms, 18.75 us per chunk and round, and the
        // smoothed lean, 25 us after one job and 37.5 after two, passes 1.5
        // chunks (28.1 us) at the second.
        job(&mut b, &even, &[50e-6, 0.0], 10);
        assert_eq!(blocks(&b, 2, 8), even, "one job is not enough");
        job(&mut b, &even, &[50e-6, 0.0], 10);
        assert_eq!(blocks(&b, 2, 8), [0..5, 5..8]);
        for _ in 0..20 {
            let now = blocks(&b, 2, 8);
            job(&mut b, &now, &[50e-6, 0.0], 10);
        }
        assert_eq!(blocks(&b, 2, 8), [0..7, 7..8], "the helper keeps a chunk");
        for _ in 0..40 {
            let now = blocks(&b, 2, 8);
            job(&mut b, &now, &[0.0, 50e-6], 10);
        }
        assert_eq!(blocks(&b, 2, 8), [0..1, 1..8], "the caller keeps a chunk");
    }

    #[test]
    fn short_jobs_small_leans_and_alternating_ones_move_nothing() {
        let even = [0..4, 4..8];
        let mut b = Balance::default();
        for _ in 0..10 {
            job(&mut b, &even, &[1e-3, 0.0], MIN_ROUNDS - 1);
        }
        assert_eq!(b.block(0, 2, 8), None, "short jobs leave the even blocks");
        // 30 us per round, steadily: under 1.5 chunks (31.9 us).
        for _ in 0..50 {
            job(&mut b, &even, &[30e-6, 0.0], 10);
        }
        assert_eq!(blocks(&b, 2, 8), even);
        // 50 us, which moves a bound when steady (above), but changing sides
        // from job to job: the smoothed lean stays within +-25 us.
        let mut b = Balance::default();
        for k in 0..50 {
            let waits = if k % 2 == 0 {
                [50e-6, 0.0]
            } else {
                [0.0, 50e-6]
            };
            job(&mut b, &even, &waits, 10);
        }
        assert_eq!(blocks(&b, 2, 8), even);
    }

    #[test]
    fn each_bound_follows_its_own_two_members() {
        let mut b = Balance::default();
        // Member 1 is slow: 1.4 ms of work, 15.6 us per chunk and round,
        // leans of +-40 us on its two bounds. Both move in on it.
        job(&mut b, &[0..3, 3..6, 6..9], &[80e-6, 0.0, 80e-6], 10);
        assert_eq!(blocks(&b, 3, 9), [0..4, 4..5, 5..9]);
        // Other chunk counts or team sizes start from the even blocks again.
        assert_eq!(b.block(0, 3, 10), None);
        assert_eq!(b.block(0, 2, 9), None);
    }
}
