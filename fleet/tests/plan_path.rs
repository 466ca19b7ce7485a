//! Map, grid, A*, waypoints, spline and speed profile together (`fleet::plan::plan_path`,
//! `plan_mission`, `validate_mission`) on a small building: a 6 × 4 m room with a box in it,
//! a door onto a 14 × 1.5 m corridor.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fleet::plan::{
    GridMap, Knots, Map, PlannerConfig, Refusal, Region, RegionKind, SpeedLimits, plan_mission,
    plan_path, validate_mission,
};
use nalgebra::{Point2, Vector3};
use schemas::messages::Mission;

const RESOLUTION_M: f64 = 0.025;
const ROBOT_RADIUS_M: f64 = 0.2;

fn p(x: f64, y: f64) -> Point2<f64> {
    Point2::new(x, y)
}

fn building() -> GridMap {
    let map = Map::new(vec![
        Region::rectangle(RegionKind::Free, p(0.0, 0.0), p(6.0, 4.0)),
        Region::rectangle(RegionKind::Free, p(6.0, 1.0), p(20.0, 2.5)),
        Region::rectangle(RegionKind::Obstacle, p(2.5, 1.5), p(3.5, 2.5)),
        // A closet with no door.
        Region::rectangle(RegionKind::Free, p(0.0, 5.0), p(2.0, 6.0)),
    ])
    .unwrap();
    GridMap::new(map, RESOLUTION_M, ROBOT_RADIUS_M).unwrap()
}

fn config() -> PlannerConfig {
    PlannerConfig {
        knots: Knots::Uniform,
        limits: SpeedLimits {
            cruise_mps: 0.3,
            max_wheel_speed_mps: 0.5,
            max_accel_mps2: 0.5,
            max_lateral_accel_mps2: 0.3,
            wheel_base_m: 0.3,
        },
    }
}

/// Distance from `q` to the nearest wall or obstacle edge of the building.
fn clearance(map: &GridMap, q: &Point2<f64>) -> f64 {
    let mut best = f64::INFINITY;
    // Probe a ring of directions for the first non-free point.
    for k in 0..72 {
        let a = k as f64 * std::f64::consts::PI / 36.0;
        let dir = nalgebra::Vector2::new(a.cos(), a.sin());
        let mut r = 0.0;
        while r < 1.0 && map.map().is_free(&(q + dir * r)) {
            r += 0.002;
        }
        best = best.min(r);
    }
    best
}

#[test]
fn path_goes_around_the_obstacle_with_the_robot_radius_clear() {
    let grid = building();
    let start = Vector3::new(1.0, 2.0, 0.0);
    let goal = p(5.0, 2.0);
    let plan = plan_path(&grid, &start, 0.0, &[], &goal, Some(0.0), &config()).unwrap();
    // The straight line crosses the box: the path must not.
    assert!(plan.waypoints.len() >= 3, "{:?}", plan.waypoints);
    let mut min_clear = f64::INFINITY;
    for s in plan.path.samples.iter().step_by(4) {
        assert!(
            !grid.map().in_obstacle(&s.point),
            "through the box at {}",
            s.point
        );
        min_clear = min_clear.min(clearance(&grid, &s.point));
    }
    assert!(
        min_clear >= ROBOT_RADIUS_M - RESOLUTION_M,
        "closest approach {min_clear} m"
    );
    let end = plan.path.end().unwrap();
    assert!((end.point - goal).norm() < 1e-9);
    // A few waypoints, not the grid's hundreds.
    assert!(
        plan.waypoints.len() <= 6,
        "{} waypoints",
        plan.waypoints.len()
    );
    // Not much longer than the grid path.
    assert!(plan.path.length_m() < 1.2 * plan.grid_length_m);
}

#[test]
fn path_through_the_door_into_the_corridor() {
    let grid = building();
    let start = Vector3::new(0.5, 0.5, 0.0);
    let goal = p(19.0, 1.75);
    let plan = plan_path(&grid, &start, 0.0, &[], &goal, None, &config()).unwrap();
    for s in &plan.path.samples {
        assert!(!grid.is_blocked(&s.point), "blocked at {}", s.point);
    }
    assert!(plan.path.length_m() > 18.0);
}

#[test]
fn mission_passes_through_its_via_points_and_ends_with_its_heading() {
    let grid = building();
    let mut mission = Mission::to([5.0, 3.5]);
    mission.via = vec![[1.0, 3.5], [4.5, 0.5]];
    mission.heading_rad = Some(std::f64::consts::FRAC_PI_2);
    let plan = plan_mission(
        &grid,
        &Vector3::new(0.5, 0.5, 0.0),
        0.0,
        &mission,
        &config(),
    )
    .unwrap();
    for v in &mission.via {
        let v = p(v[0], v[1]);
        assert!(
            plan.waypoints.iter().any(|w| (w - v).norm() < 1e-9),
            "via {v} not a waypoint"
        );
    }
    assert!((plan.spline.end_heading_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    for s in &plan.path.samples {
        assert!(!grid.is_blocked(&s.point), "blocked at {}", s.point);
    }
}

#[test]
fn speed_profile_respects_cruise_curvature_and_acceleration_and_stops_at_the_goal() {
    let grid = building();
    let cfg = config();
    let mut mission = Mission::to([5.0, 3.0]);
    mission.speed_mps = Some(0.25);
    let plan = plan_mission(&grid, &Vector3::new(1.0, 1.0, 0.0), 0.1, &mission, &cfg).unwrap();
    let s = &plan.path.samples;
    assert!(
        (s[0].speed_mps - 0.1).abs() < 1e-12,
        "starts at the current speed"
    );
    assert_eq!(s[s.len() - 1].speed_mps, 0.0);
    for w in s.windows(2) {
        let v = w[0].speed_mps;
        assert!(v <= 0.25 + 1e-12, "over the mission's cruise speed: {v}");
        let k = w[0].curvature_per_m.abs();
        assert!(v * v * k <= cfg.limits.max_lateral_accel_mps2 + 1e-9);
        assert!(v * (1.0 + k * cfg.limits.wheel_base_m / 2.0) <= 0.5 + 1e-9);
        let ds = w[1].s_m - w[0].s_m;
        let accel = (w[1].speed_mps.powi(2) - v * v) / (2.0 * ds);
        assert!(
            accel.abs() <= cfg.limits.max_accel_mps2 + 1e-6,
            "accel {accel}"
        );
    }
    assert!(plan.path.duration_s() > plan.path.length_m() / 0.25);
}

#[test]
fn goal_in_a_wall_or_off_the_map_is_refused_with_the_reason() {
    let grid = building();
    let cases: [([f64; 2], &str); 5] = [
        ([30.0, 1.0], "off the map"),
        ([3.0, 2.0], "inside an obstacle"),
        ([10.0, 3.5], "in a wall"),
        ([5.95, 3.0], "closer than the robot's radius"),
        ([f64::NAN, 0.0], "not finite"),
    ];
    for (goal, why) in cases {
        let err = validate_mission(&grid, &Mission::to(goal)).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("goal") && msg.contains(why), "{goal:?}: {msg}");
    }
    let mut via_bad = Mission::to([5.0, 2.0]);
    via_bad.via = vec![[1.0, 1.0], [3.0, 2.0]];
    let err = validate_mission(&grid, &via_bad).unwrap_err();
    assert!(matches!(err, Refusal::InObstacle { ref what, .. } if what == "via point 1"));
    assert!(validate_mission(&grid, &Mission::to([5.0, 3.0])).is_ok());
}

#[test]
fn unreachable_goal_is_refused() {
    let grid = building();
    let err = plan_mission(
        &grid,
        &Vector3::new(1.0, 1.0, 0.0),
        0.0,
        &Mission::to([1.0, 5.5]),
        &config(),
    )
    .unwrap_err();
    assert!(matches!(err, Refusal::Unreachable { .. }), "{err}");
    assert!(err.to_string().contains("no path"));
}

#[test]
fn robot_parked_near_a_wall_can_leave() {
    let grid = building();
    // 10 cm from the south wall: inside the 20 cm margin, but on free floor.
    let start = Vector3::new(3.0, 0.1, 0.0);
    assert!(grid.is_blocked(&p(3.0, 0.1)));
    let plan = plan_path(&grid, &start, 0.0, &[], &p(5.0, 3.0), None, &config()).unwrap();
    let first_clear = plan
        .path
        .samples
        .iter()
        .position(|s| !grid.is_blocked(&s.point))
        .unwrap();
    // Once out of the margin it stays out.
    assert!(
        plan.path.samples[first_clear..]
            .iter()
            .all(|s| !grid.is_blocked(&s.point))
    );
    // A robot inside the box is refused.
    let err = plan_path(
        &grid,
        &Vector3::new(3.0, 2.0, 0.0),
        0.0,
        &[],
        &p(5.0, 3.0),
        None,
        &config(),
    )
    .unwrap_err();
    assert!(matches!(err, Refusal::StartNotFree { .. }));
}

#[test]
fn grid_refuses_bad_parameters() {
    let map = Map::new(vec![Region::rectangle(
        RegionKind::Free,
        p(0.0, 0.0),
        p(1.0, 1.0),
    )])
    .unwrap();
    let err = GridMap::new(map.clone(), 0.0, 0.2).unwrap_err();
    assert!(err.to_string().contains("resolution_m"), "{err}");
    assert!(GridMap::new(map, 0.05, f64::NAN).is_err());
    assert!(
        Map::new(vec![Region::rectangle(
            RegionKind::Obstacle,
            p(0.0, 0.0),
            p(1.0, 1.0)
        )])
        .is_err()
    );
}
