//! Tests of the estimator on synthetic measurements over the real MMWCAS
//! angle tables (16 elevation rows 8..24 x 128 azimuth columns).

use super::*;
use crate::linalg::Vec3;

fn tables() -> (Vec<f64>, Vec<f64>) {
    let c = radarflow_kinds::coloradar::Calibration::mmwcas_default();
    (
        c.heatmap.azimuth_bins.clone(),
        c.heatmap.elevation_bins[8..24].to_vec(),
    )
}

/// Directions of every `step`-th pixel of the 16 x 128 image.
fn directions(step: usize) -> Vec<Vec3> {
    let (az, el) = tables();
    let mut out = Vec::new();
    let na = az.len();
    for (e, &el) in el.iter().enumerate() {
        for (a, &az) in az.iter().enumerate() {
            if (e * na + a) % step == 0 {
                out.push([el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]);
            }
        }
    }
    out
}

fn statics(dirs: &[Vec3], v: Vec3) -> Vec<Measurement> {
    dirs.iter()
        .map(|&d| Measurement::of_static_target(d, v))
        .collect()
}

fn config(mode: Mode) -> EstimatorConfig {
    EstimatorConfig {
        mode,
        ..EstimatorConfig::default()
    }
}

fn error(v: &Velocity, truth: Vec3) -> f64 {
    v.velocity
        .iter()
        .zip(truth)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn all_finite(v: &Velocity) -> bool {
    v.velocity
        .iter()
        .chain(v.covariance.iter().flatten())
        .all(|x| x.is_finite())
}

struct Noise(SplitMix64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gaussian(&mut self) -> f64 {
        let (u, w) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * w).cos()
    }
}

#[test]
fn noise_free_doppler_is_recovered_exactly_by_both_modes() {
    let dirs = directions(1);
    let truth = [0.35, 1.2, -0.08];
    let m = statics(&dirs, truth);
    for mode in [Mode::LeastSquares, Mode::Robust] {
        let v = VelocityEstimator::new(config(mode))
            .unwrap()
            .estimate(&m, 1);
        assert_eq!(v.quality, VelocityQuality::Good, "{mode:?}");
        assert_eq!(v.inliers as usize, dirs.len());
        assert!(error(&v, truth) < 1e-9, "{mode:?}: {:?}", v.velocity);
    }
}

/// Empirical covariance of the estimates over the trials.
fn empirical(estimates: &[Vec3], truth: Vec3) -> Mat3 {
    let mut c = ZERO3;
    for e in estimates {
        let d = [e[0] - truth[0], e[1] - truth[1], e[2] - truth[2]];
        crate::linalg::add_outer(&mut c, d, 1.0 / estimates.len() as f64);
    }
    c
}

fn assert_within(pred: &Mat3, emp: &Mat3, tol: f64, what: &str) {
    for i in 0..3 {
        let r = pred[i][i] / emp[i][i];
        assert!(
            (1.0 - tol..=1.0 + tol).contains(&r),
            "{what}: axis {i}: predicted {:.3e}, empirical {:.3e} (ratio {r:.3})",
            pred[i][i],
            emp[i][i]
        );
    }
}

#[test]
fn lsq_covariance_matches_the_spread_under_quantisation_noise() {
    // Quantisation: an error uniform over one Doppler bin.
    let dirs = directions(4);
    let truth = [0.1, 1.2, 0.05];
    let mut est = VelocityEstimator::new(config(Mode::LeastSquares)).unwrap();
    let w = est.config().v_resolution;
    let mut noise = Noise(SplitMix64::new(11));
    let mut predicted = ZERO3;
    let mut estimates = Vec::new();
    let trials = 800;
    for t in 0..trials {
        let m: Vec<Measurement> = statics(&dirs, truth)
            .into_iter()
            .map(|mut x| {
                x.range_rate += (noise.uniform() - 0.5) * w;
                x
            })
            .collect();
        let v = est.estimate(&m, t);
        assert_eq!(v.quality, VelocityQuality::Good);
        predicted = v.covariance;
        estimates.push(v.velocity);
    }
    assert_within(&predicted, &empirical(&estimates, truth), 0.2, "lsq");
    // The thesis' printed eq. 6.3 is n times that.
    let mut thesis = VelocityEstimator::new(EstimatorConfig {
        lsq_covariance: LsqCovariance::Thesis,
        ..config(Mode::LeastSquares)
    })
    .unwrap();
    let v = thesis.estimate(&statics(&dirs, truth), 0);
    let ratio = v.covariance[1][1] / predicted[1][1];
    assert!((ratio - dirs.len() as f64).abs() < 1e-6 * ratio);
}

#[test]
fn robust_covariance_matches_the_spread_under_gaussian_noise() {
    let dirs = directions(4);
    let truth = [-0.2, 1.1, 0.0];
    let sigma = 0.03;
    let mut est = VelocityEstimator::new(config(Mode::Robust)).unwrap();
    let mut noise = Noise(SplitMix64::new(5));
    let mut mean_pred = ZERO3;
    let mut estimates = Vec::new();
    let trials = 400;
    for t in 0..trials {
        let m: Vec<Measurement> = statics(&dirs, truth)
            .into_iter()
            .map(|mut x| {
                x.range_rate += sigma * noise.gaussian();
                x
            })
            .collect();
        let v = est.estimate(&m, t);
        assert_eq!(v.quality, VelocityQuality::Good);
        for (i, row) in mean_pred.iter_mut().enumerate() {
            row[i] += v.covariance[i][i] / trials as f64;
        }
        estimates.push(v.velocity);
    }
    assert_within(&mean_pred, &empirical(&estimates, truth), 0.2, "robust");
}

#[test]
fn ransac_rejects_a_moving_object_that_least_squares_does_not() {
    let (az, el) = tables();
    let truth = [0.1, 1.2, 0.0];
    // A person walking across the view fills azimuth columns 50..80 of
    // every row (a quarter of the pixels), moving at (-0.6, -0.4, 0).
    let person = [-0.6, -0.4, 0.0];
    let mut m = Vec::new();
    let mut movers = 0;
    for &el in &el {
        for (a, &az) in az.iter().enumerate() {
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            if (50..80).contains(&a) {
                // Doppler = -u . (v_sensor - v_object).
                let rel = [truth[0] - person[0], truth[1] - person[1], 0.0];
                m.push(Measurement::of_static_target(d, rel));
                movers += 1;
            } else {
                m.push(Measurement::of_static_target(d, truth));
            }
        }
    }
    let lsq = VelocityEstimator::new(config(Mode::LeastSquares))
        .unwrap()
        .estimate(&m, 0);
    let rob = VelocityEstimator::new(config(Mode::Robust))
        .unwrap()
        .estimate(&m, 0);
    assert!(
        error(&lsq, truth) > 0.2,
        "lsq is pulled off: {:?}",
        lsq.velocity
    );
    assert!(error(&rob, truth) < 1e-6, "robust: {:?}", rob.velocity);
    assert_eq!(rob.inliers as usize, m.len() - movers);
}

#[test]
fn degenerate_input_is_flagged_never_nan() {
    let truth = [0.0, 1.2, 0.0];
    // Points on one straight line in space (x = 2, z = 0.3): their
    // directions span a plane, the velocity along its normal is unobservable.
    let line: Vec<Vec3> = (0..50)
        .map(|i| [2.0, -2.0 + 0.08 * i as f64, 0.3])
        .collect();
    let one_direction = vec![[1.0, 0.2, 0.1]; 30];
    let few = directions(1)[..5].to_vec();
    for mode in [Mode::LeastSquares, Mode::Robust] {
        let mut est = VelocityEstimator::new(config(mode)).unwrap();
        for (dirs, want) in [
            (&line, VelocityQuality::Degenerate),
            (&one_direction, VelocityQuality::Degenerate),
            (&few, VelocityQuality::TooFewPoints),
            (&Vec::new(), VelocityQuality::TooFewPoints),
        ] {
            let v = est.estimate(&statics(dirs, truth), 0);
            assert_eq!(v.quality, want, "{mode:?}, {} points", dirs.len());
            assert!(all_finite(&v), "{v:?}");
            assert_eq!(v.velocity, [0.0; 3]);
            assert_eq!(v.covariance[0][0], UNKNOWN_VARIANCE);
        }
        // NaN Doppler values do not leak into the estimate.
        let mut m = statics(&directions(8), truth);
        m[3].range_rate = f64::NAN;
        let v = est.estimate(&m, 0);
        assert!(all_finite(&v), "{mode:?}: {v:?}");
    }
}

#[test]
fn a_standing_sensor_is_detected_by_the_zero_velocity_test() {
    let dirs = directions(4);
    let mut m = statics(&dirs, [0.0; 3]);
    // A few noisy pixels (under a quarter) do not hide that it stands still.
    for x in m.iter_mut().step_by(7) {
        x.range_rate = 0.4;
    }
    let v = VelocityEstimator::new(config(Mode::Robust))
        .unwrap()
        .estimate(&m, 0);
    assert_eq!(v.quality, VelocityQuality::ZeroVelocity);
    assert_eq!(v.velocity, [0.0; 3]);
    assert!(all_finite(&v) && v.covariance[0][0] > 0.0);
}

#[test]
fn estimates_are_reproducible_for_a_seed() {
    let mut m = statics(&directions(2), [0.3, 0.9, 0.1]);
    let mut noise = Noise(SplitMix64::new(2));
    for x in &mut m {
        x.range_rate += 0.05 * noise.gaussian();
        if noise.uniform() < 0.3 {
            x.range_rate += 1.0;
        }
    }
    let mut est = VelocityEstimator::new(config(Mode::Robust)).unwrap();
    let a = est.estimate(&m, 42);
    assert_eq!(a, est.estimate(&m, 42));
    assert_eq!(a.quality, VelocityQuality::Good);
    assert!(error(&a, [0.3, 0.9, 0.1]) < 0.05, "{a:?}");
}

#[test]
fn bad_configurations_are_refused() {
    let bad = |f: fn(&mut EstimatorConfig)| {
        let mut c = EstimatorConfig::default();
        f(&mut c);
        VelocityEstimator::new(c).unwrap_err()
    };
    assert!(matches!(
        bad(|c| c.inlier_threshold = 0.0),
        ConfigError::NotPositive {
            name: "inlier_threshold",
            ..
        }
    ));
    assert!(matches!(
        bad(|c| c.v_resolution = f64::NAN),
        ConfigError::NotPositive { .. }
    ));
    assert_eq!(bad(|c| c.min_points = 3), ConfigError::TooFewMinPoints(3));
    assert_eq!(bad(|c| c.iterations = 0), ConfigError::NoIterations);
    assert!("ransac".parse::<Mode>().is_err());
    assert_eq!("lsq".parse::<Mode>(), Ok(Mode::LeastSquares));
}
