//! Plugins in shared libraries, built out of tree and loaded by path.
//!
//! The fixture crates are built once per test run (a `OnceLock`) into
//! `<target>/out-of-tree`, with the `cargo` that runs the tests.

use radarflow_core::abi::{LoadError, load_library};
use radarflow_core::message::{
    BufferPool, DType, Message, MessageHeader, MessageLayout, OutputMessage, PortSchema, Shape,
    Storage, TensorSchema,
};
use radarflow_core::params::{ParamValue, Params};
use radarflow_core::plugin::{OutputBackend, PortSchemas};
use radarflow_core::{
    Flow, Inputs, NodeContext, Outputs, PluginError, PluginFactory, PluginOrigin,
};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

mod support;

struct Built {
    gain: PathBuf,
    bad_abi: PathBuf,
    no_entry: PathBuf,
}

use support::build;

fn built() -> &'static Built {
    static BUILT: OnceLock<Built> = OnceLock::new();
    BUILT.get_or_init(|| Built {
        gain: build("examples/plugins/gain/Cargo.toml", "radarflow_example_gain"),
        bad_abi: build(
            "tests/fixtures/bad-abi-plugin/Cargo.toml",
            "radarflow_test_bad_abi",
        ),
        no_entry: build(
            "tests/fixtures/no-entry-plugin/Cargo.toml",
            "radarflow_test_no_entry",
        ),
    })
}

fn gain_factory() -> Arc<dyn PluginFactory> {
    load_library(&built().gain).unwrap_or_else(|e| panic!("{e}"))
}

fn schema(shape: &str) -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new(
        "data",
        DType::F32,
        Shape::parse(shape).unwrap(),
    )])
}

/// An output backend over a buffer pool that keeps what is sent.
struct Collect {
    schema: PortSchema,
    pool: BufferPool,
    sent: Vec<(usize, Message)>,
}

impl Collect {
    fn new(schema: PortSchema) -> Collect {
        Collect {
            schema,
            pool: BufferPool::new(4),
            sent: Vec::new(),
        }
    }
}

impl OutputBackend for Collect {
    fn lend(
        &mut self,
        _port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        let layout = match shapes {
            Some(s) => MessageLayout::for_schema_with_shapes(&self.schema, s)?,
            None => MessageLayout::for_schema(&self.schema)?,
        };
        let storage = Storage::Pooled(self.pool.take(layout.total_bytes()));
        Ok(OutputMessage::new(header, Arc::new(layout), storage))
    }
    fn send(&mut self, port: usize, message: OutputMessage) -> Result<(), PluginError> {
        self.sent.push((port, message.freeze()));
        Ok(())
    }
    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        self.sent.push((port, message.clone()));
        Ok(())
    }
}

fn input(sequence: u64, shape: &[usize], values: &[f32]) -> Message {
    let layout = Arc::new(MessageLayout::new(&[("data", DType::F32, shape)]));
    let storage = Storage::Pooled(BufferPool::new(1).take(layout.total_bytes()));
    let header = MessageHeader {
        sequence,
        stamp_ns: 1_000 + sequence,
        ..MessageHeader::default()
    };
    let mut out = OutputMessage::new(header, layout, storage);
    out.tensor_mut::<f32>("data")
        .unwrap()
        .data_mut()
        .copy_from_slice(values);
    out.freeze()
}

fn run(
    node: &mut dyn radarflow_core::Node,
    backend: &mut Collect,
    message: &Message,
) -> Result<Flow, PluginError> {
    let names = ["in".to_string()];
    let messages = [Some(message.clone())];
    let out_names = ["out".to_string()];
    let mut outputs = Outputs::new(&out_names, backend, *message.header());
    node.process(&Inputs::new(&names, &messages), &mut outputs)
}

fn params(pairs: &[(&str, ParamValue)]) -> Params {
    let mut p = Params::new()
        .with("gain", ParamValue::Float(2.0))
        .with("panic_at", ParamValue::Int(-1))
        .with("delay", ParamValue::Bool(false));
    for (k, v) in pairs {
        p.insert(k, v.clone());
    }
    p
}

fn context(shape: &str) -> NodeContext {
    NodeContext {
        node_id: "scale".into(),
        input_schemas: PortSchemas::from([("in".to_string(), schema(shape))]),
        output_schemas: PortSchemas::from([("out".to_string(), schema(shape))]),
        ..NodeContext::default()
    }
}

#[test]
fn gain_loads_with_its_descriptor_and_output_schemas() {
    let factory = gain_factory();
    let d = factory.descriptor();
    assert_eq!(d.name, "gain");
    assert_eq!(d.inputs[0].name, "in");
    assert_eq!(d.outputs[0].name, "out");
    let names: Vec<&str> = d.params.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["gain", "panic_at", "delay"]);
    assert_eq!(
        factory.origin(),
        PluginOrigin::Library(built().gain.clone())
    );

    let inputs = PortSchemas::from([("in".to_string(), schema("[2, 3]"))]);
    let outs = factory.output_schemas(&params(&[]), &inputs).unwrap();
    assert_eq!(
        outs,
        PortSchemas::from([("out".to_string(), schema("[2, 3]"))])
    );
    let e = factory
        .output_schemas(&params(&[]), &PortSchemas::new())
        .unwrap_err();
    assert!(e.contains("input `in` is not connected"), "{e}");
}

#[test]
fn gain_scales_into_a_lent_buffer() {
    let factory = gain_factory();
    let mut node = factory
        .create(
            &params(&[("gain", ParamValue::Float(0.5))]),
            &context("[2, 3]"),
        )
        .unwrap();
    node.start().unwrap();
    let mut backend = Collect::new(schema("[2, 3]"));
    let msg = input(4, &[2, 3], &[1., 2., 3., 4., 5., -6.]);
    assert_eq!(run(node.as_mut(), &mut backend, &msg), Ok(Flow::Continue));
    assert_eq!(backend.sent.len(), 1);
    let (port, out) = &backend.sent[0];
    assert_eq!(*port, 0);
    assert_eq!(out.header(), msg.header());
    let data = out.tensor::<f32>("data").unwrap();
    assert_eq!(data.shape(), &[2, 3]);
    assert_eq!(data.data(), &[0.5, 1., 1.5, 2., 2.5, -3.]);
    assert!(!out.same_buffer(&msg));
    // The plugin let go of the input when the call returned.
    assert_eq!(msg.handle_count(), 1);
    assert_eq!(node.expected_frames(), None);
    node.stop().unwrap();
}

#[test]
fn forwarding_a_host_message_is_zero_copy() {
    let factory = gain_factory();
    let mut node = factory
        .create(
            &params(&[("gain", ParamValue::Float(1.0))]),
            &context("[3]"),
        )
        .unwrap();
    let mut backend = Collect::new(schema("[3]"));
    let msg = input(0, &[3], &[1., 2., 3.]);
    run(node.as_mut(), &mut backend, &msg).unwrap();
    assert_eq!(backend.sent.len(), 1);
    assert!(
        backend.sent[0].1.same_buffer(&msg),
        "the host's own message was forwarded"
    );
    assert_eq!(backend.pool.idle(), 0, "no buffer was lent");
}

#[test]
fn a_message_kept_by_the_plugin_stays_valid_and_is_released_once() {
    let factory = gain_factory();
    let mut node = factory
        .create(
            &params(&[("delay", ParamValue::Bool(true))]),
            &context("[2]"),
        )
        .unwrap();
    let mut backend = Collect::new(schema("[2]"));
    let first = input(0, &[2], &[1., 2.]);
    run(node.as_mut(), &mut backend, &first).unwrap();
    assert!(backend.sent.is_empty());
    assert_eq!(
        first.handle_count(),
        2,
        "the plugin holds the first message"
    );

    let second = input(1, &[2], &[10., 20.]);
    run(node.as_mut(), &mut backend, &second).unwrap();
    // The output was computed from the kept message, read after its call.
    let out = &backend.sent[0].1;
    assert_eq!(out.header().sequence, 0);
    assert_eq!(out.tensor::<f32>("data").unwrap().data(), &[2., 4.]);
    assert_eq!(first.handle_count(), 1, "released exactly once");
    assert_eq!(second.handle_count(), 2);

    drop(node);
    assert_eq!(second.handle_count(), 1, "destroying the node released it");
}

#[test]
fn a_panic_is_reported_and_the_host_keeps_going() {
    let factory = gain_factory();
    let mut node = factory
        .create(
            &params(&[("panic_at", ParamValue::Int(3))]),
            &context("[1]"),
        )
        .unwrap();
    let mut backend = Collect::new(schema("[1]"));
    let msg = input(3, &[1], &[1.]);
    let e = run(node.as_mut(), &mut backend, &msg).unwrap_err();
    assert!(e.is_panic(), "{e:?}");
    assert!(e.message().contains("gain: panic_at = 3 reached"), "{e}");
    assert_eq!(msg.handle_count(), 1, "unwinding released the input");

    let next = input(4, &[1], &[21.]);
    assert_eq!(run(node.as_mut(), &mut backend, &next), Ok(Flow::Continue));
    assert_eq!(
        backend.sent[0].1.tensor::<f32>("data").unwrap().data(),
        &[42.]
    );
}

#[test]
fn a_tensor_of_rank_above_eight_is_refused() {
    let factory = gain_factory();
    let mut node = factory.create(&params(&[]), &context("[*]")).unwrap();
    let mut backend = Collect::new(schema("[*]"));
    let msg = input(0, &[1; 9], &[1.]);
    let e = run(node.as_mut(), &mut backend, &msg).unwrap_err();
    assert!(e.message().contains("rank 9"), "{e}");
    assert!(e.message().contains("at most 8"), "{e}");
}

#[test]
fn an_abi_mismatch_is_refused_naming_the_library_and_both_versions() {
    let path = &built().bad_abi;
    let e = load_library(path).err().expect("refused");
    assert_eq!(
        e,
        LoadError::AbiVersion {
            path: path.display().to_string(),
            found: 999,
            expected: radarflow_core::abi::ABI_VERSION
        }
    );
    let text = e.to_string();
    assert!(text.contains(&path.display().to_string()), "{text}");
    assert!(
        text.contains(&format!(
            "ABI v999, this runtime speaks v{}",
            radarflow_core::abi::ABI_VERSION
        )),
        "{text}"
    );
    assert!(
        text.contains("rebuild the plugin against radarflow-core"),
        "{text}"
    );
}

#[test]
fn a_library_without_the_entry_symbol_is_not_a_plugin() {
    let path = &built().no_entry;
    let e = load_library(path).err().expect("refused");
    assert!(matches!(e, LoadError::NoEntry { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        format!(
            "{} is not a radarflow plugin: no symbol radarflow_plugin_entry",
            path.display()
        )
    );
}

#[test]
fn a_file_that_is_not_a_library_cannot_be_opened() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("libfake.so");
    std::fs::write(&path, "not an ELF file").unwrap();
    let e = load_library(&path).err().expect("refused");
    assert!(matches!(e, LoadError::Open { .. }), "{e:?}");
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
    let missing = dir.path().join("libmissing.so");
    assert!(matches!(
        load_library(&missing),
        Err(LoadError::Open { .. })
    ));
}
