//! LiDAR-supervised training (`radarflow train`): loss BCE(mask) +
//! Huber(depth) on in-range pixels (thesis eq. 4.2, [`crate::loss`]), Adam,
//! mini-batches of random azimuth crops (the network is fully convolutional,
//! so it runs on the full 128 columns afterwards), validation on other
//! sequences after every epoch, a checkpoint after every epoch, `--resume`
//! from it, and the same run for the same `--seed` and data (order, crops and
//! initial weights are seeded; the parallel conv kernels add float-rounding
//! drift, about 1e-4 relative in the loss after a few steps).

use crate::adam::{Adam, AdamConfig};
use crate::dataset::Dataset;
use crate::error::{TrainError, WeightsError};
use crate::network::DepthNet;
use crate::std_baseline::{f_score, fit_threshold, ray_std};
use crate::weights::{self, Metadata};
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use indicatif::{ProgressBar, ProgressStyle};
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Name of the completed-epochs counter in a checkpoint.
pub const EPOCHS_DONE: &str = "train.epochs_done";

/// Frames used to measure the input normalisation.
const NORM_FRAMES: usize = 64;

/// What to train on and how.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Training sequences (folders, or folders of sequence folders).
    pub data: Vec<PathBuf>,
    /// Validation sequences.
    pub val: Vec<PathBuf>,
    /// Epochs (in total, counting those of a resumed checkpoint).
    pub epochs: usize,
    /// The weights file to write.
    pub out: PathBuf,
    /// Frames per step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Seed of initialisation, order and crops.
    pub seed: u64,
    /// Azimuth columns per training crop (a multiple of 8; 0: full width).
    pub crop_azimuth: usize,
    /// At most this many frames of each training sequence, evenly spaced (0: all).
    pub max_frames: usize,
    /// At most this many frames of each validation sequence (0: all).
    pub val_frames: usize,
    /// Training frames to fit the std baseline's threshold on.
    pub std_fit_frames: usize,
    /// Continue from the checkpoint beside `out`.
    pub resume: bool,
    /// Show a progress bar.
    pub progress: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            data: Vec::new(),
            val: Vec::new(),
            epochs: 10,
            out: PathBuf::from("depth_net.safetensors"),
            batch_size: 4,
            lr: 1e-3,
            seed: 0,
            crop_azimuth: 32,
            max_frames: 0,
            val_frames: 20,
            std_fit_frames: 16,
            resume: false,
            progress: true,
        }
    }
}

/// Losses of one pass over a set of frames (means over batches).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Losses {
    /// BCE + Huber.
    pub total: f64,
    /// The mask term.
    pub bce: f64,
    /// The depth term.
    pub huber: f64,
}

/// The figures of one epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochReport {
    /// 1-based epoch number.
    pub epoch: usize,
    /// Training losses (per step, averaged).
    pub train: Losses,
    /// Validation losses (full width, evaluation mode).
    pub val: Losses,
    /// Validation AbsRel over label-in-range pixels the mask keeps.
    pub val_abs_rel: f64,
    /// Validation F-score of the mask (threshold 0.4).
    pub val_f_score: f64,
    /// Training samples per second this epoch.
    pub samples_per_s: f64,
}

impl EpochReport {
    /// The epoch as one printable line.
    pub fn line(&self) -> String {
        format!(
            "epoch {}: train loss {:.4} (bce {:.4} huber {:.4}) | val loss {:.4} (bce {:.4} huber {:.4}) AbsRel {:.3} F {:.3} | {:.2} samples/s",
            self.epoch,
            self.train.total,
            self.train.bce,
            self.train.huber,
            self.val.total,
            self.val.bce,
            self.val.huber,
            self.val_abs_rel,
            self.val_f_score,
            self.samples_per_s
        )
    }
}

/// What a training run did.
#[derive(Clone, Debug)]
pub struct TrainReport {
    /// One entry per epoch run (resumed epochs are not repeated).
    pub epochs: Vec<EpochReport>,
    /// The std baseline's fitted threshold, m, and its training F-score.
    pub std_threshold: (f32, f64),
    /// The checkpoint file.
    pub checkpoint: PathBuf,
}

/// The checkpoint beside a weights file: `x.safetensors` -> `x.checkpoint.safetensors`.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    out.with_file_name(format!("{stem}.checkpoint.safetensors"))
}

fn check(opts: &TrainOptions) -> Result<(), TrainError> {
    let bad = |m: &str| Err(TrainError::Option(m.to_string()));
    if opts.data.is_empty() {
        return bad("no training data (--data DIR)");
    }
    if opts.val.is_empty() {
        return bad(
            "no validation data (--val DIR): validation is by sequence, never on training frames",
        );
    }
    if opts.batch_size == 0 {
        return bad("--batch-size must be at least 1");
    }
    if !opts.crop_azimuth.is_multiple_of(crate::unet::SIZE_MULTIPLE) {
        return bad("--crop-azimuth must be a multiple of 8 (0: full width)");
    }
    if !(opts.lr > 0.0 && opts.lr.is_finite()) {
        return bad("--lr must be positive");
    }
    Ok(())
}

/// A batch of frames as tensors: input `[B, 1, R, E, W]`, label and mask `[B, E, W]`.
struct Batch {
    x: Tensor,
    label: Tensor,
    mask: Tensor,
}

/// Assembles frames `ids`, each with its azimuth window start.
fn batch(
    ds: &Dataset,
    ids: &[(usize, usize)],
    width: usize,
    meta: &Metadata,
    heat: &mut Vec<f32>,
) -> Result<Batch, TrainError> {
    let (ne, na, nr) = ds.dims();
    let (mut xs, mut ls, mut ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut one = Vec::new();
    for &(i, a0) in ids {
        ds.input(i, a0..a0 + width, &meta.norm, heat, &mut one)?;
        xs.extend_from_slice(&one);
        let f = &ds.frames[i];
        for e in 0..ne {
            let row = e * na + a0..e * na + a0 + width;
            ls.extend_from_slice(&f.depth[row.clone()]);
            ms.extend(f.mask[row].iter().map(|&m| f32::from(m)));
        }
    }
    let b = ids.len();
    let dev = Device::Cpu;
    Ok(Batch {
        x: Tensor::from_vec(xs, (b, 1, nr, ne, width), &dev)?,
        label: Tensor::from_vec(ls, (b, ne, width), &dev)?,
        mask: Tensor::from_vec(ms, (b, ne, width), &dev)?,
    })
}

fn scalar(t: &Tensor) -> Result<f64, TrainError> {
    Ok(f64::from(t.to_scalar::<f32>()?))
}

/// Every tensor to save: parameters, metadata, and (for a checkpoint) the
/// optimiser state and the epoch count.
fn tensors(
    varmap: &VarMap,
    meta: &Metadata,
    extra: Vec<(String, Tensor)>,
) -> Result<HashMap<String, Tensor>, TrainError> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| TrainError::Option("the var map's lock was poisoned".into()))?;
    let mut map: HashMap<String, Tensor> = data
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().detach()))
        .collect();
    map.extend(meta.to_tensors()?);
    map.extend(extra);
    Ok(map)
}

/// Restores parameters, optimiser and epoch count from a checkpoint.
fn restore(path: &Path, varmap: &VarMap, adam: &mut Adam) -> Result<(Metadata, usize), TrainError> {
    let source = crate::weights::WeightsSource::File(path.to_path_buf());
    let t = source.read()?;
    let meta = Metadata::from_tensors(&t, &source.describe())?;
    let bad = |message: String| {
        TrainError::Weights(WeightsError::Tensor {
            source: source.describe(),
            message,
        })
    };
    {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| TrainError::Option("the var map's lock was poisoned".into()))?;
        for (name, var) in data.iter() {
            let v = t.get(name).ok_or_else(|| bad(format!("no `{name}`")))?;
            var.set(v).map_err(|e| bad(format!("`{name}`: {e}")))?;
        }
    }
    adam.restore(&t).map_err(bad)?;
    let done = t
        .get(EPOCHS_DONE)
        .ok_or_else(|| bad(format!("no `{EPOCHS_DONE}`")))?
        .flatten_all()
        .and_then(|x| x.to_vec1::<f32>())
        .map_err(|e| bad(e.to_string()))?;
    let [done] = done[..] else {
        return Err(bad(format!("`{EPOCHS_DONE}` needs 1 value")));
    };
    Ok((meta, done as usize))
}

/// Validation: losses, AbsRel where label and mask agree on in range, mask F-score.
fn validate(
    net: &DepthNet,
    ds: &Dataset,
    meta: &Metadata,
    range: &Tensor,
) -> Result<(Losses, f64, f64), TrainError> {
    let (_, na, _) = ds.dims();
    let mut heat = Vec::new();
    let mut sum = Losses::default();
    let (mut rel, mut n_rel) = (0f64, 0u64);
    let (mut pred_all, mut truth_all) = (Vec::new(), Vec::new());
    for i in 0..ds.frames.len() {
        let b = batch(ds, &[(i, 0)], na, meta, &mut heat)?;
        let o = net.forward_t(&b.x, range, false)?;
        let l = crate::loss::loss(&o.depth, &o.class_logits, &b.label, &b.mask)?;
        sum.total += scalar(&l.total)?;
        sum.bce += scalar(&l.bce)?;
        sum.huber += scalar(&l.huber)?;
        let p_in: Vec<f32> = DepthNet::in_range_probability(&o.class_logits)?
            .flatten_all()?
            .to_vec1()?;
        let depth: Vec<f32> = o.depth.flatten_all()?.to_vec1()?;
        let f = &ds.frames[i];
        for ((&p, &d), (&t, &m)) in p_in.iter().zip(&depth).zip(f.depth.iter().zip(&f.mask)) {
            let keep = p > 0.4;
            pred_all.push(u8::from(keep));
            truth_all.push(m);
            if keep && m != 0 {
                rel += f64::from((d - t).abs() / t);
                n_rel += 1;
            }
        }
    }
    let n = ds.frames.len() as f64;
    let losses = Losses {
        total: sum.total / n,
        bce: sum.bce / n,
        huber: sum.huber / n,
    };
    let abs_rel = if n_rel == 0 {
        f64::NAN
    } else {
        rel / n_rel as f64
    };
    Ok((losses, abs_rel, f_score(&pred_all, &truth_all)))
}

/// Fits the std baseline's threshold on up to `frames` training frames.
fn fit_std(
    net: &DepthNet,
    ds: &Dataset,
    meta: &Metadata,
    frames: usize,
) -> Result<(f32, f64), TrainError> {
    let (_, na, _) = ds.dims();
    let n = ds.frames.len();
    let take = frames.clamp(1, n);
    let mut heat = Vec::new();
    let (mut stds, mut truth, mut s) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..take {
        let i = k * n / take;
        let b = batch(ds, &[(i, 0)], na, meta, &mut heat)?;
        let prob: Vec<f32> = net.probability(&b.x, false)?.flatten_all()?.to_vec1()?;
        ray_std(&prob, &ds.range, &mut s);
        stds.extend_from_slice(&s);
        truth.extend_from_slice(&ds.frames[i].mask);
    }
    Ok(fit_threshold(&stds, &truth))
}

/// Trains a model; `on_epoch` sees each epoch's figures (the CLI prints
/// them). Writes `opts.out` (the weights) and its checkpoint after every
/// epoch, and the std baseline's threshold into the final weights.
pub fn train(
    opts: &TrainOptions,
    mut on_epoch: impl FnMut(&EpochReport),
) -> Result<TrainReport, TrainError> {
    check(opts)?;
    let train_ds = Dataset::open(&opts.data, opts.max_frames)?;
    let val_ds = Dataset::open(&opts.val, opts.val_frames)?;
    let (ne, na, nr) = train_ds.dims();
    crate::inference::check_dims((ne, na, nr)).map_err(TrainError::Option)?;
    if val_ds.dims() != train_ds.dims() || val_ds.range != train_ds.range {
        return Err(TrainError::Option(
            "validation and training sequences have different bins".into(),
        ));
    }
    let width = if opts.crop_azimuth == 0 {
        na
    } else {
        opts.crop_azimuth.min(na)
    };
    let ckpt = checkpoint_path(&opts.out);

    let mut meta = Metadata {
        norm: train_ds.measure_norm(NORM_FRAMES)?,
        std_threshold: 1.0,
        range: train_ds.range.clone(),
    };
    let (net, varmap) = DepthNet::for_training(meta.clone(), opts.seed)?;
    let mut adam = Adam::new(
        &varmap,
        AdamConfig {
            lr: opts.lr,
            ..AdamConfig::default()
        },
    )?;
    let mut first_epoch = 0;
    if opts.resume && ckpt.exists() {
        let (m, done) = restore(&ckpt, &varmap, &mut adam)?;
        meta = m;
        first_epoch = done;
    }
    // The network reads the normalisation from its own copy.
    let net = DepthNet {
        meta: meta.clone(),
        ..net
    };
    let range = Tensor::from_slice(&train_ds.range, nr, &Device::Cpu)?;

    let steps_per_epoch = train_ds.frames.len().div_ceil(opts.batch_size);
    let mut reports = Vec::new();
    let mut heat = Vec::new();
    for epoch in first_epoch..opts.epochs {
        let mut rng = ChaCha8Rng::seed_from_u64(
            opts.seed ^ (epoch as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15),
        );
        let mut order: Vec<usize> = (0..train_ds.frames.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        let pb = if opts.progress {
            ProgressBar::new(steps_per_epoch as u64)
        } else {
            ProgressBar::hidden()
        };
        pb.set_style(
            ProgressStyle::with_template("epoch {prefix} [{bar:30}] {pos}/{len} {msg} ({eta})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        pb.set_prefix(format!("{}/{}", epoch + 1, opts.epochs));
        let started = Instant::now();
        let mut sum = Losses::default();
        for chunk in order.chunks(opts.batch_size) {
            let ids: Vec<(usize, usize)> = chunk
                .iter()
                .map(|&i| (i, (rng.next_u64() % (na - width + 1) as u64) as usize))
                .collect();
            let b = batch(&train_ds, &ids, width, &meta, &mut heat)?;
            let o = net.forward_t(&b.x, &range, true)?;
            let l = crate::loss::loss(&o.depth, &o.class_logits, &b.label, &b.mask)?;
            adam.step(&l.total.backward()?)?;
            let (t, c, h) = (scalar(&l.total)?, scalar(&l.bce)?, scalar(&l.huber)?);
            sum.total += t;
            sum.bce += c;
            sum.huber += h;
            pb.set_message(format!("loss {t:.4} (bce {c:.4} huber {h:.4})"));
            pb.inc(1);
        }
        pb.finish_and_clear();
        let secs = started.elapsed().as_secs_f64();
        let steps = steps_per_epoch as f64;
        let (val, val_abs_rel, val_f_score) = validate(&net, &val_ds, &meta, &range)?;
        let report = EpochReport {
            epoch: epoch + 1,
            train: Losses {
                total: sum.total / steps,
                bce: sum.bce / steps,
                huber: sum.huber / steps,
            },
            val,
            val_abs_rel,
            val_f_score,
            samples_per_s: train_ds.frames.len() as f64 / secs,
        };
        on_epoch(&report);
        reports.push(report);
        let mut extra = adam.state()?;
        extra.push((
            EPOCHS_DONE.to_string(),
            Tensor::new(&[(epoch + 1) as f32], &Device::Cpu)?,
        ));
        weights::save(&ckpt, &tensors(&varmap, &meta, extra)?)?;
        weights::save(&opts.out, &tensors(&varmap, &meta, Vec::new())?)?;
    }
    let std_threshold = fit_std(&net, &train_ds, &meta, opts.std_fit_frames)?;
    meta.std_threshold = std_threshold.0;
    weights::save(&opts.out, &tensors(&varmap, &meta, Vec::new())?)?;
    Ok(TrainReport {
        epochs: reports,
        std_threshold,
        checkpoint: ckpt,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn simulate(scene: &str, seed: u64, frames: u64, out: &Path) {
        radarflow_plugin_sim::cli_simulate(scene, seed, frames, out, true).unwrap();
    }

    #[test]
    fn a_tiny_training_run_decreases_the_loss_and_resumes_to_the_same_weights() {
        let dir = tempfile::tempdir().unwrap();
        simulate("hallway", 3, 4, &dir.path().join("train"));
        simulate("office", 4, 2, &dir.path().join("val"));
        let base = TrainOptions {
            data: vec![dir.path().join("train")],
            val: vec![dir.path().join("val")],
            epochs: 4,
            out: dir.path().join("a.safetensors"),
            batch_size: 2,
            lr: 3e-3,
            seed: 7,
            crop_azimuth: 16,
            val_frames: 1,
            std_fit_frames: 1,
            progress: false,
            ..TrainOptions::default()
        };
        let a = train(&base, |_| {}).unwrap();
        let losses: Vec<f64> = a.epochs.iter().map(|e| e.train.total).collect();
        assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
        assert!(
            losses[3] < losses[0],
            "the loss did not decrease: {losses:?}"
        );
        assert!(a.epochs.iter().all(|e| e.samples_per_s > 0.0));

        // The same seed in two halves: 2 epochs, then resume to 4.
        let half = TrainOptions {
            out: dir.path().join("b.safetensors"),
            epochs: 2,
            ..base.clone()
        };
        let b1 = train(&half, |_| {}).unwrap();
        assert_eq!(b1.epochs.len(), 2);
        let b2 = train(
            &TrainOptions {
                epochs: 4,
                resume: true,
                ..half.clone()
            },
            |_| {},
        )
        .unwrap();
        assert_eq!(b2.epochs.len(), 2, "resumed at epoch 3");
        // Bit for bit: every parallel reduction (the convolutions' weight gradients included)
        // adds in a fixed order, and the checkpoint holds all of the optimiser's state.
        let (ta, tb) = (a.epochs[3].train, b2.epochs[1].train);
        assert_eq!(ta.total, tb.total, "{ta:?} vs {tb:?}");
        let load = |name: &str| {
            crate::weights::WeightsSource::File(dir.path().join(name))
                .read()
                .unwrap()
        };
        let (wa, wb) = (load("a.safetensors"), load("b.safetensors"));
        assert_eq!(wa.len(), wb.len());
        for (name, x) in &wa {
            let (va, vb) = (
                x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                wb[name].flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            );
            assert!(
                va == vb,
                "{name} differs between the run and its resumed twin"
            );
        }

        // The trained file loads as a model.
        let net = DepthNet::load(&crate::weights::WeightsSource::File(base.out.clone())).unwrap();
        assert_eq!(net.meta.range.len(), 128);
        assert!(net.meta.norm.std > 0.0);
    }

    #[test]
    fn options_are_checked_before_any_work() {
        let bad = |o: TrainOptions| train(&o, |_| {}).unwrap_err().to_string();
        let o = TrainOptions {
            data: vec!["x".into()],
            val: vec!["y".into()],
            ..TrainOptions::default()
        };
        assert!(
            bad(TrainOptions {
                data: vec![],
                ..o.clone()
            })
            .contains("--data")
        );
        assert!(
            bad(TrainOptions {
                val: vec![],
                ..o.clone()
            })
            .contains("--val")
        );
        assert!(
            bad(TrainOptions {
                crop_azimuth: 12,
                ..o.clone()
            })
            .contains("multiple of 8")
        );
        assert!(
            bad(TrainOptions {
                batch_size: 0,
                ..o.clone()
            })
            .contains("--batch-size")
        );
        assert!(bad(o).contains("no ColoRadar sequence"));
    }

    #[test]
    fn the_checkpoint_sits_beside_the_weights() {
        assert_eq!(
            checkpoint_path(Path::new("/w/model.safetensors")),
            PathBuf::from("/w/model.checkpoint.safetensors")
        );
    }
}
