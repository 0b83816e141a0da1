//! Graph loading tests: every class of diagnostic, and valid graphs.

use super::*;
use crate::message::{DType, PortSchema, Shape, TensorSchema};
use crate::params::{ParamKind, ParamSpec, ParamValue, Params};
use crate::plugin::{
    Flow, Inputs, NodeContext, Outputs, Plugin, PluginDescriptor, PluginError, PortSchemas,
    PortSpec,
};
use crate::registry::PluginRegistry;
use std::path::Path;

fn f32_tensor(shape: &str) -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new(
        "data",
        DType::F32,
        Shape::parse(shape).unwrap(),
    )])
}

/// A source of `f32` tensors shaped by its `shape` param.
struct Src;

impl Plugin for Src {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("src", "f32 tensors")
            .param(ParamSpec::optional(
                "shape",
                ParamKind::IntList,
                ParamValue::List(vec![ParamValue::Int(4), ParamValue::Int(4)]),
                "tensor shape",
            ))
            .param(ParamSpec::optional(
                "frames",
                ParamKind::Int,
                ParamValue::Int(10),
                "frames to make",
            ))
            .output(PortSpec::new("tensor", f32_tensor("[*, *]"), "the tensor"))
    }
    fn output_schemas(params: &Params, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let shape = params.usize_list("shape").map_err(|e| e.0)?;
        if shape.contains(&0) {
            return Err(format!("shape {shape:?} has an empty axis"));
        }
        let schema = PortSchema::tensors(vec![TensorSchema::new(
            "data",
            DType::F32,
            Shape::fixed(&shape),
        )]);
        Ok(PortSchemas::from([("tensor".to_string(), schema)]))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Src)
    }
    fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        Ok(Flow::EndOfStream)
    }
}

/// Passes 3-d `f32` tensors on; needs a `gain` in 0..=10.
struct Relay;

impl Plugin for Relay {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("relay", "passes tensors on")
            .param(ParamSpec::required("gain", ParamKind::Float, "factor").with_range(0.0, 10.0))
            .param(
                ParamSpec::optional(
                    "mode",
                    ParamKind::String,
                    ParamValue::String("lsq".into()),
                    "fit",
                )
                .with_choices(&["lsq", "robust"]),
            )
            .input(PortSpec::new("in", f32_tensor("[*, *, *]"), "values"))
            .output(PortSpec::new("out", f32_tensor("[*, *, *]"), "same values"))
    }
    fn output_schemas(_params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        Ok(PortSchemas::from([(
            "out".to_string(),
            inputs["in"].clone(),
        )]))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Relay)
    }
    fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        Ok(Flow::Continue)
    }
}

/// Takes anything.
struct AnySink;

impl Plugin for AnySink {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("any-sink", "takes anything")
            .param(ParamSpec::optional(
                "every",
                ParamKind::Int,
                ParamValue::Int(1),
                "keep one in N",
            ))
            .input(PortSpec::new("tensor", PortSchema::any(), "anything"))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(AnySink)
    }
    fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        Ok(Flow::Continue)
    }
}

/// Wants `u8 [4, 4]`.
struct U8Sink;

impl Plugin for U8Sink {
    fn descriptor() -> PluginDescriptor {
        let image = PortSchema::tensors(vec![TensorSchema::new(
            "data",
            DType::U8,
            Shape::fixed(&[4, 4]),
        )]);
        PluginDescriptor::new("u8-sink", "takes u8 images")
            .input(PortSpec::new("image", image, "an image"))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(U8Sink)
    }
    fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        Ok(Flow::Continue)
    }
}

fn registry() -> PluginRegistry {
    // Not `new()`: the environment's plugin path must not leak into tests.
    let mut r = PluginRegistry::default();
    r.register::<Src>()
        .register::<Relay>()
        .register::<AnySink>()
        .register::<U8Sink>();
    r
}

const FILE: &str = "graphs/demo.toml";

fn load_with(text: &str, overrides: &[ParamOverride]) -> Result<Graph, GraphErrors> {
    load_graph_str(text, Path::new(FILE), &mut registry(), overrides)
}

fn load(text: &str) -> Result<Graph, GraphErrors> {
    load_with(text, &[])
}

fn errors(text: &str) -> GraphErrors {
    match load(text) {
        Ok(g) => panic!("expected errors, got {g:?}"),
        Err(e) => e,
    }
}

/// The one diagnostic whose message contains `needle`.
fn find<'e>(errors: &'e GraphErrors, needle: &str) -> &'e Diagnostic {
    let found: Vec<&Diagnostic> = errors
        .iter()
        .filter(|d| d.message.contains(needle))
        .collect();
    assert_eq!(
        found.len(),
        1,
        "want one error with {needle:?} in:\n{errors}"
    );
    found[0]
}

#[track_caller]
fn assert_at(d: &Diagnostic, line: usize, column: usize, key: &str) {
    assert_eq!(d.file, Path::new(FILE), "{d}");
    assert_eq!((d.line, d.column), (line, column), "{d}");
    assert_eq!(d.key, key, "{d}");
}

const HEAD: &str = "[graph]\nname = \"demo\"\n";

#[test]
fn syntax_errors_point_at_the_bad_token() {
    let text =
        "[graph]\nname = \"demo\"\n\n[[node]]\nid = \"radar\"\nplugin = \"src\"\nrate_hz = = 3\n";
    let e = errors(text);
    let d = find(&e, "TOML syntax");
    assert_at(d, 7, 11, "");
    assert!(e.to_string().contains("demo.toml:7:11"), "{e}");
}

#[test]
fn unknown_keys_are_reported_with_a_suggestion() {
    let text = "colour = 1\n[graph]\nname = \"demo\"\ndescripton = \"x\"\n\n[[node]]\nid = \"radar\"\nplugin = \"src\"\nrate_hzz = 10.0\nqueue = { depht = 2 }\n";
    let e = errors(text);
    let d = find(&e, "unknown key `rate_hzz`");
    assert_at(d, 9, 1, "node \"radar\" rate_hzz");
    assert_eq!(d.help.as_deref(), Some("did you mean `rate_hz`?"));
    let d = find(&e, "unknown key `depht`");
    assert_at(d, 10, 11, "node \"radar\" queue.depht");
    assert_eq!(d.help.as_deref(), Some("did you mean `depth`?"));
    let d = find(&e, "[graph]: unknown key `descripton`");
    assert_at(d, 4, 1, "graph.descripton");
    assert_eq!(d.help.as_deref(), Some("did you mean `description`?"));
    let d = find(&e, "unknown key `colour`");
    assert_at(d, 1, 1, "colour");
    assert_eq!(
        d.help.as_deref(),
        Some("allowed keys: graph, runtime, node")
    );
    assert_eq!(e.len(), 4, "{e}");
}

#[test]
fn wrong_types_bad_enums_and_missing_keys_are_reported() {
    let text = "[graph]\ndescription = 3\n\n[runtime]\nmode = \"thread\"\n\n[[node]]\nplugin = \"src\"\nrate_hz = \"fast\"\n\n[[node]]\nid = \"s\"\nsync = \"latest\"\nsync_key = \"timestamp\"\ninputs = { tensor = \"radar/tensor\" }\nplugin = \"any-sink\"\n";
    let e = errors(text);
    assert_at(find(&e, "missing required key `name`"), 1, 1, "graph.name");
    assert_at(
        find(&e, "`description` must be a string"),
        2,
        15,
        "graph.description",
    );
    let d = find(
        &e,
        "`mode` = \"thread\" is not one of: \"threads\", \"processes\"",
    );
    assert_at(d, 5, 8, "runtime.mode");
    assert_eq!(d.help.as_deref(), Some("did you mean `threads`?"));
    assert_at(find(&e, "missing required key `id`"), 7, 1, "node[0].id");
    assert_at(
        find(&e, "`rate_hz` must be a number, found string \"fast\""),
        9,
        11,
        "node[0].rate_hz",
    );
    assert_at(
        find(&e, "`sync_key` only applies"),
        14,
        12,
        "node \"s\" sync_key",
    );
    assert_at(
        find(&e, "no node `radar`"),
        15,
        21,
        "node \"s\" inputs.tensor",
    );
    assert_eq!(e.len(), 7, "{e}");
}

#[test]
fn duplicate_ids_point_at_the_second_and_name_the_first() {
    let text = format!(
        "{HEAD}\n[[node]]\nid = \"radar\"\nplugin = \"src\"\n\n[[node]]\nid = \"radar\"\nplugin = \"src\"\n"
    );
    let e = errors(&text);
    let d = find(&e, "duplicate node id `radar`");
    assert_at(d, 9, 6, "node \"radar\" id");
    assert!(d.message.contains("first defined at line 5"), "{d}");
    assert_eq!(e.len(), 1, "{e}");
}

const DANGLING: &str = "[graph]
name = \"demo\"

[[node]]
id = \"radar\"
plugin = \"src\"

[[node]]
id = \"stats\"
plugin = \"any-sink\"
# a typo in the producer's id:
inputs = { tensor = \"radr/tensor\" }
";

#[test]
fn dangling_inputs_suggest_the_nearest_output() {
    let e = errors(DANGLING);
    assert_eq!(e.len(), 1, "{e}");
    let d = &e.diagnostics[0];
    assert_at(d, 12, 21, "node \"stats\" inputs.tensor");
    let want = "error: node `stats`: input `tensor` = \"radr/tensor\": no node `radr`
  --> graphs/demo.toml:12:21
   |
12 | inputs = { tensor = \"radr/tensor\" }
   |                     ^^^^^^^^^^^^^
   = help: did you mean `radar/tensor`?

1 error in graphs/demo.toml";
    assert_eq!(e.to_string(), want);

    let e = errors(&DANGLING.replace("radr/tensor", "radar/tensr"));
    let d = find(&e, "node `radar` has no output `tensr`");
    assert_eq!(d.help.as_deref(), Some("did you mean `radar/tensor`?"));
    let e = errors(&DANGLING.replace("radr/tensor", "radar"));
    let d = find(&e, "expected \"node/port\"");
    assert_eq!(d.help.as_deref(), Some("did you mean `radar/tensor`?"));
}

#[test]
fn unknown_plugins_list_the_known_ones() {
    let text = format!("{HEAD}\n[[node]]\nid = \"radar\"\nplugin = \"scr\"\n");
    let e = errors(&text);
    let d = find(&e, "unknown plugin `scr`");
    assert_at(d, 6, 10, "node \"radar\" plugin");
    assert!(
        d.message
            .contains("known plugins: any-sink, relay, src, u8-sink"),
        "{d}"
    );
    assert_eq!(d.help.as_deref(), Some("did you mean `src`?"));
    assert_eq!(e.len(), 1, "{e}");
}

#[test]
fn ports_self_feeds_and_unconnected_inputs_are_checked() {
    let text = format!(
        "{HEAD}
[[node]]
id = \"radar\"
plugin = \"src\"
rate_hz = 5
inputs = {{ x = \"radar/tensor\" }}

[[node]]
id = \"r\"
plugin = \"relay\"
params = {{ gain = 1.0 }}
rate_hz = 5
inputs = {{ in = \"r/out\" }}

[[node]]
id = \"stats\"
plugin = \"any-sink\"
inputs = {{ tensr = \"radar/tensor\" }}

[[node]]
id = \"lonely\"
plugin = \"any-sink\"
"
    );
    let e = errors(&text);
    let d = find(&e, "plugin `src` has no input `x`");
    assert_at(d, 8, 12, "node \"radar\" inputs.x");
    assert!(d.help.as_deref().unwrap().contains("source"), "{d}");
    assert_at(
        find(&e, "a node cannot feed itself"),
        15,
        17,
        "node \"r\" inputs.in",
    );
    assert_at(
        find(&e, "`rate_hz` only applies to sources"),
        14,
        11,
        "node \"r\" rate_hz",
    );
    let d = find(&e, "plugin `any-sink` has no input `tensr`");
    assert_eq!(d.help.as_deref(), Some("did you mean `tensor`?"));
    assert_at(
        find(&e, "node `stats`: input `tensor` is not connected"),
        20,
        10,
        "node \"stats\" inputs.tensor",
    );
    let d = find(&e, "node `lonely`: input `tensor` is not connected");
    assert_at(d, 22, 1, "node \"lonely\" inputs.tensor");
    assert!(d.help.as_deref().unwrap().contains("radar/tensor"), "{d}");
    assert_eq!(e.len(), 6, "{e}");
}

#[test]
fn cycles_are_reported_once_with_their_nodes_in_order() {
    let text = format!(
        "{HEAD}
[[node]]
id = \"a\"
plugin = \"relay\"
params = {{ gain = 1 }}
inputs = {{ in = \"c/out\" }}

[[node]]
id = \"b\"
plugin = \"relay\"
params = {{ gain = 1 }}
inputs = {{ in = \"a/out\" }}

[[node]]
id = \"c\"
plugin = \"relay\"
params = {{ gain = 1 }}
inputs = {{ in = \"b/out\" }}
"
    );
    let e = errors(&text);
    assert_eq!(e.len(), 1, "{e}");
    let d = find(&e, "a -> b -> c -> a");
    assert_at(d, 8, 17, "node \"a\" inputs.in");
    assert!(d.message.contains("closes a cycle"), "{d}");
}

#[test]
fn schema_mismatches_name_both_sides() {
    let text = format!(
        "{HEAD}
[[node]]
id = \"radar\"
plugin = \"src\"

[[node]]
id = \"img\"
plugin = \"u8-sink\"
inputs = {{ image = \"radar/tensor\" }}

[[node]]
id = \"r\"
plugin = \"relay\"
params = {{ gain = 2.0 }}
inputs = {{ in = \"radar/tensor\" }}

[[node]]
id = \"after\"
plugin = \"any-sink\"
inputs = {{ tensor = \"r/out\" }}
"
    );
    let e = errors(&text);
    let d = find(&e, "node `img`: input `image`");
    assert_at(d, 11, 20, "node \"img\" inputs.image");
    assert!(d.message.contains("data: u8 [4, 4]"), "{d}");
    assert!(d.message.contains("data: f32 [4, 4]"), "{d}");
    assert!(d.message.contains("(from \"radar/tensor\")"), "{d}");
    // [4, 4] is 2-d, the relay wants 3-d; the sink after it is not blamed.
    let d = find(&e, "node `r`: input `in`");
    assert!(d.message.contains("f32 [*, *, *]"), "{d}");
    assert_eq!(e.len(), 2, "{e}");

    // The same graph is fine with a 3-d shape into the relay.
    let ok = text
        .replace(
            "plugin = \"src\"\n",
            "plugin = \"src\"\nparams = { shape = [2, 3, 4] }\n",
        )
        .replace(
            "[[node]]\nid = \"img\"\nplugin = \"u8-sink\"\ninputs = { image = \"radar/tensor\" }\n",
            "",
        );
    load(&ok).unwrap();
}

#[test]
fn plugin_errors_from_output_schemas_point_at_the_node() {
    let text = format!(
        "{HEAD}\n[[node]]\nid = \"radar\"\nplugin = \"src\"\nparams = {{ shape = [0, 4] }}\n"
    );
    let e = errors(&text);
    let d = find(&e, "has an empty axis");
    assert_at(d, 4, 1, "node \"radar\"");
}

#[test]
fn missing_params_point_at_the_params_table_or_node() {
    let text = format!(
        "{HEAD}
[[node]]
id = \"radar\"
plugin = \"src\"
params = {{ shape = [1, 2, 3] }}

[[node]]
id = \"r\"
plugin = \"relay\"
params = {{ mode = \"robust\" }}
inputs = {{ in = \"radar/tensor\" }}

[[node]]
id = \"r2\"
plugin = \"relay\"
inputs = {{ in = \"radar/tensor\" }}
"
    );
    let e = errors(&text);
    let found: Vec<&Diagnostic> = e
        .iter()
        .filter(|d| d.message.contains("missing required param `gain`"))
        .collect();
    assert_eq!(found.len(), 2, "{e}");
    assert_at(found[0], 12, 10, "node \"r\" params.gain");
    assert_at(found[1], 15, 1, "node \"r2\" params.gain");
    assert_eq!(e.len(), 2, "{e}");
}

#[test]
fn mistyped_params_point_at_their_value() {
    let text = format!(
        "{HEAD}
[[node]]
id = \"radar\"
plugin = \"src\"
params = {{ frames = \"ten\", shape = [2, 3, 4], framez = 1 }}

[[node]]
id = \"r\"
plugin = \"relay\"
params = {{ gain = 11, mode = \"ransac\" }}
inputs = {{ in = \"radar/tensor\" }}
"
    );
    let e = errors(&text);
    let d = find(&e, "param `frames` must be an integer, found string");
    assert_at(d, 7, 21, "node \"radar\" params.frames");
    assert_eq!(
        find(&e, "= \"ransac\" is not one of").help.as_deref(),
        Some("`mode`: fit")
    );
    let d = find(&e, "has no param `framez`");
    assert_at(d, 7, 47, "node \"radar\" params.framez");
    assert_eq!(d.help.as_deref(), Some("did you mean `frames`?"));
    assert_at(find(&e, "outside 0..=10"), 12, 19, "node \"r\" params.gain");
    assert_at(
        find(&e, "is not one of: lsq, robust"),
        12,
        30,
        "node \"r\" params.mode",
    );
    assert_eq!(e.len(), 4, "{e}");
}

const VALID: &str = "[graph]
name = \"radar-depth\"
description = \"test graph\"

[[node]]
id = \"stats\"
plugin = \"any-sink\"
inputs = { tensor = { from = \"relay-1/out\", depth = 8, policy = \"drop_oldest\" } }

[[node]]
id = \"relay-1\"
plugin = \"relay\"
params = { gain = 2 }
queue = { depth = 2 }
inputs = { in = \"radar/tensor\" }
restart = \"on-failure\"
max_restarts = 5

[[node]]
id = \"radar\"
plugin = \"src\"
params = { shape = [128, 16, 128] }
rate_hz = 10
";

#[test]
fn valid_graphs_resolve_with_defaults_and_topo_order() {
    let g = load(VALID).unwrap();
    assert_eq!(g.name, "radar-depth");
    assert_eq!(g.description, "test graph");
    assert_eq!(g.file, Path::new(FILE));
    assert_eq!(g.runtime.mode, RuntimeMode::Threads);
    assert_eq!(g.runtime.log_level, "info");
    let ids: Vec<&str> = g.nodes.iter().map(|n| n.id.as_str()).collect();
    assert_eq!(ids, ["stats", "relay-1", "radar"]);
    assert_eq!(g.topo_order, vec![2, 1, 0]);

    let radar = g.node("radar").unwrap();
    assert_eq!(radar.rate, SourceRate::Hz(10.0));
    assert_eq!(radar.params.get("frames"), Some(&ParamValue::Int(10)));
    assert_eq!((radar.location.line, radar.location.column), (19, 1));
    assert_eq!(
        radar.output_schemas["tensor"].to_string(),
        "{data: f32 [128, 16, 128]}"
    );

    let relay = g.node("relay-1").unwrap();
    assert_eq!(relay.params.get("gain"), Some(&ParamValue::Float(2.0)));
    assert_eq!(
        relay.params.get("mode"),
        Some(&ParamValue::String("lsq".into()))
    );
    assert_eq!(relay.inputs.len(), 1);
    assert_eq!(relay.inputs[0].from_node, 2);
    assert_eq!(relay.inputs[0].from_port, "tensor");
    assert_eq!(
        relay.inputs[0].queue,
        QueueConfig {
            depth: 2,
            policy: QueuePolicy::Block,
            spin: false,
        }
    );
    assert_eq!(
        relay.restart,
        RestartPolicy::OnFailure {
            max_restarts: 5,
            backoff_ms: 100
        }
    );
    assert_eq!(relay.sync, SyncPolicy::Exact(SyncKey::Sequence));
    assert_eq!(relay.output_schemas["out"], radar.output_schemas["tensor"]);

    let stats = g.node("stats").unwrap();
    assert_eq!(stats.rate, SourceRate::Unlimited);
    assert_eq!(stats.restart, RestartPolicy::Never);
    assert!(!stats.isolate);
    assert_eq!(
        stats.inputs[0].queue,
        QueueConfig {
            depth: 8,
            policy: QueuePolicy::DropOldest,
            spin: false,
        }
    );
    assert_eq!(
        stats.input_schemas["tensor"],
        radar.output_schemas["tensor"]
    );
    assert!(stats.output_schemas.is_empty());
}

#[test]
fn runtime_table_and_plugin_path_are_read() {
    let text = format!(
        "{HEAD}[runtime]\nmode = \"processes\"\nplugin_path = [\"plugins/lib\"]\nlog_level = \"debug\"\n\n[[node]]\nid = \"radar\"\nplugin = \"src\"\nisolate = true\nsync = \"latest\"\n"
    );
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("graphs/demo.toml");
    let lib = dir.path().join("graphs/plugins/lib");
    std::fs::create_dir_all(&lib).unwrap();
    let mut reg = registry();
    let g = load_graph_str(&text, &file, &mut reg, &[]).unwrap();
    assert_eq!(g.runtime.mode, RuntimeMode::Processes);
    assert_eq!(g.runtime.log_level, "debug");
    assert_eq!(g.runtime.plugin_path, vec![lib.clone()]);
    assert_eq!(reg.search_path()[0], lib);
    assert!(g.nodes[0].isolate);
    assert_eq!(g.nodes[0].sync, SyncPolicy::Latest);
}

#[test]
fn a_plugin_path_folder_that_is_not_there_is_an_error_naming_it() {
    // Issue 14: a `plugin_path` folder that does not exist was ignored.
    let text = format!(
        "{HEAD}[runtime]\nplugin_path = [\"plugins/lib\"]\n\n[[node]]\nid = \"radar\"\nplugin = \"src\"\n"
    );
    let e = errors(&text);
    let d = find(&e, "plugin_path folder");
    assert_eq!(
        d.message,
        "[runtime]: plugin_path folder \"plugins/lib\" (graphs/plugins/lib) cannot be read: No such file or directory (os error 2)"
    );
    assert_at(d, 4, 16, "runtime.plugin_path");
    // A file where a folder should be.
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("plugins")).unwrap();
    std::fs::write(dir.path().join("plugins/lib"), "").unwrap();
    let e = load_graph_str(&text, &dir.path().join("g.toml"), &mut registry(), &[]).unwrap_err();
    assert!(
        e.to_string().contains("plugins/lib) is not a folder"),
        "{e}"
    );
}

#[test]
fn overrides_replace_file_values_and_are_checked() {
    let set = |s: &str| ParamOverride::parse(s).unwrap();
    let g = load_with(VALID, &[set("radar.frames=3"), set("relay-1.gain=4.5")]).unwrap();
    assert_eq!(
        g.node("radar").unwrap().params.get("frames"),
        Some(&ParamValue::Int(3))
    );
    assert_eq!(
        g.node("relay-1").unwrap().params.get("gain"),
        Some(&ParamValue::Float(4.5))
    );

    let e = load_with(
        VALID,
        &[
            set("radr.frames=3"),
            set("radar.framez=3"),
            set("radar.frames=ten"),
            set("relay-1.gain=20"),
        ],
    )
    .unwrap_err();
    assert_eq!(e.len(), 4, "{e}");
    let d = find(&e, "`--set radr.frames`: no node `radr`");
    assert_eq!(
        (d.line, d.column, d.key.as_str()),
        (0, 0, "--set radr.frames")
    );
    assert_eq!(d.help.as_deref(), Some("did you mean `radar`?"));
    let d = find(
        &e,
        "`--set radar.framez`: plugin `src` has no param `framez`",
    );
    assert_eq!(d.help.as_deref(), Some("did you mean `frames`?"));
    let d = find(
        &e,
        "`--set radar.frames`: param `frames` must be an integer, found string `\"ten\"`",
    );
    assert_eq!(d.key, "--set radar.frames");
    find(
        &e,
        "`--set relay-1.gain`: param `gain` = 20 is outside 0..=10",
    );
    assert!(
        e.to_string()
            .contains("--> command line: --set radr.frames"),
        "{e}"
    );
}

#[test]
fn many_mistakes_are_reported_in_one_go() {
    let text = "[graph]
name = \"demo\"

[[node]]
id = \"radar\"
plugin = \"src\"
params = { frames = \"ten\" }
rate_hzz = 10

[[node]]
id = \"radar\"
plugin = \"src\"

[[node]]
id = \"stats\"
plugin = \"any-snk\"
inputs = { tensor = \"radar/tensor\" }

[[node]]
id = \"r\"
plugin = \"relay\"
params = { gain = 1 }
inputs = { in = \"radr/tensor\" }
queue = { depth = 0 }
";
    let e = errors(text);
    assert_at(
        find(&e, "param `frames` must be an integer"),
        7,
        21,
        "node \"radar\" params.frames",
    );
    assert_at(
        find(&e, "unknown key `rate_hzz`"),
        8,
        1,
        "node \"radar\" rate_hzz",
    );
    assert_at(
        find(&e, "duplicate node id `radar`"),
        11,
        6,
        "node \"radar\" id",
    );
    assert_at(
        find(&e, "unknown plugin `any-snk`"),
        16,
        10,
        "node \"stats\" plugin",
    );
    assert_at(find(&e, "no node `radr`"), 23, 17, "node \"r\" inputs.in");
    assert_at(
        find(&e, "`depth` must be in 1..=65536"),
        24,
        19,
        "node \"r\" queue.depth",
    );
    assert_eq!(e.len(), 6, "{e}");
    // In file order, all rendered, with the count at the end.
    let lines: Vec<usize> = e.iter().map(|d| d.line).collect();
    assert_eq!(lines, [7, 8, 11, 16, 23, 24]);
    assert!(
        e.to_string().ends_with("6 errors in graphs/demo.toml"),
        "{e}"
    );
}

#[test]
fn unreadable_files_are_one_error_naming_the_path() {
    let path = Path::new("/nonexistent/radarflow/graph.toml");
    let e = load_graph(path, &mut registry(), &[]).unwrap_err();
    assert_eq!(e.len(), 1);
    assert!(
        e.to_string()
            .contains("cannot read graph file /nonexistent/radarflow/graph.toml"),
        "{e}"
    );
}

#[test]
fn load_graph_reads_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("g.toml");
    std::fs::write(&path, VALID).unwrap();
    let g = load_graph(&path, &mut registry(), &[]).unwrap();
    assert_eq!(g.file, path);
    assert_eq!(g.dir(), dir.path());
}

#[test]
fn dot_and_mermaid_show_nodes_and_edges() {
    let g = load(VALID).unwrap();
    let dot = to_dot(&g);
    assert!(dot.starts_with("digraph \"radar-depth\" {"), "{dot}");
    assert!(
        dot.contains("\"relay-1\" [label=\"relay-1\\n(relay)\"];"),
        "{dot}"
    );
    assert!(
        dot.contains("\"radar\" [label=\"radar\\n(src)\", shape=invhouse"),
        "{dot}"
    );
    assert!(
        dot.contains("\"stats\" [label=\"stats\\n(any-sink)\", shape=house"),
        "{dot}"
    );
    assert!(
        dot.contains("\"radar\" -> \"relay-1\" [label=\"tensor -> in\\nblock/2\"];"),
        "{dot}"
    );
    assert!(
        dot.contains("\"relay-1\" -> \"stats\" [label=\"out -> tensor\\ndrop_oldest/8\"];"),
        "{dot}"
    );
    assert!(dot.trim_end().ends_with('}'));

    let mm = to_mermaid(&g);
    assert!(mm.starts_with("flowchart LR\n"), "{mm}");
    assert!(mm.contains("n2([\"radar<br/>(src)\"])"), "{mm}");
    assert!(mm.contains("n1[\"relay-1<br/>(relay)\"]"), "{mm}");
    assert!(mm.contains("n0[[\"stats<br/>(any-sink)\"]]"), "{mm}");
    assert!(
        mm.contains("n2 -->|\"tensor -> in<br/>block/2\"| n1"),
        "{mm}"
    );
    assert!(
        mm.contains("n1 -->|\"out -> tensor<br/>drop_oldest/8\"| n0"),
        "{mm}"
    );
    assert!(
        mm.contains("class n2 source;") && mm.contains("class n0 sink;"),
        "{mm}"
    );
}

#[test]
fn check_report_sizes_every_queue() {
    let text = VALID.replace("queue = { depth = 2 }", "queue = { depth = 4 }");
    let g = load(&text).unwrap();
    let mem = edge_memory(&g);
    assert_eq!(mem.len(), 2);
    // stats <- relay-1: f32 [128, 16, 128] = 1 MiB, depth 8 -> 9 MiB.
    assert_eq!(mem[0].message, report::MessageSize::Fixed(1_048_576));
    assert_eq!(mem[0].queue_bytes, Some(9 * 1_048_576));
    // relay-1 <- radar: depth 4 -> 5 MiB.
    assert_eq!((mem[1].from_node, mem[1].to_node), (2, 1));
    assert_eq!(mem[1].queue_bytes, Some(5 * 1_048_576));

    let report = check_report(&g);
    let row = report
        .lines()
        .find(|l| l.contains("radar/tensor  relay-1/in"))
        .unwrap();
    let cells: Vec<&str> = row
        .split("  ")
        .map(str::trim)
        .filter(|c| !c.is_empty())
        .collect();
    assert_eq!(
        cells,
        [
            "radar/tensor",
            "relay-1/in",
            "block/4",
            "1 MiB",
            "5 MiB (5242880 B)"
        ]
    );
    assert!(report.contains("9 MiB (9437184 B)"), "{report}");
    assert!(
        report.contains("total queue memory: 14 MiB (14680064 B)"),
        "{report}"
    );
    assert!(report.contains("frames = 10  (default)"), "{report}");
    assert!(report.contains("shape = [128, 16, 128]\n"), "{report}");
    assert!(
        report.contains("tensor: {data: f32 [128, 16, 128]}"),
        "{report}"
    );
    assert!(report.contains("(built in)"), "{report}");
    assert!(
        report.contains("in <- radar/tensor  queue block/4"),
        "{report}"
    );
}

#[test]
fn bounded_and_open_shapes_are_sized_as_max_or_dynamic() {
    use report::MessageSize;
    let bounded = PortSchema::tensors(vec![TensorSchema::new(
        "d",
        DType::F32,
        Shape::parse("[<=10]").unwrap(),
    )]);
    assert_eq!(MessageSize::of(&bounded), MessageSize::Max(40));
    assert_eq!(MessageSize::of(&f32_tensor("[*]")), MessageSize::Dynamic);
    assert_eq!(MessageSize::of(&PortSchema::any()), MessageSize::Dynamic);
    assert_eq!(report::human_bytes(1536), "1.5 KiB");
    assert_eq!(report::human_bytes(12), "12 B");
}

/// Stand-ins for the built-in plugins, with their descriptors, to check the
/// `tests/graphs/broken.toml` fixture of the CLI tests.
mod builtins {
    use super::*;

    pub struct TensorSource;
    impl Plugin for TensorSource {
        fn descriptor() -> PluginDescriptor {
            PluginDescriptor::new("tensor-source", "")
                .param(ParamSpec::optional(
                    "shape",
                    ParamKind::IntList,
                    ParamValue::List(vec![ParamValue::Int(4), ParamValue::Int(4)]),
                    "",
                ))
                .param(ParamSpec::optional(
                    "frames",
                    ParamKind::Int,
                    ParamValue::Int(10),
                    "",
                ))
                .param(
                    ParamSpec::optional(
                        "dtype",
                        ParamKind::String,
                        ParamValue::String("f32".into()),
                        "",
                    )
                    .with_choices(&["f32", "u8"]),
                )
                .param(ParamSpec::optional(
                    "value",
                    ParamKind::Float,
                    ParamValue::Float(0.0),
                    "",
                ))
                .param(ParamSpec::optional(
                    "step",
                    ParamKind::Float,
                    ParamValue::Float(1.0),
                    "",
                ))
                .output(PortSpec::new("tensor", f32_tensor("[*, *]"), ""))
        }
        fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
            Ok(TensorSource)
        }
        fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
            Ok(Flow::EndOfStream)
        }
    }

    pub struct Affine;
    impl Plugin for Affine {
        fn descriptor() -> PluginDescriptor {
            PluginDescriptor::new("affine", "")
                .param(ParamSpec::optional(
                    "scale",
                    ParamKind::Float,
                    ParamValue::Float(1.0),
                    "",
                ))
                .param(ParamSpec::optional(
                    "offset",
                    ParamKind::Float,
                    ParamValue::Float(0.0),
                    "",
                ))
                .input(PortSpec::new("in", f32_tensor("[*, *]"), ""))
                .output(PortSpec::new("out", f32_tensor("[*, *]"), ""))
        }
        fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
            Ok(Affine)
        }
        fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
            Ok(Flow::Continue)
        }
    }

    pub struct StatsSink;
    impl Plugin for StatsSink {
        fn descriptor() -> PluginDescriptor {
            PluginDescriptor::new("stats-sink", "")
                .param(ParamSpec::optional(
                    "output",
                    ParamKind::String,
                    ParamValue::String(String::new()),
                    "",
                ))
                .param(ParamSpec::optional(
                    "every",
                    ParamKind::Int,
                    ParamValue::Int(1),
                    "",
                ))
                .input(PortSpec::new("tensor", PortSchema::any(), ""))
        }
        fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
            Ok(StatsSink)
        }
        fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
            Ok(Flow::Continue)
        }
    }
}

#[test]
fn the_broken_fixture_reports_every_listed_mistake() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/graphs/broken.toml");
    let mut reg = PluginRegistry::default();
    reg.register::<builtins::TensorSource>()
        .register::<builtins::Affine>()
        .register::<builtins::StatsSink>();
    let e = load_graph(&path, &mut reg, &[]).unwrap_err();
    let text = std::fs::read_to_string(&path).unwrap();
    // The header comment lists `line N: needle` for each mistake.
    let listed: Vec<(usize, &str)> = text
        .lines()
        .filter_map(|l| l.strip_prefix("#   line "))
        .map(|l| {
            let (n, rest) = l.split_once(": ").unwrap();
            (
                n.parse().unwrap(),
                rest.split(" -- ").nth(1).unwrap().trim(),
            )
        })
        .collect();
    assert!(listed.len() >= 6, "{listed:?}");
    for (line, needle) in &listed {
        let d = e
            .iter()
            .find(|d| d.message.contains(needle))
            .unwrap_or_else(|| panic!("no error with {needle:?} in:\n{e}"));
        assert_eq!(d.line, *line, "{d}");
    }
    assert_eq!(e.len(), listed.len(), "{e}");
}

#[test]
fn shm_budget_and_spin_parse_and_size_the_edges_between_processes() {
    let text = "[graph]\nname = \"p\"\n[runtime]\nmode = \"processes\"\nshm_budget = 256\n\n[[node]]\nid = \"radar\"\nplugin = \"src\"\n\n[[node]]\nid = \"s\"\nplugin = \"any-sink\"\ninputs = { tensor = { from = \"radar/tensor\", depth = 2, spin = true } }\n";
    let g = load(text).unwrap();
    assert_eq!(g.runtime.shm_budget, Some(256));
    assert!(g.nodes[1].inputs[0].queue.spin);
    let m = super::shm_memory(&g);
    assert_eq!(m.len(), 1);
    // One 64-byte message; 1 reader x (2 + 3) + 2 loans.
    assert_eq!((m[0].slots, m[0].bytes), (7, Some(448)));
    let problems = super::shm_problems(&g);
    assert_eq!(problems.len(), 1);
    assert!(
        problems[0].contains("need 448 B (448 B) of shared memory, over [runtime] shm_budget = 256 B (256 B): radar/tensor 448 B"),
        "{problems:?}"
    );
    assert!(
        super::check_report(&g)
            .contains("total shared memory: 448 B (448 B), budget 256 B (256 B): OVER")
    );

    let bad = text.replace("= 256", "= \"2 parsecs\"");
    let e = errors(&bad);
    find(&e, "unknown unit `parsecs`");
    let bad = text.replace("spin = true", "spin = 1");
    find(&errors(&bad), "`spin` must be `true` or `false`");
}

#[test]
fn byte_sizes_parse_with_binary_and_decimal_units() {
    use super::parse::parse_bytes;
    assert_eq!(parse_bytes("4096"), Ok(4096));
    assert_eq!(parse_bytes("512MiB"), Ok(512 << 20));
    assert_eq!(parse_bytes("1.5 GiB"), Ok(3 << 29));
    assert_eq!(parse_bytes("2GB"), Ok(2_000_000_000));
    assert!(parse_bytes("0").is_err());
    assert!(parse_bytes("MiB").is_err());
}

/// A `src -> any-sink` graph whose nodes have the given ids.
fn two_nodes(src: &str, sink: &str) -> String {
    format!(
        "{HEAD}\n[[node]]\nid = \"{src}\"\nplugin = \"src\"\n\n[[node]]\nid = \"{sink}\"\nplugin = \"any-sink\"\ninputs = {{ tensor = \"{src}/tensor\" }}\n"
    )
}

#[test]
fn a_node_id_of_65536_characters_is_reported_without_a_panic() {
    // Issue 14: `check` panicked in the edge table ("Formatting argument
    // out of range": a format width above u16::MAX).
    let long = "a".repeat(65_536);
    let g = load(&two_nodes(&long, "sink")).unwrap();
    let report = check_report(&g);
    let row = report
        .lines()
        .find(|l| l.contains("/tensor  sink/tensor"))
        .unwrap_or_else(|| panic!("no edge row in the report"));
    assert!(row.starts_with(&format!("  {long}/tensor  sink/tensor")));
    // Other rows are padded to the column cap, not to the long id: the
    // report stays about as large as its text.
    let edges = report.split("\nedges:\n").nth(1).unwrap();
    let header = edges.lines().next().unwrap();
    assert!(header.len() < 200, "{header}");
    assert!(report.len() < 5 * long.len(), "{}", report.len());
    // The same id, badly referenced, makes a diagnostic that renders.
    let bad = two_nodes(&long, "sink").replace(&format!("\"{long}/tensor\""), "\"x/tensor\"");
    let e = errors(&bad);
    let text = e.to_string();
    assert!(text.contains("no node `x`"), "{text}");
}

#[test]
fn suggestions_are_capped_in_word_length_and_candidates() {
    use super::diagnostic::{MAX_CANDIDATES, MAX_SUGGEST_CHARS, Suggester, closest};
    // Issue 14: a 100,000-character reference against an id of the same
    // length took 34 s to compare.
    let id = "b".repeat(100_000);
    let mut reference = id.clone();
    reference.replace_range(..1, "c");
    let t = std::time::Instant::now();
    assert_eq!(closest(&reference, [id.as_str()]), None);
    let word = "x".repeat(MAX_SUGGEST_CHARS + 1);
    assert_eq!(closest(&word, [&word[1..]]), None);
    // A word at the cap still gets its suggestion.
    let word = "x".repeat(MAX_SUGGEST_CHARS);
    assert_eq!(closest(&word, [&word[1..]]), Some(&word[1..]));
    // Past MAX_CANDIDATES plausible candidates, no more are compared.
    let mut many: Vec<String> = (0..MAX_CANDIDATES + 10)
        .map(|i| format!("q{i:08}"))
        .collect();
    many.push("target-id".into());
    let last = many.last().unwrap().clone();
    let typo = "targt-id";
    assert_eq!(closest(typo, many.iter().map(String::as_str)), None);
    assert_eq!(
        closest(typo, many.iter().rev().map(String::as_str)),
        Some(last.as_str())
    );
    // One budget for a whole load: spent, no more suggestions.
    let s = Suggester::new();
    let ids: Vec<String> = (0..MAX_CANDIDATES).map(|i| format!("{i:060}")).collect();
    let mut answered = 0;
    for _ in 0..100 {
        if s.closest(&format!("{:059}", 1), ids.iter().map(String::as_str))
            .is_some()
        {
            answered += 1;
        }
    }
    assert!((1..100).contains(&answered), "{answered}");
    assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());

    // End to end: the graph of the finding loads (with its error) at once.
    let text = two_nodes(&id, "sink").replace(
        &format!("\"{id}/tensor\""),
        &format!("\"{reference}/tensor\""),
    );
    let t = std::time::Instant::now();
    let e = errors(&text);
    assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
    let d = find(&e, "no node `c");
    assert_eq!(d.help, None, "{d}");
}

/// `n` nodes: a chain `src -> relay x (n/2 - 2) -> any-sink`, then sinks
/// fed by the source (fan-out), in one file.
fn big_graph(n: usize) -> String {
    let mut s = String::from(HEAD);
    s.push_str("\n[[node]]\nid = \"n0\"\nplugin = \"src\"\nparams = { shape = [2, 2, 2] }\n");
    let chain = n / 2;
    for i in 1..chain - 1 {
        let from = if i == 1 {
            "n0/tensor".to_string()
        } else {
            format!("n{}/out", i - 1)
        };
        s.push_str(&format!(
            "\n[[node]]\nid = \"n{i}\"\nplugin = \"relay\"\nparams = {{ gain = 1.0 }}\ninputs = {{ in = \"{from}\" }}\n"
        ));
    }
    s.push_str(&format!(
        "\n[[node]]\nid = \"n{}\"\nplugin = \"any-sink\"\ninputs = {{ tensor = \"n{}/out\" }}\n",
        chain - 1,
        chain - 2
    ));
    for i in chain..n {
        s.push_str(&format!(
            "\n[[node]]\nid = \"n{i}\"\nplugin = \"any-sink\"\ninputs = {{ tensor = \"n0/tensor\" }}\n"
        ));
    }
    s
}

#[test]
fn loading_and_reporting_are_linear_in_graph_size() {
    // Issue 14: a 40k-node chain took 17 s, 100k sinks on one source 77 s
    // (per-node scans of every edge). Four times the nodes must cost about
    // four times the time (quadratic: sixteen); each size is timed as the
    // best of three to steady the ratio.
    let time = |n: usize| {
        let text = big_graph(n);
        (0..3)
            .map(|_| {
                let t = std::time::Instant::now();
                let g = load(&text).unwrap();
                assert_eq!(g.nodes.len(), n);
                let report = check_report(&g);
                assert!(report.contains(&format!("{n} nodes")));
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let small = time(5_000);
    let large = time(20_000);
    assert!(
        large < 8.0 * small,
        "5k nodes: {small:.2} s, 20k nodes: {large:.2} s (linear: 4x, quadratic: 16x)"
    );
}

#[test]
fn non_utf8_graph_files_name_the_line_and_byte_offset() {
    // Issue 14: "stream did not contain valid UTF-8", no line or offset.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("latin1.toml");
    let mut bytes = b"[graph]\nname = \"demo\"\ndescription = \"caf".to_vec();
    bytes.push(0xe9); // Latin-1 `é`
    bytes.extend_from_slice(b"\"\n");
    std::fs::write(&path, &bytes).unwrap();
    let e = load_graph(&path, &mut registry(), &[]).unwrap_err();
    assert_eq!(e.len(), 1, "{e}");
    let d = &e.diagnostics[0];
    assert_eq!((d.line, d.column), (3, 19), "{d}");
    assert!(
        d.message
            .contains("is not valid UTF-8: byte 0xe9 at byte offset 40"),
        "{d}"
    );
    let text = e.to_string();
    assert!(text.contains("latin1.toml:3:19"), "{text}");
    assert!(text.contains("3 | description = \"caf"), "{text}");
}

#[test]
fn non_finite_float_params_are_refused_with_node_param_and_value() {
    // Issue 14: `check` and `run` accepted NaN and inf floats.
    let text = format!(
        "{HEAD}\n[[node]]\nid = \"radar\"\nplugin = \"src\"\nparams = {{ shape = [2, 2, 2] }}\n\n[[node]]\nid = \"gain\"\nplugin = \"relay\"\nparams = {{ gain = nan }}\ninputs = {{ in = \"radar/tensor\" }}\n"
    );
    let e = errors(&text);
    let d = find(&e, "must be a finite number");
    assert_eq!(
        d.message,
        "node `gain`: param `gain` must be a finite number, found `NaN`"
    );
    assert_at(d, 12, 19, "node \"gain\" params.gain");
    // From `--set`: the override is named.
    let ok = text.replace("gain = nan", "gain = 1.0");
    let o = ParamOverride::parse("gain.gain=inf").unwrap();
    let e = load_with(&ok, &[o]).unwrap_err();
    let d = find(&e, "must be a finite number");
    assert_eq!(
        d.message,
        "`--set gain.gain`: param `gain` must be a finite number, found `inf`"
    );
    assert_eq!(d.key, "--set gain.gain");
}

#[test]
fn threads_mode_queues_over_the_memory_budget_are_refused_with_the_numbers() {
    // Issue 14: `check` passed a threads-mode graph whose queues need
    // 238 GiB; `run` aborted on a 32 GB allocation.
    let text = format!(
        "{HEAD}\n[[node]]\nid = \"radar\"\nplugin = \"src\"\nparams = {{ shape = [1024, 1024] }}\n\n[[node]]\nid = \"sink\"\nplugin = \"any-sink\"\ninputs = {{ tensor = {{ from = \"radar/tensor\", depth = 60000 }} }}\n\n[[node]]\nid = \"small\"\nplugin = \"any-sink\"\ninputs = {{ tensor = \"radar/tensor\" }}\n"
    );
    let e = errors(&text);
    assert_eq!(e.len(), 1, "{e}");
    let d = &e.diagnostics[0];
    // 4 MiB x 60001 = 234.4 GiB, plus 4 MiB x 5 = 20 MiB.
    let total: u64 = 4 * 1024 * 1024 * (60_001 + 5);
    assert_eq!(
        d.message,
        format!(
            "the queues of this process need 234.4 GiB ({total} B), over [runtime] memory_budget = 4 GiB (4294967296 B, the default): radar/tensor -> sink/tensor 4 MiB x (60000 + 1) = 234.4 GiB, radar/tensor -> small/tensor 4 MiB x (4 + 1) = 20 MiB"
        )
    );
    // At the largest queue's input.
    assert_at(d, 12, 30, "node \"sink\" inputs.tensor");
    assert!(d.help.as_ref().unwrap().contains("memory_budget"), "{d}");

    // A budget that holds it passes, and the report shows it.
    let raised = text.replace(
        HEAD,
        &format!("{HEAD}[runtime]\nmemory_budget = \"300GiB\"\n"),
    );
    let g = load(&raised).unwrap();
    assert_eq!(g.runtime.memory_budget(), 300 << 30);
    assert!(
        check_report(&g).contains("; memory budget 300 GiB (322122547200 B)\n"),
        "{}",
        check_report(&g)
    );
    // A written budget is named as such.
    let lowered = text.replace(HEAD, &format!("{HEAD}[runtime]\nmemory_budget = 1000\n"));
    let e = errors(&lowered);
    assert!(
        e.diagnostics[0]
            .message
            .contains("over [runtime] memory_budget = 1000 B (1000 B): "),
        "{e}"
    );
    // Processes mode: the queues are shared memory, under shm_budget.
    let processes = text.replace(HEAD, &format!("{HEAD}[runtime]\nmode = \"processes\"\n"));
    let g = load(&processes).unwrap();
    assert!(super::in_process_edges(&g).is_empty());
    // A bad budget is a bad value, at its span.
    let bad = text.replace(HEAD, &format!("{HEAD}[runtime]\nmemory_budget = -1\n"));
    let e = errors(&bad);
    let d = find(&e, "`memory_budget` must be a positive number of bytes");
    assert_at(d, 4, 17, "runtime.memory_budget");
}

#[test]
fn any_bytes_load_to_a_graph_or_diagnostics_without_a_panic() {
    // The bytes entry point (what `load_graph` runs after reading): bad
    // UTF-8 anywhere, truncated sequences, empty input.
    for bytes in [
        &b""[..],
        b"\xff",
        b"[graph]\nname = \"a\xe2\x82",
        b"[graph]\nname = \"\xc3\xa9\"\n\xc3",
        b"[[node]]\nid = \"\xf0\x9f\x98\x80\"\nplugin = \"src\"\n",
        b"\x00\x00[graph",
    ] {
        match super::load_graph_bytes(bytes, Path::new(FILE), &mut registry(), &[]) {
            Ok(g) => panic!("{bytes:?} made a graph: {g:?}"),
            Err(e) => assert!(!e.is_empty() && !e.to_string().is_empty()),
        }
    }
    let e = super::load_graph_bytes(
        b"[graph]\nname = \"a\xe2\x82",
        Path::new(FILE),
        &mut registry(),
        &[],
    )
    .unwrap_err();
    assert!(
        e.diagnostics[0]
            .message
            .contains("byte 0xe2 at byte offset 17"),
        "{e}"
    );
    assert_eq!((e.diagnostics[0].line, e.diagnostics[0].column), (2, 10));
}

#[test]
fn an_endless_graph_file_is_refused_at_the_size_cap() {
    let path = Path::new("/dev/zero");
    assert!(
        path.exists(),
        "this test needs /dev/zero (every Linux has it)"
    );
    let e = load_graph(path, &mut registry(), &[]).unwrap_err();
    assert!(
        e.to_string()
            .contains("graph file /dev/zero is larger than 64 MiB"),
        "{e}"
    );
}

/// A typed stage whose params carry a rule and a check of their own (the
/// fields are only checked, never read).
#[allow(dead_code)]
#[derive(crate::Params)]
struct Window {
    /// window side
    #[param(default = 3, odd)]
    side: usize,
    /// bins kept, [first, end)
    #[param(default = [0, 4], check = first_below_end)]
    bins: Vec<usize>,
}

fn first_below_end(v: &[usize]) -> Result<(), String> {
    match v[..] {
        [a, b] if a < b => Ok(()),
        _ => Err("must be [first, end) with first < end".into()),
    }
}

impl crate::stage::Stage for Window {
    const NAME: &'static str = "window";
    const SUMMARY: &'static str = "test stage";
    type Params = Window;
    type Ports = ();
    fn new(p: Window, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(p)
    }
    fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        Ok(Flow::EndOfStream)
    }
}

#[test]
fn a_typed_stages_rules_point_at_the_value_or_the_set() {
    let mut reg = registry();
    reg.register::<Window>();
    let text = format!(
        "{HEAD}\n[[node]]\nid = \"w\"\nplugin = \"window\"\nparams = {{ side = 4, bins = [5, 2] }}\n"
    );
    let e = load_graph_str(&text, Path::new(FILE), &mut reg, &[]).unwrap_err();
    let d = find(&e, "param `side` = 4 must be odd");
    assert_at(d, 7, 19, "node \"w\" params.side");
    let d = find(
        &e,
        "param `bins` = [5, 2]: must be [first, end) with first < end",
    );
    assert_eq!(d.line, 7, "{d}");
    let ok = format!("{HEAD}\n[[node]]\nid = \"w\"\nplugin = \"window\"\n");
    let set = ParamOverride::parse("w.side=6").unwrap();
    let e = load_graph_str(&ok, Path::new(FILE), &mut reg, &[set]).unwrap_err();
    let d = find(&e, "`--set w.side`: param `side` = 6 must be odd");
    assert_eq!(d.key, "--set w.side");
    assert!(load_graph_str(&ok, Path::new(FILE), &mut reg, &[]).is_ok());
}

#[test]
fn to_toml_writes_a_graph_file_that_loads_back_into_the_same_graph() {
    // A child process of a processes-mode run gets its graph this way.
    let text = VALID
        .replace(
            "description = \"test graph\"\n",
            "description = \"test graph\"\n\n[runtime]\nmode = \"processes\"\nlog_level = \"debug\"\nshm_budget = \"1GiB\"\nwatchdog_ms = 7000\n",
        )
        .replace(
            "policy = \"drop_oldest\" } }",
            "policy = \"drop_oldest\", spin = true, timeout_ms = 500 } }\nsync = \"latest\"\nisolate = true",
        )
        .replace(
            "max_restarts = 5\n",
            "max_restarts = 5\nrestart_backoff_ms = 250\ndeadline_ms = 40\non_deadline = \"restart\"\nwatchdog_ms = 0\n",
        );
    let g = load(&text).unwrap();
    let written = to_toml(&g);
    let back = load_graph_str(&written, Path::new(FILE), &mut registry(), &[])
        .unwrap_or_else(|e| panic!("{e}\n{written}"));
    assert_eq!(back.name, g.name);
    assert_eq!(back.description, g.description);
    assert_eq!(back.file, g.file);
    assert_eq!(back.runtime.mode, RuntimeMode::Processes);
    assert_eq!(back.runtime.log_level, "debug");
    assert_eq!(back.runtime.shm_budget, Some(1 << 30));
    assert_eq!(back.runtime.watchdog_ms, 7000);
    assert_eq!(back.runtime.memory_budget, g.runtime.memory_budget);
    assert_eq!(back.topo_order, g.topo_order);
    assert_eq!(back.nodes.len(), g.nodes.len());
    for (a, b) in g.nodes.iter().zip(&back.nodes) {
        assert_eq!(a.id, b.id);
        assert_eq!(a.plugin_ref, b.plugin_ref);
        assert_eq!(a.params, b.params, "{}", a.id);
        assert_eq!(a.input_schemas, b.input_schemas, "{}", a.id);
        assert_eq!(a.output_schemas, b.output_schemas, "{}", a.id);
        assert_eq!(a.rate, b.rate, "{}", a.id);
        assert_eq!(a.sync, b.sync, "{}", a.id);
        assert_eq!(a.restart, b.restart, "{}", a.id);
        assert_eq!(a.isolate, b.isolate, "{}", a.id);
        assert_eq!(a.deadline, b.deadline, "{}", a.id);
        assert_eq!(a.inputs.len(), b.inputs.len(), "{}", a.id);
        for (x, y) in a.inputs.iter().zip(&b.inputs) {
            assert_eq!(
                (&x.port, x.from_node, &x.from_port, x.queue, x.timeout_ms),
                (&y.port, y.from_node, &y.from_port, y.queue, y.timeout_ms)
            );
        }
    }
    let stats = back.node("stats").unwrap();
    assert!(stats.isolate && stats.inputs[0].queue.spin);
    assert_eq!(stats.inputs[0].timeout_ms, Some(500));
    assert_eq!(back.node("relay-1").unwrap().deadline.deadline_ms, Some(40));
}

#[test]
fn to_toml_names_the_plugin_of_a_node_built_in_code_and_keeps_float_params_exact() {
    let mut g = load(VALID).unwrap();
    g.nodes[1].plugin_ref.clear();
    g.nodes[1]
        .params
        .insert("gain", ParamValue::Float(0.1 + 0.2));
    let back = load_graph_str(&to_toml(&g), Path::new(FILE), &mut registry(), &[]).unwrap();
    assert_eq!(back.nodes[1].plugin_ref, "relay");
    assert_eq!(
        back.nodes[1].params.get("gain"),
        Some(&ParamValue::Float(0.1 + 0.2))
    );
}

#[test]
fn a_graph_built_in_code_gets_the_loaders_defaults_checks_and_schemas() {
    let mut reg = registry();
    let g = GraphBuilder::new("built")
        .node("src", "src")
        .param("shape", vec![2, 3])
        .node("sink", "any-sink")
        .input("tensor", "src/tensor")
        .build(&mut reg)
        .unwrap();
    assert_eq!(g.nodes.len(), 2);
    assert_eq!(g.nodes[1].inputs[0].from_node, 0);
    assert!(g.file.as_os_str().is_empty());
    // Defaults are filled in as for a file, and the text loads back.
    assert!(g.nodes[0].params.iter().any(|(k, _)| k == "frames"));
    let again = load_graph_str(&to_toml(&g), Path::new("x.toml"), &mut reg, &[]).unwrap();
    assert_eq!(again.nodes.len(), 2);
    // A misspelt param and a dangling input are named, as in a file.
    let e = GraphBuilder::new("bad")
        .node("src", "src")
        .param("shape", vec![2, 3])
        .param("framez", 3)
        .node("sink", "any-sink")
        .input("tensor", "nowhere/tensor")
        .build(&mut reg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("framez") && e.contains("nowhere"), "{e}");
}

#[test]
fn record_settings_resolve_against_the_graph_file_and_ports_are_checked() {
    let nodes = "\n[[node]]\nid = \"radar\"\nplugin = \"src\"\n\n[[node]]\nid = \"sink\"\nplugin = \"any-sink\"\ninputs = { tensor = \"radar/tensor\" }\n";
    let text = format!(
        "{HEAD}[runtime]\nrecord = \"out/run.mcap\"\nrecord_ports = [\"radar/tensor\"]\n{nodes}"
    );
    let g = load(&text).unwrap();
    assert_eq!(
        g.runtime.record.as_deref(),
        Some(Path::new("graphs/out/run.mcap"))
    );
    assert_eq!(g.runtime.record_ports, vec!["radar/tensor".to_string()]);
    // Written back, it loads the same.
    let again = load_graph_str(&to_toml(&g), Path::new(FILE), &mut registry(), &[]).unwrap();
    assert_eq!(again.runtime.record_ports, g.runtime.record_ports);
    assert!(
        again
            .runtime
            .record
            .unwrap()
            .ends_with("graphs/out/run.mcap")
    );

    let bad = format!("{HEAD}[runtime]\nrecord_ports = [\"radar/tensr\", 3]\n{nodes}");
    let e = errors(&bad);
    let d = find(
        &e,
        "record_ports entry \"radar/tensr\" is not an output port",
    );
    assert_at(d, 4, 17, "runtime.record_ports");
    assert_eq!(
        d.help.as_deref(),
        Some("did you mean `radar/tensor`?"),
        "{d}"
    );
    assert!(e.to_string().contains("record_ports"), "{e}");
    assert_eq!(e.len(), 2, "{e}");
}
