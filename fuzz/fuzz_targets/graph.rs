//! The graph file: parse + resolve against the built-in registry (`radarflow_fuzz::registry`), then what
//! `radarflow check` and `radarflow graph` print (the check report, the
//! shared-memory problems, DOT and Mermaid), or the rendered diagnostics.
//!
//! A graph may name shared libraries (`plugin = "x.so"`, `plugin = "a/b"`,
//! `[runtime] plugin_path`), and resolving it would `dlopen` whatever the
//! fuzzer spelled, running that library's constructors. Inputs that would
//! are skipped, decided on the same TOML tree the graph parser reads
//! (`toml::de::DeTable::parse_recoverable`, escapes decoded), so the fuzzer
//! exercises every other path of the parser and the resolver.

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_core::PluginRegistry;
use radarflow_core::graph;
use radarflow_core::registry::is_library_path;
use radarflow_fuzz::report;
use std::cell::RefCell;
use std::path::Path;
use toml::de::{DeTable, DeValue};

/// Whether resolving this TOML tree could load a shared library.
fn names_a_library(table: &DeTable<'_>) -> bool {
    table.iter().any(|(k, v)| {
        let key = k.get_ref().as_ref();
        if key == "plugin_path" {
            return true;
        }
        if key == "plugin"
            && let DeValue::String(s) = v.get_ref()
            && is_library_path(s)
        {
            return true;
        }
        value_names_a_library(v.get_ref())
    })
}

fn value_names_a_library(v: &DeValue<'_>) -> bool {
    match v {
        DeValue::Table(t) => names_a_library(t),
        DeValue::Array(a) => a.iter().any(|x| value_names_a_library(x.get_ref())),
        _ => false,
    }
}

thread_local! {
    static REGISTRY: RefCell<PluginRegistry> = RefCell::new({
        let r = radarflow_fuzz::registry();
        assert!(
            r.search_path().is_empty(),
            "harness: unset RADARFLOW_PLUGIN_PATH, the graph target must not load libraries"
        );
        r
    });
}

fuzz_target!(|data: &[u8]| {
    // `load_graph` refuses non-UTF-8 before the parser sees it.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (root, _) = DeTable::parse_recoverable(text);
    if names_a_library(root.get_ref()) {
        return;
    }
    let path = Path::new("fuzz-input/graph.toml");
    REGISTRY.with_borrow_mut(
        |registry| match graph::load_graph_str(text, path, registry, &[]) {
            Ok(g) => {
                let check = graph::check_report(&g);
                let problems = graph::shm_problems(&g);
                let dot = graph::to_dot(&g);
                let mermaid = graph::to_mermaid(&g);
                report(
                    "graph",
                    format_args!(
                        "ok: {} nodes, report {} B, {} shm problems, dot {} B, mermaid {} B",
                        g.nodes.len(),
                        check.len(),
                        problems.len(),
                        dot.len(),
                        mermaid.len()
                    ),
                );
            }
            Err(errors) => {
                let rendered = errors.to_string();
                report("graph", format_args!("error:\n{rendered}"));
            }
        },
    );
});
