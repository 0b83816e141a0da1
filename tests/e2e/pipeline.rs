//! End-to-end: TOML graphs of the built-in plugins, run in threads mode.

use crate::support::jsonl;
use radarflow_core::executor::{self, NodeOutcome, StopSignal};
use radarflow_core::graph::load_graph;
use std::path::Path;

#[test]
fn a_three_node_toml_graph_gives_exact_outputs_and_ends_by_itself() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("chain.toml");
    std::fs::write(
        &graph,
        r#"
[graph]
name = "chain"

[[node]]
id = "src"
plugin = "tensor-source"
params = { shape = [2, 3], frames = 5, value = 1.0, step = 1.0, ramp = 0.5 }

[[node]]
id = "scale"
plugin = "affine"
inputs = { in = "src/tensor" }
params = { scale = 2.0, offset = -1.0 }

[[node]]
id = "stats"
plugin = "stats-sink"
inputs = { tensor = "scale/out" }
params = { output = "out/stats.jsonl" }
"#,
    )
    .unwrap();
    let mut registry = radarflow::builtin_registry();
    let g = load_graph(&graph, &mut registry, &[]).unwrap_or_else(|e| panic!("{e}"));
    let report = executor::run(&g, StopSignal::new()).unwrap();
    assert!(report.succeeded(), "{report}");
    for n in &report.nodes {
        assert_eq!(n.outcome, NodeOutcome::Finished, "{report}");
        assert_eq!(n.fired, 5, "{report}");
    }
    // Element k of frame n: src = 1 + n + 0.5 k; out = 2 src - 1 = 1 + 2n + k.
    let lines = jsonl(&dir.path().join("out/stats.jsonl"));
    assert_eq!(lines.len(), 5);
    for (n, line) in lines.iter().enumerate() {
        let n = n as f64;
        let t = &line["tensors"]["data"];
        assert_eq!(line["sequence"], n as u64);
        assert_eq!(t["shape"], serde_json::json!([2, 3]));
        assert_eq!(t["count"], 6);
        assert_eq!(t["sum"].as_f64().unwrap(), 6.0 * (1.0 + 2.0 * n) + 15.0);
        assert_eq!(t["min"].as_f64().unwrap(), 1.0 + 2.0 * n);
        assert_eq!(t["max"].as_f64().unwrap(), 6.0 + 2.0 * n);
    }
    assert_eq!(report.total_dropped(), 0);
}

#[test]
fn the_demo_graph_loads_with_the_built_in_plugins() {
    let mut registry = radarflow::builtin_registry();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/demo.toml");
    let g = load_graph(&path, &mut registry, &[]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(g.nodes.len(), 3);
    assert_eq!(
        g.node("radar").unwrap().output_schemas["tensor"].max_payload_bytes(),
        Some(4 << 20),
        "the demo volume is the size of one MMWCAS frame"
    );
}

#[test]
fn the_readme_graph_example_is_valid() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let start = readme
        .find("```toml\n")
        .expect("a toml example in the README")
        + 8;
    let len = readme[start..].find("```").unwrap();
    let dir = tempfile::tempdir().unwrap();
    // The example's `plugin_path = ["../plugins-out"]` must name a folder that exists.
    std::fs::create_dir_all(dir.path().join("graphs")).unwrap();
    std::fs::create_dir_all(dir.path().join("plugins-out")).unwrap();
    let path = dir.path().join("graphs/readme.toml");
    std::fs::write(&path, &readme[start..start + len]).unwrap();
    let mut registry = radarflow::builtin_registry();
    let g = load_graph(&path, &mut registry, &[]).unwrap_or_else(|e| panic!("README example: {e}"));
    assert_eq!(g.nodes.len(), 3);
}
