//! Cameras placed and watched by the running system: the demo (every role in one process over
//! loopback Zenoh, rendered frames) with C2 not surveyed, its edge and the fleet given its
//! intrinsics only, and C2 knocked by 0.3° later in the run. The fleet must place C2 from the
//! robots C1 sees, fuse it, notice the knock (`moved`) and place it again.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use lps_tests::{WORLD_LOCK, client, fleet_state, free_endpoint, scenario};
use nalgebra::{Point3, Rotation3, Vector3};
use schemas::messages::{CameraPlacement, CameraStatus};
use schemas::scenario::CameraKnock;
use world::demo::{RunOptions, run};

/// When C2 is knocked, on the simulation's clock (it starts at 1 s; the demo's missions start
/// once every robot is localized, a few seconds in, and end about 45 s in).
const KNOCK_AT_S: f64 = 25.0;
const KNOCK_DEG: f64 = 0.3;
/// The bound: `moved` within 10 s of a robot in its view (sim time).
const MOVED_WITHIN_S: f64 = 10.0;

/// One look at C2 in the fleet's state: sim seconds, its status.
type Sample = (f64, CameraStatus);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unsurveyed_camera_is_placed_fused_and_flagged_when_knocked() {
    let _one = WORLD_LOCK.lock().await;
    let mut sc = scenario("demo.toml");
    sc.unsurveyed = vec!["C2".into()];
    sc.knocks = vec![CameraKnock {
        camera: "C2".into(),
        at_s: KNOCK_AT_S,
        world_turn: Rotation3::new(
            Vector3::new(0.3, 0.2, 1.0).normalize() * KNOCK_DEG.to_radians(),
        ),
    }];
    let truth = sc.camera("C2").unwrap().clone();
    let knocked = sc.knocks[0].knocked(&truth);
    let ep = free_endpoint();
    let opts = RunOptions {
        listen: ep.clone(),
        progress: false,
        ros2: None,
        web: None,
        foxglove: None,
        metrics: None,
        record: None,
    };
    let demo = {
        let sc = sc.clone();
        tokio::spawn(async move { run(&sc, &opts).await })
    };
    let session = client(&ep).await;
    let mut samples: Vec<Sample> = Vec::new();
    while !demo.is_finished() {
        if let Some(state) = fleet_state(&session).await
            && let Some(c2) = state.cameras.into_iter().find(|c| c.camera == "C2")
        {
            samples.push((state.stamp_ns as f64 * 1e-9, c2));
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let rec = demo.await.unwrap().unwrap();
    let first = |want: CameraPlacement, after_s: f64| {
        samples
            .iter()
            .find(|(t, c)| *t >= after_s && c.placement == want)
            .cloned()
    };
    for (t, c) in samples.iter().step_by(10) {
        eprintln!(
            "{t:.1} s: {:?}, centre {:?}, σ {:?}, residual {:?} px",
            c.placement, c.centre_m, c.centre_std_m, c.residual_px
        );
    }
    let (placed_s, placed) =
        first(CameraPlacement::Placed, 0.0).expect("C2 was placed from the robots");
    let error = |c: &CameraStatus, truth: &schemas::camera::Camera| {
        (Point3::from(c.centre_m.unwrap()) - truth.centre_in_world().unwrap()).norm()
    };
    eprintln!(
        "C2 placed at {placed_s:.1} s sim: centre {:.3} mm off, σ {:?} m",
        error(&placed, &truth) * 1e3,
        placed.centre_std_m
    );
    assert!(placed_s < KNOCK_AT_S, "placed only at {placed_s} s");
    assert!(error(&placed, &truth) < 1e-3);
    let (moved_s, moved) =
        first(CameraPlacement::Moved, KNOCK_AT_S).expect("the knocked C2 was flagged moved");
    eprintln!(
        "C2 knocked at {KNOCK_AT_S} s: moved at {moved_s:.1} s sim (residual {:?} px)",
        moved.residual_px
    );
    assert!(
        moved_s - KNOCK_AT_S < MOVED_WITHIN_S,
        "moved only {:.1} s after the knock",
        moved_s - KNOCK_AT_S
    );
    // Not flagged before the knock.
    assert!(
        samples
            .iter()
            .all(|(t, c)| *t >= KNOCK_AT_S || c.placement != CameraPlacement::Moved),
        "C2 flagged moved before it was knocked"
    );
    let (again_s, again) =
        first(CameraPlacement::Placed, moved_s).expect("the knocked C2 was placed again");
    eprintln!(
        "C2 placed again at {again_s:.1} s sim: centre {:.3} mm off the knocked camera",
        error(&again, &knocked) * 1e3
    );
    assert!(error(&again, &knocked) < 1e-3);
    assert!(!rec.robots.is_empty());
}
