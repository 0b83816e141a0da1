//! A zero-initialised heap block aligned for any tensor: the memory behind
//! in-process messages.
//!
//! This is one of the few places with `unsafe` in the runtime; the block owns
//! its allocation and hands out only safe slices.

use super::layout::TENSOR_ALIGN;
use std::alloc::{self, Layout};
use std::ptr::NonNull;

/// An owned, zero-initialised, [`TENSOR_ALIGN`]-aligned byte block.
pub struct AlignedBlock {
    ptr: NonNull<u8>,
    capacity: usize,
}

// SAFETY: the block is uniquely owned heap memory with no thread affinity;
// shared access only ever yields `&[u8]`, exclusive access `&mut [u8]`.
unsafe impl Send for AlignedBlock {}
// SAFETY: see above; `&AlignedBlock` only exposes immutable bytes.
unsafe impl Sync for AlignedBlock {}

impl AlignedBlock {
    fn layout(capacity: usize) -> Layout {
        // A capacity of 0 still allocates one aligned line so the pointer is real.
        Layout::from_size_align(capacity.max(1), TENSOR_ALIGN)
            .unwrap_or_else(|_| alloc::handle_alloc_error(Layout::new::<u8>()))
    }

    /// Allocates `capacity` zeroed bytes.
    pub fn zeroed(capacity: usize) -> AlignedBlock {
        let layout = Self::layout(capacity);
        // SAFETY: `layout` has non-zero size.
        let raw = unsafe { alloc::alloc_zeroed(layout) };
        let ptr = NonNull::new(raw).unwrap_or_else(|| alloc::handle_alloc_error(layout));
        AlignedBlock { ptr, capacity }
    }

    /// Usable size in bytes.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The first `len` bytes (`len <= capacity`).
    pub fn bytes(&self, len: usize) -> &[u8] {
        assert!(len <= self.capacity);
        // SAFETY: the allocation holds `capacity >= len` initialised bytes
        // (zeroed at allocation, only ever written through `bytes_mut`).
        unsafe { std::slice::from_raw_parts(self.ptr.as_ptr(), len) }
    }

    /// The first `len` bytes, writable (`len <= capacity`).
    pub fn bytes_mut(&mut self, len: usize) -> &mut [u8] {
        assert!(len <= self.capacity);
        // SAFETY: as in `bytes`, and `&mut self` makes the access exclusive.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.as_ptr(), len) }
    }
}

impl Drop for AlignedBlock {
    fn drop(&mut self) {
        // SAFETY: `ptr` came from `alloc_zeroed` with this very layout.
        unsafe { alloc::dealloc(self.ptr.as_ptr(), Self::layout(self.capacity)) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_aligned_zeroed_and_writable() {
        let mut b = AlignedBlock::zeroed(1000);
        assert_eq!(b.bytes(1000).as_ptr() as usize % TENSOR_ALIGN, 0);
        assert!(b.bytes(1000).iter().all(|&x| x == 0));
        b.bytes_mut(10)[9] = 7;
        assert_eq!(b.bytes(10)[9], 7);
        let empty = AlignedBlock::zeroed(0);
        assert_eq!(empty.bytes(0).len(), 0);
    }
}
