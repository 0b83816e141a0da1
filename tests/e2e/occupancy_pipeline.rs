//! Occupancy mapping end to end: the shipped `graphs/occupancy_map.toml`
//! (sim -> lidar-depth -> occupancy-mapper with the sim's poses), shortened,
//! writes a `.bt` that reads back, a PLY, a top-down PNG and per-frame map
//! statistics.

use crate::support::{run, run_graph};
use radarflow_core::executor::NodeOutcome;
use radarflow_core::graph::load_graph_str;
use radarflow_kinds::occupancy::SensorModel;
use radarflow_plugin_occupancy_mapper::bt::load_bt;

#[test]
fn the_occupancy_graph_writes_a_map_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/occupancy_map.toml"),
    )
    .unwrap();
    let out = dir.path().join("out");
    let text = text
        .replace("frames = 40", "frames = 3")
        .replace("../out/occupancy_map", out.to_str().unwrap());
    assert!(text.contains("frames = 3"), "the graph's frame count moved");
    run(&text, &dir.path().join("occupancy_map.toml"));
    let map = load_bt(&out.join("lidar.bt"), SensorModel::default()).unwrap();
    let stats = map.stats();
    assert!(stats.occupied_voxels > 100, "{stats:?}");
    assert!(stats.known_voxels > stats.occupied_voxels, "{stats:?}");
    let ply = std::fs::read_to_string(out.join("lidar.ply")).unwrap();
    assert!(ply.starts_with("ply\nformat ascii 1.0\n"));
    let png = std::fs::read(out.join("lidar_topdown.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // One statistics line per frame, with the 9 fields.
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(out.join("map_stats.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for l in &lines {
        assert_eq!(l["tensors"]["stats"]["count"], 9, "{l}");
    }
}

/// `map-eval` with CFAR as the estimate and, as a check of the comparison,
/// the LiDAR labels scored against themselves (a perfect map).
#[test]
fn map_eval_scores_a_radar_map_against_the_lidar_map_of_the_same_poses() {
    let dir = tempfile::tempdir().unwrap();
    let graph = |estimate: &str, method: &str| {
        format!(
            r#"
[graph]
name = "map-eval"
[[node]]
id = "radar"
plugin = "sim"
params = {{ scene = "hallway", seed = 7, frames = 3 }}
[[node]]
id = "label"
plugin = "lidar-depth"
inputs = {{ lidar = "radar/lidar", radar = "radar/radar" }}
[[node]]
id = "cfar"
plugin = "cfar"
inputs = {{ radar = "radar/radar" }}
[[node]]
id = "eval"
plugin = "map-eval"
inputs = {{ estimate = "{estimate}", reference = "label/depth", pose = "radar/pose" }}
params = {{ out_dir = "out", name = "{method}", method = "{method}", sequence = "hallway 7" }}
"#
        )
    };
    let path = dir.path().join("map_eval.toml");
    for (estimate, method) in [("cfar/depth", "cfar"), ("label/depth", "oracle")] {
        let report = run_graph(&graph(estimate, method), &path);
        assert!(report.succeeded(), "{report}");
    }
    let read = |name: &str| -> serde_json::Value {
        let p = dir.path().join("out").join(name);
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let oracle = read("oracle_eval.json");
    assert_eq!(oracle["f_score"], 1.0, "{oracle}");
    assert_eq!(oracle["chamfer_m"], 0.0, "{oracle}");
    let cfar = read("cfar_eval.json");
    assert_eq!(cfar["frames"], 3);
    assert_eq!(cfar["reference_occupied"], oracle["reference_occupied"]);
    let f = cfar["f_score"].as_f64().unwrap();
    assert!(f > 0.0 && f < 1.0, "{cfar}");
    let table = std::fs::read_to_string(dir.path().join("out/cfar_eval.md")).unwrap();
    assert!(table.contains("| cfar (hallway 7) |"), "{table}");
    assert!(dir.path().join("out/cfar.bt").is_file());
}

/// The shipped occupancy graph, 3 frames, writing into `out`.
fn short_occupancy_graph(out: &std::path::Path) -> String {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/occupancy_map.toml"),
    )
    .unwrap();
    text.replace("frames = 40", "frames = 3")
        .replace("../out/occupancy_map", out.to_str().unwrap())
}

/// Issue 14: `radarflow check` (loading the graph) accepted what `run`
/// refuses at once; now each is refused at load, naming the param and value.
#[test]
fn check_refuses_bad_mapper_extrinsics_and_non_finite_ranges() {
    use radarflow_core::graph::ParamOverride;
    let dir = tempfile::tempdir().unwrap();
    let text = short_occupancy_graph(&dir.path().join("out"));
    let path = dir.path().join("occupancy_map.toml");
    for (set, words) in [
        ("map.extrinsics=[1, 2]", "2 numbers, not 7"),
        ("map.extrinsics=[0, 0, 0, 0, 0, 0, 0]", "quaternion is zero"),
        (
            "map.max_range=nan",
            "`max_range` must be a finite number, found `NaN`",
        ),
        (
            "map.max_range=inf",
            "`max_range` must be a finite number, found `inf`",
        ),
        (
            "map.ceiling=-inf",
            "`ceiling` must be a finite number, found `-inf`",
        ),
    ] {
        let mut registry = radarflow::builtin_registry();
        let o = ParamOverride::parse(set).unwrap();
        let e = load_graph_str(&text, &path, &mut registry, &[o])
            .err()
            .unwrap_or_else(|| panic!("check accepted --set {set}"))
            .to_string();
        assert!(e.contains(words) && e.contains("map"), "--set {set}: {e}");
    }
    // The graph as shipped still loads.
    let mut registry = radarflow::builtin_registry();
    load_graph_str(&text, &path, &mut registry, &[]).unwrap_or_else(|e| panic!("{e}"));
}

/// Issue 14: an unwritable `out_dir` (a parent that is a regular file, a
/// path under /proc) was found only at end of stream, after all the work;
/// now the mapper fails before its first frame, naming the path.
#[test]
fn an_unwritable_mapper_out_dir_fails_before_the_first_frame() {
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("plain");
    std::fs::write(&plain, b"not a folder").unwrap();
    for bad in [
        plain.join("maps"),
        std::path::PathBuf::from("/proc/radarflow-maps"),
    ] {
        let text = short_occupancy_graph(&dir.path().join("out")).replace(
            &format!("out_dir = \"{}\"", dir.path().join("out").display()),
            &format!("out_dir = \"{}\"", bad.display()),
        );
        assert!(
            text.contains(bad.to_str().unwrap()),
            "the graph's out_dir moved"
        );
        let report = run_graph(&text, &dir.path().join("occupancy_map.toml"));
        assert!(!report.succeeded(), "{report}");
        let map = report.nodes.iter().find(|n| n.id == "map").unwrap();
        assert_eq!(map.outcome, NodeOutcome::Failed, "{report}");
        assert_eq!(
            map.fired, 0,
            "failed at start, not after the frames: {report}"
        );
        let text = report.to_string();
        assert!(text.contains(bad.to_str().unwrap()), "{text}");
    }
}
