//! The paper's three tests (§6, Tables 1 and 2, Figs. 14–16) end to end through the embedded
//! system ([`world::World`]): simulated cameras and robot, edges, fleet fusion and EKF,
//! guidance and setpoints over Zenoh on loopback, the sim clock accelerated. Each test reads the
//! run as `lps demo` does ([`world::demo`], [`world::report`]) and checks the guidance targets:
//! tests 1 and 2, every waypoint passed within 10 mm and mean localization error ≤ 2 mm; test 3,
//! the end reached within 50 mm after the corridor stretch no camera sees, that stretch visible
//! as odometry-only time. Each run is recorded, and its recording replays to the same estimates.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use schemas::scenario::Scenario;
use world::demo::{RunOptions, run};
use world::report::RobotReport;

/// Sim time per host time for these tests: the host is shared (2 cores for several builds);
/// rendering four 768×576 cameras at 25 Hz takes about a third of a core at 1×.
const TIME_SCALE: f64 = 2.0;

/// Issue 7's targets.
const WAYPOINT_TOLERANCE_M: f64 = 0.010;
const MEAN_LOCALIZATION_TARGET_M: f64 = 0.002;
const TEST3_END_TOLERANCE_M: f64 = 0.050;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(name);
    let mut s = Scenario::load(&path).unwrap();
    s.sim.time_scale = TIME_SCALE;
    s
}

fn free_port() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    drop(l);
    format!("tcp/127.0.0.1:{port}")
}

/// The recording of a run replays to the live estimates, to the bit; and with another fusion
/// method, to other ones.
fn check_replay(path: &std::path::Path) {
    let rec = viewers::replay::read(path).unwrap();
    assert_eq!(rec.truncated, None);
    for topic in [
        "lps/robots/r1/setpoint",
        "lps/robots/r1/mission",
        "lps/fleet/inputs",
        "lps/fleet/estimates",
    ] {
        assert!(
            rec.topics.get(topic).is_some_and(|n| *n > 0),
            "{topic}: {:?}",
            rec.topics
        );
    }
    // The core's inputs and estimates are not written twice: not also as the wire's.
    for topic in [
        "lps/cameras/C1/observations",
        "lps/robots/r1/odometry",
        "lps/robots/r1/prediction",
    ] {
        assert!(!rec.topics.contains_key(topic), "{topic}: {:?}", rec.topics);
    }
    assert!(
        rec.estimates.len() > 100,
        "{} estimates",
        rec.estimates.len()
    );
    // Foxglove's own schemas, for its 3D panel: each estimate a pose, each planned path.
    let poses = rec.topics.get("/lps/r1/pose").copied().unwrap_or(0);
    assert_eq!(poses as usize, rec.estimates.len());
    assert!(
        rec.topics.get("/lps/r1/path").is_some_and(|n| *n > 0),
        "{:?}",
        rec.topics
    );
    assert_eq!(rec.topics.get("/lps/scene"), Some(&1), "the map, once");
    // The robot drawn at an estimate 100 ms or more after the last drawn.
    let robots = rec.topics.get("/lps/robots").copied().unwrap_or(0);
    let mut drawn = 0;
    let mut last: Option<u64> = None;
    for p in &rec.estimates {
        let t = p.estimate.stamp_ns;
        if last.is_none_or(|l| t < l || t - l >= viewers::record::ROBOTS_PERIOD_NS) {
            drawn += 1;
            last = Some(t);
        }
    }
    assert_eq!(robots, drawn, "the robot at 10 Hz");
    for (topic, name) in [
        ("/lps/r1/pose", "foxglove.PoseInFrame"),
        ("/lps/r1/path", "foxglove.PosesInFrame"),
        ("/lps/scene", "foxglove.SceneUpdate"),
        ("/lps/robots", "foxglove.SceneUpdate"),
    ] {
        let (schema, encoding, parses) = rec.schemas.get(topic).unwrap();
        assert_eq!(
            (schema.as_str(), encoding.as_str(), *parses),
            (name, "jsonschema", true)
        );
        let first: serde_json::Value = serde_json::from_slice(&rec.first_messages[topic]).unwrap();
        let json_schema = viewers::foxglove::schema::Schema::named(name)
            .unwrap()
            .json_schema();
        let json_schema: serde_json::Value = serde_json::from_str(json_schema).unwrap();
        if let Err(e) = lps_tests::foxglove::conforms(&json_schema, &first) {
            panic!("{topic}: not a {name}: {e}\n{first}");
        }
    }
    // The map: each wall a box, the free space an outline, each camera at its place.
    let scene: serde_json::Value =
        serde_json::from_slice(&rec.first_messages["/lps/scene"]).unwrap();
    let entities = scene["entities"].as_array().unwrap();
    assert!(
        entities
            .iter()
            .any(|e| e["id"] == "map" && !e["lines"].as_array().unwrap().is_empty())
    );
    assert!(entities.iter().any(|e| e["id"] == "camera/C1"), "{scene}");
    let first: serde_json::Value =
        serde_json::from_slice(&rec.first_messages["/lps/r1/pose"]).unwrap();
    let (x, q) = (
        &first["pose"]["position"]["x"],
        &first["pose"]["orientation"],
    );
    assert_eq!(x.as_f64(), Some(rec.estimates[0].estimate.pose.x_m));
    let norm = ["x", "y", "z", "w"]
        .iter()
        .map(|k| q[k].as_f64().unwrap().powi(2))
        .sum::<f64>();
    assert!((norm - 1.0).abs() < 1e-12, "{q}");
    let replayed = viewers::replay::replay(&rec, path, None).unwrap();
    assert_eq!(replayed.len(), rec.estimates.len());
    let d = viewers::replay::compare(&rec.estimates, &replayed);
    assert_eq!(d.identical, rec.estimates.len(), "{d:?}");
    let plane = viewers::replay::replay(&rec, path, Some(fleet::localize::Method::Plane)).unwrap();
    let d = viewers::replay::compare(&rec.estimates, &plane);
    assert!(d.compared > 100 && d.largest_position_m > 0.0, "{d:?}");
    println!(
        "replayed {} inputs to {} estimates, identical to the bit; on the beacon plane instead: \
         largest difference {:.3} mm",
        rec.steps.len(),
        replayed.len(),
        d.largest_position_m * 1e3
    );
}

async fn run_paper_test(name: &str) -> RobotReport {
    let sc = scenario(name);
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join(format!("{name}.mcap"));
    let toml = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../deploy/scenarios")
            .join(name),
    )
    .unwrap();
    let opts = RunOptions {
        web: None,
        foxglove: None,
        metrics: None,
        record: Some(viewers::record::RecordTo::scenario_run(
            &recording, toml, "default", false,
        )),
        listen: free_port(),
        progress: false,
        ros2: None,
    };
    let wall = std::time::Instant::now();
    let rec = run(&sc, &opts).await.unwrap();
    check_replay(&recording);
    let report = rec.report(&sc);
    println!("{}", report.tables());
    println!("({:.1} s wall)", wall.elapsed().as_secs_f64());
    if let Some(e) = rec
        .robots
        .get("r1")
        .and_then(|r| r.odometry_only_max_error_m())
    {
        println!(
            "largest localization error in odometry-only mode: {:.1} mm",
            e * 1000.0
        );
    }
    report.robots.into_iter().find(|r| r.robot == "r1").unwrap()
}

fn check_waypoints_and_localization(r: &RobotReport) {
    assert_eq!(r.mission, "reached", "mission of {}", r.robot);
    for w in &r.waypoints {
        assert!(
            w.error_m <= WAYPOINT_TOLERANCE_M,
            "{} passed {:.1} mm from the intended point (target ≤ 10 mm)",
            w.name,
            w.error_m * 1000.0
        );
    }
    let e = r.localization_error_m.expect("estimates recorded");
    assert!(
        e.mean <= MEAN_LOCALIZATION_TARGET_M,
        "mean localization error {:.2} mm (target ≤ 2 mm)",
        e.mean * 1000.0
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn test1_straight_line_passes_within_10_mm_with_2_mm_localization() {
    let r = run_paper_test("paper-test1.toml").await;
    assert_eq!(r.waypoints.len(), 1);
    check_waypoints_and_localization(&r);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn test2_square_passes_every_corner_within_10_mm_with_2_mm_localization() {
    let r = run_paper_test("paper-test2.toml").await;
    assert_eq!(r.waypoints.len(), 4);
    check_waypoints_and_localization(&r);
    // Seen by C1 and C2 all the way, on the paper's shared trigger: its fixes fuse both.
    let fused = r
        .mode_fraction
        .fused_where_two_see
        .expect("seen by two cameras");
    assert!(
        fused >= 0.9,
        "{:.1} % of the estimates fused two views",
        100.0 * fused
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn test3_reaches_the_corridor_end_within_50_mm_after_odometry_only_stretch() {
    let r = run_paper_test("paper-test3.toml").await;
    assert_eq!(r.mission, "reached");
    let end = r.waypoints.last().expect("the goal's reading");
    assert!(
        end.error_m <= TEST3_END_TOLERANCE_M,
        "end point reached {:.1} mm from the intended (target ≤ 50 mm)",
        end.error_m * 1000.0
    );
    assert!(
        r.mode_fraction.odometry_only > 0.0,
        "the uncovered corridor stretch should show as odometry-only time: {:?}",
        r.mode_fraction
    );
}
