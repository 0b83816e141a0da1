//! Typed, shaped views into a message's tensors.

/// A read-only view of one tensor: its shape and row-major elements.
#[derive(Clone, Copy, Debug)]
pub struct TensorView<'a, T> {
    shape: &'a [usize],
    data: &'a [T],
}

impl<'a, T: Copy> TensorView<'a, T> {
    pub(crate) fn new(shape: &'a [usize], data: &'a [T]) -> Self {
        TensorView { shape, data }
    }

    /// Axis lengths.
    pub fn shape(&self) -> &'a [usize] {
        self.shape
    }

    /// Elements in row-major order (last axis contiguous).
    pub fn data(&self) -> &'a [T] {
        self.data
    }

    /// Flat index of a multi-index; panics if out of bounds, like slice indexing.
    pub fn index_of(&self, index: &[usize]) -> usize {
        flat_index(self.shape, index)
    }

    /// The element at a multi-index.
    pub fn at(&self, index: &[usize]) -> T {
        self.data[self.index_of(index)]
    }
}

/// A writable view of one tensor.
#[derive(Debug)]
pub struct TensorViewMut<'a, T> {
    shape: Vec<usize>,
    data: &'a mut [T],
}

impl<'a, T: Copy> TensorViewMut<'a, T> {
    pub(crate) fn new(shape: Vec<usize>, data: &'a mut [T]) -> Self {
        TensorViewMut { shape, data }
    }

    /// Axis lengths.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Elements in row-major order, writable.
    pub fn data_mut(&mut self) -> &mut [T] {
        self.data
    }

    /// Consumes the view, keeping the element slice.
    pub fn into_data(self) -> &'a mut [T] {
        self.data
    }

    /// Sets the element at a multi-index.
    pub fn set(&mut self, index: &[usize], value: T) {
        let i = flat_index(&self.shape, index);
        self.data[i] = value;
    }
}

fn flat_index(shape: &[usize], index: &[usize]) -> usize {
    assert_eq!(
        shape.len(),
        index.len(),
        "index rank differs from tensor rank"
    );
    let mut flat = 0;
    for (&len, &i) in shape.iter().zip(index) {
        assert!(i < len, "index {index:?} out of bounds for shape {shape:?}");
        flat = flat * len + i;
    }
    flat
}
