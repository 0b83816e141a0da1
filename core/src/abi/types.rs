//! The `#[repr(C)]` types of the plugin ABI, version [`ABI_VERSION`].
//!
//! Nothing with a Rust layout crosses the boundary: only these structs,
//! integers, raw pointers and `extern "C"` function pointers. Rich data
//! (descriptors, params, schemas) crosses as JSON text.
//!
//! # Ownership rules
//!
//! - Memory is freed by the side that allocated it. Strings the plugin
//!   allocates ([`RfString`]) are freed through the plugin's
//!   [`RfPluginVTable::free_string`]; error text the host makes is an
//!   [`RfStr`] into a host buffer, valid until the next call on the same
//!   [`RfHostOutputs::ctx`] from the same thread, which the plugin copies.
//! - A host message ([`RfMessageRef`]) is borrowed for the duration of
//!   `process`. To keep it longer, the plugin calls
//!   [`RfMessageRef::retain`], which returns a new handle to the same bytes
//!   that it must give to [`RfMessageRef::release`] exactly once.
//! - A lent output buffer ([`RfLentBuffer`]) belongs to the host; the plugin
//!   writes it and hands it back with [`RfHostOutputs::send`] or
//!   [`RfHostOutputs::discard`], exactly once, before the node is destroyed.

use crate::message::MessageHeader;
use std::ffi::c_void;
use std::mem::{align_of, size_of};

/// Version of this ABI. A loader refuses a plugin with another version.
pub const ABI_VERSION: u32 = 2;

/// Name of the symbol a plugin library exports:
/// `extern "C" fn radarflow_plugin_entry() -> *const RfPluginVTable`.
pub const ENTRY_SYMBOL: &str = "radarflow_plugin_entry";

/// [`ENTRY_SYMBOL`], NUL-terminated, for symbol lookup.
pub const ENTRY_SYMBOL_NUL: &[u8] = b"radarflow_plugin_entry\0";

/// Highest tensor rank the ABI carries.
pub const MAX_RANK: usize = 8;

/// The host's log function, handed to a plugin by
/// [`RfPluginVTable::set_logger`]: `level` is 1 (error) to 5 (trace),
/// `target` the plugin module that logged, `message` the formatted event
/// (its message, then its fields as `key=value`). Both strings are borrowed
/// for the call. Callable from any thread; a call made while the host runs
/// one of the node's vtable functions is logged inside that node's span.
pub type RfLogFn = unsafe extern "C" fn(level: u32, target: RfStr, message: RfStr);

/// Type of the entry symbol.
pub type RfEntryFn = unsafe extern "C" fn() -> *const RfPluginVTable;

/// Result of a call across the boundary.
#[repr(transparent)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RfStatus(pub u32);

impl RfStatus {
    /// Success (for `process`: keep going).
    pub const OK: RfStatus = RfStatus(0);
    /// `process` only: the node has no more output.
    pub const END_OF_STREAM: RfStatus = RfStatus(1);
    /// An error; the error string says which.
    pub const ERROR: RfStatus = RfStatus(2);
    /// A panic, caught at the boundary; the error string holds its message.
    pub const PANIC: RfStatus = RfStatus(3);
}

/// A borrowed UTF-8 string: pointer and length, no NUL terminator.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfStr {
    /// First byte (may dangle when `len == 0`).
    pub ptr: *const u8,
    /// Length in bytes.
    pub len: usize,
}

impl RfStr {
    /// The empty string.
    pub const EMPTY: RfStr = RfStr {
        ptr: std::ptr::null(),
        len: 0,
    };

    /// A view of `s` (valid as long as `s` is).
    pub fn new(s: &str) -> RfStr {
        RfStr {
            ptr: s.as_ptr(),
            len: s.len(),
        }
    }
}

/// A string allocated by the plugin, freed by [`RfPluginVTable::free_string`].
/// A null `ptr` is the empty string and needs no freeing.
#[repr(C)]
#[derive(Debug)]
pub struct RfString {
    /// First byte of a `Box<[u8]>` of `len` bytes, or null.
    pub ptr: *mut u8,
    /// Length in bytes.
    pub len: usize,
}

impl RfString {
    /// No string.
    pub const NULL: RfString = RfString {
        ptr: std::ptr::null_mut(),
        len: 0,
    };
}

/// Placement of one tensor in a message buffer.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfTensor {
    /// Tensor name, UTF-8.
    pub name_ptr: *const u8,
    /// Length of the name in bytes.
    pub name_len: usize,
    /// Element type, [`crate::message::DType::code`].
    pub dtype: u32,
    /// Rank, at most [`MAX_RANK`].
    pub ndim: u32,
    /// Axis lengths; entries past `ndim` are 0.
    pub shape: [u64; MAX_RANK],
    /// Byte offset of the tensor in the buffer.
    pub offset: u64,
    /// Length of the tensor in bytes.
    pub len: u64,
}

/// A concrete shape, for lending buffers of explicit shapes.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfShape {
    /// Rank, at most [`MAX_RANK`].
    pub ndim: u32,
    /// Axis lengths; entries past `ndim` are 0.
    pub dims: [u64; MAX_RANK],
}

/// A host message, borrowed for the duration of one `process` call.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfMessageRef {
    /// Sequence, stamp, frame.
    pub header: MessageHeader,
    /// First byte of the message buffer (read-only).
    pub data: *const u8,
    /// Length of the buffer in bytes.
    pub data_len: usize,
    /// Tensor placements, `n_tensors` of them.
    pub tensors: *const RfTensor,
    /// Number of tensors.
    pub n_tensors: usize,
    /// Opaque host handle to the message (borrowed).
    pub handle: *const c_void,
    /// Returns a new owned handle to the same message: `data` stays valid
    /// until it is released.
    pub retain: unsafe extern "C" fn(handle: *const c_void) -> *const c_void,
    /// Releases a handle returned by `retain`.
    pub release: unsafe extern "C" fn(handle: *const c_void),
}

/// One input port of a `process` call.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfInput {
    /// Port name, UTF-8.
    pub name_ptr: *const u8,
    /// Length of the name in bytes.
    pub name_len: usize,
    /// The message on the port, or null when there is none.
    pub message: *const RfMessageRef,
}

/// A buffer the host lent to the plugin for one output message.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfLentBuffer {
    /// Host handle, given back to `send` or `discard`.
    pub handle: u64,
    /// First byte of the writable buffer; valid until `send` or `discard`.
    pub data: *mut u8,
    /// Length of the buffer in bytes.
    pub len: usize,
    /// Tensor placements (host memory, valid until the next `lend`).
    pub tensors: *const RfTensor,
    /// Number of tensors.
    pub n_tensors: usize,
}

/// The host's output table, passed to `process`. `ctx` and the functions
/// stay valid for the life of the node (a lent buffer may be kept across
/// calls); `lend`, `send` and `forward` work only during a `process` call.
/// On `ERROR` or `PANIC`, `*error` is host text (see the module docs).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfHostOutputs {
    /// Host context, passed back to each function.
    pub ctx: *mut c_void,
    /// Lends a buffer for output `port` (index into the descriptor's
    /// outputs), laid out from its resolved schema when `shapes` is null, or
    /// from `n_shapes` explicit shapes; its header starts as `*header`.
    pub lend: unsafe extern "C" fn(
        ctx: *mut c_void,
        port: usize,
        shapes: *const RfShape,
        n_shapes: usize,
        header: *const MessageHeader,
        out: *mut RfLentBuffer,
        error: *mut RfStr,
    ) -> RfStatus,
    /// Publishes a lent buffer on `port` with `*header`; the handle is
    /// consumed whatever the outcome.
    pub send: unsafe extern "C" fn(
        ctx: *mut c_void,
        port: usize,
        handle: u64,
        header: *const MessageHeader,
        error: *mut RfStr,
    ) -> RfStatus,
    /// Gives a lent buffer back unsent. Safe from any thread.
    pub discard: unsafe extern "C" fn(ctx: *mut c_void, handle: u64),
    /// Publishes a host message (an [`RfMessageRef::handle`] or a retained
    /// handle) unchanged on `port`, without copying.
    pub forward: unsafe extern "C" fn(
        ctx: *mut c_void,
        port: usize,
        message: *const c_void,
        error: *mut RfStr,
    ) -> RfStatus,
}

/// The first fields of every version of [`RfPluginVTable`]: a loader reads
/// these before trusting anything else.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfVTableHeader {
    /// The plugin's [`ABI_VERSION`].
    pub abi_version: u32,
    /// The plugin's [`LAYOUT_FINGERPRINT`].
    pub layout_fingerprint: u64,
}

/// What a plugin library exports, through [`ENTRY_SYMBOL`]. Built by
/// [`crate::export_plugin!`]; `'static` in the plugin.
///
/// Strings in (`params`, `inputs`, `context`) are JSON borrowed for the call.
/// On `ERROR` or `PANIC`, `*error` is a plugin string for
/// [`RfPluginVTable::free_string`].
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RfPluginVTable {
    /// Must stay the first field: [`ABI_VERSION`] of the plugin.
    pub abi_version: u32,
    /// Must stay the second field: [`LAYOUT_FINGERPRINT`] of the plugin.
    pub layout_fingerprint: u64,
    /// Writes the JSON of the plugin's `PluginDescriptor` (on `OK`) or a
    /// panic message (on `PANIC`) into `*out`; the text is owned by the
    /// plugin and valid forever.
    pub descriptor: unsafe extern "C" fn(out: *mut RfStr) -> RfStatus,
    /// `Plugin::output_schemas`: params JSON and input-schemas JSON in; the
    /// output-schemas JSON (on `OK`) or an error into `*out`.
    pub output_schemas:
        unsafe extern "C" fn(params: RfStr, inputs: RfStr, out: *mut RfString) -> RfStatus,
    /// `Plugin::new`: params JSON and context JSON
    /// (`{node_id, graph_dir, input_schemas, output_schemas}`) in; the
    /// instance into `*instance` on `OK`.
    pub create: unsafe extern "C" fn(
        params: RfStr,
        context: RfStr,
        instance: *mut *mut c_void,
        error: *mut RfString,
    ) -> RfStatus,
    /// `Plugin::start`.
    pub start: unsafe extern "C" fn(instance: *mut c_void, error: *mut RfString) -> RfStatus,
    /// `Plugin::process`: `OK` is continue, `END_OF_STREAM` is end of stream.
    pub process: unsafe extern "C" fn(
        instance: *mut c_void,
        inputs: *const RfInput,
        n_inputs: usize,
        outputs: *const RfHostOutputs,
        default_header: *const MessageHeader,
        error: *mut RfString,
    ) -> RfStatus,
    /// `Plugin::stop`.
    pub stop: unsafe extern "C" fn(instance: *mut c_void, error: *mut RfString) -> RfStatus,
    /// `Plugin::expected_frames`: returns 1 and writes `*frames`, or 0 for none.
    pub expected_frames: unsafe extern "C" fn(instance: *const c_void, frames: *mut u64) -> u32,
    /// Drops the instance.
    pub destroy: unsafe extern "C" fn(instance: *mut c_void),
    /// Frees a string the plugin allocated.
    pub free_string: unsafe extern "C" fn(s: RfString),
    /// Called by the host each time it loads the library: from then on the
    /// plugin's `tracing` events at `max_level` (1 error .. 5 trace; the
    /// highest given so far) or more severe go to `log` (version 2 on).
    pub set_logger: unsafe extern "C" fn(log: RfLogFn, max_level: u32),
}

const fn fnv1a(words: &[u64]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < words.len() {
        let bytes = words[i].to_le_bytes();
        let mut j = 0;
        while j < 8 {
            hash ^= bytes[j] as u64;
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
            j += 1;
        }
        i += 1;
    }
    hash
}

macro_rules! sizes {
    ($($t:ty),*) => { [ABI_VERSION as u64, $(size_of::<$t>() as u64, align_of::<$t>() as u64),*] };
}

/// FNV-1a over [`ABI_VERSION`] and the size and alignment of every ABI
/// struct (and of [`MessageHeader`]): a plugin built against other layouts
/// (another target, or an edited struct under the same version) differs.
pub const LAYOUT_FINGERPRINT: u64 = fnv1a(&sizes!(
    MessageHeader,
    RfStatus,
    RfStr,
    RfString,
    RfTensor,
    RfShape,
    RfMessageRef,
    RfInput,
    RfLentBuffer,
    RfHostOutputs,
    RfVTableHeader,
    RfPluginVTable
));

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::offset_of;

    #[test]
    fn the_vtable_starts_with_its_header() {
        assert_eq!(offset_of!(RfPluginVTable, abi_version), 0);
        assert_eq!(
            offset_of!(RfPluginVTable, layout_fingerprint),
            offset_of!(RfVTableHeader, layout_fingerprint)
        );
    }

    #[test]
    fn the_fingerprint_depends_on_every_number() {
        assert_ne!(fnv1a(&[1, 2]), fnv1a(&[2, 1]));
        assert_ne!(fnv1a(&[1, 2]), fnv1a(&[1, 2, 0]));
        assert_ne!(LAYOUT_FINGERPRINT, 0);
    }
}
