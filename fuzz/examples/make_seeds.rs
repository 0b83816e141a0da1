//! Writes the seed corpora under `fuzz/corpus/<target>/`, each made with the
//! project's own writers (or, for graphs, copied from `graphs/`), so the
//! seeds follow the formats when they change.
//!
//! Run from `fuzz/`: `cargo run --example make_seeds` (any toolchain). The
//! files are small on purpose (the whole corpus stays well under 1 MiB):
//! libFuzzer grows its working corpus from them in `fuzz/work-corpus/`, which
//! is not committed.

use candle_core::{Device, Tensor};
use nalgebra::{Isometry3, Matrix3, Vector3};
use radarflow_core::message::{Dim, FrameId, MessageHeader, MessageLayout, Shape};
use radarflow_fuzz::{output_schemas, shm_header_to_bytes};
use radarflow_ipc::transport::{ShmHeader, fnv1a};
use radarflow_kinds::coloradar::{
    AntennaConfig, Calibration, HeatmapConfig, Pose, WaveformConfig, format_stamp,
};
use radarflow_kinds::tum;
use radarflow_plugin_depth_net::weights;
use radarflow_plugin_occupancy_mapper::{OccupancyMap, SensorModel, VoxelKey, bt};
use radarflow_plugin_plane_slam::frontend::doppler_integration::VelocitySample;
use radarflow_plugin_plane_slam::tools::input_log::InputLogWriter;
use std::collections::HashMap;
use std::error::Error;
use std::fs;
use std::path::{Path, PathBuf};

type Result<T> = std::result::Result<T, Box<dyn Error>>;

fn corpus(target: &str) -> Result<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("corpus")
        .join(target);
    if dir.exists() {
        fs::remove_dir_all(&dir)?;
    }
    fs::create_dir_all(&dir)?;
    Ok(dir)
}

fn graphs() -> Result<()> {
    let dir = corpus("graph")?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for rel in [
        "graphs/demo.toml",
        "graphs/sim_radar.toml",
        "graphs/occupancy_map.toml",
        "graphs/plane_slam.toml",
        "graphs/learned_depth.toml",
        "graphs/radar_slam.toml",
        "tests/graphs/broken.toml",
    ] {
        let text = fs::read_to_string(root.join(rel))?;
        let name = rel.replace('/', "_");
        fs::write(dir.join(&name), &text)?;
        if rel == "graphs/demo.toml" {
            // The same graph across processes, with per-input queues.
            let processes = text.replacen(
                "[graph]",
                "[runtime]\nmode = \"processes\"\nshm_budget = \"64MiB\"\n\n[graph]",
                1,
            );
            fs::write(dir.join("demo_processes.toml"), processes)?;
        }
    }
    Ok(())
}

/// A 2 x 2 x 4 heatmap and a 1 x 1 x 1 x 4 chirp: a sequence of a few hundred
/// bytes.
fn tiny_calibration() -> Calibration {
    let mut c = Calibration::mmwcas_default();
    c.heatmap = HeatmapConfig {
        num_range_bins: 4,
        num_azimuth_bins: 2,
        num_elevation_bins: 2,
        range_bin_width: 0.125,
        azimuth_bins: vec![-0.5, 0.5],
        elevation_bins: vec![-0.25, 0.25],
    };
    c.waveform = WaveformConfig {
        num_tx: 1,
        num_rx: 1,
        num_adc_samples_per_chirp: 4,
        num_chirps_per_frame: 1,
        ..WaveformConfig::mmwcas()
    };
    c.antenna = AntennaConfig {
        tx: vec![[0.0, 0.0]],
        rx: vec![[1.0, 0.0]],
    };
    c.base_to_cascade = Pose::from_axis_angle([0.1, -0.2, 0.3], [0.0, 0.0, 1.0], 0.5);
    c
}

fn coloradar() -> Result<()> {
    let dir = corpus("coloradar")?;
    let write = |name: &str, mode: u8, body: &[u8]| -> Result<()> {
        let mut v = vec![mode];
        v.extend_from_slice(body);
        fs::write(dir.join(name), v)?;
        Ok(())
    };
    let tiny = tiny_calibration();
    write("0_heatmap_cfg", 0, tiny.heatmap.to_text().as_bytes())?;
    write("1_transform", 1, tiny.base_to_cascade.to_text().as_bytes())?;
    write(
        "2_antenna_cfg",
        2,
        AntennaConfig::mmwcas().to_text().as_bytes(),
    )?;
    write(
        "3_waveform_cfg",
        3,
        WaveformConfig::mmwcas().to_text().as_bytes(),
    )?;
    let stamps: String = [1_608_581_024_123_456_789u64, 1_608_581_024_223_456_789]
        .iter()
        .map(|&s| format_stamp(s) + "\n")
        .collect();
    write("4_timestamps", 4, stamps.as_bytes())?;
    let poses = "0 0 0 0 0 0 1\n1.5 -0.25 0.125 0 0 0.3826834 0.9238795\n";
    write("5_poses", 5, poses.as_bytes())?;
    write(
        "6_imu",
        6,
        b"0.1 0.2 9.81 0.001 -0.002 0.003\n0 0 9.8 0 0 0\n",
    )?;

    // Mode 7: a whole sequence of one frame, with and without raw ADC.
    let heat: Vec<f32> = (0..tiny.heatmap.heatmap_len())
        .map(|i| i as f32 * 0.5)
        .collect();
    let adc: Vec<i16> = (0..tiny.waveform.adc_len() as i16).collect();
    let stamp = format_stamp(1_608_581_024_000_000_000) + "\n";
    let gt = format!("{stamp}{}", format_stamp(1_608_581_025_000_000_000) + "\n");
    let heat_bytes: Vec<u8> = heat.iter().flat_map(|x| x.to_le_bytes()).collect();
    let adc_bytes: Vec<u8> = adc.iter().flat_map(|x| x.to_le_bytes()).collect();
    let (heat_cfg, wave_cfg, b2c) = (
        tiny.heatmap.to_text(),
        tiny.waveform.to_text(),
        tiny.base_to_cascade.to_text(),
    );
    let sequence = |with_adc: bool| -> Vec<u8> {
        let parts: [&[u8]; 9] = [
            heat_cfg.as_bytes(),
            wave_cfg.as_bytes(),
            b2c.as_bytes(),
            stamp.as_bytes(),
            gt.as_bytes(),
            b"0 0 0 0 0 0 1\n1 2 3 0 0 0 1\n",
            if with_adc { stamp.as_bytes() } else { b"" },
            if with_adc { &adc_bytes } else { b"" },
            &heat_bytes,
        ];
        parts.join(&b"\n===\n"[..])
    };
    write("7_sequence", 7, &sequence(false))?;
    write("7_sequence_adc", 7, &sequence(true))?;
    Ok(())
}

fn bt_maps() -> Result<()> {
    let dir = corpus("bt")?;
    let model = SensorModel::default();
    let empty = OccupancyMap::new(0.1, model)?;
    let mut one = OccupancyMap::new(0.1, model)?;
    one.update_voxel(VoxelKey([32768, 32768, 32768]), true);
    let mut few = OccupancyMap::new(0.05, model)?;
    for i in 0..6u16 {
        few.update_voxel(VoxelKey([32760 + i, 32768, 32770]), true);
        few.update_voxel(VoxelKey([32760 + i, 32769, 32770]), i % 2 == 0);
        few.update_voxel(VoxelKey([32760, 32770 + i, 32771]), false);
    }
    // Eight occupied siblings: pruned into one coarser leaf on write.
    let mut pruned = OccupancyMap::new(0.2, model)?;
    for c in 0..8u16 {
        let k = [
            32768 + (c & 1),
            32768 + ((c >> 1) & 1),
            32768 + ((c >> 2) & 1),
        ];
        for _ in 0..3 {
            pruned.update_voxel(VoxelKey(k), true);
        }
    }
    pruned.prune();
    for (name, map) in [
        ("empty.bt", &empty),
        ("one.bt", &one),
        ("few.bt", &few),
        ("pruned.bt", &pruned),
    ] {
        let mut out = Vec::new();
        bt::write_bt(map, &mut out)?;
        fs::write(dir.join(name), out)?;
    }
    Ok(())
}

fn weight_files() -> Result<()> {
    let dir = corpus("weights")?;
    let dev = Device::Cpu;
    let meta = |range: &[f32]| -> Result<HashMap<String, Tensor>> {
        let mut m = HashMap::new();
        m.insert(
            weights::NORM.to_string(),
            Tensor::new(&[0.5f32, 2.0], &dev)?,
        );
        m.insert(
            weights::STD_THRESHOLD.to_string(),
            Tensor::new(&[0.75f32], &dev)?,
        );
        m.insert(weights::RANGE.to_string(), Tensor::new(range, &dev)?);
        Ok(m)
    };
    weights::save(&dir.join("meta_only.safetensors"), &meta(&[1.0, 2.0, 3.0])?)?;
    // With a few network tensors of the shipped file's names and dtypes.
    let builtin = candle_core::safetensors::load_buffer(weights::BUILTIN, &dev)?;
    let mut names: Vec<&String> = builtin.keys().collect();
    names.sort();
    let mut some = meta(&[0.5, 1.0])?;
    for name in names
        .iter()
        .filter(|n| n.starts_with("classifier."))
        .take(4)
    {
        let t = &builtin[*name];
        if t.elem_count() <= 256 {
            some.insert((*name).clone(), t.clone());
        }
    }
    weights::save(&dir.join("meta_and_classifier.safetensors"), &some)?;
    let mut f64s = HashMap::new();
    f64s.insert(
        weights::NORM.to_string(),
        Tensor::new(&[0.5f64, 2.0], &dev)?,
    );
    weights::save(&dir.join("f64_norm.safetensors"), &f64s)?;
    Ok(())
}

fn shm_samples() -> Result<()> {
    let dir = corpus("shm_message")?;
    let schemas = output_schemas();
    let mut written = 0;
    for (i, schema) in schemas.iter().enumerate() {
        let Some(tensors) = &schema.tensors else {
            continue;
        };
        // Every axis at its smallest admitted size, capped at 4.
        let shapes: Vec<Vec<usize>> = tensors.iter().map(|t| small_shape(&t.shape)).collect();
        let refs: Vec<&[usize]> = shapes.iter().map(|s| s.as_slice()).collect();
        let Ok(layout) = MessageLayout::for_schema_with_shapes(schema, &refs) else {
            continue;
        };
        if layout.total_bytes() > 4096 {
            continue;
        }
        let mut h = ShmHeader::empty(fnv1a(&schema.to_string()));
        let header = MessageHeader {
            sequence: 7,
            stamp_ns: 1_608_581_024_000_000_000,
            frame_id: FrameId::new("cascade").unwrap_or_default(),
        };
        h.edge_seq = 7;
        h.describe(&header, Some(123_456_789), &layout)?;
        let mut bytes = vec![u8::try_from(i)?];
        bytes.extend(shm_header_to_bytes(&h));
        bytes.extend((0..layout.total_bytes()).map(|b| (b % 251) as u8));
        fs::write(dir.join(format!("schema_{i:02}")), bytes)?;
        written += 1;
        if written == 8 {
            break;
        }
    }
    Ok(())
}

fn small_shape(shape: &Shape) -> Vec<usize> {
    // Fixed axes keep their size, open ones take 2 (or their cap, if below).
    shape
        .0
        .iter()
        .map(|d| match d {
            Dim::Fixed(n) => *n,
            Dim::UpTo(n) => (*n).min(2),
            Dim::Any => 2,
        })
        .collect()
}

fn input_logs() -> Result<()> {
    let dir = corpus("input_log")?;
    let pose = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.1, 0.2, -0.3));
    let v = VelocitySample::new(
        Vector3::new(1.0, 0.1, -0.02),
        Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.09)),
    )?;
    for (name, with_velocity) in [("slam.rfslamin", false), ("doppler.rfslamin", true)] {
        let path = dir.join(name);
        let mut w = InputLogWriter::create(&path, with_velocity)?;
        for k in 0..3 {
            let points = (0..4).map(|i| [i as f32, k as f32 * 0.5, 2.0 - i as f32]);
            let vel = (with_velocity && k != 1).then_some(&v);
            w.write(0.2 * k as f64, &pose, points, vel)?;
        }
        w.flush()?;
    }
    Ok(())
}

fn tum_files() -> Result<()> {
    let dir = corpus("tum")?;
    let poses: Vec<(f64, Isometry3<f64>)> = (0..4)
        .map(|k| {
            let t = k as f64;
            (
                1_608_581_024.0 + 0.1 * t,
                Isometry3::new(
                    Vector3::new(t, -0.5 * t, 0.1),
                    Vector3::new(0.0, 0.0, 0.2 * t),
                ),
            )
        })
        .collect();
    tum::write_tum(&dir.join("trajectory.tum"), &poses)?;
    let commented = format!(
        "# timestamp tx ty tz qx qy qz qw\n\n{}",
        tum::tum_text(&poses[..2])
    );
    fs::write(dir.join("commented.tum"), commented)?;
    Ok(())
}

fn main() -> Result<()> {
    graphs()?;
    coloradar()?;
    bt_maps()?;
    weight_files()?;
    shm_samples()?;
    input_logs()?;
    tum_files()?;
    Ok(())
}
