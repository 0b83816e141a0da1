//! `lidar-depth`: a LiDAR scan (already in the radar frame) projected into the
//! radar's cylindrical depth image, the label for training and evaluation.
//!
//! For each point: `az = atan2(y, x)`, `el = asin(z / r)`, the nearest bin of
//! the radar message's angle tables (sorted, binary search), keeping the
//! nearest range per pixel. Points outside the tables' span (more than half
//! the end bins' spacing beyond the first or last centre) are ignored, not
//! clamped into the border bins. Empty pixels hold `empty_depth`; `valid` is
//! 1 where the depth is below the last range bin centre (in range).

#![warn(missing_docs)]

use radarflow_core::prelude::*;
pub use radarflow_kinds::lidar::{nearest_bin, project};
use radarflow_kinds::{DepthImage, PointCloud, RadarVolume};

/// The `lidar-depth` plugin.
pub struct LidarDepth {
    empty: f32,
    mask: Vec<u8>,
}

/// Params of `lidar-depth`.
#[derive(Params)]
pub struct LidarDepthParams {
    /// depth of pixels without a point, m
    #[param(default = 10.0)]
    empty_depth: f32,
}

/// Ports of `lidar-depth`.
#[derive(Ports)]
pub struct LidarDepthPorts {
    /// scan in the radar frame
    #[input(schema = PointCloud::schema(None))]
    lidar: Port,
    /// volume whose bins define the image
    #[input(schema = RadarVolume::schema(None, None, None))]
    radar: Port,
    /// depth image [elev, azim]
    #[output(schema = DepthImage::schema(None, None))]
    depth: Port,
}
const IO: LidarDepthPorts = LidarDepthPorts::PORTS;

impl Stage for LidarDepth {
    const NAME: &'static str = "lidar-depth";
    const SUMMARY: &'static str = "LiDAR into the radar's cylindrical depth image (the label).";
    const DOC: &'static str = "Inputs: `lidar` (point cloud in the radar frame, e.g. the coloradar source's) and `radar` \
                  (for its angle tables and range bins). Output `depth`: nearest range per (elevation, azimuth) \
                  bin, `empty_depth` where no point fell, `valid` = depth < last range bin centre. \
                  Points outside the tables' angular span are ignored.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = LidarDepthParams;
    type Ports = LidarDepthPorts;

    fn output_schemas(_: &LidarDepthParams, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let (e, a, _) = RadarVolume::dims_of(inputs.get(IO.radar.name()));
        Ok(schemas([(IO.depth, DepthImage::schema(e, a))]))
    }

    fn new(params: LidarDepthParams, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(LidarDepth {
            empty: params.empty_depth,
            mask: Vec::new(),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let radar = inputs.require(IO.radar)?;
        let lidar = inputs.require(IO.lidar)?;
        let vol = RadarVolume::view(radar)?;
        let cloud = PointCloud::view(lidar)?;
        let (ne, na, _) = vol.dims();
        let r_max = vol.range().last().copied().unwrap_or(0.0);
        let mut out = DepthImage::lend(
            outputs,
            IO.depth,
            *radar.header(),
            vol.azimuth(),
            vol.elevation(),
        )?;
        // depth and valid are two tensors of one buffer: project into depth
        // with the mask in a scratch buffer, then copy the mask in.
        self.mask.resize(ne * na, 0);
        project(
            cloud.iter(),
            vol.azimuth(),
            vol.elevation(),
            r_max,
            self.empty,
            out.tensor_mut::<f32>("depth")?.data_mut(),
            &mut self.mask,
        );
        out.tensor_mut::<u8>("valid")?
            .data_mut()
            .copy_from_slice(&self.mask);
        outputs.send(IO.depth, out)?;
        Ok(Flow::Continue)
    }
}

/// Registers this crate's plugins (`LidarDepth`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<LidarDepth>();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_once_projects_a_built_cloud_over_a_built_volume() {
        use radarflow_core::testing::run_once;
        let (az, el) = ([-0.5f32, 0.0, 0.5], [0.0f32]);
        let range: Vec<f32> = (1..=8).map(|i| i as f32).collect();
        let header = MessageHeader {
            sequence: 4,
            ..MessageHeader::default()
        };
        let radar = RadarVolume::message(header, &[0.0; 3 * 8 * 2], &az, &el, &range);
        let lidar = PointCloud::message(header, &[[3.0, 0.0, 0.0, 1.0], [2.0, -2.0, 0.0, 1.0]]);
        let sent =
            run_once::<LidarDepth>(&Params::new(), &[("lidar", lidar), ("radar", radar)]).unwrap();
        assert_eq!(sent.len(), 1);
        assert_eq!(sent[0].0, "depth");
        let d = DepthImage::view(&sent[0].1).unwrap();
        // Straight ahead at 3 m; 45 degrees to the right is beyond the table's
        // last bin (-0.5 rad, half a bin more) and ignored; the empty pixels
        // hold `empty_depth` (10 m, past the last range bin: invalid).
        assert_eq!(
            (d.at(0, 0), d.at(0, 1), d.at(0, 2)),
            (None, Some(3.0), None)
        );
        assert_eq!(d.depth()[0], 10.0);
        assert_eq!(sent[0].1.header().sequence, 4);
    }

    fn tables() -> (Vec<f32>, Vec<f32>) {
        let c = radarflow_kinds::coloradar::Calibration::mmwcas_default();
        let az = c.heatmap.azimuth_bins.iter().map(|&x| x as f32).collect();
        let el = c.heatmap.elevation_bins[8..24]
            .iter()
            .map(|&x| x as f32)
            .collect();
        (az, el)
    }

    fn point(r: f32, az: f32, el: f32) -> [f32; 4] {
        [
            r * el.cos() * az.cos(),
            r * el.cos() * az.sin(),
            r * el.sin(),
            1.0,
        ]
    }

    fn image(points: &[[f32; 4]]) -> (Vec<f32>, Vec<u8>) {
        let (az, el) = tables();
        let mut d = vec![0.0; az.len() * el.len()];
        let mut v = vec![0; d.len()];
        project(points.iter().copied(), &az, &el, 7.59, 10.0, &mut d, &mut v);
        (d, v)
    }

    #[test]
    fn points_land_in_the_nearest_bins_keeping_the_nearest_range() {
        let (az, el) = tables();
        // Exactly at bin centres (azimuth 100, elevation row 5), and a
        // nearer point slightly off the same centre.
        let (a, e) = (100, 5);
        let far = point(4.0, az[a], el[e]);
        let near = point(
            2.5,
            az[a] + 0.3 * (az[a + 1] - az[a]),
            el[e] - 0.2 * (el[e] - el[e - 1]),
        );
        let other = point(9.0, az[3], el[15]);
        let (d, v) = image(&[far, near, other]);
        let na = az.len();
        assert!((d[e * na + a] - 2.5).abs() < 1e-5);
        assert_eq!(v[e * na + a], 1);
        assert!((d[15 * na + 3] - 9.0).abs() < 1e-5);
        assert_eq!(v[15 * na + 3], 0, "beyond r_max: not in range");
        let filled = d.iter().filter(|&&x| x != 10.0).count();
        assert_eq!(filled, 2);
        assert_eq!(d[0], 10.0, "empty pixels hold empty_depth");
        assert_eq!(v[0], 0, "and are not valid");
        // Mask threshold: strictly below the last range bin centre.
        let (d, v) = image(&[point(7.58, az[10], el[2]), point(7.6, az[11], el[2])]);
        assert_eq!((v[2 * na + 10], v[2 * na + 11]), (1, 0));
        assert!((d[2 * na + 11] - 7.6).abs() < 1e-5);
    }

    #[test]
    fn points_outside_the_span_are_ignored_not_clamped() {
        let (az, el) = tables();
        // Behind the sensor, far above the cropped elevation rows (+-16 deg
        // for rows 8..24), and at the origin.
        let (d, _) = image(&[
            point(3.0, 3.0, 0.0),
            point(3.0, 0.0, 0.6),
            point(3.0, 0.0, -0.6),
            [0.0, 0.0, 0.0, 1.0],
            [f32::NAN, 0.0, 0.0, 1.0],
        ]);
        assert!(d.iter().all(|&x| x == 10.0));
        // Just inside half a bin beyond the last elevation centre still lands there.
        let last = el[el.len() - 1];
        let step = last - el[el.len() - 2];
        let (d, _) = image(&[point(3.0, az[64], last + 0.45 * step)]);
        assert!((d[(el.len() - 1) * az.len() + 64] - 3.0).abs() < 1e-5);
        let (d, _) = image(&[point(3.0, az[64], last + 0.55 * step)]);
        assert!(d.iter().all(|&x| x == 10.0));
    }

    #[test]
    fn nearest_bin_breaks_ties_low_and_rejects_outside() {
        let t = [0.0, 1.0, 3.0];
        assert_eq!(nearest_bin(&t, 0.5), Some(0));
        assert_eq!(nearest_bin(&t, 2.1), Some(2));
        assert_eq!(nearest_bin(&t, -0.5), Some(0));
        assert_eq!(nearest_bin(&t, -0.51), None);
        assert_eq!(nearest_bin(&t, 4.0), Some(2));
        assert_eq!(nearest_bin(&t, 4.01), None);
    }
}
