//! `map-compare REFERENCE.bt NAME=CANDIDATE.bt...`: compares maps built from
//! the same poses (e.g. radar depth against LiDAR depth) and prints a
//! Markdown table of voxel precision, recall, F-score and Chamfer distance.
//!
//! Coarse (pruned) leaves count as all their voxels and are never expanded to
//! count; the Chamfer distance refuses maps whose coarse leaves would need
//! more than `CHAMFER_VOXEL_CAP` voxel queries (see the `compare` module).
//! Errors name the file (and for a corrupt `.bt`, the byte offset).

use radarflow_kinds::occupancy::SensorModel;
use radarflow_plugin_occupancy_mapper::bt::load_bt;
use radarflow_plugin_occupancy_mapper::compare::{compare_maps, markdown_table};
use std::path::Path;
use std::process::ExitCode;

/// The table for `args` (reference, then `NAME=PATH` or `PATH` candidates),
/// or the sentence for the user.
fn run(args: &[String]) -> Result<String, String> {
    let model = SensorModel::default();
    let (reference_path, candidates) = args
        .split_first()
        .filter(|(_, c)| !c.is_empty())
        .ok_or("usage: map-compare REFERENCE.bt NAME=CANDIDATE.bt [NAME=CANDIDATE.bt ...]")?;
    let reference = load_bt(Path::new(reference_path), model).map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    for a in candidates {
        let (name, path) = a.split_once('=').unwrap_or((a.as_str(), a.as_str()));
        let cand = load_bt(Path::new(path), model).map_err(|e| e.to_string())?;
        let c = compare_maps(&reference, &cand)
            .map_err(|e| format!("{path} against {reference_path}: {e}"))?;
        rows.push((name.to_string(), c));
    }
    Ok(markdown_table(&rows))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(table) => {
            print!("{table}");
            ExitCode::SUCCESS
        }
        Err(e) if args.len() < 2 => {
            eprintln!("{e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("map-compare: {e}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &[u8] = b"# Octomap OcTree binary file\nid OcTree\nsize 2\nres 0.1\ndata\n";

    fn file(dir: &Path, name: &str, data: &[u8]) -> String {
        let p = dir.join(name);
        let mut bytes = HEADER.to_vec();
        bytes.extend_from_slice(data);
        std::fs::write(&p, bytes).unwrap();
        p.to_str().unwrap().to_string()
    }

    #[test]
    fn the_61_byte_depth_1_leaf_file_compares_without_expanding() {
        let dir = tempfile::tempdir().unwrap();
        let huge = file(dir.path(), "depth1.bt", &[0x02, 0x00]);
        assert_eq!(std::fs::metadata(&huge).unwrap().len(), 61);
        // Against itself: every voxel shared, distance 0, in no time.
        let start = std::time::Instant::now();
        let table = run(&[huge.clone(), format!("self={huge}")]).unwrap();
        assert!(
            table.contains(
                "| self | 35184372088832 / 35184372088832 | 1.0000 | 1.0000 | 1.0000 | 0.000 |"
            ),
            "{table}"
        );
        assert!(start.elapsed().as_secs_f64() < 1.0);
        // A corrupt candidate: the file and the byte offset.
        let cut = file(dir.path(), "cut.bt", &[0x02]);
        let e = run(&[huge.clone(), format!("cut={cut}")]).unwrap_err();
        assert!(e.contains("cut.bt") && e.contains("byte 60"), "{e}");
        assert!(run(&[huge]).unwrap_err().starts_with("usage"));
    }
}
