//! Node parameters: what a plugin declares it takes, and the checked values a
//! node is created with.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// The type of a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamKind {
    /// `true` / `false`.
    Bool,
    /// A signed integer.
    Int,
    /// A float; integer literals are accepted and widened.
    Float,
    /// A string.
    String,
    /// An array of integers (shapes, bin ranges).
    IntList,
    /// An array of floats (integers accepted).
    FloatList,
    /// An array of strings.
    StringList,
}

impl ParamKind {
    /// How the kind is named in error messages and docs.
    pub fn name(self) -> &'static str {
        match self {
            ParamKind::Bool => "a boolean",
            ParamKind::Int => "an integer",
            ParamKind::Float => "a number",
            ParamKind::String => "a string",
            ParamKind::IntList => "an array of integers",
            ParamKind::FloatList => "an array of numbers",
            ParamKind::StringList => "an array of strings",
        }
    }
}

/// A parameter value, as written in a graph file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParamValue {
    /// Boolean.
    Bool(bool),
    /// Integer.
    Int(i64),
    /// Float.
    Float(f64),
    /// String.
    String(String),
    /// Array.
    List(Vec<ParamValue>),
}

impl ParamValue {
    /// The TOML-ish type name of this value, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::Bool(_) => "boolean",
            ParamValue::Int(_) => "integer",
            ParamValue::Float(_) => "float",
            ParamValue::String(_) => "string",
            ParamValue::List(_) => "array",
        }
    }

    /// Converts to `kind` if the value has that type (ints widen to floats).
    /// Returns `None` on a type mismatch.
    pub fn coerce(&self, kind: ParamKind) -> Option<ParamValue> {
        let list = |pred: &dyn Fn(&ParamValue) -> Option<ParamValue>| match self {
            ParamValue::List(items) => items
                .iter()
                .map(pred)
                .collect::<Option<Vec<_>>>()
                .map(ParamValue::List),
            _ => None,
        };
        match (kind, self) {
            (ParamKind::Bool, ParamValue::Bool(_))
            | (ParamKind::Int, ParamValue::Int(_))
            | (ParamKind::Float, ParamValue::Float(_))
            | (ParamKind::String, ParamValue::String(_)) => Some(self.clone()),
            (ParamKind::Float, ParamValue::Int(i)) => Some(ParamValue::Float(*i as f64)),
            (ParamKind::IntList, _) => list(&|v| v.coerce(ParamKind::Int)),
            (ParamKind::FloatList, _) => list(&|v| v.coerce(ParamKind::Float)),
            (ParamKind::StringList, _) => list(&|v| v.coerce(ParamKind::String)),
            _ => None,
        }
    }
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Int(i) => write!(f, "{i}"),
            ParamValue::Float(x) => write!(f, "{x:?}"),
            ParamValue::String(s) => write!(f, "{s:?}"),
            ParamValue::List(items) => {
                f.write_str("[")?;
                for (i, v) in items.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{v}")?;
                }
                f.write_str("]")
            }
        }
    }
}

/// A declared parameter: name, type, default and documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamSpec {
    /// Key in the node's `params` table.
    pub name: String,
    /// Expected type.
    pub kind: ParamKind,
    /// Value used when the graph leaves it out; `None` makes it required.
    pub default: Option<ParamValue>,
    /// What the parameter does, shown by `radarflow plugins NAME`.
    pub doc: String,
    /// For string parameters: the allowed values, if restricted.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub choices: Vec<String>,
    /// For numbers: inclusive lower and upper bounds, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<(f64, f64)>,
    /// The unit of a number (`m`, `s`, `Hz`), shown beside its doc.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub unit: String,
    /// Checks beyond the range (every element, for lists).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rules: Vec<ParamRule>,
    /// A check of the plugin's own, run after the others. It is code, so it
    /// does not cross the plugin ABI: for a shared-library plugin the host
    /// does not run it when the graph loads, and the plugin runs it itself
    /// when it reads its params.
    #[serde(skip)]
    pub check: Option<ParamCheck>,
}

/// A check of a parameter's value that the declaration names (so it crosses
/// the plugin ABI as data, and `radarflow plugins NAME` can show it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamRule {
    /// Greater than zero.
    Positive,
    /// An odd integer (a window with a centre).
    Odd,
}

impl ParamRule {
    /// The rule as users read it: "must be ...".
    pub fn describe(self) -> &'static str {
        match self {
            ParamRule::Positive => "greater than 0",
            ParamRule::Odd => "odd",
        }
    }

    fn admits(self, x: f64) -> bool {
        match self {
            ParamRule::Positive => x > 0.0,
            ParamRule::Odd => x.fract() == 0.0 && x.rem_euclid(2.0) == 1.0,
        }
    }
}

/// A plugin's own check of a parameter's (type-checked) value: `Err` holds
/// what is wrong with it, in words for the user.
#[derive(Clone, Copy)]
pub struct ParamCheck(pub fn(&ParamValue) -> Result<(), String>);

impl fmt::Debug for ParamCheck {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ParamCheck(..)")
    }
}

impl PartialEq for ParamCheck {
    fn eq(&self, other: &ParamCheck) -> bool {
        std::ptr::fn_addr_eq(self.0, other.0)
    }
}

impl ParamSpec {
    /// A required parameter.
    pub fn required(name: &str, kind: ParamKind, doc: &str) -> ParamSpec {
        ParamSpec {
            name: name.to_string(),
            kind,
            default: None,
            doc: doc.to_string(),
            choices: Vec::new(),
            range: None,
            unit: String::new(),
            rules: Vec::new(),
            check: None,
        }
    }

    /// An optional parameter with a default.
    pub fn optional(name: &str, kind: ParamKind, default: ParamValue, doc: &str) -> ParamSpec {
        ParamSpec {
            default: Some(default),
            ..ParamSpec::required(name, kind, doc)
        }
    }

    /// Restricts a string parameter to `choices`.
    pub fn with_choices(mut self, choices: &[&str]) -> ParamSpec {
        self.choices = choices.iter().map(|c| c.to_string()).collect();
        self
    }

    /// Bounds a numeric parameter (every element, for lists).
    pub fn with_range(mut self, min: f64, max: f64) -> ParamSpec {
        self.range = Some((min, max));
        self
    }

    /// Sets the unit of a numeric parameter.
    pub fn with_unit(mut self, unit: &str) -> ParamSpec {
        self.unit = unit.to_string();
        self
    }

    /// Adds a rule the value must follow.
    pub fn with_rule(mut self, rule: ParamRule) -> ParamSpec {
        self.rules.push(rule);
        self
    }

    /// Adds the plugin's own check, run after type, choices, range and rules.
    pub fn with_check(mut self, check: ParamCheck) -> ParamSpec {
        self.check = Some(check);
        self
    }

    /// Checks a given value: type, choices and range. On success returns the
    /// value coerced to the declared kind; on failure a sentence for the user.
    pub fn check(&self, value: &ParamValue) -> Result<ParamValue, String> {
        let v = value.coerce(self.kind).ok_or_else(|| {
            format!(
                "param `{}` must be {}, found {} `{value}`",
                self.name,
                self.kind.name(),
                value.type_name()
            )
        })?;
        // NaN and infinities pass every range test a plugin is likely to
        // write (`x < 0.0` is false for NaN) and poison what they touch:
        // refused for every float param.
        let floats: &[ParamValue] = match &v {
            ParamValue::List(items) => items,
            one => std::slice::from_ref(one),
        };
        if let Some(bad) = floats.iter().find_map(|x| match x {
            ParamValue::Float(x) if !x.is_finite() => Some(*x),
            _ => None,
        }) {
            return Err(format!(
                "param `{}` must be a finite number, found `{bad}`",
                self.name
            ));
        }
        if !self.choices.is_empty()
            && let ParamValue::String(s) = &v
            && !self.choices.iter().any(|c| c == s)
        {
            return Err(format!(
                "param `{}` = {s:?} is not one of: {}",
                self.name,
                self.choices.join(", ")
            ));
        }
        if let Some((lo, hi)) = self.range {
            let nums: Vec<f64> = match &v {
                ParamValue::Int(i) => vec![*i as f64],
                ParamValue::Float(x) => vec![*x],
                ParamValue::List(items) => items
                    .iter()
                    .filter_map(|i| match i {
                        ParamValue::Int(i) => Some(*i as f64),
                        ParamValue::Float(x) => Some(*x),
                        _ => None,
                    })
                    .collect(),
                _ => vec![],
            };
            if let Some(bad) = nums.iter().find(|x| !(lo..=hi).contains(*x) || x.is_nan()) {
                return Err(format!(
                    "param `{}` = {bad} is outside {lo}..={hi}",
                    self.name
                ));
            }
        }
        for rule in &self.rules {
            if let Some(bad) = numbers(&v).into_iter().find(|x| !rule.admits(*x)) {
                return Err(format!(
                    "param `{}` = {bad} must be {}",
                    self.name,
                    rule.describe()
                ));
            }
        }
        if let Some(check) = self.check {
            (check.0)(&v).map_err(|e| format!("param `{}` = {v}: {e}", self.name))?;
        }
        Ok(v)
    }
}

/// The numbers in a value (the value, or a list's elements).
fn numbers(v: &ParamValue) -> Vec<f64> {
    match v {
        ParamValue::Int(i) => vec![*i as f64],
        ParamValue::Float(x) => vec![*x],
        ParamValue::List(items) => items.iter().flat_map(numbers).collect(),
        _ => vec![],
    }
}

/// Checked parameter values of one node, defaults filled in.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Params(BTreeMap<String, ParamValue>);

/// A parameter missing or of the wrong type when a plugin reads it.
///
/// Graph validation makes this rare: it happens only when a plugin reads a
/// parameter it did not declare.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError(pub String);

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ParamError {}

impl Params {
    /// No parameters.
    pub fn new() -> Params {
        Params::default()
    }

    /// Sets a value (used by graph loading and tests).
    pub fn insert(&mut self, name: &str, value: ParamValue) {
        self.0.insert(name.to_string(), value);
    }

    /// Builder form of [`Params::insert`].
    pub fn with(mut self, name: &str, value: ParamValue) -> Params {
        self.insert(name, value);
        self
    }

    /// The raw value, if set.
    pub fn get(&self, name: &str) -> Option<&ParamValue> {
        self.0.get(name)
    }

    /// All values in key order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &ParamValue)> {
        self.0.iter().map(|(k, v)| (k.as_str(), v))
    }

    fn need(&self, name: &str) -> Result<&ParamValue, ParamError> {
        self.0
            .get(name)
            .ok_or_else(|| ParamError(format!("param `{name}` is not set")))
    }

    fn mistyped(name: &str, want: &str, got: &ParamValue) -> ParamError {
        ParamError(format!(
            "param `{name}` must be {want}, found {} `{got}`",
            got.type_name()
        ))
    }

    /// A boolean parameter.
    pub fn bool(&self, name: &str) -> Result<bool, ParamError> {
        match self.need(name)? {
            ParamValue::Bool(b) => Ok(*b),
            v => Err(Self::mistyped(name, "a boolean", v)),
        }
    }

    /// An integer parameter.
    pub fn int(&self, name: &str) -> Result<i64, ParamError> {
        match self.need(name)? {
            ParamValue::Int(i) => Ok(*i),
            v => Err(Self::mistyped(name, "an integer", v)),
        }
    }

    /// A non-negative integer parameter as `usize`.
    pub fn usize(&self, name: &str) -> Result<usize, ParamError> {
        let i = self.int(name)?;
        usize::try_from(i)
            .map_err(|_| ParamError(format!("param `{name}` must be >= 0, found {i}")))
    }

    /// A float parameter (integers widen).
    pub fn f64(&self, name: &str) -> Result<f64, ParamError> {
        match self.need(name)? {
            ParamValue::Float(x) => Ok(*x),
            ParamValue::Int(i) => Ok(*i as f64),
            v => Err(Self::mistyped(name, "a number", v)),
        }
    }

    /// A float parameter for `f32` arithmetic: finite, and no larger than
    /// `f32::MAX` (a `1e300` would become infinity in the cast).
    pub fn f32(&self, name: &str) -> Result<f32, ParamError> {
        let x = self.f64(name)?;
        if !x.is_finite() || x.abs() > f64::from(f32::MAX) {
            return Err(ParamError(format!(
                "param `{name}` must be a finite 32-bit float (|x| <= {:e}), found {x}",
                f32::MAX
            )));
        }
        Ok(x as f32)
    }

    /// A string parameter.
    pub fn str(&self, name: &str) -> Result<&str, ParamError> {
        match self.need(name)? {
            ParamValue::String(s) => Ok(s),
            v => Err(Self::mistyped(name, "a string", v)),
        }
    }

    /// An array of non-negative integers (a shape, say).
    pub fn usize_list(&self, name: &str) -> Result<Vec<usize>, ParamError> {
        match self.need(name)? {
            ParamValue::List(items) => items
                .iter()
                .map(|v| match v {
                    ParamValue::Int(i) if *i >= 0 => Ok(*i as usize),
                    v => Err(Self::mistyped(name, "an array of non-negative integers", v)),
                })
                .collect(),
            v => Err(Self::mistyped(name, "an array of integers", v)),
        }
    }

    /// An array of floats (integers widen).
    pub fn f64_list(&self, name: &str) -> Result<Vec<f64>, ParamError> {
        match self.need(name)? {
            ParamValue::List(items) => items
                .iter()
                .map(|v| match v {
                    ParamValue::Float(x) => Ok(*x),
                    ParamValue::Int(i) => Ok(*i as f64),
                    v => Err(Self::mistyped(name, "an array of numbers", v)),
                })
                .collect(),
            v => Err(Self::mistyped(name, "an array of numbers", v)),
        }
    }

    /// An array of strings.
    pub fn str_list(&self, name: &str) -> Result<Vec<&str>, ParamError> {
        match self.need(name)? {
            ParamValue::List(items) => items
                .iter()
                .map(|v| match v {
                    ParamValue::String(s) => Ok(s.as_str()),
                    v => Err(Self::mistyped(name, "an array of strings", v)),
                })
                .collect(),
            v => Err(Self::mistyped(name, "an array of strings", v)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_coerce_ints_to_floats_and_reject_mismatches() {
        let spec = ParamSpec::required("gain", ParamKind::Float, "");
        assert_eq!(
            spec.check(&ParamValue::Int(2)).unwrap(),
            ParamValue::Float(2.0)
        );
        let e = spec.check(&ParamValue::String("x".into())).unwrap_err();
        assert_eq!(e, "param `gain` must be a number, found string `\"x\"`");
        let shape = ParamSpec::required("shape", ParamKind::IntList, "");
        assert!(
            shape
                .check(&ParamValue::List(vec![ParamValue::Float(1.5)]))
                .is_err()
        );
    }

    #[test]
    fn choices_and_ranges_are_enforced() {
        let mode =
            ParamSpec::required("mode", ParamKind::String, "").with_choices(&["lsq", "robust"]);
        let e = mode
            .check(&ParamValue::String("ransac".into()))
            .unwrap_err();
        assert!(e.contains("lsq, robust"), "{e}");
        let rate = ParamSpec::required("p", ParamKind::Float, "").with_range(0.0, 1.0);
        assert!(
            rate.check(&ParamValue::Float(1.5))
                .unwrap_err()
                .contains("outside 0..=1")
        );
        assert!(rate.check(&ParamValue::Float(0.5)).is_ok());
    }

    #[test]
    fn non_finite_floats_are_refused_alone_and_in_lists() {
        // Issue 14: `gain.scale=nan`, `max_range=inf` were accepted.
        let scale = ParamSpec::required("scale", ParamKind::Float, "");
        for (x, shown) in [
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            let e = scale.check(&ParamValue::Float(x)).unwrap_err();
            assert_eq!(
                e,
                format!("param `scale` must be a finite number, found `{shown}`")
            );
        }
        assert!(scale.check(&ParamValue::Float(-1e300)).is_ok());
        let list = ParamSpec::required("extrinsics", ParamKind::FloatList, "");
        let e = list
            .check(&ParamValue::List(vec![
                ParamValue::Float(1.0),
                ParamValue::Float(f64::NAN),
            ]))
            .unwrap_err();
        assert!(e.contains("`extrinsics` must be a finite number"), "{e}");
        // Ranged params too (NaN is in no range, but said so plainly).
        let p = ParamSpec::required("p", ParamKind::Float, "").with_range(0.0, 1.0);
        assert!(
            p.check(&ParamValue::Float(f64::NAN))
                .unwrap_err()
                .contains("finite")
        );
    }

    #[test]
    fn typed_getters_read_values() {
        let p = Params::new()
            .with("n", ParamValue::Int(3))
            .with(
                "shape",
                ParamValue::List(vec![ParamValue::Int(2), ParamValue::Int(4)]),
            )
            .with("name", ParamValue::String("a".into()));
        assert_eq!(p.usize("n").unwrap(), 3);
        assert_eq!(p.f32("n").unwrap(), 3.0);
        let big = Params::new().with("x", ParamValue::Float(1e300));
        assert!(big.f32("x").unwrap_err().0.contains("finite 32-bit float"));
        assert_eq!(p.f64("n").unwrap(), 3.0);
        assert_eq!(p.usize_list("shape").unwrap(), vec![2, 4]);
        assert!(p.int("name").is_err());
        assert!(p.str("missing").unwrap_err().0.contains("not set"));
    }

    #[test]
    fn params_round_trip_through_json() {
        let p = Params::new()
            .with("x", ParamValue::Float(1.0))
            .with("k", ParamValue::Int(1))
            .with("l", ParamValue::List(vec![ParamValue::Bool(true)]));
        let json = serde_json::to_string(&p).unwrap();
        let back: Params = serde_json::from_str(&json).unwrap();
        assert_eq!(back, p);
    }
}
