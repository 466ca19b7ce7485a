//! The fleet service's core: every rule of the fleet, as one function of plain data,
//! [`FleetService::handle`]`(input, now) -> outputs`. It reads no clock (the caller passes
//! [`Now`]), knows no Zenoh and spawns nothing: a transport adapter turns the wire into
//! [`Input`]s and [`Output`]s into puts, replies and queries, and a recording or a test can do
//! the same with a list.
//!
//! The rules: cameras and robots come from the start-up options, the edges' camera files and the
//! robots' beacon adverts (an advert counts only on its own robot's key, see
//! [`schemas::net::learn_advert`]); a robot heard of but not known is asked for its advert, a
//! camera heard of for its file; every request on a robot's mission key is answered in the
//! robot's state (a mission for a robot the fleet does not know, or bytes that are no request,
//! refused with the reason; a speed over the robot's limit clamped, and said), and a request
//! asked as a query gets that answer as its reply; each control tick guides the robots on missions from their estimated poses; the
//! state queries are answered from the estimator, and a query naming no known robot gets an
//! error reply instead of none.

use std::collections::{BTreeMap, BTreeSet};

use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;
use schemas::codec::BadRequest;
use schemas::geometry::Pose2;
use schemas::keys;
use schemas::messages::{
    BeaconAdvert, ClockQuery, FleetState, MessageCounters, Mission, MissionAnswer, MissionProgress,
    MissionStatus, Observation, Odometry, Prediction, Readable, RobotState, SHOWN_PATH_SPACING_M,
    Setpoint,
};
use schemas::net;

use crate::estimator::{Estimator, EstimatorConfig, EstimatorError, FixOutcome, Now};
use crate::missions::{MissionControl, MissionOptions};
use crate::read_model::ReadModel;

/// Wheel base assumed for a robot whose advert does not give one (the paper's robot, §6).
pub use schemas::messages::DEFAULT_WHEEL_BASE_M;

/// A robot with no accepted odometry or vision update for this long no longer answers, ns: the
/// others plan around it where it was last seen (a robot agent sends odometry at 50 Hz).
pub const SILENT_AFTER_NS: u64 = 1_000_000_000;

/// An adapter's handle on a query it holds while the service answers it.
pub type QueryId = u64;

/// What the fleet service is told.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// The service has started: ask for the cameras and robots already out there.
    Start,
    /// One camera's observation of one frame.
    Observation(Observation),
    /// One robot's wheel odometry.
    Odometry(Odometry),
    /// A beacon advert and the key it came on (a subscription's sample or a query's reply).
    Advert { key: String, advert: BeaconAdvert },
    /// A camera file an edge answered with.
    Camera(Camera),
    /// An edge's liveliness token appeared.
    EdgeUp { camera: String },
    /// A robot's liveliness token appeared.
    RobotUp { robot: String },
    /// A mission sent to `robot`.
    Mission { robot: String, mission: Mission },
    /// A client's cancel of a robot's mission (of mission `id` only, when given).
    CancelMission { robot: String, id: Option<String> },
    /// Bytes on `robot`'s mission key that are no request (too large, not JSON, invalid; see
    /// [`schemas::messages::MissionRequest::read`]): answered `refused` with the reason.
    BadMission { robot: String, bad: BadRequest },
    /// A request asked as a query on its robot's mission key: `request` (an [`Input::Mission`],
    /// [`Input::CancelMission`] or [`Input::BadMission`]) is taken as its put would be, and the
    /// query is answered with the robot's [`MissionAnswer`].
    MissionQuery { query: QueryId, request: Box<Input> },
    /// The control rate's tick: guide the robots on missions.
    ControlTick,
    /// Time passed: release the observation groups that waited long enough for missing cameras.
    Poll,
    /// A role's clock query on `lps/fleet/clock`, heard at `heard_ns` of the fleet's clock: what
    /// it tells of its clock is kept for the fleet's state.
    ClockHeard { query: ClockQuery, heard_ns: u64 },
    /// `lps/fleet/state` was asked; `transport_counters` are the adapter's (payloads received and
    /// malformed, per stream).
    FleetStateQuery {
        query: QueryId,
        transport_counters: BTreeMap<String, MessageCounters>,
    },
    /// `lps/robots/{id}/state` was asked for these robots (those the query's key names).
    RobotStateQuery { query: QueryId, robots: Vec<String> },
}

/// A state reply's body.
#[derive(Debug, Clone, PartialEq)]
pub enum StateReply {
    Fleet(FleetState),
    Robot(Box<RobotState>),
    /// The answer to a request asked on a robot's mission key.
    Mission(MissionAnswer),
}

/// What the fleet service asks its adapter to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Publish a robot's predicted pose for the next capture.
    Prediction(Prediction),
    /// Publish a robot's wheel setpoint.
    Setpoint(Setpoint),
    /// Ask the edges for their camera files on `selector`.
    QueryCameras { selector: String },
    /// Ask the robots for their beacon adverts on `selector`.
    QueryAdverts { selector: String },
    /// Answer a state query, or a mission query, on `key` (boxed: a state is far larger than
    /// the other outputs).
    Reply {
        query: QueryId,
        key: String,
        reply: Box<StateReply>,
    },
    /// Answer a query with an error.
    ReplyError { query: QueryId, reason: String },
    /// A robot's newly planned path (a mission started or re-planned), for display.
    PlannedPath {
        robot: String,
        stamp_ns: u64,
        poses: Vec<Pose2>,
    },
    /// A mission was refused (for the log; the robot's state reply carries it too when the
    /// robot is known).
    MissionRefused {
        robot: String,
        progress: MissionProgress,
    },
}

/// Errors building the service from its start-up options.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
}

/// The fleet service's state. See the module docs.
#[derive(Debug)]
pub struct FleetService {
    estimator: Estimator,
    missions: MissionControl,
    /// Cameras and robots already asked for, so a stream of their messages asks once.
    asked_cameras: BTreeSet<String>,
    asked_robots: BTreeSet<String>,
    /// The service's own refusals, per stream.
    counters: BTreeMap<String, MessageCounters>,
    /// What the queries answer beside the estimator's: missions, paths, answers, clocks.
    read: ReadModel,
}

impl FleetService {
    /// A service that knows `cameras` and `robots` (designs with their wheel bases) from the
    /// start.
    pub fn new(
        config: EstimatorConfig,
        missions: MissionOptions,
        cameras: Vec<Camera>,
        robots: Vec<(BeaconDesign, f64)>,
    ) -> Result<Self, ServiceError> {
        let mut estimator = Estimator::new(config);
        for camera in cameras {
            estimator.add_camera(camera)?;
        }
        for (design, wheel_base_m) in robots {
            estimator.add_robot(design, wheel_base_m)?;
        }
        Ok(FleetService {
            estimator,
            missions: MissionControl::new(missions),
            asked_cameras: BTreeSet::new(),
            asked_robots: BTreeSet::new(),
            counters: BTreeMap::new(),
            read: ReadModel::default(),
        })
    }

    /// Whether `robot` has a mission under way (driving, or waiting on the way); missions queued
    /// behind it are under way too, in turn.
    pub fn mission_underway(&self, robot: &str) -> bool {
        self.missions.is_underway(robot)
    }

    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }

    /// What `lps/robots/{robot}/state` answers at `now_ns`: the estimator's pose, mode and
    /// cameras with the robot's mission.
    pub fn robot_state(&self, robot: &str, now_ns: u64) -> Option<RobotState> {
        self.read.robot_state(&self.estimator, robot, now_ns)
    }

    /// The control period, ns of the fleet's clock: how often to send [`Input::ControlTick`].
    pub fn control_period_ns(&self) -> u64 {
        self.missions.control_period_ns()
    }

    /// When [`Input::Poll`] is next due, on the wall clock of [`Now::wall_ns`].
    pub fn next_deadline_ns(&self) -> Option<u64> {
        self.estimator.next_deadline_ns()
    }

    /// Every robot the service knows.
    pub fn robot_ids(&self) -> Vec<String> {
        self.estimator.robot_ids()
    }

    /// Take one input at `now`; returns what to send.
    pub fn handle(&mut self, input: Input, now: Now) -> Vec<Output> {
        match input {
            Input::Start => vec![
                Output::QueryCameras {
                    selector: keys::all_camera_info().to_string(),
                },
                Output::QueryAdverts {
                    selector: keys::all_beacons().to_string(),
                },
            ],
            Input::Observation(obs) => {
                if let Err(why) = stamp_in_reach(obs.stamp_ns, now) {
                    self.refuse("observations", &why);
                    return vec![];
                }
                predictions(self.estimator.on_observation(obs, now))
            }
            Input::Poll => {
                self.estimator.poll(now);
                vec![]
            }
            Input::Odometry(odo) => {
                if let Err(why) = stamp_in_reach(odo.stamp_ns, now) {
                    self.refuse("odometry", &why);
                    return vec![];
                }
                self.on_odometry(&odo, now)
            }
            Input::Advert { key, advert } => {
                self.on_advert(&key, &advert);
                vec![]
            }
            Input::Camera(camera) => {
                if let Err(e) = self.estimator.add_camera(camera) {
                    tracing::warn!("{e}");
                }
                vec![]
            }
            Input::EdgeUp { camera } => {
                if !self.estimator.has_camera(&camera) && self.asked_cameras.insert(camera.clone())
                {
                    vec![Output::QueryCameras {
                        selector: keys::camera_info(&camera),
                    }]
                } else {
                    vec![]
                }
            }
            Input::RobotUp { robot } => match self.estimator.design(&robot) {
                None => vec![Output::QueryAdverts {
                    selector: keys::beacon(&robot),
                }],
                Some(_) => vec![],
            },
            Input::Mission { .. } | Input::CancelMission { .. } | Input::BadMission { .. } => self
                .on_request(input, now)
                .map_or_else(Vec::new, |(out, _)| out),
            Input::MissionQuery { query, request } => match self.on_request(*request, now) {
                Some((mut out, (robot, answer))) => {
                    out.push(Output::Reply {
                        query,
                        key: keys::mission(&robot),
                        reply: Box::new(StateReply::Mission(answer)),
                    });
                    out
                }
                None => vec![Output::ReplyError {
                    query,
                    reason: "a mission query carries a mission or a cancel".to_string(),
                }],
            },
            Input::ControlTick => self.control_tick(now),
            Input::FleetStateQuery {
                query,
                transport_counters,
            } => {
                let mut counters = self.counters.clone();
                crate::estimator::add_counters(&mut counters, &transport_counters);
                let state = self.read.fleet_state(&self.estimator, now, &counters);
                vec![Output::Reply {
                    query,
                    key: keys::FLEET_STATE.to_string(),
                    reply: Box::new(StateReply::Fleet(state)),
                }]
            }
            Input::RobotStateQuery { query, robots } => self.robot_states(query, &robots, now),
            Input::ClockHeard { query, heard_ns } => {
                self.read.clock_heard(query, heard_ns);
                vec![]
            }
        }
    }

    fn on_odometry(&mut self, odo: &Odometry, now: Now) -> Vec<Output> {
        let mut out = vec![];
        if self.estimator.design(&odo.robot).is_none()
            && self.asked_robots.insert(odo.robot.clone())
        {
            out.push(Output::QueryAdverts {
                selector: keys::beacon(&odo.robot),
            });
        }
        // A refused reading is counted in the state replies' counters: nothing more to do here.
        let _ = self.estimator.on_odometry(odo, now.clock_ns);
        out
    }

    fn on_advert(&mut self, key: &str, advert: &BeaconAdvert) {
        let design = match net::learn_advert(key, advert) {
            Ok(d) => d,
            Err(why) => {
                self.refuse(net::BEACONS_STREAM, &why.to_string());
                return;
            }
        };
        let wheel_base_m = advert.wheel_base_m.unwrap_or(DEFAULT_WHEEL_BASE_M);
        if let Err(e) = self.estimator.add_robot(design, wheel_base_m) {
            self.refuse(net::BEACONS_STREAM, &e.to_string());
        }
    }

    fn refuse(&mut self, stream: &str, reason: &str) {
        self.counters.entry(stream.to_string()).or_default().dropped += 1;
        tracing::debug!(stream, "refused: {reason}");
    }

    /// Take a request on a robot's mission key (a mission, a cancel, or bytes that are no
    /// request): what to send, and the robot with its answer (also in the robot's state). `None`
    /// for an input that is no such request.
    fn on_request(
        &mut self,
        input: Input,
        now: Now,
    ) -> Option<(Vec<Output>, (String, MissionAnswer))> {
        let (out, robot, answer) = match input {
            Input::Mission { robot, mission } => {
                let (out, answer) = self.on_mission(&robot, mission, now);
                (out, robot, answer)
            }
            Input::CancelMission { robot, id } => {
                let (status, reason) = match self.missions.cancel(&robot, id.as_deref()) {
                    Ok(progress) => {
                        let status = progress.status;
                        self.read.set_mission(&self.estimator, &robot, progress);
                        (status, None)
                    }
                    Err(why) => {
                        self.refuse("missions", &why);
                        (MissionStatus::Refused, Some(why))
                    }
                };
                (vec![], robot, answer(id, status, reason, now))
            }
            // Counted as malformed where its bytes came in; the answer tells the client.
            Input::BadMission { robot, bad } => {
                let mut answer = answer(bad.id, MissionStatus::Refused, Some(bad.reason), now);
                answer.request = bad.head;
                (vec![], robot, answer)
            }
            _ => return None,
        };
        self.read
            .set_answer(&self.estimator, &robot, answer.clone());
        Some((out, (robot, answer)))
    }

    /// Take a mission for `robot`: what to send, and the answer.
    fn on_mission(
        &mut self,
        robot: &str,
        mission: Mission,
        now: Now,
    ) -> (Vec<Output>, MissionAnswer) {
        let asked_mps = mission.speed_mps;
        let (progress, clamped_mps) = match self.estimator.wheel_base_m(robot) {
            None => (
                crate::missions::refused(
                    &mission,
                    format!("robot {robot} is unknown to the fleet"),
                ),
                None,
            ),
            Some(wheel_base_m) => {
                let pose = self.estimator.pose_now(robot, now.clock_ns);
                let clamped = self.missions.clamped_speed(robot, wheel_base_m, &mission);
                let progress = self.missions.on_mission(robot, wheel_base_m, mission, pose);
                (progress, clamped)
            }
        };
        // A refused mission leaves the one under way as it was: the answer says the refusal.
        if progress.status != MissionStatus::Refused || !self.missions.is_underway(robot) {
            self.read
                .set_mission(&self.estimator, robot, progress.clone());
        }
        let mut answer = answer(
            progress.id.clone(),
            progress.status,
            progress.reason.clone(),
            now,
        );
        if let (Some(limit), Some(asked), false) = (
            clamped_mps,
            asked_mps,
            progress.status == MissionStatus::Refused,
        ) {
            let clamp = format!(
                "speed_mps {} m/s is over robot {robot}'s limit: clamped to {} m/s",
                Readable(asked),
                Readable(limit)
            );
            answer.reason = Some(match answer.reason.take() {
                Some(r) => format!("{clamp}; {r}"),
                None => clamp,
            });
            answer.speed_mps = Some(limit);
        }
        let mut out = self.planned_paths(now);
        if progress.status == MissionStatus::Refused {
            out.push(Output::MissionRefused {
                robot: robot.to_string(),
                progress,
            });
        }
        (out, answer)
    }

    fn control_tick(&mut self, now: Now) -> Vec<Output> {
        // A robot heard from neither by its odometry nor by the cameras lately is left out: the
        // guidance has it stand where it was last seen until it is back.
        let poses = self
            .estimator
            .robot_ids()
            .into_iter()
            .filter(|r| {
                self.estimator
                    .update_age_ns(r, now.clock_ns)
                    .is_some_and(|a| a <= SILENT_AFTER_NS)
            })
            .filter_map(|r| self.estimator.pose_now(&r, now.clock_ns).map(|p| (r, p)))
            .collect();
        let (setpoints, progress) = self.missions.tick(now.clock_ns, &poses);
        for (robot, p) in progress {
            self.read.set_mission(&self.estimator, &robot, p);
        }
        let mut out: Vec<Output> = setpoints
            .into_iter()
            .map(|s| Output::Setpoint(s.setpoint))
            .collect();
        out.extend(self.planned_paths(now));
        out
    }

    /// The paths planned since the last call, as outputs and in the robots' states.
    fn planned_paths(&mut self, now: Now) -> Vec<Output> {
        let paths = self.missions.new_paths();
        for (robot, poses) in &paths {
            self.read
                .set_path(&self.estimator, robot, shown_path(poses));
        }
        paths
            .into_iter()
            .map(|(robot, poses)| Output::PlannedPath {
                robot,
                stamp_ns: now.clock_ns,
                poses,
            })
            .collect()
    }

    fn robot_states(&self, query: QueryId, robots: &[String], now: Now) -> Vec<Output> {
        let replies: Vec<Output> = robots
            .iter()
            .filter_map(|robot| {
                let state = self.robot_state(robot, now.clock_ns)?;
                Some(Output::Reply {
                    query,
                    key: keys::robot_state(robot),
                    reply: Box::new(StateReply::Robot(Box::new(state))),
                })
            })
            .collect();
        if replies.is_empty() {
            return vec![Output::ReplyError {
                query,
                reason: "no robot the fleet knows matches the query".to_string(),
            }];
        }
        replies
    }
}

/// The answer to a request on a robot's mission key, at `now`.
fn answer(
    id: Option<String>,
    status: MissionStatus,
    reason: Option<String>,
    now: Now,
) -> MissionAnswer {
    MissionAnswer {
        id,
        status,
        reason,
        stamp_ns: now.clock_ns,
        request: None,
        speed_mps: None,
    }
}

/// A path's poses thinned to points about [`SHOWN_PATH_SPACING_M`] apart, ends kept.
fn shown_path(poses: &[Pose2]) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        let far = out
            .last()
            .is_none_or(|q| (p.x_m - q[0]).hypot(p.y_m - q[1]) >= SHOWN_PATH_SPACING_M - 1e-9);
        if far || i + 1 == poses.len() {
            out.push([p.x_m, p.y_m]);
        }
    }
    out
}

/// A received stamp further ahead of the fleet's clock than this is refused: a capture or an
/// encoder read cannot come from the future, and a quarter of the EKF's 1 s history
/// ([`crate::ekf::DEFAULT_HISTORY_NS`]) keeps one such message from pushing the history past the
/// messages that arrive on time (NTP keeps a LAN's clocks within milliseconds).
pub const MAX_STAMP_AHEAD_NS: u64 = 250_000_000;

/// `Ok` when `stamp_ns` is no further than [`MAX_STAMP_AHEAD_NS`] ahead of the fleet's clock;
/// otherwise the reason, for the counters. No arithmetic on the stamp itself can overflow.
pub fn stamp_in_reach(stamp_ns: u64, now: Now) -> Result<(), String> {
    let limit = now.clock_ns.saturating_add(MAX_STAMP_AHEAD_NS);
    if stamp_ns > limit {
        return Err(format!(
            "stamped {:.3} s ahead of the fleet's clock (at most {:.3} s)",
            (stamp_ns - now.clock_ns) as f64 * 1e-9,
            MAX_STAMP_AHEAD_NS as f64 * 1e-9
        ));
    }
    Ok(())
}

/// The predictions of the fixes an observation made (the rejected vision poses are counted in
/// the robots' counters).
fn predictions(fixed: FixOutcome) -> Vec<Output> {
    for (robot, why) in &fixed.rejected {
        tracing::debug!(robot, "vision pose at {} not used: {why}", fixed.stamp_ns);
    }
    fixed
        .predictions
        .into_iter()
        .map(Output::Prediction)
        .collect()
}

#[cfg(test)]
mod tests;
