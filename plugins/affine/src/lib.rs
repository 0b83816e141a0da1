//! `affine`: `out = scale * in + offset` on an f32 tensor `data`.
//!
//! The smallest real processing stage: it reads a shared input, writes into
//! the buffer the runtime lends it, and keeps the input's shape.

use radarflow_core::prelude::*;

/// The `affine` plugin.
pub struct Affine {
    scale: f32,
    offset: f32,
}

impl Plugin for Affine {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("affine", "out = scale * in + offset, element-wise.")
            .version(env!("CARGO_PKG_VERSION"))
            .param(ParamSpec::optional(
                "scale",
                ParamKind::Float,
                ParamValue::Float(1.0),
                "factor",
            ))
            .param(ParamSpec::optional(
                "offset",
                ParamKind::Float,
                ParamValue::Float(0.0),
                "added after scaling",
            ))
            .input(PortSpec::new(
                "in",
                PortSchema::any(),
                "a message with an f32 tensor `data`, any shape",
            ))
            .output(PortSpec::new(
                "out",
                PortSchema::any(),
                "tensor `data`, same shape as the input",
            ))
    }

    fn output_schemas(_params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let input = inputs.get("in").ok_or("input `in` is not connected")?;
        match input.tensor("data") {
            Some(t) if t.dtype == DType::F32 => Ok(PortSchemas::from([(
                "out".to_string(),
                PortSchema::tensors(vec![t.clone()]),
            )])),
            Some(t) => Err(format!(
                "input `in` must carry an f32 tensor `data`, but it is {t}"
            )),
            None => Err(format!(
                "input `in` must carry an f32 tensor `data`, but the producer sends {input}"
            )),
        }
    }

    fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(Affine {
            scale: params.f64("scale")? as f32,
            offset: params.f64("offset")? as f32,
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let x = inputs.require("in")?.tensor::<f32>("data")?;
        let mut out = outputs.lend_shaped("out", &[x.shape()])?;
        for (o, &i) in out
            .tensor_mut::<f32>("data")?
            .data_mut()
            .iter_mut()
            .zip(x.data())
        {
            *o = self.scale * i + self.offset;
        }
        outputs.send("out", out)?;
        Ok(Flow::Continue)
    }
}
