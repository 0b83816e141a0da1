//! Doppler measurements: the depth image's valid pixels index the radar
//! volume's Doppler channel (thesis section 6.2).
//!
//! For each valid pixel (elevation row `e`, azimuth column `a`, depth `r`) the
//! Doppler value is read at `(e, a, nearest range bin of r)`; the pixel's
//! direction comes from the depth image's angle tables,
//! `u = (cos el cos az, cos el sin az, sin el)`. Depths more than half a bin
//! outside the range table, non-finite depths and non-finite Doppler values
//! are skipped, never clamped.

use crate::convention::DopplerConvention;
use crate::linalg::Vec3;
use radarflow_kinds::{DepthImage, RadarVolume};
use std::fmt;

/// One target: its unit direction in the sensor frame and its range rate
/// (m/s, negative approaching; see [`crate::convention`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// Unit direction from the sensor, sensor frame (x forward, y left, z up).
    pub direction: Vec3,
    /// Range rate, m/s.
    pub range_rate: f64,
}

impl Measurement {
    /// The measurement of a static target in direction `direction` (non-zero,
    /// made unit) seen from a sensor moving at `velocity`: range rate
    /// `-u . v`. For synthetic data and tests; a zero direction gives NaN,
    /// which the estimator then flags or drops.
    pub fn of_static_target(direction: Vec3, velocity: Vec3) -> Measurement {
        let n = crate::linalg::dot(direction, direction).sqrt();
        let u = direction.map(|x| x / n);
        Measurement {
            direction: u,
            range_rate: -crate::linalg::dot(u, velocity),
        }
    }
}

/// Why a depth image and a radar volume could not be paired.
#[derive(Clone, Debug, PartialEq)]
pub enum ExtractError {
    /// The depth image's (elevation, azimuth) size is not the volume's.
    GridMismatch {
        /// Depth image (elevation, azimuth) pixels.
        depth: (usize, usize),
        /// Volume (elevation, azimuth) bins.
        radar: (usize, usize),
    },
    /// An angle of the depth image differs from the volume's bin centre.
    AngleMismatch {
        /// "azimuth" or "elevation".
        axis: &'static str,
        /// Bin index.
        index: usize,
        /// Depth image angle, rad.
        depth: f32,
        /// Volume angle, rad.
        radar: f32,
    },
    /// The volume has no range bins.
    NoRangeBins,
}

impl fmt::Display for ExtractError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExtractError::GridMismatch { depth, radar } => write!(
                f,
                "depth image is {}x{} (elev x azim) but the radar volume has {}x{} angle bins",
                depth.0, depth.1, radar.0, radar.1
            ),
            ExtractError::AngleMismatch {
                axis,
                index,
                depth,
                radar,
            } => write!(
                f,
                "{axis} bin {index}: depth image angle {depth} rad, radar volume {radar} rad"
            ),
            ExtractError::NoRangeBins => write!(f, "radar volume has no range bins"),
        }
    }
}

impl std::error::Error for ExtractError {}

/// Largest angle difference accepted between the two grids, rad.
pub const ANGLE_TOLERANCE: f32 = 1e-5;

/// Nearest index of `x` in the ascending `table`, or `None` when `x` is not
/// finite or lies more than half an end bin outside the table.
pub fn nearest_bin(table: &[f32], x: f32) -> Option<usize> {
    let n = table.len();
    if n == 0 || !x.is_finite() {
        return None;
    }
    if n == 1 {
        return Some(0);
    }
    let lo = table[0] - 0.5 * (table[1] - table[0]);
    let hi = table[n - 1] + 0.5 * (table[n - 1] - table[n - 2]);
    if x < lo || x > hi {
        return None;
    }
    let i = table.partition_point(|&t| t < x);
    Some(if i == 0 {
        0
    } else if i == n || x - table[i - 1] <= table[i] - x {
        i - 1
    } else {
        i
    })
}

fn check_axis(axis: &'static str, depth: &[f32], radar: &[f32]) -> Result<(), ExtractError> {
    match depth
        .iter()
        .zip(radar)
        .position(|(d, r)| (d - r).abs() > ANGLE_TOLERANCE)
    {
        Some(index) => Err(ExtractError::AngleMismatch {
            axis,
            index,
            depth: depth[index],
            radar: radar[index],
        }),
        None => Ok(()),
    }
}

/// Fills `out` with the measurements of `depth`'s valid pixels in `volume`
/// (cleared first).
pub fn extract(
    volume: &RadarVolume,
    depth: &DepthImage,
    convention: DopplerConvention,
    out: &mut Vec<Measurement>,
) -> Result<(), ExtractError> {
    out.clear();
    let (ne, na, nr) = volume.dims();
    if depth.dims() != (ne, na) {
        return Err(ExtractError::GridMismatch {
            depth: depth.dims(),
            radar: (ne, na),
        });
    }
    if nr == 0 {
        return Err(ExtractError::NoRangeBins);
    }
    check_axis("azimuth", depth.azimuth(), volume.azimuth())?;
    check_axis("elevation", depth.elevation(), volume.elevation())?;
    let ranges = volume.range();
    let heat = volume.heat();
    let (d, valid) = (depth.depth(), depth.valid());
    // One sin_cos per column, not per pixel.
    let azimuth: Vec<(f64, f64)> = depth
        .azimuth()
        .iter()
        .map(|&az| f64::from(az).sin_cos())
        .collect();
    for (e, &el) in depth.elevation().iter().enumerate() {
        let (se, ce) = f64::from(el).sin_cos();
        for (a, &(sa, ca)) in azimuth.iter().enumerate() {
            let i = e * na + a;
            if valid[i] == 0 {
                continue;
            }
            let Some(r) = nearest_bin(ranges, d[i]) else {
                continue;
            };
            let stored = heat[((e * na + a) * nr + r) * 2 + 1];
            if !stored.is_finite() {
                continue;
            }
            out.push(Measurement {
                direction: [ce * ca, ce * sa, se],
                range_rate: convention.range_rate(stored),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::message::{
        Message, MessageHeader, MessageLayout, OutputMessage, PooledBuffer, Storage,
    };
    use std::sync::Arc;

    fn message(
        schema: &radarflow_core::message::PortSchema,
        fill: impl FnOnce(&mut OutputMessage),
    ) -> Message {
        let layout = Arc::new(MessageLayout::for_schema(schema).unwrap());
        let mut out = OutputMessage::new(
            MessageHeader::default(),
            layout.clone(),
            Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes())),
        );
        fill(&mut out);
        out.freeze()
    }

    #[test]
    fn valid_pixels_read_the_doppler_at_their_nearest_range_bin() {
        let (ne, na, nr) = (2, 3, 4);
        let az = [-0.5f32, 0.0, 0.5];
        let el = [-0.1f32, 0.1];
        let rg = [1.0f32, 2.0, 3.0, 4.0];
        let radar = message(&RadarVolume::schema(Some(ne), Some(na), Some(nr)), |o| {
            let mut h = o.tensor_mut::<f32>("heat").unwrap();
            for (k, x) in h.data_mut().chunks_exact_mut(2).enumerate() {
                x[1] = k as f32; // Doppler = flat bin index
            }
            drop(h);
            o.tensor_mut::<f32>("azimuth")
                .unwrap()
                .data_mut()
                .copy_from_slice(&az);
            o.tensor_mut::<f32>("elevation")
                .unwrap()
                .data_mut()
                .copy_from_slice(&el);
            o.tensor_mut::<f32>("range")
                .unwrap()
                .data_mut()
                .copy_from_slice(&rg);
        });
        let depth = message(&DepthImage::schema(Some(ne), Some(na)), |o| {
            o.tensor_mut::<f32>("depth")
                .unwrap()
                .data_mut()
                .copy_from_slice(&[2.4, 9.0, 1.0, 3.6, f32::NAN, 0.2]);
            o.tensor_mut::<u8>("valid")
                .unwrap()
                .data_mut()
                .copy_from_slice(&[1, 1, 0, 1, 1, 1]);
            o.tensor_mut::<f32>("azimuth")
                .unwrap()
                .data_mut()
                .copy_from_slice(&az);
            o.tensor_mut::<f32>("elevation")
                .unwrap()
                .data_mut()
                .copy_from_slice(&el);
        });
        let (v, d) = (
            RadarVolume::view(&radar).unwrap(),
            DepthImage::view(&depth).unwrap(),
        );
        let mut out = Vec::new();
        extract(&v, &d, DopplerConvention::new(-1.0, 0.5).unwrap(), &mut out).unwrap();
        // (0,0) at 2.4 m -> bin 1; (1,0) at 3.6 m -> bin 3; 9 m, NaN and
        // 0.2 m lie outside the range table; (0,2) is not valid.
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].range_rate, -0.5);
        assert_eq!(out[1].range_rate, -0.5 * (na * nr + 3) as f64);
        let u = out[1].direction;
        let want = [
            0.1f32.cos() * (-0.5f32).cos(),
            0.1f32.cos() * (-0.5f32).sin(),
            0.1f32.sin(),
        ];
        for (g, w) in u.iter().zip(want) {
            assert!((g - f64::from(w)).abs() < 1e-6);
        }
    }

    #[test]
    fn nearest_bin_rejects_values_outside_the_table() {
        let t = [1.0f32, 2.0, 3.0];
        assert_eq!(nearest_bin(&t, 0.5), Some(0));
        assert_eq!(nearest_bin(&t, 0.49), None);
        assert_eq!(nearest_bin(&t, 2.5), Some(1));
        assert_eq!(nearest_bin(&t, 3.5), Some(2));
        assert_eq!(nearest_bin(&t, f32::INFINITY), None);
    }
}
