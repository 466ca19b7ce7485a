//! `--record` and `lps replay`: a recording cut by `kill -9` is still read and replays to the
//! estimates it holds; files that are not LPS recordings get an error naming what is wrong.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{free_port, lps, s};

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper-test2.toml");

#[test]
fn a_recording_cut_by_kill_9_is_read_and_replays_to_what_it_holds() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("cut.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_lps"))
        .args(["up", "--scenario", SCENARIO, "--web", "off", "--listen"])
        .arg(format!("tcp/127.0.0.1:{}", free_port()))
        .args(["--record", s(&file)])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Some chunks written (one a second at most), then the kill, mid-chunk.
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0) < 300_000 {
        assert!(
            Instant::now() < deadline,
            "no recording grew at {}",
            file.display()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(500));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();

    let rec = viewers::replay::read(&file).unwrap();
    assert!(rec.steps.len() > 100, "{} inputs", rec.steps.len());
    assert!(!rec.estimates.is_empty());
    let replayed = viewers::replay::replay(&rec, &file, None).unwrap();
    let d = viewers::replay::compare(&rec.estimates, &replayed);
    assert_eq!(d.identical, d.compared, "{d:?}");
    assert!(d.compared + 8 >= rec.estimates.len(), "{d:?}");
    let (_, out, err) = lps(&["replay", "--check", s(&file)]);
    assert!(out.contains("identical to the bit"), "{out}{err}");
    assert!(!err.contains("panicked"), "{err}");
}

fn write_mcap(path: &Path, metadata: Option<BTreeMap<String, String>>) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = mcap::Writer::new(BufWriter::new(file)).unwrap();
    if let Some(metadata) = metadata {
        w.write_metadata(&mcap::records::Metadata {
            name: "lps".into(),
            metadata,
        })
        .unwrap();
    }
    let ch = w
        .add_channel(0, "/chatter", "json", &BTreeMap::new())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 1,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, b"{}").unwrap();
    w.finish().unwrap();
}

#[test]
fn what_is_not_an_lps_recording_gets_an_error_that_says_what_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"hello, not an mcap file").unwrap();
    let foreign = dir.path().join("foreign.mcap");
    write_mcap(&foreign, None);
    let future = dir.path().join("future.mcap");
    let meta = |version: &str| {
        BTreeMap::from([
            ("record_version".to_string(), version.to_string()),
            ("wire_version".to_string(), "1".to_string()),
        ])
    };
    write_mcap(&future, Some(meta("9")));
    let garbled = dir.path().join("garbled.mcap");
    write_mcap(&garbled, Some(meta("1")));
    let mut bytes = std::fs::read(&garbled).unwrap();
    let n = bytes.len();
    bytes.truncate(n / 2);
    std::fs::write(&garbled, &bytes).unwrap();
    let cases = [
        (junk.clone(), "not an MCAP file"),
        (foreign, "not an LPS recording"),
        (future, "recording version 9"),
        (dir.path().join("missing.mcap"), "missing.mcap"),
    ];
    for (path, says) in &cases {
        let (ok, _, err) = lps(&["replay", s(path)]);
        assert!(!ok, "{}", path.display());
        assert!(err.contains(says), "{}: {err}", path.display());
        assert!(!err.contains("panicked"), "{err}");
    }
    // A file cut in its middle: what is before the cut, and a word about the cut.
    let (_, _, err) = lps(&["replay", s(&garbled)]);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn the_fleet_records_only_what_a_replay_can_rebuild() {
    let (ok, _, err) = lps(&["fleet", "--record", "x.mcap"]);
    assert!(!ok);
    assert!(err.contains("--record needs --scenario"), "{err}");
    let (ok, _, err) = lps(&[
        "fleet",
        "--scenario",
        SCENARIO,
        "--beacons",
        "b.json",
        "--record",
        "x.mcap",
    ]);
    assert!(!ok);
    assert!(err.contains("leave out --camera and --beacons"), "{err}");
}

/// `lps up` of test 2 for `duration` sim seconds, recorded to `file` (with the frames when
/// `frames`), read back.
fn record_up(file: &Path, duration: &str, frames: bool) -> viewers::replay::Recorded {
    common::record_up(SCENARIO, file, duration, frames);
    viewers::replay::read(file).unwrap()
}

#[test]
fn record_frames_puts_each_camera_s_frames_in_the_file_as_foxglove_images() {
    let dir = tempfile::tempdir().unwrap();
    let rec = record_up(&dir.path().join("frames.mcap"), "2", true);
    assert!(rec.info.frames);
    let images = rec
        .topics
        .get("/lps/cameras/C1/image")
        .copied()
        .unwrap_or(0);
    assert!(images > 5, "{:?}", rec.topics);
    assert!(
        !rec.topics.contains_key("lps/cameras/C1/image"),
        "frames are recorded once"
    );
    let (schema, encoding, _) = &rec.schemas["/lps/cameras/C1/image"];
    assert_eq!(
        (schema.as_str(), encoding.as_str()),
        ("foxglove.RawImage", "jsonschema")
    );
    let first: serde_json::Value =
        serde_json::from_slice(&rec.first_messages["/lps/cameras/C1/image"]).unwrap();
    assert_eq!(
        (&first["width"], &first["encoding"]),
        (&768.into(), &"mono8".into())
    );
    // Without --record-frames, no frames: nobody asks the edges for them.
    let rec = record_up(&dir.path().join("plain.mcap"), "1", false);
    assert!(!rec.info.frames);
    assert!(
        rec.topics.keys().all(|t| !t.ends_with("/image")),
        "{:?}",
        rec.topics
    );
}

#[test]
fn frames_and_foxglove_options_are_checked() {
    let (ok, _, err) = lps(&["up", "--scenario", SCENARIO, "--record-frames"]);
    assert!(!ok);
    assert!(err.contains("--record"), "{err}");
    let (ok, _, err) = lps(&["up", "--scenario", SCENARIO, "--foxglove", "localhost"]);
    assert!(!ok);
    assert!(err.contains("--foxglove localhost"), "{err}");
}

#[test]
fn the_recorded_demo_replays_to_its_estimates_to_the_bit() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("demo.mcap");
    let out = dir.path().join("out");
    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let (_, _, err) = lps(&[
        "demo",
        "--web",
        "off",
        "--listen",
        &listen,
        "--out",
        s(&out),
        "--record",
        s(&file),
    ]);
    assert!(err.contains("recorded"), "{err}");
    // The demo's cameras run free at 25 and 30 Hz: where two of them see a robot's beacon, its
    // estimates fuse two or more views. Measured with a release build on a quiet machine:
    // 94-98 % (BENCHMARKS.md); here, a debug build beside the other tests, the cameras fall
    // behind at twice real time (60 % was seen), against 2-4 % when views waited for a shared
    // trigger.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let mut seen_by_two = 0;
    for r in report["robots"].as_array().unwrap() {
        let m = &r["mode_fraction"];
        if let Some(f) = m["fused_where_two_see"].as_f64() {
            seen_by_two += 1;
            assert!(
                f >= 0.4,
                "{}: {:.1} % of {} estimates where two cameras see it fused two views",
                r["robot"],
                100.0 * f,
                m["estimates_where_two_see"]
            );
        }
    }
    assert!(seen_by_two >= 3, "{report}");
    let rec = viewers::replay::read(&file).unwrap();
    let robots: std::collections::BTreeSet<&str> =
        rec.estimates.iter().map(|p| p.robot.as_str()).collect();
    assert_eq!(robots.len(), 4, "{robots:?}");
    let (ok, out, err) = lps(&["replay", "--check", s(&file)]);
    assert!(ok, "{out}{err}");
    assert!(out.contains("identical to the bit"), "{out}{err}");
}
