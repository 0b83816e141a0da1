//! Messages: a header plus named N-d tensors in one contiguous buffer.
//!
//! A [`Message`] is immutable and cheap to clone (a reference count): fanning a
//! 4 MiB radar volume out to three stages copies nothing. A stage produces a
//! message by filling an [`OutputMessage`] whose buffer the runtime lent it;
//! in process mode that buffer is shared memory, so the same plugin code writes
//! straight into it.

mod aligned_block;
mod buffer_pool;
mod dtype;
mod header;
mod layout;
mod origin;
mod port_layouts;
mod schema;
mod tensor_view;

pub use aligned_block::AlignedBlock;
pub use buffer_pool::{BufferPool, PooledBuffer};
pub use dtype::{DType, Element};
pub use header::{FRAME_ID_CAPACITY, FrameId, MessageHeader};
pub use layout::{LayoutError, MessageLayout, TENSOR_ALIGN, TensorLayout};
pub use origin::{monotonic_now_ns, oldest_origin};
pub use port_layouts::{Misfit, PortLayouts, misfit};
pub use schema::{Dim, MAX_MESSAGE_BYTES, PortSchema, Shape, TensorSchema};
pub use tensor_view::{TensorView, TensorViewMut};

use std::any::Any;
use std::fmt;
use std::sync::Arc;

/// Bytes owned outside the runtime's heap pools: a buffer lent across the
/// plugin ABI, or a shared-memory sample.
///
/// The storage is released (returned to its owner) when dropped.
pub trait ExternalStorage: Any + Send + Sync {
    /// The message bytes.
    fn bytes(&self) -> &[u8];
    /// The message bytes, writable; `None` for read-only storage.
    fn bytes_mut(&mut self) -> Option<&mut [u8]>;
}

/// Where a message's bytes live.
pub enum Storage {
    /// A heap buffer from a [`BufferPool`] (in-process messaging).
    Pooled(PooledBuffer),
    /// Memory owned by someone else (the host across the ABI, shared memory).
    External(Box<dyn ExternalStorage>),
}

impl Storage {
    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        match self {
            Storage::Pooled(b) => b.bytes(),
            Storage::External(e) => e.bytes(),
        }
    }

    fn bytes_mut(&mut self) -> Option<&mut [u8]> {
        match self {
            Storage::Pooled(b) => Some(b.bytes_mut()),
            Storage::External(e) => e.bytes_mut(),
        }
    }

    /// The external storage, for transports that need to recognise their own.
    pub fn external(&self) -> Option<&dyn ExternalStorage> {
        match self {
            Storage::External(e) => Some(e.as_ref()),
            Storage::Pooled(_) => None,
        }
    }
}

/// Why a tensor could not be read or written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MessageError {
    /// The message has no tensor of that name.
    NoSuchTensor {
        /// Name asked for.
        name: String,
        /// Names the message has.
        available: Vec<String>,
    },
    /// The tensor has another dtype than the one asked for.
    WrongDType {
        /// Tensor name.
        name: String,
        /// Its dtype.
        actual: DType,
        /// The dtype asked for.
        requested: DType,
    },
    /// The storage is read-only.
    ReadOnly,
    /// A message of a known kind whose tensors disagree with each other
    /// (e.g. a radar volume whose angle table is not as long as its axis).
    Inconsistent {
        /// The kind, e.g. `radar-volume`.
        kind: String,
        /// What disagrees, with the numbers.
        what: String,
    },
    /// The storage is smaller than its layout (a corrupt or torn message).
    Truncated {
        /// Bytes the layout needs.
        expected: usize,
        /// Bytes present.
        actual: usize,
    },
}

impl fmt::Display for MessageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MessageError::NoSuchTensor { name, available } => write!(
                f,
                "no tensor `{name}` in this message (it has: {})",
                available.join(", ")
            ),
            MessageError::WrongDType {
                name,
                actual,
                requested,
            } => write!(f, "tensor `{name}` is {actual}, not {requested}"),
            MessageError::ReadOnly => f.write_str("message storage is read-only"),
            MessageError::Inconsistent { kind, what } => {
                write!(f, "inconsistent {kind} message: {what}")
            }
            MessageError::Truncated { expected, actual } => write!(
                f,
                "message buffer holds {actual} bytes but its layout needs {expected}"
            ),
        }
    }
}

impl std::error::Error for MessageError {}

fn find<'l>(
    layout: &'l MessageLayout,
    name: &str,
    dtype: DType,
) -> Result<&'l TensorLayout, MessageError> {
    let t = layout
        .tensor(name)
        .ok_or_else(|| MessageError::NoSuchTensor {
            name: name.to_string(),
            available: layout.tensors().iter().map(|t| t.name.clone()).collect(),
        })?;
    if t.dtype != dtype {
        return Err(MessageError::WrongDType {
            name: name.to_string(),
            actual: t.dtype,
            requested: dtype,
        });
    }
    Ok(t)
}

struct MessageInner {
    header: MessageHeader,
    origin_ns: Option<u64>,
    layout: Arc<MessageLayout>,
    storage: Storage,
}

/// An immutable message shared between stages without copying.
#[derive(Clone)]
pub struct Message {
    inner: Arc<MessageInner>,
}

impl Message {
    /// Wraps existing storage as a message; fails if the storage is smaller
    /// than the layout.
    pub fn from_storage(
        header: MessageHeader,
        layout: Arc<MessageLayout>,
        storage: Storage,
    ) -> Result<Message, MessageError> {
        Message::from_storage_with_origin(header, None, layout, storage)
    }

    /// As [`Message::from_storage`], with the origin time the message
    /// carried (a transport receiving it from another process).
    pub fn from_storage_with_origin(
        header: MessageHeader,
        origin_ns: Option<u64>,
        layout: Arc<MessageLayout>,
        storage: Storage,
    ) -> Result<Message, MessageError> {
        let actual = storage.bytes().len();
        if actual < layout.total_bytes() {
            return Err(MessageError::Truncated {
                expected: layout.total_bytes(),
                actual,
            });
        }
        Ok(Message {
            inner: Arc::new(MessageInner {
                header,
                origin_ns,
                layout,
                storage,
            }),
        })
    }

    /// Header: sequence, stamp, frame.
    pub fn header(&self) -> &MessageHeader {
        &self.inner.header
    }

    /// When the source sent the frame this message derives from, in
    /// nanoseconds of [`monotonic_now_ns`] (`None`: not sent through the
    /// runtime). The runtime stamps it: a source's message when it is sent, any
    /// other with the oldest origin among the inputs of the firing that made
    /// it, so `monotonic_now_ns() - origin` is the data's end-to-end age.
    pub fn origin_ns(&self) -> Option<u64> {
        self.inner.origin_ns
    }

    /// Tensor placement.
    pub fn layout(&self) -> &Arc<MessageLayout> {
        &self.inner.layout
    }

    /// The whole buffer, tensors and padding.
    pub fn bytes(&self) -> &[u8] {
        self.inner.storage.bytes()
    }

    /// Where the bytes live.
    pub fn storage(&self) -> &Storage {
        &self.inner.storage
    }

    /// A typed, shaped view of the tensor `name`.
    ///
    /// ```
    /// # use radarflow_core::message::*;
    /// # use std::sync::Arc;
    /// let layout = Arc::new(MessageLayout::new(&[("depth", DType::F32, &[2, 3])]));
    /// let mut out = OutputMessage::new(MessageHeader::default(), layout, Storage::Pooled(PooledBuffer::unpooled(64)));
    /// out.tensor_mut::<f32>("depth").unwrap().data_mut()[4] = 2.5;
    /// let msg = out.freeze();
    /// let depth = msg.tensor::<f32>("depth").unwrap();
    /// assert_eq!(depth.shape(), &[2, 3]);
    /// assert_eq!(depth.at(&[1, 1]), 2.5);
    /// ```
    pub fn tensor<T: Element>(&self, name: &str) -> Result<TensorView<'_, T>, MessageError> {
        let t = find(&self.inner.layout, name, T::DTYPE)?;
        let bytes = &self.bytes()[t.offset..t.offset + t.len];
        Ok(TensorView::new(&t.shape, bytemuck::cast_slice(bytes)))
    }

    /// The raw bytes of tensor `name`, whatever its dtype.
    pub fn tensor_bytes(&self, name: &str) -> Option<(&TensorLayout, &[u8])> {
        let t = self.inner.layout.tensor(name)?;
        Some((t, &self.bytes()[t.offset..t.offset + t.len]))
    }

    /// Whether two handles share one buffer (no copy was made between them).
    pub fn same_buffer(&self, other: &Message) -> bool {
        std::ptr::eq(self.bytes().as_ptr(), other.bytes().as_ptr())
    }

    /// Number of live handles to this message.
    pub fn handle_count(&self) -> usize {
        Arc::strong_count(&self.inner)
    }
}

impl fmt::Debug for Message {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Message")
            .field("header", &self.inner.header)
            .field(
                "tensors",
                &self
                    .inner
                    .layout
                    .tensors()
                    .iter()
                    .map(|t| format!("{}: {} {:?}", t.name, t.dtype, t.shape))
                    .collect::<Vec<_>>(),
            )
            .finish()
    }
}

/// A message being written into a lent buffer; becomes a [`Message`] when sent.
pub struct OutputMessage {
    header: MessageHeader,
    origin_ns: Option<u64>,
    layout: Arc<MessageLayout>,
    storage: Storage,
}

impl OutputMessage {
    /// A writable message over lent storage (used by transports, not plugins).
    pub fn new(header: MessageHeader, layout: Arc<MessageLayout>, storage: Storage) -> Self {
        OutputMessage {
            header,
            origin_ns: None,
            layout,
            storage,
        }
    }

    /// The origin time this message will carry (see [`Message::origin_ns`]);
    /// `None` until the runtime stamps it when it is sent.
    pub fn origin_ns(&self) -> Option<u64> {
        self.origin_ns
    }

    /// Sets the origin time. The runtime does this on send; plugins have no
    /// reason to.
    pub fn set_origin_ns(&mut self, origin_ns: u64) {
        self.origin_ns = Some(origin_ns);
    }

    /// Header to fill in; pre-set by the runtime from the triggering input.
    pub fn header_mut(&mut self) -> &mut MessageHeader {
        &mut self.header
    }

    /// The header as it stands.
    pub fn header(&self) -> &MessageHeader {
        &self.header
    }

    /// Tensor placement.
    pub fn layout(&self) -> &Arc<MessageLayout> {
        &self.layout
    }

    /// A writable view of tensor `name`. The buffer may hold an earlier
    /// message's values: write every element you send.
    pub fn tensor_mut<T: Element>(
        &mut self,
        name: &str,
    ) -> Result<TensorViewMut<'_, T>, MessageError> {
        let t = find(&self.layout, name, T::DTYPE)?;
        let (offset, len, shape) = (t.offset, t.len, t.shape.clone());
        let bytes = self.storage.bytes_mut().ok_or(MessageError::ReadOnly)?;
        Ok(TensorViewMut::new(
            shape,
            bytemuck::cast_slice_mut(&mut bytes[offset..offset + len]),
        ))
    }

    /// Read access while writing.
    pub fn tensor<T: Element>(&self, name: &str) -> Result<TensorView<'_, T>, MessageError> {
        let t = find(&self.layout, name, T::DTYPE)?;
        let bytes = &self.storage.bytes()[t.offset..t.offset + t.len];
        Ok(TensorView::new(&t.shape, bytemuck::cast_slice(bytes)))
    }

    /// The whole buffer, writable (for readers that fill it in one go, such as
    /// a file read straight into the lent buffer).
    pub fn bytes_mut(&mut self) -> Result<&mut [u8], MessageError> {
        let total = self.layout.total_bytes();
        let bytes = self.storage.bytes_mut().ok_or(MessageError::ReadOnly)?;
        Ok(&mut bytes[..total])
    }

    /// Splits into parts (used by transports that send the storage on).
    pub fn into_parts(self) -> (MessageHeader, Arc<MessageLayout>, Storage) {
        (self.header, self.layout, self.storage)
    }

    /// Makes the message immutable and shareable. Transports call this.
    pub fn freeze(self) -> Message {
        Message {
            inner: Arc::new(MessageInner {
                header: self.header,
                origin_ns: self.origin_ns,
                layout: self.layout,
                storage: self.storage,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_tensor_message() -> OutputMessage {
        let layout = Arc::new(MessageLayout::new(&[
            ("a", DType::F32, &[2, 2]),
            ("m", DType::U8, &[4]),
        ]));
        let storage = Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes()));
        OutputMessage::new(MessageHeader::default(), layout, storage)
    }

    #[test]
    fn typed_access_checks_names_and_dtypes() {
        let mut out = two_tensor_message();
        out.tensor_mut::<f32>("a")
            .unwrap()
            .data_mut()
            .copy_from_slice(&[1., 2., 3., 4.]);
        out.tensor_mut::<u8>("m").unwrap().data_mut()[3] = 9;
        let msg = out.freeze();
        assert_eq!(msg.tensor::<f32>("a").unwrap().at(&[1, 0]), 3.0);
        assert_eq!(msg.tensor::<u8>("m").unwrap().data()[3], 9);
        let e = msg.tensor::<f64>("a").unwrap_err();
        assert_eq!(e.to_string(), "tensor `a` is f32, not f64");
        let e = msg.tensor::<f32>("b").unwrap_err();
        assert!(e.to_string().contains("it has: a, m"), "{e}");
    }

    #[test]
    fn clones_share_the_buffer() {
        let msg = two_tensor_message().freeze();
        let other = msg.clone();
        assert!(msg.same_buffer(&other));
        assert_eq!(msg.handle_count(), 2);
    }

    #[test]
    fn short_storage_is_refused() {
        let layout = Arc::new(MessageLayout::new(&[("a", DType::F32, &[100])]));
        let e = Message::from_storage(
            MessageHeader::default(),
            layout,
            Storage::Pooled(PooledBuffer::unpooled(10)),
        )
        .unwrap_err();
        assert_eq!(
            e,
            MessageError::Truncated {
                expected: 448,
                actual: 10
            }
        );
    }
}
