//! `my-shearcell`: shearcell's whole command line (`run`, `sweep`, `report`,
//! `validate`, `check`, `bench`) with the names of your own crates' laws and
//! observers linked in, so that scene files can use them.

// One line per crate of yours: a crate nothing references is not linked,
// and the names it registers would be unknown to scene files.
use coordination as _;

fn main() -> std::process::ExitCode {
    shearcell_app::cli::main()
}
