//! The paper's three tests (§6, Tables 1 and 2, Figs. 14–16) end to end through the embedded
//! system ([`deploy::world::World`]): simulated cameras and robot, edges, fleet fusion and EKF,
//! guidance and setpoints over Zenoh on loopback, the sim clock accelerated. Each test reads the
//! run as `lps demo` does ([`deploy::demo`], [`deploy::report`]) and checks the guidance targets:
//! tests 1 and 2, every waypoint passed within 10 mm and mean localization error ≤ 2 mm; test 3,
//! the end reached within 50 mm after the corridor stretch no camera sees, that stretch visible
//! as odometry-only time.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use deploy::demo::{RunOptions, run};
use deploy::report::RobotReport;
use schemas::scenario::Scenario;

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

async fn run_paper_test(name: &str) -> RobotReport {
    let sc = scenario(name);
    let opts = RunOptions {
        web: None,
        listen: free_port(),
        progress: false,
        ros2: None,
    };
    let wall = std::time::Instant::now();
    let rec = run(&sc, &opts).await.unwrap();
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
