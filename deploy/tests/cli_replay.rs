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

/// Each file of a split recording is a complete MCAP file: its summary and footer, the `lps`
/// metadata, its messages; what it says of itself.
fn read_alone(path: &Path) -> viewers::replay::Recorded {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap();
    assert!(summary.is_some(), "{}: no summary", path.display());
    let messages = mcap::MessageStream::new(&bytes).unwrap().count();
    let rec = viewers::replay::read(path).unwrap();
    assert!(
        rec.truncated.is_none(),
        "{}: {:?}",
        path.display(),
        rec.truncated
    );
    assert_eq!(messages as u64, rec.topics.values().sum::<u64>());
    assert!(rec.topics.contains_key("/lps/scene"), "{}", path.display());
    rec
}

#[test]
fn a_run_of_minutes_split_by_size_replays_as_one_to_the_bit() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("run.mcap");
    // Three minutes of test 2 on the fleet's clock, at twice real time.
    let (ok, _, err) = common::lps_up(
        &[],
        SCENARIO,
        &[
            "--time-scale",
            "2",
            "--duration",
            "180",
            "--record",
            s(&base),
            "--record-split-mb",
            "0.5",
        ],
    );
    assert!(ok, "{err}");
    assert!(!base.exists(), "a split run has no unnumbered file");
    let parts = viewers::record::parts::parts_of(&base);
    assert!(parts.len() >= 4, "{} parts; {err}", parts.len());
    let mut run = None;
    for (index, path) in &parts {
        let rec = read_alone(path);
        assert_eq!(rec.part, *index);
        assert_eq!(run.get_or_insert(rec.run.clone()), &rec.run);
        let size = std::fs::metadata(path).unwrap().len();
        // The size is reached at a chunk's close: up to one chunk (1 MiB before zstd) over.
        assert!(
            size < 500_000 + 1_048_576,
            "{}: {size} bytes",
            path.display()
        );
    }
    // What the core took and gave is written once, in its inputs and estimates; the robots are
    // drawn at 10 Hz.
    let rec = viewers::replay::read_run(std::slice::from_ref(&base)).unwrap();
    let twice = ["/observations", "/odometry", "/prediction"];
    assert!(
        rec.topics
            .keys()
            .all(|t| !twice.iter().any(|w| t.ends_with(w))),
        "{:?}",
        rec.topics
    );
    let (first, last) = rec.span_ns.unwrap();
    let span_s = (last - first) as f64 * 1e-9;
    assert!(span_s > 170.0, "{span_s} s");
    let drawn = rec.topics["/lps/robots"] as f64;
    assert!(
        drawn <= 10.0 * span_s + 2.0,
        "{drawn} robots drawn in {span_s} s"
    );
    assert!(
        rec.topics["/lps/r1/pose"] as f64 > 2.0 * drawn,
        "{:?}",
        rec.topics
    );
    let (ok, out, err) = lps(&["replay", "--check", s(&base)]);
    assert!(ok, "{out}{err}");
    assert!(out.contains("identical to the bit"), "{out}");
    assert!(
        out.contains(&format!("and {} parts after it", parts.len() - 1)),
        "{out}"
    );
    // The set in any order on the command line is the same run.
    let mut shuffled: Vec<&str> = parts.iter().rev().map(|(_, p)| s(p)).collect();
    shuffled.insert(0, "--check");
    shuffled.insert(0, "replay");
    let (ok, again, err) = lps(&shuffled);
    assert!(ok, "{again}{err}");
    assert_eq!(again, out);
    // A part missing from the middle is named.
    let gap: Vec<&str> = ["replay", s(&parts[0].1), s(&parts[2].1)].into();
    let (ok, _, err) = lps(&gap);
    assert!(!ok);
    assert!(err.contains("part 1 is missing"), "{err}");
}

#[test]
fn keep_removes_the_oldest_parts_and_excluded_channels_are_not_written() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("kept.mcap");
    let (ok, _, err) = common::lps_up(
        &[],
        SCENARIO,
        &[
            "--duration",
            "12",
            "--record",
            s(&base),
            "--record-split-s",
            "2",
            "--record-keep",
            "2",
            "--record-exclude",
            "lps/sim/**",
            "--record-exclude",
            "/lps/robots",
        ],
    );
    assert!(ok, "{err}");
    assert!(err.contains("removed past --record-keep"), "{err}");
    let parts = viewers::record::parts::parts_of(&base);
    let indices: Vec<u32> = parts.iter().map(|(i, _)| *i).collect();
    assert_eq!(indices.len(), 2, "{indices:?}");
    assert!(
        indices[0] >= 4 && indices[1] == indices[0] + 1,
        "{indices:?}"
    );
    for (_, path) in &parts {
        let rec = read_alone(path);
        assert_eq!(rec.excluded, ["lps/sim/**", "/lps/robots"]);
        assert!(
            rec.topics
                .keys()
                .all(|t| !t.starts_with("lps/sim/") && t != "/lps/robots"),
            "{:?}",
            rec.topics
        );
        assert!(
            rec.topics.contains_key("lps/fleet/inputs"),
            "{:?}",
            rec.topics
        );
        // Two seconds of the fleet's clock each (the last one cut by the stop), give or take the
        // few milliseconds by which the wire's and the core's log times interleave.
        let (first, last) = rec.span_ns.unwrap();
        assert!(
            last - first < 2_100_000_000,
            "{}: {first}..{last}",
            path.display()
        );
    }
    // What is left starts mid-run: the core cannot be rebuilt from it, and says why.
    let (ok, _, err) = lps(&["replay", "--check", s(&base)]);
    assert!(!ok);
    assert!(
        err.contains(&format!("starts at part {}", indices[0])),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // Its channels can still be read.
    let (ok, out, err) = lps(&["replay", "--channels", s(&base)]);
    assert!(ok, "{err}");
    assert!(out.contains("lps/fleet/inputs"), "{out}");
}

#[test]
fn split_options_are_checked() {
    let cases: [(&[&str], &str); 5] = [
        (
            &[
                "--record",
                "x.mcap",
                "--record-keep",
                "0",
                "--record-split-s",
                "1",
            ],
            "--record-keep 0",
        ),
        (
            &["--record", "x.mcap", "--record-keep", "3"],
            "needs --record-split-mb or --record-split-s",
        ),
        (
            &["--record", "x.mcap", "--record-split-mb", "0"],
            "--record-split-mb 0: give a number above 0",
        ),
        (
            &["--record", "x.mcap", "--record-split-s", "NaN"],
            "--record-split-s NaN",
        ),
        (
            &["--record", "x.mcap", "--record-exclude", "lps/#"],
            "--record-exclude \"lps/#\"",
        ),
    ];
    for (extra, says) in cases {
        let mut args = vec!["up", "--scenario", SCENARIO, "--web", "off"];
        args.extend_from_slice(extra);
        let (ok, _, err) = lps(&args);
        assert!(!ok, "{args:?}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
