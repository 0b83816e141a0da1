//! The params that say how depth pixels become rays in a map: voxel edge, range limit and the
//! sensor's mounting. `occupancy-mapper` and `map-eval` both build maps this way and must agree,
//! so they share these specs and their parsing (and the file-stem check of their outputs).

use radarflow_core::prelude::*;
use radarflow_kinds::Pose;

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

/// A float param that must be a finite number (NaN and infinities are
/// refused with the param's name and value: a NaN range or ceiling silently
/// compares false everywhere).
pub fn finite_f64(params: &Params, name: &str) -> Result<f64, PluginError> {
    let v = params.f64(name)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(PluginError::new(format!(
            "param `{name}` must be a finite number, found {v}"
        )))
    }
}

/// The `max_range` param as a limit, `None` when it is <= 0; NaN and
/// infinities are refused.
pub fn max_range(params: &Params) -> Result<Option<f64>, PluginError> {
    let r = finite_f64(params, "max_range")?;
    Ok((r > 0.0).then_some(r))
}

/// The `extrinsics` param as a rigid transform, naming the value when it is
/// not one: 7 numbers, all finite, and a quaternion that is not zero (it is
/// normalised; a zero one has no rotation to normalise to).
pub fn extrinsics(params: &Params) -> Result<Pose, PluginError> {
    let e = params.f64_list("extrinsics")?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn params(pairs: &[(&str, ParamValue)]) -> Params {
        let mut p = Params::default();
        for (k, v) in pairs {
            p.insert(k, v.clone());
        }
        p
    }

    fn list(xs: &[f64]) -> ParamValue {
        ParamValue::List(xs.iter().map(|&x| ParamValue::Float(x)).collect())
    }

    #[test]
    fn bad_extrinsics_and_non_finite_ranges_are_refused_with_name_and_value() {
        let ext = |xs: &[f64]| extrinsics(&params(&[("extrinsics", list(xs))]));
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
            let e = max_range(&params(&[("max_range", ParamValue::Float(bad))]))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("`max_range`") && e.contains(&bad.to_string()),
                "{e}"
            );
        }
        let p = |x| params(&[("max_range", ParamValue::Float(x))]);
        assert_eq!(max_range(&p(7.59)).unwrap(), Some(7.59));
        assert_eq!(max_range(&p(-1.0)).unwrap(), None);
    }
}
