//! `map-compare REFERENCE.bt NAME=CANDIDATE.bt...`: compares maps built from
//! the same poses (e.g. radar depth against LiDAR depth) and prints a
//! Markdown table of voxel precision, recall, F-score and Chamfer distance.

use radarflow_plugin_occupancy_mapper::SensorModel;
use radarflow_plugin_occupancy_mapper::bt::load_bt;
use radarflow_plugin_occupancy_mapper::compare::{compare_maps, markdown_table};
use std::path::Path;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: map-compare REFERENCE.bt NAME=CANDIDATE.bt [NAME=CANDIDATE.bt ...]");
        return ExitCode::from(2);
    }
    let model = SensorModel::default();
    let reference = match load_bt(Path::new(&args[0]), model) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{}: {e}", args[0]);
            return ExitCode::from(1);
        }
    };
    let mut rows = Vec::new();
    for a in &args[1..] {
        let (name, path) = a.split_once('=').unwrap_or((a.as_str(), a.as_str()));
        let cand = match load_bt(Path::new(path), model) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("{path}: {e}");
                return ExitCode::from(1);
            }
        };
        match compare_maps(&reference, &cand) {
            Ok(c) => rows.push((name.to_string(), c)),
            Err(e) => {
                eprintln!("{path}: {e}");
                return ExitCode::from(1);
            }
        }
    }
    print!("{}", markdown_table(&rows));
    ExitCode::SUCCESS
}
