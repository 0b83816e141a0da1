//! `radarflow`: run, check, draw and document dataflow graphs.

use clap::Parser;

fn main() -> std::process::ExitCode {
    radarflow::cli::main_with(radarflow::cli::Cli::parse())
}
