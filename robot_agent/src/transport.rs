//! The robot agent on the wire: the one module of `robot_agent` that knows Zenoh.
//!
//! Takes setpoints on `lps/robots/{id}/setpoint` (decoded and handed to the intake in the
//! callback; no network call there), runs the drive on a fixed step of the agent's clock,
//! publishes cumulative wheel odometry (express, real-time priority) and, for a simulated drive,
//! the ground truth on `lps/sim/truth/{id}`; answers `lps/robots/{id}/beacon` with the beacon
//! design and holds the liveliness token `lps/alive/robot/{id}`.

use std::future::Future;
use std::sync::{Arc, Mutex};

use schemas::beacon::BeaconDesign;
use schemas::clock::Clock;
use schemas::codec::{JSON_ENCODING, POSTCARD_ENCODING};
use schemas::keys::{self, Role};
use schemas::messages::{BeaconAdvert, Odometry, Setpoint, SimTruth};
use schemas::net::{Intake, NetError, NetOptions};
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority};

use crate::drive::Drive;
use crate::intake::{SetpointIntake, WheelLimits};

/// The drive's integration step: 200 Hz (issue: the simulated robot integrates at ≥ 200 Hz).
pub const DEFAULT_STEP_NS: u64 = 5_000_000;
/// Odometry every other step: 100 Hz (DESIGN.md: at least 50 Hz).
pub const DEFAULT_ODOMETRY_EVERY: u64 = 2;

/// How to run one robot agent.
#[derive(Debug)]
pub struct RobotOptions {
    pub id: String,
    pub beacon: BeaconDesign,
    pub wheel_base_m: f64,
    pub limits: WheelLimits,
    pub drive: Box<dyn Drive>,
    pub net: NetOptions,
    pub clock: Arc<dyn Clock>,
    pub step_ns: u64,
    pub odometry_every: u64,
    /// Publish ground truth (simulated drives).
    pub publish_truth: bool,
}

/// Errors that stop the robot agent.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("robot {id}: {reason}")]
    Setup { id: String, reason: String },
}

fn z(e: impl std::fmt::Display) -> RobotError {
    RobotError::Zenoh(e.to_string())
}

/// Run the robot agent until `shutdown` completes. The wheels are stopped on the way out.
pub async fn run(opts: RobotOptions, shutdown: impl Future<Output = ()>) -> Result<(), RobotError> {
    keys::validate_id(&opts.id).map_err(|e| RobotError::Setup {
        id: opts.id.clone(),
        reason: e.to_string(),
    })?;
    if opts.beacon.robot != opts.id {
        return Err(RobotError::Setup {
            id: opts.id.clone(),
            reason: format!("the beacon design is robot {}'s", opts.beacon.robot),
        });
    }
    let session = opts.net.open().await?;
    let result = serve(&session, opts, shutdown).await;
    let closed = session.close().await.map_err(z);
    result.and(closed)
}

async fn serve(
    session: &zenoh::Session,
    opts: RobotOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<(), RobotError> {
    let RobotOptions {
        id,
        beacon,
        wheel_base_m,
        limits,
        mut drive,
        clock,
        step_ns,
        odometry_every,
        publish_truth,
        ..
    } = opts;
    let intake_counters = Arc::new(Intake::new());
    let setpoints = SetpointIntake::new(id.clone(), limits).map_err(|e| RobotError::Setup {
        id: id.clone(),
        reason: e.to_string(),
    })?;
    let setpoints = Arc::new(Mutex::new(setpoints));

    let _setpoint_sub = {
        let (setpoints, counters, clock, id) = (
            setpoints.clone(),
            intake_counters.clone(),
            clock.clone(),
            id.clone(),
        );
        schemas::net::subscribe(
            session,
            &keys::setpoint(&id),
            "setpoint",
            &intake_counters,
            move |key, sp: Setpoint| {
                if sp.robot != id {
                    counters.refuse("setpoint", key, "setpoint is for another robot");
                    return;
                }
                let now = clock.now_ns();
                if let Ok(mut intake) = setpoints.lock()
                    && let Err(why) = intake.offer(&sp, now)
                {
                    counters.refuse("setpoint", key, &why.to_string());
                }
            },
        )
        .await?
    };

    let advert_json =
        schemas::codec::encode_json(&BeaconAdvert::from_design(&beacon, Some(wheel_base_m)))
            .map_err(|e| RobotError::Setup {
                id: id.clone(),
                reason: e.to_string(),
            })?;
    let _beacon_q = {
        let (key, payload) = (keys::beacon(&id), advert_json.clone());
        session
            .declare_queryable(keys::beacon(&id))
            .callback(move |q| {
                // A reply is local to the query; it does not wait on the network.
                let _ = zenoh::Wait::wait(
                    q.reply(key.clone(), payload.clone())
                        .encoding(Encoding::from(JSON_ENCODING)),
                );
            })
            .await
            .map_err(z)?
    };
    let _token = session
        .liveliness()
        .declare_token(keys::alive(Role::Robot, &id))
        .await
        .map_err(z)?;
    session
        .put(keys::beacon(&id), advert_json)
        .encoding(Encoding::from(JSON_ENCODING))
        .await
        .map_err(z)?;

    let odometry_pub = session
        .declare_publisher(keys::odometry(&id))
        .encoding(Encoding::from(POSTCARD_ENCODING))
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(true)
        .await
        .map_err(z)?;
    let truth_pub = session
        .declare_publisher(keys::sim_truth(&id))
        .encoding(Encoding::from(POSTCARD_ENCODING))
        .express(true)
        .await
        .map_err(z)?;

    tokio::pin!(shutdown);
    let mut next_ns = clock.now_ns();
    let mut step: u64 = 0;
    let mut odo_seq: u64 = 0;
    loop {
        next_ns += step_ns;
        let now = clock.now_ns();
        let sleep = clock.wall_duration(next_ns.saturating_sub(now));
        tokio::select! {
            _ = &mut shutdown => break,
            _ = tokio::time::sleep(sleep) => {}
        }
        let now = clock.now_ns();
        if now < next_ns {
            next_ns -= step_ns;
            continue;
        }
        // Catch up whole steps if the host fell behind, so physics keeps its step.
        while next_ns + step_ns <= now {
            next_ns += step_ns;
        }
        let (vl, vr) = match setpoints.lock() {
            Ok(mut s) => {
                let c = s.command(next_ns);
                (c.v_left_mps, c.v_right_mps)
            }
            Err(_) => (0.0, 0.0),
        };
        drive.command(vl, vr);
        if let Err(e) = drive.advance_to(next_ns) {
            tracing::warn!(robot = id, "drive: {e}");
            continue;
        }
        step += 1;
        if step.is_multiple_of(odometry_every.max(1)) {
            let (left_m, right_m) = drive.wheel_distances_m();
            odo_seq += 1;
            let odo = Odometry {
                robot: id.clone(),
                seq: odo_seq,
                stamp_ns: next_ns,
                left_m,
                right_m,
            };
            match schemas::encode(&odo) {
                Ok(b) => {
                    if let Err(e) = odometry_pub.put(b).await {
                        tracing::warn!(robot = id, "odometry not sent: {e}");
                    }
                }
                Err(e) => tracing::warn!(robot = id, "odometry not encodable: {e}"),
            }
        }
        if publish_truth && let Some((pose, v_left_mps, v_right_mps)) = drive.truth() {
            let truth = SimTruth {
                robot: id.clone(),
                stamp_ns: next_ns,
                pose,
                v_left_mps,
                v_right_mps,
            };
            if let Ok(b) = schemas::encode(&truth) {
                let _ = truth_pub.put(b).await;
            }
        }
    }
    drive.command(0.0, 0.0);
    Ok(())
}
