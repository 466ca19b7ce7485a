//! The edge agent's per-frame logic, without transport: windows of interest from the fleet's
//! predictions (§3.1: projected beacon ± k·σ, grown ×2 on each miss up to the whole frame, a
//! miss being a frame that should hold the beacon and does not),
//! whole-frame scans at start and every N frames to find newcomers, detection, and the
//! observation to publish.
//!
//! Times are capture stamps (ns) of the frames; predictions carry the stamp they are for.

use std::collections::BTreeMap;

use schemas::beacon::{BeaconDesign, BeaconRegistry};
use schemas::camera::Camera;
use schemas::messages::{Observation, PixelWindow, Prediction, Scan};

use crate::detect::{
    DetectConfig, DetectError, DetectionResult, FrameView, PosePrediction, Sample, detect_beacons,
    predicted_in_frame, window_of_interest,
};

/// Windows span the predicted beacon ± this many standard deviations (3σ holds 99.7 % of a
/// Gaussian per axis).
pub const WINDOW_K_SIGMA: f64 = 3.0;
/// A whole-frame scan this often finds robots nobody predicted yet (once a second at 30 Hz).
pub const DEFAULT_FULL_SCAN_EVERY: u64 = 30;
/// A prediction further than this from the frame's capture time is not used (3 frames at 30 Hz).
pub const PREDICTION_MAX_AGE_NS: u64 = 100_000_000;

/// A design the edge cannot use: with it the registry would tell robots apart no more.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("beacon design of robot {robot} not used: {reason}")]
pub struct DesignRefused {
    pub robot: String,
    pub reason: String,
}

/// A predicted robot's window in one frame, and whether the frame should hold its beacon.
#[derive(Debug, Clone)]
struct Look {
    robot: String,
    window: PixelWindow,
    expected: bool,
}

/// The edge's state between frames.
#[derive(Debug, Clone)]
pub struct EdgeCore {
    camera: Camera,
    registry: BeaconRegistry,
    config: DetectConfig,
    predictions: BTreeMap<String, Prediction>,
    misses: BTreeMap<String, u32>,
    frames: u64,
    full_scan_every: u64,
}

impl EdgeCore {
    pub fn new(camera: Camera, registry: BeaconRegistry, config: DetectConfig) -> Self {
        EdgeCore {
            camera,
            registry,
            config,
            predictions: BTreeMap::new(),
            misses: BTreeMap::new(),
            frames: 0,
            full_scan_every: DEFAULT_FULL_SCAN_EVERY,
        }
    }

    pub fn with_full_scan_every(mut self, n: u64) -> Self {
        self.full_scan_every = n.max(1);
        self
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn registry(&self) -> &BeaconRegistry {
        &self.registry
    }

    /// Learn (or update) a robot's design. A design that would make the registry ambiguous is
    /// refused with the reason.
    pub fn add_design(&mut self, design: BeaconDesign) -> Result<(), DesignRefused> {
        let robot = design.robot.clone();
        let mut next = self.registry.clone();
        next.designs.retain(|d| d.robot != design.robot);
        next.designs.push(design);
        next.validate()
            .map_err(|reason| DesignRefused { robot, reason })?;
        self.registry = next;
        Ok(())
    }

    /// Take the fleet's prediction of a robot for an upcoming capture.
    pub fn on_prediction(&mut self, p: Prediction) {
        self.predictions.insert(p.robot.clone(), p);
    }

    /// The windows for a frame captured at `stamp_ns`; `None` means scan the whole frame.
    pub fn windows_for(&self, stamp_ns: u64) -> Option<Vec<PixelWindow>> {
        self.looks_for(stamp_ns)
            .map(|looks| looks.into_iter().map(|l| l.window).collect())
    }

    /// Each predicted robot's window for a frame captured at `stamp_ns`; `None` means scan the
    /// whole frame.
    fn looks_for(&self, stamp_ns: u64) -> Option<Vec<Look>> {
        // A camera without extrinsics cannot project a prediction (the fleet is placing it
        // from the robots it sees): every frame is scanned whole.
        if self.frames.is_multiple_of(self.full_scan_every)
            || self.camera.camera_from_world.is_none()
        {
            return None;
        }
        let mut looks = Vec::new();
        for (robot, p) in &self.predictions {
            if p.estimate.stamp_ns.abs_diff(stamp_ns) > PREDICTION_MAX_AGE_NS {
                continue;
            }
            let Some(design) = self.registry.get(robot) else {
                continue;
            };
            let misses = self.misses.get(robot).copied().unwrap_or(0);
            let pred = PosePrediction::from_message(p);
            match window_of_interest(&self.camera, design, &pred, WINDOW_K_SIGMA, misses) {
                Ok(Some(window)) => looks.push(Look {
                    robot: robot.clone(),
                    window,
                    expected: predicted_in_frame(&self.camera, design, &pred),
                }),
                Ok(None) => {}
                Err(e) => tracing::debug!(robot, "no window: {e}"),
            }
        }
        Some(looks)
    }

    /// Take an observation made without a frame (the projected camera's) as a frame's: the frame
    /// is counted, the observation numbered `seq`, and each robot it names found.
    pub fn observed(&mut self, mut obs: Observation, seq: u64) -> Observation {
        self.frames += 1;
        for b in &obs.beacons {
            if let Some(r) = &b.robot {
                self.misses.insert(r.clone(), 0);
            }
        }
        obs.seq = seq;
        obs
    }

    /// Detect in one frame and build its observation.
    pub fn process<T: Sample>(
        &mut self,
        frame: &FrameView<'_, T>,
        seq: u64,
        stamp_ns: u64,
    ) -> Result<Observation, DetectError> {
        let looks = self.looks_for(stamp_ns);
        self.frames += 1;
        let result = match &looks {
            // No robot is predicted in view: nothing to look at until the next full scan.
            Some(l) if l.is_empty() => DetectionResult {
                beacons: vec![],
                blobs: vec![],
                scan: Scan::Windows(vec![]),
            },
            Some(l) => {
                let windows: Vec<PixelWindow> = l.iter().map(|l| l.window).collect();
                detect_beacons(
                    frame,
                    &self.registry,
                    Some(&self.camera),
                    &windows,
                    &self.config,
                )?
            }
            None => detect_beacons(frame, &self.registry, Some(&self.camera), &[], &self.config)?,
        };
        // A miss grows the window of a robot the frame should hold; a find resets it, and so
        // does a robot predicted outside the frame or with no window in it.
        if let Some(looks) = &looks {
            let mut misses = BTreeMap::new();
            for look in looks {
                let found = result
                    .beacons
                    .iter()
                    .any(|b| b.robot.as_deref() == Some(look.robot.as_str()));
                let m = self.misses.get(&look.robot).copied().unwrap_or(0);
                if look.expected && !found {
                    misses.insert(look.robot.clone(), m.saturating_add(1));
                }
            }
            self.misses = misses;
        } else {
            for b in &result.beacons {
                if let Some(r) = &b.robot {
                    self.misses.insert(r.clone(), 0);
                }
            }
        }
        Ok(result.to_observation(
            &self.camera.name,
            seq,
            stamp_ns,
            frame.width(),
            frame.height(),
        ))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::calib::fixtures::lab_camera;
    use schemas::messages::{BeaconObservation, ElementCentroid, PixelCov};

    fn seen(robot: &str) -> Observation {
        let c = ElementCentroid {
            u_px: 10.0,
            v_px: 20.0,
            cov: PixelCov {
                uu: 0.01,
                uv: 0.0,
                vv: 0.01,
            },
        };
        Observation {
            camera: "lab".into(),
            seq: 0,
            stamp_ns: 7,
            image_width_px: 768,
            image_height_px: 576,
            scan: Scan::FullFrame,
            beacons: vec![BeaconObservation {
                robot: Some(robot.into()),
                elements: [c; 4],
                score: 1.0,
            }],
            blobs: vec![],
        }
    }

    #[test]
    fn an_observation_without_a_frame_is_numbered_counted_and_finds_its_robot() {
        let mut core = EdgeCore::new(
            lab_camera(),
            BeaconRegistry::default(),
            DetectConfig::default(),
        );
        core.misses.insert("r1".into(), 4);
        core.misses.insert("r2".into(), 2);
        let obs = core.observed(seen("r1"), 9);
        assert_eq!((obs.seq, obs.stamp_ns), (9, 7));
        assert_eq!(core.frames, 1);
        assert_eq!(core.misses.get("r1"), Some(&0));
        assert_eq!(core.misses.get("r2"), Some(&2));
    }
}
