//! The `shearcell` command line, as a library function: the `shearcell`
//! binary is [`main`], and so is a binary of your own that links crates of
//! your laws and observers (their names then work in scene files), with the
//! whole command line (`run`, `sweep`, `report`, `validate`, `check`,
//! `bench`): `examples/own-command`, docs/extending.md section 3.

use crate::{runner, table};
use anyhow::Result;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(
    name = "shearcell",
    version,
    about = "Granular shear flow by soft-sphere molecular dynamics (Lees-Edwards)"
)]
struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene file (or the embedded default scene) and print its results.
    Run {
        /// Scene file (TOML); the embedded default when absent.
        scene: Option<PathBuf>,
        /// Output folder (default: out/NAME/, NAME the scene's name).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Write a checkpoint (checkpoint.json in the output folder) every N steps.
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        checkpoint_every: Option<u64>,
        /// Continue the run whose checkpoint is in DIR (writes into DIR unless
        /// --out; a trajectory is continued in the folder written into).
        #[arg(long, value_name = "DIR", conflicts_with = "scene")]
        resume: Option<PathBuf>,
        /// With --resume: run the production to this strain (gdot t), past
        /// a finished run's end (its checkpoint is kept with --checkpoint-every).
        #[arg(
            long,
            value_name = "S",
            requires = "resume",
            conflicts_with = "production_time"
        )]
        production_strain: Option<f64>,
        /// With --resume: run the production to this time.
        #[arg(long, value_name = "T", requires = "resume")]
        production_time: Option<f64>,
        /// Worker threads (default: all cores). Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Check the engine against a published case and show how its error
    /// falls with run time and time step.
    Validate {
        #[command(flatten)]
        args: crate::validate::ValidateArgs,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Worker threads (default: all cores). Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Run a parameter study: every state point of a sweep file, in parallel.
    Sweep {
        /// Sweep file (TOML): a base scene and the axes to vary.
        file: PathBuf,
        /// Output folder (default: out/NAME/, NAME the sweep's name).
        #[arg(long)]
        out: Option<PathBuf>,
        /// State points run at once (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// Check the file and list its state points with their steps; run nothing.
        #[arg(long)]
        check: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Figures (SVG, PNG) and report.md from a sweep's results.csv.
    Report {
        /// The sweep's output folder (holding results.csv and points/).
        results: PathBuf,
        /// Output folder (default: RESULTS/report/).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Checks of numerical stability.
    Check {
        #[command(subcommand)]
        what: CheckWhat,
    },
    /// Particle-steps per second of the benchmark scene (see bench/lammps/).
    Bench {
        /// Particle counts (cubes: 125, 1000, 8000, 64000).
        #[arg(long, value_delimiter = ',', default_values_t = [125usize, 1000, 8000, 64000])]
        n: Vec<usize>,
        /// Solids fractions.
        #[arg(long, value_delimiter = ',', default_values_t = [0.3f64, 0.5])]
        nu: Vec<f64>,
        /// Thread counts (default: 1 and all cores).
        #[arg(long, value_delimiter = ',')]
        threads: Vec<usize>,
        /// Neighbour skins in diameters (default: the scene default, run.skin).
        #[arg(long, value_delimiter = ',')]
        skin: Vec<f64>,
        /// Inner-list skins in diameters (default: the scene default, run.inner_skin).
        #[arg(long, value_delimiter = ',')]
        inner_skin: Vec<f64>,
        /// Friction with rotations: the scene's law becomes
        /// `latching_friction` with this Coulomb coefficient (kt = (2/7) k1);
        /// default frictionless.
        #[arg(long)]
        mu: Option<f64>,
        /// Write the records as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Print the scene file of the first --n and --nu (for `shearcell
        /// run`, e.g. with longer run lengths) instead of timing anything.
        #[arg(long)]
        scene: bool,
        /// Time one thread against each other --threads count T in turns from
        /// one warmed-up state in this process, with a third burst per round
        /// of T one-thread copies stepping at once (what the cores allow);
        /// print the speed-ups, the copies' gain and the speed-up over it (no
        /// memory figures), instead of one child process per record
        /// (N >= 4096: below, a team is one thread).
        #[arg(long)]
        paired: bool,
        /// Rounds of --paired (one burst of each kind per round).
        #[arg(long, default_value_t = crate::bench::PAIRED_ROUNDS)]
        rounds: usize,
        /// Instead of the scene, time the engine's kick-drift on one thread
        /// and on all (or the largest --threads count) at once, and print
        /// the speed-up the cores allow now (see bench/lammps/README.md).
        #[arg(long, conflicts_with_all = ["paired", "scene", "n", "nu", "skin", "inner_skin", "mu", "rounds"])]
        cores: bool,
    },
}

#[derive(Subcommand)]
enum CheckWhat {
    /// Run the matrix of stiff and extreme scenes; print it and write stability.csv.
    Stability {
        /// Output folder.
        #[arg(long, default_value = "out/stability")]
        out: PathBuf,
        /// Also the error against time step (10 to 200 steps per contact).
        #[arg(long)]
        convergence: bool,
        /// Worker threads (default: all cores). Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
    },
}

/// Parse the command line, run the command, print its error (with its
/// causes) if it fails; the process's exit status.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Trimmed: a TOML error's text ends in a blank line.
            eprintln!("error: {}", e.to_string().trim_end());
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {}", cause.to_string().trim_end());
            }
            ExitCode::FAILURE
        }
    }
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // No colour codes in a log piped to a file.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        // A binary of the user's own may have set up its logging already.
        .try_init()
        .ok();
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Run {
            scene,
            out,
            quiet,
            checkpoint_every,
            resume,
            production_strain,
            production_time,
            threads,
        } => {
            set_threads(threads)?;
            let longer = match (production_strain, production_time) {
                (Some(s), _) => Some(runner::Production::Strain(s)),
                (_, Some(t)) => Some(runner::Production::Time(t)),
                _ => None,
            };
            let resume = resume.map(|dir| (dir, longer));
            run(scene, out, quiet, checkpoint_every, resume)
        }
        Command::Bench {
            n,
            nu,
            threads,
            skin,
            inner_skin,
            mu,
            json,
            scene,
            paired,
            rounds,
            cores,
        } => {
            if cores {
                return bench_cores(&threads, json);
            }
            let first = |v: &[f64]| v.first().copied();
            match (scene, n.first(), nu.first()) {
                (true, Some(&n), Some(&nu)) => {
                    let c = crate::bench::Config {
                        n,
                        nu,
                        threads: 1,
                        skin: first(&skin),
                        inner_skin: first(&inner_skin),
                        mu,
                    };
                    print!("{}", crate::bench::scene_toml(&c));
                    Ok(())
                }
                (true, ..) => Err(anyhow::anyhow!("bench --scene needs an --n and a --nu")),
                (false, ..) => bench(
                    n,
                    nu,
                    threads,
                    (skin, inner_skin),
                    mu,
                    paired.then_some(rounds),
                    json,
                ),
            }
        }
        Command::Check {
            what:
                CheckWhat::Stability {
                    out,
                    convergence,
                    threads,
                },
        } => {
            set_threads(threads)?;
            check_stability(&out, convergence)
        }
        Command::Sweep {
            file,
            out,
            threads,
            check,
            quiet,
        } => sweep(&file, out, threads, check, quiet),
        Command::Report { results, out } => {
            let out = out.unwrap_or_else(|| results.join("report"));
            let written = crate::report::write(&results, &out)?;
            println!(
                "{} figures (SVG and PNG) and {}",
                written.figures.len(),
                written.markdown.display()
            );
            Ok(())
        }
        Command::Validate {
            args,
            quiet,
            threads,
        } => {
            set_threads(threads)?;
            let bar = progress_bar(quiet);
            let report =
                crate::validate::command(&args, &mut |p: shearcell_core::run::Progress| {
                    bar.set_length(p.total);
                    bar.set_position(p.done);
                });
            bar.finish_and_clear();
            let (tables, passed) = report?;
            print!("{tables}");
            // A failed validation fails the command, for scripts and CI.
            anyhow::ensure!(passed, "the validation failed (the rows marked FAIL above)");
            Ok(())
        }
    }
}

fn set_threads(threads: Option<usize>) -> Result<()> {
    if let Some(t) = threads {
        if t == 0 {
            anyhow::bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()?;
    }
    Ok(())
}

fn run(
    scene: Option<PathBuf>,
    out: Option<PathBuf>,
    quiet: bool,
    checkpoint_every: Option<u64>,
    resume: Option<(PathBuf, Option<runner::Production>)>,
) -> Result<()> {
    if let Some(dir) = out.as_deref().filter(|d| d.exists() && !d.is_dir()) {
        anyhow::bail!("--out {}: is a file, not a folder", dir.display());
    }
    let (prepared, at, dir) = match &resume {
        Some((dir, longer)) => {
            let out = out.unwrap_or_else(|| dir.clone());
            let (p, at) = runner::load_checkpoint(dir, &out, *longer)?;
            (p, at, out)
        }
        None => {
            let scene = runner::load_scene(scene.as_deref())?;
            let dir = out.unwrap_or_else(|| runner::default_out_dir(&scene));
            runner::remove_stale_checkpoint(&dir)?;
            let prepared = shearcell_core::prepare::prepare_in(scene, Some(&dir))?;
            (prepared, Default::default(), dir)
        }
    };
    if checkpoint_every.is_some() {
        // Refuse now, not silently later, a scene whose observers cannot be checkpointed.
        prepared
            .checkpoint(&at)
            .map_err(|e| anyhow::anyhow!("--checkpoint-every: {e}"))?;
    }
    // A thermo log on stdout takes the place of the progress bar.
    let bar = progress_bar(quiet || prepared.scene.observers.iter().any(|o| o.prints()));
    let checkpoint_path = dir.join(runner::CHECKPOINT_FILE);
    let mut write_error = None;
    let mut on_checkpoint = |cp: &shearcell_core::run::Checkpoint| {
        if let Err(e) = runner::write_checkpoint(&checkpoint_path, cp) {
            write_error.get_or_insert(e);
        }
    };
    // The first Ctrl-C stops the run after the stretch of steps it is in,
    // with its results so far (and a checkpoint, with --checkpoint-every).
    let interrupt = interrupt_flag();
    let hooks = shearcell_core::run::Hooks {
        progress: &mut |p| {
            bar.set_length(p.total);
            bar.set_position(p.done);
        },
        checkpoint_every,
        on_checkpoint: &mut on_checkpoint,
        interrupt,
    };
    let done = runner::execute_prepared(prepared, at, hooks);
    bar.finish_and_clear();
    if let Some(e) = write_error {
        return Err(e.context("writing a checkpoint"));
    }
    done.write(&dir)?;
    if let Some(why) = &done.observer_failure {
        anyhow::bail!("{why}");
    }
    print!("{}", table::render(&done.summary));
    if let Some(abort @ shearcell_core::run::Abort::Interrupted { .. }) = &done.aborted {
        let summary = dir.join("summary.json");
        let warmup = &done.summary["config"]["resolved"]["warmup_steps"];
        let averaged = done.summary["steps"].as_u64() > warmup.as_u64();
        let results = match averaged {
            true => format!(
                "the averages gathered so far are in {} (marked incomplete)",
                summary.display()
            ),
            false => format!(
                "in the warm-up, before any averages were taken ({} is marked incomplete)",
                summary.display()
            ),
        };
        anyhow::bail!(
            "{abort}: {results}; {}",
            match checkpoint_every {
                Some(_) => format!("continue with `shearcell run --resume {}`", dir.display()),
                None => "to be able to continue a run, give it --checkpoint-every N".into(),
            }
        );
    }
    if let Some(abort) = done.aborted {
        let good = match &done.last_good {
            Some(state) => {
                let path = dir.join(runner::LAST_GOOD_FILE);
                runner::write_json(&path, state)?;
                format!("; the last good state is in {}", path.display())
            }
            None => String::new(),
        };
        anyhow::bail!(
            "{abort}\nThe averages gathered so far are in {} (marked incomplete){good}",
            dir.join("summary.json").display(),
        );
    }
    if checkpoint_every.is_none() {
        // A checkpoint of an earlier stretch (this run resumed from it)
        // would run the end again; with --checkpoint-every the one left is
        // of the end, to be run longer from.
        runner::remove_finished_checkpoint(&dir)?;
    }
    println!(
        "\n{} steps, simulated time {:.3}, wall time {:.2} s; results in {}",
        done.summary["steps"],
        done.summary["simulated_time"].as_f64().unwrap_or(0.0),
        done.summary["wall_seconds"].as_f64().unwrap_or(0.0),
        dir.display()
    );
    Ok(())
}

/// A flag that the first Ctrl-C (SIGINT) sets; a second one ends the
/// process at once (exit 130). A signal sent to the whole process group
/// (`timeout -s INT`, a batch scheduler) may arrive twice at once: a second
/// one counts only a second or more after the first. `None` when no handler
/// could be installed (then Ctrl-C ends the process, with a warning now).
fn interrupt_flag() -> Option<&'static AtomicBool> {
    static INTERRUPTED: AtomicBool = AtomicBool::new(false);
    static FIRST: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    match ctrlc::set_handler(|| {
        let first = *FIRST.get_or_init(std::time::Instant::now);
        if INTERRUPTED.swap(true, Ordering::Relaxed) && first.elapsed().as_secs_f64() >= 1.0 {
            std::process::exit(130);
        }
    }) {
        Ok(()) => Some(&INTERRUPTED),
        Err(e) => {
            tracing::warn!("Ctrl-C will end the process without its results: {e}");
            None
        }
    }
}

fn sweep(
    file: &std::path::Path,
    out: Option<PathBuf>,
    threads: Option<usize>,
    check: bool,
    quiet: bool,
) -> Result<()> {
    let started = std::time::Instant::now();
    let study = crate::sweep::Sweep::load(file)?;
    eprintln!(
        "sweep {}: {} state points, {} steps in all",
        study.name,
        study.points.len(),
        study.points.iter().map(|p| p.steps).sum::<u64>()
    );
    if check {
        for p in &study.points {
            println!("{:<40} {:>12} steps", p.id, p.steps);
        }
        return Ok(());
    }
    let out = out.unwrap_or_else(|| study.default_out_dir());
    let opts = crate::sweep::Options {
        out,
        threads,
        quiet,
        interrupt: interrupt_flag(),
    };
    let outcome = study.run(&opts)?;
    println!(
        "sweep {}: {} state points ({} run, {} already finished, {} failed{}) in {:.1} s wall \
         on {} threads; results in {}",
        study.name,
        study.points.len(),
        outcome.ran,
        outcome.skipped,
        outcome.failed.len(),
        match outcome.interrupted {
            0 => String::new(),
            k => format!(", {k} left by the interrupt"),
        },
        started.elapsed().as_secs_f64(),
        outcome.threads,
        outcome.results.display()
    );
    for (id, e) in &outcome.failed {
        eprintln!("state point {id} failed: {e:#}");
    }
    anyhow::ensure!(
        outcome.interrupted == 0,
        "interrupted: {} of {} state points are finished (results.csv has them); run the same \
         command again to run the {} the interrupt left (finished points are skipped; a point \
         stopped part way starts again from its beginning){}",
        outcome.skipped + outcome.ran,
        study.points.len(),
        outcome.interrupted,
        match outcome.failed.len() {
            0 => String::new(),
            k => format!(
                "; {k} failed (above) and will fail again the same way until the sweep file \
                 is mended"
            ),
        }
    );
    anyhow::ensure!(
        outcome.failed.is_empty(),
        "{} state points failed (above); a run fails again the same way until its scene \
         changes: mend the sweep file and run it again (finished points are kept)",
        outcome.failed.len()
    );
    Ok(())
}

fn check_stability(out: &std::path::Path, convergence: bool) -> Result<()> {
    use crate::check;
    let mut rows = Vec::new();
    for (name, edits) in check::cases() {
        let row = check::run_case(&name, &edits)?;
        eprintln!("{:<36} {} {:.1} s", row.case, row.status, row.wall_seconds);
        rows.push(row);
    }
    print!("{}", check::render(&rows));
    crate::output::write_atomic(&out.join("stability.csv"), check::csv(&rows).as_bytes())?;
    if convergence {
        let table = check::convergence()?;
        print!("\n{table}");
        crate::output::write_atomic(&out.join("convergence.txt"), table.as_bytes())?;
    }
    println!("\nwritten to {}", out.display());
    Ok(())
}

fn bench(
    n: Vec<usize>,
    nu: Vec<f64>,
    threads: Vec<usize>,
    (skin, inner_skin): (Vec<f64>, Vec<f64>),
    mu: Option<f64>,
    paired_rounds: Option<usize>,
    json: Option<PathBuf>,
) -> Result<()> {
    use crate::bench;
    let all = std::thread::available_parallelism().map_or(1, |c| c.get());
    let mut threads = if threads.is_empty() {
        vec![1, all]
    } else {
        threads
    };
    threads.dedup();
    let options = |v: Vec<f64>| -> Vec<Option<f64>> {
        if v.is_empty() {
            vec![None]
        } else {
            v.into_iter().map(Some).collect()
        }
    };
    let (skins, inner_skins) = (options(skin), options(inner_skin));
    let mut configs = Vec::new();
    for &nu in &nu {
        for &n in &n {
            for &skin in &skins {
                for &inner_skin in &inner_skins {
                    for &threads in &threads {
                        configs.push(bench::Config {
                            n,
                            nu,
                            threads,
                            skin,
                            inner_skin,
                            mu,
                        });
                    }
                }
            }
        }
    }
    if let Some(rounds) = paired_rounds {
        let many: Vec<_> = configs.into_iter().filter(|c| c.threads > 1).collect();
        if many.is_empty() || rounds == 0 {
            anyhow::bail!("bench --paired needs a --threads count above 1 and --rounds above 0");
        }
        eprintln!("{}", bench::paired_header());
        let mut paired = Vec::new();
        for c in many {
            let p = bench::measure_paired(c, rounds)?;
            eprintln!("{}", bench::paired_row(&p));
            paired.push(p);
        }
        println!("{}", bench::paired_header());
        for p in &paired {
            println!("{}", bench::paired_row(p));
        }
        let file = bench::BenchFile {
            paired,
            ..Default::default()
        };
        return write_bench_json(json, &file);
    }
    let records = if let [one] = configs[..] {
        set_threads(Some(one.threads))?;
        vec![bench::measure(one)?]
    } else {
        eprintln!("{}", bench::header());
        bench::measure_all(&configs)?
    };
    println!("{}", bench::header());
    for r in &records {
        println!("{}", bench::row(r));
    }
    println!();
    print!("{}", bench::member_table(&records));
    write_bench_json(
        json,
        &bench::BenchFile {
            records,
            ..Default::default()
        },
    )
}

/// `shearcell bench --cores` on the largest of `threads` (default: all cores).
fn bench_cores(threads: &[usize], json: Option<PathBuf>) -> Result<()> {
    use crate::cores;
    let all = std::thread::available_parallelism().map_or(1, |c| c.get());
    let t = threads.iter().copied().max().unwrap_or(all);
    if !(2..=all).contains(&t) {
        anyhow::bail!(
            "bench --cores times 2 threads or more, at most one per core (its barrier spins): \
             {t} asked, {all} cores here"
        );
    }
    let c = cores::measure(t, cores::BURSTS, cores::ROUNDS);
    print!("{}", cores::report(&c));
    let file = crate::bench::BenchFile {
        cores: Some(c),
        ..Default::default()
    };
    write_bench_json(json, &file)
}

/// Write `shearcell bench`'s figures as JSON, if asked.
fn write_bench_json(json: Option<PathBuf>, file: &crate::bench::BenchFile) -> Result<()> {
    if let Some(path) = json {
        crate::output::write_atomic(&path, serde_json::to_string_pretty(&file)?.as_bytes())?;
    }
    Ok(())
}

fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {percent:>3}% steps {pos}/{len} eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}
