//! The `shearcell` command.

use anyhow::Result;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use shearcell_app::{runner, table};
use std::path::PathBuf;
use std::process::ExitCode;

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
        /// Output folder (default: out/<scene-name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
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
        .init();
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Run { scene, out, quiet } => {
            let scene = runner::load_scene(scene.as_deref())?;
            let dir = out.unwrap_or_else(|| runner::default_out_dir(&scene));
            let bar = progress_bar(quiet);
            let (summary, series) =
                runner::execute(scene, &mut |p: shearcell_core::run::Progress| {
                    bar.set_length(p.total);
                    bar.set_position(p.done);
                })?;
            bar.finish_and_clear();
            runner::write_outputs(&dir, &summary, &series)?;
            print!("{}", table::render(&summary));
            println!(
                "\n{} steps, simulated time {:.3}, wall time {:.2} s; results in {}",
                summary["steps"],
                summary["simulated_time"].as_f64().unwrap_or(0.0),
                summary["wall_seconds"].as_f64().unwrap_or(0.0),
                dir.display()
            );
            Ok(())
        }
    }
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
