//! Paired A/B bursts of one scene in one process (see `bench/ab/run.sh`).
//!
//! Usage: `shearcell-ab SCENE.toml THREADS ROUNDS`. Each build prepares the
//! scene on a team of THREADS, steps 20000 steps to warm up, then the two
//! take turns at bursts of about 4e6 particle-steps, the order swapped every
//! round; the medians and best bursts of each, and the median and quartiles
//! of the per-round speed ratios B/A, are printed.

use diagnostics_a as _;
use diagnostics_b as _;
use models_a as _;
use models_b as _;
use std::time::Instant;

/// Warm-up steps of each build before the bursts.
const WARMUP: u64 = 20_000;

/// A timer of bursts for one build: prepares the scene on a team of
/// `threads`, warms it up, and returns a closure that times `k` more steps.
macro_rules! bursts {
    ($core:ident, $toml:expr, $threads:expr) => {{
        let scene = $core::config::Scene::from_toml($toml).expect("the scene parses");
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads($threads)
            .build()
            .expect("a thread pool");
        let mut p = pool.install(|| $core::prepare::prepare(scene).expect("the scene prepares"));
        let guard = $core::run::StepGuard::default();
        let mut steps = move |k: u64| {
            let mut done = 0;
            while done < k {
                done += p.sim.steps_unobserved(k - done, &guard);
            }
        };
        steps(WARMUP);
        move |k: u64| {
            let t = Instant::now();
            steps(k);
            t.elapsed().as_secs_f64()
        }
    }};
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, scene, threads, rounds] = args.as_slice() else {
        eprintln!("usage: shearcell-ab SCENE.toml THREADS ROUNDS");
        std::process::exit(2);
    };
    let toml = std::fs::read_to_string(scene).expect("the scene file reads");
    let threads: usize = threads.parse().expect("THREADS is a number");
    let rounds: usize = rounds.parse().expect("ROUNDS is a number");
    let n = core_a::config::Scene::from_toml(&toml)
        .expect("the scene parses")
        .system
        .particles;
    let mut a = bursts!(core_a, &toml, threads);
    let mut b = bursts!(core_b, &toml, threads);
    let k = ((4e6 / n as f64) as u64).max(50);
    let (mut ta, mut tb, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..rounds {
        let (x, y) = if r % 2 == 0 {
            let x = a(k);
            (x, b(k))
        } else {
            let y = b(k);
            (a(k), y)
        };
        ta.push(x);
        tb.push(y);
        ratio.push(x / y);
    }
    for v in [&mut ta, &mut tb, &mut ratio] {
        v.sort_by(f64::total_cmp);
    }
    let at = |v: &[f64], q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let rate = |t: f64| k as f64 * n as f64 / t;
    println!(
        "N {n}, {threads} threads, {rounds} rounds of {k} steps: particle-steps/s A median {:.4e} \
         best {:.4e}, B median {:.4e} best {:.4e}; speed B/A median {:.4} (quartiles {:.4} {:.4})",
        rate(at(&ta, 0.5)),
        rate(ta[0]),
        rate(at(&tb, 0.5)),
        rate(tb[0]),
        at(&ratio, 0.5),
        at(&ratio, 0.25),
        at(&ratio, 0.75)
    );
}
