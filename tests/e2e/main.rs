//! The end-to-end tests: one test binary, one module per area, so that the
//! workspace's heavy dependencies (candle, faer, iceoryx2) are linked into
//! one integration-test executable rather than one per file.
//!
//! Every module runs in threads of this one process: a test that touches
//! machine- or process-wide state takes the guard `support` gives for it
//! (`support::serial()` for iceoryx2's shared memory), writes only under its
//! own temporary folder, and never changes the environment or the working
//! directory of the test process.
//!
//! Run one area with a filter on its module, e.g.
//! `cargo test --test e2e processes::`.

mod support;

mod cfar_pipeline;
mod cli;
mod doppler_velocity;
mod learned_depth;
mod library_plugin;
mod live;
mod mixed;
mod occupancy_pipeline;
mod pipeline;
mod plane_slam_pipeline;
mod processes;
mod radar_slam_pipeline;
mod record;
mod replay;
mod replay_coloradar;
mod runner_embed;
mod sim_pipeline;
