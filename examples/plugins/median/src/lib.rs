//! `median`: a k x k median of the valid pixels of a depth image (written
//! from the filter template of docs/plugins.md, built as a shared library).

use radarflow_core::prelude::*;
use radarflow_kinds::DepthImage;

/// The `median` plugin; its params are its state.
#[derive(Params)]
pub struct Median {
    /// window side, pixels (odd, so the window has a centre)
    #[param(default = 3, range = 1..=31, odd)]
    window: usize,
}

/// Ports of `median`.
#[derive(Ports)]
pub struct MedianPorts {
    /// a depth image
    #[input(name = "in", schema = DepthImage::schema(None, None))]
    input: Port,
    /// the filtered depth image, same bins
    #[output(schema = DepthImage::schema(None, None))]
    out: Port,
}
const IO: MedianPorts = MedianPorts::PORTS;

impl Stage for Median {
    const NAME: &'static str = "median";
    const SUMMARY: &'static str = "k x k median filter over the valid pixels of a depth image.";
    type Params = Median;
    type Ports = MedianPorts;

    fn new(params: Median, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(params)
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let msg = inputs.require(IO.input)?;
        let img = DepthImage::view(msg)?;
        let ((ne, na), r) = (img.dims(), self.window / 2);
        let (mut depth, mut valid, mut window) = (vec![0.0; ne * na], vec![0u8; ne * na], vec![]);
        for (e, a) in (0..ne).flat_map(|e| (0..na).map(move |a| (e, a))) {
            window.clear();
            for ee in e.saturating_sub(r)..(e + r + 1).min(ne) {
                window.extend(
                    (a.saturating_sub(r)..(a + r + 1).min(na)).filter_map(|aa| img.at(ee, aa)),
                );
            }
            if !window.is_empty() {
                window.sort_by(f32::total_cmp);
                (depth[e * na + a], valid[e * na + a]) = (window[window.len() / 2], 1);
            }
        }
        img.send_like(outputs, IO.out, *msg.header(), &depth, &valid)?;
        Ok(Flow::Continue)
    }
}

radarflow_core::export_plugin!(Median);
