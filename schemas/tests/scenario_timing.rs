//! Scenario files: when each simulated camera captures (the shared trigger or free-running),
//! how its driver stamps and what it drops; the camera file's stamp latency.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use schemas::camera::Camera;
use schemas::scenario::{Scenario, ScenarioError, Trigger};

const ROOM: &str = r#"
name = "t"
[map]
[[map.free_space]]
name = "room"
polygon = [[0, 0], [4, 0], [4, 4], [0, 4]]
[[cameras]]
name = "C1"
width = 640
height = 480
fx = 600.0
fy = 600.0
position = [0.1, 0.1, 2.5]
look_at = [2.0, 2.0, 0.3]
CAMERA_KEYS
[[robots]]
id = "r1"
beacon = { stem_m = 0.1, half_bar_m = 0.06 }
start = [1.0, 1.0, 0.0]
wheel_base_m = 0.38
wheel_radius_m = 0.08
max_speed_mps = 0.5
max_accel_mps2 = 0.5
"#;

fn with(sim: &str, camera: &str) -> Result<Scenario, ScenarioError> {
    let text = format!("{}\n[sim]\n{sim}\n", ROOM.replace("CAMERA_KEYS", camera));
    Scenario::from_toml_str(Path::new("t.toml"), &text)
}

fn refused(sim: &str, camera: &str) -> String {
    let e = with(sim, camera).unwrap_err();
    format!("{} | {}", e.field().unwrap_or(""), e)
}

#[test]
fn cameras_keep_the_shared_trigger_unless_they_say() {
    let s = with("", "").unwrap();
    let t = s.timing("C1");
    assert_eq!(t.trigger, Trigger::Shared);
    assert_eq!((t.phase_s, t.frame_rate_hz), (0.0, s.sim.frame_rate_hz));
    assert_eq!(t.capture_ns(3), 3 * s.frame_period_ns());
    assert_eq!(
        (t.stamp_latency_s, t.stamp_jitter_s, t.drop_rate),
        (0.0, 0.0, 0.0)
    );
    assert_eq!(s.cameras[0].stamp_latency_s, 0.0);
}

#[test]
fn a_free_camera_captures_at_its_own_rate_from_its_own_phase() {
    let s = with(
        "",
        "trigger = \"free\"\nframe_rate_hz = 30.0\nphase_s = 0.012\nstamp_latency_s = 0.004\ndrop_rate = 0.02",
    )
    .unwrap();
    let t = s.timing("c1");
    assert_eq!(t.trigger, Trigger::Free);
    assert_eq!(t.capture_ns(0), 12_000_000);
    assert_eq!(t.capture_ns(3), 12_000_000 + 3 * 33_333_333);
    assert_eq!(t.frame_at(12_000_000 + 3 * 33_333_333 + 5), 3);
    assert_eq!(t.frame_at(1), 0);
    // The camera file the system is given states the stamp latency.
    assert_eq!(s.cameras[0].stamp_latency_s, 0.004);
    assert_eq!(t.drop_rate, 0.02);
}

#[test]
fn sim_trigger_free_makes_every_camera_free_with_a_phase_drawn_from_the_seed() {
    let a = with("trigger = \"free\"\nseed = 3", "")
        .unwrap()
        .timing("C1");
    let b = with("trigger = \"free\"\nseed = 3", "")
        .unwrap()
        .timing("C1");
    let c = with("trigger = \"free\"\nseed = 4", "")
        .unwrap()
        .timing("C1");
    assert_eq!(a.trigger, Trigger::Free);
    assert_eq!(a, b, "the same seed draws the same phase");
    assert_ne!(a.phase_s, c.phase_s);
    assert!((0.0..1.0 / a.frame_rate_hz).contains(&a.phase_s), "{a:?}");
}

#[test]
fn contradictory_or_impossible_timings_are_refused_naming_the_field() {
    let e = refused("", "frame_rate_hz = 30.0");
    assert!(
        e.starts_with("cameras[0].frame_rate_hz |") && e.contains("free-running"),
        "{e}"
    );
    let e = refused("", "phase_s = 0.01");
    assert!(e.starts_with("cameras[0].phase_s |"), "{e}");
    let e = refused(
        "",
        "trigger = \"free\"\nframe_rate_hz = 25.0\nphase_s = 0.04",
    );
    assert!(
        e.starts_with("cameras[0].phase_s |") && e.contains("one frame period"),
        "{e}"
    );
    let e = refused(
        "exposure_s = 0.02",
        "trigger = \"free\"\nframe_rate_hz = 60.0",
    );
    assert!(
        e.starts_with("cameras[0].frame_rate_hz |") && e.contains("exposure"),
        "{e}"
    );
    let e = refused("", "drop_rate = 1.0");
    assert!(e.starts_with("cameras[0].drop_rate |"), "{e}");
    let e = refused("", "stamp_jitter_s = -0.001");
    assert!(e.starts_with("cameras[0].stamp_jitter_s |"), "{e}");
    let e = refused("", "trigger = \"sometimes\"");
    assert!(e.contains("trigger"), "{e}");
}

#[test]
fn the_demo_runs_free_cameras_and_the_papers_tests_the_shared_trigger() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios");
    let demo = Scenario::load(&dir.join("demo.toml")).unwrap();
    let rates: Vec<f64> = demo
        .cameras
        .iter()
        .map(|c| demo.timing(&c.name).frame_rate_hz)
        .collect();
    assert!(
        demo.cameras
            .iter()
            .all(|c| demo.timing(&c.name).trigger == Trigger::Free)
    );
    assert!(rates.contains(&25.0) && rates.contains(&30.0), "{rates:?}");
    let phases: Vec<f64> = demo
        .cameras
        .iter()
        .map(|c| demo.timing(&c.name).phase_s)
        .collect();
    assert!(phases.windows(2).all(|w| w[0] != w[1]), "{phases:?}");
    for name in ["paper-test1.toml", "paper-test2.toml", "paper-test3.toml"] {
        let s = Scenario::load(&dir.join(name)).unwrap();
        assert!(
            s.cameras
                .iter()
                .all(|c| s.timing(&c.name) == schemas::scenario::CameraTiming::shared(&s.sim)),
            "{name}"
        );
    }
}

#[test]
fn the_camera_files_stamp_latency_is_read_written_and_checked() {
    let text = r#"{"camera_name": "c1", "image_width": 640, "image_height": 480,
        "camera_matrix": {"rows": 3, "cols": 3, "data": [600, 0, 320, 0, 600, 240, 0, 0, 1]},
        "stamp_latency_s": 0.012}"#;
    let c = Camera::from_json_str(Path::new("c1.json"), text).unwrap();
    assert_eq!(c.stamp_latency_s, 0.012);
    let again = Camera::from_json_str(Path::new("c1.json"), &c.to_json_string()).unwrap();
    assert_eq!(again.stamp_latency_s, 0.012);
    assert!(!c.extra.contains_key("stamp_latency_s"));
    // Absent: 0, and not written.
    let plain = text.replace(",\n        \"stamp_latency_s\": 0.012", "");
    let p = Camera::from_json_str(Path::new("c1.json"), &plain).unwrap();
    assert_eq!(p.stamp_latency_s, 0.0);
    assert!(!p.to_json_string().contains("stamp_latency_s"));
    for bad in ["-0.001", "1.5", "\"late\""] {
        let t = text.replace("0.012", bad);
        let e = Camera::from_json_str(Path::new("c1.json"), &t)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("stamp_latency_s") && e.contains("[0, 1)"),
            "{bad}: {e}"
        );
    }
}
