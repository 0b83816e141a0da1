//! Tools around the SLAM system, for tuning, comparing solvers and
//! fuzzing rather than for the running plugin's estimate:
//!
//! - [`input_log`]: what a node was fed, frame by frame (written by the
//!   plugin's `input_log` param, read back by the examples and the
//!   `input_log` fuzz target);
//! - [`graph_export`]: one update's factor graph as JSON (the plugin's
//!   `export_graphs`; solved by benches/gtsam_plane_slam.py and the
//!   `solve_exported` bench);
//! - the examples' helpers: [`recorded_run`] (an input log with its ground
//!   truth, and its replay) and [`slam_overrides`] (`key=value` parameter
//!   overrides, as the examples' `--base` / `--variant` / `--set` and
//!   `PLANE_SLAM_SET` give them).

pub mod graph_export;
pub mod input_log;
pub mod recorded_run;
pub mod slam_overrides;
