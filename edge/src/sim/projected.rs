//! The projected camera (`lps edge --source projected`): what a camera's detector would report,
//! made without rendering. Each robot's four beacon discs are projected from the truth through
//! the camera model (pose, intrinsics, distortion), each centroid is moved by the detector's
//! noise and carries that noise as its covariance, and the beacon is tagged with its robot.
//! A frame costs microseconds instead of milliseconds, so that fleets of fifty robots and
//! sixteen cameras fit on a small machine for scale measurements.
//!
//! What it leaves out, and what a scale figure made with it therefore does not contain: the
//! detector's own cost, blobs that belong to no beacon, missed and merged discs, look-alike T's.
//!
//! **Noise model.** A disc `d` px across gets an isotropic centroid standard deviation
//! `σ = NOISE_PX_AT_1PX / d` (clamped to [`MIN_SIGMA_PX`, `MAX_SIGMA_PX`]): the rendered
//! detector's spread on the simulated sensor is 0.05–0.07 px for discs 2.5–3 px across (the
//! localization benchmark's far poses), and a centroid's error falls as the disc grows.
//! A beacon is reported when all four discs are seen (range, line of sight, field of view,
//! [`MARGIN_PX`] inside the image), each at least [`MIN_DIAMETER_PX`] across and every two
//! centres at least [`MIN_GAP`] diameters apart (closer discs merge in a real image).

use std::sync::Arc;

use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use schemas::camera::Camera;
use schemas::messages::{
    BeaconObservation, ElementCentroid, Observation, PixelCov, Scan, SimTruth,
};
use schemas::scenario::camera_sees;

use super::world::{SimWorld, WorldError};

/// σ of a centroid times the disc's diameter, px².
pub const NOISE_PX_AT_1PX: f64 = 0.16;
pub const MIN_SIGMA_PX: f64 = 0.01;
pub const MAX_SIGMA_PX: f64 = 0.3;
/// Smallest disc the detector finds, px across.
pub const MIN_DIAMETER_PX: f64 = 1.5;
/// Closest two disc centres may be, in diameters, and still be told apart.
pub const MIN_GAP: f64 = 1.6;
/// How far inside the image a disc's centre must project, px.
pub const MARGIN_PX: f64 = 3.0;

/// One camera of a scenario, observing by projection.
#[derive(Debug)]
pub struct ProjectedCamera {
    world: Arc<SimWorld>,
    index: usize,
    camera: Camera,
    rng: ChaCha8Rng,
}

impl ProjectedCamera {
    /// Camera `name` of `world`; `seed` makes its noise.
    pub fn new(world: Arc<SimWorld>, name: &str, seed: u64) -> Result<Self, WorldError> {
        let index = world.camera_index(name)?;
        let camera = world
            .scenario()
            .cameras
            .get(index)
            .cloned()
            .ok_or_else(|| WorldError::UnknownCamera(name.to_string()))?;
        Ok(ProjectedCamera {
            world,
            index,
            camera,
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    /// What the camera's detector would report of frame `seq` taken when the robots were at
    /// `truth`, stamped `stamp_ns`.
    pub fn observe(&mut self, seq: u64, stamp_ns: u64, truth: &[SimTruth]) -> Observation {
        // A knocked camera projects through its turned model from the knock on.
        if let Some(now) = self
            .world
            .camera_at(self.index, self.world.trigger_time_ns(seq))
            .map(|c| c.camera())
            && now.camera_from_world != self.camera.camera_from_world
        {
            self.camera = now.clone();
        }
        let mut beacons = Vec::new();
        for t in truth {
            if let Some(b) = self.beacon(t) {
                beacons.push(b);
            }
        }
        Observation {
            camera: self.camera.name.clone(),
            seq,
            stamp_ns,
            image_width_px: self.camera.width,
            image_height_px: self.camera.height,
            scan: Scan::FullFrame,
            beacons,
            blobs: Vec::new(),
        }
    }

    fn beacon(&mut self, truth: &SimTruth) -> Option<BeaconObservation> {
        let scenario = self.world.scenario();
        let spec = scenario.robot(&truth.robot)?;
        let pose = self.camera.pose().ok()?;
        let (s, c) = truth.pose.yaw_rad.sin_cos();
        let diameter_m = spec.beacon.element_diameter_m;
        let mut seen = [(0.0, 0.0, 0.0); 4];
        for (slot, e) in seen.iter_mut().zip(spec.beacon.elements.iter()) {
            let p = Point3::new(
                truth.pose.x_m + c * e.x - s * e.y,
                truth.pose.y_m + s * e.x + c * e.y,
                e.z,
            );
            if !camera_sees(
                &self.camera,
                &scenario.map,
                &p,
                scenario.sim.max_range_m,
                MARGIN_PX,
            ) {
                return None;
            }
            let q = pose * p;
            let px = self.camera.project(&p).ok()?;
            let d = self.camera.intrinsics.fx * diameter_m / q.z;
            if d < MIN_DIAMETER_PX {
                return None;
            }
            *slot = (px.x, px.y, d);
        }
        for i in 0..4 {
            for j in i + 1..4 {
                let (a, b) = (seen[i], seen[j]);
                if (a.0 - b.0).hypot(a.1 - b.1) < MIN_GAP * a.2.max(b.2) {
                    return None;
                }
            }
        }
        let elements = seen.map(|(u, v, d)| {
            let sigma = (NOISE_PX_AT_1PX / d).clamp(MIN_SIGMA_PX, MAX_SIGMA_PX);
            // σ is finite and positive here (clamped), so the distribution exists.
            let (du, dv) = match Normal::new(0.0, sigma) {
                Ok(n) => (n.sample(&mut self.rng), n.sample(&mut self.rng)),
                Err(_) => (0.0, 0.0),
            };
            ElementCentroid {
                u_px: u + du,
                v_px: v + dv,
                cov: PixelCov::isotropic(sigma),
            }
        });
        Some(BeaconObservation {
            robot: Some(truth.robot.clone()),
            elements,
            score: 1.0,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use schemas::geometry::Pose2;

    fn test2() -> Arc<SimWorld> {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../deploy/scenarios/paper-test2.toml"
        );
        let sc = schemas::scenario::Scenario::load(std::path::Path::new(path)).unwrap();
        Arc::new(SimWorld::new(&sc).unwrap())
    }

    fn at(x: f64, y: f64) -> SimTruth {
        SimTruth {
            robot: "r1".into(),
            stamp_ns: 0,
            pose: Pose2 {
                x_m: x,
                y_m: y,
                yaw_rad: 0.3,
            },
            v_left_mps: 0.0,
            v_right_mps: 0.0,
        }
    }

    #[test]
    fn a_seen_beacon_projects_where_the_camera_model_puts_it_with_its_noise() {
        let world = test2();
        let mut cam = ProjectedCamera::new(world.clone(), "C1", 1).unwrap();
        let truth = at(1.0, -0.5);
        let obs = cam.observe(7, 123, std::slice::from_ref(&truth));
        assert_eq!((obs.camera.as_str(), obs.seq, obs.stamp_ns), ("C1", 7, 123));
        assert_eq!(obs.beacons.len(), 1);
        let b = &obs.beacons[0];
        assert_eq!(b.robot.as_deref(), Some("r1"));
        let camera = &world.scenario().cameras[0];
        let spec = world.scenario().robot("r1").unwrap();
        let (s, c) = truth.pose.yaw_rad.sin_cos();
        for (e, m) in spec.beacon.elements.iter().zip(&b.elements) {
            let p = Point3::new(1.0 + c * e.x - s * e.y, -0.5 + s * e.x + c * e.y, e.z);
            let px = camera.project(&p).unwrap();
            let sigma = m.cov.uu.sqrt();
            assert!((MIN_SIGMA_PX..=MAX_SIGMA_PX).contains(&sigma));
            // Within 5 σ of the model's pixel.
            assert!(
                (m.u_px - px.x).hypot(m.v_px - px.y) < 5.0 * sigma,
                "{m:?} vs {px}"
            );
        }
        // The noise is the covariance's: over many frames the spread matches it.
        let mut du = Vec::new();
        for k in 0..2000 {
            let o = cam.observe(k, k, std::slice::from_ref(&truth));
            du.push(o.beacons[0].elements[2].u_px);
        }
        let mean = du.iter().sum::<f64>() / du.len() as f64;
        let sd = (du.iter().map(|u| (u - mean).powi(2)).sum::<f64>() / du.len() as f64).sqrt();
        let want = b.elements[2].cov.uu.sqrt();
        assert!((sd / want - 1.0).abs() < 0.1, "spread {sd} px, σ {want} px");
    }

    #[test]
    fn a_robot_out_of_sight_is_not_reported() {
        let world = test2();
        // C3 looks down the corridor: a robot in the room is behind it.
        let mut cam = ProjectedCamera::new(world, "C3", 1).unwrap();
        assert!(cam.observe(0, 0, &[at(0.0, 0.0)]).beacons.is_empty());
        // An unknown robot has no beacon to project.
        let mut t = at(10.0, -1.5);
        t.robot = "nobody".into();
        assert!(cam.observe(0, 0, &[t]).beacons.is_empty());
        assert_eq!(cam.observe(0, 0, &[at(10.0, -1.5)]).beacons.len(), 1);
    }
}
