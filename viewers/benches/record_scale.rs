//! What a recording costs at the demo's size and at 50 robots × 16 cameras: one second of the
//! system's traffic, written by the recorder's own writer (`RecordWriter`: channels, postcard
//! and Foxglove JSON, zstd chunks) into memory. Each iteration is one second of traffic, so the
//! time per iteration is the recorder's CPU per second of a live run (its Zenoh delivery aside),
//! and the bytes it printed are the file's growth per second.
//!
//! The traffic, per second, at the scenarios' rates: each camera's 25 observations (each robot
//! seen by three cameras, its four discs with covariances, a window scan), each robot's 50
//! odometry messages, 20 setpoints, 25 predictions; the fleet's inputs (every observation and
//! odometry message) and 25 estimates per robot (each with its Foxglove pose and scene update);
//! and, as the simulated world runs, each robot's truth at 200 Hz (`lps up` records it; a
//! real robot has none: the second figure of each size leaves it out).
#![allow(clippy::unwrap_used, clippy::large_enum_variant)]

use std::io::Cursor;

use criterion::{Criterion, criterion_group, criterion_main};
use fleet::estimator::Now;
use fleet::service::Input;
use fleet::tap::Tapped;
use schemas::codec::POSTCARD_ENCODING;
use schemas::geometry::Pose2;
use schemas::keys;
use schemas::messages::{
    BeaconObservation, ElementCentroid, Observation, Odometry, PixelCov, PixelWindow, PoseCov,
    PoseEstimate, Prediction, Scan, Setpoint, SimTruth,
};
use viewers::record::{PartInfo, RecordInfo, RecordWriter, Wire};

const FRAME_HZ: u64 = 25;
const ODOMETRY_HZ: u64 = 50;
const SETPOINT_HZ: u64 = 20;
const TRUTH_HZ: u64 = 200;
/// Cameras that see each robot.
const VIEWS: usize = 3;

/// One second of traffic, in arrival order (by stamp).
enum Event {
    Wire(Wire),
    Tap(Tapped),
}

fn wire<T: schemas::codec::WireMessage>(key: String, msg: &T, at: u64) -> Event {
    Event::Wire(Wire {
        key,
        encoding: POSTCARD_ENCODING.to_string(),
        bytes: schemas::encode(msg).unwrap(),
        received_ns: at,
    })
}

fn observation(camera: usize, seq: u64, stamp_ns: u64, robots: &[usize]) -> Observation {
    let disc = |k: usize| ElementCentroid {
        u_px: 100.0 + 13.7 * k as f64 + seq as f64 * 0.01,
        v_px: 200.0 + 7.1 * k as f64,
        cov: PixelCov {
            uu: 0.01,
            uv: 0.001,
            vv: 0.012,
        },
    };
    Observation {
        camera: format!("C{camera}"),
        seq,
        stamp_ns,
        image_width_px: 768,
        image_height_px: 576,
        scan: Scan::Windows(
            robots
                .iter()
                .map(|_| PixelWindow {
                    u_min_px: 80,
                    v_min_px: 180,
                    u_max_px: 160,
                    v_max_px: 260,
                })
                .collect(),
        ),
        beacons: robots
            .iter()
            .map(|r| BeaconObservation {
                robot: Some(format!("r{r}")),
                elements: [disc(0), disc(1), disc(2), disc(3)],
                score: 0.93,
            })
            .collect(),
        blobs: vec![],
    }
}

fn second(robots: usize, cameras: usize, truth: bool) -> Vec<Event> {
    let mut events: Vec<(u64, Event)> = Vec::new();
    let ns = |hz: u64, k: u64| k * 1_000_000_000 / hz;
    let now = |t: u64| Now {
        clock_ns: t,
        wall_ns: t,
    };
    for k in 0..FRAME_HZ {
        let t = ns(FRAME_HZ, k);
        for c in 0..cameras {
            let seen: Vec<usize> = (0..robots)
                .filter(|r| (0..VIEWS).any(|v| (r * VIEWS + v) % cameras == c))
                .collect();
            let o = observation(c, k, t, &seen);
            events.push((t, wire(keys::observations(&o.camera), &o, t)));
            events.push((t, Event::Tap(Tapped::Step(now(t), Input::Observation(o)))));
        }
        for r in 0..robots {
            let p = Prediction {
                robot: format!("r{r}"),
                estimate: PoseEstimate {
                    stamp_ns: t + ns(FRAME_HZ, 1),
                    pose: Pose2 {
                        x_m: r as f64 * 0.5 + k as f64 * 0.01,
                        y_m: 1.0,
                        yaw_rad: 0.3,
                    },
                    cov: PoseCov {
                        xx: 1e-6,
                        xy: 0.0,
                        xyaw: 0.0,
                        yy: 1e-6,
                        yyaw: 0.0,
                        yawyaw: 1e-5,
                    },
                },
            };
            events.push((t, wire(keys::prediction(&p.robot), &p, t)));
            events.push((t, Event::Tap(Tapped::Estimate(p))));
        }
    }
    for r in 0..robots {
        let id = format!("r{r}");
        for k in 0..ODOMETRY_HZ {
            let t = ns(ODOMETRY_HZ, k);
            let o = Odometry {
                robot: id.clone(),
                seq: k,
                stamp_ns: t,
                left_m: k as f64 * 0.006,
                right_m: k as f64 * 0.0061,
            };
            events.push((t, wire(keys::odometry(&id), &o, t)));
            events.push((t, Event::Tap(Tapped::Step(now(t), Input::Odometry(o)))));
        }
        for k in 0..SETPOINT_HZ {
            let t = ns(SETPOINT_HZ, k);
            let s = Setpoint {
                robot: id.clone(),
                seq: k,
                stamp_ns: t,
                v_left_mps: 0.3,
                v_right_mps: 0.31,
                valid_until_ns: t + 150_000_000,
            };
            events.push((t, wire(keys::setpoint(&id), &s, t)));
        }
        for k in (0..TRUTH_HZ).filter(|_| truth) {
            let t = ns(TRUTH_HZ, k);
            let s = SimTruth {
                robot: id.clone(),
                stamp_ns: t,
                pose: Pose2 {
                    x_m: r as f64 * 0.5,
                    y_m: 1.0,
                    yaw_rad: 0.3,
                },
                v_left_mps: 0.3,
                v_right_mps: 0.31,
            };
            events.push((t, wire(keys::sim_truth(&id), &s, t)));
        }
    }
    events.sort_by_key(|(t, _)| *t);
    events.into_iter().map(|(_, e)| e).collect()
}

/// Feed `events` to `w` (cloned: each iteration takes its own).
fn feed<W: std::io::Write + std::io::Seek>(w: &mut RecordWriter<W>, events: &[Event]) {
    for e in events {
        match e {
            Event::Wire(s) => w.wire(s).unwrap(),
            Event::Tap(t) => w.tapped(clone_tapped(t)).unwrap(),
        }
    }
}

fn info() -> RecordInfo {
    RecordInfo {
        scenario_toml: String::new(),
        method: "default".into(),
        frames: false,
    }
}

/// Write one second of `events` into memory.
fn record(events: &[Event]) {
    let out = Cursor::new(Vec::with_capacity(1 << 22));
    let mut w = RecordWriter::new(out, &info(), &PartInfo::default()).unwrap();
    feed(&mut w, events);
    std::hint::black_box(w.finish().unwrap());
}

fn clone_tapped(t: &Tapped) -> Tapped {
    match t {
        Tapped::Step(n, i) => Tapped::Step(*n, i.clone()),
        Tapped::Estimate(p) => Tapped::Estimate(p.clone()),
        Tapped::Path {
            robot,
            stamp_ns,
            poses,
        } => Tapped::Path {
            robot: robot.clone(),
            stamp_ns: *stamp_ns,
            poses: poses.clone(),
        },
    }
}

/// The bytes and messages one second of `events` makes.
fn bytes_of(events: &[Event]) -> (usize, u64) {
    let mut buf = Cursor::new(Vec::new());
    let mut w = RecordWriter::new(&mut buf, &info(), &PartInfo::default()).unwrap();
    feed(&mut w, events);
    let n = w.finish().unwrap().messages;
    (buf.into_inner().len(), n)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("recording one second");
    g.sample_size(10);
    for (robots, cameras, truth, name) in [
        (4, 4, true, "4 robots × 4 cameras (the demo)"),
        (
            50,
            16,
            true,
            "50 robots × 16 cameras, simulated (truth recorded)",
        ),
        (50, 16, false, "50 robots × 16 cameras, no truth"),
    ] {
        let events = second(robots, cameras, truth);
        let (bytes, messages) = bytes_of(&events);
        println!(
            "{name}: {messages} messages, {:.2} MB per second of traffic",
            bytes as f64 / 1e6
        );
        g.bench_function(name, |b| b.iter(|| record(&events)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
