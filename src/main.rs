//! `radarflow`: run, check, draw and document dataflow graphs.

use clap::Parser;

fn main() -> std::process::ExitCode {
    // Frame-sized buffers are freed and allocated again every frame: keep them in the process
    // (no page faults per frame). Where the C library has no such knob, run as it is: the
    // defaults are correct, only slower (logging is not set up yet to say so).
    let _ = radarflow_core::retained_heap::retain_freed_heap_memory();
    radarflow::cli::main_with(radarflow::cli::Cli::parse())
}
