//! Running a stage without a graph, for its tests: [`run_once`] gives a
//! plugin a few input messages and returns what it sent, through the same
//! param checks, schema resolution and output-layout check as a run.
//!
//! ```
//! use radarflow_core::prelude::*;
//! use radarflow_core::testing::{message, run_once};
//!
//! // `tensor-source`-like input: one f32 tensor `data`.
//! let x = message(MessageHeader::default(), &[("data", &[1.0f32, 2.0, 3.0][..])]);
//! # struct Double;
//! # impl Plugin for Double {
//! #     fn descriptor() -> PluginDescriptor {
//! #         PluginDescriptor::new("double", "")
//! #             .input(PortSpec::new("in", PortSchema::any(), ""))
//! #             .output(PortSpec::new("out", PortSchema::any(), ""))
//! #     }
//! #     fn output_schemas(_: &Params, i: &PortSchemas) -> Result<PortSchemas, String> {
//! #         Ok(PortSchemas::from([("out".to_string(), i["in"].clone())]))
//! #     }
//! #     fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> { Ok(Double) }
//! #     fn process(&mut self, i: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
//! #         let x = i.require("in")?.tensor::<f32>("data")?;
//! #         let mut m = o.lend_shaped("out", &[x.shape()])?;
//! #         for (a, b) in m.tensor_mut::<f32>("data")?.data_mut().iter_mut().zip(x.data()) { *a = 2.0 * b; }
//! #         o.send("out", m)?;
//! #         Ok(Flow::Continue)
//! #     }
//! # }
//! let sent = run_once::<Double>(&Params::new(), &[("in", x)]).unwrap();
//! assert_eq!(sent[0].0, "out");
//! assert_eq!(sent[0].1.tensor::<f32>("data").unwrap().data(), [2.0, 4.0, 6.0]);
//! ```

use crate::message::{
    BufferPool, Element, Message, MessageHeader, MessageLayout, OutputMessage, PortLayouts,
    PortSchema, Shape, Storage, TensorSchema,
};
use crate::params::{ParamValue, Params};
use crate::plugin::{
    Inputs, NodeContext, OutputBackend, Outputs, Plugin, PluginError, PortSchemas,
};
use std::sync::Arc;

/// A message of 1-D tensors, each `(name, values)`: a quick input for
/// [`run_once`]. Reshape-free kinds have their own builders (for example
/// `radarflow_kinds::DepthImage::message`).
pub fn message<T: Element + Copy>(header: MessageHeader, tensors: &[(&str, &[T])]) -> Message {
    let specs: Vec<(&str, crate::message::DType, Vec<usize>)> = tensors
        .iter()
        .map(|(n, v)| (*n, T::DTYPE, vec![v.len()]))
        .collect();
    let refs: Vec<(&str, crate::message::DType, &[usize])> = specs
        .iter()
        .map(|(n, d, s)| (*n, *d, s.as_slice()))
        .collect();
    let layout = Arc::new(MessageLayout::new(&refs));
    let mut out = OutputMessage::new(
        header,
        layout.clone(),
        Storage::Pooled(crate::message::PooledBuffer::unpooled(layout.total_bytes())),
    );
    for (n, v) in tensors {
        out.tensor_mut::<T>(n)
            .expect("laid out just above")
            .data_mut()
            .copy_from_slice(v);
    }
    out.freeze()
}

/// The schema a message shows a consumer: its tensors with their exact
/// shapes, of the kind the consumer's port declares.
fn schema_of(msg: &Message, declared: Option<&PortSchema>) -> PortSchema {
    let tensors = msg
        .layout()
        .tensors()
        .iter()
        .map(|t| TensorSchema::new(&t.name, t.dtype, Shape::fixed(&t.shape)))
        .collect();
    PortSchema {
        kind: declared.and_then(|d| d.kind.clone()),
        tensors: Some(tensors),
    }
}

/// What the test backend keeps: each port's layouts, and what was sent.
struct Collect {
    ports: Vec<PortLayouts>,
    pool: BufferPool,
    sent: Vec<(String, Message)>,
}

impl OutputBackend for Collect {
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        let p = self
            .ports
            .get_mut(port)
            .ok_or_else(|| PluginError::new(format!("no output port #{port}")))?;
        let layout = p.lend_layout(shapes)?;
        let buffer = self.pool.take(layout.total_bytes());
        Ok(OutputMessage::new(header, layout, Storage::Pooled(buffer)))
    }

    fn send(&mut self, port: usize, message: OutputMessage) -> Result<(), PluginError> {
        let p = &self.ports[port];
        p.check_send(message.layout())?;
        self.sent.push((p.name().to_string(), message.freeze()));
        Ok(())
    }

    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        let p = &self.ports[port];
        p.check_fits("forward", message.layout())?;
        self.sent.push((p.name().to_string(), message.clone()));
        Ok(())
    }
}

/// Creates plugin `P` from `params` (checked and completed with defaults as
/// a graph would), with `inputs` connected as `(port, message)`, calls
/// `start`, one `process` with those messages, and `stop`; returns the
/// messages it sent, in order, with their port names. A param, schema or
/// layout problem is the error a run would report.
pub fn run_once<P: Plugin>(
    params: &Params,
    inputs: &[(&str, Message)],
) -> Result<Vec<(String, Message)>, PluginError> {
    let d = P::descriptor();
    let mut checked = Params::new();
    for s in &d.params {
        let v: Option<&ParamValue> = params.get(&s.name).or(s.default.as_ref());
        let v = v.ok_or_else(|| PluginError::new(format!("param `{}` is not set", s.name)))?;
        checked.insert(&s.name, s.check(v)?);
    }
    if let Some((k, _)) = params
        .iter()
        .find(|(k, _)| !d.params.iter().any(|s| s.name == *k))
    {
        return Err(PluginError::new(format!("`{}` has no param `{k}`", d.name)));
    }
    let mut input_schemas = PortSchemas::new();
    for (port, msg) in inputs {
        let declared = d
            .inputs
            .iter()
            .find(|p| p.name == *port)
            .ok_or_else(|| PluginError::new(format!("`{}` has no input `{port}`", d.name)))?;
        let schema = schema_of(msg, Some(&declared.schema));
        declared
            .schema
            .check_accepts(&schema)
            .map_err(|e| PluginError::new(format!("input `{port}`: {e}")))?;
        input_schemas.insert(port.to_string(), schema);
    }
    let output_schemas = P::output_schemas(&checked, &input_schemas)?;
    let ctx = NodeContext {
        node_id: "test".into(),
        graph_dir: ".".into(),
        input_schemas,
        output_schemas: output_schemas.clone(),
    };
    let mut plugin = P::new(&checked, &ctx)?;
    let out_names: Vec<String> = d.outputs.iter().map(|p| p.name.clone()).collect();
    let mut backend = Collect {
        ports: d
            .outputs
            .iter()
            .map(|p| {
                let s = output_schemas.get(&p.name).unwrap_or(&p.schema);
                PortLayouts::new(&p.name, s.clone())
            })
            .collect(),
        pool: BufferPool::new(0),
        sent: Vec::new(),
    };
    let names: Vec<String> = inputs.iter().map(|(n, _)| n.to_string()).collect();
    let messages: Vec<Option<Message>> = inputs.iter().map(|(_, m)| Some(m.clone())).collect();
    let header = inputs
        .first()
        .map_or_else(MessageHeader::default, |(_, m)| *m.header());
    plugin.start()?;
    plugin.process(
        &Inputs::new(&names, &messages),
        &mut Outputs::new(&out_names, &mut backend, header),
    )?;
    plugin.stop()?;
    Ok(backend.sent)
}
