//! The weights loader of `depth-net` and `range-classifier`: the input as a
//! weights file, loaded the way the nodes load `weights = "<path>"`
//! (`DepthNet::load`: read the safetensors file, check the metadata tensors,
//! build the U-Net and the classifier from its tensors).

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_fuzz::{report, scratch_file};
use radarflow_plugin_depth_net::network::DepthNet;
use radarflow_plugin_depth_net::weights::WeightsSource;

fuzz_target!(|data: &[u8]| {
    let path = scratch_file("weights.safetensors", data);
    let source = WeightsSource::File(path);
    match DepthNet::load(&source) {
        Ok(net) => report(
            "weights",
            format_args!("ok: {} range bins", net.meta.range.len()),
        ),
        Err(e) => report("weights", format_args!("error: {e}")),
    }
});
