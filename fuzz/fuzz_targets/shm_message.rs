//! Decoding a sample received from shared memory: the [`ShmHeader`] as it
//! lies in the sample (see `shm_header_from_bytes`), then what the receiving
//! thread of `radarflow-ipc`'s `InputBridge` does, through the same
//! [`SampleDecoder`] (end-of-stream flag, schema fingerprint, the shapes
//! carried in the header checked against the producer's schema and laid
//! out, the message header, the message wrapped around the payload), then
//! every tensor read as a consumer reads it.
//!
//! Input: one byte picking the producer's schema among the built-in plugins'
//! output ports, the header's bytes, then the payload. The fingerprint check
//! is applied as the bridge applies it, so mutations of the hash end there,
//! like a sample of another schema.
//!
//! [`ShmHeader`]: radarflow_ipc::transport::ShmHeader
//! [`SampleDecoder`]: radarflow_ipc::io::SampleDecoder

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_core::message::{DType, Element, Message, PooledBuffer, PortSchema, Storage};
use radarflow_fuzz::{output_schemas, report, shm_header_from_bytes};
use radarflow_ipc::io::{DecodeError, SampleDecoder};
use std::sync::OnceLock;

static SCHEMAS: OnceLock<Vec<PortSchema>> = OnceLock::new();

/// Reads tensor `name` typed, as a node does, and sums a few values so the
/// read is not optimised away.
fn read_typed<T: Element + Copy + Into<f64>>(msg: &Message, name: &str) -> f64 {
    match msg.tensor::<T>(name) {
        Ok(view) => view.data().iter().take(16).map(|&x| x.into()).sum(),
        Err(e) => panic!("the layout's own tensor `{name}` does not read: {e}"),
    }
}

fuzz_target!(|data: &[u8]| {
    let schemas = SCHEMAS.get_or_init(output_schemas);
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let schema = &schemas[usize::from(pick) % schemas.len()];
    let (h, payload) = shm_header_from_bytes(rest);
    // A decoder per input, as the bridge has one per subscriber (its layout
    // cache starts empty).
    let mut decoder = SampleDecoder::new(schema.clone());
    if h.is_eos() || decoder.accepts(&h).is_err() {
        return;
    }
    let mut buffer = PooledBuffer::unpooled(payload.len());
    buffer.bytes_mut().copy_from_slice(payload);
    let msg = match decoder.decode(&h, Storage::Pooled(buffer)) {
        Ok(m) => m,
        Err(e @ (DecodeError::Shapes(_) | DecodeError::Torn(_))) => {
            report(
                "shm_message",
                format_args!("{e}: {:?}", std::error::Error::source(&e)),
            );
            return;
        }
        Err(e @ DecodeError::OtherSchema { .. }) => {
            panic!("accepted above, refused now: {e}")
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
