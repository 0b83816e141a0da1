//! Where each tensor of a message sits in its one contiguous buffer.

use super::{DType, MAX_MESSAGE_BYTES, PortSchema};
use std::fmt;

/// Alignment of every tensor inside a message buffer, in bytes: a cache line,
/// enough for any dtype and for SIMD loads.
pub const TENSOR_ALIGN: usize = 64;

/// Placement of one tensor in a message buffer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorLayout {
    /// Tensor name.
    pub name: String,
    /// Element type.
    pub dtype: DType,
    /// Concrete shape, row-major (last axis contiguous).
    pub shape: Vec<usize>,
    /// Byte offset from the start of the buffer; a multiple of [`TENSOR_ALIGN`].
    pub offset: usize,
    /// Length in bytes (`product(shape) * dtype.size()`).
    pub len: usize,
}

/// The concrete layout of one message: its tensors and total size.
///
/// Computed once per port (or per distinct shape) and shared by every message
/// with that layout.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MessageLayout {
    tensors: Vec<TensorLayout>,
    total: usize,
}

/// Why a layout could not be made for a schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LayoutError {
    /// The schema accepts anything, so it names no tensors to lay out.
    OpenSchema,
    /// The number of shapes given differs from the number of tensors.
    ShapeCount {
        /// Tensors in the schema.
        expected: usize,
        /// Shapes given.
        given: usize,
    },
    /// A shape does not satisfy the schema.
    ShapeMismatch {
        /// The tensor.
        tensor: String,
        /// What the schema allows.
        schema: String,
        /// What was given.
        given: Vec<usize>,
    },
    /// The message would be larger than [`MAX_MESSAGE_BYTES`].
    TooLarge {
        /// The tensor that overflows.
        tensor: String,
        /// Its shape.
        shape: Vec<usize>,
    },
    /// A wildcard axis was left without a concrete length.
    Unresolved {
        /// The tensor with the open axis.
        tensor: String,
        /// Its schema shape.
        schema: String,
    },
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LayoutError::OpenSchema => f.write_str("the port's schema lists no tensors"),
            LayoutError::ShapeCount { expected, given } => {
                write!(f, "{given} shapes given for a port with {expected} tensors")
            }
            LayoutError::ShapeMismatch {
                tensor,
                schema,
                given,
            } => write!(
                f,
                "tensor `{tensor}`: shape {given:?} does not fit {schema}"
            ),
            LayoutError::TooLarge { tensor, shape } => write!(
                f,
                "tensor `{tensor}` of shape {shape:?} would make a message larger than {} GiB",
                MAX_MESSAGE_BYTES >> 30
            ),
            LayoutError::Unresolved { tensor, schema } => write!(
                f,
                "tensor `{tensor}` has open axes {schema}: lend it with explicit shapes"
            ),
        }
    }
}

impl std::error::Error for LayoutError {}

fn align_up(n: usize) -> usize {
    n.div_ceil(TENSOR_ALIGN) * TENSOR_ALIGN
}

impl MessageLayout {
    /// Lays out tensors of the given dtypes and shapes, in order.
    ///
    /// # Panics
    /// If the message would exceed [`MAX_MESSAGE_BYTES`]; use
    /// [`MessageLayout::try_new`] for shapes that come from outside the code.
    pub fn new(tensors: &[(&str, DType, &[usize])]) -> MessageLayout {
        MessageLayout::try_new(tensors).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Lays out tensors of the given dtypes and shapes, in order, refusing a
    /// message larger than [`MAX_MESSAGE_BYTES`].
    pub fn try_new(tensors: &[(&str, DType, &[usize])]) -> Result<MessageLayout, LayoutError> {
        let mut offset = 0usize;
        let mut out = Vec::with_capacity(tensors.len());
        for (name, dtype, shape) in tensors {
            let too_large = || LayoutError::TooLarge {
                tensor: name.to_string(),
                shape: shape.to_vec(),
            };
            let len = shape
                .iter()
                .try_fold(dtype.size(), |acc, &n| acc.checked_mul(n))
                .ok_or_else(too_large)?;
            let end = offset
                .checked_add(len)
                .filter(|&e| e <= MAX_MESSAGE_BYTES)
                .ok_or_else(too_large)?;
            out.push(TensorLayout {
                name: name.to_string(),
                dtype: *dtype,
                shape: shape.to_vec(),
                offset,
                len,
            });
            offset = align_up(end);
        }
        Ok(MessageLayout {
            tensors: out,
            total: offset,
        })
    }

    /// The layout of a schema whose axes are all fixed.
    pub fn for_schema(schema: &PortSchema) -> Result<MessageLayout, LayoutError> {
        let tensors = schema.tensors.as_ref().ok_or(LayoutError::OpenSchema)?;
        let mut parts = Vec::with_capacity(tensors.len());
        for t in tensors {
            let shape = t.shape.concrete().ok_or_else(|| LayoutError::Unresolved {
                tensor: t.name.clone(),
                schema: t.shape.to_string(),
            })?;
            parts.push((t.name.as_str(), t.dtype, shape));
        }
        let refs: Vec<_> = parts
            .iter()
            .map(|(n, d, s)| (*n, *d, s.as_slice()))
            .collect();
        Ok(MessageLayout::new(&refs))
    }

    /// The layout of a schema with explicit shapes, one per tensor, each checked
    /// against the schema (for outputs whose size is known only at run time).
    pub fn for_schema_with_shapes(
        schema: &PortSchema,
        shapes: &[&[usize]],
    ) -> Result<MessageLayout, LayoutError> {
        let tensors = schema.tensors.as_ref().ok_or(LayoutError::OpenSchema)?;
        if tensors.len() != shapes.len() {
            return Err(LayoutError::ShapeCount {
                expected: tensors.len(),
                given: shapes.len(),
            });
        }
        for (t, s) in tensors.iter().zip(shapes) {
            if !t.shape.admits(s) {
                return Err(LayoutError::ShapeMismatch {
                    tensor: t.name.clone(),
                    schema: t.shape.to_string(),
                    given: s.to_vec(),
                });
            }
        }
        let refs: Vec<_> = tensors
            .iter()
            .zip(shapes)
            .map(|(t, s)| (t.name.as_str(), t.dtype, *s))
            .collect();
        MessageLayout::try_new(&refs)
    }

    /// Tensors in buffer order.
    pub fn tensors(&self) -> &[TensorLayout] {
        &self.tensors
    }

    /// The tensor named `name`.
    pub fn tensor(&self, name: &str) -> Option<&TensorLayout> {
        self.tensors.iter().find(|t| t.name == name)
    }

    /// Buffer size in bytes, padding included.
    pub fn total_bytes(&self) -> usize {
        self.total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{Shape, TensorSchema};

    #[test]
    fn tensors_are_aligned_and_packed_in_order() {
        let l = MessageLayout::new(&[("a", DType::U8, &[3]), ("b", DType::F64, &[2, 2])]);
        assert_eq!(l.tensors()[0].offset, 0);
        assert_eq!(l.tensors()[0].len, 3);
        assert_eq!(l.tensors()[1].offset, 64);
        assert_eq!(l.tensors()[1].len, 32);
        assert_eq!(l.total_bytes(), 128);
    }

    #[test]
    fn explicit_shapes_are_checked_against_the_schema() {
        let schema = PortSchema::tensors(vec![TensorSchema::new(
            "points",
            DType::F32,
            Shape::parse("[<=100, 4]").unwrap(),
        )]);
        assert!(MessageLayout::for_schema(&schema).is_err());
        let l = MessageLayout::for_schema_with_shapes(&schema, &[&[7, 4]]).unwrap();
        assert_eq!(l.tensor("points").unwrap().len, 7 * 4 * 4);
        let e = MessageLayout::for_schema_with_shapes(&schema, &[&[101, 4]]).unwrap_err();
        assert!(e.to_string().contains("does not fit [<=100, 4]"), "{e}");
        let huge = MessageLayout::try_new(&[("x", DType::F64, &[usize::MAX / 4, 4])]).unwrap_err();
        assert!(matches!(huge, LayoutError::TooLarge { .. }), "{huge}");
    }
}
