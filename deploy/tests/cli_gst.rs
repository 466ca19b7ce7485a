//! `lps edge --source gst:PIPELINE` and `lps camera list`, in a build with the `gstreamer`
//! feature and without it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::lps;

#[cfg(not(feature = "gstreamer"))]
#[test]
fn a_gstreamer_source_without_the_feature_says_how_to_get_it() {
    let (ok, _, err) = lps(&[
        "edge",
        "--camera",
        "c1.json",
        "--source",
        "gst:videotestsrc",
    ]);
    assert!(!ok);
    assert!(
        err.contains("built without GStreamer: rebuild with --features gstreamer"),
        "{err}"
    );
    let (ok, _, err) = lps(&["camera", "list"]);
    assert!(!ok);
    assert!(err.contains("rebuild with --features gstreamer"), "{err}");
}

#[cfg(feature = "gstreamer")]
#[test]
fn a_malformed_pipeline_stops_the_edge_with_gstreamers_message() {
    let (ok, _, err) = lps(&[
        "edge",
        "--camera",
        "c1.json",
        "--source",
        "gst:videotestsrc ! nosuchelement",
    ]);
    assert!(!ok);
    assert!(err.contains("no element \"nosuchelement\""), "{err}");
}

#[cfg(feature = "gstreamer")]
#[test]
fn camera_list_names_the_cameras_found_with_their_formats_or_says_there_are_none() {
    let (ok, out, err) = lps(&["camera", "list"]);
    assert!(ok, "{err}");
    // This machine may or may not have a camera: either each is listed with its formats, or
    // the command says there is none.
    assert!(
        out.contains("no camera found by GStreamer's device monitor") || out.contains("formats"),
        "{out}"
    );
}
