//! Both sides of the ABI in one process: a plugin exported with
//! `export_plugin!` into this test binary, driven through `LibraryFactory`
//! exactly as a loaded library would be (no library is built).

use super::loader::LibraryFactory;
use crate::message::{
    BufferPool, DType, Message, MessageHeader, MessageLayout, OutputMessage, PooledBuffer,
    PortSchema, Shape, Storage, TensorSchema,
};
use crate::params::{ParamKind, ParamSpec, ParamValue, Params};
use crate::plugin::{
    Flow, Inputs, NodeContext, OutputBackend, Outputs, Plugin, PluginDescriptor, PluginError,
    PortSpec,
};
use crate::{Node, PluginFactory};
use std::path::Path;
use std::sync::Arc;

/// Does what its `mode` param says, to reach each path of the shims.
struct Probe {
    mode: String,
    kept: Option<OutputMessage>,
}

fn u8_port() -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new("b", DType::U8, Shape::fixed(&[4]))])
}

impl Plugin for Probe {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("probe", "test plugin")
            .param(ParamSpec::required("mode", ParamKind::String, "what to do"))
            .input(PortSpec::new("in", PortSchema::any(), ""))
            .output(PortSpec::new("out", u8_port(), ""))
    }
    fn new(params: &Params, ctx: &NodeContext) -> Result<Self, PluginError> {
        let mode = params.str("mode")?.to_string();
        if mode == "fail-new" {
            return Err(PluginError::new(format!("cannot create {}", ctx.node_id)));
        }
        Ok(Probe { mode, kept: None })
    }
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        match self.mode.as_str() {
            // Lend, write, drop unsent: the host gets the buffer back.
            "drop" => {
                let mut out = outputs.lend("out")?;
                out.bytes_mut()?.fill(1);
            }
            // Lend in one call, send in the next.
            "keep" => match self.kept.take() {
                None => {
                    let mut out = outputs.lend("out")?;
                    out.tensor_mut::<u8>("b")?
                        .data_mut()
                        .copy_from_slice(&[9, 8, 7, 6]);
                    self.kept = Some(out);
                }
                Some(out) => outputs.send("out", out)?,
            },
            // A message of the plugin's own: sent by copy.
            "own" => {
                let layout = Arc::new(MessageLayout::new(&[("b", DType::U8, &[4])]));
                let mut out = OutputMessage::new(
                    MessageHeader::default(),
                    layout,
                    Storage::Pooled(PooledBuffer::unpooled(64)),
                );
                out.tensor_mut::<u8>("b")?
                    .data_mut()
                    .copy_from_slice(&[1, 2, 3, 4]);
                outputs.send("out", out)?;
            }
            // A host error surfaces as the plugin's error.
            "bad-shape" => {
                outputs.lend_shaped("out", &[&[5]])?;
            }
            "forward" => outputs.forward("out", inputs.require("in")?)?,
            "end" => return Ok(Flow::EndOfStream),
            other => return Err(PluginError::new(format!("mode {other}"))),
        }
        Ok(Flow::Continue)
    }
    fn expected_frames(&self) -> Option<u64> {
        Some(12)
    }
}

crate::export_plugin!(Probe);

fn factory() -> LibraryFactory {
    let vtable = radarflow_plugin_entry();
    // SAFETY: the vtable is a static of this binary.
    LibraryFactory::from_vtable(Path::new("(in process)"), unsafe { &*vtable }).unwrap()
}

fn node(mode: &str) -> Box<dyn Node> {
    let params = Params::new().with("mode", ParamValue::String(mode.into()));
    factory().create(&params, &NodeContext::default()).unwrap()
}

struct Pool {
    pool: BufferPool,
    sent: Vec<Message>,
}

impl OutputBackend for Pool {
    fn lend(
        &mut self,
        _port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        let layout = match shapes {
            Some(s) => MessageLayout::for_schema_with_shapes(&u8_port(), s)?,
            None => MessageLayout::for_schema(&u8_port())?,
        };
        let storage = Storage::Pooled(self.pool.take(layout.total_bytes()));
        Ok(OutputMessage::new(header, Arc::new(layout), storage))
    }
    fn send(&mut self, _port: usize, message: OutputMessage) -> Result<(), PluginError> {
        self.sent.push(message.freeze());
        Ok(())
    }
    fn forward(&mut self, _port: usize, message: &Message) -> Result<(), PluginError> {
        self.sent.push(message.clone());
        Ok(())
    }
}

fn call(
    node: &mut dyn Node,
    backend: &mut Pool,
    input: Option<Message>,
) -> Result<Flow, PluginError> {
    let names = ["in".to_string()];
    let messages = [input];
    let out_names = ["out".to_string()];
    let header = MessageHeader {
        sequence: 5,
        ..MessageHeader::default()
    };
    let mut outputs = Outputs::new(&out_names, backend, header);
    node.process(&Inputs::new(&names, &messages), &mut outputs)
}

fn backend() -> Pool {
    Pool {
        pool: BufferPool::new(4),
        sent: Vec::new(),
    }
}

#[test]
fn the_descriptor_and_create_errors_cross() {
    let f = factory();
    assert_eq!(f.descriptor().name, "probe");
    let params = Params::new().with("mode", ParamValue::String("fail-new".into()));
    let ctx = NodeContext {
        node_id: "n1".into(),
        ..NodeContext::default()
    };
    let e = f.create(&params, &ctx).err().unwrap();
    assert_eq!(e, PluginError::new("cannot create n1"));
    let e = f.create(&Params::new(), &ctx).err().unwrap();
    assert!(e.message().contains("mode"), "{e}");
}

#[test]
fn a_lent_buffer_dropped_unsent_goes_back_to_the_host() {
    let mut n = node("drop");
    let mut b = backend();
    assert_eq!(call(n.as_mut(), &mut b, None), Ok(Flow::Continue));
    assert!(b.sent.is_empty());
    assert_eq!(b.pool.idle(), 1, "discarded back into the pool");
}

#[test]
fn a_lent_buffer_may_be_kept_and_sent_in_a_later_call() {
    let mut n = node("keep");
    let mut b = backend();
    call(n.as_mut(), &mut b, None).unwrap();
    assert!(b.sent.is_empty());
    call(n.as_mut(), &mut b, None).unwrap();
    assert_eq!(b.sent[0].tensor::<u8>("b").unwrap().data(), &[9, 8, 7, 6]);
    assert_eq!(b.sent[0].header().sequence, 5);
    // Kept and never sent: destroying the node gives it back.
    call(n.as_mut(), &mut b, None).unwrap();
    drop(b.sent.pop());
    let idle = b.pool.idle();
    drop(n);
    assert_eq!(b.pool.idle(), idle + 1);
}

#[test]
fn a_message_not_in_a_lent_buffer_is_sent_by_copy() {
    let mut n = node("own");
    let mut b = backend();
    call(n.as_mut(), &mut b, None).unwrap();
    assert_eq!(b.sent[0].tensor::<u8>("b").unwrap().data(), &[1, 2, 3, 4]);
}

#[test]
fn host_errors_reach_the_plugin_and_come_back() {
    let mut n = node("bad-shape");
    let mut b = backend();
    let e = call(n.as_mut(), &mut b, None).unwrap_err();
    assert!(!e.is_panic());
    assert!(e.message().contains("does not fit [4]"), "{e}");
}

#[test]
fn forward_end_of_stream_and_expected_frames_cross() {
    let mut n = node("forward");
    let mut b = backend();
    let layout = Arc::new(MessageLayout::new(&[("x", DType::F64, &[3, 2])]));
    let msg = OutputMessage::new(
        MessageHeader::default(),
        layout,
        Storage::Pooled(PooledBuffer::unpooled(64)),
    )
    .freeze();
    call(n.as_mut(), &mut b, Some(msg.clone())).unwrap();
    assert!(b.sent[0].same_buffer(&msg));
    assert_eq!(n.expected_frames(), Some(12));
    assert_eq!(
        call(node("end").as_mut(), &mut b, None),
        Ok(Flow::EndOfStream)
    );
    let e = call(n.as_mut(), &mut b, None).unwrap_err();
    assert_eq!(e.message(), "no message on input `in`");
}
