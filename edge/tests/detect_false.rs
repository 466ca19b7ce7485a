//! Look-alikes (BENCHMARKS.md, "Detection"; `cargo test -p edge --test detect_false --
//! --nocapture` prints the tallies, `DETECT_DEBUG=1` each failure): 10 000 small frames with lamps, reflections and sun spots cut into pieces, half
//! of them with a real beacon. With the calibrated camera (the metric T check) no false beacon
//! may be reported and the real ones must be found; without a camera (image-only checks) the
//! false rate is measured and bounded.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod detect_common;

use detect_common::{
    NoiseTable, Rng, Scene, beacon_px_discs, blobs_near, quantise, random_spots, signal_ss,
    small_camera, three_designs,
};
use edge::detect::{DetectConfig, FrameView, detect_beacons};
use nalgebra::Point3;

use schemas::camera::Camera;

const FRAMES: u64 = 10_000;

const W: u32 = 160;
const H: u32 = 120;

struct Tally {
    false_beacons: usize,
    planted: usize,
    found: usize,
    /// Of those found, the T's left unnamed.
    unnamed: usize,
    /// Planted beacons no spot comes near (within its extent, 3 blur σ and 6 px).
    clear: usize,
    clear_found: usize,
}

/// f = 420 px, 2.5 m up, looking 2 m ahead: a 2 cm disc is 3–4 px across.
fn camera() -> Camera {
    small_camera(
        W,
        H,
        420.0,
        Point3::new(0.0, 0.0, 2.5),
        Point3::new(2.0, 0.0, 0.3),
    )
}

fn run(with_camera: bool, frames: u64) -> Tally {
    let cam = camera();
    let reg = three_designs();
    let noise = NoiseTable::new(99);
    let config = DetectConfig::default();
    let mut t = Tally {
        false_beacons: 0,
        planted: 0,
        found: 0,
        unnamed: 0,
        clear: 0,
        clear_found: 0,
    };
    for frame_no in 0..frames {
        let mut rng = Rng::new(frame_no);
        let count = 1 + (rng.uniform() * 4.0) as usize;
        let spots = random_spots(&mut rng, W, H, count);
        let scene = Scene {
            ambient: rng.range(5.0, 120.0),
            blur_sigma: rng.range(0.5, 1.5),
            noise_sigma: rng.range(1.0, 4.0),
            gradient_per_px: 0.0,
        };
        let mut signal = signal_ss(W, H, &spots, scene.blur_sigma, 1);
        let mut truth = None;
        if frame_no % 2 == 0 {
            // A robot of a random design at a random pose, all four discs well inside.
            let design = &reg.designs[(rng.uniform() * 3.0) as usize];
            let discs = loop {
                let (x, y, yaw) = (
                    rng.range(1.6, 2.6),
                    rng.range(-0.3, 0.3),
                    rng.range(-3.1, 3.1),
                );
                let d = beacon_px_discs(&cam, design, x, y, yaw, rng.range(120.0, 230.0));
                if d.iter().all(|p| {
                    p.centre.x > 8.0
                        && p.centre.y > 8.0
                        && p.centre.x < W as f64 - 9.0
                        && p.centre.y < H as f64 - 9.0
                }) {
                    break d;
                }
            };
            let s = signal_ss(W, H, &discs, scene.blur_sigma, 4);
            for (a, b) in signal.iter_mut().zip(s) {
                *a += b;
            }
            t.planted += 1;
            let clear = discs.iter().all(|d| {
                spots.iter().all(|s| {
                    let reach = s.semi_a.max(s.semi_b) + d.semi_a + 3.0 * scene.blur_sigma + 6.0;
                    (s.centre - d.centre).norm() > reach
                })
            });
            t.clear += clear as usize;
            truth = Some((design.robot.clone(), discs, clear));
        }
        let data = quantise(W, &signal, &scene, &noise, frame_no);
        let frame = FrameView::new(W, H, &data).unwrap();
        let camera = with_camera.then_some(&cam);
        let result = detect_beacons(&frame, &reg, camera, &[], &config).unwrap();
        if std::env::var("DETECT_DEBUG").is_ok()
            && let Some((id, discs, _)) = &truth
            && result.beacons.is_empty()
        {
            let near = blobs_near(&frame, &config, discs);
            if truth.as_ref().is_some_and(|t| t.2) {
                eprintln!("frame {frame_no}: missed clear {id} near {near:?} {scene:?}");
            }
        }
        for b in &result.beacons {
            let real = truth.as_ref().is_some_and(|(id, discs, _)| {
                // A spot touching a disc may pull its centroid: still the real beacon. With a
                // camera it is named right, or left unnamed (a T beyond the naming tolerance
                // but within its centroids' noise of a design: the fleet names it by
                // tracking); named wrong it is a false robot.
                (0..4).all(|k| (b.elements[k].centroid - discs[k].centre).norm() < 2.0)
                    && (!with_camera || b.robot.as_deref().is_none_or(|r| r == id))
            });
            if real {
                t.found += 1;
                // (Without a camera no robot of three designs is named.)
                t.unnamed += (with_camera && b.robot.is_none()) as usize;
                t.clear_found += truth.as_ref().is_some_and(|t| t.2) as usize;
            } else {
                t.false_beacons += 1;
                if std::env::var("DETECT_DEBUG").is_ok() {
                    eprintln!(
                        "frame {frame_no}: false {:?} {:?} res {:?} truth {:?}",
                        b.robot,
                        b.elements
                            .map(|e| (e.centroid.x as i32, e.centroid.y as i32)),
                        b.metric_residual_m,
                        truth.as_ref().map(|(id, d, _)| (
                            id.clone(),
                            d.map(|p| (p.centre.x as i32, p.centre.y as i32))
                        ))
                    );
                }
            }
        }
    }
    println!(
        "{frames} frames, camera {with_camera}: {} false beacons; {}/{} real beacons found \
         ({} unnamed), {}/{} of those no spot comes near",
        t.false_beacons, t.found, t.planted, t.unnamed, t.clear_found, t.clear
    );
    t
}

#[test]
fn no_false_beacon_in_ten_thousand_frames_of_spots_with_a_calibrated_camera() {
    let t = run(true, FRAMES);
    assert_eq!(t.false_beacons, 0);
    // A spot may land on the beacon and hide it; those no spot comes near must be found (the
    // few lost are 3 px discs at blur σ ≈ 1.5 px whose split parts fail the metric check).
    assert!(
        t.clear_found as f64 >= 0.98 * t.clear as f64,
        "{}/{}",
        t.clear_found,
        t.clear
    );
    assert!(
        t.found as f64 >= 0.75 * t.planted as f64,
        "{}/{}",
        t.found,
        t.planted
    );
}

#[test]
fn without_a_camera_look_alikes_are_rare() {
    // Image-only checks cannot tell a T of four spots from a beacon seen obliquely: measured
    // rate (BENCHMARKS.md), bounded here.
    // 1.1 % since blobs that pass as discs but are elongated are also tried as merged discs
    // (more real T's found, a few more look-alikes); bounded at 1.5 %.
    let t = run(false, 2_000);
    assert!(
        t.false_beacons * 1000 <= 15 * 2_000,
        "{} false beacons",
        t.false_beacons
    );
    assert!(
        t.clear_found as f64 >= 0.98 * t.clear as f64,
        "{}/{}",
        t.clear_found,
        t.clear
    );
}
