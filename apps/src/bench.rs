//! `shearcell bench`: particle-steps per second of the benchmark scene, with
//! the time split by phase and by thread ([`member_table`]: what the calling
//! thread did alone, and each thread's work and waits in the parallel
//! passes) and the peak memory.
//!
//! The scene (issue 6 and `bench/lammps/`): frictionless spheres, sigma = 1,
//! m = 1, on a simple cubic lattice at solids fraction nu, latching spring
//! with binary contact time t_c = 0.005 and e = 0.8 (so
//! `K1 = m* (pi (1 + e) / (2 t_c))^2`), dt = t_c / 50, shear rate 1. It is
//! warmed up untimed, then timed with the default observers sampling every
//! 100 steps.
//!
//! [`measure_paired`] (`--paired`) times one thread against many in turns
//! from one state in one process instead, so that both see the host alike,
//! and against as many one-thread copies stepping at once: what the cores
//! allow.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use shearcell_core::DVec3;
use shearcell_core::config::Scene;
use shearcell_core::forces::PARALLEL_MIN;
use shearcell_core::prepare::{Prepared, prepare};
use shearcell_core::run::{Hooks, Resume, run_from};
use shearcell_core::team::{MemberTime, SPIN};
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::time::Instant;

/// Binary contact time of the benchmark scene.
pub const CONTACT_TIME: f64 = 0.005;
/// Restitution of the benchmark scene.
pub const RESTITUTION: f64 = 0.8;
/// Untimed steps before timing: strain 2 at dt = 1e-4, as the LAMMPS side
/// (`bench/lammps/run.sh`), so that the lattice has melted and the contact
/// count has settled.
pub const WARMUP_STEPS: u64 = 20_000;
/// Particle-steps timed per record (steps = this / N, at least 1000).
pub const TIMED_PARTICLE_STEPS: f64 = 1.5e8;

/// One configuration to measure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Particles.
    pub n: usize,
    /// Solids fraction.
    pub nu: f64,
    /// Threads.
    pub threads: usize,
    /// Neighbour skin in diameters (`None`: the scene default).
    pub skin: Option<f64>,
    /// Inner-list skin in diameters (`None`: the scene default).
    pub inner_skin: Option<f64>,
    /// Coulomb friction coefficient: the scene with friction and rotations
    /// (`latching_friction`, `kt = (2/7) k1`); `None`: frictionless.
    pub mu: Option<f64>,
}

/// One measurement.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    /// Particles.
    pub n: usize,
    /// Solids fraction.
    pub nu: f64,
    /// Threads.
    pub threads: usize,
    /// Neighbour skin in diameters.
    pub skin: f64,
    /// Inner-list skin in diameters.
    #[serde(default)]
    pub inner_skin: f64,
    /// Coulomb friction coefficient (absent: frictionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    /// Timed steps.
    pub steps: u64,
    /// Particle-steps per wall-clock second over the timed steps.
    pub particle_steps_per_second: f64,
    /// Peak resident memory of the process, bytes.
    pub peak_rss_bytes: u64,
    /// Bytes held by particle columns, neighbour list and history.
    pub engine_bytes: u64,
    /// Seconds by phase.
    pub seconds: Phases,
    /// Where each thread's time in the parallel passes went, the calling
    /// thread first.
    #[serde(default)]
    pub members: Vec<MemberTime>,
    /// Neighbour-list builds over the timed steps: from the grid, and of
    /// the inner list (each grid build included).
    #[serde(default)]
    pub list_builds: (u64, u64),
}

/// Seconds by phase of the timed steps.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct Phases {
    /// Neighbour-list rebuilds.
    pub neighbour: f64,
    /// Pair loop.
    pub forces: f64,
    /// Kicks, drifts, wraps.
    pub integration: f64,
    /// Observers and run-loop bookkeeping.
    pub observers: f64,
}

/// The benchmark scene of `c` as TOML.
pub fn scene_toml(c: &Config) -> String {
    let Config {
        n,
        nu,
        skin,
        inner_skin,
        mu,
        ..
    } = *c;
    let m_star = 0.5;
    let k1 = m_star * (std::f64::consts::PI * (1.0 + RESTITUTION) / (2.0 * CONTACT_TIME)).powi(2);
    let law = match mu {
        None => "type = \"latching_spring\"".to_string(),
        Some(mu) => format!("type = \"latching_friction\"\nmu = {mu:?}"),
    };
    format!(
        r#"name = "bench-{n}-{nu}"
seed = 7
[system]
particles = {n}
solids_fraction = {nu}
[law]
{law}
k1 = {k1:e}
e = {RESTITUTION}
[initial]
type = "lattice"
kind = "sc"
[run]
steps_per_contact = 50
warmup_time = 0.0
production_time = 1.0
sample_every = 100
{}{}"#,
        skin.map_or(String::new(), |s| format!("skin = {s}\n")),
        inner_skin.map_or(String::new(), |s| format!("inner_skin = {s}\n"))
    )
}

/// Measure one configuration with as many threads as the current rayon pool has.
pub fn measure(c: Config) -> Result<Record> {
    let Config { n, nu, threads, .. } = c;
    let mut p = prepared(&c)?;
    warm_up(&mut p);
    let (skin, inner_skin) = (p.scene.run.skin, p.scene.run.inner_skin());
    let steps = ((TIMED_PARTICLE_STEPS / n as f64) as u64).max(1000);
    p.sim.set_profiling(true);
    let builds_before = p.sim.list_builds();
    let wall = timed(&mut p, steps)?;
    let ph = p.sim.phase_seconds();
    let builds = p.sim.list_builds();
    Ok(Record {
        n,
        nu,
        threads,
        skin,
        inner_skin,
        mu: c.mu,
        steps,
        particle_steps_per_second: rate(n, steps, wall),
        peak_rss_bytes: peak_rss_bytes().unwrap_or(0),
        engine_bytes: p.sim.heap_bytes() as u64,
        seconds: Phases {
            neighbour: ph.neighbour,
            forces: ph.forces,
            integration: ph.integration,
            observers: (wall - ph.neighbour - ph.forces - ph.integration).max(0.0),
        },
        members: p.sim.member_seconds(),
        list_builds: (builds.0 - builds_before.0, builds.1 - builds_before.1),
    })
}

/// The benchmark scene of `c` prepared on a team of the current rayon
/// pool's thread count.
fn prepared(c: &Config) -> Result<Prepared> {
    let scene = Scene::from_toml(&scene_toml(c))?;
    Ok(prepare(scene)?)
}

/// The untimed warm-up steps.
fn warm_up(p: &mut Prepared) {
    for _ in 0..WARMUP_STEPS {
        p.sim.step(false);
    }
}

/// Wall-clock seconds of `steps` more steps of `p`, observers sampling as in
/// a production run.
fn timed(p: &mut Prepared, steps: u64) -> Result<f64> {
    p.plan.warmup_steps = 0;
    p.plan.production_steps = steps;
    let start = Instant::now();
    let hooks = Hooks {
        progress: &mut |_| {},
        checkpoint_every: None,
        on_checkpoint: &mut |_| {},
        interrupt: None,
    };
    let outcome = run_from(p, Resume::default(), hooks);
    let wall = start.elapsed().as_secs_f64();
    if let Some(a) = outcome.aborted {
        bail!("benchmark scene stopped: {a}");
    }
    Ok(wall)
}

/// Rounds of a paired measurement by default.
pub const PAIRED_ROUNDS: usize = 30;

/// Particle-steps per burst of a paired measurement, before rounding to
/// whole samples (multiples of 100 steps, at least 100: 500 steps at
/// N = 8000, about 0.06 s of one thread at nu 0.5; 100 steps, 6.4e6
/// particle-steps, at 64000).
const BURST_PARTICLE_STEPS: f64 = 4e6;

/// One thread against many on the same state, timed in turns: the speed-up
/// as the host stood during each round, not across minutes of its drift.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Paired {
    /// Particles.
    pub n: usize,
    /// Solids fraction.
    pub nu: f64,
    /// Threads of the many-thread bursts.
    pub threads: usize,
    /// Neighbour skin in diameters.
    pub skin: f64,
    /// Inner-list skin in diameters.
    pub inner_skin: f64,
    /// Rounds: one burst of each kind (one thread, `threads` threads,
    /// `threads` one-thread copies at once).
    pub rounds: usize,
    /// Timed steps per burst.
    pub steps_per_burst: u64,
    /// Median particle-steps per second of the one-thread bursts.
    pub one_thread: f64,
    /// Median particle-steps per second of the many-thread bursts.
    pub many_threads: f64,
    /// The rounds' speed-ups (many over one): lower quartile, median, upper
    /// quartile.
    pub speedup: [f64; 3],
    /// The rounds' gains of `threads` one-thread copies of the run stepping
    /// at once, each on a thread of its own, over the one-thread burst: the
    /// sum of their rates over its rate. What the host's cores allow this
    /// workload when the threads share no data and wait for nothing (but a
    /// common start). Quartiles.
    pub copies: [f64; 3],
    /// The rounds' speed-ups over those gains: how much of what the cores
    /// allowed in a round the team got. Quartiles.
    pub of_copies: [f64; 3],
    /// Whether the one-thread run, the many-thread run and the copies all
    /// ended at the same step with the same positions and velocities, bit for
    /// bit (they start from one state and take the same steps).
    pub same_state: bool,
}

/// `c.threads` threads against one on the benchmark scene of `c`
/// (N >= [`PARALLEL_MIN`], below which both would run on one thread).
///
/// The one-thread and the many-thread runs start from one warmed-up state
/// (warmed on `c.threads`), then take turns at bursts, the order reversed
/// every round. Each burst starts
/// after a rest longer than the helpers' spin, so that every burst finds
/// the helpers parked, and with one untimed step: a parked helper takes
/// 1.7-2 ms to wake on this kind of machine (measured: a job of nothing
/// after 20 ms idle). Then come the timed steps, observers sampling as in
/// [`measure`] (without its phase clocks). Each round has a third burst:
/// `c.threads` one-thread copies of the run from the same state, stepping
/// at once, whose summed rates over the one-thread burst's
/// say what the cores allowed in that round. Peak memory is not measured:
/// all the copies live in this process.
pub fn measure_paired(c: Config, rounds: usize) -> Result<Paired> {
    if c.n < PARALLEL_MIN {
        bail!(
            "bench --paired needs N >= {PARALLEL_MIN} (below, every team is one thread): N = {}",
            c.n
        );
    }
    let on = |threads: usize| -> Result<Prepared> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        pool.install(|| prepared(&Config { threads, ..c }))
    };
    let (mut many, mut one) = (on(c.threads)?, on(1)?);
    let mut copies = (0..c.threads).map(|_| on(1)).collect::<Result<Vec<_>>>()?;
    let teams = (
        one.sim.member_seconds().len(),
        many.sim.member_seconds().len(),
    );
    if teams != (1, c.threads) {
        bail!(
            "bench --paired: teams of {teams:?} threads, not (1, {})",
            c.threads
        );
    }
    warm_up(&mut many);
    let state = many.sim.save_state();
    for p in [&mut one, &mut many].into_iter().chain(&mut copies) {
        p.sim
            .restore_state(state.clone())
            .map_err(anyhow::Error::msg)?;
    }
    let steps = (((BURST_PARTICLE_STEPS / c.n as f64) / 100.0).round() as u64).max(1) * 100;
    let burst = |p: &mut Prepared| {
        std::thread::sleep(2 * SPIN);
        timed(p, 1)?;
        timed(p, steps)
    };
    let (mut rates_one, mut rates_many, mut speedup) = (Vec::new(), Vec::new(), Vec::new());
    let (mut copies_gain, mut of_copies) = (Vec::new(), Vec::new());
    for round in 0..rounds {
        let (t_one, t_many, t_copies) = if round % 2 == 0 {
            let t = burst(&mut one)?;
            let m = burst(&mut many)?;
            (t, m, at_once(&mut copies, steps)?)
        } else {
            let a = at_once(&mut copies, steps)?;
            let m = burst(&mut many)?;
            (burst(&mut one)?, m, a)
        };
        rates_one.push(rate(c.n, steps, t_one));
        rates_many.push(rate(c.n, steps, t_many));
        speedup.push(t_one / t_many);
        let gain: f64 = t_copies.iter().map(|t| t_one / t).sum();
        copies_gain.push(gain);
        of_copies.push(t_one / t_many / gain);
    }
    let quartiles = |v: &mut [f64]| [0.25, 0.5, 0.75].map(|q| quantile(v, q));
    let bits = |p: &Prepared| {
        let w = p.sim.world();
        let of = |v: &[DVec3]| -> Vec<[u64; 3]> {
            v.iter().map(|x| x.to_array().map(f64::to_bits)).collect()
        };
        (w.step, of(&w.particles.position), of(&w.particles.velocity))
    };
    let state = bits(&one);
    Ok(Paired {
        n: c.n,
        nu: c.nu,
        threads: c.threads,
        skin: many.scene.run.skin,
        inner_skin: many.scene.run.inner_skin(),
        rounds,
        steps_per_burst: steps,
        one_thread: quantile(&mut rates_one, 0.5),
        many_threads: quantile(&mut rates_many, 0.5),
        speedup: quartiles(&mut speedup),
        copies: quartiles(&mut copies_gain),
        of_copies: quartiles(&mut of_copies),
        same_state: std::iter::once(&many)
            .chain(&copies)
            .all(|p| bits(p) == state),
    })
}

/// Each of `copies` stepping `steps` steps on a thread of its own, all at
/// once (after one untimed step each, as [`measure_paired`]'s bursts, and a
/// common start barrier): their seconds. The copy that finishes last steps
/// its last stretch alone, which flatters the gain a little when their
/// speeds differ.
fn at_once(copies: &mut [Prepared], steps: u64) -> Result<Vec<f64>> {
    std::thread::sleep(2 * SPIN);
    let start = std::sync::Barrier::new(copies.len());
    std::thread::scope(|scope| {
        let threads: Vec<_> = copies
            .iter_mut()
            .map(|p| {
                let start = &start;
                scope.spawn(move || {
                    // Every copy reaches the barrier, also one that failed
                    // or panicked.
                    let first = catch_unwind(AssertUnwindSafe(|| timed(p, 1)));
                    start.wait();
                    first.unwrap_or_else(|e| resume_unwind(e))?;
                    timed(p, steps)
                })
            })
            .collect();
        threads
            .into_iter()
            .map(|t| t.join().expect("a copy's thread panicked"))
            .collect()
    })
}

/// Particle-steps per second of `steps` steps of `n` particles in `seconds`.
fn rate(n: usize, steps: u64, seconds: f64) -> f64 {
    steps as f64 * n as f64 / seconds
}

/// The `q` quantile of `v`, interpolated linearly between the two nearest
/// of the sorted values (NaN when empty).
pub(crate) fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let at = (v.len() - 1) as f64 * q;
    let (low, high) = (at.floor() as usize, at.ceil() as usize);
    v[low] + (v[high] - v[low]) * (at - low as f64)
}

/// The header of the paired measurements' table.
pub fn paired_header() -> String {
    format!(
        "{:>7} {:>5} {:>7} {:>5} {:>5} {:>6} {:>6} {:>14} {:>14}   speed-up: median [quartiles]; \
         T copies at once: gain; speed-up / gain; same state",
        "N", "nu", "threads", "skin", "inner", "rounds", "steps", "1-thr p-s/s", "T-thr p-s/s"
    )
}

/// One row of the paired measurements' table.
pub fn paired_row(p: &Paired) -> String {
    let spread = |[low, mid, high]: [f64; 3]| format!("{mid:.3} [{low:.3}, {high:.3}]");
    format!(
        "{:>7} {:>5} {:>7} {:>5} {:>5} {:>6} {:>6} {:>14.4e} {:>14.4e}   {}; {}; {}; {}",
        p.n,
        p.nu,
        p.threads,
        p.skin,
        p.inner_skin,
        p.rounds,
        p.steps_per_burst,
        p.one_thread,
        p.many_threads,
        spread(p.speedup),
        spread(p.copies),
        spread(p.of_copies),
        if p.same_state { "yes" } else { "NO" }
    )
}

/// Peak resident set size of this process (Linux `VmHWM`).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Run every configuration, each in a child process of its own so that its
/// peak memory is its own.
pub fn measure_all(configs: &[Config]) -> Result<Vec<Record>> {
    let exe = std::env::current_exe().context("finding the shearcell executable")?;
    let mut records = Vec::new();
    for c in configs {
        let Config { n, nu, threads, .. } = *c;
        let tmp = std::env::temp_dir().join(format!(
            "shearcell-bench-{}-{n}-{nu}-{threads}.json",
            std::process::id()
        ));
        let mut child = std::process::Command::new(&exe);
        child
            .args(["bench", "--n", &n.to_string(), "--nu", &nu.to_string()])
            .args(["--threads", &threads.to_string(), "--json"])
            .arg(&tmp);
        if let Some(s) = c.skin {
            child.args(["--skin", &s.to_string()]);
        }
        if let Some(s) = c.inner_skin {
            child.args(["--inner-skin", &s.to_string()]);
        }
        if let Some(mu) = c.mu {
            child.args(["--mu", &mu.to_string()]);
        }
        // Its table would repeat the one printed here at the end.
        child.stdout(std::process::Stdio::null());
        let status = child.status().context("running a benchmark child")?;
        if !status.success() {
            bail!("benchmark {c:?} failed");
        }
        let text = std::fs::read_to_string(&tmp)?;
        let _ = std::fs::remove_file(&tmp);
        let mut file: BenchFile = serde_json::from_str(&text)?;
        let r = file.records.pop().context("empty benchmark record")?;
        eprintln!("{}", row(&r));
        records.push(r);
    }
    Ok(records)
}

/// The JSON written by `--json`.
#[derive(Default, Serialize, Deserialize)]
pub struct BenchFile {
    /// One record per (N, nu, threads).
    pub records: Vec<Record>,
    /// With `--paired`: one per (N, nu, threads > 1).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub paired: Vec<Paired>,
    /// With `--cores`: the cores' speeds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cores: Option<crate::cores::Cores>,
}

/// Table header.
pub fn header() -> String {
    format!(
        "{:>7} {:>5} {:>7} {:>5} {:>5} {:>8} {:>6} {:>6} {:>14} {:>9} {:>9} {:>9} {:>9} {:>11}",
        "N",
        "nu",
        "threads",
        "skin",
        "inner",
        "steps",
        "grid",
        "builds",
        "part-steps/s",
        "neigh s",
        "forces s",
        "integ s",
        "obs s",
        "RSS B/part"
    )
}

/// One table row.
pub fn row(r: &Record) -> String {
    format!(
        "{:>7} {:>5} {:>7} {:>5} {:>5} {:>8} {:>6} {:>6} {:>14.4e} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>11.0}",
        r.n,
        r.nu,
        r.threads,
        r.skin,
        r.inner_skin,
        r.steps,
        r.list_builds.0,
        r.list_builds.1,
        r.particle_steps_per_second,
        r.seconds.neighbour,
        r.seconds.forces,
        r.seconds.integration,
        r.seconds.observers,
        r.peak_rss_bytes as f64 / r.n as f64
    )
}

/// Where each thread's time went, in microseconds per step: the calling
/// thread alone (outside the parallel passes: the helpers idle), then per
/// member its work and its waits inside the passes (at the barriers between
/// phases; the caller also for the helpers to finish), and of those waits the
/// ones at the barrier after the drifts and after the pair loops.
pub fn member_table(records: &[Record]) -> String {
    let mut out = format!(
        "{:>7} {:>5} {:>7} {:>12}   per member: working / waiting [after drift, after pairs] \
         (us per step)\n",
        "N", "nu", "threads", "alone us"
    );
    for r in records {
        let per_step = 1e6 / r.steps as f64;
        let wall = r.steps as f64 * r.n as f64 / r.particle_steps_per_second;
        let in_passes = r.members.first().map_or(0.0, |c| c.working + c.waiting);
        out += &format!(
            "{:>7} {:>5} {:>7} {:>12.2}  ",
            r.n,
            r.nu,
            r.threads,
            (wall - in_passes).max(0.0) * per_step
        );
        for m in &r.members {
            let [drift, pairs, tail] = m.at_barriers.map(|s| s * per_step);
            out += &format!(
                " {:>8.2} / {:<6.2} [{drift:.2}, {:.2}]",
                m.working * per_step,
                m.waiting * per_step,
                pairs + tail
            );
        }
        out += "\n";
    }
    out
}

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn quantiles_interpolate_between_the_sorted_values() {
        let mut v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&mut v, 0.5), 2.5);
        assert_eq!(quantile(&mut v, 0.0), 1.0);
        assert_eq!(quantile(&mut v, 1.0), 4.0);
        assert_eq!(quantile(&mut v, 0.25), 1.75);
        assert_eq!(quantile(&mut [7.0], 0.75), 7.0);
        assert!(quantile(&mut [], 0.5).is_nan());
    }
}
