//! Cameras the fleet places and watches while it runs (`fleet::placement` in the estimator):
//! a camera added with intrinsics only is placed from the robots the other cameras see and then
//! fused; a camera knocked by 0.3° is flagged `moved`, left out of the fusion and placed again.
//! Synthetic observations: a ring of four cameras, two robots driving circles, 25 frames/s.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;

use common::selfcal_scene::camera_ring;
use common::synthetic::observation;
use fleet::estimator::{Estimator, EstimatorConfig, Now};
use fleet::selfcal::bundle::rotation_angle_rad;
use nalgebra::{Point3, Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use schemas::beacon::{BeaconDesign, t_design};
use schemas::camera::Camera;
use schemas::messages::{CameraPlacement, CameraStatus, Odometry};

const PERIOD_NS: u64 = 40_000_000;
const START_NS: u64 = 1_000_000_000;
const SIGMA_PX: f64 = 0.05;
const WHEEL_BASE_M: f64 = 0.35;

fn designs() -> Vec<BeaconDesign> {
    vec![
        t_design("r1", 0.10, 0.06, 0.30),
        t_design("r2", 0.13, 0.085, 0.30),
    ]
}

/// The robots at frame `k`: circles of 0.9 m about two centres at 0.3 m/s.
fn poses(k: u64) -> [[f64; 3]; 2] {
    let t = k as f64 * PERIOD_NS as f64 * 1e-9;
    let w = 0.3 / 0.9;
    let at = |cx: f64, cy: f64, phase: f64| {
        let a = w * t + phase;
        [
            cx + 0.9 * a.cos(),
            cy + 0.9 * a.sin(),
            a + std::f64::consts::FRAC_PI_2,
        ]
    };
    [at(-0.6, 0.3, 0.0), at(0.7, -0.4, 2.0)]
}

struct Run {
    estimator: Estimator,
    /// The cameras as they are (what renders the observations).
    truth: Vec<Camera>,
    designs: Vec<BeaconDesign>,
    rng: ChaCha8Rng,
    k: u64,
}

impl Run {
    /// The ring, `given` cameras' files with their true pose and the others with intrinsics
    /// only.
    fn new(given: &[bool]) -> Run {
        let truth = camera_ring(4, 4.5, 2.6);
        let mut estimator = Estimator::new(EstimatorConfig {
            frame_period_ns: PERIOD_NS,
            ..EstimatorConfig::default()
        });
        for (c, g) in truth.iter().zip(given) {
            let mut file = c.clone();
            if !g {
                file.camera_from_world = None;
            }
            estimator.add_camera(file).unwrap();
        }
        let designs = designs();
        for d in &designs {
            estimator.add_robot(d.clone(), WHEEL_BASE_M).unwrap();
        }
        Run {
            estimator,
            truth,
            designs,
            rng: ChaCha8Rng::seed_from_u64(5),
            k: 0,
        }
    }

    /// One frame from every camera; `unnamed`: the cameras whose edge cannot name robots.
    fn frame(&mut self, unnamed: &[&str]) {
        let stamp = START_NS + self.k * PERIOD_NS;
        // Each robot's wheels on its circle: v ∓ ω·b/2, travelled since the start.
        let t = self.k as f64 * PERIOD_NS as f64 * 1e-9;
        for d in &self.designs {
            let (v, w, half_base) = (0.3, 0.3 / 0.9, WHEEL_BASE_M / 2.0);
            let odo = Odometry {
                robot: d.robot.clone(),
                seq: self.k + 1,
                stamp_ns: stamp,
                left_m: (v - w * half_base) * t,
                right_m: (v + w * half_base) * t,
            };
            self.estimator.on_odometry(&odo, stamp + 1_000_000).unwrap();
        }
        let p = poses(self.k);
        let robots: Vec<(&BeaconDesign, [f64; 3])> = self.designs.iter().zip(p).collect();
        for c in &self.truth {
            let mut obs = observation(c, stamp, &robots, SIGMA_PX, &mut self.rng);
            if unnamed.contains(&c.name.as_str()) {
                for b in &mut obs.beacons {
                    b.robot = None;
                }
            }
            let now = Now {
                clock_ns: stamp + 2_000_000,
                wall_ns: stamp + 2_000_000,
            };
            self.estimator.on_observation(obs, now);
        }
        self.estimator.poll(Now {
            clock_ns: stamp + 20_000_000,
            wall_ns: stamp + 20_000_000,
        });
        self.k += 1;
    }

    fn status(&self, camera: &str) -> CameraStatus {
        let stamp = START_NS + self.k * PERIOD_NS;
        self.estimator
            .fleet_state(
                Now {
                    clock_ns: stamp,
                    wall_ns: stamp,
                },
                &BTreeMap::new(),
            )
            .cameras
            .into_iter()
            .find(|c| c.camera == camera)
            .unwrap()
    }

    fn seconds(&self) -> f64 {
        self.k as f64 * PERIOD_NS as f64 * 1e-9
    }

    /// Frames until `camera`'s placement is `want`, at most `limit_s` of them; the time taken.
    fn until(
        &mut self,
        camera: &str,
        want: CameraPlacement,
        limit_s: f64,
        unnamed: &[&str],
    ) -> f64 {
        let from = self.seconds();
        while self.status(camera).placement != want {
            assert!(
                self.seconds() - from < limit_s,
                "{camera} not {want:?} after {limit_s} s: {:?}",
                self.status(camera)
            );
            self.frame(unnamed);
        }
        self.seconds() - from
    }

    fn robots_fused_by(&self, camera: &str) -> bool {
        let stamp = START_NS + self.k * PERIOD_NS;
        ["r1", "r2"].iter().any(|r| {
            self.estimator
                .robot_state(r, stamp)
                .is_some_and(|s| s.cameras.iter().any(|c| c == camera))
        })
    }
}

/// The centre (m) and rotation (degrees) error of a camera's centre in the state against
/// `truth`.
fn centre_error_m(s: &CameraStatus, truth: &Camera) -> f64 {
    let c = s.centre_m.unwrap();
    (Point3::from(c) - truth.centre_in_world().unwrap()).norm()
}

#[test]
fn a_camera_added_with_intrinsics_only_is_placed_from_the_robots_and_then_fused() {
    let mut run = Run::new(&[true, true, true, false]);
    run.frame(&["c4"]);
    assert_eq!(run.status("c4").placement, CameraPlacement::Placing);
    assert!(!run.robots_fused_by("c4"));
    let took = run.until("c4", CameraPlacement::Placed, 30.0, &["c4"]);
    let s = run.status("c4");
    let e = centre_error_m(&s, &run.truth[3]);
    eprintln!(
        "c4 placed after {took:.2} s of frames: centre {:.3} mm off, σ {:?} m, rotation σ {:?}°",
        e * 1e3,
        s.centre_std_m,
        s.rotation_std_deg
    );
    assert!(e < 1e-3, "c4's centre {:.3} mm off", e * 1e3);
    for _ in 0..5 {
        run.frame(&["c4"]);
    }
    // Named by the fleet, not by the edge: fused with the others from now on.
    assert!(
        run.robots_fused_by("c4"),
        "c4's views are fused once placed"
    );
}

/// Two cameras alone on the robots: when one is knocked both see the same residual (each is
/// measured against the other), and only one may be taken out, or no fused camera is left to
/// place it again by.
#[test]
fn of_two_cameras_sharing_the_robots_only_one_is_flagged_moved() {
    let mut run = Run::new(&[true, true]);
    for _ in 0..125 {
        run.frame(&[]);
    }
    run.truth[1] = run.truth[1].moved(
        &Vector3::zeros(),
        &Rotation3::new(Vector3::new(0.4, 0.2, 1.0).normalize() * 0.3f64.to_radians()),
    );
    let flagged = run.until("c2", CameraPlacement::Moved, 10.0, &[]);
    eprintln!("c2 of two knocked by 0.3°: moved after {flagged:.2} s");
    for _ in 0..100 {
        run.frame(&[]);
        assert_eq!(
            run.status("c1").placement,
            CameraPlacement::Given,
            "c1 taken out with the knocked c2"
        );
    }
}

#[test]
fn a_camera_knocked_by_a_third_of_a_degree_is_flagged_moved_and_placed_again() {
    let mut run = Run::new(&[true; 4]);
    for _ in 0..125 {
        run.frame(&[]);
    }
    let before = run.status("c2");
    assert_eq!(before.placement, CameraPlacement::Given);
    let quiet = before.residual_px.unwrap();
    assert!(quiet < 0.3, "a camera in place shows {quiet} px");
    // Knocked: turned by 0.3° about a tilted axis; the fleet still has the old pose.
    run.truth[1] = run.truth[1].moved(
        &Vector3::zeros(),
        &Rotation3::new(Vector3::new(0.4, 0.2, 1.0).normalize() * 0.3f64.to_radians()),
    );
    let flagged = run.until("c2", CameraPlacement::Moved, 10.0, &[]);
    let moved = run.status("c2");
    eprintln!(
        "c2 knocked by 0.3°: moved after {flagged:.2} s (residual {:?} px, {quiet:.3} px before)",
        moved.residual_px
    );
    for _ in 0..25 {
        run.frame(&[]);
    }
    let stamp = START_NS + run.k * PERIOD_NS;
    assert!(
        !run.robots_fused_by("c2"),
        "a moved camera is not fused: {:?}",
        ["r1", "r2"].map(|r| run
            .estimator
            .robot_state(r, stamp)
            .map(|s| (s.cameras, s.mode, s.counters)))
    );
    let placed = run.until("c2", CameraPlacement::Placed, 30.0, &[]);
    let s = run.status("c2");
    let e = centre_error_m(&s, &run.truth[1]);
    let used = run
        .estimator
        .camera("c2")
        .unwrap()
        .camera_from_world
        .unwrap();
    let est = rotation_angle_rad(
        &(used.rotation * run.truth[1].camera_from_world.unwrap().rotation.inverse()),
    )
    .to_degrees();
    eprintln!(
        "c2 placed again after {placed:.2} s: centre {:.3} mm off, rotation {est:.4}° off",
        e * 1e3
    );
    assert!(
        e < 1e-3 && est < 0.01,
        "c2 {:.3} mm, {est:.4}° off",
        e * 1e3
    );
    for _ in 0..5 {
        run.frame(&[]);
    }
    assert!(run.robots_fused_by("c2"));
}
