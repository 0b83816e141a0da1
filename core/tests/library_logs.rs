//! A shared-library plugin's log lines reach the host's subscriber through
//! the ABI, inside the span the host has entered (the node's, in a run).
//! Its own test binary: the plugin library's log level is process-wide.

use radarflow_core::abi::load_library;
use radarflow_core::message::{DType, PortSchema, Shape, TensorSchema};
use radarflow_core::params::{ParamValue, Params};
use radarflow_core::plugin::{NodeContext, PortSchemas};
use std::sync::Arc;

mod support;

/// A subscriber that keeps each event as `span/.../span: target message`,
/// the spans being the names and fields of those entered on the thread.
#[derive(Default, Clone)]
struct Captured(Arc<std::sync::Mutex<Vec<String>>>);

struct Capture {
    lines: Captured,
    spans: std::sync::Mutex<Vec<String>>,
    stack: std::sync::Mutex<Vec<u64>>,
}

#[derive(Default)]
struct Text(String);

impl radarflow_core::tracing::field::Visit for Text {
    fn record_debug(
        &mut self,
        field: &radarflow_core::tracing::field::Field,
        value: &dyn std::fmt::Debug,
    ) {
        use std::fmt::Write;
        let _ = write!(self.0, " {}={value:?}", field.name());
    }
}

impl radarflow_core::tracing::Subscriber for Capture {
    fn enabled(&self, _: &radarflow_core::tracing::Metadata<'_>) -> bool {
        true
    }
    fn new_span(
        &self,
        span: &radarflow_core::tracing::span::Attributes<'_>,
    ) -> radarflow_core::tracing::span::Id {
        let mut t = Text::default();
        span.record(&mut t);
        let mut spans = self.spans.lock().unwrap();
        spans.push(format!("{}{{{}}}", span.metadata().name(), t.0.trim()));
        radarflow_core::tracing::span::Id::from_u64(spans.len() as u64)
    }
    fn record(
        &self,
        _: &radarflow_core::tracing::span::Id,
        _: &radarflow_core::tracing::span::Record<'_>,
    ) {
    }
    fn record_follows_from(
        &self,
        _: &radarflow_core::tracing::span::Id,
        _: &radarflow_core::tracing::span::Id,
    ) {
    }
    fn event(&self, event: &radarflow_core::tracing::Event<'_>) {
        let mut t = Text::default();
        event.record(&mut t);
        let spans = self.spans.lock().unwrap();
        let path: Vec<&str> = self
            .stack
            .lock()
            .unwrap()
            .iter()
            .map(|&i| spans[i as usize - 1].as_str())
            .collect();
        self.lines.0.lock().unwrap().push(format!(
            "{}: {} {} {}",
            path.join("/"),
            event.metadata().level(),
            event.metadata().target(),
            t.0.trim()
        ));
    }
    fn enter(&self, id: &radarflow_core::tracing::span::Id) {
        self.stack.lock().unwrap().push(id.into_u64());
    }
    fn exit(&self, _: &radarflow_core::tracing::span::Id) {
        self.stack.lock().unwrap().pop();
    }
}

#[test]
fn a_library_plugins_log_lines_reach_the_hosts_subscriber_in_the_callers_span() {
    let lines = Captured::default();
    let sub = Capture {
        lines: lines.clone(),
        spans: Default::default(),
        stack: Default::default(),
    };
    let params = Params::new()
        .with("gain", ParamValue::Float(3.0))
        .with("panic_at", ParamValue::Int(-1))
        .with("delay", ParamValue::Bool(false));
    let schema = PortSchema::tensors(vec![TensorSchema::new(
        "data",
        DType::F32,
        Shape::parse("[*]").unwrap(),
    )]);
    let context = NodeContext {
        node_id: "scale".into(),
        input_schemas: PortSchemas::from([("in".to_string(), schema.clone())]),
        output_schemas: PortSchemas::from([("out".to_string(), schema)]),
        ..NodeContext::default()
    };
    radarflow_core::tracing::subscriber::with_default(sub, || {
        // Loaded under this subscriber, so the library learns its level.
        let lib = support::build("examples/plugins/gain/Cargo.toml", "radarflow_example_gain");
        let factory = load_library(&lib).unwrap_or_else(|e| panic!("{e}"));
        let span = radarflow_core::tracing::info_span!("node", id = "scale", plugin = "gain");
        let _in = span.enter();
        factory.create(&params, &context).unwrap();
    });
    let lines = lines.0.lock().unwrap();
    let line = lines
        .iter()
        .find(|l| l.contains("gain ready"))
        .unwrap_or_else(|| panic!("no line from the plugin in {lines:#?}"));
    assert!(
        line.starts_with("node{id=\"scale\" plugin=\"gain\"}: INFO radarflow_plugin"),
        "{line}"
    );
    assert!(
        line.contains("module=\"radarflow_example_gain\"") && line.contains("gain=3.0"),
        "{line}"
    );
}
