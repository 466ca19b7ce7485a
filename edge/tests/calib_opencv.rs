//! Cross-check with OpenCV: `cv2.calibrateCamera` (same model: k3 fixed) on the same detected
//! dot centres, stored with its result in `tests/data/calib/lab_centres.json` (see the README
//! there for how it was made). Ours must reach an RMS no worse than OpenCV's + 1 %.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use edge::calib::{IntrinsicsOptions, calibrate_intrinsics};
use nalgebra::Point2;
use schemas::target::Pattern;
use serde_json::Value;

fn fixture() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/calib/lab_centres.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn reaches_opencv_rms_on_the_same_centres() {
    let f = fixture();
    let pattern =
        Pattern::from_value(std::path::Path::new("lab_centres.json"), &f["pattern"]).unwrap();
    let views: Vec<Vec<Point2<f64>>> = f["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            v.as_array()
                .unwrap()
                .iter()
                .map(|p| Point2::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
                .collect()
        })
        .collect();
    let (w, h) = (
        f["image_width"].as_u64().unwrap() as u32,
        f["image_height"].as_u64().unwrap() as u32,
    );
    let c = calibrate_intrinsics(&pattern, &views, w, h, &IntrinsicsOptions::default()).unwrap();
    let cv = &f["opencv"];
    let cv_rms = cv["rms_px"].as_f64().unwrap();
    assert!(
        c.rms_px <= cv_rms * 1.01,
        "ours {} px, OpenCV {cv_rms} px",
        c.rms_px
    );
    // Same minimum: the parameters agree far inside their standard deviations.
    let k = &c.intrinsics;
    for (name, ours, sd) in [
        ("fx", k.fx, c.std_dev[0]),
        ("fy", k.fy, c.std_dev[1]),
        ("cx", k.cx, c.std_dev[2]),
        ("cy", k.cy, c.std_dev[3]),
    ] {
        let theirs = cv[name].as_f64().unwrap();
        assert!(
            (ours - theirs).abs() < 0.1 * sd.unwrap(),
            "{name}: ours {ours}, OpenCV {theirs}"
        );
    }
    let d = cv["distortion"].as_array().unwrap();
    assert!((k.distortion.k1 - d[0].as_f64().unwrap()).abs() < 1e-4);
    assert!((k.distortion.k2 - d[1].as_f64().unwrap()).abs() < 1e-4);
}
