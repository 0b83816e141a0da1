//! Typed stages: a plugin's params as a struct and its ports as fields, each
//! declared once, over the same [`Plugin`] interface and C ABI.
//!
//! A [`Stage`] names its parameter struct (`#[derive(Params)]`) and its port
//! struct (`#[derive(Ports)]`); a blanket impl turns it into a [`Plugin`], so
//! the registry, the executor, the shared-memory transport and
//! [`crate::export_plugin!`] take it unchanged. The derive reads each field's
//! doc comment as its documentation, so nothing is written twice:
//!
//! ```
//! use radarflow_core::prelude::*;
//!
//! /// Params of `gain`.
//! #[derive(Params)]
//! struct GainParams {
//!     /// factor applied to every element
//!     #[param(default = 2.0, range = -1e6..=1e6)]
//!     gain: f32,
//! }
//!
//! /// Ports of `gain`.
//! #[derive(Ports)]
//! struct GainPorts {
//!     /// an f32 tensor `data`
//!     #[input(name = "in")]
//!     input: Port,
//!     /// `data` scaled, same shape
//!     #[output]
//!     out: Port,
//! }
//! const IO: GainPorts = GainPorts::PORTS;
//!
//! struct Gain(f32);
//!
//! impl Stage for Gain {
//!     const NAME: &'static str = "gain";
//!     const SUMMARY: &'static str = "Scales a tensor.";
//!     type Params = GainParams;
//!     type Ports = GainPorts;
//!     fn new(p: GainParams, _ctx: &NodeContext) -> Result<Self, PluginError> {
//!         Ok(Gain(p.gain))
//!     }
//!     fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
//!         let x = inputs.require(IO.input)?.tensor::<f32>("data")?;
//!         let mut out = outputs.lend_shaped(IO.out, &[x.shape()])?;
//!         for (o, i) in out.tensor_mut::<f32>("data")?.data_mut().iter_mut().zip(x.data()) {
//!             *o = i * self.0;
//!         }
//!         outputs.send(IO.out, out)?;
//!         Ok(Flow::Continue)
//!     }
//! }
//!
//! let d = <Gain as Plugin>::descriptor();
//! assert_eq!(d.params[0].name, "gain");
//! assert_eq!(d.inputs[0].name, "in");
//! ```

use crate::params::{ParamError, ParamKind, ParamSpec, ParamValue, Params};
use crate::plugin::{
    Flow, Inputs, NodeContext, Outputs, Plugin, PluginDescriptor, PluginError, PortSchemas,
    PortSpec,
};

/// A struct of parameters: what `#[derive(Params)]` implements.
pub trait ParamSet: Sized {
    /// The declarations, in field order.
    fn specs() -> Vec<ParamSpec>;
    /// The struct from a node's params: a missing one takes its default, and
    /// each value is checked as graph loading checks it (type, choices,
    /// range, rules, the plugin's own check), with the same words.
    fn from_params(params: &Params) -> Result<Self, ParamError>;
}

/// No params.
impl ParamSet for () {
    fn specs() -> Vec<ParamSpec> {
        Vec::new()
    }
    fn from_params(_: &Params) -> Result<(), ParamError> {
        Ok(())
    }
}

/// The values of `specs` in `params`, defaults filled in and each checked
/// (for the code `#[derive(Params)]` writes).
pub fn checked_values(specs: &[ParamSpec], params: &Params) -> Result<Vec<ParamValue>, ParamError> {
    specs
        .iter()
        .map(|s| {
            let v = params
                .get(&s.name)
                .or(s.default.as_ref())
                .ok_or_else(|| ParamError(format!("param `{}` is not set", s.name)))?;
            s.check(v).map_err(ParamError)
        })
        .collect()
}

/// A Rust type a parameter field can have.
pub trait ParamType: Sized {
    /// Its kind in the graph file.
    const KIND: ParamKind;
    /// The field from a value already checked against [`Self::KIND`].
    fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError>;
    /// The field as a graph value (for defaults).
    fn to_value(&self) -> ParamValue;
}

/// What a `default = ...` may be written as for a field of type `T`: `T`
/// itself, a `&str` for a `String`, an array for a list.
pub trait ParamDefault<T> {
    /// The default as the field's type.
    fn param_default(self) -> T;
}

fn mistyped(name: &str, want: &str, v: &ParamValue) -> ParamError {
    ParamError(format!(
        "param `{name}` must be {want}, found {} `{v}`",
        v.type_name()
    ))
}

macro_rules! int_param {
    ($($t:ty),*) => {$(
        impl ParamType for $t {
            const KIND: ParamKind = ParamKind::Int;
            fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
                match v {
                    ParamValue::Int(i) => <$t>::try_from(*i).map_err(|_| {
                        ParamError(format!(
                            "param `{name}` = {i} does not fit {} ({}..={})",
                            stringify!($t), <$t>::MIN, <$t>::MAX
                        ))
                    }),
                    v => Err(mistyped(name, "an integer", v)),
                }
            }
            fn to_value(&self) -> ParamValue {
                ParamValue::Int(i64::try_from(*self).unwrap_or(i64::MAX))
            }
        }
        impl ParamDefault<$t> for $t {
            fn param_default(self) -> $t { self }
        }
        impl<const N: usize> ParamDefault<Vec<$t>> for [$t; N] {
            fn param_default(self) -> Vec<$t> { self.to_vec() }
        }
        impl ParamType for Vec<$t> {
            const KIND: ParamKind = ParamKind::IntList;
            fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
                match v {
                    ParamValue::List(items) => items.iter().map(|x| <$t>::from_value(x, name)).collect(),
                    v => Err(mistyped(name, "an array of integers", v)),
                }
            }
            fn to_value(&self) -> ParamValue {
                ParamValue::List(self.iter().map(ParamType::to_value).collect())
            }
        }
    )*};
}
int_param!(i64, i32, u8, u16, u32, u64, usize);

impl ParamType for f64 {
    const KIND: ParamKind = ParamKind::Float;
    fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
        match v {
            ParamValue::Float(x) => Ok(*x),
            ParamValue::Int(i) => Ok(*i as f64),
            v => Err(mistyped(name, "a number", v)),
        }
    }
    fn to_value(&self) -> ParamValue {
        ParamValue::Float(*self)
    }
}

impl ParamType for f32 {
    const KIND: ParamKind = ParamKind::Float;
    fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
        let x = f64::from_value(v, name)?;
        if !x.is_finite() || x.abs() > f64::from(f32::MAX) {
            return Err(ParamError(format!(
                "param `{name}` must be a finite 32-bit float (|x| <= {:e}), found {x}",
                f32::MAX
            )));
        }
        Ok(x as f32)
    }
    fn to_value(&self) -> ParamValue {
        ParamValue::Float(f64::from(*self))
    }
}

macro_rules! float_list {
    ($($t:ty),*) => {$(
        impl ParamDefault<$t> for $t {
            fn param_default(self) -> $t { self }
        }
        impl<const N: usize> ParamDefault<Vec<$t>> for [$t; N] {
            fn param_default(self) -> Vec<$t> { self.to_vec() }
        }
        impl ParamType for Vec<$t> {
            const KIND: ParamKind = ParamKind::FloatList;
            fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
                match v {
                    ParamValue::List(items) => items.iter().map(|x| <$t>::from_value(x, name)).collect(),
                    v => Err(mistyped(name, "an array of numbers", v)),
                }
            }
            fn to_value(&self) -> ParamValue {
                ParamValue::List(self.iter().map(ParamType::to_value).collect())
            }
        }
    )*};
}
float_list!(f64, f32);

impl ParamType for bool {
    const KIND: ParamKind = ParamKind::Bool;
    fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
        match v {
            ParamValue::Bool(b) => Ok(*b),
            v => Err(mistyped(name, "a boolean", v)),
        }
    }
    fn to_value(&self) -> ParamValue {
        ParamValue::Bool(*self)
    }
}

impl ParamDefault<bool> for bool {
    fn param_default(self) -> bool {
        self
    }
}

impl ParamType for String {
    const KIND: ParamKind = ParamKind::String;
    fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
        match v {
            ParamValue::String(s) => Ok(s.clone()),
            v => Err(mistyped(name, "a string", v)),
        }
    }
    fn to_value(&self) -> ParamValue {
        ParamValue::String(self.clone())
    }
}

impl ParamDefault<String> for &str {
    fn param_default(self) -> String {
        self.to_string()
    }
}

impl ParamType for Vec<String> {
    const KIND: ParamKind = ParamKind::StringList;
    fn from_value(v: &ParamValue, name: &str) -> Result<Self, ParamError> {
        match v {
            ParamValue::List(items) => items.iter().map(|x| String::from_value(x, name)).collect(),
            v => Err(mistyped(name, "an array of strings", v)),
        }
    }
    fn to_value(&self) -> ParamValue {
        ParamValue::List(self.iter().map(ParamType::to_value).collect())
    }
}

impl<const N: usize> ParamDefault<Vec<String>> for [&str; N] {
    fn param_default(self) -> Vec<String> {
        self.iter().map(|s| s.to_string()).collect()
    }
}

/// A handle on one declared port, from a [`PortSet`]'s `PORTS`: what
/// [`Inputs`] and [`Outputs`] take instead of the port's name as a string.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Port {
    index: usize,
    name: &'static str,
}

impl Port {
    /// The `index`-th input or output, named `name` (what the derive writes).
    pub const fn new(index: usize, name: &'static str) -> Port {
        Port { index, name }
    }

    /// The port's name in the graph file.
    pub const fn name(&self) -> &'static str {
        self.name
    }

    /// Its position among the plugin's inputs (or outputs), as declared.
    pub const fn index(&self) -> usize {
        self.index
    }
}

/// A struct of ports: what `#[derive(Ports)]` implements.
pub trait PortSet: Sized + 'static {
    /// The handles, one per field.
    const PORTS: Self;
    /// The input declarations, in field order.
    fn inputs() -> Vec<PortSpec>;
    /// The output declarations, in field order.
    fn outputs() -> Vec<PortSpec>;
}

/// No ports.
impl PortSet for () {
    const PORTS: () = ();
    fn inputs() -> Vec<PortSpec> {
        Vec::new()
    }
    fn outputs() -> Vec<PortSpec> {
        Vec::new()
    }
}

/// The schema of tensor `tensor` on the connected input `port`, which must
/// have element type `dtype`: for `output_schemas` of stages that keep an
/// input's shape. The error names the port, the tensor and what the
/// producer sends.
pub fn input_tensor<'a>(
    inputs: &'a PortSchemas,
    port: Port,
    tensor: &str,
    dtype: crate::message::DType,
) -> Result<&'a crate::message::TensorSchema, String> {
    let name = port.name();
    let schema = inputs
        .get(name)
        .ok_or_else(|| format!("input `{name}` is not connected"))?;
    match schema.tensor(tensor) {
        Some(t) if t.dtype == dtype => Ok(t),
        Some(t) => Err(format!(
            "input `{name}` must carry a {dtype} tensor `{tensor}`, but it is {t}"
        )),
        None => Err(format!(
            "input `{name}` must carry a {dtype} tensor `{tensor}`, but the producer sends {schema}"
        )),
    }
}

/// Output schemas by typed port, for `output_schemas`.
pub fn schemas<const N: usize>(ports: [(Port, crate::message::PortSchema); N]) -> PortSchemas {
    ports
        .into_iter()
        .map(|(p, s)| (p.name().to_string(), s))
        .collect()
}

/// A pipeline stage with typed params and ports; a [`Plugin`] through the
/// blanket impl. Only `NAME`, `SUMMARY`, the two types, `new` and `process`
/// are required.
pub trait Stage: Send + Sized + 'static {
    /// Registered name, as in `plugin = "name"`.
    const NAME: &'static str;
    /// One-line summary.
    const SUMMARY: &'static str;
    /// Longer documentation (Markdown).
    const DOC: &'static str = "";
    /// Version; pass `env!("CARGO_PKG_VERSION")`.
    const VERSION: &'static str = "0.0.0";
    /// The params (`#[derive(Params)]`, or `()`).
    type Params: ParamSet;
    /// The ports (`#[derive(Ports)]`, or `()`).
    type Ports: PortSet;

    /// Concrete output schemas from the params and the connected inputs'
    /// schemas, when the graph loads; by default the declared ones. The
    /// params have been checked already (`radarflow check` runs the same).
    fn output_schemas(params: &Self::Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let _ = (params, inputs);
        Ok(<Self as Plugin>::descriptor().declared_outputs())
    }

    /// Creates the node from its params.
    fn new(params: Self::Params, ctx: &NodeContext) -> Result<Self, PluginError>;

    /// As [`Plugin::start`].
    fn start(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    /// As [`Plugin::process`].
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError>;

    /// As [`Plugin::stop`].
    fn stop(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    /// As [`Plugin::expected_frames`].
    fn expected_frames(&self) -> Option<u64> {
        None
    }
}

impl<S: Stage> Plugin for S {
    fn descriptor() -> PluginDescriptor {
        let mut d = PluginDescriptor::new(S::NAME, S::SUMMARY)
            .version(S::VERSION)
            .doc(S::DOC);
        d.params = S::Params::specs();
        d.inputs = S::Ports::inputs();
        d.outputs = S::Ports::outputs();
        d
    }

    fn output_schemas(params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let p = S::Params::from_params(params).map_err(|e| e.0)?;
        <S as Stage>::output_schemas(&p, inputs)
    }

    fn new(params: &Params, ctx: &NodeContext) -> Result<Self, PluginError> {
        <S as Stage>::new(S::Params::from_params(params)?, ctx)
    }

    fn start(&mut self) -> Result<(), PluginError> {
        <S as Stage>::start(self)
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        <S as Stage>::process(self, inputs, outputs)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        <S as Stage>::stop(self)
    }

    fn expected_frames(&self) -> Option<u64> {
        <S as Stage>::expected_frames(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{ParamCheck, ParamRule};

    /// Params of a test stage, one per kind of declaration.
    #[derive(crate::Params, Debug)]
    struct Knobs {
        /// window length
        #[param(default = 3, odd, range = 1..=99)]
        window: usize,
        /// how far
        #[param(default = 2.5, unit = "m", positive)]
        reach: f32,
        /// replay mode
        #[param(default = "fast", choices = ["fast", "recorded"])]
        rate: String,
        /// keep going
        #[param(name = "loop", default = false)]
        r#loop: bool,
        /// rows kept
        #[param(default = [8, 24], check = ordered)]
        rows: Vec<usize>,
        /// where
        path: String,
    }

    fn ordered(v: &[usize]) -> Result<(), String> {
        if v.len() == 2 && v[0] < v[1] {
            Ok(())
        } else {
            Err("must be [first, end) with first < end".into())
        }
    }

    #[test]
    fn the_derive_declares_once_and_fills_the_struct() {
        let specs = Knobs::specs();
        let names: Vec<_> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["window", "reach", "rate", "loop", "rows", "path"]);
        assert_eq!(specs[0].doc, "window length");
        assert_eq!(specs[0].rules, [ParamRule::Odd]);
        assert_eq!(specs[0].range, Some((1.0, 99.0)));
        assert_eq!(specs[1].unit, "m");
        assert_eq!(specs[2].choices, ["fast", "recorded"]);
        assert_eq!(
            specs[4].default,
            Some(ParamValue::List(vec![
                ParamValue::Int(8),
                ParamValue::Int(24)
            ]))
        );
        assert!(specs[5].default.is_none(), "no default: required");
        assert!(specs[4].check.is_some());

        let p = Params::new().with("path", ParamValue::String("x".into()));
        let k = Knobs::from_params(&p).unwrap();
        assert_eq!(
            (k.window, k.reach, k.rate.as_str(), k.r#loop),
            (3, 2.5, "fast", false)
        );
        assert_eq!(k.rows, [8, 24]);
        assert_eq!(k.path, "x");

        let e = |p: Params| {
            Knobs::from_params(&p.with("path", ParamValue::String("x".into())))
                .unwrap_err()
                .0
        };
        assert_eq!(
            e(Params::new().with("window", ParamValue::Int(4))),
            "param `window` = 4 must be odd"
        );
        assert_eq!(
            e(Params::new().with("reach", ParamValue::Float(0.0))),
            "param `reach` = 0 must be greater than 0"
        );
        assert_eq!(
            e(Params::new().with(
                "rows",
                ParamValue::List(vec![ParamValue::Int(9), ParamValue::Int(3)])
            )),
            "param `rows` = [9, 3]: must be [first, end) with first < end"
        );
        assert!(
            e(Params::new().with("rate", ParamValue::String("slow".into())))
                .contains("is not one of")
        );
        assert_eq!(
            Knobs::from_params(&Params::new()).unwrap_err().0,
            "param `path` is not set"
        );
        let _ = ParamCheck(|_| Ok(()));
    }

    /// Params two test stages share.
    #[derive(crate::Params, Debug)]
    struct Shared {
        /// model file
        #[param(default = "builtin")]
        weights: String,
        /// cut-off
        #[param(default = 0.5, range = 0.0..=1.0)]
        threshold: f32,
    }

    /// One stage's params: the shared ones, then its own.
    #[derive(crate::Params, Debug)]
    struct WithShared {
        #[param(flatten)]
        shared: Shared,
        /// its own
        #[param(default = true)]
        fuse: bool,
    }

    #[test]
    fn a_flattened_struct_splices_its_params_in() {
        let names: Vec<_> = WithShared::specs().into_iter().map(|s| s.name).collect();
        assert_eq!(names, ["weights", "threshold", "fuse"]);
        let p =
            WithShared::from_params(&Params::new().with("fuse", ParamValue::Bool(false))).unwrap();
        assert_eq!(
            (p.shared.weights.as_str(), p.shared.threshold, p.fuse),
            ("builtin", 0.5, false)
        );
        let e = WithShared::from_params(&Params::new().with("threshold", ParamValue::Float(2.0)))
            .unwrap_err();
        assert_eq!(e.0, "param `threshold` = 2 is outside 0..=1");
    }

    #[derive(crate::Ports)]
    struct Io {
        /// in doc
        #[input(name = "in")]
        input: Port,
        /// second input
        #[input(schema = crate::message::PortSchema::tensors(vec![]))]
        aux: Port,
        /// out doc
        #[output]
        out: Port,
    }

    #[test]
    fn the_derive_numbers_ports_in_declared_order() {
        let io = Io::PORTS;
        assert_eq!((io.input.name(), io.input.index()), ("in", 0));
        assert_eq!((io.aux.name(), io.aux.index()), ("aux", 1));
        assert_eq!((io.out.name(), io.out.index()), ("out", 0));
        let ins = Io::inputs();
        assert_eq!(ins[0].doc, "in doc");
        assert_eq!(ins[1].schema, crate::message::PortSchema::tensors(vec![]));
        assert_eq!(Io::outputs()[0].name, "out");
    }
}
