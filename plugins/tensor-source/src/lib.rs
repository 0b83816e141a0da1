//! `tensor-source`: a synthetic source of one tensor per frame, with values
//! that a test can predict exactly.
//!
//! Element `k` (row-major) of frame `n` is `value + step * n + ramp * k`,
//! cast to the chosen dtype. Useful to exercise a graph before the real radar
//! sources are wired, and in tests and benchmarks.

use radarflow_core::prelude::*;

/// The `tensor-source` plugin.
pub struct TensorSource {
    p: TensorParams,
    sent: u64,
}

/// Params of `tensor-source`.
#[derive(Params)]
pub struct TensorParams {
    /// tensor shape
    #[param(default = [4, 4], range = 1..=1e9)]
    shape: Vec<usize>,
    /// frames to produce (0: unlimited)
    #[param(default = 10, range = 0..=9e18)]
    frames: u64,
    /// element type
    #[param(default = "f32", choices = ["f32", "f64", "u8", "u16", "u32", "i16"])]
    dtype: String,
    /// value of element 0 of frame 0
    #[param(default = 0.0)]
    value: f64,
    /// added per frame
    #[param(default = 1.0)]
    step: f64,
    /// added per element
    #[param(default = 0.0)]
    ramp: f64,
}

/// Ports of `tensor-source`.
#[derive(Ports)]
pub struct TensorPorts {
    /// one tensor `data` per frame, shape and dtype from the params
    #[output(schema = PortSchema::tensors(vec![TensorSchema::new("data", DType::F32, Shape(vec![Dim::Any, Dim::Any]))]))]
    tensor: Port,
}
const IO: TensorPorts = TensorPorts::PORTS;

fn fill<T: Element>(data: &mut [T], base: f64, ramp: f64, cast: impl Fn(f64) -> T) {
    for (k, x) in data.iter_mut().enumerate() {
        *x = cast(base + ramp * k as f64);
    }
}

impl Stage for TensorSource {
    const NAME: &'static str = "tensor-source";
    const SUMMARY: &'static str = "Synthetic tensors with predictable values.";
    const DOC: &'static str = "Element k of frame n is `value + step * n + ramp * k`. With `frames = 0` it runs until stopped.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = TensorParams;
    type Ports = TensorPorts;

    fn output_schemas(p: &TensorParams, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        if p.shape.is_empty() {
            return Err("param `shape` must have at least one axis".into());
        }
        let dtype =
            DType::from_name(&p.dtype).ok_or_else(|| format!("unknown dtype `{}`", p.dtype))?;
        let data = TensorSchema::new("data", dtype, Shape::fixed(&p.shape));
        Ok(schemas([(IO.tensor, PortSchema::tensors(vec![data]))]))
    }

    fn new(p: TensorParams, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(TensorSource { p, sent: 0 })
    }

    fn process(&mut self, _inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let (frames, ramp) = (self.p.frames, self.p.ramp);
        if frames != 0 && self.sent >= frames {
            return Ok(Flow::EndOfStream);
        }
        let mut msg = outputs.lend(IO.tensor)?;
        let base = self.p.value + self.p.step * self.sent as f64;
        let dtype = msg.layout().tensors()[0].dtype;
        match dtype {
            DType::F32 => fill(msg.tensor_mut::<f32>("data")?.data_mut(), base, ramp, |x| {
                x as f32
            }),
            DType::F64 => fill(msg.tensor_mut::<f64>("data")?.data_mut(), base, ramp, |x| x),
            DType::U8 => fill(msg.tensor_mut::<u8>("data")?.data_mut(), base, ramp, |x| {
                x as u8
            }),
            DType::U16 => fill(msg.tensor_mut::<u16>("data")?.data_mut(), base, ramp, |x| {
                x as u16
            }),
            DType::U32 => fill(msg.tensor_mut::<u32>("data")?.data_mut(), base, ramp, |x| {
                x as u32
            }),
            DType::I16 => fill(msg.tensor_mut::<i16>("data")?.data_mut(), base, ramp, |x| {
                x as i16
            }),
        }
        outputs.send(IO.tensor, msg)?;
        self.sent += 1;
        if frames != 0 && self.sent >= frames {
            return Ok(Flow::EndOfStream);
        }
        Ok(Flow::Continue)
    }

    fn expected_frames(&self) -> Option<u64> {
        (self.p.frames != 0).then_some(self.p.frames)
    }
}

/// Registers this crate's plugins (`TensorSource`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<TensorSource>();
}
