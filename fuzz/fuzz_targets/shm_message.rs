//! Decoding a sample received from shared memory: the [`ShmHeader`] as it
//! lies in the sample (see `shm_header_from_bytes`), then the steps of the
//! receiving thread in `radarflow-ipc`'s `InputBridge` (end-of-stream flag,
//! schema fingerprint, the shapes carried in the header checked against the
//! producer's schema and laid out, the message header, the message wrapped
//! around the payload), then every tensor read as a consumer reads it.
//!
//! Input: one byte picking the producer's schema among the built-in plugins'
//! output ports, the header's bytes, then the payload. The fingerprint check
//! is applied as the bridge applies it, so mutations of the hash end there,
//! like a sample of another schema.
//!
//! [`ShmHeader`]: radarflow_ipc::transport::ShmHeader

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_core::message::{
    DType, Element, Message, MessageLayout, PooledBuffer, PortSchema, Storage,
};
use radarflow_fuzz::{output_schemas, report, shm_header_from_bytes};
use radarflow_ipc::transport::fnv1a;
use std::sync::{Arc, OnceLock};

static SCHEMAS: OnceLock<Vec<(PortSchema, u64)>> = OnceLock::new();

/// Reads tensor `name` typed, as a node does, and sums a few values so the
/// read is not optimised away.
fn read_typed<T: Element + Copy + Into<f64>>(msg: &Message, name: &str) -> f64 {
    match msg.tensor::<T>(name) {
        Ok(view) => view.data().iter().take(16).map(|&x| x.into()).sum(),
        Err(e) => panic!("the layout's own tensor `{name}` does not read: {e}"),
    }
}

fuzz_target!(|data: &[u8]| {
    let schemas = SCHEMAS.get_or_init(|| {
        output_schemas()
            .into_iter()
            .map(|s| {
                let hash = fnv1a(&s.to_string());
                (s, hash)
            })
            .collect()
    });
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let (schema, want_hash) = &schemas[usize::from(pick) % schemas.len()];
    let (h, payload) = shm_header_from_bytes(rest);
    if h.is_eos() || h.schema_hash != *want_hash {
        return;
    }
    let layout = match MessageLayout::for_schema(schema) {
        Ok(l) => l,
        Err(_) => {
            let shapes = h.shapes();
            let refs: Vec<&[usize]> = shapes.iter().map(|s| s.as_slice()).collect();
            match MessageLayout::for_schema_with_shapes(schema, &refs) {
                Ok(l) => l,
                Err(e) => {
                    report("shm_message", format_args!("bad shapes: {e}"));
                    return;
                }
            }
        }
    };
    let header = h.message_header();
    let mut buffer = PooledBuffer::unpooled(payload.len());
    buffer.bytes_mut().copy_from_slice(payload);
    let msg = match Message::from_storage_with_origin(
        header,
        h.origin(),
        Arc::new(layout),
        Storage::Pooled(buffer),
    ) {
        Ok(m) => m,
        Err(e) => {
            report("shm_message", format_args!("torn sample: {e}"));
            return;
        }
    };
    let mut sum = 0.0;
    for t in msg.layout().tensors() {
        if msg.tensor_bytes(&t.name).is_none() {
            panic!("the layout's own tensor `{}` has no bytes", t.name);
        }
        sum += match t.dtype {
            DType::F32 => read_typed::<f32>(&msg, &t.name),
            DType::F64 => read_typed::<f64>(&msg, &t.name),
            DType::I16 => read_typed::<i16>(&msg, &t.name),
            DType::U8 => read_typed::<u8>(&msg, &t.name),
            DType::U16 => read_typed::<u16>(&msg, &t.name),
            DType::U32 => read_typed::<u32>(&msg, &t.name),
        };
    }
    report(
        "shm_message",
        format_args!(
            "ok: seq {} frame {:?}, {} tensors, {} B, sum of the first values {sum}",
            msg.header().sequence,
            msg.header().frame_id.as_str(),
            msg.layout().tensors().len(),
            msg.bytes().len()
        ),
    );
});
