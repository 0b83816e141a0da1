//! Keep freed heap memory in the process instead of handing it back to the kernel.
//!
//! A radar pipeline allocates and frees the same large buffers every frame (4 MiB volumes,
//! 8 MiB feature maps of the depth network). glibc serves allocations above its mmap
//! threshold with fresh `mmap`s and returns freed memory past its trim threshold, so every
//! frame pays page faults and zeroing for memory it had a moment ago: measured on the depth
//! network, about a fifth of its CPU time (benches/README.md, "Learned depth"). Real-time
//! guides for ROS 2 give the same advice: disable trimming and mmap-backed allocations, so
//! that after the first frames the process runs without page faults. The price is that the
//! resident size stays at its peak.
//!
//! The `radarflow` binary calls [`retain_freed_heap_memory`] at startup; embedders decide for
//! themselves.

/// Why the heap could not be tuned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HeapTuningError {
    /// This C library has no such knob (not glibc).
    Unsupported,
    /// glibc refused the setting named.
    Refused(&'static str),
}

impl std::fmt::Display for HeapTuningError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unsupported => f.write_str("heap tuning needs glibc's mallopt"),
            Self::Refused(what) => write!(f, "glibc refused mallopt({what})"),
        }
    }
}

impl std::error::Error for HeapTuningError {}

/// Stops glibc from trimming the heap and from serving large allocations with `mmap`, so
/// freed buffers are reused without page faults. Call it early, before other threads start.
pub fn retain_freed_heap_memory() -> Result<(), HeapTuningError> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters; glibc serialises it against
        // concurrent malloc calls with the arena lock.
        let trim = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, -1) };
        if trim != 1 {
            return Err(HeapTuningError::Refused("M_TRIM_THRESHOLD, -1"));
        }
        // SAFETY: as above.
        let mmap = unsafe { libc::mallopt(libc::M_MMAP_MAX, 0) };
        if mmap != 1 {
            return Err(HeapTuningError::Refused("M_MMAP_MAX, 0"));
        }
        Ok(())
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        Err(HeapTuningError::Unsupported)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_accepts_the_settings_and_large_buffers_still_allocate() {
        assert_eq!(retain_freed_heap_memory(), Ok(()));
        // A buffer far above the default mmap threshold now comes from the heap, and a second
        // one of the same size after freeing the first is served without error.
        for _ in 0..2 {
            let v = vec![1.0f32; 8 << 20];
            assert_eq!(v.iter().sum::<f32>(), (8 << 20) as f32);
        }
    }
}
