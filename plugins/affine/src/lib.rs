//! `affine`: `out = scale * in + offset` on an f32 tensor `data`.
//!
//! The smallest real processing stage: it reads a shared input, writes into
//! the buffer the runtime lends it, and keeps the input's shape.

use radarflow_core::prelude::*;

/// The `affine` plugin; its params are its state.
#[derive(Params, Clone, Copy)]
pub struct Affine {
    /// factor
    #[param(default = 1.0)]
    scale: f32,
    /// added after scaling
    #[param(default = 0.0)]
    offset: f32,
}

/// Ports of `affine`.
#[derive(Ports)]
pub struct AffinePorts {
    /// a message with an f32 tensor `data`, any shape
    #[input(name = "in")]
    input: Port,
    /// tensor `data`, same shape as the input
    #[output]
    out: Port,
}
const IO: AffinePorts = AffinePorts::PORTS;

impl Stage for Affine {
    const NAME: &'static str = "affine";
    const SUMMARY: &'static str = "out = scale * in + offset, element-wise.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = Affine;
    type Ports = AffinePorts;

    fn output_schemas(_: &Affine, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let t = input_tensor(inputs, IO.input, "data", DType::F32)?;
        Ok(schemas([(IO.out, PortSchema::tensors(vec![t.clone()]))]))
    }

    fn new(params: Affine, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(params)
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let x = inputs.require(IO.input)?.tensor::<f32>("data")?;
        let mut out = outputs.lend_shaped(IO.out, &[x.shape()])?;
        let mut data = out.tensor_mut::<f32>("data")?;
        for (o, &i) in data.data_mut().iter_mut().zip(x.data()) {
            *o = self.scale * i + self.offset;
        }
        outputs.send(IO.out, out)?;
        Ok(Flow::Continue)
    }
}

/// Registers this crate's plugins (`Affine`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<Affine>();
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
        assert!(<Affine as Plugin>::output_schemas(&ok, &inputs).is_ok());
        assert!(<Affine as Plugin>::new(&ok, &ctx).is_ok());
        // 1e300 is a finite f64 and an infinite f32.
        let big = ok.clone().with("scale", ParamValue::Float(1e300));
        let e = <Affine as Plugin>::output_schemas(&big, &inputs).unwrap_err();
        assert!(
            e.contains("param `scale` must be a finite 32-bit float"),
            "{e}"
        );
        let e = <Affine as Plugin>::new(&big, &ctx).err().expect("refused");
        assert!(e.to_string().contains("finite 32-bit float"), "{e}");
    }
}
