//! The `shearcell` command: [`shearcell_app::cli::main`].

fn main() -> std::process::ExitCode {
    shearcell_app::cli::main()
}
