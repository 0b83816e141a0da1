//! The params that say how depth pixels become rays in a map: voxel edge, range limit, the
//! sensor's mounting and the ray-casting threads. `occupancy-mapper` and `map-eval` both build
//! maps this way and must agree, so they share these params (each struct is flattened into both
//! plugins' params, `#[param(flatten)]`) and their checks (and the file-stem check of their
//! outputs).

use radarflow_core::prelude::*;
use radarflow_kinds::Pose;

/// `resolution` and `max_range`: the voxel edge and the range limit.
#[derive(Params, Clone, Copy, Debug)]
pub struct GridParams {
    /// voxel edge, m
    #[param(default = 0.1, range = 1e-4..=100.0)]
    pub resolution: f64,
    /// rays longer than this are truncated and clear free space only, m (<= 0: no limit)
    #[param(default = 7.59)]
    pub max_range: f64,
}

/// `extrinsics`: the sensor's mounting.
#[derive(Params, Clone, Debug)]
pub struct MountParams {
    /// T_cascade<-sensor as [x, y, z, qx, qy, qz, qw]
    #[param(default = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])]
    pub extrinsics: Vec<f64>,
}

/// `threads`: how many threads cast the rays.
#[derive(Params, Clone, Copy, Debug)]
pub struct ThreadParams {
    /// ray-casting threads
    #[param(default = 2, range = 1..=64)]
    pub threads: usize,
}

impl GridParams {
    /// `max_range` as a limit, `None` when it is <= 0; NaN and infinities
    /// are refused (the param check refuses them already; a struct built in
    /// code is checked here).
    pub fn max_range(&self) -> Result<Option<f64>, PluginError> {
        let r = self.max_range;
        if !r.is_finite() {
            return Err(PluginError::new(format!(
                "param `max_range` must be a finite number, found {r}"
            )));
        }
        Ok((r > 0.0).then_some(r))
    }
}

impl MountParams {
    /// `extrinsics` as a rigid transform, naming the value when it is not
    /// one: 7 numbers, all finite, and a quaternion that is not zero (it is
    /// normalised; a zero one has no rotation to normalise to).
    pub fn rigid(&self) -> Result<Pose, PluginError> {
        let e = &self.extrinsics;
        let bad = |why: String| {
            PluginError::new(format!(
                "param `extrinsics` = {e:?} must be T_cascade<-sensor as [x, y, z, qx, qy, qz, qw]: {why}"
            ))
        };
        let a = <[f64; 7]>::try_from(e.as_slice())
            .map_err(|_| bad(format!("it has {} numbers, not 7", e.len())))?;
        if let Some(i) = a.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("element {i} ({}) is not finite", a[i])));
        }
        Pose::from_array(a).ok_or_else(|| bad("the quaternion is zero".to_string()))
    }
}

/// The `name` param, checked to be a plain file stem (the outputs are `<out_dir>/<name>...`).
pub fn file_stem(name: &str) -> Result<String, PluginError> {
    if name.is_empty() || name.contains(['/', '\\']) {
        return Err(PluginError::new(format!(
            "param `name` must be a plain file stem, found {name:?}"
        )));
    }
    Ok(name.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_extrinsics_and_non_finite_ranges_are_refused_with_name_and_value() {
        let ext = |xs: &[f64]| {
            MountParams {
                extrinsics: xs.to_vec(),
            }
            .rigid()
        };
        let grid = |max_range| GridParams {
            resolution: 0.1,
            max_range,
        };
        let e = ext(&[1.0, 2.0]).unwrap_err().to_string();
        assert!(e.contains("`extrinsics`") && e.contains("2 numbers"), "{e}");
        let e = ext(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("quaternion is zero"), "{e}");
        let e = ext(&[0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0, 1.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("element 3 (NaN)"), "{e}");
        let e = ext(&[f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("element 0 (inf)"), "{e}");
        // A non-unit quaternion is normalised.
        let r = ext(&[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 2.0]).unwrap();
        assert_eq!(r.rotation, [0.0, 0.0, 0.0, 1.0]);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = grid(bad).max_range().unwrap_err().to_string();
            assert!(
                e.contains("`max_range`") && e.contains(&bad.to_string()),
                "{e}"
            );
        }
        assert_eq!(grid(7.59).max_range().unwrap(), Some(7.59));
        assert_eq!(grid(-1.0).max_range().unwrap(), None);
    }
}
