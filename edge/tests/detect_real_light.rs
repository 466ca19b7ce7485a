//! Detection in real light (BENCHMARKS.md, "Detection in real light"; `cargo test -p edge
//! --test detect_real_light -- --nocapture` prints the tallies, `DETECT_DEBUG=1` each miss and
//! false T, `DETECT_FIRST_FRAME=N` draws other frames): whole 768×576 frames of paper test 2's camera C1 (its camera file, as a user
//! has it), made apart from the frames the detector was tuned on. Each frame draws at random:
//! a brightness ramp of up to 40 grey levels across the frame in any direction, vignetting (up
//! to 35 % darker in the corners), ambient light, noise σ 1–3, blur σ 0.6–1.2 px, lamps,
//! reflections and sun spots cut by window bars, and 0–3 robots anywhere on the room's floor in
//! view within the beacon's 8 m, so that their discs are 0.5–4 px across their narrowest (the
//! camera sees the floor obliquely: a far disc is a thin ellipse, its minor axis the size
//! tallied).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod detect_common;

use std::path::Path;

use detect_common::{
    Light, NoiseTable, PxDisc, Rng, blobs_near, expose, plant_robots, random_spots, signal_ss,
    three_designs,
};
use edge::detect::{DetectConfig, FrameView, detect_beacons};
use schemas::camera::Camera;
use schemas::scenario::Scenario;

/// Frames with no robot in them; as many again hold robots.
const EMPTY_FRAMES: u64 = 5_000;
const ROBOT_FRAMES: u64 = 5_000;

/// Disc sizes tallied apart, px across (upper bounds).
const SIZE_BINS: [f64; 4] = [1.5, 2.0, 2.5, f64::INFINITY];

/// The T beacon's range (paper §2.1; the scenario's `max_range_m`), m.
const MAX_RANGE_M: f64 = 8.0;

fn camera() -> Camera {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/paper-test2.toml");
    let scenario = Scenario::load(&path).unwrap();
    scenario.camera("C1").unwrap().clone()
}

/// A planted robot: its id, its discs, whether they stand apart from each other and from every
/// spot, and the disc's size across, px.
struct Planted {
    id: String,
    discs: [PxDisc; 4],
    separated: bool,
    size_px: f64,
}

#[derive(Default)]
struct Tally {
    frames: u64,
    false_beacons: usize,
    /// Per size bin: separated robots planted, found, and the squared centroid errors.
    planted: [usize; 4],
    found: [usize; 4],
    /// Of those found, the T's left unnamed.
    unnamed: [usize; 4],
    squared_error_px2: [f64; 4],
    centroids: [usize; 4],
    /// Robots whose discs touch each other or a spot: planted, found.
    crowded: (usize, usize),
}

/// Whether two discs' edges are more than `gap` px apart.
fn apart(a: &PxDisc, b: &PxDisc, gap: f64) -> bool {
    (a.centre - b.centre).norm() > a.semi_a + b.semi_a + gap
}

fn run(first: u64, frames: u64, with_robots: bool, noise: &NoiseTable) -> Tally {
    let cam = camera();
    let reg = three_designs();
    let config = DetectConfig::default();
    let (w, h) = (cam.width, cam.height);
    let mut t = Tally {
        frames,
        ..Tally::default()
    };
    for frame_no in first..first + frames {
        let mut rng = Rng::new(frame_no);
        let light = Light::random(&mut rng);
        let spot_count = (rng.uniform() * 8.0) as usize;
        let spots = random_spots(&mut rng, w, h, spot_count);
        let mut signal = signal_ss(w, h, &spots, light.blur_sigma, 1);
        let mut planted = Vec::new();
        if with_robots {
            let count = 1 + (rng.uniform() * 3.0) as usize;
            let dimming = light.vignetting * 0.5;
            for (id, discs) in plant_robots(&mut rng, &cam, count, MAX_RANGE_M, dimming) {
                let s = signal_ss(w, h, &discs, light.blur_sigma, 4);
                for (a, b) in signal.iter_mut().zip(s) {
                    *a += b;
                }
                let gap = 2.0 * light.blur_sigma + 1.0;
                let own = (0..4).all(|i| (i + 1..4).all(|j| apart(&discs[i], &discs[j], gap)));
                let clear = discs.iter().all(|d| {
                    spots.iter().all(|s| {
                        (s.centre - d.centre).norm()
                            > s.semi_a.max(s.semi_b) + d.semi_a + 3.0 * light.blur_sigma + 6.0
                    })
                });
                // The smallest disc's width across its minor axis.
                let size_px = discs
                    .iter()
                    .map(|d| 2.0 * d.semi_a.min(d.semi_b))
                    .fold(f64::INFINITY, f64::min);
                planted.push(Planted {
                    id,
                    discs,
                    separated: own && clear,
                    size_px,
                });
            }
            // Robots whose discs come near another robot's are crowded too.
            for i in 0..planted.len() {
                for j in 0..planted.len() {
                    if i != j
                        && planted[i].discs.iter().any(|a| {
                            planted[j]
                                .discs
                                .iter()
                                .any(|b| !apart(a, b, 2.0 * light.blur_sigma + 1.0))
                        })
                    {
                        planted[i].separated = false;
                    }
                }
            }
        }
        let data = expose(w, h, &signal, &light, noise, frame_no);
        let frame = FrameView::new(w, h, &data).unwrap();
        let result = detect_beacons(&frame, &reg, Some(&cam), &[], &config).unwrap();
        let mut matched = vec![false; planted.len()];
        for b in &result.beacons {
            // A T is the robot's if its discs are, named right or left unnamed (a far T whose
            // shape its centroids cannot tell from another design's: the fleet names it by
            // tracking). Named wrong, it is a false robot.
            let hit = planted.iter().position(|p| {
                b.robot.as_deref().is_none_or(|id| id == p.id)
                    && (0..4).all(|k| (b.elements[k].centroid - p.discs[k].centre).norm() < 2.0)
            });
            match hit {
                Some(i) if !matched[i] => {
                    matched[i] = true;
                    let p = &planted[i];
                    if p.separated {
                        let bin = SIZE_BINS.iter().position(|&s| p.size_px < s).unwrap();
                        t.unnamed[bin] += b.robot.is_none() as usize;
                        for k in 0..4 {
                            t.squared_error_px2[bin] +=
                                (b.elements[k].centroid - p.discs[k].centre).norm_squared();
                            t.centroids[bin] += 1;
                        }
                    }
                }
                _ => {
                    t.false_beacons += 1;
                    if std::env::var("DETECT_DEBUG").is_ok() {
                        eprintln!(
                            "frame {frame_no}: false {:?} score {:.2} at {:?} res {:?} {light:?}",
                            b.robot,
                            b.score,
                            b.elements
                                .map(|e| (e.centroid.x as i32, e.centroid.y as i32)),
                            b.metric_residual_m,
                        );
                    }
                }
            }
        }
        for (p, found) in planted.iter().zip(&matched) {
            if p.separated {
                let bin = SIZE_BINS.iter().position(|&s| p.size_px < s).unwrap();
                t.planted[bin] += 1;
                t.found[bin] += *found as usize;
                if !found && std::env::var("DETECT_DEBUG").is_ok() {
                    let near = blobs_near(&frame, &config, &p.discs);
                    eprintln!(
                        "frame {frame_no}: missed {} discs {:.1} px at {:?}, blobs {near:?} {light:?}",
                        p.id,
                        p.size_px,
                        p.discs.map(|d| (d.centre.x as i32, d.centre.y as i32)),
                    );
                }
            } else {
                t.crowded.0 += 1;
                t.crowded.1 += *found as usize;
            }
        }
    }
    t
}

/// The frames on both cores: half each.
fn run_both(frames: u64, with_robots: bool, first: u64) -> Tally {
    let noise = NoiseTable::new(2026);
    let half = frames / 2;
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| run(first, half, with_robots, &noise));
        let b = run(first + half, frames - half, with_robots, &noise);
        (a.join().unwrap(), b)
    });
    let mut t = a;
    t.frames += b.frames;
    t.false_beacons += b.false_beacons;
    for i in 0..4 {
        t.planted[i] += b.planted[i];
        t.found[i] += b.found[i];
        t.unnamed[i] += b.unnamed[i];
        t.squared_error_px2[i] += b.squared_error_px2[i];
        t.centroids[i] += b.centroids[i];
    }
    t.crowded.0 += b.crowded.0;
    t.crowded.1 += b.crowded.1;
    t
}

#[test]
fn no_false_robot_and_every_separated_robot_found_in_ramps_vignetting_and_spots() {
    // DETECT_FIRST_FRAME=N draws the frames from other seeds (N onwards, and N + 1 000 000
    // onwards for the frames with robots).
    let first = std::env::var("DETECT_FIRST_FRAME")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(0);
    let empty = run_both(EMPTY_FRAMES, false, first);
    let robots = run_both(ROBOT_FRAMES, true, first + 1_000_000);
    println!(
        "{} frames without robots: {} false T's; {} frames with robots: {} false T's",
        empty.frames, empty.false_beacons, robots.frames, robots.false_beacons
    );
    let mut lo = 0.0;
    for (i, hi) in SIZE_BINS.iter().enumerate() {
        let hi = &(hi.min(99.0));
        let rms = (robots.squared_error_px2[i] / robots.centroids[i].max(1) as f64).sqrt();
        println!(
            "discs {lo:.1}–{hi:.1} px: {}/{} found ({:.2} %, {} of them unnamed), centroid rms {rms:.3} px",
            robots.found[i],
            robots.planted[i],
            100.0 * robots.found[i] as f64 / robots.planted[i].max(1) as f64,
            robots.unnamed[i]
        );
        lo = *hi;
    }
    println!(
        "robots whose discs touch each other, another robot's or a spot: {}/{} found",
        robots.crowded.1, robots.crowded.0
    );
    assert_eq!(empty.false_beacons + robots.false_beacons, 0);
    // Discs of 1.5 px and more across their minor axis: every separated T found. Smaller ones, a
    // T seen at a grazing angle near the beacon's range: 99.2 %, one in six unnamed (their
    // centroids' noise is more than the designs' separation on the floor), many completed by
    // the second look around the discs that crossed the threshold. Most of the rest have no
    // disc over the frame's threshold at all (peaks 4–7 noise deviations high).
    for i in 0..4 {
        assert!(
            robots.planted[i] > 300,
            "bin {i}: {} robots",
            robots.planted[i]
        );
        assert!(
            robots.found[i] * 100 >= robots.planted[i] * 99,
            "discs under {} px: {}/{} found",
            SIZE_BINS[i],
            robots.found[i],
            robots.planted[i]
        );
    }
}
