//! The robot agent on the wire: the one module of `robot_agent` that knows Zenoh.
//!
//! Takes setpoints on `lps/robots/{id}/setpoint` (decoded and handed to the intake in the
//! callback; no network call there), runs the drive on a fixed step of the agent's clock,
//! publishes cumulative wheel odometry (express, real-time priority) and, for a simulated drive,
//! the ground truth on `lps/sim/truth/{id}`; answers `lps/robots/{id}/beacon` with the beacon
//! design and holds the liveliness token `lps/alive/robot/{id}`. A ROS 2 robot
//! ([`DriveSpec::Ros2`]) is driven over the same session; its odometry is counted in the same
//! intake as the setpoints. Which steps give odometry, its stamps and its numbers are the
//! [`crate::odometry`] core's.

use std::future::Future;
use std::sync::{Arc, Mutex};

use schemas::codec::JSON_ENCODING;
use schemas::keys::{self, Role};
use schemas::messages::{BeaconAdvert, Setpoint, SimTruth};
use schemas::net::{self, Intake, NetError, Urgency};
use zenoh::bytes::Encoding;

use crate::config::Config;
pub use crate::config::{DEFAULT_ODOMETRY_EVERY, DEFAULT_STEP_NS, DriveSpec};
use crate::drive::Drive;
use crate::intake::SetpointIntake;
use crate::odometry::OdometryCore;
use crate::ros2_drive::Ros2Drive;

/// Errors that stop the robot agent.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error("robot {id}: {reason}")]
    Setup { id: String, reason: String },
    #[error(transparent)]
    Metrics(#[from] schemas::net::metrics::MetricsError),
}

/// Run the robot agent until `shutdown` completes. The wheels are stopped on the way out.
pub async fn run(config: Config, shutdown: impl Future<Output = ()>) -> Result<(), RobotError> {
    run_many(vec![config], shutdown).await
}

/// Run several robot agents (one host driving several simulated robots) on one session, the
/// first one's `net`, until `shutdown` completes or one of them fails (which stops the others).
pub async fn run_many(
    mut all: Vec<Config>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), RobotError> {
    all.iter().try_for_each(check)?;
    let Some((net, metrics)) = all.first().map(|o| (o.net.clone(), o.metrics)) else {
        return Ok(());
    };
    let board = schemas::net::metrics::Board::shared(all.iter_mut().map(|c| &mut c.board));
    schemas::net::metrics::beside(metrics, &board, net::run_agents(&net, all, serve, shutdown))
        .await?
}

/// A valid id, and the beacon design its own.
fn check(opts: &Config) -> Result<(), RobotError> {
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
    Ok(())
}

async fn serve(
    session: zenoh::Session,
    opts: Config,
    shutdown: impl Future<Output = ()>,
) -> Result<(), RobotError> {
    let session = &session;
    let Config {
        id,
        beacon,
        wheel_base_m,
        limits,
        drive,
        clock,
        time,
        step_ns,
        odometry_every,
        publish_truth,
        truth_every,
        board,
        ..
    } = opts;
    let intake_counters = Arc::new(Intake::new());
    let setpoints = SetpointIntake::new(id.clone(), limits).map_err(|e| RobotError::Setup {
        id: id.clone(),
        reason: e.to_string(),
    })?;
    let setpoints = Arc::new(Mutex::new(setpoints));

    let _setpoint_sub = {
        let (setpoints, counters, clock, time) = (
            setpoints.clone(),
            intake_counters.clone(),
            clock.clone(),
            time.clone(),
        );
        net::subscribe(
            session,
            &keys::setpoint(&id),
            "setpoint",
            &intake_counters,
            move |key, sp: Setpoint| {
                // The intake refuses a setpoint for another robot, a stale or an old one: its
                // deadline is read in fleet time.
                let now = time.stamp(clock.now_ns());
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
    let _beacon_q = net::serve_json(session, keys::beacon(&id), advert_json.clone()).await?;
    let _counters_q = net::serve_counters(
        session,
        keys::robot_counters(&id),
        Role::Robot,
        &id,
        intake_counters.clone(),
    )
    .await?;
    board.add(
        (Role::Robot, &id),
        intake_counters.clone(),
        time.clone(),
        None,
    );
    let _token = net::token(session, Role::Robot, &id).await?;
    let _clock_sync = time.claim_exchanges().then(|| {
        net::clock::spawn_clock_sync(
            session,
            Role::Robot,
            &id,
            clock.clone(),
            time.clone(),
            intake_counters.clone(),
        )
    });
    let advert_key = keys::beacon(&id);
    session
        .put(&advert_key, advert_json)
        .encoding(Encoding::from(JSON_ENCODING))
        .await
        .map_err(|e| NetError::Put {
            key: advert_key.clone(),
            message: e.to_string(),
        })?;

    let mut wheels = match drive {
        DriveSpec::Local(d) => Wheels::Local(d),
        DriveSpec::Ros2(config) => Wheels::Ros2(Box::new(
            Ros2Drive::connect(session, &config, clock.clone(), &intake_counters)
                .await
                .map_err(|e| RobotError::Setup {
                    id: id.clone(),
                    reason: e.to_string(),
                })?,
        )),
    };
    let drive = wheels.drive();

    let odometry_pub = net::publisher(session, keys::odometry(&id), Urgency::RealTime).await?;
    let truth_pub = net::publisher(session, keys::sim_truth(&id), Urgency::Express).await?;

    tokio::pin!(shutdown);
    let mut next_ns = clock.now_ns();
    let mut odometry = OdometryCore::new(id.clone(), odometry_every);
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
                let c = s.command(time.stamp(next_ns));
                (c.v_left_mps, c.v_right_mps)
            }
            Err(_) => (0.0, 0.0),
        };
        drive.command(vl, vr);
        if let Err(e) = drive.advance_to(next_ns) {
            tracing::warn!(robot = id, "drive: {e}");
            continue;
        }
        if let Some(odo) = odometry.after_step(next_ns, drive, &time)
            && let Err(e) = net::publish(&odometry_pub, &odo).await
        {
            tracing::warn!(robot = id, "{e}");
        }
        if publish_truth
            && odometry.steps().is_multiple_of(truth_every.max(1))
            && let Some((pose, v_left_mps, v_right_mps)) = drive.truth()
        {
            let truth = SimTruth {
                robot: id.clone(),
                stamp_ns: next_ns,
                pose,
                v_left_mps,
                v_right_mps,
            };
            if let Err(e) = net::publish(&truth_pub, &truth).await {
                tracing::debug!(robot = id, "{e}");
            }
        }
    }
    drive.command(0.0, 0.0);
    wheels.close().await;
    Ok(())
}

/// The drive being run, owned.
#[derive(Debug)]
enum Wheels {
    Local(Box<dyn Drive>),
    Ros2(Box<Ros2Drive>),
}

impl Wheels {
    fn drive(&mut self) -> &mut dyn Drive {
        match self {
            Wheels::Local(d) => d.as_mut(),
            Wheels::Ros2(d) => d.as_mut(),
        }
    }

    /// Let a remote drive send its last stop before the session closes.
    async fn close(self) {
        if let Wheels::Ros2(d) = self {
            d.close().await;
        }
    }
}
