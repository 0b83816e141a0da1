//! The learned depth stages in a graph: `sim` -> `depth-net` ->
//! `range-classifier` -> `depth-eval` against the `lidar-depth` labels, with
//! the shipped weights; the classifier fused into `depth-net` gives the same
//! mask as the separate stage; the std baseline runs in the same slot; and
//! `graphs/learned_depth.toml` validates and runs.

use crate::support::{heavy, radarflow, rows, run};

const GRAPH: &str = r#"
[graph]
name = "learned-swap"

[[node]]
id = "radar"
plugin = "sim"
params = { scene = "office", seed = 21, frames = 2 }

[[node]]
id = "label"
plugin = "lidar-depth"
inputs = { lidar = "radar/lidar", radar = "radar/radar" }

DEPTH_NODES

[[node]]
id = "eval"
plugin = "depth-eval"
inputs = { estimate = "depth/depth", label = "label/depth" }
params = { output = "eval.json", table = "eval.md", method = "METHOD", sequence = "office" }
"#;

const SPLIT: &str = r#"[[node]]
id = "net"
plugin = "depth-net"
inputs = { radar = "radar/radar" }
params = { fuse = false }

[[node]]
id = "depth"
plugin = "range-classifier"
inputs = { prob = "net/prob", depth = "net/depth" }
params = { method = "CLASSIFIER" }"#;

const FUSED: &str = r#"[[node]]
id = "depth"
plugin = "depth-net"
inputs = { radar = "radar/radar" }
params = { fuse = true, threshold = 0.4 }"#;

#[test]
fn the_learned_stages_run_fused_split_and_with_the_std_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("learned.toml");
    for (nodes, method) in [
        (SPLIT.replace("CLASSIFIER", "net"), "split"),
        (FUSED.to_string(), "fused"),
        (SPLIT.replace("CLASSIFIER", "std"), "std"),
    ] {
        let text = GRAPH
            .replace("DEPTH_NODES", &nodes)
            .replace("METHOD", method);
        run(&text, &path);
    }
    let rows = rows(&dir.path().join("eval.json"));
    assert_eq!(rows.len(), 3);
    let (split, fused, std) = (&rows[0], &rows[1], &rows[2]);
    for r in [split, fused, std] {
        assert_eq!(r["frames"], 2);
        let f = r["f_score"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f), "{r}");
    }
    // The head inside depth-net and the separate stage see the same P.
    assert_eq!(split["f_score"], fused["f_score"]);
    assert_eq!(split["coverage"], fused["coverage"]);
    assert_eq!(split["errors"], fused["errors"]);
    let abs_rel = split["errors"]["abs_rel"].as_f64().unwrap();
    assert!(abs_rel.is_finite() && abs_rel >= 0.0, "{split}");
    println!(
        "{}",
        std::fs::read_to_string(dir.path().join("eval.md")).unwrap()
    );
}

#[test]
fn the_learned_depth_graph_validates_and_runs() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/graphs/learned_depth.toml"
    ))
    .unwrap();
    let text = text.replace("frames = 20", "frames = 2");
    assert!(text.contains("frames = 2"));
    std::fs::create_dir_all(dir.path().join("graphs")).unwrap();
    run(&text, &dir.path().join("graphs/learned_depth.toml"));
    let rows = rows(&dir.path().join("out/learned_depth/eval.json"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["method"], "learned");
    assert_eq!(rows[0]["per_frame"].as_array().unwrap().len(), 2);
}

/// `radarflow <cmd> graphs/learned_depth.toml --set <set>...` in `dir`'s copy of the graph.
fn cli(dir: &std::path::Path, cmd: &str, sets: &[String]) -> (bool, String) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/graphs/learned_depth.toml"
    ))
    .unwrap()
    .replace("frames = 20", "frames = 1");
    std::fs::create_dir_all(dir.join("graphs")).unwrap();
    let graph = dir.join("graphs/learned_depth.toml");
    std::fs::write(&graph, text).unwrap();
    let mut c = radarflow();
    c.arg(cmd).arg(&graph);
    for s in sets {
        c.arg("--set").arg(s);
    }
    if cmd == "run" {
        c.arg("--no-progress");
    }
    let o = c.output().unwrap();
    let mut text = String::from_utf8_lossy(&o.stderr).into_owned();
    text.push_str(&String::from_utf8_lossy(&o.stdout));
    (o.status.success(), text)
}

#[test]
fn weights_that_are_a_device_empty_or_oversized_are_refused_by_check_and_run() {
    let _heavy = heavy();
    let dir = tempfile::tempdir().unwrap();
    let sparse = dir.path().join("big.safetensors");
    std::fs::File::create(&sparse)
        .unwrap()
        .set_len(3 << 30)
        .unwrap();
    let cases = [
        (
            "net.weights=\"/dev/zero\"".to_string(),
            "param `weights`: /dev/zero: a character device, not a regular file".to_string(),
        ),
        (
            "depth.weights=\"/dev/zero\"".to_string(),
            "param `weights`: /dev/zero: a character device, not a regular file".to_string(),
        ),
        (
            "net.weights=\"\"".to_string(),
            "param `weights` is empty: expected a safetensors file".to_string(),
        ),
        (
            format!("net.weights={:?}", sparse.display().to_string()),
            "big.safetensors: file of 3221225472 bytes, expected at most 67108864 bytes"
                .to_string(),
        ),
        (
            "net.weights=\"/nonexistent/w.safetensors\"".to_string(),
            "param `weights`: /nonexistent/w.safetensors: No such file".to_string(),
        ),
    ];
    for (set, want) in &cases {
        for cmd in ["check", "run"] {
            let t0 = std::time::Instant::now();
            let (ok, out) = cli(dir.path(), cmd, std::slice::from_ref(set));
            assert!(!ok, "{cmd} --set {set} passed: {out}");
            assert!(out.contains(want.as_str()), "{cmd} --set {set}: {out}");
            assert!(
                t0.elapsed().as_secs_f64() < 60.0,
                "{cmd} --set {set} took {:?}",
                t0.elapsed()
            );
        }
    }
    // The shipped weights, named as a file, still pass both.
    let shipped = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/plugins/depth-net/weights/depth_net.safetensors"
    );
    let (ok, out) = cli(dir.path(), "check", &[format!("net.weights={shipped:?}")]);
    assert!(ok, "{out}");
}
