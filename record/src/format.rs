//! How one radarflow message is stored in an MCAP message record, and how a
//! port's schema is stored in an MCAP schema record.
//!
//! # Message encoding `radarflow.message.v1`
//!
//! The message exactly as it travels: its header, its layout (so a reader
//! needs nothing but the record to find each tensor, even on a port whose
//! shapes are known only at run time), then the message buffer byte for
//! byte (tensors in native layout, row-major, at their offsets, with the
//! runtime's alignment padding). Every integer is little-endian.
//!
//! ```text
//! offset  size  field
//! ------  ----  -----------------------------------------------------------
//!      0     4  magic "RFM1" (0x52 0x46 0x4d 0x31; the last byte is the version)
//!      4     4  u32 tensor count N
//!      8     8  u64 header.sequence
//!     16     8  u64 header.stamp_ns
//!     24    32  header.frame_id, UTF-8, NUL-padded (at most 32 bytes)
//!     56     8  u64 D: offset of the message buffer from the record's start
//!     64        N tensor entries, one after the other:
//!                 +0   4  u32 dtype code (1 f32, 2 f64, 3 i16, 4 u8, 5 u16, 6 u32)
//!                 +4   4  u32 rank R
//!                 +8   8  u64 offset of the tensor in the message buffer
//!                +16   8  u64 length of the tensor in bytes
//!                +24 8*R  u64 axis lengths, outermost first
//!             +24+8R   2  u16 name length L
//!             +26+8R   L  name, UTF-8
//!      .            zero padding up to D (D is a multiple of 8)
//!      D            the message buffer: the rest of the record
//!                   (its length is the layout's total, padding included)
//! ```
//!
//! A reader that meets another magic must refuse the record: a later
//! version changes the magic's last byte.
//!
//! # Schema encoding `radarflow.schema.v1`
//!
//! The port's resolved [`PortSchema`] (after the graph loaded: wildcards
//! the producer leaves open stay open) as JSON, as `serde_json` writes it:
//! `{"kind": "depth-image" | null, "tensors": [{"name": "depth", "dtype":
//! "f32", "shape": [{"fixed": 16}, "any", {"up_to": 64}]}] | null}`. The
//! schema's name is `radarflow.<kind>` (`radarflow.tensors` without a
//! kind).

use radarflow_core::message::{
    DType, FRAME_ID_CAPACITY, FrameId, Message, MessageHeader, PortSchema,
};
use std::fmt;

/// The MCAP message encoding of every channel radarflow records.
pub const MESSAGE_ENCODING: &str = "radarflow.message.v1";

/// The MCAP schema encoding of every channel radarflow records.
pub const SCHEMA_ENCODING: &str = "radarflow.schema.v1";

/// First four bytes of a `radarflow.message.v1` record.
pub const MAGIC: [u8; 4] = *b"RFM1";

/// Bytes before the tensor table.
const FIXED: usize = 64;

/// The schema's name for a port schema: `radarflow.<kind>`, or
/// `radarflow.tensors` for plain tensors.
pub fn schema_name(schema: &PortSchema) -> String {
    format!("radarflow.{}", schema.kind.as_deref().unwrap_or("tensors"))
}

/// The schema record's data for a port schema (see the module's docs).
pub fn encode_schema(schema: &PortSchema) -> Vec<u8> {
    // A PortSchema is strings, enums and numbers: serialising cannot fail.
    serde_json::to_vec(schema).unwrap_or_default()
}

/// A port schema back from a schema record's data.
pub fn decode_schema(data: &[u8]) -> Result<PortSchema, serde_json::Error> {
    serde_json::from_slice(data)
}

/// Appends the `radarflow.message.v1` encoding of `message` to `out`.
pub fn encode_message(message: &Message, out: &mut Vec<u8>) {
    let start = out.len();
    let header = message.header();
    let tensors = message.layout().tensors();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&(tensors.len() as u32).to_le_bytes());
    out.extend_from_slice(&header.sequence.to_le_bytes());
    out.extend_from_slice(&header.stamp_ns.to_le_bytes());
    let mut frame = [0u8; FRAME_ID_CAPACITY];
    let name = header.frame_id.as_str().as_bytes();
    frame[..name.len()].copy_from_slice(name);
    out.extend_from_slice(&frame);
    let d_at = out.len();
    out.extend_from_slice(&0u64.to_le_bytes());
    for t in tensors {
        out.extend_from_slice(&t.dtype.code().to_le_bytes());
        out.extend_from_slice(&(t.shape.len() as u32).to_le_bytes());
        out.extend_from_slice(&(t.offset as u64).to_le_bytes());
        out.extend_from_slice(&(t.len as u64).to_le_bytes());
        for &n in &t.shape {
            out.extend_from_slice(&(n as u64).to_le_bytes());
        }
        // Tensor names are port names' kin: short. A longer one is cut
        // at a character boundary rather than mis-framed.
        let mut name = t.name.as_str();
        while name.len() > u16::MAX as usize {
            let mut cut = u16::MAX as usize;
            while !name.is_char_boundary(cut) {
                cut -= 1;
            }
            name = &name[..cut];
        }
        out.extend_from_slice(&(name.len() as u16).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
    }
    while !(out.len() - start).is_multiple_of(8) {
        out.push(0);
    }
    let d = (out.len() - start) as u64;
    out[d_at..d_at + 8].copy_from_slice(&d.to_le_bytes());
    let total = message.layout().total_bytes();
    out.extend_from_slice(&message.bytes()[..total]);
}

/// One tensor of a decoded message: where it sits in [`Decoded::buffer`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DecodedTensor {
    /// Tensor name.
    pub name: String,
    /// Element type.
    pub dtype: DType,
    /// Axis lengths, outermost first.
    pub shape: Vec<usize>,
    /// Byte offset in the buffer.
    pub offset: usize,
    /// Length in bytes.
    pub len: usize,
}

/// A `radarflow.message.v1` record, read back (borrowing the record).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Decoded<'a> {
    /// The message's header.
    pub header: MessageHeader,
    /// Its tensors, in buffer order.
    pub tensors: Vec<DecodedTensor>,
    /// The message buffer, as it was sent.
    pub buffer: &'a [u8],
}

impl Decoded<'_> {
    /// The bytes of tensor `name`.
    pub fn tensor_bytes(&self, name: &str) -> Option<&[u8]> {
        let t = self.tensors.iter().find(|t| t.name == name)?;
        self.buffer.get(t.offset..t.offset + t.len)
    }

    /// The message as it was sent, in a buffer of its own (the record's
    /// bytes copied once), for readers that use the kinds' typed views;
    /// refused when this runtime lays the recorded tensors out otherwise.
    pub fn to_message(&self) -> Result<Message, DecodeError> {
        let parts: Vec<(&str, DType, &[usize])> = self
            .tensors
            .iter()
            .map(|t| (t.name.as_str(), t.dtype, t.shape.as_slice()))
            .collect();
        let layout = radarflow_core::message::MessageLayout::try_new(&parts)
            .map_err(|e| DecodeError::Invalid(e.to_string()))?;
        let same = layout.total_bytes() == self.buffer.len()
            && layout
                .tensors()
                .iter()
                .zip(&self.tensors)
                .all(|(l, t)| (l.offset, l.len) == (t.offset, t.len));
        if !same {
            return Err(DecodeError::Invalid(format!(
                "message {} is not laid out as this runtime lays out its tensors",
                self.header.sequence
            )));
        }
        let total = layout.total_bytes();
        let mut m = radarflow_core::message::OutputMessage::new(
            self.header,
            std::sync::Arc::new(layout),
            radarflow_core::message::Storage::Pooled(
                radarflow_core::message::PooledBuffer::unpooled(total),
            ),
        );
        m.bytes_mut()
            .map_err(|e| DecodeError::Invalid(e.to_string()))?
            .copy_from_slice(self.buffer);
        Ok(m.freeze())
    }
}

/// Why a record is not a `radarflow.message.v1` message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// It does not start with [`MAGIC`] (another version or another format).
    BadMagic([u8; 4]),
    /// It ends before a field it announces.
    Truncated {
        /// What was being read.
        field: &'static str,
        /// At which byte of the record.
        at: usize,
    },
    /// A field holds an impossible value.
    Invalid(String),
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::BadMagic(m) => write!(
                f,
                "not a {MESSAGE_ENCODING} record (it starts with {m:02x?}, not \"RFM1\")"
            ),
            DecodeError::Truncated { field, at } => {
                write!(f, "record ends inside its {field} (byte {at})")
            }
            DecodeError::Invalid(what) => f.write_str(what),
        }
    }
}

impl std::error::Error for DecodeError {}

struct Cursor<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], DecodeError> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or(DecodeError::Truncated { field, at: self.at })?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u16(&mut self, field: &'static str) -> Result<u16, DecodeError> {
        let b = self.take(2, field)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self, field: &'static str) -> Result<u32, DecodeError> {
        let b = self.take(4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self, field: &'static str) -> Result<u64, DecodeError> {
        let b = self.take(8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
    fn usize(&mut self, field: &'static str) -> Result<usize, DecodeError> {
        let v = self.u64(field)?;
        usize::try_from(v).map_err(|_| DecodeError::Invalid(format!("{field} {v} is too large")))
    }
}

/// Reads a `radarflow.message.v1` record (see the module's docs); every
/// offset and length is checked against the record.
pub fn decode_message(data: &[u8]) -> Result<Decoded<'_>, DecodeError> {
    let mut c = Cursor { data, at: 0 };
    let magic = c.take(4, "magic")?;
    if magic != MAGIC {
        let mut m = [0u8; 4];
        m.copy_from_slice(magic);
        return Err(DecodeError::BadMagic(m));
    }
    let count = c.u32("tensor count")? as usize;
    let sequence = c.u64("sequence")?;
    let stamp_ns = c.u64("stamp")?;
    let frame = c.take(FRAME_ID_CAPACITY, "frame id")?;
    let end = frame.iter().position(|&b| b == 0).unwrap_or(frame.len());
    let frame_text = std::str::from_utf8(&frame[..end])
        .map_err(|_| DecodeError::Invalid("frame id is not UTF-8".into()))?;
    let frame_id = FrameId::new(frame_text)
        .ok_or_else(|| DecodeError::Invalid("frame id is not a valid frame id".into()))?;
    let d = c.usize("buffer offset")?;
    debug_assert_eq!(c.at, FIXED);
    // Each entry takes at least 26 bytes: a count past that is corrupt, and
    // must not size an allocation.
    if count > data.len() / 26 {
        return Err(DecodeError::Invalid(format!(
            "tensor count {count} does not fit a record of {} bytes",
            data.len()
        )));
    }
    let mut tensors = Vec::with_capacity(count);
    for _ in 0..count {
        let code = c.u32("tensor dtype")?;
        let dtype = DType::from_code(code)
            .ok_or_else(|| DecodeError::Invalid(format!("unknown dtype code {code}")))?;
        let rank = c.u32("tensor rank")? as usize;
        let offset = c.usize("tensor offset")?;
        let len = c.usize("tensor length")?;
        if rank > (data.len() - c.at) / 8 {
            return Err(DecodeError::Invalid(format!(
                "tensor rank {rank} is corrupt"
            )));
        }
        let mut shape = Vec::with_capacity(rank);
        for _ in 0..rank {
            shape.push(c.usize("tensor shape")?);
        }
        let name_len = c.u16("tensor name length")? as usize;
        let name = std::str::from_utf8(c.take(name_len, "tensor name")?)
            .map_err(|_| DecodeError::Invalid("tensor name is not UTF-8".into()))?
            .to_string();
        let elements = shape
            .iter()
            .try_fold(dtype.size(), |acc, &n| acc.checked_mul(n));
        if elements != Some(len) {
            return Err(DecodeError::Invalid(format!(
                "tensor `{name}`: {len} bytes do not make {dtype} {shape:?}"
            )));
        }
        tensors.push(DecodedTensor {
            name,
            dtype,
            shape,
            offset,
            len,
        });
    }
    if d < c.at || d > data.len() {
        return Err(DecodeError::Invalid(format!(
            "buffer offset {d} is outside the record ({} bytes, table ends at {})",
            data.len(),
            c.at
        )));
    }
    let buffer = &data[d..];
    for t in &tensors {
        if t.offset.checked_add(t.len).is_none_or(|e| e > buffer.len()) {
            return Err(DecodeError::Invalid(format!(
                "tensor `{}` ({} bytes at {}) is past the buffer's {} bytes",
                t.name,
                t.len,
                t.offset,
                buffer.len()
            )));
        }
    }
    Ok(Decoded {
        header: MessageHeader {
            sequence,
            stamp_ns,
            frame_id,
        },
        tensors,
        buffer,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::message::{
        MessageLayout, OutputMessage, PooledBuffer, Shape, Storage, TensorSchema,
    };
    use std::sync::Arc;

    fn message() -> Message {
        let layout = Arc::new(MessageLayout::new(&[
            ("depth", DType::F32, &[2, 3]),
            ("mask", DType::U8, &[5]),
        ]));
        let storage = Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes()));
        let mut out = OutputMessage::new(
            MessageHeader {
                sequence: 41,
                stamp_ns: 1_700_000_000_123_456_789,
                frame_id: FrameId::new("cascade").unwrap(),
            },
            layout,
            storage,
        );
        out.tensor_mut::<f32>("depth")
            .unwrap()
            .data_mut()
            .copy_from_slice(&[1.0, -2.5, 3.25, 0.0, f32::MAX, 7.0]);
        out.tensor_mut::<u8>("mask")
            .unwrap()
            .data_mut()
            .copy_from_slice(&[1, 0, 1, 1, 255]);
        out.freeze()
    }

    #[test]
    fn a_message_round_trips_header_layout_and_bytes() {
        let m = message();
        let mut data = vec![0xAA; 3]; // appended after what is there
        encode_message(&m, &mut data);
        let record = &data[3..];
        assert_eq!(&record[..4], b"RFM1");
        let d = decode_message(record).unwrap();
        assert_eq!(d.header, *m.header());
        assert_eq!(
            d.buffer,
            m.bytes(),
            "the buffer is the message's, byte for byte"
        );
        assert_eq!(d.tensors.len(), 2);
        for (got, want) in d.tensors.iter().zip(m.layout().tensors()) {
            assert_eq!(
                (
                    got.name.as_str(),
                    got.dtype,
                    &got.shape,
                    got.offset,
                    got.len
                ),
                (
                    want.name.as_str(),
                    want.dtype,
                    &want.shape,
                    want.offset,
                    want.len
                )
            );
        }
        let depth: Vec<f32> = d
            .tensor_bytes("depth")
            .unwrap()
            .chunks(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        assert_eq!(depth, vec![1.0, -2.5, 3.25, 0.0, f32::MAX, 7.0]);
        assert_eq!(d.tensor_bytes("mask").unwrap(), &[1, 0, 1, 1, 255]);
        // The buffer starts at a multiple of 8, after the table.
        let offset = u64::from_le_bytes(record[56..64].try_into().unwrap());
        assert_eq!(offset % 8, 0);
        assert_eq!(
            record.len() as u64 - offset,
            m.layout().total_bytes() as u64
        );
    }

    #[test]
    fn damaged_records_are_refused_not_misread() {
        let m = message();
        let mut data = Vec::new();
        encode_message(&m, &mut data);
        for cut in [0, 3, 10, 63, 70, 100] {
            assert!(decode_message(&data[..cut]).is_err(), "cut at {cut}");
        }
        // Cut inside the buffer: the tensors no longer fit.
        let e = decode_message(&data[..data.len() - 70]).unwrap_err();
        assert!(e.to_string().contains("past the buffer"), "{e}");
        let mut other = data.clone();
        other[3] = b'2';
        assert!(matches!(
            decode_message(&other),
            Err(DecodeError::BadMagic(_))
        ));
        let mut huge = data.clone();
        huge[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_message(&huge).is_err());
    }

    #[test]
    fn schemas_round_trip_as_json() {
        let s = PortSchema::of_kind(
            "depth-image",
            vec![TensorSchema::new(
                "depth",
                DType::F32,
                Shape::parse("[16, *, <=128]").unwrap(),
            )],
        );
        assert_eq!(schema_name(&s), "radarflow.depth-image");
        assert_eq!(schema_name(&PortSchema::any()), "radarflow.tensors");
        let data = encode_schema(&s);
        assert_eq!(decode_schema(&data).unwrap(), s);
        let text = String::from_utf8(data).unwrap();
        assert!(text.contains("\"kind\":\"depth-image\""), "{text}");
    }
}
