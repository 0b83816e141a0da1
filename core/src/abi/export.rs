//! The plugin side of the ABI: [`crate::export_plugin!`] and the generic
//! shims its vtable points to.
//!
//! Every shim catches panics (an unwinding panic across `extern "C"` would
//! abort the process) and reports them as [`RfStatus::PANIC`] with the panic
//! message. Host messages reach the plugin as [`Storage::External`] over the
//! host's memory and lent output buffers as writable external storage over
//! the host's buffer: nothing is copied.

use super::marshal::{
    WireContext, error_status, free_rf_string, layout_from, layout_matches, rf_string, shape_desc,
    slice_from, status_error, str_from,
};
use super::types::{
    ABI_VERSION, LAYOUT_FINGERPRINT, RfHostOutputs, RfInput, RfLentBuffer, RfLogFn, RfMessageRef,
    RfPluginVTable, RfShape, RfStatus, RfStr, RfString,
};
use crate::message::{
    ExternalStorage, Message, MessageHeader, MessageLayout, OutputMessage, Storage,
};
use crate::node::{guard, panic_message};
use crate::params::Params;
use crate::plugin::{Flow, Inputs, OutputBackend, Outputs, Plugin, PluginError, PortSchemas};
use std::any::Any;
use std::ffi::c_void;
use std::fmt;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, OnceLock};

/// Exports a [`Plugin`] from a `cdylib` crate, so that the runtime can load
/// it with `plugin = "path/to/libmy_plugin.so"`.
///
/// ```ignore
/// struct MyPlugin;
/// impl radarflow_core::Plugin for MyPlugin { /* ... */ }
/// radarflow_core::export_plugin!(MyPlugin);
/// ```
///
/// It defines the `radarflow_plugin_entry` symbol returning a `'static`
/// [`RfPluginVTable`](crate::abi::RfPluginVTable). One plugin per library.
#[macro_export]
macro_rules! export_plugin {
    ($plugin:ty) => {
        /// Entry point of this radarflow plugin library.
        #[unsafe(no_mangle)]
        pub extern "C" fn radarflow_plugin_entry() -> *const $crate::abi::RfPluginVTable {
            unsafe extern "C" fn descriptor(out: *mut $crate::abi::RfStr) -> $crate::abi::RfStatus {
                static CELL: $crate::abi::export::DescriptorCell =
                    $crate::abi::export::DescriptorCell::new();
                // SAFETY: the host passes a writable `out`, as the ABI requires.
                unsafe { $crate::abi::export::descriptor_shim::<$plugin>(&CELL, out) }
            }
            static VTABLE: $crate::abi::RfPluginVTable =
                $crate::abi::export::vtable::<$plugin>(descriptor);
            &VTABLE
        }
    };
}

/// Where a plugin keeps its descriptor JSON (or the panic that made it
/// fail), computed once and valid forever.
pub type DescriptorCell = OnceLock<(RfStatus, Box<str>)>;

/// The type of the descriptor function the macro defines.
pub type DescriptorFn = unsafe extern "C" fn(out: *mut RfStr) -> RfStatus;

/// The vtable of plugin `P`.
pub const fn vtable<P: Plugin>(descriptor: DescriptorFn) -> RfPluginVTable {
    RfPluginVTable {
        abi_version: ABI_VERSION,
        layout_fingerprint: LAYOUT_FINGERPRINT,
        descriptor,
        output_schemas: plugin_shim_output_schemas::<P>,
        create: plugin_shim_create::<P>,
        start: plugin_shim_start::<P>,
        process: plugin_shim_process::<P>,
        stop: plugin_shim_stop::<P>,
        expected_frames: plugin_shim_expected_frames::<P>,
        destroy: plugin_shim_destroy::<P>,
        free_string: plugin_shim_free_string,
        set_logger: plugin_shim_set_logger,
    }
}

/// The host's log function, once [`plugin_shim_set_logger`] has run.
static HOST_LOG: OnceLock<RfLogFn> = OnceLock::new();
/// The most verbose level the host logs (1 error .. 5 trace).
static HOST_MAX_LEVEL: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

/// `tracing`'s levels as the ABI numbers them.
fn level_number(level: &tracing::Level) -> u32 {
    match *level {
        tracing::Level::ERROR => 1,
        tracing::Level::WARN => 2,
        tracing::Level::INFO => 3,
        tracing::Level::DEBUG => 4,
        tracing::Level::TRACE => 5,
    }
}

/// Formats an event as `message key=value ...`, as the host's log does.
#[derive(Default)]
struct EventText {
    message: String,
    fields: String,
}

impl tracing::field::Visit for EventText {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn fmt::Debug) {
        use std::fmt::Write;
        if field.name() == "message" {
            let _ = write!(self.message, "{value:?}");
        } else {
            let _ = write!(self.fields, " {}={value:?}", field.name());
        }
    }
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        use std::fmt::Write;
        if field.name() == "message" {
            self.message.push_str(value);
        } else {
            let _ = write!(self.fields, " {}={value}", field.name());
        }
    }
}

/// The plugin library's `tracing` subscriber: every event goes to the host
/// through [`HOST_LOG`]. Spans are the host's business (the node's span is
/// current on the host side when the plugin logs), so the plugin's own are
/// accepted and dropped.
struct ForwardToHost;

impl tracing::Subscriber for ForwardToHost {
    fn enabled(&self, metadata: &tracing::Metadata<'_>) -> bool {
        level_number(metadata.level()) <= HOST_MAX_LEVEL.load(std::sync::atomic::Ordering::Relaxed)
    }
    fn max_level_hint(&self) -> Option<tracing::level_filters::LevelFilter> {
        Some(
            match HOST_MAX_LEVEL.load(std::sync::atomic::Ordering::Relaxed) {
                0 => tracing::level_filters::LevelFilter::OFF,
                1 => tracing::level_filters::LevelFilter::ERROR,
                2 => tracing::level_filters::LevelFilter::WARN,
                3 => tracing::level_filters::LevelFilter::INFO,
                4 => tracing::level_filters::LevelFilter::DEBUG,
                _ => tracing::level_filters::LevelFilter::TRACE,
            },
        )
    }
    fn new_span(&self, _: &tracing::span::Attributes<'_>) -> tracing::span::Id {
        tracing::span::Id::from_u64(1)
    }
    fn record(&self, _: &tracing::span::Id, _: &tracing::span::Record<'_>) {}
    fn record_follows_from(&self, _: &tracing::span::Id, _: &tracing::span::Id) {}
    fn event(&self, event: &tracing::Event<'_>) {
        let Some(log) = HOST_LOG.get() else { return };
        let mut text = EventText::default();
        event.record(&mut text);
        text.message.push_str(&text.fields);
        let meta = event.metadata();
        // SAFETY: the host's function, called with strings that live for
        // the call, as the ABI says.
        unsafe {
            log(
                level_number(meta.level()),
                RfStr::new(meta.target()),
                RfStr::new(&text.message),
            )
        };
    }
    fn enter(&self, _: &tracing::span::Id) {}
    fn exit(&self, _: &tracing::span::Id) {}
}

/// Installs the host's log function as this library's `tracing` output.
///
/// # Safety
/// `log` must stay callable for the life of the process (the host's
/// function, in a binary that outlives the library).
pub unsafe extern "C" fn plugin_shim_set_logger(log: RfLogFn, max_level: u32) {
    // Only ever raised: the host filters again, and a host that loads the
    // library twice (from threads under different subscribers) must not
    // silence the other's.
    HOST_MAX_LEVEL.fetch_max(max_level, std::sync::atomic::Ordering::Relaxed);
    if HOST_LOG.set(log).is_ok() {
        // Fails only if this copy of `tracing` has a subscriber already
        // (the library was linked into the host itself): then its events
        // reach the host's subscriber without help.
        let _ = tracing::subscriber::set_global_default(ForwardToHost);
    }
    tracing::callsite::rebuild_interest_cache();
}

/// Writes `P`'s descriptor JSON into `*out`, computing it once into `cell`.
///
/// # Safety
/// `out` must be valid for writes.
pub unsafe fn descriptor_shim<P: Plugin>(
    cell: &'static DescriptorCell,
    out: *mut RfStr,
) -> RfStatus {
    let (status, text) =
        cell.get_or_init(
            || match catch_unwind(|| serde_json::to_string(&P::descriptor())) {
                Ok(Ok(json)) => (RfStatus::OK, json.into()),
                Ok(Err(e)) => (
                    RfStatus::ERROR,
                    format!("cannot serialise the plugin descriptor: {e}").into(),
                ),
                Err(payload) => (RfStatus::PANIC, panic_message(payload.as_ref()).into()),
            },
        );
    // SAFETY: `out` is writable (caller); the text lives in a static.
    unsafe { out.write(RfStr::new(text)) };
    *status
}

/// Stores `e`'s message for the host and returns its status.
///
/// # Safety
/// `error` must be null or valid for writes.
unsafe fn report(error: *mut RfString, e: &PluginError) -> RfStatus {
    if !error.is_null() {
        // SAFETY: non-null and writable (caller).
        unsafe { error.write(rf_string(e.message().to_string())) };
    }
    error_status(e)
}

/// `Plugin::output_schemas` across the ABI.
///
/// # Safety
/// The strings must be valid for the call; `out` valid for writes.
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_output_schemas<P: Plugin>(
    params: RfStr,
    inputs: RfStr,
    out: *mut RfString,
) -> RfStatus {
    let r = guard(|| {
        // SAFETY: the host passes strings valid for the call.
        let (params, inputs) = unsafe { (str_from(params)?, str_from(inputs)?) };
        let params: Params =
            serde_json::from_str(params).map_err(|e| format!("bad params JSON: {e}"))?;
        let inputs: PortSchemas =
            serde_json::from_str(inputs).map_err(|e| format!("bad input schemas JSON: {e}"))?;
        let schemas = P::output_schemas(&params, &inputs)?;
        serde_json::to_string(&schemas)
            .map_err(|e| PluginError::new(format!("cannot serialise output schemas: {e}")))
    });
    match r {
        Ok(json) => {
            // SAFETY: `out` is writable (caller).
            unsafe { out.write(rf_string(json)) };
            RfStatus::OK
        }
        // SAFETY: `out` is writable (caller).
        Err(e) => unsafe { report(out, &e) },
    }
}

/// A created plugin with what the shims reuse from call to call.
struct Instance<P> {
    plugin: P,
    input_names: Vec<String>,
    output_names: Vec<String>,
    messages: Vec<Option<Message>>,
    input_layouts: Vec<Option<Arc<MessageLayout>>>,
    output_layouts: Vec<Option<Arc<MessageLayout>>>,
}

/// `Plugin::new` across the ABI.
///
/// # Safety
/// The strings must be valid for the call; `instance` and `error` valid for
/// writes.
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_create<P: Plugin>(
    params: RfStr,
    context: RfStr,
    instance: *mut *mut c_void,
    error: *mut RfString,
) -> RfStatus {
    let r = guard(|| {
        // SAFETY: the host passes strings valid for the call.
        let (params, context) = unsafe { (str_from(params)?, str_from(context)?) };
        let params: Params =
            serde_json::from_str(params).map_err(|e| format!("bad params JSON: {e}"))?;
        let context: WireContext =
            serde_json::from_str(context).map_err(|e| format!("bad node context JSON: {e}"))?;
        let plugin = P::new(&params, &context.into_context())?;
        let output_names: Vec<String> = P::descriptor()
            .outputs
            .into_iter()
            .map(|p| p.name)
            .collect();
        Ok(Box::new(Instance {
            plugin,
            input_names: Vec::new(),
            output_layouts: vec![None; output_names.len()],
            output_names,
            messages: Vec::new(),
            input_layouts: Vec::new(),
        }))
    });
    match r {
        Ok(boxed) => {
            // SAFETY: `instance` is writable (caller).
            unsafe { instance.write(Box::into_raw(boxed).cast::<c_void>()) };
            RfStatus::OK
        }
        // SAFETY: `error` is writable (caller).
        Err(e) => unsafe { report(error, &e) },
    }
}

/// The instance behind a handle.
///
/// # Safety
/// `instance` must come from [`plugin_shim_create::<P>`], not be destroyed,
/// and not be in use by another call.
unsafe fn instance_mut<'a, P>(instance: *mut c_void) -> &'a mut Instance<P> {
    // SAFETY: guaranteed by the caller.
    unsafe { &mut *instance.cast::<Instance<P>>() }
}

/// `Plugin::start` across the ABI.
///
/// # Safety
/// `instance` from `create`, in use by no other call; `error` writable.
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_start<P: Plugin>(
    instance: *mut c_void,
    error: *mut RfString,
) -> RfStatus {
    // SAFETY: guaranteed by the caller.
    let inst = unsafe { instance_mut::<P>(instance) };
    match guard(|| inst.plugin.start()) {
        Ok(()) => RfStatus::OK,
        // SAFETY: `error` is writable (caller).
        Err(e) => unsafe { report(error, &e) },
    }
}

/// `Plugin::stop` across the ABI.
///
/// # Safety
/// As [`plugin_shim_start`].
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_stop<P: Plugin>(
    instance: *mut c_void,
    error: *mut RfString,
) -> RfStatus {
    // SAFETY: guaranteed by the caller.
    let inst = unsafe { instance_mut::<P>(instance) };
    match guard(|| inst.plugin.stop()) {
        Ok(()) => RfStatus::OK,
        // SAFETY: `error` is writable (caller).
        Err(e) => unsafe { report(error, &e) },
    }
}

/// `Plugin::expected_frames` across the ABI; a panic reads as "unknown".
///
/// # Safety
/// `instance` from `create`, not destroyed; `frames` writable.
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_expected_frames<P: Plugin>(
    instance: *const c_void,
    frames: *mut u64,
) -> u32 {
    // SAFETY: guaranteed by the caller; only shared access is made.
    let inst = unsafe { &*instance.cast::<Instance<P>>() };
    match catch_unwind(AssertUnwindSafe(|| inst.plugin.expected_frames())) {
        Ok(Some(n)) => {
            // SAFETY: `frames` is writable (caller).
            unsafe { frames.write(n) };
            1
        }
        _ => 0,
    }
}

/// Drops the instance.
///
/// # Safety
/// `instance` from `create`, destroyed only once, in use by no other call.
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_destroy<P: Plugin>(instance: *mut c_void) {
    // A panic in the plugin's Drop is swallowed (the node is going anyway).
    let _ = catch_unwind(|| {
        // SAFETY: guaranteed by the caller; the pointer came from Box::into_raw.
        drop(unsafe { Box::from_raw(instance.cast::<Instance<P>>()) })
    });
}

/// Frees a string this plugin allocated.
///
/// # Safety
/// `s` must come from this plugin and not be freed yet.
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_free_string(s: RfString) {
    // SAFETY: guaranteed by the caller.
    unsafe { free_rf_string(s) }
}

/// `Plugin::process` across the ABI.
///
/// # Safety
/// `instance` from `create`, in use by no other call; `inputs` points to
/// `n_inputs` entries valid for the call; `outputs` and `default_header`
/// valid for the call; `error` writable.
#[doc(hidden)]
pub unsafe extern "C" fn plugin_shim_process<P: Plugin>(
    instance: *mut c_void,
    inputs: *const RfInput,
    n_inputs: usize,
    outputs: *const RfHostOutputs,
    default_header: *const MessageHeader,
    error: *mut RfString,
) -> RfStatus {
    // SAFETY: guaranteed by the caller.
    let inst = unsafe { instance_mut::<P>(instance) };
    let r = guard(|| {
        // SAFETY: guaranteed by the caller.
        let (inputs, host, header) =
            unsafe { (slice_from(inputs, n_inputs), &*outputs, *default_header) };
        inst.process(inputs, host, header)
    });
    match r {
        Ok(Flow::Continue) => RfStatus::OK,
        Ok(Flow::EndOfStream) => RfStatus::END_OF_STREAM,
        // SAFETY: `error` is writable (caller).
        Err(e) => unsafe { report(error, &e) },
    }
}

impl<P: Plugin> Instance<P> {
    fn process(
        &mut self,
        inputs: &[RfInput],
        host: &RfHostOutputs,
        header: MessageHeader,
    ) -> Result<Flow, PluginError> {
        // Port names rarely change: compare before reallocating.
        let same_names = self.input_names.len() == inputs.len()
            && self.input_names.iter().zip(inputs).all(|(n, i)| {
                // SAFETY: the host's port names are valid for the call.
                let name = unsafe {
                    str_from(RfStr {
                        ptr: i.name_ptr,
                        len: i.name_len,
                    })
                };
                name.is_ok_and(|s| s == n)
            });
        if !same_names {
            self.input_names = inputs
                .iter()
                // SAFETY: as above.
                .map(|i| {
                    unsafe {
                        str_from(RfStr {
                            ptr: i.name_ptr,
                            len: i.name_len,
                        })
                    }
                    .map(String::from)
                })
                .collect::<Result<_, _>>()?;
            self.input_layouts = vec![None; inputs.len()];
        }
        // A local vector: if the plugin panics, unwinding drops (releases)
        // the wrapped messages.
        let mut messages = std::mem::take(&mut self.messages);
        messages.clear();
        for (input, cache) in inputs.iter().zip(&mut self.input_layouts) {
            if input.message.is_null() {
                messages.push(None);
            } else {
                // SAFETY: a non-null message is valid for the call (ABI).
                let m = unsafe { &*input.message };
                messages.push(Some(wrap_host_message(m, cache)?));
            }
        }
        let mut backend = HostBackend {
            host,
            layouts: &mut self.output_layouts,
        };
        let mut outputs = Outputs::new(&self.output_names, &mut backend, header);
        let inputs = Inputs::new(&self.input_names, &messages);
        let r = self.plugin.process(&inputs, &mut outputs);
        messages.clear();
        self.messages = messages;
        r
    }
}

/// A host message seen from the plugin: read-only bytes kept alive by a
/// retained host handle, released on drop.
struct HostMessage {
    handle: *const c_void,
    data: *const u8,
    len: usize,
    release: unsafe extern "C" fn(handle: *const c_void),
}

// SAFETY: the handle is an owned host reference to an immutable, thread-safe
// host message; `release` may be called from any thread (ABI); the bytes are
// never written.
unsafe impl Send for HostMessage {}
// SAFETY: as above; shared access only reads.
unsafe impl Sync for HostMessage {}

impl ExternalStorage for HostMessage {
    fn bytes(&self) -> &[u8] {
        // SAFETY: the retained handle keeps `len` bytes at `data` alive and
        // unchanged until it is released in Drop.
        unsafe { slice_from(self.data, self.len) }
    }
    fn bytes_mut(&mut self) -> Option<&mut [u8]> {
        None
    }
}

impl Drop for HostMessage {
    fn drop(&mut self) {
        // SAFETY: `handle` came from `retain` and is released exactly once.
        unsafe { (self.release)(self.handle) }
    }
}

fn wrap_host_message(
    m: &RfMessageRef,
    cache: &mut Option<Arc<MessageLayout>>,
) -> Result<Message, PluginError> {
    // SAFETY: the descriptors and their names are valid for the call (ABI).
    let tensors = unsafe { slice_from(m.tensors, m.n_tensors) };
    let layout = match cache {
        // SAFETY: as above.
        Some(l) if unsafe { layout_matches(l, tensors) } => l.clone(),
        _ => {
            // SAFETY: as above.
            let l = Arc::new(unsafe { layout_from(tensors) }?);
            *cache = Some(l.clone());
            l
        }
    };
    // SAFETY: `handle` is a live host handle for the call (ABI).
    let handle = unsafe { (m.retain)(m.handle) };
    if handle.is_null() {
        return Err(PluginError::new(
            "the host could not retain an input message",
        ));
    }
    let storage = HostMessage {
        handle,
        data: m.data,
        len: m.data_len,
        release: m.release,
    };
    Ok(Message::from_storage(
        m.header,
        layout,
        Storage::External(Box::new(storage)),
    )?)
}

/// A buffer the host lent: writable bytes until sent or discarded; dropped
/// unsent, it goes back to the host.
struct LentBuffer {
    ctx: *mut c_void,
    discard: unsafe extern "C" fn(ctx: *mut c_void, handle: u64),
    handle: u64,
    data: *mut u8,
    len: usize,
    consumed: bool,
}

// SAFETY: the buffer is exclusively this storage's until handed back; the
// host's `discard` is thread-safe (ABI) and `ctx` lives as long as the node.
unsafe impl Send for LentBuffer {}
// SAFETY: shared access only reads the bytes.
unsafe impl Sync for LentBuffer {}

impl ExternalStorage for LentBuffer {
    fn bytes(&self) -> &[u8] {
        // SAFETY: the host keeps `len` bytes at `data` for this handle until
        // send or discard, and only this storage touches them meanwhile.
        unsafe { slice_from(self.data, self.len) }
    }
    fn bytes_mut(&mut self) -> Option<&mut [u8]> {
        if self.len == 0 || self.data.is_null() {
            return Some(&mut []);
        }
        // SAFETY: as in `bytes`, and `&mut self` makes the access exclusive.
        Some(unsafe { std::slice::from_raw_parts_mut(self.data, self.len) })
    }
}

impl Drop for LentBuffer {
    fn drop(&mut self) {
        if !self.consumed {
            // SAFETY: the handle is still lent from this ctx, which outlives
            // the node's buffers (ABI).
            unsafe { (self.discard)(self.ctx, self.handle) }
        }
    }
}

/// Copies host error text (valid until the next host call) into an error.
///
/// # Safety
/// `text` must be valid host text, as the ABI promises after a failed call.
unsafe fn host_error(status: RfStatus, text: RfStr) -> PluginError {
    // SAFETY: guaranteed by the caller.
    let text = unsafe { str_from(text) }.unwrap_or("(unreadable host error)");
    status_error(status, text.to_string())
}

/// The plugin's [`OutputBackend`]: every call goes to the host's table.
struct HostBackend<'a> {
    host: &'a RfHostOutputs,
    layouts: &'a mut Vec<Option<Arc<MessageLayout>>>,
}

impl HostBackend<'_> {
    fn send_handle(
        &mut self,
        port: usize,
        handle: u64,
        header: &MessageHeader,
    ) -> Result<(), PluginError> {
        let mut err = RfStr::EMPTY;
        // SAFETY: the table is valid during `process`; the handle was lent
        // from this ctx and is consumed here.
        let st = unsafe { (self.host.send)(self.host.ctx, port, handle, header, &mut err) };
        if st == RfStatus::OK {
            Ok(())
        } else {
            // SAFETY: the host wrote its error text.
            Err(unsafe { host_error(st, err) })
        }
    }

    /// The fallback for messages not in a lent buffer (or not from the
    /// host): lend a buffer of the same shapes, copy the bytes, send.
    fn copy_send(
        &mut self,
        port: usize,
        header: MessageHeader,
        layout: &MessageLayout,
        bytes: &[u8],
    ) -> Result<(), PluginError> {
        let shapes: Vec<&[usize]> = layout
            .tensors()
            .iter()
            .map(|t| t.shape.as_slice())
            .collect();
        let mut out = self.lend(port, Some(&shapes), header)?;
        if out.layout().as_ref() != layout {
            return Err(PluginError::new(
                "cannot send this message: its tensors differ from the port's schema",
            ));
        }
        let total = layout.total_bytes();
        out.bytes_mut()?.copy_from_slice(&bytes[..total]);
        self.send(port, out)
    }
}

impl OutputBackend for HostBackend<'_> {
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        let shapes: Option<Vec<RfShape>> = shapes
            .map(|s| s.iter().map(|d| shape_desc(d)).collect::<Result<_, _>>())
            .transpose()?;
        let (ptr, n) = match &shapes {
            Some(s) => (s.as_ptr(), s.len()),
            None => (std::ptr::null(), 0),
        };
        let mut lent = RfLentBuffer {
            handle: 0,
            data: std::ptr::null_mut(),
            len: 0,
            tensors: std::ptr::null(),
            n_tensors: 0,
        };
        let mut err = RfStr::EMPTY;
        // SAFETY: the table is valid during `process`; every pointer passed
        // is valid for the call.
        let st =
            unsafe { (self.host.lend)(self.host.ctx, port, ptr, n, &header, &mut lent, &mut err) };
        if st != RfStatus::OK {
            // SAFETY: the host wrote its error text.
            return Err(unsafe { host_error(st, err) });
        }
        // From here on, dropping `storage` gives the buffer back.
        let storage = LentBuffer {
            ctx: self.host.ctx,
            discard: self.host.discard,
            handle: lent.handle,
            data: lent.data,
            len: lent.len,
            consumed: false,
        };
        if self.layouts.len() <= port {
            self.layouts.resize(port + 1, None);
        }
        // SAFETY: the host's descriptors are valid until its next `lend`.
        let tensors = unsafe { slice_from(lent.tensors, lent.n_tensors) };
        let layout = match &self.layouts[port] {
            // SAFETY: as above.
            Some(l) if unsafe { layout_matches(l, tensors) } => l.clone(),
            _ => {
                // SAFETY: as above.
                let l = Arc::new(unsafe { layout_from(tensors) }?);
                self.layouts[port] = Some(l.clone());
                l
            }
        };
        if layout.total_bytes() > lent.len {
            return Err(PluginError::new(format!(
                "the host lent {} bytes for a message of {}",
                lent.len,
                layout.total_bytes()
            )));
        }
        Ok(OutputMessage::new(
            header,
            layout,
            Storage::External(Box::new(storage)),
        ))
    }

    fn send(&mut self, port: usize, message: OutputMessage) -> Result<(), PluginError> {
        let (header, layout, storage) = message.into_parts();
        let ext = match storage {
            Storage::External(ext) if (ext.as_ref() as &dyn Any).is::<LentBuffer>() => ext,
            other => return self.copy_send(port, header, &layout, other.bytes()),
        };
        let ext: Box<dyn Any> = ext;
        let Ok(mut lent) = ext.downcast::<LentBuffer>() else {
            unreachable!("checked with `is` above");
        };
        if lent.ctx != self.host.ctx {
            // Dropping `lent` discards it on its own node.
            return Err(PluginError::new(
                "cannot send a buffer lent for another node",
            ));
        }
        lent.consumed = true;
        self.send_handle(port, lent.handle, &header)
    }

    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        let host = message
            .storage()
            .external()
            .and_then(|e| (e as &dyn Any).downcast_ref::<HostMessage>());
        let Some(host_message) = host else {
            // Not a host message: copy it into a lent buffer (documented
            // fallback; relaying host messages is zero-copy).
            return self.copy_send(port, *message.header(), message.layout(), message.bytes());
        };
        let mut err = RfStr::EMPTY;
        // SAFETY: the table is valid during `process`; the handle is a live
        // retained host handle, owned by `message`.
        let st = unsafe { (self.host.forward)(self.host.ctx, port, host_message.handle, &mut err) };
        if st == RfStatus::OK {
            Ok(())
        } else {
            // SAFETY: the host wrote its error text.
            Err(unsafe { host_error(st, err) })
        }
    }
}
