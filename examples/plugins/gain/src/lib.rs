//! `gain`: a radarflow plugin in a shared library. Multiplies the f32 tensor
//! `data` of each input message by `gain`.
//!
//! Also shows the two zero-copy paths of the plugin ABI: with `gain = 1.0`
//! the input is forwarded unchanged (no copy, no buffer), and with
//! `delay = true` the plugin keeps each input message until the next call
//! (holding the host's buffer, not a copy) and emits the previous frame.

use radarflow_core::prelude::*;

struct Gain {
    gain: f32,
    panic_at: i64,
    delay: bool,
    held: Option<Message>,
}

impl Plugin for Gain {
    fn descriptor() -> PluginDescriptor {
        let tensor = PortSchema::tensors(vec![TensorSchema::new(
            "data",
            DType::F32,
            Shape::parse("[*]").expect("a valid shape"),
        )]);
        PluginDescriptor::new("gain", "Multiplies a tensor by a constant.")
            .version(env!("CARGO_PKG_VERSION"))
            .doc("Example plugin built out of tree as a shared library.")
            .param(ParamSpec::optional(
                "gain",
                ParamKind::Float,
                ParamValue::Float(2.0),
                "factor; 1.0 forwards the input unchanged, without copying",
            ))
            .param(ParamSpec::optional(
                "panic_at",
                ParamKind::Int,
                ParamValue::Int(-1),
                "panic when processing this sequence number (to test panic capture)",
            ))
            .param(ParamSpec::optional(
                "delay",
                ParamKind::Bool,
                ParamValue::Bool(false),
                "emit the previous frame, holding its message across calls",
            ))
            .input(PortSpec::new("in", tensor.clone(), "values"))
            .output(PortSpec::new("out", tensor, "values times gain"))
    }

    fn output_schemas(_params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let input = inputs.get("in").ok_or("input `in` is not connected")?;
        Ok(PortSchemas::from([("out".to_string(), input.clone())]))
    }

    fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
        // Reaches the host's log through the ABI, in the node's span.
        radarflow_core::tracing::info!(gain = params.f64("gain")?, "gain ready");
        Ok(Gain {
            gain: params.f64("gain")? as f32,
            panic_at: params.int("panic_at")?,
            delay: params.bool("delay")?,
            held: None,
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let input = inputs.require("in")?;
        let sequence = input.header().sequence;
        if i64::try_from(sequence).is_ok_and(|s| s == self.panic_at) {
            panic!("gain: panic_at = {sequence} reached");
        }
        let source = if self.delay {
            match self.held.replace(input.clone()) {
                Some(previous) => previous,
                None => return Ok(Flow::Continue),
            }
        } else {
            input.clone()
        };
        if self.gain == 1.0 {
            outputs.forward("out", &source)?;
            return Ok(Flow::Continue);
        }
        let x = source.tensor::<f32>("data")?;
        let mut out = outputs.lend_shaped("out", &[x.shape()])?;
        *out.header_mut() = *source.header();
        for (o, i) in out
            .tensor_mut::<f32>("data")?
            .data_mut()
            .iter_mut()
            .zip(x.data())
        {
            *o = i * self.gain;
        }
        outputs.send("out", out)?;
        Ok(Flow::Continue)
    }
}

radarflow_core::export_plugin!(Gain);
