//! The demo's camera C2 looks at the room's north wall: the daylight of its window and the
//! window's reflection on the floor fill part of its frame with a glow (shot noise on a
//! climbing background). The glow's noise must not pass for discs: no T made of it, no noise
//! left over as discs, and the robots in view named.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use edge::config::detect_config;
use edge::detect::{FrameView, detect_beacons};
use edge::sim::SimWorld;
use schemas::beacon::BeaconRegistry;
use schemas::scenario::Scenario;

#[test]
fn a_lit_windows_glow_makes_no_discs_and_no_t() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/demo.toml");
    let s = Scenario::load(&path).unwrap();
    let world = SimWorld::new(&s).unwrap();
    let robots = world.start_views();
    let registry = BeaconRegistry {
        designs: s.robots.iter().map(|r| r.beacon.clone()).collect(),
    };
    let config = detect_config(&s);
    let c2 = world.camera_index("C2").unwrap();
    let camera = world.cameras()[c2].camera().clone();
    let (mut named, mut left_over) = (0, 0);
    for seq in 0..20 {
        let frame = world.render(c2, seq, &robots).unwrap();
        let view = FrameView::new(frame.width(), frame.height(), frame.as_raw()).unwrap();
        let found = detect_beacons(&view, &registry, Some(&camera), &[], &config).unwrap();
        for b in &found.beacons {
            let robot = b.robot.as_deref();
            assert!(
                matches!(robot, Some("r1" | "r2" | "r3")),
                "frame {seq}: a T named {robot:?} at {:?}",
                b.blobs[2].centroid
            );
        }
        named += found.beacons.len();
        // r1's discs, 4.5 m away and blended, may be left out of a T (crowded): four at most.
        assert!(
            found.blobs.len() <= 4,
            "frame {seq}: {} discs in no T, e.g. at {:?}",
            found.blobs.len(),
            found
                .blobs
                .iter()
                .map(|b| b.centroid)
                .take(5)
                .collect::<Vec<_>>()
        );
        left_over += found.blobs.len();
    }
    // r2 and r3 in every frame.
    assert!(named >= 40, "{named} T's in 20 frames");
    eprintln!("20 frames of C2: {named} T's, {left_over} discs in no T");
}
