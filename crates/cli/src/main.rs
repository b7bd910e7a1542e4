//! `brewster`: the command line; everything is in the library (`src/lib.rs`), which the
//! Python package embeds as well.

fn main() -> std::process::ExitCode {
    brewster_cli::main()
}
