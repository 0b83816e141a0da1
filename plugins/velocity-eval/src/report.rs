//! The evaluation's JSON rows and their Markdown table (thesis Table 6.1:
//! RMSE of vx, vy, vz per sequence, here one row per method and sequence).

use crate::rmse::{FrameRecord, Rmse, rmse};
use serde_json::{Value, json};

fn axes_json(r: Option<Rmse>) -> Value {
    match r {
        Some(r) => json!({
            "vx": r.axes[0], "vy": r.axes[1], "vz": r.axes[2],
            "mean_error_norm": r.mean_error_norm, "frames": r.frames,
        }),
        None => Value::Null,
    }
}

/// The row of one run: RMSE over the usable frames (`rmse`) and over all
/// frames with flagged estimates taken as the zero they carry (`rmse_all`),
/// and every frame's estimate, truth and quality flag (`per_frame`).
pub fn row_json(method: &str, sequence: &str, frames: &[FrameRecord], plot_scale: f64) -> Value {
    let flagged = frames.iter().filter(|f| !f.usable()).count();
    json!({
        "method": method,
        "sequence": sequence,
        "frames": frames.len(),
        "flagged": flagged,
        "rmse": axes_json(rmse(frames, FrameRecord::usable)),
        "rmse_all": axes_json(rmse(frames, |_| true)),
        "plot_scale_mps": plot_scale,
        "per_frame": frames.iter().map(|f| json!({
            "time": f.time,
            "estimate": f.estimate,
            "truth": f.truth,
            "quality": format!("{:?}", f.quality),
        })).collect::<Vec<_>>(),
    })
}

fn cell(v: &Value) -> String {
    v.as_f64()
        .map_or_else(|| "-".to_string(), |x| format!("{x:.4}"))
}

/// Markdown table of rows as [`row_json`] writes them.
pub fn markdown_table(rows: &[Value]) -> String {
    let mut s = String::from(
        "| method | sequence | frames | flagged | RMSE v_x (m/s) | RMSE v_y | RMSE v_z | mean error norm |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let q = &r["rmse"];
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r["method"].as_str().unwrap_or("?"),
            r["sequence"].as_str().unwrap_or("?"),
            r["frames"],
            r["flagged"],
            cell(&q["vx"]),
            cell(&q["vy"]),
            cell(&q["vz"]),
            cell(&q["mean_error_norm"]),
        ));
    }
    s.push_str(
        "\nRMSE over frames with an estimate (flagged frames excluded; `rmse_all` in the JSON counts them \
         as the zero velocity they carry).\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_kinds::VelocityQuality;

    #[test]
    fn rows_render_as_a_table() {
        // (Merging rows into the results file is radarflow_kinds::results_file's, tested there.)
        let f = [FrameRecord {
            time: 0.0,
            estimate: [0.1, 1.0, 0.0],
            truth: [0.0, 1.2, 0.0],
            quality: VelocityQuality::Good,
        }];
        let a = row_json("lsq", "hallway", &f, 1.5);
        let b = row_json("robust", "hallway", &f, 1.5);
        let rows = vec![a, b];
        assert!((rows[0]["rmse"]["vy"].as_f64().unwrap() - 0.2).abs() < 1e-12);
        assert_eq!(rows[0]["per_frame"][0]["quality"], "Good");
        let t = markdown_table(&rows);
        assert!(
            t.contains("| lsq | hallway | 1 | 0 | 0.1000 | 0.2000 | 0.0000 |"),
            "{t}"
        );
        assert!(t.contains("| robust |"));
    }
}
