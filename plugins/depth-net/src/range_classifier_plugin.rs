//! `range-classifier`: marks the directions of a depth image the radar can
//! see. Inputs: P (`prob`, from `depth-net`) and the depth image; output the
//! same depth image with `valid` = the in-range mask (out-of-range pixels
//! hold `empty_depth`). `method = "net"` uses the learned head, in range
//! where P(in range) exceeds `threshold`; `method = "std"` the per-ray
//! standard-deviation baseline, in range where the spread of P along range
//! is below `std_threshold` (by default the threshold fitted on the training
//! set and stored in the weights).

use crate::depth_net_plugin::{LearnedParams, checked_weights, load_net};
use crate::inference::classify;
use crate::network::DepthNet;
use crate::std_baseline::ray_std;
use radarflow_core::prelude::*;
use radarflow_kinds::DepthImage;
use radarflow_kinds::ProbabilityVolume;

/// How a direction is judged in range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// The learned classifier head, P(in range) > threshold.
    Net {
        /// Probability threshold.
        threshold: f32,
    },
    /// Per-ray standard deviation of P below a threshold, metres.
    Std {
        /// Spread threshold, m.
        threshold: f32,
    },
}

/// The `range-classifier` plugin.
pub struct RangeClassifierNode {
    net: DepthNet,
    method: Method,
    empty: f32,
    score: Vec<f32>,
}

/// Params of `range-classifier`.
#[derive(Params)]
pub struct RangeClassifierParams {
    #[param(flatten)]
    learned: LearnedParams,
    /// classifier
    #[param(default = "net", choices = ["net", "std"])]
    method: String,
    /// std method: spread threshold, m (negative: the fitted one in the weights)
    #[param(default = -1.0)]
    std_threshold: f64,
}

/// Ports of `range-classifier`.
#[derive(Ports)]
pub struct RangeClassifierPorts {
    /// probability volume P
    #[input(schema = ProbabilityVolume::schema(None, None, None))]
    prob: Port,
    /// depth image to mask
    #[input(name = "depth", schema = DepthImage::schema(None, None))]
    depth_in: Port,
    /// the depth image with valid = in-range mask
    #[output(schema = DepthImage::schema(None, None))]
    depth: Port,
}
const IO: RangeClassifierPorts = RangeClassifierPorts::PORTS;

impl Stage for RangeClassifierNode {
    const NAME: &'static str = "range-classifier";
    const SUMMARY: &'static str =
        "In-range mask of a learned depth image: the classifier head on P, or the std baseline.";
    const DOC: &'static str = "Inputs `prob` (range-probability, from `depth-net` with `fuse = false`) and `depth` \
                      (the depth image to mask). Output `depth`: the input's depths with `valid` = in-range \
                      mask, `empty_depth` where out of range. `method = \"net\"`: strided 3D convs collapse \
                      range (thesis §4.3.4), in range where P(in range) > `threshold`. `method = \"std\"`: \
                      in range where the standard deviation of P along range is below `std_threshold` m \
                      (negative: the value fitted on the training set, stored in the weights).";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = RangeClassifierParams;
    type Ports = RangeClassifierPorts;

    fn output_schemas(
        params: &RangeClassifierParams,
        inputs: &PortSchemas,
    ) -> Result<PortSchemas, String> {
        checked_weights(&params.learned.weights, None)?;
        let depth = inputs
            .get(IO.depth_in.name())
            .cloned()
            .unwrap_or_else(|| DepthImage::schema(None, None));
        Ok(schemas([(IO.depth, depth)]))
    }

    fn new(params: RangeClassifierParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let net = load_net(&params.learned.weights, ctx)?;
        let method = match params.method.as_str() {
            "net" => Method::Net {
                threshold: params.learned.threshold as f32,
            },
            "std" => {
                let t = params.std_threshold as f32;
                Method::Std {
                    threshold: if t < 0.0 { net.meta.std_threshold } else { t },
                }
            }
            m => return Err(PluginError::new(format!("unknown method `{m}`"))),
        };
        Ok(RangeClassifierNode {
            net,
            method,
            empty: params.learned.empty_depth as f32,
            score: Vec::new(),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let pmsg = inputs.require(IO.prob)?;
        let dmsg = inputs.require(IO.depth_in)?;
        let p = ProbabilityVolume::view(pmsg)?;
        let d = DepthImage::view(dmsg)?;
        let (nr, ne, na) = p.dims();
        if d.dims() != (ne, na) {
            return Err(PluginError::new(format!(
                "depth image {:?} and P {:?} differ in (elevation, azimuth)",
                d.dims(),
                (ne, na)
            )));
        }
        let in_range: Box<dyn Fn(f32) -> bool> = match self.method {
            Method::Net { threshold } => {
                crate::inference::check_dims((ne, na, nr)).map_err(PluginError::new)?;
                self.score = classify(&self.net, p.prob, (nr, ne, na))
                    .map_err(|e| PluginError::new(format!("range classifier: {e}")))?;
                Box::new(move |s| s > threshold)
            }
            Method::Std { threshold } => {
                ray_std(p.prob, p.range, &mut self.score);
                Box::new(move |s| s < threshold)
            }
        };
        let mut out = DepthImage::lend(
            outputs,
            IO.depth,
            *dmsg.header(),
            d.azimuth(),
            d.elevation(),
        )?;
        {
            let mut valid = out.tensor_mut::<u8>("valid")?;
            for (v, &s) in valid.data_mut().iter_mut().zip(&self.score) {
                *v = u8::from(in_range(s));
            }
        }
        {
            let mut depth = out.tensor_mut::<f32>("depth")?;
            for ((o, &x), &s) in depth.data_mut().iter_mut().zip(d.depth()).zip(&self.score) {
                *o = if in_range(s) { x } else { self.empty };
            }
        }
        outputs.send(IO.depth, out)?;
        Ok(Flow::Continue)
    }
}
