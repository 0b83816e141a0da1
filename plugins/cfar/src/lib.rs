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
use radarflow_core::prelude::*;
use radarflow_kinds::{DepthImage, PointCloud, RadarVolume};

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

/// Params of `cfar`.
#[derive(Params)]
pub struct CfarParams {
    /// detector
    #[param(default = "ca", choices = ["ca", "os"])]
    mode: String,
    /// guard half-widths (elevation, azimuth, range), bins
    #[param(default = [1, 1, 2], range = 0..=64, check = three)]
    guard: Vec<usize>,
    /// training half-widths beyond the guard (elevation, azimuth, range), bins
    #[param(default = [1, 2, 4], range = 0..=64, check = three)]
    train: Vec<usize>,
    /// design probability of false alarm
    #[param(default = 1e-3, range = 1e-15..=0.5)]
    pfa: f64,
    /// range bins below this are not tested (near field)
    #[param(default = 10, range = 0..=1e6)]
    min_range_bin: usize,
    /// OS mode: order statistic as a fraction of the training cells
    #[param(default = 0.75, range = 1e-6..=1.0)]
    os_rank: f64,
    /// depth of beams without a detection, m
    #[param(default = 10.0)]
    empty_depth: f32,
    /// threads per frame (0: all cores)
    #[param(default = 0, range = 0..=256)]
    threads: usize,
}

/// Ports of `cfar`.
#[derive(Ports)]
pub struct CfarPorts {
    /// heat volume
    #[input(schema = RadarVolume::schema(None, None, None))]
    radar: Port,
    /// first-peak depth image [elev, azim]
    #[output(schema = DepthImage::schema(None, None))]
    depth: Port,
    /// every detection: x, y, z, intensity
    #[output(schema = PointCloud::schema(None))]
    detections: Port,
}
const IO: CfarPorts = CfarPorts::PORTS;

/// A window's half-widths: one per axis.
fn three(v: &[usize]) -> Result<(), String> {
    if v.len() == 3 {
        Ok(())
    } else {
        Err("needs 3 values (elevation, azimuth, range)".into())
    }
}

fn config_from(p: &CfarParams) -> Result<CfarConfig, String> {
    // `three` checked the lengths.
    let triple = |v: &[usize]| [v[0], v[1], v[2]];
    let mode = match p.mode.as_str() {
        "ca" => Mode::Ca,
        "os" => Mode::Os { rank: p.os_rank },
        m => return Err(format!("unknown mode `{m}`")),
    };
    Ok(CfarConfig {
        guard: triple(&p.guard),
        train: triple(&p.train),
        pfa: p.pfa,
        min_range_bin: p.min_range_bin,
        mode,
    })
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

/// The checks of the params together and against the input schemas where
/// they fix the volume's size: both `output_schemas` (what `radarflow
/// check` runs) and `new` (what `run` runs) call it, so that check refuses
/// all that run would.
fn validate(p: &CfarParams, inputs: &PortSchemas) -> Result<Cfar, String> {
    let cfar = Cfar::new(config_from(p)?)?;
    if let (_, _, Some(nr)) = RadarVolume::dims_of(inputs.get(IO.radar.name())) {
        check_range_bins(cfar.config().min_range_bin, nr)?;
    }
    Ok(cfar)
}

impl Stage for CfarNode {
    const NAME: &'static str = "cfar";
    const SUMMARY: &'static str =
        "CA-/OS-CFAR over the heat volume: detections and a first-peak depth image.";
    const DOC: &'static str = "Input `radar` (radar-volume). CA mode: 3D cell averaging, training cells = the box of \
                  half-widths `guard + train` minus the box of half-widths `guard` (both clipped at the \
                  borders, no azimuth wrap, N counted per cell), alpha = N (pfa^(-1/N) - 1), detect if \
                  intensity > alpha * mean(training); sums from a summed-volume table. OS mode: along range \
                  only, noise = the ceil(os_rank * N)-th smallest of the range training cells. Range bins \
                  below `min_range_bin` are not tested. Outputs `detections` (x, y, z, intensity, cascade \
                  frame) and `depth`: range of the first detection along each beam, valid = 1 there, \
                  `empty_depth` elsewhere (the schema of `lidar-depth`'s label).";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = CfarParams;
    type Ports = CfarPorts;

    fn output_schemas(params: &CfarParams, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        validate(params, inputs)?;
        let (e, a, r) = RadarVolume::dims_of(inputs.get(IO.radar.name()));
        // Room for every cell; a volume of unknown size gets the cascade's
        // full 32 x 128 x 128.
        let max = e.unwrap_or(32) * a.unwrap_or(128) * r.unwrap_or(128);
        Ok(schemas([
            (IO.depth, DepthImage::schema(e, a)),
            (IO.detections, PointCloud::schema(Some(max))),
        ]))
    }

    fn new(params: CfarParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let cfar = validate(&params, &ctx.input_schemas).map_err(PluginError::new)?;
        let threads = match params.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        Ok(CfarNode {
            cfar,
            threads,
            empty: params.empty_depth,
            hits: Vec::new(),
            depth: Vec::new(),
            valid: Vec::new(),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let radar = inputs.require(IO.radar)?;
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
            IO.depth,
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
        outputs.send(IO.depth, out)?;

        let n = self.hits.len();
        let mut out = PointCloud::lend(outputs, IO.detections, *radar.header(), n)?;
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
        outputs.send(IO.detections, out)?;
        Ok(Flow::Continue)
    }
}

/// Registers this crate's plugins (`CfarNode`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<CfarNode>();
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::stage::ParamSet;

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

    fn int_list(v: &[i64]) -> ParamValue {
        ParamValue::List(v.iter().map(|&x| ParamValue::Int(x)).collect())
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
            IO.radar.name().to_string(),
            RadarVolume::schema(Some(4), Some(8), Some(128)),
        )]);
        let want = "param `min_range_bin` = 100000 leaves no range bin to test: the input volume has 128 range bins";
        let e = <CfarNode as Plugin>::output_schemas(&p, &inputs).unwrap_err();
        assert!(e.contains(want), "{e}");
        let ctx = NodeContext {
            node_id: "cfar".into(),
            graph_dir: ".".into(),
            input_schemas: inputs.clone(),
            output_schemas: PortSchemas::new(),
        };
        let e = <CfarNode as Plugin>::new(&p, &ctx).err().expect("refused");
        assert!(e.to_string().contains(want), "{e}");
        // The last bin is still a bin to test; an open range axis is left
        // to the first frame.
        p.insert("min_range_bin", ParamValue::Int(127));
        assert!(<CfarNode as Plugin>::output_schemas(&p, &inputs).is_ok());
        p.insert("min_range_bin", ParamValue::Int(100_000));
        let open = PortSchemas::from([(
            IO.radar.name().to_string(),
            RadarVolume::schema(None, None, None),
        )]);
        assert!(<CfarNode as Plugin>::output_schemas(&p, &open).is_ok());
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
        let config = |p: &Params| config_from(&CfarParams::from_params(p).map_err(|e| e.0)?);
        assert_eq!(config(&p).unwrap(), CfarConfig::default());
        p.insert("mode", ParamValue::String("os".into()));
        assert_eq!(config(&p).unwrap().mode, Mode::Os { rank: 0.75 });
        p.insert("guard", int_list(&[1, 1]));
        assert!(config(&p).unwrap_err().contains("3 values"));
    }
}
