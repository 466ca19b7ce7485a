//! Scenario files: the shipped scenarios load and describe the paper's coverage; the traffic
//! scenarios place their robots and goals as they say, clear of the walls and seen by a
//! camera; bad files give errors naming the file, the line and the field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nalgebra::{Point2, Point3};
use schemas::scenario::{Scenario, ScenarioError};

/// Margin (pixels) a beacon's centre must keep from the image edge to count as seen: the T's
/// arms (10 cm at ≥ 2.5 m, f ≈ 750 px) reach ~30 px from C.
const MARGIN_PX: f64 = 30.0;

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios")
}

fn load(name: &str) -> Scenario {
    Scenario::load(&scenarios_dir().join(name)).unwrap_or_else(|e| panic!("{e}"))
}

fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(Path::new("bad.toml"), text)
}

/// Points every 5 cm along a polyline, at the beacon height.
fn along(points: &[[f64; 2]]) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = (len / 0.05).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            out.push(Point3::new(
                a[0] + (b[0] - a[0]) * t,
                a[1] + (b[1] - a[1]) * t,
                0.30,
            ));
        }
    }
    out
}

#[test]
fn every_shipped_scenario_loads() {
    let mut names: Vec<_> = std::fs::read_dir(scenarios_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 4, "{names:?}");
    for path in names {
        let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!s.robots.is_empty(), "{}", path.display());
        assert!(!s.cameras.is_empty(), "{}", path.display());
        assert!(s.cameras.iter().all(|c| c.camera_from_world.is_some()));
    }
}

#[test]
fn paper_scenarios_follow_the_papers_routes_at_0_3_mps() {
    let t1 = load("paper-test1.toml");
    assert_eq!(t1.missions[0].waypoints, vec![[3.2, -0.4]]);
    assert_eq!(
        (t1.robots[0].start.x_m, t1.robots[0].start.y_m),
        (0.0, -0.4)
    );
    let t2 = load("paper-test2.toml");
    assert_eq!(
        t2.missions[0].waypoints,
        vec![[2.8, 0.0], [2.8, -1.6], [0.0, -1.6], [0.0, 0.0]]
    );
    let t3 = load("paper-test3.toml");
    assert_eq!(t3.missions[0].waypoints.last(), Some(&[20.0, -1.5]));
    for s in [&t1, &t2, &t3] {
        assert_eq!(s.missions[0].speed_mps, Some(0.3));
        let names: Vec<_> = s.cameras.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["C1", "C2", "C3", "C4"]);
        let c1 = s.cameras[0].centre_in_world().unwrap();
        assert!((c1 - Point3::new(-1.8, 1.8, 2.6)).norm() < 1e-9);
    }
}

#[test]
fn test2_square_is_seen_by_two_cameras_all_the_way() {
    let s = load("paper-test2.toml");
    let route = along(&[[0.0, 0.0], [2.8, 0.0], [2.8, -1.6], [0.0, -1.6], [0.0, 0.0]]);
    for p in &route {
        let n = s.cameras_seeing(p, MARGIN_PX).len();
        assert!(n >= 2, "({:.2}, {:.2}) seen by {n} cameras", p.x, p.y);
    }
}

#[test]
fn the_scale_building_has_fifty_robots_each_seen_where_it_stands() {
    let s = load("scale-50x16.toml");
    assert_eq!((s.robots.len(), s.cameras.len()), (50, 16));
    let mut two = 0;
    for r in &s.robots {
        let p = Point3::new(r.start.x_m, r.start.y_m, 0.30);
        let n = s.cameras_seeing(&p, MARGIN_PX).len();
        assert!(n >= 1, "{} at ({}, {}) seen by no camera", r.id, p.x, p.y);
        two += usize::from(n >= 2);
    }
    assert!(
        two >= 25,
        "only {two} of 50 robots seen by two cameras or more"
    );
}

#[test]
fn test3_route_passes_stretches_seen_by_two_one_and_no_camera() {
    let s = load("paper-test3.toml");
    let mut pts = vec![[0.0, 0.0]];
    pts.extend(s.missions[0].waypoints.iter().copied());
    let route = along(&pts);
    let counts: Vec<usize> = route
        .iter()
        .map(|p| s.cameras_seeing(p, MARGIN_PX).len())
        .collect();
    // Stretches of at least 0.5 m (10 samples) of each kind.
    for want in [2, 1, 0] {
        let longest = counts
            .split(|&c| c != want)
            .map(|run| run.len())
            .max()
            .unwrap_or(0);
        assert!(
            longest >= 10,
            "no 0.5 m stretch seen by {want} cameras: {counts:?}"
        );
    }
    // The uncovered stretch lies in the corridor, between C3's and C4's views.
    let uncovered: Vec<f64> = route
        .iter()
        .zip(&counts)
        .filter(|(p, c)| **c == 0 && p.x > 8.0)
        .map(|(p, _)| p.x)
        .collect();
    assert!(!uncovered.is_empty());
}

#[test]
fn walls_hide_the_corridor_from_the_room_cameras() {
    let s = load("paper-test3.toml");
    let deep = Point3::new(10.0, -1.5, 0.3);
    let seeing = s.cameras_seeing(&deep, MARGIN_PX);
    assert_eq!(seeing, vec![2], "only C3 (index 2) looks down the corridor");
}

const GOOD: &str = r#"
name = "t"
[map]
[[map.free_space]]
name = "room"
polygon = [[0, 0], [4, 0], [4, 4], [0, 4]]
[[robots]]
id = "r1"
beacon = { stem_m = 0.1, half_bar_m = 0.06 }
start = [1.0, 1.0, 0.0]
wheel_base_m = 0.38
wheel_radius_m = 0.08
max_speed_mps = 0.5
max_accel_mps2 = 0.5
[[missions]]
robot = "r1"
waypoints = [[3.0, 3.0]]
"#;

#[test]
fn a_minimal_scenario_takes_the_documented_defaults() {
    let s = parse(GOOD).unwrap();
    assert_eq!(s.sim.frame_rate_hz, 25.0);
    assert_eq!(s.sim.control_rate_hz, 20.0);
    assert!(s.sim.physics_rate_hz >= 200.0);
    assert_eq!(s.robots[0].beacon.height_m(), 0.30);
    assert_eq!(s.missions[0].to_mission(None).goal, [3.0, 3.0]);
}

#[test]
fn negative_wheel_base_names_the_field_and_its_line() {
    let text = GOOD.replace("wheel_base_m = 0.38", "wheel_base_m = -0.38");
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("robots[0].wheel_base_m"));
    let line = text
        .lines()
        .position(|l| l.starts_with("wheel_base_m"))
        .unwrap()
        + 1;
    assert_eq!(e.line(), Some(line));
    let msg = e.to_string();
    assert!(
        msg.starts_with(&format!("bad.toml:{line}: field `robots[0].wheel_base_m`")),
        "{msg}"
    );
}

#[test]
fn misspelt_key_is_refused_with_its_line() {
    let text = GOOD.replace("max_speed_mps", "max_sped_mps");
    let e = parse(&text).unwrap_err();
    let line = text
        .lines()
        .position(|l| l.starts_with("max_sped_mps"))
        .unwrap()
        + 1;
    assert_eq!(e.line(), Some(line), "{e}");
    assert!(e.to_string().contains("max_sped_mps"), "{e}");
}

#[test]
fn wrong_type_names_the_field() {
    let text = GOOD.replace("wheel_radius_m = 0.08", "wheel_radius_m = \"big\"");
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("robots[0].wheel_radius_m"), "{e}");
}

#[test]
fn mission_for_an_unknown_robot_is_refused() {
    let text = GOOD.replace("robot = \"r1\"", "robot = \"r9\"");
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("missions[0].robot"), "{e}");
    assert!(e.line().is_some());
}

#[test]
fn waypoint_outside_free_space_is_refused() {
    let text = GOOD.replace(
        "waypoints = [[3.0, 3.0]]",
        "waypoints = [[3.0, 3.0], [9.0, 1.0]]",
    );
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("missions[0].waypoints[1]"), "{e}");
}

#[test]
fn physics_rate_below_200_hz_is_refused() {
    let text = GOOD.replace(
        "name = \"t\"",
        "name = \"t\"\n[sim]\nphysics_rate_hz = 100.0",
    );
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("sim.physics_rate_hz"), "{e}");
    assert_eq!(e.line(), Some(4));
}

#[test]
fn camera_without_mounting_is_refused() {
    let text = format!(
        "{GOOD}\n[[cameras]]\nname = \"c1\"\nwidth = 768\nheight = 576\nfx = 740.0\nfy = 740.0\n"
    );
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("cameras[0].position"), "{e}");
}

#[test]
fn an_unsurveyed_and_knocked_camera_is_hidden_from_the_system_and_turned_in_the_simulation() {
    let camera = "[[cameras]]\nname = \"c1\"\nwidth = 768\nheight = 576\nfx = 740.0\nfy = 740.0\n\
                  position = [0, 0, 2.5]\nlook_at = [2, 2, 0]\nsurveyed = false\n";
    let text = format!("{GOOD}\n{camera}knock = {{ at_s = 20.0, deg = 0.3 }}\n");
    let s = parse(&text).unwrap();
    assert_eq!(s.unsurveyed, ["c1"]);
    assert!(
        s.cameras[0].camera_from_world.is_some(),
        "the simulation mounts it"
    );
    assert_eq!(s.system_cameras()[0].camera_from_world, None);
    let k = &s.knocks[0];
    assert_eq!((k.camera.as_str(), k.at_s), ("c1", 20.0));
    let turned = k.knocked(&s.cameras[0]);
    let (a, b) = (turned.pose().unwrap(), s.cameras[0].pose().unwrap());
    let angle = (a.rotation * b.rotation.inverse()).angle().to_degrees();
    assert!((angle - 0.3).abs() < 1e-9, "turned by {angle}°");
    let moved =
        (turned.centre_in_world().unwrap() - s.cameras[0].centre_in_world().unwrap()).norm();
    assert!(moved < 1e-12, "about its optical centre: moved {moved} m");
    let e = parse(&format!(
        "{GOOD}\n{camera}knock = {{ at_s = 1.0, deg = 0.3, axis = [0, 0, 0] }}\n"
    ))
    .unwrap_err();
    assert_eq!(e.field(), Some("cameras[0].knock.axis"), "{e}");
}

#[test]
fn camera_file_is_read_relative_to_the_scenario() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("c1.json"),
        r#"{"camera_name": "c1", "image_width": 768, "image_height": 576,
            "camera_matrix": {"rows": 3, "cols": 3, "data": [740, 0, 383.5, 0, 740, 287.5, 0, 0, 1]}}"#,
    )
    .unwrap();
    let text = format!(
        "{GOOD}\n[[cameras]]\nname = \"C1\"\nfile = \"c1.json\"\nposition = [0.1, 0.1, 2.5]\nlook_at = [2, 2, 0]\n"
    );
    let path = dir.path().join("s.toml");
    std::fs::write(&path, text).unwrap();
    let s = Scenario::load(&path).unwrap();
    assert_eq!(s.cameras[0].name, "C1");
    assert_eq!(s.cameras[0].intrinsics.fx, 740.0);
    let centre = s.cameras[0].centre_in_world().unwrap();
    assert!((centre - Point3::new(0.1, 0.1, 2.5)).norm() < 1e-9);
}

#[test]
fn too_similar_beacons_are_refused() {
    let text = GOOD.replace(
        "[[missions]]",
        "[[robots]]\nid = \"r2\"\nbeacon = { stem_m = 0.105, half_bar_m = 0.06 }\nstart = [2.0, 1.0, 0.0]\nwheel_base_m = 0.38\nwheel_radius_m = 0.08\nmax_speed_mps = 0.5\nmax_accel_mps2 = 0.5\n[[missions]]",
    );
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("robots"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// The traffic scenarios (multi-robot planning: tests/src/traffic.rs runs them without cameras).
// ---------------------------------------------------------------------------------------------

const TRAFFIC: [&str; 4] = [
    "traffic-swap.toml",
    "traffic-corridor.toml",
    "traffic-crossing.toml",
    "traffic-fleet8.toml",
];

/// The robot radius the fleet plans with (`fleet::missions::DEFAULT_ROBOT_RADIUS_M`).
const ROBOT_RADIUS_M: f64 = 0.25;

fn segment_distance_m(p: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// Distance from a free point to the nearest wall or obstacle edge, metres (0 when not free).
fn clearance_m(s: &Scenario, p: &Point2<f64>) -> f64 {
    if !s.map.is_free(p) {
        return 0.0;
    }
    let walls = s
        .map
        .walls
        .iter()
        .map(|w| segment_distance_m(p, &w.a, &w.b));
    let obstacles = s.map.obstacles.iter().flat_map(|o| {
        let poly = &o.region.polygon;
        (0..poly.len()).map(move |i| segment_distance_m(p, &poly[i], &poly[(i + 1) % poly.len()]))
    });
    walls.chain(obstacles).fold(f64::INFINITY, f64::min)
}

fn start_of(s: &Scenario, robot: &str) -> [f64; 2] {
    let r = s.robot(robot).unwrap();
    [r.start.x_m, r.start.y_m]
}

#[test]
fn traffic_scenarios_load_with_every_start_and_waypoint_clear_of_the_walls() {
    for name in TRAFFIC {
        let s = load(name);
        for (i, r) in s.robots.iter().enumerate() {
            assert_eq!(r.id, format!("r{}", i + 1), "{name}");
            assert_eq!(
                (r.wheel_base_m, r.max_speed_mps, r.max_accel_mps2),
                (0.38, 0.5, 0.5),
                "{name} {}",
                r.id
            );
            let p = Point2::new(r.start.x_m, r.start.y_m);
            let c = clearance_m(&s, &p);
            assert!(
                c >= ROBOT_RADIUS_M,
                "{name}: {} starts {c:.2} m from a wall",
                r.id
            );
        }
        assert!(!s.missions.is_empty(), "{name}");
        for (i, m) in s.missions.iter().enumerate() {
            for w in &m.waypoints {
                let c = clearance_m(&s, &Point2::new(w[0], w[1]));
                assert!(
                    c >= ROBOT_RADIUS_M,
                    "{name}: mission {i} point {w:?} {c:.2} m from a wall"
                );
            }
            // Nobody is sent to where another robot starts (the corridor's starts are 0.3 m
            // from the other robot's goal).
            let goal = Point2::from(*m.waypoints.last().unwrap());
            for r in s.robots.iter().filter(|r| r.id != m.robot) {
                let d = (goal - Point2::from(start_of(&s, &r.id))).norm();
                assert!(
                    d >= 0.3 - 1e-9,
                    "{name}: {}'s goal on {}'s start",
                    m.robot,
                    r.id
                );
            }
        }
    }
}

#[test]
fn traffic_swap_sends_three_robots_each_way_through_a_one_lane_corridor() {
    let s = load("traffic-swap.toml");
    assert_eq!(s.robots.len(), 6);
    assert_eq!(s.missions.len(), 6);
    let corridor = s
        .map
        .free_space
        .iter()
        .find(|r| r.name == "corridor")
        .unwrap();
    let ys: Vec<f64> = corridor.polygon.iter().map(|p| p.y).collect();
    let width_m =
        ys.iter().cloned().fold(f64::MIN, f64::max) - ys.iter().cloned().fold(f64::MAX, f64::min);
    // Room for one robot (0.5 m), not for two side by side (1.0 m).
    assert!(
        width_m > 2.0 * ROBOT_RADIUS_M && width_m < 4.0 * ROBOT_RADIUS_M,
        "{width_m}"
    );
    let goals: Vec<Point2<f64>> = s
        .missions
        .iter()
        .map(|m| Point2::from(*m.waypoints.last().unwrap()))
        .collect();
    for (i, m) in s.missions.iter().enumerate() {
        assert_eq!(m.start_s, 0.0);
        let west_start = start_of(&s, &m.robot)[0] < 5.0;
        assert_eq!(
            goals[i].x < 5.0,
            !west_start,
            "{} stays in its room",
            m.robot
        );
        assert!(clearance_m(&s, &goals[i]) >= 0.5, "{:?}", goals[i]);
        for (j, g) in goals.iter().enumerate().skip(i + 1) {
            assert!(
                (goals[i] - g).norm() >= 0.9 - 1e-9,
                "goals {i} and {j} closer than 0.9 m"
            );
        }
    }
    let west = s.robots.iter().filter(|r| r.start.x_m < 5.0).count();
    assert_eq!(west, 3);
}

#[test]
fn traffic_fleet8_spreads_eight_robots_over_room_and_corridor() {
    let s = load("traffic-fleet8.toml");
    assert_eq!(s.robots.len(), 8);
    assert_eq!(s.sim.duration_s, Some(600.0));
    for (i, a) in s.robots.iter().enumerate() {
        assert!(
            s.missions.iter().any(|m| m.robot == a.id),
            "{} has no mission",
            a.id
        );
        for b in &s.robots[i + 1..] {
            let d = (Point2::from(start_of(&s, &a.id)) - Point2::from(start_of(&s, &b.id))).norm();
            assert!(d >= 1.0, "{} and {} start {d:.2} m apart", a.id, b.id);
        }
    }
    let in_corridor = s.robots.iter().filter(|r| r.start.x_m > 4.9).count();
    assert!((2..=6).contains(&in_corridor), "{in_corridor}");
}

/// The route a robot drives, as a polyline of the points it passes (its start, then its
/// waypoints); in the two-room building through the doorways' fronts.
fn route(s: &Scenario, m: &schemas::scenario::MissionSpec) -> Vec<[f64; 2]> {
    let mut pts = vec![start_of(s, &m.robot)];
    if s.name == "traffic-swap" {
        let (west, east) = ([2.75, 1.5], [7.25, 1.5]);
        if pts[0][0] < 5.0 {
            pts.extend([west, east]);
        } else {
            pts.extend([east, west]);
        }
    }
    pts.extend(m.waypoints.iter().copied());
    pts
}

#[test]
fn traffic_scenarios_see_every_start_and_route_with_a_camera() {
    for name in TRAFFIC {
        let s = load(name);
        let mut by_count = [0usize; 3];
        for m in &s.missions {
            for p in along(&route(&s, m)) {
                let n = s.cameras_seeing(&p, MARGIN_PX).len();
                assert!(
                    n >= 1,
                    "{name}: {}'s route at ({:.2}, {:.2}) seen by no camera",
                    m.robot,
                    p.x,
                    p.y
                );
                by_count[n.min(2)] += 1;
            }
        }
        println!(
            "{name}: route points seen by 1 camera {}, by 2 or more {}",
            by_count[1], by_count[2]
        );
    }
    // Head-on in the corridor, the robots pass side by side: the whole lane band is seen.
    let s = load("traffic-corridor.toml");
    for y in [-2.0, -1.5, -1.0] {
        for p in along(&[[6.0, y], [20.0, y]]) {
            assert!(
                !s.cameras_seeing(&p, MARGIN_PX).is_empty(),
                "({:.2}, {y}) unseen",
                p.x
            );
        }
    }
}
