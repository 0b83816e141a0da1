//! The CFAR baseline in a graph: `sim` -> `cfar` -> `depth-eval` against the
//! `lidar-depth` labels, and the swap test: the same graph with another
//! depth-image producer (`lidar-depth` itself, an oracle) as the depth stage
//! passes validation and runs.

use crate::support::{rows, run};

const GRAPH: &str = r#"
[graph]
name = "cfar-swap"

[[node]]
id = "radar"
plugin = "sim"
params = { scene = "hallway", seed = 5, frames = 2 }

[[node]]
id = "label"
plugin = "lidar-depth"
inputs = { lidar = "radar/lidar", radar = "radar/radar" }

DEPTH_NODE

[[node]]
id = "eval"
plugin = "depth-eval"
inputs = { estimate = "depth/depth", label = "label/depth" }
params = { output = "eval.json", table = "eval.md", method = "METHOD", sequence = "hallway" }
"#;

const CFAR: &str = r#"[[node]]
id = "depth"
plugin = "cfar"
inputs = { radar = "radar/radar" }
params = { pfa = 1e-3 }"#;

const ORACLE: &str = r#"[[node]]
id = "depth"
plugin = "lidar-depth"
inputs = { lidar = "radar/lidar", radar = "radar/radar" }"#;

#[test]
fn the_depth_stage_swaps_between_cfar_and_another_depth_image_producer() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("swap.toml");
    for (node, method) in [(CFAR, "CA-CFAR"), (ORACLE, "LiDAR oracle")] {
        let text = GRAPH.replace("DEPTH_NODE", node).replace("METHOD", method);
        run(&text, &path);
    }
    // Both runs wrote into the same files: one row each.
    let rows = rows(&dir.path().join("eval.json"));
    assert_eq!(rows.len(), 2);
    let (cfar, oracle) = (&rows[0], &rows[1]);
    assert_eq!(cfar["method"], "CA-CFAR");
    assert_eq!(cfar["frames"], 2);
    let cov = cfar["coverage"].as_f64().unwrap();
    assert!(
        cov > 0.0 && cov <= 1.0,
        "CFAR covers some label pixels: {cov}"
    );
    assert!(cfar["errors"]["abs_rel"].as_f64().unwrap() >= 0.0);
    // The label scored against itself is perfect.
    assert_eq!(oracle["errors"]["abs_rel"], 0.0);
    assert_eq!(oracle["errors"]["delta1"], 1.0);
    assert_eq!(oracle["coverage"], 1.0);
    assert_eq!(oracle["f_score"], 1.0);
    let table = std::fs::read_to_string(dir.path().join("eval.md")).unwrap();
    assert_eq!(table.lines().count(), 4, "{table}");
    assert!(table.contains("| CA-CFAR | hallway |"), "{table}");
    println!("{table}");
}

#[test]
fn the_main_job_cfar_depth_graph_runs_and_writes_its_table_and_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/graphs/cfar_depth.toml"
    ))
    .unwrap();
    // A shorter sequence for the test; outputs land in the temporary folder.
    let text = text.replace("frames = 20", "frames = 3");
    assert!(text.contains("frames = 3"));
    std::fs::create_dir_all(dir.path().join("graphs")).unwrap();
    run(&text, &dir.path().join("graphs/cfar_depth.toml"));
    let rows = rows(&dir.path().join("out/cfar_depth/eval.json"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["frames"], 3);
    assert_eq!(rows[0]["per_frame"].as_array().unwrap().len(), 3);
    let table = std::fs::read_to_string(dir.path().join("out/cfar_depth/eval.md")).unwrap();
    assert!(table.contains("| CA-CFAR |"), "{table}");
    // Pictures of frame 0: the strip, the cloud (estimate over the LiDAR
    // scan) and the heat from above.
    let out = dir.path().join("out/cfar_depth");
    let strip = std::fs::read(out.join("strip_000000.png")).unwrap();
    assert_eq!(&strip[1..4], b"PNG");
    let ply = std::fs::read_to_string(out.join("cloud_000000.ply")).unwrap();
    let vertices: usize = ply
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.parse().ok())
        .unwrap();
    let body = ply.split_once("end_header\n").unwrap().1;
    assert_eq!(body.lines().count(), vertices);
    assert!(
        vertices > 1000,
        "a LiDAR scan and the CFAR points: {vertices}"
    );
    assert!(out.join("topdown_000000.png").exists());
}
