//! The fleet's estimator, without any transport: cameras and robots known, the observations of
//! each trigger instant grouped and fused (§4) into vision poses, one EKF per robot fed with
//! odometry and vision (§5), predictions for the edges' windows of interest, and the state
//! replies of docs/DESIGN.md. [`crate::service`] drives it.
//!
//! Times: `stamp_ns` of messages is the physical event's (capture, encoder read). [`Now`] carries
//! two readings, both passed in explicitly: `clock_ns`, the service's clock (host or sim: the
//! clock of the stamps, for latency and modes), and `wall_ns`, a monotonic host clock for what is
//! about message delivery (how long to wait for a camera's report, whether a camera is online),
//! which does not speed up with an accelerated simulation.

use std::borrow::Cow;
use std::collections::BTreeMap;

use nalgebra::Vector3;
use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;
use schemas::messages::{
    FixView, LocalizationMode, MessageCounters, Observation, Odometry, Prediction,
};

mod placing;
mod replies;

pub use replies::add_counters;

use crate::ekf::{EkfConfig, EkfError, OdometryReading, RobotEkf, VisionPose, VisionStatus};
use crate::fusion::{LoggedView, Plan, ViewLog};
use crate::grouping::Grouper;
use crate::localize::{self, BeaconView, Method};
use crate::placement::CameraWatch;
use crate::selfcal;
use crate::stats::LatencyWindow;

/// A camera is online while its last observation arrived at most this long ago (host time; 10
/// frames at 30 Hz).
pub const CAMERA_ONLINE_TIMEOUT_NS: u64 = 333_000_000;

/// The two clocks the estimator is told about (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Now {
    /// The service's clock: the clock of the messages' stamps.
    pub clock_ns: u64,
    /// A monotonic host clock, for delivery timeouts.
    pub wall_ns: u64,
}

/// Settings of the estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorConfig {
    pub method: Method,
    /// The cameras' frame period: predictions are made for the next capture.
    pub frame_period_ns: u64,
    /// Views whose capture stamps agree within this are of one instant ([`crate::fusion`]).
    pub group_tolerance_ns: u64,
    /// How far back a fix borrows another camera's view ([`crate::fusion`]).
    pub fusion_window_ns: u64,
    /// How long the views of one instant wait for a camera being placed (off the estimates'
    /// path: [`crate::placement`]).
    pub group_max_wait_ns: u64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            method: Method::Default,
            frame_period_ns: 33_333_333,
            group_tolerance_ns: crate::fusion::DEFAULT_TOLERANCE_NS,
            fusion_window_ns: crate::fusion::DEFAULT_WINDOW_NS,
            group_max_wait_ns: crate::grouping::DEFAULT_MAX_WAIT_NS,
        }
    }
}

/// Errors the estimator reports to its caller.
#[derive(Debug, thiserror::Error)]
pub enum EstimatorError {
    #[error("robot {robot}: {source}")]
    Robot {
        robot: String,
        #[source]
        source: EkfError,
    },
    #[error("robot {robot} is unknown")]
    UnknownRobot { robot: String },
}

#[derive(Debug)]
struct CameraEntry {
    camera: Camera,
    watch: CameraWatch,
    last_stamp_ns: Option<u64>,
    last_arrival_ns: Option<u64>,
    frames: u64,
    first_arrival_ns: Option<u64>,
    robots: Vec<String>,
}

#[derive(Debug)]
struct Track {
    design: BeaconDesign,
    ekf: RobotEkf,
    latency: LatencyWindow,
    counters: BTreeMap<String, MessageCounters>,
    last_update_ns: Option<u64>,
    /// The robot's recent views and the fixes made of them.
    views: ViewLog,
    /// The views of the latest fix the filter took.
    views_of_fix: Vec<FixView>,
    /// The capture instant of the last prediction published: one per instant, in order.
    predicted_ns: Option<u64>,
}

impl Track {
    /// The cameras whose views made the latest fix, by name.
    fn fixed_by(&self) -> Vec<String> {
        let mut cameras: Vec<String> = self.views_of_fix.iter().map(|v| v.camera.clone()).collect();
        cameras.sort();
        cameras
    }

    fn count(&mut self, what: &str, f: impl FnOnce(&mut MessageCounters)) {
        f(self.counters.entry(what.to_string()).or_default());
    }
}

/// What one observation changed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FixOutcome {
    /// The observation's capture stamp.
    pub stamp_ns: u64,
    /// Robots whose estimate a fix updated (once per fix).
    pub updated: Vec<String>,
    /// The times of the fixes given to the filters, one per entry of `updated`.
    pub fixes: Vec<u64>,
    /// Robots whose vision pose was rejected (shape misfit, gating), with the reason.
    pub rejected: Vec<(String, String)>,
    /// Predictions for the next capture, one per localized robot.
    pub predictions: Vec<Prediction>,
}

/// The fleet's state.
#[derive(Debug)]
pub struct Estimator {
    config: EstimatorConfig,
    cameras: BTreeMap<String, CameraEntry>,
    robots: BTreeMap<String, Track>,
    grouper: Grouper,
    latency: LatencyWindow,
    counters: BTreeMap<String, MessageCounters>,
}

impl Estimator {
    pub fn new(config: EstimatorConfig) -> Self {
        let grouper = Grouper::new(config.group_tolerance_ns, config.group_max_wait_ns);
        Estimator {
            config,
            cameras: BTreeMap::new(),
            robots: BTreeMap::new(),
            grouper,
            latency: LatencyWindow::default(),
            counters: BTreeMap::new(),
        }
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// Add or replace a camera. A camera without extrinsics is placed from the robots it sees
    /// with the fused cameras ([`crate::placement`]) before its views are fused.
    pub fn add_camera(&mut self, camera: Camera) -> Result<(), EstimatorError> {
        let name = camera.name.clone();
        let watch = if camera.camera_from_world.is_some() {
            CameraWatch::given()
        } else {
            tracing::info!(
                camera = name,
                "camera without extrinsics: placing it from the robots"
            );
            CameraWatch::placing()
        };
        self.cameras.insert(
            name,
            CameraEntry {
                camera,
                watch,
                last_stamp_ns: None,
                last_arrival_ns: None,
                frames: 0,
                first_arrival_ns: None,
                robots: vec![],
            },
        );
        Ok(())
    }

    /// A camera as the estimator uses it (its pose placed by the fleet, if it was).
    pub fn camera(&self, name: &str) -> Option<&Camera> {
        self.cameras.get(name).map(|c| &c.camera)
    }

    pub fn has_camera(&self, name: &str) -> bool {
        self.cameras.contains_key(name)
    }

    /// Add a robot with its beacon design and wheel base. Re-adding the same design keeps the
    /// robot's filter; a changed design starts it anew.
    pub fn add_robot(
        &mut self,
        design: BeaconDesign,
        wheel_base_m: f64,
    ) -> Result<(), EstimatorError> {
        let robot = design.robot.clone();
        if let Some(t) = self.robots.get(&robot)
            && t.design == design
            && t.ekf.config().wheel_base_m == wheel_base_m
        {
            return Ok(());
        }
        let ekf = RobotEkf::new(EkfConfig::new(wheel_base_m)).map_err(|source| {
            EstimatorError::Robot {
                robot: robot.clone(),
                source,
            }
        })?;
        self.robots.insert(
            robot,
            Track {
                design,
                ekf,
                latency: LatencyWindow::default(),
                counters: BTreeMap::new(),
                last_update_ns: None,
                views: ViewLog::new(self.config.group_tolerance_ns, self.config.fusion_window_ns),
                views_of_fix: vec![],
                predicted_ns: None,
            },
        );
        Ok(())
    }

    pub fn robot_ids(&self) -> Vec<String> {
        self.robots.keys().cloned().collect()
    }

    pub fn design(&self, robot: &str) -> Option<&BeaconDesign> {
        self.robots.get(robot).map(|t| &t.design)
    }

    /// The robot's current estimate.
    pub fn estimate(&self, robot: &str) -> Option<crate::ekf::EkfEstimate> {
        self.robots.get(robot).and_then(|t| t.ekf.estimate())
    }

    /// The robot's pose `[x, y, θ]` now: the estimate carried forward to `now_ns` at the
    /// wheels' last speeds (the estimate itself if it is newer), for the controller.
    pub fn pose_now(&self, robot: &str, now_ns: u64) -> Option<Vector3<f64>> {
        let t = self.robots.get(robot)?;
        let e = t.ekf.estimate()?;
        if now_ns > e.stamp_ns
            && let Ok(p) = t.ekf.predict(now_ns)
        {
            return Some(p.pose);
        }
        Some(e.pose)
    }

    /// How long since the robot's last accepted odometry or vision update, ns (`None`: never).
    pub fn update_age_ns(&self, robot: &str, now_ns: u64) -> Option<u64> {
        self.robots
            .get(robot)?
            .last_update_ns
            .map(|u| now_ns.saturating_sub(u))
    }

    /// The wheel base the robot's filter uses, metres.
    pub fn wheel_base_m(&self, robot: &str) -> Option<f64> {
        self.robots.get(robot).map(|t| t.ekf.config().wheel_base_m)
    }

    pub fn mode(&self, robot: &str, now_ns: u64) -> Option<LocalizationMode> {
        self.robots.get(robot).map(|t| t.ekf.mode(now_ns))
    }

    fn count(&mut self, what: &str, f: impl FnOnce(&mut MessageCounters)) {
        f(self.counters.entry(what.to_string()).or_default());
    }

    /// Take one camera's observation: each robot's fixes it makes, or makes again with more views
    /// ([`crate::fusion`]), at once. Returns what it changed.
    pub fn on_observation(&mut self, mut obs: Observation, now: Now) -> FixOutcome {
        let Some(cam) = self.cameras.get_mut(&obs.camera) else {
            self.count("observations_unknown_camera", |c| c.dropped += 1);
            return FixOutcome::default();
        };
        cam.last_stamp_ns = Some(
            cam.last_stamp_ns
                .map_or(obs.stamp_ns, |s| s.max(obs.stamp_ns)),
        );
        cam.last_arrival_ns = Some(now.wall_ns);
        cam.first_arrival_ns.get_or_insert(now.wall_ns);
        cam.frames += 1;
        cam.robots = obs.beacons.iter().filter_map(|b| b.robot.clone()).collect();
        let fused = cam.watch.is_fused();
        self.name_unnamed(&mut obs);
        let mut out = FixOutcome {
            stamp_ns: obs.stamp_ns,
            ..Default::default()
        };
        if fused {
            for b in &obs.beacons {
                let Some(robot) = b.robot.as_ref() else {
                    continue;
                };
                let Some(track) = self.robots.get_mut(robot) else {
                    continue;
                };
                let plans = track.views.insert(LoggedView {
                    camera: obs.camera.clone(),
                    stamp_ns: obs.stamp_ns,
                    beacon: b.clone(),
                });
                for plan in plans {
                    self.fix(robot, &plan, now.clock_ns, &mut out);
                }
            }
        }
        // Placing a camera takes the views of one instant of it and of the fused cameras.
        if !self.cameras.values().all(|c| c.watch.is_fused()) {
            self.refresh_expected(now.wall_ns);
            for group in self.grouper.push(obs, now.wall_ns) {
                self.keep_for_placement(&group);
            }
        }
        // Every observation moves the predictions on to the next capture, whether or not it
        // saw a robot: an edge that missed a robot in its window looks again where the filter
        // now puts it.
        let newest = out.fixes.iter().copied().fold(out.stamp_ns, u64::max);
        out.predictions = self.predictions(newest.saturating_add(self.config.frame_period_ns));
        out
    }

    /// Hand the instants waiting for a camera being placed to the placement, once they waited
    /// long enough for its views (nothing on the estimates' path waits).
    pub fn poll(&mut self, now: Now) {
        self.refresh_expected(now.wall_ns);
        for group in self.grouper.poll(now.wall_ns) {
            self.keep_for_placement(&group);
        }
    }

    /// Hand everything waiting to the placement (shutdown, tests).
    pub fn flush(&mut self) {
        for group in self.grouper.flush() {
            self.keep_for_placement(&group);
        }
    }

    /// When [`Estimator::poll`] should next be called, on the wall clock of [`Now::wall_ns`].
    pub fn next_deadline_ns(&self) -> Option<u64> {
        self.grouper.next_deadline_ns()
    }

    fn refresh_expected(&mut self, wall_ns: u64) {
        let online: Vec<String> = self
            .cameras
            .iter()
            .filter(|(_, c)| {
                c.last_arrival_ns
                    .is_some_and(|t| wall_ns.saturating_sub(t) <= CAMERA_ONLINE_TIMEOUT_NS)
            })
            .map(|(n, _)| n.clone())
            .collect();
        self.grouper.set_expected(online);
    }

    /// Take a robot's odometry. A refused reading is counted in the robot's counters (or, for
    /// an unknown robot, the fleet's); the error says why, for a caller that wants to know.
    pub fn on_odometry(&mut self, odo: &Odometry, now_ns: u64) -> Result<(), EstimatorError> {
        let Some(t) = self.robots.get_mut(&odo.robot) else {
            self.count("odometry_unknown_robot", |c| c.dropped += 1);
            return Err(EstimatorError::UnknownRobot {
                robot: odo.robot.clone(),
            });
        };
        match t.ekf.add_odometry(OdometryReading::from(odo)) {
            Ok(_) => {
                t.count("odometry", |c| c.received += 1);
                t.last_update_ns = Some(now_ns);
                Ok(())
            }
            Err(source) => {
                t.count("odometry", |c| {
                    c.received += 1;
                    c.dropped += 1;
                });
                Err(EstimatorError::Robot {
                    robot: odo.robot.clone(),
                    source,
                })
            }
        }
    }

    /// Name the T's the edges could not name in the fused cameras' views (a camera the fleet
    /// placed has no extrinsics at its edge): the robot whose predicted discs project nearest.
    fn name_unnamed(&self, o: &mut Observation) {
        // A fused camera, or a moved one: its former pose is off by a few pixels, well
        // within the naming distance, and names its T's for placing it again.
        let Some(entry) = self.cameras.get(&o.camera).filter(|c| {
            c.watch.is_fused() || c.watch.placement == schemas::messages::CameraPlacement::Moved
        }) else {
            return;
        };
        if o.beacons.iter().all(|b| b.robot.is_some()) {
            return;
        }
        let predicted: Vec<(String, [nalgebra::Point3<f64>; 4])> = self
            .robots
            .iter()
            .filter(|(id, _)| !o.beacons.iter().any(|b| b.robot.as_deref() == Some(id)))
            .filter_map(|(id, t)| {
                let e = t
                    .ekf
                    .predict(o.stamp_ns)
                    .or_else(|_| t.ekf.estimate().ok_or(crate::ekf::EkfError::Uninitialized));
                let p = e.ok()?.pose;
                Some((id.clone(), t.design.discs_in_world(p.x, p.y, p.z)))
            })
            .collect();
        let mut names: Vec<(usize, String)> = Vec::new();
        for (i, b) in o
            .beacons
            .iter()
            .enumerate()
            .filter(|(_, b)| b.robot.is_none())
        {
            let pixels: Vec<_> = b
                .elements
                .iter()
                .map(|e| nalgebra::Point2::new(e.u_px, e.v_px))
                .collect();
            let scored: Vec<(f64, &String)> = predicted
                .iter()
                .filter_map(|(id, discs)| {
                    selfcal::mean_distance_px(&entry.camera, discs, &pixels).map(|d| (d, id))
                })
                .collect();
            if let Some(id) = selfcal::unique_nearest(scored, crate::placement::NAME_PX) {
                names.push((i, id.clone()));
            }
        }
        // A robot two T's are nearest to names neither (a look-alike beside it).
        for (i, id) in &names {
            if names.iter().filter(|(_, other)| other == id).count() == 1 {
                o.beacons[*i].robot = Some(id.clone());
            }
        }
    }

    /// Make one fix of `robot` ([`crate::fusion::Plan`]): its views, the borrowed ones carried
    /// to the fix's time along the robot's motion, located together and given to the filter in
    /// place of the fix they make again.
    fn fix(&mut self, robot: &str, plan: &Plan, now_ns: u64, out: &mut FixOutcome) {
        let Some(track) = self.robots.get(robot) else {
            return;
        };
        // Each view's camera, a borrowed view's moved with the robot from its stamp to the
        // fix's (the camera that would have seen the robot's discs, as they are at the fix,
        // where it saw them).
        let mut cameras: Vec<Cow<'_, Camera>> = Vec::new();
        let mut used: Vec<&LoggedView> = Vec::new();
        for v in plan.views() {
            let Some(entry) = self.cameras.get(&v.camera).filter(|c| c.watch.is_fused()) else {
                continue;
            };
            if v.stamp_ns.abs_diff(plan.stamp_ns) <= track.views.tolerance_ns {
                cameras.push(Cow::Borrowed(&entry.camera));
            } else if let Some(moved) = track
                .ekf
                .motion(v.stamp_ns, plan.stamp_ns)
                .and_then(|(from, to)| carried(&entry.camera, &from, &to))
            {
                cameras.push(Cow::Owned(moved));
            } else {
                continue;
            }
            used.push(v);
        }
        tracing::trace!(
            robot,
            stamp_ns = plan.stamp_ns,
            own = plan.own.len(),
            borrowed = plan.borrowed.len(),
            used = used.len(),
            "fix"
        );
        if used.is_empty() {
            return;
        }
        // A borrowed view is in the fix of its own instant too, and in the next of each other
        // camera: its information is shared between them (each view's covariance times the
        // views of the fix), so that the filter counts every view about once.
        let share = if used.len() > plan.own.len() {
            used.len() as f64
        } else {
            1.0
        };
        let views: Vec<BeaconView> = used
            .iter()
            .zip(&cameras)
            .map(|(v, cam)| {
                let mut view = BeaconView::from_observation(cam, &v.beacon);
                for e in &mut view.elements {
                    e.cov_px2 *= share;
                }
                view
            })
            .collect();
        let design = &track.design;
        let located = localize::locate(design, &views, self.config.method);
        let residual_updates = if views.len() >= 2 {
            residuals(design, &views, plan.stamp_ns, &self.cameras)
        } else {
            Vec::new()
        };
        let Some(track) = self.robots.get_mut(robot) else {
            return;
        };
        track.views.made(plan);
        let pose = match located {
            Ok(p) => {
                // Each camera's view of the robot, and the ones the T did not fit with.
                track.count("vision views", |c| {
                    c.received += views.len() as u64;
                    c.dropped += p.dropped.len() as u64;
                });
                for d in &p.dropped {
                    tracing::debug!(robot, camera = d.camera, "view left out: {}", d.reason);
                }
                p
            }
            Err(e) => {
                track.count("vision", |c| {
                    c.received += 1;
                    c.dropped += 1;
                });
                out.rejected.push((robot.to_string(), e.to_string()));
                return;
            }
        };
        let meas = VisionPose {
            stamp_ns: plan.stamp_ns,
            pose: Vector3::new(pose.position_m.x, pose.position_m.y, pose.yaw_rad),
            cov: pose.covariance,
        };
        match track.ekf.replace_vision(plan.replaces_ns, meas) {
            Ok(o) if o.status == VisionStatus::Rejected => {
                track.count("vision", |c| {
                    c.received += 1;
                    c.dropped += 1;
                });
                out.rejected.push((
                    robot.to_string(),
                    format!("gated as an outlier (d² = {:?})", o.mahalanobis_sq),
                ));
            }
            Ok(_) => {
                track.count("vision", |c| c.received += 1);
                track.views_of_fix = used
                    .iter()
                    .filter(|v| !pose.dropped.iter().any(|d| d.camera == v.camera))
                    .map(|v| FixView {
                        camera: v.camera.clone(),
                        stamp_ns: v.stamp_ns,
                    })
                    .collect();
                track.last_update_ns = Some(now_ns);
                // Capture to estimate of the view that came: a fix made again because a late
                // view came counts that view's wait, not the instant's.
                let latency = now_ns.saturating_sub(out.stamp_ns.max(plan.stamp_ns));
                track.latency.record(latency);
                self.latency.record(latency);
                out.updated.push(robot.to_string());
                out.fixes.push(plan.stamp_ns);
            }
            Err(e) => {
                track.count("vision", |c| {
                    c.received += 1;
                    c.dropped += 1;
                });
                out.rejected.push((robot.to_string(), e.to_string()));
            }
        }
        // A residual is measured against the other cameras' views: when one camera is knocked,
        // the cameras it shares robots with see high residuals too. Of those found moved at one
        // instant only the worst is marked, and every other camera's residuals, measured with
        // its views, are forgotten: two cameras of one room are never both taken out.
        let mut worst: Option<(String, f64)> = None;
        for (camera, px) in residual_updates {
            if let Some(c) = self.cameras.get_mut(&camera)
                && let Some(median) = c.watch.record_residual(px, plan.stamp_ns)
                && worst.as_ref().is_none_or(|(_, m)| median > *m)
            {
                worst = Some((camera, median));
            }
        }
        if let Some((camera, median)) = worst {
            for (name, c) in self.cameras.iter_mut() {
                if *name == camera {
                    c.watch.mark_moved();
                } else {
                    c.watch.clear_residuals();
                }
            }
            tracing::warn!(
                camera,
                residual_px = median,
                "camera moved: its views no longer fit the other cameras'; placing it again"
            );
        }
    }

    /// Every localized robot's predicted pose at `at_ns` (for the windows of interest), for the
    /// robots not yet predicted at `at_ns` or later. A late group (a camera that missed its
    /// trigger's wait) still corrects the filter, but the capture it would predict was already
    /// predicted: a second pose for one instant, or one going back in time, would reach the
    /// edges after they used the first and show twice on every pose stream.
    fn predictions(&mut self, at_ns: u64) -> Vec<Prediction> {
        self.robots
            .iter_mut()
            .filter_map(|(id, t)| {
                if t.predicted_ns.is_some_and(|s| s >= at_ns) {
                    return None;
                }
                let p = t.ekf.predict(at_ns).ok()?;
                t.predicted_ns = Some(at_ns);
                // `predict` stamps the estimate with `at_ns`.
                Some(Prediction {
                    robot: id.clone(),
                    estimate: p.to_wire(),
                })
            })
            .collect()
    }
}

/// `camera` as it would have been to see, where it saw the robot at `from` (`[x, y, θ]`), the
/// robot's discs where they are at `to`: the camera carried by the robot's motion (a rotation
/// by the change of heading about the robot's place, then its displacement). `None` without
/// extrinsics.
fn carried(camera: &Camera, from: &Vector3<f64>, to: &Vector3<f64>) -> Option<Camera> {
    use nalgebra::{Rotation3, Translation3};
    let pose = camera.camera_from_world?;
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), to.z - from.z);
    let centre = Vector3::new(from.x, from.y, 0.0);
    let moved = Vector3::new(to.x, to.y, 0.0);
    // World points of the robot at `from` go to `to` by m(p) = R (p − c) + c'; the camera that
    // sees m(p) where it saw p is pose ∘ m⁻¹.
    let m = nalgebra::IsometryMatrix3::from_parts(Translation3::from(moved - turn * centre), turn);
    let mut c = camera.clone();
    c.camera_from_world = Some(pose * m.inverse());
    Some(c)
}

/// For each fused camera of `views` whose residual is due: the robot's pose from the other
/// views (on the beacon plane, each alone fused), its discs projected through the camera, and
/// the mean distance to the camera's own centroids (px).
fn residuals(
    design: &BeaconDesign,
    views: &[BeaconView],
    stamp_ns: u64,
    cameras: &BTreeMap<String, CameraEntry>,
) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    for (i, v) in views.iter().enumerate() {
        if !cameras
            .get(&v.camera.name)
            .is_some_and(|c| c.watch.wants_residual(stamp_ns))
        {
            continue;
        }
        let others: Vec<BeaconView> = views
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, o)| *o)
            .collect();
        let Ok(pose) = localize::locate(design, &others, Method::Plane) else {
            continue;
        };
        let discs = design.discs_in_world(pose.position_m.x, pose.position_m.y, pose.yaw_rad);
        let pixels: Vec<_> = v.elements.iter().map(|e| e.pixel).collect();
        if let Some(px) = selfcal::mean_distance_px(v.camera, &discs, &pixels) {
            out.push((v.camera.name.clone(), px));
        }
    }
    out
}
