//! Conversions between Rust values and the ABI structs, used by both sides.

use super::types::{MAX_RANK, RfShape, RfStatus, RfStr, RfString, RfTensor};
use crate::message::{DType, MessageLayout, TensorLayout};
use crate::plugin::{NodeContext, PluginError, PortSchemas};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The `context` JSON of [`super::RfPluginVTable::create`].
#[derive(Serialize, Deserialize)]
pub(crate) struct WireContext {
    pub node_id: String,
    pub graph_dir: PathBuf,
    pub input_schemas: PortSchemas,
    pub output_schemas: PortSchemas,
}

impl WireContext {
    pub fn from_context(ctx: &NodeContext) -> WireContext {
        WireContext {
            node_id: ctx.node_id.clone(),
            graph_dir: ctx.graph_dir.clone(),
            input_schemas: ctx.input_schemas.clone(),
            output_schemas: ctx.output_schemas.clone(),
        }
    }

    pub fn into_context(self) -> NodeContext {
        NodeContext {
            node_id: self.node_id,
            graph_dir: self.graph_dir,
            input_schemas: self.input_schemas,
            output_schemas: self.output_schemas,
        }
    }
}

fn rank_error(what: &str, rank: usize) -> String {
    format!("{what} has rank {rank}, but the plugin ABI carries tensors of rank at most {MAX_RANK}")
}

/// The ABI shape of `dims`; refuses a rank above [`MAX_RANK`].
pub(crate) fn shape_desc(dims: &[usize]) -> Result<RfShape, String> {
    if dims.len() > MAX_RANK {
        return Err(rank_error(&format!("a shape {dims:?}"), dims.len()));
    }
    let mut out = RfShape {
        ndim: dims.len() as u32,
        dims: [0; MAX_RANK],
    };
    for (o, &d) in out.dims.iter_mut().zip(dims) {
        *o = d as u64;
    }
    Ok(out)
}

/// The ABI descriptor of a tensor; its name pointer borrows `t.name`.
pub(crate) fn tensor_desc(t: &TensorLayout) -> Result<RfTensor, String> {
    if t.shape.len() > MAX_RANK {
        return Err(rank_error(&format!("tensor `{}`", t.name), t.shape.len()));
    }
    let mut shape = [0u64; MAX_RANK];
    for (o, &d) in shape.iter_mut().zip(&t.shape) {
        *o = d as u64;
    }
    Ok(RfTensor {
        name_ptr: t.name.as_ptr(),
        name_len: t.name.len(),
        dtype: t.dtype.code(),
        ndim: t.shape.len() as u32,
        shape,
        offset: t.offset as u64,
        len: t.len as u64,
    })
}

/// Reads a borrowed string.
///
/// # Safety
/// `s.ptr` must point to `s.len` readable bytes (or `s.len` be 0), alive
/// for `'a`.
pub(crate) unsafe fn str_from<'a>(s: RfStr) -> Result<&'a str, String> {
    if s.len == 0 {
        return Ok("");
    }
    // SAFETY: guaranteed by the caller.
    let bytes = unsafe { std::slice::from_raw_parts(s.ptr, s.len) };
    std::str::from_utf8(bytes)
        .map_err(|e| format!("string across the plugin ABI is not UTF-8: {e}"))
}

/// A borrowed array as a slice (empty when `n == 0`, whatever `ptr`).
///
/// # Safety
/// `ptr` must point to `n` initialised values alive for `'a`.
pub(crate) unsafe fn slice_from<'a, T>(ptr: *const T, n: usize) -> &'a [T] {
    if n == 0 || ptr.is_null() {
        &[]
    } else {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts(ptr, n) }
    }
}

/// The name of an ABI tensor descriptor.
///
/// # Safety
/// As [`str_from`], for `t.name_ptr` and `t.name_len`.
unsafe fn tensor_name<'a>(t: &RfTensor) -> Result<&'a str, String> {
    // SAFETY: guaranteed by the caller.
    unsafe {
        str_from(RfStr {
            ptr: t.name_ptr,
            len: t.name_len,
        })
    }
}

fn tensor_shape(t: &RfTensor) -> Result<&[u64], String> {
    let ndim = t.ndim as usize;
    if ndim > MAX_RANK {
        return Err(rank_error("a tensor across the plugin ABI", ndim));
    }
    Ok(&t.shape[..ndim])
}

/// Whether `layout` is exactly what `tensors` describe (to reuse a cached
/// layout without rebuilding it).
///
/// # Safety
/// The name pointers of `tensors` must be valid, as for [`str_from`].
pub(crate) unsafe fn layout_matches(layout: &MessageLayout, tensors: &[RfTensor]) -> bool {
    layout.tensors().len() == tensors.len()
        && layout.tensors().iter().zip(tensors).all(|(l, t)| {
            // SAFETY: guaranteed by the caller.
            let name = unsafe { tensor_name(t) };
            name.is_ok_and(|n| n == l.name)
                && l.dtype.code() == t.dtype
                && l.offset as u64 == t.offset
                && l.len as u64 == t.len
                && tensor_shape(t).is_ok_and(|s| {
                    s.len() == l.shape.len() && s.iter().zip(&l.shape).all(|(&a, &b)| a == b as u64)
                })
        })
}

/// Rebuilds the layout that `tensors` describe. Layouts are recomputed with
/// [`MessageLayout::new`] and must then agree with the offsets and lengths
/// the other side sent, so both sides are known to agree on the placement.
///
/// # Safety
/// The name pointers of `tensors` must be valid, as for [`str_from`].
pub(crate) unsafe fn layout_from(tensors: &[RfTensor]) -> Result<MessageLayout, String> {
    let mut parts = Vec::with_capacity(tensors.len());
    for t in tensors {
        // SAFETY: guaranteed by the caller.
        let name = unsafe { tensor_name(t) }?;
        let dtype = DType::from_code(t.dtype)
            .ok_or_else(|| format!("tensor `{name}` has unknown dtype code {}", t.dtype))?;
        let shape: Vec<usize> = tensor_shape(t)?.iter().map(|&d| d as usize).collect();
        parts.push((name, dtype, shape));
    }
    let refs: Vec<(&str, DType, &[usize])> = parts
        .iter()
        .map(|(n, d, s)| (*n, *d, s.as_slice()))
        .collect();
    let layout = MessageLayout::try_new(&refs).map_err(|e| e.to_string())?;
    // SAFETY: guaranteed by the caller.
    if !unsafe { layout_matches(&layout, tensors) } {
        return Err(String::from(
            "the tensor placement across the plugin ABI differs from this side's layout \
             (plugin and runtime built against incompatible radarflow-core versions)",
        ));
    }
    Ok(layout)
}

/// A string for the other side, allocated here, to be freed with
/// [`free_rf_string`] by this same side.
pub(crate) fn rf_string(s: String) -> RfString {
    if s.is_empty() {
        return RfString::NULL;
    }
    let boxed: Box<[u8]> = s.into_bytes().into_boxed_slice();
    let len = boxed.len();
    RfString {
        ptr: Box::into_raw(boxed).cast::<u8>(),
        len,
    }
}

/// Frees a string made by [`rf_string`] in this same binary.
///
/// # Safety
/// `s` must come from [`rf_string`] of this binary and not be freed yet.
pub(crate) unsafe fn free_rf_string(s: RfString) {
    if !s.ptr.is_null() {
        // SAFETY: `rf_string` made `ptr` from a `Box<[u8]>` of `len` bytes.
        drop(unsafe { Box::from_raw(std::ptr::slice_from_raw_parts_mut(s.ptr, s.len)) });
    }
}

/// The error a status stands for, with its text.
pub(crate) fn status_error(status: RfStatus, text: String) -> PluginError {
    if status == RfStatus::PANIC {
        PluginError::panicked(text)
    } else if status == RfStatus::ERROR {
        PluginError::new(text)
    } else {
        PluginError::new(format!(
            "unknown status {} across the plugin ABI: {text}",
            status.0
        ))
    }
}

/// The status that reports `e`.
pub(crate) fn error_status(e: &PluginError) -> RfStatus {
    if e.is_panic() {
        RfStatus::PANIC
    } else {
        RfStatus::ERROR
    }
}
