//! The host side of the ABI: loading a plugin library and driving its nodes.
//!
//! Libraries are never unloaded: once a plugin has run, its code and statics
//! may still be referenced (its descriptor text, thread-local destructors,
//! threads it started, function pointers in host tables), so closing it could
//! turn any of those into a jump into unmapped memory. The `Library` is leaked
//! on purpose; [`crate::PluginRegistry`] loads each path once.

use super::marshal::{WireContext, slice_from, status_error, str_from, tensor_desc};
use super::types::{
    ABI_VERSION, ENTRY_SYMBOL, ENTRY_SYMBOL_NUL, LAYOUT_FINGERPRINT, RfEntryFn, RfHostOutputs,
    RfInput, RfLentBuffer, RfMessageRef, RfPluginVTable, RfShape, RfStatus, RfStr, RfString,
    RfTensor, RfVTableHeader,
};
use crate::message::{Message, MessageHeader, OutputMessage};
use crate::node::{Node, PluginFactory, PluginOrigin, panic_message};
use crate::params::Params;
use crate::plugin::{
    Flow, Inputs, NodeContext, Outputs, PluginDescriptor, PluginError, PortSchemas,
};
use std::collections::HashMap;
use std::ffi::c_void;
use std::fmt;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

/// Why a shared-library plugin could not be loaded. Each message names the
/// library.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LoadError {
    /// The library could not be opened.
    Open {
        /// Library path.
        path: String,
        /// The loader's reason.
        reason: String,
    },
    /// The library does not export [`ENTRY_SYMBOL`].
    NoEntry {
        /// Library path.
        path: String,
    },
    /// The plugin was built for another ABI version.
    AbiVersion {
        /// Library path.
        path: String,
        /// The plugin's version.
        found: u32,
        /// This runtime's version.
        expected: u32,
    },
    /// Same version, but the ABI structs have other layouts.
    Fingerprint {
        /// Library path.
        path: String,
        /// The plugin's fingerprint.
        found: u64,
        /// This runtime's fingerprint.
        expected: u64,
    },
    /// The descriptor could not be read.
    BadDescriptor {
        /// Library path.
        path: String,
        /// What was wrong.
        reason: String,
    },
}

const CORE_VERSION: &str = env!("CARGO_PKG_VERSION");

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LoadError::Open { path, reason } => {
                write!(f, "cannot load plugin library {path}: {reason}")
            }
            LoadError::NoEntry { path } => write!(
                f,
                "{path} is not a radarflow plugin: no symbol {ENTRY_SYMBOL}"
            ),
            LoadError::AbiVersion {
                path,
                found,
                expected,
            } => write!(
                f,
                "plugin library {path} was built for radarflow plugin ABI v{found}, this runtime \
                 speaks v{expected}: rebuild the plugin against radarflow-core {CORE_VERSION}"
            ),
            LoadError::Fingerprint {
                path,
                found,
                expected,
            } => write!(
                f,
                "plugin library {path} has ABI layout fingerprint {found:#018x}, this runtime \
                 expects {expected:#018x} (same ABI v{ABI_VERSION}, different struct layouts): \
                 rebuild the plugin against radarflow-core {CORE_VERSION} for this target"
            ),
            LoadError::BadDescriptor { path, reason } => {
                write!(
                    f,
                    "plugin library {path} has an unusable descriptor: {reason}"
                )
            }
        }
    }
}

impl std::error::Error for LoadError {}

/// An error's text followed by its sources': libloading says only "dlopen
/// failed" and keeps the OS's reason ("cannot open shared object file: No
/// such file or directory") in its source.
fn with_sources(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(s) = next {
        let part = s.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        next = s.source();
    }
    text
}

/// Checks a plugin's ABI version.
pub(crate) fn check_version(path: &Path, abi_version: u32) -> Result<(), LoadError> {
    if abi_version != ABI_VERSION {
        return Err(LoadError::AbiVersion {
            path: path.display().to_string(),
            found: abi_version,
            expected: ABI_VERSION,
        });
    }
    Ok(())
}

/// Checks the version, then the layout fingerprint, of a plugin's vtable.
pub(crate) fn check_header(
    path: &Path,
    abi_version: u32,
    fingerprint: u64,
) -> Result<(), LoadError> {
    check_version(path, abi_version)?;
    if fingerprint != LAYOUT_FINGERPRINT {
        return Err(LoadError::Fingerprint {
            path: path.display().to_string(),
            found: fingerprint,
            expected: LAYOUT_FINGERPRINT,
        });
    }
    Ok(())
}

/// Loads the plugin in the shared library at `path` (never unloaded: see
/// the module docs).
pub fn load_library(path: &Path) -> Result<Arc<dyn PluginFactory>, LoadError> {
    let shown = || path.display().to_string();
    // SAFETY: opening a library runs its initialisers: a plugin library is
    // code the user chose to run in this process, trusted by design.
    let library = unsafe { libloading::Library::new(path) }.map_err(|e| LoadError::Open {
        path: shown(),
        reason: with_sources(&e),
    })?;
    // Never unloaded (module docs): leak it before anything can run.
    let library: &'static libloading::Library = Box::leak(Box::new(library));
    // SAFETY: the symbol, if present, has the ABI's entry type; a library
    // exporting that name with another type is not honouring the ABI.
    let entry: RfEntryFn = match unsafe { library.get::<RfEntryFn>(ENTRY_SYMBOL_NUL) } {
        Ok(symbol) => *symbol,
        Err(_) => return Err(LoadError::NoEntry { path: shown() }),
    };
    // SAFETY: the entry function takes nothing and returns a pointer.
    let vtable = unsafe { entry() };
    if vtable.is_null() {
        return Err(LoadError::BadDescriptor {
            path: shown(),
            reason: format!("{ENTRY_SYMBOL} returned null"),
        });
    }
    // SAFETY: every ABI version starts its vtable with a u32 version.
    let abi_version = unsafe { vtable.cast::<u32>().read() };
    check_version(path, abi_version)?;
    // SAFETY: same version: the vtable starts with `RfVTableHeader`.
    let header = unsafe { vtable.cast::<RfVTableHeader>().read() };
    check_header(path, header.abi_version, header.layout_fingerprint)?;
    // SAFETY: same version and layouts: it is an `RfPluginVTable`, `'static`
    // in a library that is never unloaded.
    let vtable: &'static RfPluginVTable = unsafe { &*vtable };
    // SAFETY: `host_log` is a function of this binary, callable for the
    // life of the process, as `set_logger` requires.
    unsafe { (vtable.set_logger)(host_log, host_max_level()) };
    Ok(Arc::new(LibraryFactory::from_vtable(path, vtable)?))
}

/// The most verbose level this process logs, as the ABI numbers levels.
fn host_max_level() -> u32 {
    use tracing::level_filters::LevelFilter;
    match LevelFilter::current() {
        LevelFilter::OFF => 0,
        LevelFilter::ERROR => 1,
        LevelFilter::WARN => 2,
        LevelFilter::INFO => 3,
        LevelFilter::DEBUG => 4,
        _ => 5,
    }
}

/// A plugin library's log event, re-emitted here: it reaches this
/// process's subscriber inside the span current on this thread (the node's,
/// when the plugin logs from one of its calls), under the target
/// `radarflow_plugin` with the plugin's own module as `module`.
unsafe extern "C" fn host_log(level: u32, target: RfStr, message: RfStr) {
    // SAFETY: the plugin passes strings valid for the call (ABI).
    let (target, message) = unsafe { (str_from(target), str_from(message)) };
    let target = target.unwrap_or("?");
    let message: std::borrow::Cow<str> = match message {
        Ok(m) => m.into(),
        Err(e) => e.into(),
    };
    match level {
        1 => tracing::error!(target: "radarflow_plugin", module = target, "{message}"),
        2 => tracing::warn!(target: "radarflow_plugin", module = target, "{message}"),
        3 => tracing::info!(target: "radarflow_plugin", module = target, "{message}"),
        4 => tracing::debug!(target: "radarflow_plugin", module = target, "{message}"),
        _ => tracing::trace!(target: "radarflow_plugin", module = target, "{message}"),
    }
}

/// A plugin loaded from a shared library.
pub struct LibraryFactory {
    path: PathBuf,
    vtable: &'static RfPluginVTable,
    descriptor: PluginDescriptor,
}

impl fmt::Debug for LibraryFactory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LibraryFactory")
            .field("path", &self.path)
            .field("plugin", &self.descriptor.name)
            .finish()
    }
}

/// Copies a plugin string and frees it on the plugin side.
fn take_string(vtable: &RfPluginVTable, s: RfString) -> String {
    if s.ptr.is_null() {
        return String::new();
    }
    // SAFETY: the plugin made `len` bytes at `ptr`, alive until freed below.
    let text = unsafe {
        str_from(RfStr {
            ptr: s.ptr,
            len: s.len,
        })
    }
    .map(String::from)
    .unwrap_or_else(|e| e);
    // SAFETY: the plugin's own string, freed once by the plugin's allocator.
    unsafe { (vtable.free_string)(s) };
    text
}

impl LibraryFactory {
    /// A factory over a checked vtable (the library it lives in is never
    /// unloaded).
    pub(crate) fn from_vtable(
        path: &Path,
        vtable: &'static RfPluginVTable,
    ) -> Result<LibraryFactory, LoadError> {
        let bad = |reason: String| LoadError::BadDescriptor {
            path: path.display().to_string(),
            reason,
        };
        let mut text = RfStr::EMPTY;
        // SAFETY: a checked vtable; `text` is writable.
        let status = unsafe { (vtable.descriptor)(&mut text) };
        // SAFETY: the plugin's descriptor text is valid forever.
        let text = unsafe { str_from(text) }.map_err(bad)?;
        if status != RfStatus::OK {
            return Err(bad(status_error(status, text.to_string()).to_string()));
        }
        let descriptor: PluginDescriptor =
            serde_json::from_str(text).map_err(|e| bad(format!("bad descriptor JSON: {e}")))?;
        Ok(LibraryFactory {
            path: path.to_path_buf(),
            vtable,
            descriptor,
        })
    }

    /// The library's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl PluginFactory for LibraryFactory {
    fn descriptor(&self) -> &PluginDescriptor {
        &self.descriptor
    }

    fn origin(&self) -> PluginOrigin {
        PluginOrigin::Library(self.path.clone())
    }

    fn output_schemas(&self, params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let params = serde_json::to_string(params).map_err(|e| e.to_string())?;
        let inputs = serde_json::to_string(inputs).map_err(|e| e.to_string())?;
        let mut out = RfString::NULL;
        // SAFETY: strings valid for the call; `out` writable.
        let status = unsafe {
            (self.vtable.output_schemas)(RfStr::new(&params), RfStr::new(&inputs), &mut out)
        };
        let text = take_string(self.vtable, out);
        if status != RfStatus::OK {
            return Err(status_error(status, text).to_string());
        }
        serde_json::from_str(&text)
            .map_err(|e| format!("bad output schemas JSON from the plugin: {e}"))
    }

    fn create(&self, params: &Params, ctx: &NodeContext) -> Result<Box<dyn Node>, PluginError> {
        let params = serde_json::to_string(params).map_err(|e| e.to_string())?;
        let context =
            serde_json::to_string(&WireContext::from_context(ctx)).map_err(|e| e.to_string())?;
        let mut instance: *mut c_void = std::ptr::null_mut();
        let mut err = RfString::NULL;
        // SAFETY: strings valid for the call; outputs writable.
        let status = unsafe {
            (self.vtable.create)(
                RfStr::new(&params),
                RfStr::new(&context),
                &mut instance,
                &mut err,
            )
        };
        let text = take_string(self.vtable, err);
        if status != RfStatus::OK {
            return Err(status_error(status, text));
        }
        if instance.is_null() {
            return Err(PluginError::new("the plugin created a null instance"));
        }
        Ok(Box::new(LibraryNode {
            vtable: self.vtable,
            instance,
            host: std::mem::ManuallyDrop::new(Box::new(HostCtx {
                output_names: self
                    .descriptor
                    .outputs
                    .iter()
                    .map(|p| p.name.clone())
                    .collect(),
                call: Mutex::new(CallState {
                    outputs: std::ptr::null_mut(),
                    tensors: Vec::new(),
                    error: String::new(),
                }),
                lent: Mutex::new(Lent::default()),
            })),
            tensors: Vec::new(),
            messages: Vec::new(),
            inputs: Vec::new(),
        }))
    }
}

/// A node of a library plugin.
struct LibraryNode {
    vtable: &'static RfPluginVTable,
    instance: *mut c_void,
    /// Leaked instead of dropped if the plugin still holds lent buffers when
    /// the node goes (they call back into it when dropped).
    host: std::mem::ManuallyDrop<Box<HostCtx>>,
    // Scratch arrays for `process`, reused from call to call; their
    // pointers are only meaningful during a call.
    tensors: Vec<RfTensor>,
    messages: Vec<RfMessageRef>,
    inputs: Vec<RfInput>,
}

// SAFETY: the instance is a `Plugin`, which is `Send`, used by one call at a
// time (`&mut self`); the host context is behind mutexes; the scratch
// pointers are dead between calls.
unsafe impl Send for LibraryNode {}

impl LibraryNode {
    fn status(&self, status: RfStatus, err: RfString) -> Result<(), PluginError> {
        let text = take_string(self.vtable, err);
        if status == RfStatus::OK {
            Ok(())
        } else {
            Err(status_error(status, text))
        }
    }

    /// Fills the scratch arrays from `inputs` (pointers into `inputs`).
    fn marshal(&mut self, inputs: &Inputs) -> Result<(), PluginError> {
        self.tensors.clear();
        self.messages.clear();
        self.inputs.clear();
        let mut spans = Vec::new();
        for (_, m) in inputs.iter() {
            if let Some(m) = m {
                let start = self.tensors.len();
                for t in m.layout().tensors() {
                    self.tensors.push(tensor_desc(t)?);
                }
                spans.push(Some((start, self.tensors.len() - start)));
            } else {
                spans.push(None);
            }
        }
        for ((_, m), span) in inputs.iter().zip(&spans) {
            if let (Some(m), Some((start, n))) = (m, span) {
                self.messages.push(RfMessageRef {
                    header: *m.header(),
                    data: m.bytes().as_ptr(),
                    data_len: m.bytes().len(),
                    tensors: self.tensors[*start..].as_ptr(),
                    n_tensors: *n,
                    handle: (m as *const Message).cast::<c_void>(),
                    retain: host_retain,
                    release: host_release,
                });
            }
        }
        let mut next = 0;
        for ((name, _), span) in inputs.iter().zip(&spans) {
            let message = if span.is_some() {
                next += 1;
                &self.messages[next - 1] as *const RfMessageRef
            } else {
                std::ptr::null()
            };
            self.inputs.push(RfInput {
                name_ptr: name.as_ptr(),
                name_len: name.len(),
                message,
            });
        }
        Ok(())
    }
}

impl Node for LibraryNode {
    fn start(&mut self) -> Result<(), PluginError> {
        let mut err = RfString::NULL;
        // SAFETY: a live instance, one call at a time; `err` writable.
        let status = unsafe { (self.vtable.start)(self.instance, &mut err) };
        self.status(status, err)
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        self.marshal(inputs)?;
        let header = outputs.default_header();
        let table = RfHostOutputs {
            ctx: (&**self.host as *const HostCtx).cast_mut().cast::<c_void>(),
            lend: host_lend,
            send: host_send,
            discard: host_discard,
            forward: host_forward,
        };
        self.host.call().outputs = (outputs as *mut Outputs<'_>).cast::<c_void>();
        let mut err = RfString::NULL;
        // SAFETY: a live instance, one call at a time; the scratch arrays
        // point into `inputs`, alive for the call; the table's ctx outlives
        // the instance.
        let status = unsafe {
            (self.vtable.process)(
                self.instance,
                self.inputs.as_ptr(),
                self.inputs.len(),
                &table,
                &header,
                &mut err,
            )
        };
        self.host.call().outputs = std::ptr::null_mut();
        let text = take_string(self.vtable, err);
        match status {
            RfStatus::OK => Ok(Flow::Continue),
            RfStatus::END_OF_STREAM => Ok(Flow::EndOfStream),
            other => Err(status_error(other, text)),
        }
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        let mut err = RfString::NULL;
        // SAFETY: a live instance, one call at a time; `err` writable.
        let status = unsafe { (self.vtable.stop)(self.instance, &mut err) };
        self.status(status, err)
    }

    fn expected_frames(&self) -> Option<u64> {
        let mut frames = 0u64;
        // SAFETY: a live instance; `frames` writable.
        let some = unsafe { (self.vtable.expected_frames)(self.instance, &mut frames) };
        (some != 0).then_some(frames)
    }
}

impl Drop for LibraryNode {
    fn drop(&mut self) {
        // SAFETY: a live instance, destroyed once.
        unsafe { (self.vtable.destroy)(self.instance) };
        let outstanding = lock(&self.host.lent).buffers.len();
        if outstanding == 0 {
            // SAFETY: dropped once, here; nothing of the plugin refers to it
            // any more (destroyed, no lent buffer left to discard).
            unsafe { std::mem::ManuallyDrop::drop(&mut self.host) };
        } else {
            // A plugin thread may still drop a lent buffer and call
            // `discard` on this context: keep it alive (a small leak).
            tracing::warn!(
                "a library plugin outlived its node holding {outstanding} lent buffers; \
                 keeping its host context alive"
            );
        }
    }
}

/// The host side of [`RfHostOutputs`], one per node, alive as long as it.
struct HostCtx {
    output_names: Vec<String>,
    /// State of the `process` call under way (used on its thread only).
    call: Mutex<CallState>,
    /// Buffers lent and not yet sent or discarded (any thread may discard).
    lent: Mutex<Lent>,
}

struct CallState {
    /// `*mut Outputs` of the call under way, null between calls.
    outputs: *mut c_void,
    /// Descriptors of the last lent buffer.
    tensors: Vec<RfTensor>,
    /// Text of the last failure, lent to the plugin.
    error: String,
}

// SAFETY: the pointers are only dereferenced by the host callbacks during
// the `process` call that set them, on that call's thread.
unsafe impl Send for CallState {}

#[derive(Default)]
struct Lent {
    next: u64,
    buffers: HashMap<u64, OutputMessage>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl HostCtx {
    fn call(&self) -> MutexGuard<'_, CallState> {
        lock(&self.call)
    }

    fn port(&self, port: usize) -> Result<&str, PluginError> {
        self.output_names
            .get(port)
            .map(String::as_str)
            .ok_or_else(|| {
                PluginError::new(format!(
                    "the plugin used output port #{port}, it declares {}",
                    self.output_names.len()
                ))
            })
    }
}

/// Runs a host callback: its error or panic becomes a status and host text in
/// the context's error buffer.
///
/// # Safety
/// `ctx` must be a live [`HostCtx`]; `error` null or writable.
unsafe fn host_call(
    ctx: *mut c_void,
    error: *mut RfStr,
    f: impl FnOnce(&HostCtx, &mut CallState) -> Result<(), PluginError>,
) -> RfStatus {
    // SAFETY: guaranteed by the caller.
    let host = unsafe { &*ctx.cast_const().cast::<HostCtx>() };
    let r = catch_unwind(AssertUnwindSafe(|| {
        let mut call = host.call();
        if call.outputs.is_null() {
            return Err(PluginError::new(
                "outputs used outside a `process` call of this node",
            ));
        }
        f(host, &mut call)
    }));
    let e = match r {
        Ok(Ok(())) => return RfStatus::OK,
        Ok(Err(e)) => e,
        Err(payload) => PluginError::panicked(panic_message(payload.as_ref())),
    };
    let mut call = host.call();
    call.error = e.message().to_string();
    if !error.is_null() {
        // SAFETY: writable (caller); the text stays in `call.error` until
        // the next failure, on this call's thread.
        unsafe { error.write(RfStr::new(&call.error)) };
    }
    if e.is_panic() {
        RfStatus::PANIC
    } else {
        RfStatus::ERROR
    }
}

/// The `Outputs` of the call under way.
///
/// # Safety
/// `call.outputs` must be non-null, set by the `process` call under way.
unsafe fn outputs_of<'a>(call: &CallState) -> &'a mut Outputs<'a> {
    // SAFETY: guaranteed by the caller: it points to the `&mut Outputs` that
    // `LibraryNode::process` holds (and does not touch) during the call.
    unsafe { &mut *call.outputs.cast::<Outputs<'a>>() }
}

unsafe extern "C" fn host_lend(
    ctx: *mut c_void,
    port: usize,
    shapes: *const RfShape,
    n_shapes: usize,
    header: *const MessageHeader,
    out: *mut RfLentBuffer,
    error: *mut RfStr,
) -> RfStatus {
    let f = |host: &HostCtx, call: &mut CallState| {
        let name = host.port(port)?;
        // SAFETY: the plugin's header pointer is valid for the call (ABI).
        let header = unsafe { *header };
        // SAFETY: `process` is under way (checked by host_call).
        let outputs = unsafe { outputs_of(call) };
        let mut message = if shapes.is_null() {
            outputs.lend(name)?
        } else {
            // SAFETY: `n_shapes` shapes, valid for the call.
            let shapes = unsafe { slice_from(shapes, n_shapes) };
            let dims: Vec<Vec<usize>> = shapes
                .iter()
                .map(|s| {
                    let ndim = s.ndim as usize;
                    if ndim > s.dims.len() {
                        return Err(PluginError::new(format!(
                            "a lent shape has rank {ndim}, above the ABI's {}",
                            s.dims.len()
                        )));
                    }
                    Ok(s.dims[..ndim].iter().map(|&d| d as usize).collect())
                })
                .collect::<Result<_, _>>()?;
            let refs: Vec<&[usize]> = dims.iter().map(Vec::as_slice).collect();
            outputs.lend_shaped(name, &refs)?
        };
        *message.header_mut() = header;
        call.tensors.clear();
        for t in message.layout().tensors() {
            call.tensors.push(tensor_desc(t)?);
        }
        let bytes = message.bytes_mut()?;
        let (data, len) = (bytes.as_mut_ptr(), bytes.len());
        let mut lent = lock(&host.lent);
        lent.next += 1;
        let handle = lent.next;
        // The storage is on the heap: moving the message keeps `data`.
        lent.buffers.insert(handle, message);
        // SAFETY: `out` writable (ABI); descriptors live in `call.tensors`
        // until the next lend, names in the message's layout until it is
        // sent or discarded.
        unsafe {
            out.write(RfLentBuffer {
                handle,
                data,
                len,
                tensors: call.tensors.as_ptr(),
                n_tensors: call.tensors.len(),
            })
        };
        Ok(())
    };
    // SAFETY: the plugin passes this node's ctx and valid pointers (ABI).
    unsafe { host_call(ctx, error, f) }
}

unsafe extern "C" fn host_send(
    ctx: *mut c_void,
    port: usize,
    handle: u64,
    header: *const MessageHeader,
    error: *mut RfStr,
) -> RfStatus {
    // SAFETY: the plugin passes this node's ctx (ABI).
    let host = unsafe { &*ctx.cast_const().cast::<HostCtx>() };
    // The buffer is consumed whatever the outcome, even outside `process`.
    let taken = catch_unwind(AssertUnwindSafe(|| {
        lock(&host.lent).buffers.remove(&handle)
    }))
    .ok()
    .flatten();
    let f = move |host: &HostCtx, call: &mut CallState| {
        let mut message = taken
            .ok_or_else(|| PluginError::new(format!("no lent buffer #{handle} on this node")))?;
        let name = host.port(port)?;
        // SAFETY: valid for the call (ABI).
        *message.header_mut() = unsafe { *header };
        // SAFETY: `process` is under way (checked by host_call).
        unsafe { outputs_of(call) }.send(name, message)
    };
    // SAFETY: the plugin passes this node's ctx and valid pointers (ABI).
    unsafe { host_call(ctx, error, f) }
}

unsafe extern "C" fn host_discard(ctx: *mut c_void, handle: u64) {
    // SAFETY: the plugin passes this node's ctx, alive as long as the node.
    let host = unsafe { &*ctx.cast_const().cast::<HostCtx>() };
    let _ = catch_unwind(AssertUnwindSafe(|| {
        let message = lock(&host.lent).buffers.remove(&handle);
        drop(message);
    }));
}

unsafe extern "C" fn host_forward(
    ctx: *mut c_void,
    port: usize,
    message: *const c_void,
    error: *mut RfStr,
) -> RfStatus {
    let f = |host: &HostCtx, call: &mut CallState| {
        if message.is_null() {
            return Err(PluginError::new("forward of a null message"));
        }
        // SAFETY: a live host message handle (ABI): a `Message`.
        let message = unsafe { &*message.cast::<Message>() };
        let name = host.port(port)?;
        // SAFETY: `process` is under way (checked by host_call).
        unsafe { outputs_of(call) }.forward(name, message)
    };
    // SAFETY: the plugin passes this node's ctx and valid pointers (ABI).
    unsafe { host_call(ctx, error, f) }
}

/// [`RfMessageRef::retain`]: a boxed clone of the message.
unsafe extern "C" fn host_retain(handle: *const c_void) -> *const c_void {
    catch_unwind(|| {
        // SAFETY: a live handle (ABI): a borrowed or boxed `Message`.
        let message = unsafe { &*handle.cast::<Message>() };
        Box::into_raw(Box::new(message.clone()))
            .cast_const()
            .cast::<c_void>()
    })
    .unwrap_or(std::ptr::null())
}

/// [`RfMessageRef::release`]: drops a boxed clone made by `host_retain`.
unsafe extern "C" fn host_release(handle: *const c_void) {
    if handle.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: made by `host_retain` (Box::into_raw), released once (ABI).
        drop(unsafe { Box::from_raw(handle.cast_mut().cast::<Message>()) })
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_library_gives_the_os_reason() {
        // Issue 14: a mistyped `.so` path said only "dlopen failed".
        let e = load_library(Path::new("/nonexistent/radarflow/libnope.so"))
            .err()
            .expect("no such library");
        let text = e.to_string();
        assert!(
            text.starts_with("cannot load plugin library /nonexistent/radarflow/libnope.so: "),
            "{text}"
        );
        assert!(text.contains("No such file or directory"), "{text}");
    }

    #[test]
    fn a_wrong_fingerprint_is_refused_naming_the_library() {
        let p = Path::new("/plugins/libx.so");
        assert_eq!(check_header(p, ABI_VERSION, LAYOUT_FINGERPRINT), Ok(()));
        let e = check_header(p, ABI_VERSION, LAYOUT_FINGERPRINT ^ 1).unwrap_err();
        assert_eq!(
            e,
            LoadError::Fingerprint {
                path: "/plugins/libx.so".into(),
                found: LAYOUT_FINGERPRINT ^ 1,
                expected: LAYOUT_FINGERPRINT
            }
        );
        let text = e.to_string();
        assert!(
            text.contains("/plugins/libx.so") && text.contains("fingerprint"),
            "{text}"
        );
        // The version is checked first: a fingerprint of another version
        // means nothing.
        let e = check_header(p, 7, 0).unwrap_err();
        assert!(matches!(e, LoadError::AbiVersion { found: 7, .. }), "{e:?}");
    }
}
