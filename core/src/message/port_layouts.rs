//! The layouts of one port, cached, and the one check that a message fits
//! the port's schema.
//!
//! Every transport (in-process channels, shared memory, and later a remote
//! edge) lends, sends and decodes through a [`PortLayouts`], so a message is
//! judged the same whichever way it travels: a plugin that passes in threads
//! mode cannot fail in processes mode for a reason threads mode ignored.

use super::{LayoutError, MessageLayout, PortSchema};
use crate::plugin::PluginError;
use std::fmt;
use std::sync::Arc;

/// The layouts a port hands out or reads with: the layout of its schema when
/// every axis is fixed, and the last explicitly shaped layout, reused while
/// the shapes repeat (so a stream of same-sized point clouds lays out once).
#[derive(Debug, Clone)]
pub struct PortLayouts {
    name: String,
    schema: PortSchema,
    fixed: Option<Arc<MessageLayout>>,
    shaped: Option<(Vec<Vec<usize>>, Arc<MessageLayout>)>,
}

/// Why a message does not fit a port's schema: the first difference found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Misfit {
    /// The schema's tensor is not in the message.
    Missing(String),
    /// The message has a tensor the schema does not declare.
    Extra(String),
    /// The tensor's element type differs.
    DType {
        /// The tensor.
        tensor: String,
        /// The schema's element type.
        want: String,
        /// The message's.
        got: String,
    },
    /// The tensor's shape is not one the schema admits.
    Shape {
        /// The tensor.
        tensor: String,
        /// The schema's shape.
        want: String,
        /// The message's.
        got: Vec<usize>,
    },
}

impl fmt::Display for Misfit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Misfit::Missing(t) => write!(f, "it has no tensor `{t}`"),
            Misfit::Extra(t) => write!(f, "it has a tensor `{t}` the schema does not declare"),
            Misfit::DType { tensor, want, got } => {
                write!(f, "tensor `{tensor}` is {got}, the schema says {want}")
            }
            Misfit::Shape { tensor, want, got } => {
                write!(
                    f,
                    "tensor `{tensor}` has shape {got:?}, the schema says {want}"
                )
            }
        }
    }
}

/// Compares a laid-out message with a schema: `None` when it fits, else the
/// first difference. A schema of "anything" admits every message; otherwise
/// the message must hold exactly the schema's tensors (no more), each with
/// its element type and a shape the schema admits.
pub fn misfit(schema: &PortSchema, layout: &MessageLayout) -> Option<Misfit> {
    let want = schema.tensors.as_ref()?;
    for t in want {
        let Some(l) = layout.tensor(&t.name) else {
            return Some(Misfit::Missing(t.name.clone()));
        };
        if l.dtype != t.dtype {
            return Some(Misfit::DType {
                tensor: t.name.clone(),
                want: t.dtype.to_string(),
                got: l.dtype.to_string(),
            });
        }
        if !t.shape.admits(&l.shape) {
            return Some(Misfit::Shape {
                tensor: t.name.clone(),
                want: t.shape.to_string(),
                got: l.shape.clone(),
            });
        }
    }
    layout
        .tensors()
        .iter()
        .find(|l| !want.iter().any(|t| t.name == l.name))
        .map(|l| Misfit::Extra(l.name.clone()))
}

impl PortLayouts {
    /// The layouts of port `name` with its resolved `schema`.
    pub fn new(name: &str, schema: PortSchema) -> PortLayouts {
        PortLayouts {
            name: name.to_string(),
            fixed: MessageLayout::for_schema(&schema).ok().map(Arc::new),
            schema,
            shaped: None,
        }
    }

    /// The port's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The port's resolved schema.
    pub fn schema(&self) -> &PortSchema {
        &self.schema
    }

    /// The layout to lend a message with: the schema's own when `shapes` is
    /// `None` (an error naming the port when the schema has open axes), or
    /// the schema laid out with `shapes`.
    pub fn lend_layout(
        &mut self,
        shapes: Option<&[&[usize]]>,
    ) -> Result<Arc<MessageLayout>, PluginError> {
        match shapes {
            None => self.fixed.clone().ok_or_else(|| {
                PluginError::new(format!(
                    "output `{}` has open axes ({}): lend it with lend_shaped",
                    self.name, self.schema
                ))
            }),
            Some(shapes) => self
                .shaped_layout(shapes)
                .map_err(|e| PluginError::new(format!("output `{}`: {e}", self.name))),
        }
    }

    /// The layout to read a received message with: the schema's own when
    /// every axis is fixed, else the schema laid out with the shapes the
    /// message carries. `shapes` is asked only for a schema with open axes,
    /// so a fixed one (a radar volume) costs no allocation per message.
    pub fn receive_layout(
        &mut self,
        shapes: impl FnOnce() -> Vec<Vec<usize>>,
    ) -> Result<Arc<MessageLayout>, LayoutError> {
        if let Some(l) = &self.fixed {
            return Ok(l.clone());
        }
        let shapes = shapes();
        let refs: Vec<&[usize]> = shapes.iter().map(Vec::as_slice).collect();
        self.shaped_layout(&refs)
    }

    fn shaped_layout(&mut self, shapes: &[&[usize]]) -> Result<Arc<MessageLayout>, LayoutError> {
        if let Some((s, l)) = &self.shaped
            && s.len() == shapes.len()
            && s.iter().zip(shapes).all(|(a, b)| a == b)
        {
            return Ok(l.clone());
        }
        let l = Arc::new(MessageLayout::for_schema_with_shapes(&self.schema, shapes)?);
        self.shaped = Some((shapes.iter().map(|s| s.to_vec()).collect(), l.clone()));
        Ok(l)
    }

    /// Whether `layout` is one this port lent (then it fits by construction
    /// and [`check_fits`](Self::check_fits) can be skipped).
    pub fn lent_here(&self, layout: &Arc<MessageLayout>) -> bool {
        self.fixed.as_ref().is_some_and(|l| Arc::ptr_eq(l, layout))
            || self
                .shaped
                .as_ref()
                .is_some_and(|(_, l)| Arc::ptr_eq(l, layout))
    }

    /// Checks that a message `what` (`"send"`, `"forward"`) puts on this
    /// port fits its schema; the error names the port, the schema and the
    /// first difference.
    pub fn check_fits(&self, what: &str, layout: &MessageLayout) -> Result<(), PluginError> {
        match misfit(&self.schema, layout) {
            None => Ok(()),
            Some(m) => Err(PluginError::new(format!(
                "{what} on `{}`: the message does not match the port schema {}: {m}",
                self.name, self.schema
            ))),
        }
    }

    /// The check of a sent message: free for a message this port lent,
    /// [`check_fits`](Self::check_fits) for any other.
    pub fn check_send(&self, layout: &Arc<MessageLayout>) -> Result<(), PluginError> {
        if self.lent_here(layout) {
            Ok(())
        } else {
            self.check_fits("send", layout)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{DType, Dim, Shape, TensorSchema};

    fn schema() -> PortSchema {
        PortSchema::tensors(vec![
            TensorSchema::new("heat", DType::F32, Shape::fixed(&[2, 3])),
            TensorSchema::new("range", DType::F32, Shape(vec![Dim::UpTo(8)])),
        ])
    }

    fn layout_of(tensors: Vec<TensorSchema>, shapes: &[&[usize]]) -> MessageLayout {
        MessageLayout::for_schema_with_shapes(&PortSchema::tensors(tensors), shapes).unwrap()
    }

    #[test]
    fn one_check_names_the_first_difference() {
        let p = PortLayouts::new("out", schema());
        let heat = TensorSchema::new("heat", DType::F32, Shape::fixed(&[2, 3]));
        let range = |n: usize| TensorSchema::new("range", DType::F32, Shape::fixed(&[n]));
        // Fits: the open axis within its bound.
        let ok = layout_of(vec![heat.clone(), range(5)], &[&[2, 3], &[5]]);
        assert!(p.check_fits("send", &ok).is_ok());
        // An extra tensor is refused (threads mode used to let it through).
        let extra = TensorSchema::new("doppler", DType::F32, Shape::fixed(&[1]));
        let l = layout_of(vec![heat.clone(), range(5), extra], &[&[2, 3], &[5], &[1]]);
        let e = p.check_fits("forward", &l).unwrap_err().to_string();
        assert!(
            e.contains("forward on `out`")
                && e.contains("a tensor `doppler` the schema does not declare"),
            "{e}"
        );
        // Missing, wrong type, shape out of bounds.
        let l = layout_of(vec![heat.clone()], &[&[2, 3]]);
        assert_eq!(
            misfit(p.schema(), &l),
            Some(Misfit::Missing("range".into()))
        );
        let l = layout_of(
            vec![
                TensorSchema::new("heat", DType::F64, Shape::fixed(&[2, 3])),
                range(5),
            ],
            &[&[2, 3], &[5]],
        );
        assert!(matches!(misfit(p.schema(), &l), Some(Misfit::DType { .. })));
        let l = layout_of(vec![heat, range(9)], &[&[2, 3], &[9]]);
        let m = misfit(p.schema(), &l).unwrap();
        assert_eq!(
            m.to_string(),
            "tensor `range` has shape [9], the schema says [<=8]"
        );
        // "Anything" admits everything.
        assert_eq!(misfit(&PortSchema::any(), &l), None);
    }

    #[test]
    fn lent_layouts_are_reused_and_skip_the_check() {
        let mut p = PortLayouts::new("out", schema());
        let e = p.lend_layout(None).unwrap_err().to_string();
        assert!(e.contains("output `out` has open axes"), "{e}");
        let a = p.lend_layout(Some(&[&[2, 3], &[4]])).unwrap();
        let b = p.lend_layout(Some(&[&[2, 3], &[4]])).unwrap();
        assert!(Arc::ptr_eq(&a, &b), "same shapes, same layout");
        assert!(p.lent_here(&a) && p.check_send(&a).is_ok());
        let c = p.receive_layout(|| vec![vec![2, 3], vec![4]]).unwrap();
        assert!(Arc::ptr_eq(&a, &c), "the receiving side shares the cache");
        let other = Arc::new((*a).clone());
        assert!(!p.lent_here(&other) && p.check_send(&other).is_ok());
        assert!(p.receive_layout(|| vec![vec![2, 3], vec![9]]).is_err());
    }
}
