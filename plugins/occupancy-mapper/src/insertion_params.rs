//! The params that say how depth pixels become rays in a map: voxel edge, range limit and the
//! sensor's mounting. `occupancy-mapper` and `map-eval` both build maps this way and must agree,
//! so they share these specs and their parsing (and the file-stem check of their outputs).

use crate::transform::Rigid;
use radarflow_core::prelude::*;

/// `resolution`: the voxel edge, m.
pub fn resolution_param() -> ParamSpec {
    ParamSpec::optional(
        "resolution",
        ParamKind::Float,
        ParamValue::Float(0.1),
        "voxel edge, m",
    )
    .with_range(1e-4, 100.0)
}

/// `max_range`: rays longer than this are truncated, m (<= 0: none).
pub fn max_range_param() -> ParamSpec {
    ParamSpec::optional(
        "max_range",
        ParamKind::Float,
        ParamValue::Float(7.59),
        "rays longer than this are truncated and clear free space only, m (<= 0: no limit)",
    )
}

/// `extrinsics`: T_cascade<-sensor as `[x, y, z, qx, qy, qz, qw]`, identity by default.
pub fn extrinsics_param() -> ParamSpec {
    ParamSpec::optional(
        "extrinsics",
        ParamKind::FloatList,
        ParamValue::List(
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
                .into_iter()
                .map(ParamValue::Float)
                .collect(),
        ),
        "T_cascade<-sensor as [x, y, z, qx, qy, qz, qw]",
    )
}

/// The `max_range` param as a limit, `None` when it is <= 0.
pub fn max_range(params: &Params) -> Result<Option<f64>, PluginError> {
    let r = params.f64("max_range")?;
    Ok((r > 0.0).then_some(r))
}

/// The `extrinsics` param as a rigid transform, naming the value when it is not one.
pub fn extrinsics(params: &Params) -> Result<Rigid, PluginError> {
    let e = params.f64_list("extrinsics")?;
    <[f64; 7]>::try_from(e.as_slice())
        .ok()
        .and_then(Rigid::from_array)
        .ok_or_else(|| {
            PluginError::new(format!(
                "param `extrinsics` must be 7 finite numbers [x, y, z, qx, qy, qz, qw] with a \
                 non-zero quaternion, found {e:?}"
            ))
        })
}

/// The `name` param, checked to be a plain file stem (the outputs are `<out_dir>/<name>...`).
pub fn file_stem(params: &Params) -> Result<String, PluginError> {
    let name = params.str("name")?.to_string();
    if name.is_empty() || name.contains(['/', '\\']) {
        return Err(PluginError::new(format!(
            "param `name` must be a plain file stem, found {name:?}"
        )));
    }
    Ok(name)
}
