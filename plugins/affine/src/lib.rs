//! `affine`: `out = scale * in + offset` on an f32 tensor `data`.
//!
//! The smallest real processing stage: it reads a shared input, writes into
//! the buffer the runtime lends it, and keeps the input's shape.

use radarflow_core::params::ParamError;
use radarflow_core::prelude::*;

/// The `affine` plugin.
pub struct Affine {
    scale: f32,
    offset: f32,
}

/// `scale` and `offset`, checked: the one param check both `output_schemas`
/// (`radarflow check`) and `new` (`run`) call.
fn coefficients(params: &Params) -> Result<(f32, f32), ParamError> {
    Ok((params.f32("scale")?, params.f32("offset")?))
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

    fn output_schemas(params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        coefficients(params).map_err(|e| e.0)?;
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
        let (scale, offset) = coefficients(params)?;
        Ok(Affine { scale, offset })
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_refuses_the_coefficients_that_new_refuses() {
        // Issue 14: `check` must run every param check `run` runs.
        let inputs = PortSchemas::from([(
            "in".to_string(),
            PortSchema::tensors(vec![TensorSchema::new(
                "data",
                DType::F32,
                Shape::fixed(&[4]),
            )]),
        )]);
        let ctx = NodeContext {
            node_id: "gain".into(),
            graph_dir: ".".into(),
            input_schemas: inputs.clone(),
            output_schemas: PortSchemas::new(),
        };
        let ok = Params::new()
            .with("scale", ParamValue::Float(2.0))
            .with("offset", ParamValue::Float(0.0));
        assert!(Affine::output_schemas(&ok, &inputs).is_ok());
        assert!(Affine::new(&ok, &ctx).is_ok());
        // 1e300 is a finite f64 and an infinite f32.
        let big = ok.clone().with("scale", ParamValue::Float(1e300));
        let e = Affine::output_schemas(&big, &inputs).unwrap_err();
        assert!(
            e.contains("param `scale` must be a finite 32-bit float"),
            "{e}"
        );
        let e = Affine::new(&big, &ctx).err().expect("refused");
        assert!(e.to_string().contains("finite 32-bit float"), "{e}");
    }
}
