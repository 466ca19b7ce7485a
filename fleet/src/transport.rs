//! The fleet service on the wire: the one module of `fleet` that knows Zenoh.
//!
//! Subscribes to every camera's observations and every robot's odometry and beacon advert;
//! learns cameras from the edges' liveliness tokens and `lps/cameras/{cam}/info`, robots from
//! their adverts; feeds the [`Tracker`]; publishes each robot's prediction for the next capture;
//! answers `lps/fleet/state` and `lps/robots/{id}/state` in JSON; takes missions on
//! `lps/robots/{id}/mission` and, at the control rate, publishes each guided robot's wheel
//! setpoints on `lps/robots/{id}/setpoint` ([`crate::guide`]). Callbacks only decode and queue
//! (no network call inside a Zenoh callback); one task owns the tracker and does the rest.

use std::collections::BTreeSet;
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;
use schemas::clock::Clock;
use schemas::codec::{JSON_ENCODING, POSTCARD_ENCODING};
use schemas::keys::{self, Role};
use schemas::messages::{
    BeaconAdvert, Mission, MissionProgress, MissionStatus, Observation, Odometry,
};
use schemas::net::{Intake, NetError, NetOptions};
use tokio::sync::mpsc;
use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::Query;
use zenoh::sample::SampleKind;

use crate::guide::{Guide, GuideOptions, TickOutput};
use crate::tracker::{GroupOutcome, Now, Tracker, TrackerConfig};

/// Inputs queued by the callbacks for the service task. Beyond this many, messages are dropped
/// (and counted): a flood must not grow memory without bound.
pub const INPUT_QUEUE: usize = 8192;
/// How long to wait for a camera's info or a robot's beacon when asked.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
/// Wheel base assumed for a robot whose advert does not give one (the paper's robot, §6).
pub const DEFAULT_WHEEL_BASE_M: f64 = 0.35;

/// How to run the fleet service.
#[derive(Debug, Clone)]
pub struct FleetOptions {
    pub net: NetOptions,
    pub tracker: TrackerConfig,
    /// Cameras known from the start (camera files); others are learned from the edges.
    pub cameras: Vec<Camera>,
    /// Robots known from the start, with their wheel bases; others are learned from adverts.
    pub robots: Vec<(BeaconDesign, f64)>,
    pub clock: Arc<dyn Clock>,
    /// Map, robot limits and control rate for guiding robots on missions.
    pub guidance: GuideOptions,
}

/// Errors that stop the fleet service.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("{0}")]
    Setup(String),
}

fn z(e: impl std::fmt::Display) -> FleetError {
    FleetError::Zenoh(e.to_string())
}

enum Input {
    Observation(Observation),
    Odometry(Odometry),
    Advert(BeaconAdvert),
    Camera(Camera),
    EdgeUp(String),
    RobotUp(String),
    FleetQuery(Query),
    RobotQuery(Query),
    Mission(String, Mission),
    Control,
}

/// A monotonic host clock in ns since the service started (for delivery timeouts).
#[derive(Debug, Clone, Copy)]
struct Wall(Instant);

impl Wall {
    fn ns(&self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
}

/// Run the fleet service until `shutdown` completes.
pub async fn run(opts: FleetOptions, shutdown: impl Future<Output = ()>) -> Result<(), FleetError> {
    let session = opts.net.open().await?;
    let result = serve(&session, opts, shutdown).await;
    let closed = session.close().await.map_err(z);
    result.and(closed)
}

async fn serve(
    session: &Session,
    opts: FleetOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<(), FleetError> {
    let intake = Arc::new(Intake::new());
    let (tx, mut rx) = mpsc::channel::<Input>(INPUT_QUEUE);
    let wall = Wall(Instant::now());
    let clock = opts.clock.clone();

    let mut tracker = Tracker::new(opts.tracker.clone());
    let mut guide = Guide::new(opts.guidance.clone());
    let mut setpoint_pubs: std::collections::BTreeMap<String, Publisher<'static>> =
        std::collections::BTreeMap::new();
    for cam in opts.cameras {
        tracker
            .add_camera(cam)
            .map_err(|e| FleetError::Setup(e.to_string()))?;
    }
    for (design, wheel_base) in opts.robots {
        tracker
            .add_robot(design, wheel_base)
            .map_err(|e| FleetError::Setup(e.to_string()))?;
    }

    let _obs = {
        let (tx, counters) = (tx.clone(), intake.clone());
        schemas::net::subscribe(
            session,
            keys::all_observations(),
            "observations",
            &intake,
            move |key, obs: Observation| {
                if keys::camera_from_key(key) != Some(obs.camera.as_str()) {
                    counters.refuse("observations", key, "camera id differs from the key's");
                } else if tx.try_send(Input::Observation(obs)).is_err() {
                    counters.refuse("observations", key, "fleet input queue full");
                }
            },
        )
        .await?
    };
    let _odo = {
        let (tx, counters) = (tx.clone(), intake.clone());
        schemas::net::subscribe(
            session,
            keys::all_odometry(),
            "odometry",
            &intake,
            move |key, odo: Odometry| {
                if keys::robot_from_key(key) != Some(odo.robot.as_str()) {
                    counters.refuse("odometry", key, "robot id differs from the key's");
                } else if tx.try_send(Input::Odometry(odo)).is_err() {
                    counters.refuse("odometry", key, "fleet input queue full");
                }
            },
        )
        .await?
    };
    let _adverts = {
        let (tx, counters) = (tx.clone(), intake.clone());
        schemas::net::subscribe_json(
            session,
            keys::all_beacons(),
            "beacons",
            &intake,
            move |key, a: BeaconAdvert| {
                if keys::robot_from_key(key) != Some(a.robot.as_str()) {
                    counters.refuse("beacons", key, "robot id differs from the key's");
                } else {
                    let _ = tx.try_send(Input::Advert(a));
                }
            },
        )
        .await?
    };
    let _alive = {
        let tx = tx.clone();
        session
            .liveliness()
            .declare_subscriber(keys::all_alive())
            .history(true)
            .callback(move |s| {
                if s.kind() != SampleKind::Put {
                    return;
                }
                let key = s.key_expr().as_str();
                let input = match keys::parse_key(key) {
                    Some(k) => match (k.camera(), k.robot()) {
                        (Some(cam), _) => Input::EdgeUp(cam.to_string()),
                        (_, Some(robot)) => Input::RobotUp(robot.to_string()),
                        _ => return,
                    },
                    None => return,
                };
                let _ = tx.try_send(input);
            })
            .await
            .map_err(z)?
    };
    let _missions = {
        let (tx, counters) = (tx.clone(), intake.clone());
        schemas::net::subscribe_json(
            session,
            keys::all_missions(),
            "missions",
            &intake,
            move |key, m: Mission| {
                let Some(robot) = keys::robot_from_key(key) else {
                    counters.refuse("missions", key, "not a robot's mission key");
                    return;
                };
                if tx.try_send(Input::Mission(robot.to_string(), m)).is_err() {
                    counters.refuse("missions", key, "fleet input queue full");
                }
            },
        )
        .await?
    };
    // The control tick, on the fleet's clock.
    {
        let tx = tx.clone();
        let period = clock.wall_duration(guide.control_period_ns());
        tokio::spawn(async move {
            let mut every = tokio::time::interval(period.max(Duration::from_micros(100)));
            every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                every.tick().await;
                match tx.try_send(Input::Control) {
                    Err(mpsc::error::TrySendError::Closed(_)) => break,
                    _ => continue,
                }
            }
        });
    }
    let _fleet_q = {
        let tx = tx.clone();
        session
            .declare_queryable(keys::FLEET_STATE)
            .callback(move |q| {
                let _ = tx.try_send(Input::FleetQuery(q));
            })
            .await
            .map_err(z)?
    };
    let _robot_q = {
        let tx = tx.clone();
        session
            .declare_queryable(keys::all_robot_states())
            .callback(move |q| {
                let _ = tx.try_send(Input::RobotQuery(q));
            })
            .await
            .map_err(z)?
    };
    let _token = session
        .liveliness()
        .declare_token(keys::alive(Role::Fleet, "fleet"))
        .await
        .map_err(z)?;

    // Ask for whatever is already out there.
    spawn_camera_queries(session, &tx, keys::all_camera_info().to_string());
    spawn_advert_queries(session, &tx, keys::all_beacons().to_string());

    let mut asked_cameras: BTreeSet<String> = BTreeSet::new();
    let mut asked_robots: BTreeSet<String> = BTreeSet::new();
    tokio::pin!(shutdown);
    loop {
        let now = Now {
            clock_ns: clock.now_ns(),
            wall_ns: wall.ns(),
        };
        let wait = tracker
            .next_deadline_ns()
            .map(|d| Duration::from_nanos(d.saturating_sub(now.wall_ns)))
            .unwrap_or(Duration::from_millis(50));
        let input = tokio::select! {
            _ = &mut shutdown => break,
            i = rx.recv() => i,
            _ = tokio::time::sleep(wait) => None,
        };
        let now = Now {
            clock_ns: clock.now_ns(),
            wall_ns: wall.ns(),
        };
        let outcomes = match input {
            None => tracker.poll(now),
            Some(Input::Observation(obs)) => tracker.on_observation(obs, now),
            Some(Input::Odometry(odo)) => {
                if !tracker.robot_ids().contains(&odo.robot)
                    && asked_robots.insert(odo.robot.clone())
                {
                    spawn_advert_queries(session, &tx, keys::beacon(&odo.robot));
                }
                if let Err(e) = tracker.on_odometry(&odo, now.clock_ns) {
                    tracing::debug!("odometry refused: {e}");
                }
                vec![]
            }
            Some(Input::Advert(a)) => {
                add_robot(&mut tracker, a);
                vec![]
            }
            Some(Input::Camera(cam)) => {
                if let Err(e) = tracker.add_camera(cam) {
                    tracing::warn!("{e}");
                }
                vec![]
            }
            Some(Input::EdgeUp(cam)) => {
                if !tracker.has_camera(&cam) && asked_cameras.insert(cam.clone()) {
                    spawn_camera_queries(session, &tx, keys::camera_info(&cam));
                }
                vec![]
            }
            Some(Input::RobotUp(robot)) => {
                if tracker.design(&robot).is_none() {
                    spawn_advert_queries(session, &tx, keys::beacon(&robot));
                }
                vec![]
            }
            Some(Input::FleetQuery(q)) => {
                let state = tracker.fleet_state(now, intake.counters());
                reply_json(&q, keys::FLEET_STATE, &state).await;
                vec![]
            }
            Some(Input::Mission(robot, mission)) => {
                let progress = match tracker.wheel_base_m(&robot) {
                    None => MissionProgress {
                        status: MissionStatus::Refused,
                        id: mission.id.clone(),
                        goal: Some(mission.goal),
                        remaining_m: None,
                        reason: Some(format!("robot {robot} is unknown to the fleet")),
                    },
                    Some(wheel_base) => {
                        let pose = tracker.pose_now(&robot, now.clock_ns);
                        guide.on_mission(&robot, wheel_base, mission, pose)
                    }
                };
                if progress.status == MissionStatus::Refused {
                    tracing::info!(
                        robot,
                        "mission refused: {}",
                        progress.reason.as_deref().unwrap_or("")
                    );
                }
                tracker.set_mission(&robot, progress);
                vec![]
            }
            Some(Input::Control) => {
                let poses = tracker
                    .robot_ids()
                    .into_iter()
                    .filter_map(|r| tracker.pose_now(&r, now.clock_ns).map(|p| (r, p)))
                    .collect();
                let (setpoints, progress) = guide.tick(now.clock_ns, &poses);
                for (robot, p) in progress {
                    tracker.set_mission(&robot, p);
                }
                for sp in setpoints {
                    send_setpoint(session, &mut setpoint_pubs, sp).await;
                }
                vec![]
            }
            Some(Input::RobotQuery(q)) => {
                for robot in tracker.robot_ids() {
                    let key = keys::robot_state(&robot);
                    if intersects(q.key_expr(), &key)
                        && let Some(state) = tracker.robot_state(&robot, now.clock_ns)
                    {
                        reply_json(&q, &key, &state).await;
                    }
                }
                vec![]
            }
        };
        publish(session, &outcomes).await;
    }
    Ok(())
}

async fn send_setpoint(
    session: &Session,
    pubs: &mut std::collections::BTreeMap<String, Publisher<'static>>,
    out: TickOutput,
) {
    let robot = out.setpoint.robot.clone();
    if !pubs.contains_key(&robot) {
        let declared = session
            .declare_publisher(keys::setpoint(&robot))
            .encoding(Encoding::from(POSTCARD_ENCODING))
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::RealTime)
            .express(true)
            .await;
        match declared {
            Ok(p) => {
                pubs.insert(robot.clone(), p);
            }
            Err(e) => {
                tracing::warn!("cannot declare the setpoint publisher of {robot}: {e}");
                return;
            }
        }
    }
    let Some(publisher) = pubs.get(&robot) else {
        return;
    };
    match schemas::encode(&out.setpoint) {
        Ok(bytes) => {
            if let Err(e) = publisher.put(bytes).await {
                tracing::warn!("cannot publish the setpoint of {robot}: {e}");
            }
        }
        Err(e) => tracing::warn!("setpoint of {robot} not encodable: {e}"),
    }
}

fn add_robot(tracker: &mut Tracker, a: BeaconAdvert) {
    let design = match a.to_design() {
        Ok(d) => d,
        Err(e) => {
            tracing::warn!("{e}");
            return;
        }
    };
    let wheel_base = a.wheel_base_m.unwrap_or(DEFAULT_WHEEL_BASE_M);
    if let Err(e) = tracker.add_robot(design, wheel_base) {
        tracing::warn!("{e}");
    }
}

fn intersects(query: &KeyExpr<'_>, key: &str) -> bool {
    KeyExpr::try_from(key).is_ok_and(|k| query.intersects(&k))
}

async fn publish(session: &Session, outcomes: &[GroupOutcome]) {
    for o in outcomes {
        for (robot, why) in &o.rejected {
            tracing::debug!(robot, "vision pose at {} not used: {why}", o.stamp_ns);
        }
        for p in &o.predictions {
            match schemas::encode(p) {
                Ok(bytes) => {
                    let r = session
                        .put(keys::prediction(&p.robot), bytes)
                        .encoding(Encoding::from(POSTCARD_ENCODING))
                        .await;
                    if let Err(e) = r {
                        tracing::warn!("cannot publish the prediction of {}: {e}", p.robot);
                    }
                }
                Err(e) => tracing::warn!("prediction of {} not encodable: {e}", p.robot),
            }
        }
    }
}

async fn reply_json<T: schemas::codec::JsonMessage>(q: &Query, key: &str, msg: &T) {
    match schemas::codec::encode_json(msg) {
        Ok(bytes) => {
            if let Err(e) = q
                .reply(key, bytes)
                .encoding(Encoding::from(JSON_ENCODING))
                .await
            {
                tracing::debug!("state reply on {key} failed: {e}");
            }
        }
        Err(e) => tracing::warn!("state on {key} not encodable: {e}"),
    }
}

fn spawn_camera_queries(session: &Session, tx: &mpsc::Sender<Input>, selector: String) {
    let (session, tx) = (session.clone(), tx.clone());
    tokio::spawn(async move {
        let Ok(replies) = session.get(&selector).timeout(QUERY_TIMEOUT).await else {
            return;
        };
        while let Ok(reply) = replies.recv_async().await {
            let Ok(sample) = reply.result() else { continue };
            let key = sample.key_expr().as_str().to_string();
            let bytes = sample.payload().to_bytes();
            let parsed = std::str::from_utf8(&bytes)
                .map_err(|e| e.to_string())
                .and_then(|text| {
                    Camera::from_json_str(std::path::Path::new(&key), text)
                        .map_err(|e| e.to_string())
                });
            match parsed {
                Ok(cam) if keys::camera_from_key(&key) == Some(cam.name.as_str()) => {
                    let _ = tx.send(Input::Camera(cam)).await;
                }
                Ok(cam) => tracing::warn!("{key} answered with camera {}", cam.name),
                Err(e) => tracing::warn!("camera info on {key} refused: {e}"),
            }
        }
    });
}

fn spawn_advert_queries(session: &Session, tx: &mpsc::Sender<Input>, selector: String) {
    let (session, tx) = (session.clone(), tx.clone());
    tokio::spawn(async move {
        let Ok(replies) = session.get(&selector).timeout(QUERY_TIMEOUT).await else {
            return;
        };
        while let Ok(reply) = replies.recv_async().await {
            let Ok(sample) = reply.result() else { continue };
            let key = sample.key_expr().as_str();
            match schemas::codec::decode_json::<BeaconAdvert>(&sample.payload().to_bytes()) {
                Ok(a) if keys::robot_from_key(key) == Some(a.robot.as_str()) => {
                    let _ = tx.send(Input::Advert(a)).await;
                }
                Ok(a) => tracing::warn!("{key} answered with robot {}", a.robot),
                Err(e) => tracing::warn!("beacon advert on {key} refused: {e}"),
            }
        }
    });
}
