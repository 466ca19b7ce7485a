//! Behaviour of the per-robot EKF (`fleet::ekf`) on simulated differential-drive motion: the
//! simulator here draws wheel noise from the same model the filter assumes, so the filter's
//! covariance must match its actual errors (NEES test).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::PI;

use fleet::ekf::{
    EkfConfig, EkfError, EkfEstimate, OdometryReading, OdometryStatus, RobotEkf, VisionPose,
    VisionStatus,
};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use schemas::geometry::wrap_angle;
use schemas::messages::LocalizationMode;

const WHEEL_BASE_M: f64 = 0.3;
const ODOM_PERIOD_NS: u64 = 10_000_000; // 100 Hz
const VISION_EVERY: u64 = 10; // 10 Hz
const VISION_SIGMA_M: f64 = 0.002;
const VISION_SIGMA_YAW: f64 = 0.01;

fn config() -> EkfConfig {
    let mut c = EkfConfig::new(WHEEL_BASE_M);
    // The simulator below draws only wheel noise: the extra yaw terms would make the filter
    // pessimistic.
    c.turn_variance_per_rad = 0.0;
    c.drift_variance_per_m = 0.0;
    c
}

fn vision_cov() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(
        VISION_SIGMA_M.powi(2),
        VISION_SIGMA_M.powi(2),
        VISION_SIGMA_YAW.powi(2),
    ))
}

/// Truth and sensors of a differential drive following wheel speeds that vary over time.
struct Sim {
    rng: ChaCha8Rng,
    truth: Vector3<f64>,
    /// Cumulative measured wheel distances.
    odo_l: f64,
    odo_r: f64,
    step: u64,
    wheel_var_per_m: f64,
}

impl Sim {
    fn new(seed: u64, start: Vector3<f64>) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            truth: start,
            odo_l: 0.0,
            odo_r: 0.0,
            step: 0,
            wheel_var_per_m: fleet::ekf::DEFAULT_WHEEL_VARIANCE_PER_M,
        }
    }

    fn stamp_ns(&self) -> u64 {
        self.step * ODOM_PERIOD_NS
    }

    fn wheel_speeds(&self) -> (f64, f64) {
        let t = self.stamp_ns() as f64 * 1e-9;
        let v = 0.3 + 0.1 * (0.3 * t).sin();
        let w = 0.6 * (0.17 * t).sin();
        (v - w * WHEEL_BASE_M / 2.0, v + w * WHEEL_BASE_M / 2.0)
    }

    /// Advances one odometry period; returns the reading.
    fn advance(&mut self) -> OdometryReading {
        let (vl, vr) = self.wheel_speeds();
        let dt = ODOM_PERIOD_NS as f64 * 1e-9;
        let (dl, dr) = (vl * dt, vr * dt);
        // True motion: exact arc.
        let dd = 0.5 * (dl + dr);
        let dth = (dr - dl) / WHEEL_BASE_M;
        let mid = self.truth.z + 0.5 * dth;
        self.truth = Vector3::new(
            self.truth.x + dd * mid.cos(),
            self.truth.y + dd * mid.sin(),
            wrap_angle(self.truth.z + dth),
        );
        // Measured wheels: the filter's error model, σ² = k·|ΔS|.
        let nl = Normal::new(0.0, (self.wheel_var_per_m * dl.abs()).sqrt()).unwrap();
        let nr = Normal::new(0.0, (self.wheel_var_per_m * dr.abs()).sqrt()).unwrap();
        self.odo_l += dl + nl.sample(&mut self.rng);
        self.odo_r += dr + nr.sample(&mut self.rng);
        self.step += 1;
        OdometryReading {
            stamp_ns: self.stamp_ns(),
            left_m: self.odo_l,
            right_m: self.odo_r,
        }
    }

    fn vision(&mut self) -> VisionPose {
        let n = Normal::new(0.0, 1.0).unwrap();
        VisionPose {
            stamp_ns: self.stamp_ns(),
            pose: Vector3::new(
                self.truth.x + VISION_SIGMA_M * n.sample(&mut self.rng),
                self.truth.y + VISION_SIGMA_M * n.sample(&mut self.rng),
                wrap_angle(self.truth.z + VISION_SIGMA_YAW * n.sample(&mut self.rng)),
            ),
            cov: vision_cov(),
        }
    }
}

fn nees(est: &EkfEstimate, truth: &Vector3<f64>) -> f64 {
    let mut e = est.pose - truth;
    e.z = wrap_angle(e.z);
    e.dot(&est.cov.cholesky().unwrap().solve(&e))
}

/// A filter started from the first vision pose, fed `steps` odometry periods with vision every
/// `VISION_EVERY` periods while `vision_on(step)`.
fn run(
    seed: u64,
    steps: u64,
    vision_on: impl Fn(u64) -> bool,
    mut each: impl FnMut(&Sim, &RobotEkf),
) -> (Sim, RobotEkf) {
    let mut sim = Sim::new(seed, Vector3::new(1.0, 2.0, 0.3));
    let mut ekf = RobotEkf::new(config()).unwrap();
    ekf.add_odometry(OdometryReading {
        stamp_ns: 0,
        left_m: 0.0,
        right_m: 0.0,
    })
    .unwrap();
    let first = sim.vision();
    assert_eq!(
        ekf.add_vision(first).unwrap().status,
        VisionStatus::Initialized
    );
    for _ in 0..steps {
        let odo = sim.advance();
        ekf.add_odometry(odo).unwrap();
        if sim.step.is_multiple_of(VISION_EVERY) && vision_on(sim.step) {
            let v = sim.vision();
            ekf.add_vision(v).unwrap();
        }
        each(&sim, &ekf);
    }
    (sim, ekf)
}

#[test]
fn covariance_is_consistent_with_errors_on_simulated_motion() {
    // 40 runs of 20 s, vision off between 8 s and 12 s; NEES sampled every second.
    let runs = 40;
    let mut sum = 0.0;
    let mut n = 0usize;
    let mut max_err_m: f64 = 0.0;
    for seed in 0..runs {
        run(
            seed,
            2000,
            |step| !(800..1200).contains(&step),
            |sim, ekf| {
                if sim.step % 100 == 50 {
                    let est = ekf.estimate().unwrap();
                    sum += nees(&est, &sim.truth);
                    n += 1;
                    if !(800..1250).contains(&sim.step) {
                        let e = (est.pose.xy() - sim.truth.xy()).norm();
                        max_err_m = max_err_m.max(e);
                    }
                }
            },
        );
    }
    let mean = sum / n as f64;
    // 800 samples of χ²(3) (correlated within a run): the mean of a consistent filter is 3;
    // the band is wide enough for the correlation and narrow enough to catch a covariance off
    // by a factor of 1.5.
    assert!(
        (2.2..=3.8).contains(&mean),
        "mean NEES {mean} over {n} samples"
    );
    // With vision every 100 ms the estimate stays within a few vision sigmas.
    assert!(max_err_m < 5.0 * VISION_SIGMA_M, "max error {max_err_m} m");
}

#[test]
fn gating_rejects_an_outlier_and_leaves_the_estimate_unchanged() {
    let (sim, mut ekf) = run(7, 300, |_| true, |_, _| {});
    let before = ekf.estimate().unwrap();
    let mut outlier = VisionPose {
        stamp_ns: sim.stamp_ns(),
        pose: sim.truth,
        cov: vision_cov(),
    };
    outlier.pose.x += 0.25;
    let out = ekf.add_vision(outlier).unwrap();
    assert_eq!(out.status, VisionStatus::Rejected);
    assert!(out.mahalanobis_sq.unwrap() > fleet::ekf::CHI2_3DOF_P999);
    assert_eq!(ekf.estimate().unwrap(), before);
    assert_eq!(ekf.rejected_total(), 1);
    // A good pose right after is accepted.
    let mut good = outlier;
    good.pose = sim.truth;
    assert_eq!(ekf.add_vision(good).unwrap().status, VisionStatus::Accepted);
}

#[test]
fn repeated_rejections_reinitialize_from_vision() {
    let (sim, mut ekf) = run(8, 100, |_| true, |_, _| {});
    let mut moved = VisionPose {
        stamp_ns: sim.stamp_ns(),
        pose: sim.truth + Vector3::new(1.0, 0.0, 0.0),
        cov: vision_cov(),
    };
    let n = ekf.config().reinit_after_rejections;
    for i in 0..n {
        moved.stamp_ns = sim.stamp_ns() + u64::from(i);
        let status = ekf.add_vision(moved).unwrap().status;
        if i + 1 < n {
            assert_eq!(status, VisionStatus::Rejected);
        } else {
            assert_eq!(status, VisionStatus::Reinitialized);
        }
    }
    assert!((ekf.estimate().unwrap().pose - moved.pose).norm() < 1e-12);
}

#[test]
fn late_measurement_gives_the_same_estimate_as_on_time() {
    // One recording: odometry at 100 Hz, vision at 10 Hz captured 3 ms after an encoder read.
    let mut sim = Sim::new(11, Vector3::new(0.0, 0.0, 0.0));
    let zero = OdometryReading {
        stamp_ns: 0,
        left_m: 0.0,
        right_m: 0.0,
    };
    let first = sim.vision();
    let mut odometry = Vec::new();
    let mut vision = Vec::new();
    for _ in 0..600 {
        odometry.push(sim.advance());
        if sim.step % VISION_EVERY == 3 {
            let mut v = sim.vision();
            v.stamp_ns = sim.stamp_ns() + 3_000_000;
            vision.push(v);
        }
    }
    let start = |ekf: &mut RobotEkf| {
        ekf.add_odometry(zero).unwrap();
        ekf.add_vision(first).unwrap();
    };

    // On time: each vision pose as soon as its capture time has passed.
    let mut on_time = RobotEkf::new(config()).unwrap();
    start(&mut on_time);
    let mut next = 0;
    for o in &odometry {
        while next < vision.len() && vision[next].stamp_ns <= o.stamp_ns {
            assert_eq!(on_time.add_vision(vision[next]).unwrap().replayed, 0);
            next += 1;
        }
        on_time.add_odometry(*o).unwrap();
    }
    for v in &vision[next..] {
        on_time.add_vision(*v).unwrap();
    }

    // Late: each vision pose 200 ms after its capture (twenty encoder reads later).
    const DELAY_NS: u64 = 200_000_000;
    let mut late = RobotEkf::new(config()).unwrap();
    start(&mut late);
    let mut next = 0;
    let mut replays = 0;
    for o in &odometry {
        late.add_odometry(*o).unwrap();
        while next < vision.len() && vision[next].stamp_ns + DELAY_NS <= o.stamp_ns {
            let out = late.add_vision(vision[next]).unwrap();
            assert!(out.replayed >= 19, "replayed {}", out.replayed);
            assert_ne!(out.status, VisionStatus::Rejected);
            replays += 1;
            next += 1;
        }
    }
    for v in &vision[next..] {
        late.add_vision(*v).unwrap();
    }
    assert!(replays >= 50, "{replays} late poses");

    let a = on_time.estimate().unwrap();
    let b = late.estimate().unwrap();
    assert_eq!(a.stamp_ns, b.stamp_ns);
    assert!(
        (a.pose - b.pose).abs().max() < 1e-9,
        "{} vs {}",
        a.pose,
        b.pose
    );
    assert!((a.cov - b.cov).abs().max() < 1e-12);
}

#[test]
fn measurement_older_than_the_history_is_refused() {
    let (_, mut ekf) = run(3, 300, |_| true, |_, _| {});
    let old = VisionPose {
        stamp_ns: 0,
        pose: Vector3::new(1.0, 2.0, 0.3),
        cov: vision_cov(),
    };
    match ekf.add_vision(old) {
        Err(EkfError::TooLate { stamp_ns: 0, .. }) => {}
        other => panic!("expected TooLate, got {other:?}"),
    }
    assert!(ekf.history_len() <= 1 + 100 + 10 + 1);
}

#[test]
fn odometry_only_covariance_grows_and_mode_follows_vision() {
    let mut traces = Vec::new();
    let mut modes = Vec::new();
    // Vision only for the first 2 s and after 6 s.
    let (sim, ekf) = run(
        5,
        800,
        |step| !(200..600).contains(&step),
        |sim, ekf| {
            let est = ekf.estimate().unwrap();
            traces.push((sim.step, est.cov[(0, 0)] + est.cov[(1, 1)], est.cov[(2, 2)]));
            modes.push((sim.step, ekf.mode(sim.stamp_ns())));
        },
    );
    // Position and yaw variance never shrink while only odometry comes in, and grow overall.
    let blind: Vec<_> = traces
        .iter()
        .filter(|(s, ..)| (201..600).contains(s))
        .collect();
    for w in blind.windows(2) {
        assert!(
            w[1].1 >= w[0].1 && w[1].2 >= w[0].2,
            "shrank at step {}",
            w[1].0
        );
    }
    let (first, last) = (blind[0], blind[blind.len() - 1]);
    assert!(
        last.1 > 10.0 * first.1,
        "position variance {} → {}",
        first.1,
        last.1
    );
    // Mode: vision, then odometry-only once the timeout has passed, then vision again.
    let mode_at = |step| modes.iter().find(|(s, _)| *s == step).unwrap().1;
    assert_eq!(mode_at(150), LocalizationMode::Vision);
    assert_eq!(mode_at(240), LocalizationMode::Vision); // within the 0.5 s timeout
    assert_eq!(mode_at(260), LocalizationMode::OdometryOnly);
    assert_eq!(mode_at(599), LocalizationMode::OdometryOnly);
    assert_eq!(mode_at(600), LocalizationMode::Vision);
    // Back on vision, the variance is small again and the estimate near the truth.
    let est = ekf.estimate().unwrap();
    assert!(est.cov[(0, 0)] < 4.0 * VISION_SIGMA_M.powi(2));
    assert!((est.pose.xy() - sim.truth.xy()).norm() < 5.0 * VISION_SIGMA_M);
}

#[test]
fn update_across_the_pi_boundary_takes_the_short_way() {
    let mut ekf = RobotEkf::new(config()).unwrap();
    let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 0.01));
    ekf.initialize(&EkfEstimate {
        stamp_ns: 0,
        pose: Vector3::new(0.0, 0.0, PI - 0.02),
        cov,
    })
    .unwrap();
    let out = ekf
        .add_vision(VisionPose {
            stamp_ns: 1,
            pose: Vector3::new(0.0, 0.0, -PI + 0.02),
            cov,
        })
        .unwrap();
    assert_eq!(out.status, VisionStatus::Accepted);
    // The innovation is 0.04 rad, not 2π − 0.04.
    assert!(out.mahalanobis_sq.unwrap() < 1.0);
    let yaw = ekf.estimate().unwrap().pose.z;
    assert!(yaw.abs() > PI - 1e-9, "yaw {yaw} is not on the ±π boundary");
    assert!(yaw > -PI && yaw <= PI);
}

#[test]
fn prediction_follows_the_last_wheel_speeds_and_grows_the_covariance() {
    let (sim, ekf) = run(9, 400, |_| true, |_, _| {});
    let now = ekf.estimate().unwrap();
    let ahead = ekf.predict(now.stamp_ns + 33_000_000).unwrap();
    assert_eq!(ahead.stamp_ns, now.stamp_ns + 33_000_000);
    // Moving at about 0.3 m/s: about 1 cm further along the heading.
    let step = ahead.pose.xy() - now.pose.xy();
    let along = step.dot(&nalgebra::Vector2::new(now.pose.z.cos(), now.pose.z.sin()));
    let (vl, vr) = sim.wheel_speeds();
    assert!(
        (along - 0.5 * (vl + vr) * 0.033).abs() < 1e-3,
        "advanced {along} m"
    );
    assert!(ahead.cov[(0, 0)] + ahead.cov[(1, 1)] > now.cov[(0, 0)] + now.cov[(1, 1)]);
    assert!(matches!(
        ekf.predict(now.stamp_ns - 1),
        Err(EkfError::PredictInPast { .. })
    ));
    let fresh = RobotEkf::new(config()).unwrap();
    assert_eq!(fresh.predict(0), Err(EkfError::Uninitialized));
}

#[test]
fn refuses_a_vision_covariance_that_is_not_positive_definite() {
    let mut ekf = RobotEkf::new(config()).unwrap();
    let mut cov = vision_cov();
    cov[(0, 0)] = -1.0;
    let err = ekf
        .add_vision(VisionPose {
            stamp_ns: 0,
            pose: Vector3::zeros(),
            cov,
        })
        .unwrap_err();
    assert!(err.to_string().contains("vision pose covariance"), "{err}");
    let nan = VisionPose {
        stamp_ns: 0,
        pose: Vector3::new(f64::NAN, 0.0, 0.0),
        cov: vision_cov(),
    };
    assert!(matches!(
        ekf.add_vision(nan),
        Err(EkfError::NotFinite { .. })
    ));
    assert!(EkfConfig::new(0.0).validate().is_err());
}

#[test]
fn odometry_counter_reset_is_a_new_baseline_not_a_jump() {
    let (sim, mut ekf) = run(4, 200, |_| true, |_, _| {});
    let before = ekf.estimate().unwrap();
    let out = ekf
        .add_odometry(OdometryReading {
            stamp_ns: sim.stamp_ns() + ODOM_PERIOD_NS,
            left_m: 0.0,
            right_m: 0.0,
        })
        .unwrap();
    assert_eq!(out.status, OdometryStatus::Rebased);
    assert_eq!(ekf.estimate().unwrap().pose, before.pose);
    let again = ekf
        .add_odometry(OdometryReading {
            stamp_ns: sim.stamp_ns() + ODOM_PERIOD_NS,
            left_m: 0.0,
            right_m: 0.0,
        })
        .unwrap();
    assert_eq!(again.status, OdometryStatus::Duplicate);
}
