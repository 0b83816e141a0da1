//! Port schemas: which tensors a port carries, with dtypes and shapes.
//!
//! Schemas are checked when a graph loads, so a stage never receives a message
//! it cannot read. Shapes may hold wildcards (`[128, *, 128]`) on inputs that
//! accept several sizes, and outputs that only know a size at run time.

use super::DType;
use serde::{Deserialize, Serialize};
use std::fmt;

/// One axis of a tensor shape in a schema.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dim {
    /// Exactly this many elements.
    Fixed(usize),
    /// Any size, known only when a message is made (written `*`).
    Any,
    /// At most this many elements (written `<=N`): a dynamic size with a bound,
    /// so memory for the edge can still be sized up front.
    UpTo(usize),
}

impl Dim {
    /// Whether a producer's axis `given` fits a consumer's axis `self`.
    pub fn accepts(self, given: Dim) -> bool {
        match (self, given) {
            (Dim::Any, _) => true,
            (Dim::Fixed(a), Dim::Fixed(b)) => a == b,
            (Dim::Fixed(_), _) => false,
            (Dim::UpTo(n), Dim::Fixed(b)) => b <= n,
            (Dim::UpTo(n), Dim::UpTo(m)) => m <= n,
            (Dim::UpTo(_), Dim::Any) => false,
        }
    }

    /// Whether a concrete axis length satisfies this dimension.
    pub fn admits(self, len: usize) -> bool {
        match self {
            Dim::Any => true,
            Dim::Fixed(n) => n == len,
            Dim::UpTo(n) => len <= n,
        }
    }

    /// The largest length this axis may take, if bounded.
    pub fn max_len(self) -> Option<usize> {
        match self {
            Dim::Fixed(n) | Dim::UpTo(n) => Some(n),
            Dim::Any => None,
        }
    }
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dim::Fixed(n) => write!(f, "{n}"),
            Dim::Any => f.write_str("*"),
            Dim::UpTo(n) => write!(f, "<={n}"),
        }
    }
}

/// A shape made of [`Dim`]s, displayed as `[128, *, 128]`.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Shape(pub Vec<Dim>);

impl Shape {
    /// A shape with every axis fixed.
    pub fn fixed(dims: &[usize]) -> Shape {
        Shape(dims.iter().map(|&d| Dim::Fixed(d)).collect())
    }

    /// Parses `"[128, *, 128]"` or `"128, <=64"`.
    pub fn parse(text: &str) -> Result<Shape, String> {
        let inner = text.trim().trim_start_matches('[').trim_end_matches(']');
        if inner.trim().is_empty() {
            return Ok(Shape(Vec::new()));
        }
        inner
            .split(',')
            .map(|part| {
                let part = part.trim();
                if part == "*" {
                    Ok(Dim::Any)
                } else if let Some(n) = part.strip_prefix("<=") {
                    n.trim()
                        .parse()
                        .map(Dim::UpTo)
                        .map_err(|_| format!("bad axis `{part}` in shape `{text}`"))
                } else {
                    part.parse()
                        .map(Dim::Fixed)
                        .map_err(|_| format!("bad axis `{part}` in shape `{text}`"))
                }
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Shape)
    }

    /// The concrete lengths, if every axis is fixed.
    pub fn concrete(&self) -> Option<Vec<usize>> {
        self.0
            .iter()
            .map(|d| match d {
                Dim::Fixed(n) => Some(*n),
                _ => None,
            })
            .collect()
    }

    /// Largest element count a tensor of this shape may have, if bounded
    /// (and representable).
    pub fn max_elements(&self) -> Option<usize> {
        self.0.iter().try_fold(1usize, |acc, d| {
            d.max_len().and_then(|n| acc.checked_mul(n))
        })
    }

    /// Whether a producer's shape `given` fits this consumer's shape.
    pub fn accepts(&self, given: &Shape) -> bool {
        self.0.len() == given.0.len() && self.0.iter().zip(&given.0).all(|(a, b)| a.accepts(*b))
    }

    /// Whether concrete lengths satisfy this shape.
    pub fn admits(&self, lens: &[usize]) -> bool {
        self.0.len() == lens.len() && self.0.iter().zip(lens).all(|(d, &n)| d.admits(n))
    }
}

impl fmt::Display for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("[")?;
        for (i, d) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{d}")?;
        }
        f.write_str("]")
    }
}

/// A named tensor of a port: name, dtype and shape.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct TensorSchema {
    /// Name the tensor is looked up by (`"volume"`, `"depth"`).
    pub name: String,
    /// Element type.
    pub dtype: DType,
    /// Shape, possibly with wildcards.
    pub shape: Shape,
}

impl TensorSchema {
    /// A tensor schema from its parts.
    pub fn new(name: &str, dtype: DType, shape: Shape) -> TensorSchema {
        TensorSchema {
            name: name.to_string(),
            dtype,
            shape,
        }
    }
}

impl fmt::Display for TensorSchema {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {} {}", self.name, self.dtype, self.shape)
    }
}

/// What a port carries.
///
/// `kind` names a structured message kind (`"radar-volume"`, `"depth-image"`,
/// see the `radarflow-kinds` crate) or is `None` for plain tensors; `tensors` lists the
/// tensors, or is `None` on an input that accepts any message (a generic sink).
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct PortSchema {
    /// Structured kind, if any; two ports with different kinds never connect.
    pub kind: Option<String>,
    /// Tensors in buffer order, or `None` for "anything".
    pub tensors: Option<Vec<TensorSchema>>,
}

impl PortSchema {
    /// A schema that accepts any message (for generic sinks and relays).
    pub fn any() -> PortSchema {
        PortSchema {
            kind: None,
            tensors: None,
        }
    }

    /// A schema of plain tensors with no structured kind.
    pub fn tensors(tensors: Vec<TensorSchema>) -> PortSchema {
        PortSchema {
            kind: None,
            tensors: Some(tensors),
        }
    }

    /// A schema of a structured kind.
    pub fn of_kind(kind: &str, tensors: Vec<TensorSchema>) -> PortSchema {
        PortSchema {
            kind: Some(kind.to_string()),
            tensors: Some(tensors),
        }
    }

    /// The tensor named `name`, if the schema lists it.
    pub fn tensor(&self, name: &str) -> Option<&TensorSchema> {
        self.tensors.as_ref()?.iter().find(|t| t.name == name)
    }

    /// Checks that a producer's schema `given` can feed this consumer schema.
    ///
    /// The producer may carry extra tensors; every tensor the consumer names must
    /// be there with the same dtype and a fitting shape. Returns a sentence
    /// naming the first difference.
    pub fn check_accepts(&self, given: &PortSchema) -> Result<(), String> {
        if let (Some(want), Some(got)) = (&self.kind, &given.kind)
            && want != got
        {
            return Err(format!(
                "expects a `{want}` message but gets a `{got}` message"
            ));
        }
        let Some(want) = &self.tensors else {
            return Ok(());
        };
        let Some(got) = &given.tensors else {
            return Err(format!(
                "expects {} but the producer does not declare its tensors",
                self
            ));
        };
        for w in want {
            match got.iter().find(|g| g.name == w.name) {
                None => {
                    return Err(format!(
                        "expects tensor `{}` but the producer sends {}",
                        w.name, given
                    ));
                }
                Some(g) if g.dtype != w.dtype || !w.shape.accepts(&g.shape) => {
                    return Err(format!("expects {w} but the producer sends {g}"));
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// Largest message size in bytes (tensor data, before alignment padding),
    /// if every axis is bounded.
    pub fn max_payload_bytes(&self) -> Option<usize> {
        self.tensors.as_ref()?.iter().try_fold(0usize, |acc, t| {
            t.shape
                .max_elements()
                .and_then(|n| n.checked_mul(t.dtype.size()))
                .and_then(|b| acc.checked_add(b))
        })
    }

    /// Checks that the bounded axes of this schema describe a message that
    /// can exist: each tensor's bytes, and all of them together, stay below
    /// [`MAX_MESSAGE_BYTES`].
    pub fn check_size(&self) -> Result<(), String> {
        let Some(tensors) = &self.tensors else {
            return Ok(());
        };
        let mut total: u128 = 0;
        for t in tensors {
            let elems: u128 = t
                .shape
                .0
                .iter()
                .filter_map(|d| d.max_len())
                .fold(1u128, |acc, n| acc.saturating_mul(n as u128));
            let bytes = elems.saturating_mul(t.dtype.size() as u128);
            total = total.saturating_add(bytes);
            if bytes > MAX_MESSAGE_BYTES as u128 {
                return Err(format!(
                    "tensor {t} would take {bytes} bytes, more than the {} GiB a message may hold",
                    MAX_MESSAGE_BYTES >> 30
                ));
            }
        }
        if total > MAX_MESSAGE_BYTES as u128 {
            return Err(format!(
                "a message of {self} would take {total} bytes, more than the {} GiB a message may hold",
                MAX_MESSAGE_BYTES >> 30
            ));
        }
        Ok(())
    }
}

/// Largest message the runtime will lay out: 64 GiB (a radar volume is 4 MiB).
pub const MAX_MESSAGE_BYTES: usize = 64 << 30;

impl fmt::Display for PortSchema {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(kind) = &self.kind {
            write!(f, "{kind} ")?;
        }
        match &self.tensors {
            None => f.write_str("{any}"),
            Some(ts) => {
                f.write_str("{")?;
                for (i, t) in ts.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{t}")?;
                }
                f.write_str("}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_parse_and_display() {
        let s = Shape::parse("[128, *, <=64]").unwrap();
        assert_eq!(s.0, vec![Dim::Fixed(128), Dim::Any, Dim::UpTo(64)]);
        assert_eq!(s.to_string(), "[128, *, <=64]");
        assert!(Shape::parse("[12, x]").is_err());
        assert_eq!(Shape::parse("[]").unwrap().0, vec![]);
    }

    #[test]
    fn wildcards_accept_fixed_but_not_the_reverse() {
        let want = Shape::parse("[128, *, 128]").unwrap();
        assert!(want.accepts(&Shape::fixed(&[128, 16, 128])));
        assert!(!want.accepts(&Shape::fixed(&[128, 16, 64])));
        assert!(!want.accepts(&Shape::fixed(&[128, 16])));
        assert!(!Shape::fixed(&[4]).accepts(&Shape::parse("[*]").unwrap()));
        assert!(Shape::parse("[<=10]").unwrap().accepts(&Shape::fixed(&[7])));
        assert!(
            !Shape::parse("[<=10]")
                .unwrap()
                .accepts(&Shape::parse("[*]").unwrap())
        );
    }

    #[test]
    fn port_check_names_both_sides() {
        let want = PortSchema::tensors(vec![TensorSchema::new(
            "volume",
            DType::F32,
            Shape::parse("[128, *, 128]").unwrap(),
        )]);
        let got = PortSchema::tensors(vec![TensorSchema::new(
            "volume",
            DType::U8,
            Shape::fixed(&[64, 64]),
        )]);
        let err = want.check_accepts(&got).unwrap_err();
        assert!(err.contains("volume: f32 [128, *, 128]"), "{err}");
        assert!(err.contains("volume: u8 [64, 64]"), "{err}");
        assert!(PortSchema::any().check_accepts(&got).is_ok());
        let kinded = PortSchema::of_kind("pose", vec![]);
        assert!(
            kinded
                .check_accepts(&PortSchema::of_kind("velocity", vec![]))
                .is_err()
        );
    }

    #[test]
    fn absurd_shapes_are_refused_not_overflowed() {
        let s = PortSchema::tensors(vec![TensorSchema::new(
            "data",
            DType::F32,
            Shape::fixed(&[1_000_000, 1_000_000, 1_000_000]),
        )]);
        assert_eq!(s.max_payload_bytes(), Some(4_000_000_000_000_000_000));
        let overflowing = PortSchema::tensors(vec![TensorSchema::new(
            "data",
            DType::F64,
            Shape::fixed(&[10_000_000, 10_000_000, 10_000_000]),
        )]);
        assert_eq!(overflowing.max_payload_bytes(), None);
        assert!(overflowing.check_size().is_err());
        let e = s.check_size().unwrap_err();
        assert!(e.contains("more than the 64 GiB"), "{e}");
        assert!(
            PortSchema::tensors(vec![TensorSchema::new(
                "d",
                DType::F32,
                Shape::fixed(&[128, 128])
            )])
            .check_size()
            .is_ok()
        );
    }

    #[test]
    fn payload_size_is_bounded_only_when_axes_are() {
        let s = PortSchema::tensors(vec![
            TensorSchema::new("a", DType::F32, Shape::fixed(&[2, 3])),
            TensorSchema::new("b", DType::U8, Shape::parse("[<=10]").unwrap()),
        ]);
        assert_eq!(s.max_payload_bytes(), Some(24 + 10));
        let open = PortSchema::tensors(vec![TensorSchema::new(
            "a",
            DType::F32,
            Shape::parse("[*]").unwrap(),
        )]);
        assert_eq!(open.max_payload_bytes(), None);
    }
}
