//! `tensor-source`: a synthetic source of one tensor per frame, with values
//! that a test can predict exactly.
//!
//! Element `k` (row-major) of frame `n` is `value + step * n + ramp * k`,
//! cast to the chosen dtype. Useful to exercise a graph before the real radar
//! sources are wired, and in tests and benchmarks.

use radarflow_core::prelude::*;

/// The `tensor-source` plugin.
pub struct TensorSource {
    frames: u64,
    sent: u64,
    value: f64,
    step: f64,
    ramp: f64,
}

fn dtype_of(params: &Params) -> Result<DType, String> {
    let name = params.str("dtype").map_err(|e| e.0)?;
    DType::from_name(name).ok_or_else(|| format!("unknown dtype `{name}`"))
}

fn fill<T: Element>(data: &mut [T], base: f64, ramp: f64, cast: impl Fn(f64) -> T) {
    for (k, x) in data.iter_mut().enumerate() {
        *x = cast(base + ramp * k as f64);
    }
}

impl Plugin for TensorSource {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("tensor-source", "Synthetic tensors with predictable values.")
            .version(env!("CARGO_PKG_VERSION"))
            .doc("Element k of frame n is `value + step * n + ramp * k`. With `frames = 0` it runs until stopped.")
            .param(ParamSpec::optional(
                "shape",
                ParamKind::IntList,
                ParamValue::List(vec![ParamValue::Int(4), ParamValue::Int(4)]),
                "tensor shape",
            ).with_range(1.0, 1e9))
            .param(ParamSpec::optional("frames", ParamKind::Int, ParamValue::Int(10), "frames to produce (0: unlimited)").with_range(0.0, 9e18))
            .param(
                ParamSpec::optional("dtype", ParamKind::String, ParamValue::String("f32".into()), "element type")
                    .with_choices(&["f32", "f64", "u8", "u16", "u32", "i16"]),
            )
            .param(ParamSpec::optional("value", ParamKind::Float, ParamValue::Float(0.0), "value of element 0 of frame 0"))
            .param(ParamSpec::optional("step", ParamKind::Float, ParamValue::Float(1.0), "added per frame"))
            .param(ParamSpec::optional("ramp", ParamKind::Float, ParamValue::Float(0.0), "added per element"))
            .output(PortSpec::new(
                "tensor",
                PortSchema::tensors(vec![TensorSchema::new("data", DType::F32, Shape::parse("[*, *]").unwrap_or(Shape(vec![])))]),
                "one tensor `data` per frame, shape and dtype from the params",
            ))
    }

    fn output_schemas(params: &Params, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let shape = params.usize_list("shape").map_err(|e| e.0)?;
        if shape.is_empty() {
            return Err("param `shape` must have at least one axis".into());
        }
        let schema = PortSchema::tensors(vec![TensorSchema::new(
            "data",
            dtype_of(params)?,
            Shape::fixed(&shape),
        )]);
        Ok(PortSchemas::from([("tensor".to_string(), schema)]))
    }

    fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(TensorSource {
            frames: params.usize("frames")? as u64,
            sent: 0,
            value: params.f64("value")?,
            step: params.f64("step")?,
            ramp: params.f64("ramp")?,
        })
    }

    fn process(&mut self, _inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        if self.frames != 0 && self.sent >= self.frames {
            return Ok(Flow::EndOfStream);
        }
        let mut msg = outputs.lend("tensor")?;
        let base = self.value + self.step * self.sent as f64;
        let dtype = msg.layout().tensors()[0].dtype;
        match dtype {
            DType::F32 => fill(
                msg.tensor_mut::<f32>("data")?.data_mut(),
                base,
                self.ramp,
                |x| x as f32,
            ),
            DType::F64 => fill(
                msg.tensor_mut::<f64>("data")?.data_mut(),
                base,
                self.ramp,
                |x| x,
            ),
            DType::U8 => fill(
                msg.tensor_mut::<u8>("data")?.data_mut(),
                base,
                self.ramp,
                |x| x as u8,
            ),
            DType::U16 => fill(
                msg.tensor_mut::<u16>("data")?.data_mut(),
                base,
                self.ramp,
                |x| x as u16,
            ),
            DType::U32 => fill(
                msg.tensor_mut::<u32>("data")?.data_mut(),
                base,
                self.ramp,
                |x| x as u32,
            ),
            DType::I16 => fill(
                msg.tensor_mut::<i16>("data")?.data_mut(),
                base,
                self.ramp,
                |x| x as i16,
            ),
        }
        outputs.send("tensor", msg)?;
        self.sent += 1;
        if self.frames != 0 && self.sent >= self.frames {
            return Ok(Flow::EndOfStream);
        }
        Ok(Flow::Continue)
    }

    fn expected_frames(&self) -> Option<u64> {
        (self.frames != 0).then_some(self.frames)
    }
}
