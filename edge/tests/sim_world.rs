//! A scenario's simulated cameras: which cameras see a robot, occlusion by walls, one
//! trigger, reproducible frames.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use edge::sim::{RobotView, SimWorld};
use image::GrayImage;
use nalgebra::Point3;
use schemas::geometry::Pose2;
use schemas::messages::SimTruth;
use schemas::scenario::Scenario;

fn paper(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn at(x: f64, y: f64, yaw: f64) -> RobotView {
    RobotView {
        pose: Pose2 {
            x_m: x,
            y_m: y,
            yaw_rad: yaw,
        },
        v_mps: 0.0,
        omega_rad_s: 0.0,
    }
}

/// Pixels at least `level` within `half` px of `p`.
fn bright_near(img: &GrayImage, p: (f64, f64), half: i64, level: u8) -> usize {
    let mut n = 0;
    for y in (p.1 as i64 - half)..=(p.1 as i64 + half) {
        for x in (p.0 as i64 - half)..=(p.0 as i64 + half) {
            if x >= 0
                && y >= 0
                && x < img.width() as i64
                && y < img.height() as i64
                && img.get_pixel(x as u32, y as u32).0[0] >= level
            {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn robot_at_test2_start_appears_in_c1_and_c2_only() {
    let s = paper("paper-test2.toml");
    let world = SimWorld::new(&s).unwrap();
    let robots = world.start_views();
    let c = Point3::new(0.0, 0.0, 0.30);
    for (i, camera) in s.cameras.iter().enumerate() {
        let frame = world.render(i, 0, &robots).unwrap();
        let discs = world.visible_discs(i, &robots).unwrap();
        let in_view = camera
            .project(&c)
            .map(|p| camera.contains_pixel(&p))
            .unwrap_or(false);
        if i < 2 {
            assert!(in_view, "{} must see the start", camera.name);
            let p = camera.project(&c).unwrap();
            assert!(
                bright_near(&frame, (p.x, p.y), 3, 200) >= 3,
                "{}: no beacon",
                camera.name
            );
            assert_eq!(discs.len(), 4);
        } else {
            // C3 and C4 look down the corridor: no disc is bright in their frames.
            let peak = frame.as_raw().iter().max().copied().unwrap();
            assert!(peak < 200, "{}: peak {peak}", camera.name);
        }
    }
}

#[test]
fn a_wall_between_camera_and_robot_hides_the_beacon() {
    let open = r#"
name = "wall"
[map]
[[map.free_space]]
name = "room"
polygon = [[0, 0], [6, 0], [6, 4], [0, 4]]
[[cameras]]
name = "c1"
width = 768
height = 576
fx = 748.0
fy = 759.0
position = [0.2, 2.0, 2.5]
look_at = [4.0, 2.0, 0.3]
[[robots]]
id = "r1"
beacon = { stem_m = 0.1, half_bar_m = 0.06 }
start = [4.0, 2.0, 0.0]
wheel_base_m = 0.38
wheel_radius_m = 0.08
max_speed_mps = 0.5
max_accel_mps2 = 0.5
"#;
    let walled = open.replace(
        "[[cameras]]",
        "[[map.walls]]\nfrom = [2.0, 0.0]\nto = [2.0, 4.0]\n[[cameras]]",
    );
    let s_open = Scenario::from_toml_str(Path::new("open.toml"), open).unwrap();
    let s_wall = Scenario::from_toml_str(Path::new("wall.toml"), &walled).unwrap();
    let w_open = SimWorld::new(&s_open).unwrap();
    let w_wall = SimWorld::new(&s_wall).unwrap();
    let robots = vec![("r1".to_string(), at(4.0, 2.0, 0.0))];
    assert_eq!(w_open.visible_discs(0, &robots).unwrap().len(), 4);
    assert!(w_wall.visible_discs(0, &robots).unwrap().is_empty());
    let seen = w_open.render(0, 3, &robots).unwrap();
    let hidden = w_wall.render(0, 3, &robots).unwrap();
    let empty = w_wall.render(0, 3, &[]).unwrap();
    assert_eq!(hidden.as_raw(), empty.as_raw());
    assert_ne!(seen.as_raw(), empty.as_raw());
}

#[test]
fn the_same_scenario_gives_the_same_frames_and_each_frame_its_own_noise() {
    let s = paper("demo.toml");
    let a = SimWorld::new(&s).unwrap();
    let b = SimWorld::new(&s).unwrap();
    let robots = a.start_views();
    let fa = a.render_all(5, &robots).unwrap();
    let fb = b.render_all(5, &robots).unwrap();
    assert_eq!(fa, fb);
    let next = a.render(0, 6, &robots).unwrap();
    assert_ne!(fa[0].as_raw(), next.as_raw());
    assert_ne!(a.frame_seed(0, 5), a.frame_seed(1, 5));
}

#[test]
fn all_cameras_share_one_trigger_at_the_frame_rate() {
    let s = paper("paper-test1.toml");
    let world = SimWorld::new(&s).unwrap();
    assert_eq!(world.frame_period_ns(), 40_000_000, "25 Hz");
    assert_eq!(world.trigger_time_ns(25), 1_000_000_000);
    assert_eq!(world.frame_at(1_039_999_999), 25);
}

#[test]
fn truth_message_becomes_a_moving_view() {
    let s = paper("paper-test1.toml");
    let world = SimWorld::new(&s).unwrap();
    let truth = SimTruth {
        robot: "r1".into(),
        stamp_ns: 0,
        pose: Pose2 {
            x_m: 1.0,
            y_m: -0.4,
            yaw_rad: 0.0,
        },
        v_left_mps: 0.28,
        v_right_mps: 0.32,
    };
    let view = world.view_from_truth(&truth).unwrap();
    assert!((view.v_mps - 0.30).abs() < 1e-12);
    assert!((view.omega_rad_s - 0.04 / 0.38).abs() < 1e-12);
    let unknown = SimTruth {
        robot: "r9".into(),
        ..truth
    };
    assert!(world.view_from_truth(&unknown).is_err());
}

#[test]
fn a_window_behind_a_wall_does_not_light_the_frame() {
    // A room split by a wall; a window on the far side's wall, facing the camera's side.
    let text = |wall: &str| {
        format!(
            r#"
name = "window"
[lighting]
ambient = 10.0
[[lighting.spots]]
kind = "window"
centre = [5.0, 2.0, 1.5]
normal = [-1.0, 0.0, 0.0]
radius_m = 0.4
level = 80.0
[map]
[[map.free_space]]
name = "room"
polygon = [[0, 0], [5, 0], [5, 4], [0, 4]]
{wall}
[[cameras]]
name = "c1"
width = 768
height = 576
fx = 748.0
fy = 759.0
position = [0.2, 2.0, 2.0]
look_at = [5.0, 2.0, 1.5]
"#
        )
    };
    let open = Scenario::from_toml_str(Path::new("o.toml"), &text("")).unwrap();
    let walled = Scenario::from_toml_str(
        Path::new("w.toml"),
        &text("[[map.walls]]\nfrom = [2.5, 0.0]\nto = [2.5, 4.0]"),
    )
    .unwrap();
    let max = |s: &Scenario| {
        let world = SimWorld::new(s).unwrap();
        let signal = world.cameras()[0].signal(&[]).unwrap();
        signal.data.iter().copied().fold(0.0f32, f32::max)
    };
    assert!(max(&open) > 60.0, "the window lights the open room");
    assert_eq!(
        max(&walled),
        10.0,
        "behind the wall only the ambient is left"
    );
}

#[test]
fn truth_board_carries_each_robot_to_the_capture_time_and_drops_stale_ones() {
    use edge::sim::TruthBoard;
    let s = paper("demo.toml");
    let world = SimWorld::new(&s).unwrap();
    let mut board = TruthBoard::new();
    let truth = |robot: &str, stamp_ns: u64, x: f64| SimTruth {
        robot: robot.into(),
        stamp_ns,
        pose: Pose2 {
            x_m: x,
            y_m: 0.0,
            yaw_rad: 0.0,
        },
        v_left_mps: 0.3,
        v_right_mps: 0.3,
    };
    board.update(truth("r1", 1_000_000_000, 1.0));
    board.update(truth("r1", 900_000_000, 0.5)); // older: ignored
    board.update(truth("r2", 100_000_000, 0.0)); // 0.94 s before the capture: stale
    let views = board.views_at(&world, 1_040_000_000).unwrap();
    assert_eq!(views.len(), 1);
    assert_eq!(views[0].0, "r1");
    assert!(
        (views[0].1.pose.x_m - 1.012).abs() < 1e-9,
        "{}",
        views[0].1.pose.x_m
    );
    board.update(truth("ghost", 1_000_000_000, 0.0));
    assert!(board.views_at(&world, 1_000_000_000).is_err());
}
