//! `cfar`: the CFAR baseline over the radar heat volume.
//!
//! 3D CA-CFAR (or OS-CFAR along range) over the intensity channel of a
//! `radar-volume` (see [`detector`] for the exact windows and thresholds).
//! Outputs every detection as a point cloud (x, y, z, intensity, cascade
//! frame: x forward, y left, z up, from the bin centres of the message) and a
//! first-peak depth image: per (elevation, azimuth) beam the range of its
//! nearest detection, `valid` = 1 where there was one, `empty_depth`
//! elsewhere. The depth port has the `lidar-depth` label's schema, so a graph
//! swaps this stage for another depth-image producer by changing `plugin =`.

#![warn(missing_docs)]

pub mod detector;

pub use detector::{Cfar, CfarConfig, Mode};
use radarflow_core::kinds::{DepthImage, PointCloud, RadarVolume};
use radarflow_core::prelude::*;

/// The `cfar` plugin.
pub struct CfarNode {
    cfar: Cfar,
    threads: usize,
    empty: f32,
    hits: Vec<usize>,
    depth: Vec<f32>,
    valid: Vec<u8>,
}

/// First-peak depth image from ascending flat detection indices of a
/// `(ne, na, nr)` volume: `depth[e * na + a]` = `range[r]` of the beam's
/// first hit and `valid` = 1, else `empty` and 0.
pub fn first_peak_depth(
    hits: &[usize],
    (ne, na, nr): (usize, usize, usize),
    range: &[f32],
    empty: f32,
    depth: &mut [f32],
    valid: &mut [u8],
) {
    assert!(depth.len() == ne * na && valid.len() == ne * na && range.len() == nr);
    depth.fill(empty);
    valid.fill(0);
    for &h in hits {
        let beam = h / nr;
        if valid[beam] == 0 {
            valid[beam] = 1;
            depth[beam] = range[h % nr];
        }
    }
}

fn config_from(params: &Params) -> Result<CfarConfig, String> {
    let triple = |name: &str| -> Result<[usize; 3], String> {
        let v = params.usize_list(name).map_err(|e| e.0)?;
        <[usize; 3]>::try_from(v.as_slice())
            .map_err(|_| format!("`{name}` needs 3 values (elevation, azimuth, range)"))
    };
    let mode = match params.str("mode").map_err(|e| e.0)? {
        "ca" => Mode::Ca,
        "os" => Mode::Os {
            rank: params.f64("os_rank").map_err(|e| e.0)?,
        },
        m => return Err(format!("unknown mode `{m}`")),
    };
    Ok(CfarConfig {
        guard: triple("guard")?,
        train: triple("train")?,
        pfa: params.f64("pfa").map_err(|e| e.0)?,
        min_range_bin: params.usize("min_range_bin").map_err(|e| e.0)?,
        mode,
    })
}

/// Extent of the input volume's axis `name` (`elevation`, `azimuth`,
/// `range`), when the producer's schema fixes it.
fn input_dim(inputs: &PortSchemas, name: &str) -> Option<usize> {
    let t = inputs.get("radar")?.tensor(name)?;
    t.shape.concrete().and_then(|s| s.first().copied())
}

/// `min_range_bin` against the volume's range bins: at or past the last,
/// no cell is tested and the node detects nothing, frame after frame.
fn check_range_bins(min_range_bin: usize, range_bins: usize) -> Result<(), String> {
    if min_range_bin >= range_bins {
        return Err(format!(
            "param `min_range_bin` = {min_range_bin} leaves no range bin to test: the input volume has {range_bins} range bins (use 0..{range_bins})"
        ));
    }
    Ok(())
}

/// Every param check of the node, against its input schemas where they fix
/// the volume's size: the one function both `output_schemas` (what
/// `radarflow check` runs) and `new` (what `run` runs) call, so that check
/// refuses all that run would.
fn validate(params: &Params, inputs: &PortSchemas) -> Result<Cfar, String> {
    let cfar = Cfar::new(config_from(params)?)?;
    if let Some(nr) = input_dim(inputs, "range") {
        check_range_bins(cfar.config().min_range_bin, nr)?;
    }
    params.usize("threads").map_err(|e| e.0)?;
    params.f32("empty_depth").map_err(|e| e.0)?;
    Ok(cfar)
}

fn int_list(v: &[i64]) -> ParamValue {
    ParamValue::List(v.iter().map(|&x| ParamValue::Int(x)).collect())
}

impl Plugin for CfarNode {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("cfar", "CA-/OS-CFAR over the heat volume: detections and a first-peak depth image.")
            .version(env!("CARGO_PKG_VERSION"))
            .doc("Input `radar` (radar-volume). CA mode: 3D cell averaging, training cells = the box of \
                  half-widths `guard + train` minus the box of half-widths `guard` (both clipped at the \
                  borders, no azimuth wrap, N counted per cell), alpha = N (pfa^(-1/N) - 1), detect if \
                  intensity > alpha * mean(training); sums from a summed-volume table. OS mode: along range \
                  only, noise = the ceil(os_rank * N)-th smallest of the range training cells. Range bins \
                  below `min_range_bin` are not tested. Outputs `detections` (x, y, z, intensity, cascade \
                  frame) and `depth`: range of the first detection along each beam, valid = 1 there, \
                  `empty_depth` elsewhere (the schema of `lidar-depth`'s label).")
            .param(ParamSpec::optional("mode", ParamKind::String, ParamValue::String("ca".into()), "detector").with_choices(&["ca", "os"]))
            .param(ParamSpec::optional("guard", ParamKind::IntList, int_list(&[1, 1, 2]), "guard half-widths (elevation, azimuth, range), bins").with_range(0.0, 64.0))
            .param(ParamSpec::optional("train", ParamKind::IntList, int_list(&[1, 2, 4]), "training half-widths beyond the guard (elevation, azimuth, range), bins").with_range(0.0, 64.0))
            .param(ParamSpec::optional("pfa", ParamKind::Float, ParamValue::Float(1e-3), "design probability of false alarm").with_range(1e-15, 0.5))
            .param(ParamSpec::optional("min_range_bin", ParamKind::Int, ParamValue::Int(10), "range bins below this are not tested (near field)").with_range(0.0, 1e6))
            .param(ParamSpec::optional("os_rank", ParamKind::Float, ParamValue::Float(0.75), "OS mode: order statistic as a fraction of the training cells").with_range(1e-6, 1.0))
            .param(ParamSpec::optional("empty_depth", ParamKind::Float, ParamValue::Float(10.0), "depth of beams without a detection, m"))
            .param(ParamSpec::optional("threads", ParamKind::Int, ParamValue::Int(0), "threads per frame (0: all cores)").with_range(0.0, 256.0))
            .input(PortSpec::new("radar", RadarVolume::schema(None, None, None), "heat volume"))
            .output(PortSpec::new("depth", DepthImage::schema(None, None), "first-peak depth image [elev, azim]"))
            .output(PortSpec::new("detections", PointCloud::schema(None), "every detection: x, y, z, intensity"))
    }

    fn output_schemas(params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        validate(params, inputs)?;
        let dim = |name: &str| input_dim(inputs, name);
        let (e, a, r) = (dim("elevation"), dim("azimuth"), dim("range"));
        // Room for every cell; a volume of unknown size gets the cascade's
        // full 32 x 128 x 128.
        let max = e.unwrap_or(32) * a.unwrap_or(128) * r.unwrap_or(128);
        Ok(PortSchemas::from([
            ("depth".to_string(), DepthImage::schema(e, a)),
            ("detections".to_string(), PointCloud::schema(Some(max))),
        ]))
    }

    fn new(params: &Params, ctx: &NodeContext) -> Result<Self, PluginError> {
        let cfar = validate(params, &ctx.input_schemas).map_err(PluginError::new)?;
        let threads = match params.usize("threads")? {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        Ok(CfarNode {
            cfar,
            threads,
            empty: params.f32("empty_depth")?,
            hits: Vec::new(),
            depth: Vec::new(),
            valid: Vec::new(),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let radar = inputs.require("radar")?;
        let vol = RadarVolume::view(radar)?;
        let dims = vol.dims();
        let (ne, na, _) = dims;
        // A producer whose schema left the range axis open is checked here.
        check_range_bins(self.cfar.config().min_range_bin, dims.2).map_err(PluginError::new)?;
        self.cfar
            .detect(vol.heat(), 2, dims, self.threads, &mut self.hits);

        self.depth.resize(ne * na, 0.0);
        self.valid.resize(ne * na, 0);
        first_peak_depth(
            &self.hits,
            dims,
            vol.range(),
            self.empty,
            &mut self.depth,
            &mut self.valid,
        );
        let mut out = DepthImage::lend(
            outputs,
            "depth",
            *radar.header(),
            vol.azimuth(),
            vol.elevation(),
        )?;
        out.tensor_mut::<f32>("depth")?
            .data_mut()
            .copy_from_slice(&self.depth);
        out.tensor_mut::<u8>("valid")?
            .data_mut()
            .copy_from_slice(&self.valid);
        outputs.send("depth", out)?;

        let n = self.hits.len();
        let mut out = outputs.lend_shaped("detections", &[&[n, 4]])?;
        *out.header_mut() = *radar.header();
        let nr = dims.2;
        let mut pts = out.tensor_mut::<f32>("points")?;
        for (p, &h) in pts.data_mut().chunks_exact_mut(4).zip(&self.hits) {
            let (beam, r) = (h / nr, h % nr);
            let (e, a) = (beam / na, beam % na);
            let (el, az, rg) = (vol.elevation()[e], vol.azimuth()[a], vol.range()[r]);
            p.copy_from_slice(&[
                rg * el.cos() * az.cos(),
                rg * el.cos() * az.sin(),
                rg * el.sin(),
                vol.intensity(e, a, r),
            ]);
        }
        outputs.send("detections", out)?;
        Ok(Flow::Continue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_hit_of_each_beam_gives_its_depth() {
        // 1 x 3 beams of 4 range bins; beam 0 hits at bins 1 and 3, beam 2 at 2.
        let range = [0.5, 1.0, 1.5, 2.0];
        let hits = [1, 3, 2 * 4 + 2];
        let mut d = [0.0; 3];
        let mut v = [9; 3];
        first_peak_depth(&hits, (1, 3, 4), &range, 10.0, &mut d, &mut v);
        assert_eq!(d, [1.0, 10.0, 1.5]);
        assert_eq!(v, [1, 0, 1]);
    }

    fn defaults() -> Params {
        let mut p = Params::new();
        for s in CfarNode::descriptor().params {
            if let Some(d) = s.default.clone() {
                p.insert(&s.name, d);
            }
        }
        p
    }

    #[test]
    fn a_min_range_bin_past_the_volume_is_refused_by_check_and_by_new() {
        // Issue 14: `min_range_bin=100000` silently detected nothing.
        let mut p = defaults();
        p.insert("min_range_bin", ParamValue::Int(100_000));
        let inputs = PortSchemas::from([(
            "radar".to_string(),
            RadarVolume::schema(Some(4), Some(8), Some(128)),
        )]);
        let want = "param `min_range_bin` = 100000 leaves no range bin to test: the input volume has 128 range bins";
        let e = CfarNode::output_schemas(&p, &inputs).unwrap_err();
        assert!(e.contains(want), "{e}");
        let ctx = NodeContext {
            node_id: "cfar".into(),
            graph_dir: ".".into(),
            input_schemas: inputs.clone(),
            output_schemas: PortSchemas::new(),
        };
        let e = CfarNode::new(&p, &ctx).err().expect("refused");
        assert!(e.to_string().contains(want), "{e}");
        // The last bin is still a bin to test; an open range axis is left
        // to the first frame.
        p.insert("min_range_bin", ParamValue::Int(127));
        assert!(CfarNode::output_schemas(&p, &inputs).is_ok());
        p.insert("min_range_bin", ParamValue::Int(100_000));
        let open =
            PortSchemas::from([("radar".to_string(), RadarVolume::schema(None, None, None))]);
        assert!(CfarNode::output_schemas(&p, &open).is_ok());
        assert_eq!(
            check_range_bins(128, 128).unwrap_err(),
            "param `min_range_bin` = 128 leaves no range bin to test: the input volume has 128 range bins (use 0..128)"
        );
    }

    #[test]
    fn params_build_the_configuration() {
        let mut p = Params::new();
        for s in CfarNode::descriptor().params {
            if let Some(d) = s.default.clone() {
                p.insert(&s.name, d);
            }
        }
        assert_eq!(config_from(&p).unwrap(), CfarConfig::default());
        p.insert("mode", ParamValue::String("os".into()));
        assert_eq!(config_from(&p).unwrap().mode, Mode::Os { rank: 0.75 });
        p.insert("guard", int_list(&[1, 1]));
        assert!(config_from(&p).unwrap_err().contains("3 values"));
    }
}
