//! The live system on loopback: every role of the paper's test-2 building in one
//! process, each with its own Zenoh session, the robot driven by setpoints from the test.
//! Tests take the world lock: one simulated building at a time on a 2-core machine.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use lps_tests::{TruthLog, WORLD_LOCK, client, fleet_state, free_endpoint, robot_state, scenario};
use schemas::geometry::Pose2;
use schemas::keys;
use schemas::messages::{LocalizationMode, Setpoint};
use schemas::scenario::Scenario;
use world::World;

/// The fleet's synthetic observations, shared with its own tests.
#[path = "../../fleet/tests/common/synthetic.rs"]
#[allow(dead_code)]
mod synthetic;

/// A start pose seen by both C1 and C2 (checked with `lps sim render` + `lps detect`).
const START: [f64; 3] = [1.4, -0.8, 0.0];

fn test2_from(start: [f64; 3], time_scale: f64) -> Scenario {
    let mut sc = scenario("paper-test2.toml");
    sc.sim.time_scale = time_scale;
    let r = &mut sc.robots[0];
    r.start = Pose2 {
        x_m: start[0],
        y_m: start[1],
        yaw_rad: start[2],
    };
    sc
}

/// Drives a robot through waypoints from its truth (the test's own controller, standing in for
/// the fleet's guidance): turn towards the waypoint, then drive.
struct Driver {
    waypoints: Vec<[f64; 2]>,
    seq: u64,
    wheel_base_m: f64,
}

impl Driver {
    fn step(&mut self, pose: &Pose2) -> (f64, f64) {
        while let Some(w) = self.waypoints.first() {
            if ((w[0] - pose.x_m).powi(2) + (w[1] - pose.y_m).powi(2)).sqrt() < 0.03 {
                self.waypoints.remove(0);
            } else {
                break;
            }
        }
        let Some(w) = self.waypoints.first() else {
            return (0.0, 0.0);
        };
        let bearing = (w[1] - pose.y_m).atan2(w[0] - pose.x_m);
        let mut err = bearing - pose.yaw_rad;
        while err > std::f64::consts::PI {
            err -= 2.0 * std::f64::consts::PI;
        }
        while err < -std::f64::consts::PI {
            err += 2.0 * std::f64::consts::PI;
        }
        let v = if err.abs() < 0.2 { 0.25 } else { 0.0 };
        let w_rad = (1.5 * err).clamp(-0.8, 0.8);
        let half = w_rad * self.wheel_base_m / 2.0;
        (v - half, v + half)
    }
}

async fn put_setpoint(session: &zenoh::Session, robot: &str, seq: u64, now: u64, v: (f64, f64)) {
    let sp = Setpoint {
        robot: robot.into(),
        seq,
        stamp_ns: now,
        v_left_mps: v.0,
        v_right_mps: v.1,
        valid_until_ns: now + 150_000_000,
    };
    session
        .put(keys::setpoint(robot), schemas::encode(&sp).unwrap())
        .await
        .unwrap();
}

/// Wait (host time) until `pred` holds for the robot's state.
async fn wait_state(
    session: &zenoh::Session,
    robot: &str,
    timeout: Duration,
    pred: impl Fn(&schemas::messages::RobotState) -> bool,
) -> Option<schemas::messages::RobotState> {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if let Some(s) = robot_state(session, robot).await
            && pred(&s)
        {
            return Some(s);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tracks_a_moving_robot_within_two_millimetres_on_average() {
    let _one = WORLD_LOCK.lock().await;
    let sc = test2_from(START, 1.0);
    let ep = free_endpoint();
    let world = World::start(&sc, &ep).await.unwrap();
    let clock = world.clock();
    let session = client(&ep).await;
    let truth = TruthLog::record(&session).await;
    wait_state(&session, "r1", Duration::from_secs(10), |s| {
        s.mode == LocalizationMode::Vision
    })
    .await
    .expect("the robot is localized");

    let mut driver = Driver {
        waypoints: vec![[2.2, -0.8], [2.2, -1.3], [1.6, -1.3]],
        seq: 0,
        wheel_base_m: sc.robots[0].wheel_base_m,
    };
    let mut errors = Vec::new();
    let t0 = Instant::now();
    let mut next_sample = Instant::now();
    while t0.elapsed() < Duration::from_secs(12) && !driver.waypoints.is_empty() {
        if let Some(t) = truth.latest("r1") {
            let v = driver.step(&t.pose);
            driver.seq += 1;
            put_setpoint(&session, "r1", driver.seq, clock.now_ns(), v).await;
        }
        if Instant::now() >= next_sample {
            next_sample += Duration::from_millis(200);
            if let Some(s) = robot_state(&session, "r1").await
                && let Some(e) = s.estimate
                && let Some(p) = truth.at("r1", e.stamp_ns)
            {
                errors.push(((e.pose.x_m - p.x_m).powi(2) + (e.pose.y_m - p.y_m).powi(2)).sqrt());
            }
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let moved = truth.latest("r1").unwrap().pose;
    world.stop().await.unwrap();
    assert!(errors.len() >= 20, "only {} state samples", errors.len());
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let max = errors.iter().cloned().fold(0.0, f64::max);
    println!(
        "live tracking (paper-test2, moving at 0.25 m/s): mean error {:.3} mm, max {:.3} mm over {} samples",
        mean * 1e3,
        max * 1e3,
        errors.len()
    );
    assert!(
        ((moved.x_m - START[0]).powi(2) + (moved.y_m - START[1]).powi(2)).sqrt() > 0.5,
        "the robot drove: it is at {moved:?}"
    );
    assert!(mean < 0.002, "mean error {mean} m");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keeps_tracking_through_cameras_going_off_and_back() {
    let _one = WORLD_LOCK.lock().await;
    let sc = test2_from(START, 1.0);
    let ep = free_endpoint();
    let mut world = World::start(&sc, &ep).await.unwrap();
    let session = client(&ep).await;

    let both = wait_state(&session, "r1", Duration::from_secs(10), |s| {
        s.mode == LocalizationMode::Vision && s.cameras.len() == 2
    })
    .await
    .expect("both cameras see the robot");
    assert_eq!(both.cameras, ["C1", "C2"]);

    world.stop_edge("C2");
    let one = wait_state(&session, "r1", Duration::from_secs(5), |s| {
        s.mode == LocalizationMode::Vision && s.cameras == ["C1"]
    })
    .await;
    assert!(one.is_some(), "tracked by C1 alone once C2 is off");

    world.stop_edge("C1");
    let blind = wait_state(&session, "r1", Duration::from_secs(5), |s| {
        s.mode == LocalizationMode::OdometryOnly
    })
    .await
    .expect("odometry only with both cameras off");
    let before = blind.estimate.unwrap();

    world.start_edge("C1").unwrap();
    let back = wait_state(&session, "r1", Duration::from_secs(10), |s| {
        s.mode == LocalizationMode::Vision
    })
    .await
    .expect("back to vision when C1 returns");
    let after = back.estimate.unwrap();
    world.stop().await.unwrap();

    let jump = ((after.pose.x_m - before.pose.x_m).powi(2)
        + (after.pose.y_m - before.pose.y_m).powi(2))
    .sqrt();
    let sigma = (before.cov.xx + before.cov.yy).sqrt();
    println!(
        "camera return: jump {:.3} mm, σ before {:.3} mm",
        jump * 1e3,
        sigma * 1e3
    );
    assert!(
        jump <= 3.0 * sigma + 1e-4,
        "jump {jump} m against σ {sigma} m"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_every_key_changes_no_estimate() {
    let _one = WORLD_LOCK.lock().await;
    let sc = test2_from(START, 1.0);
    let ep = free_endpoint();
    let world = World::start(&sc, &ep).await.unwrap();
    let session = client(&ep).await;
    let before = wait_state(&session, "r1", Duration::from_secs(10), |s| {
        s.mode == LocalizationMode::Vision
    })
    .await
    .expect("the robot is localized")
    .estimate
    .unwrap();

    let keys_hit = [
        keys::observations("C1"),
        keys::observations("C2"),
        keys::odometry("r1"),
        keys::setpoint("r1"),
        keys::prediction("r1"),
        keys::beacon("r1"),
        keys::mission("r1"),
        keys::sim_truth("r1"),
        keys::SIM_CLOCK.to_string(),
    ];
    let mut state: u64 = 0x1234_5678_9abc_def0;
    let mut garbage = |n: usize| -> Vec<u8> {
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect()
    };
    let t0 = Instant::now();
    let mut sent = 0u64;
    let mut answered = 0u32;
    while t0.elapsed() < Duration::from_secs(10) {
        for k in &keys_hit {
            let n = (sent % 97) as usize;
            session.put(k.as_str(), garbage(n)).await.unwrap();
            sent += 1;
        }
        if sent.is_multiple_of(450) && robot_state(&session, "r1").await.is_some() {
            answered += 1;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    // The fleet's clock answers a clock query whose payload is garbage, and counts it.
    for n in [1usize, 7, 40] {
        let replies = session
            .get(keys::FLEET_CLOCK)
            .payload(garbage(n))
            .timeout(Duration::from_secs(2))
            .await
            .unwrap();
        let reply = replies
            .recv_async()
            .await
            .expect("the fleet's clock answers");
        let bytes = reply.result().unwrap().payload().to_bytes();
        schemas::decode::<schemas::messages::ClockReply>(&bytes).unwrap();
    }
    let after = robot_state(&session, "r1").await.expect("still answering");
    let fleet = fleet_state(&session).await.expect("the fleet answers");
    world.stop().await.unwrap();
    assert!(
        fleet
            .counters
            .get("clock")
            .is_some_and(|c| c.malformed >= 3),
        "garbage clock queries not counted: {:?}",
        fleet.counters
    );
    assert!(fleet.clocks.is_empty(), "{:?}", fleet.clocks);

    let e = after.estimate.unwrap();
    let moved =
        ((e.pose.x_m - before.pose.x_m).powi(2) + (e.pose.y_m - before.pose.y_m).powi(2)).sqrt();
    let malformed: u64 = fleet.counters.values().map(|c| c.malformed).sum();
    println!(
        "garbage: {sent} payloads, fleet counted {malformed} malformed, estimate moved {:.4} mm",
        moved * 1e3
    );
    assert!(
        answered >= 3,
        "the fleet answered {answered} times during the flood"
    );
    assert_eq!(after.mode, LocalizationMode::Vision);
    assert!(moved < 1e-3, "the estimate moved {moved} m");
    assert!(
        malformed > 1000,
        "the fleet counted {malformed} malformed payloads"
    );
    for stream in ["observations", "odometry"] {
        assert!(
            fleet.counters.get(stream).is_some_and(|c| c.malformed > 0),
            "no malformed count for {stream}: {:?}",
            fleet.counters
        );
    }
}

/// One run of the fleet service alone on its own session, fed by the test over Zenoh with
/// odometry and the two cameras' observations of a robot driving straight at 0.3 m/s
/// (exact projections plus seeded pixel noise, 30 Hz, host time); C2's observation of trigger
/// `late` is held back and published `LATE_TRIGGERS` triggers (200 ms) later. Returns the
/// robot's estimate after the last trigger.
async fn fleet_fed_over_zenoh(late: Option<u64>) -> schemas::messages::RobotState {
    use rand::SeedableRng;
    use schemas::clock::{Clock, HostClock};
    use schemas::messages::Odometry;
    use std::sync::Arc;
    use synthetic::observation;

    const TRIGGERS: u64 = 30;
    const PERIOD_NS: u64 = 33_333_333;
    const LATE_TRIGGERS: u64 = 6;
    const SPEED_MPS: f64 = 0.3;
    let sc = test2_from(START, 1.0);
    let cams: Vec<_> = ["C1", "C2"]
        .iter()
        .map(|n| sc.camera(n).unwrap().clone())
        .collect();
    let robot = &sc.robots[0];
    let design = robot.beacon.clone();
    let ep = free_endpoint();
    let clock: Arc<dyn Clock> = Arc::new(HostClock);
    let mut config = fleet::Config::new(schemas::net::NetOptions::hub(ep.clone()), clock.clone());
    config.cameras = cams.clone();
    config.robots = vec![(design.clone(), robot.wheel_base_m)];
    config.missions = fleet::missions::MissionOptions::from_scenario(&sc).unwrap();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let fleet = tokio::spawn(fleet::run(config, async {
        let _ = stop_rx.await;
    }));
    let session = client(&ep).await;
    // Until the fleet answers, its subscribers may not be there yet.
    wait_state(&session, &robot.id, Duration::from_secs(10), |_| true)
        .await
        .expect("the fleet answers");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let t0 = clock.now_ns() + 50_000_000;
    let start = Instant::now();
    let mut held = Vec::new();
    for k in 0..TRIGGERS {
        let stamp = t0 + k * PERIOD_NS;
        tokio::time::sleep_until((start + Duration::from_nanos(50_000_000 + k * PERIOD_NS)).into())
            .await;
        let travelled = SPEED_MPS * (k * PERIOD_NS) as f64 * 1e-9;
        let pose = [START[0] + travelled, START[1], START[2]];
        let odo = Odometry {
            robot: robot.id.clone(),
            seq: k + 1,
            stamp_ns: stamp,
            left_m: travelled,
            right_m: travelled,
        };
        session
            .put(keys::odometry(&robot.id), schemas::encode(&odo).unwrap())
            .await
            .unwrap();
        for cam in &cams {
            let obs = observation(cam, stamp, &[(&design, pose)], 0.05, &mut rng);
            assert_eq!(obs.beacons.len(), 1, "{} sees the robot", cam.name);
            let bytes = schemas::encode(&obs).unwrap();
            if Some(k) == late && cam.name == "C2" {
                held.push(bytes);
            } else {
                session
                    .put(keys::observations(&cam.name), bytes)
                    .await
                    .unwrap();
            }
        }
        if late.is_some_and(|l| k == l + LATE_TRIGGERS) {
            for bytes in held.drain(..) {
                session.put(keys::observations("C2"), bytes).await.unwrap();
            }
        }
    }
    let last = t0 + (TRIGGERS - 1) * PERIOD_NS;
    let state = wait_state(&session, &robot.id, Duration::from_secs(5), |s| {
        s.estimate.as_ref().is_some_and(|e| e.stamp_ns >= last)
            && s.last_vision_stamp_ns == Some(last)
    })
    .await
    .expect("the fleet fused the last trigger");
    session.close().await.unwrap();
    let _ = stop_tx.send(());
    fleet.await.unwrap().unwrap();
    state
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_observation_200_ms_late_gives_the_on_time_estimate_within_a_millimetre() {
    let _one = WORLD_LOCK.lock().await;
    let on_time = fleet_fed_over_zenoh(None).await;
    let late_state = fleet_fed_over_zenoh(Some(10)).await;
    // The late observation was fused, not dropped: every view makes its fix when it comes, so
    // late or on time, as many vision updates, none refused.
    let vision = |s: &schemas::messages::RobotState| s.counters.get("vision").cloned().unwrap();
    let (v_on_time, v_late) = (vision(&on_time), vision(&late_state));
    println!("vision updates: on time {v_on_time:?}, late {v_late:?}");
    assert_eq!(v_late.received, v_on_time.received);
    assert_eq!(v_late.dropped, 0);
    let (on_time, late) = (on_time.estimate.unwrap(), late_state.estimate.unwrap());
    let d = ((on_time.pose.x_m - late.pose.x_m).powi(2)
        + (on_time.pose.y_m - late.pose.y_m).powi(2))
    .sqrt();
    println!(
        "on time ({:.5}, {:.5}), C2 late by 200 ms at trigger 10 ({:.5}, {:.5}): {:.4} mm apart",
        on_time.pose.x_m,
        on_time.pose.y_m,
        late.pose.x_m,
        late.pose.y_m,
        d * 1e3
    );
    assert!(d < 1e-3, "the late observation moved the estimate by {d} m");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_on_the_mission_key_stops_the_robot_where_it_is() {
    use schemas::messages::MissionStatus;
    let _one = WORLD_LOCK.lock().await;
    let sc = test2_from(START, 1.0);
    let ep = free_endpoint();
    let world = World::start(&sc, &ep).await.unwrap();
    let session = client(&ep).await;
    let truth = TruthLog::record(&session).await;
    wait_state(&session, "r1", Duration::from_secs(10), |s| {
        s.mode == LocalizationMode::Vision
    })
    .await
    .expect("the robot is localized");
    let fleet = schemas::net::FleetClient::new(session.clone());
    let far = schemas::messages::Mission {
        id: Some("far".into()),
        ..schemas::messages::Mission::to([2.8, -1.6])
    };
    fleet.put_mission("r1", &far).await.unwrap();
    let driving = wait_state(&session, "r1", Duration::from_secs(5), |s| {
        s.mission.status == MissionStatus::Active && s.mission.remaining_m.is_some_and(|r| r < 3.5)
    })
    .await
    .expect("the mission is under way");
    let eta = driving.mission.eta_s.expect("an ETA while active");
    assert!(
        eta > 1.0,
        "ETA {eta} s for {:?} m",
        driving.mission.remaining_m
    );
    // A cancel of another mission is refused; the robot drives on.
    fleet.cancel_mission("r1", Some("near")).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let still = robot_state(&session, "r1").await.unwrap();
    assert_eq!(still.mission.status, MissionStatus::Active);
    fleet.cancel_mission("r1", None).await.unwrap();
    let cancelled = wait_state(&session, "r1", Duration::from_secs(2), |s| {
        s.mission.status == MissionStatus::Cancelled
    })
    .await
    .expect("the mission is cancelled");
    assert_eq!(cancelled.mission.id.as_deref(), Some("far"));
    // Stopped within a control period or two, well short of the goal.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let t = truth.latest("r1").unwrap();
    world.stop().await.unwrap();
    println!(
        "cancelled at ETA {eta:.1} s; truth then ({:.3}, {:.3}), wheels {:.4} / {:.4} m/s",
        t.pose.x_m, t.pose.y_m, t.v_left_mps, t.v_right_mps
    );
    assert!(t.v_left_mps.abs() < 1e-3 && t.v_right_mps.abs() < 1e-3);
    assert!((t.pose.x_m - 2.8).hypot(t.pose.y_m + 1.6) > 0.5);
}
