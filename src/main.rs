//! `radarflow`: run, check, draw and document dataflow graphs.

use clap::Parser;

fn main() -> std::process::ExitCode {
    // Frame-sized buffers are freed and allocated again every frame: keep them in the process
    // (no page faults per frame). Where the C library has no such knob, run as it is.
    if let Err(e) = radarflow_core::retained_heap::retain_freed_heap_memory() {
        tracing::debug!("heap left at its defaults: {e}");
    }
    radarflow::cli::main_with(radarflow::cli::Cli::parse())
}
