//! A message is judged by one check whichever transport carries it: a
//! message with a tensor its port does not declare is refused in threads
//! mode (in-process channels) and over shared memory alike, with the same
//! words.

use radarflow_core::PluginRegistry;
use radarflow_core::executor::{self, StopSignal};
use radarflow_core::graph::load_graph_str;
use radarflow_core::message::{
    Message, MessageLayout, PooledBuffer, PortSchema, Shape, Storage, TensorSchema,
};
use radarflow_core::plugin::OutputBackend;
use radarflow_core::prelude::*;
use radarflow_ipc::io::{ShmOutPort, ShmOutputs};
use radarflow_ipc::transport::{EdgeService, ServiceSpec, open_node};
use std::sync::Arc;

/// The port schema both transports judge against: one tensor `data`.
fn narrow() -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new(
        "data",
        DType::F32,
        Shape::fixed(&[4]),
    )])
}

/// A message with `data` and a tensor `extra` the port does not declare.
fn wide_message() -> Message {
    let layout = MessageLayout::for_schema(&PortSchema::tensors(vec![
        TensorSchema::new("data", DType::F32, Shape::fixed(&[4])),
        TensorSchema::new("extra", DType::F32, Shape::fixed(&[2])),
    ]))
    .unwrap();
    let n = layout.total_bytes();
    Message::from_storage_with_origin(
        MessageHeader::default(),
        None,
        Arc::new(layout),
        Storage::Pooled(PooledBuffer::unpooled(n)),
    )
    .unwrap()
}

/// Sends the wide message once, on a port of its own wide schema.
struct Wide(bool);

impl Plugin for Wide {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("wide", "test source").output(PortSpec::new(
            "out",
            PortSchema::any(),
            "",
        ))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Wide(false))
    }
    fn process(&mut self, _: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        if std::mem::replace(&mut self.0, true) {
            return Ok(Flow::EndOfStream);
        }
        outputs.forward("out", &wide_message())?;
        Ok(Flow::Continue)
    }
}

/// Forwards what it gets to a port declaring only `data`.
struct Relay;

impl Plugin for Relay {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("relay", "test relay")
            .input(PortSpec::new("in", PortSchema::any(), ""))
            .output(PortSpec::new("out", narrow(), ""))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Relay)
    }
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        outputs.forward("out", inputs.require("in")?)?;
        Ok(Flow::Continue)
    }
}

const WHY: &str = "forward on `out`: the message does not match the port schema \
                   {data: f32 [4]}: it has a tensor `extra` the schema does not declare";

#[test]
fn an_extra_tensor_is_refused_in_threads_mode_and_over_shared_memory_alike() {
    // Threads mode: the relay's forward fails and the run reports it.
    let mut reg = PluginRegistry::new();
    reg.register::<Wide>().register::<Relay>();
    let text = r#"
[graph]
name = "fits"
[[node]]
id = "src"
plugin = "wide"
[[node]]
id = "relay"
plugin = "relay"
inputs = { in = "src/out" }
"#;
    let g = load_graph_str(text, std::path::Path::new("fits.toml"), &mut reg, &[]).unwrap();
    let report = executor::run(&g, StopSignal::new()).unwrap();
    let f = report
        .failures
        .iter()
        .find(|f| f.node == "relay")
        .unwrap_or_else(|| panic!("the relay did not fail: {report}"));
    assert!(f.message.contains(WHY), "threads mode: {}", f.message);

    // Shared memory: the same message on a shared-memory port of the same
    // schema, as an isolated relay's outputs.
    let node = open_node("rf-fits-test").unwrap();
    let spec = ServiceSpec {
        name: format!("radarflow/test-fits-{}/relay/out", std::process::id()),
        slot_bytes: 64,
        readers: 1,
        depth: 2,
        in_flight: 3,
        loans: 2,
        safe_overflow: false,
    };
    let service = Arc::new(EdgeService::open(&node, &spec).unwrap());
    let port = ShmOutPort::new("out", narrow(), Some(service), false, false).unwrap();
    let mut outputs = ShmOutputs { ports: vec![port] };
    let e = outputs.forward(0, &wide_message()).unwrap_err().to_string();
    assert_eq!(e, WHY, "shared memory");
}
