//! Recycled message buffers, so that steady-state messaging allocates nothing.
//!
//! A fresh 4 MiB allocation costs page faults on first touch (hundreds of
//! microseconds); a buffer that comes back from the pool is warm. Each output
//! port owns a pool; a buffer returns to it when the last reader drops the
//! message.

use super::aligned_block::AlignedBlock;
use std::sync::{Arc, Mutex};

/// A pool of [`AlignedBlock`]s for one output port.
#[derive(Clone)]
pub struct BufferPool {
    inner: Arc<PoolInner>,
}

struct PoolInner {
    free: Mutex<Vec<AlignedBlock>>,
    keep: usize,
}

impl BufferPool {
    /// A pool that keeps at most `keep` idle buffers.
    pub fn new(keep: usize) -> BufferPool {
        BufferPool {
            inner: Arc::new(PoolInner {
                free: Mutex::new(Vec::with_capacity(keep)),
                keep,
            }),
        }
    }

    /// A buffer of at least `len` bytes: an idle one when it is large enough,
    /// a new zeroed one otherwise. Its bytes are initialised but their values
    /// are unspecified (a reused buffer holds an earlier message).
    pub fn take(&self, len: usize) -> PooledBuffer {
        let reused = {
            let mut free = self.inner.free.lock().unwrap_or_else(|p| p.into_inner());
            free.iter()
                .rposition(|b| b.capacity() >= len)
                .map(|i| free.swap_remove(i))
        };
        PooledBuffer {
            block: Some(reused.unwrap_or_else(|| AlignedBlock::zeroed(len))),
            len,
            pool: Some(self.clone()),
        }
    }

    /// Number of idle buffers right now.
    pub fn idle(&self) -> usize {
        self.inner.free.lock().map(|f| f.len()).unwrap_or(0)
    }

    fn give_back(&self, block: AlignedBlock) {
        let mut free = self.inner.free.lock().unwrap_or_else(|p| p.into_inner());
        if free.len() < self.inner.keep {
            free.push(block);
        }
    }
}

/// A buffer lent from a [`BufferPool`]; it returns there when dropped.
pub struct PooledBuffer {
    block: Option<AlignedBlock>,
    len: usize,
    pool: Option<BufferPool>,
}

impl PooledBuffer {
    /// A buffer that belongs to no pool (freed on drop).
    pub fn unpooled(len: usize) -> PooledBuffer {
        PooledBuffer {
            block: Some(AlignedBlock::zeroed(len)),
            len,
            pool: None,
        }
    }

    /// The message bytes.
    pub fn bytes(&self) -> &[u8] {
        match &self.block {
            Some(b) => b.bytes(self.len),
            None => &[],
        }
    }

    /// The message bytes, writable.
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        match &mut self.block {
            Some(b) => b.bytes_mut(self.len),
            None => &mut [],
        }
    }
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        if let (Some(block), Some(pool)) = (self.block.take(), self.pool.take()) {
            pool.give_back(block);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_come_back_and_are_reused() {
        let pool = BufferPool::new(2);
        let a = pool.take(4096);
        let addr = a.bytes().as_ptr() as usize;
        drop(a);
        assert_eq!(pool.idle(), 1);
        let b = pool.take(1000);
        assert_eq!(
            b.bytes().as_ptr() as usize,
            addr,
            "a large enough idle buffer is reused"
        );
        assert_eq!(b.bytes().len(), 1000);
        assert_eq!(pool.idle(), 0);
    }

    #[test]
    fn the_pool_keeps_at_most_its_bound() {
        let pool = BufferPool::new(1);
        let (a, b) = (pool.take(8), pool.take(8));
        drop(a);
        drop(b);
        assert_eq!(pool.idle(), 1);
    }
}
