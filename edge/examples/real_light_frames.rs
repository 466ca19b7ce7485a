//! Write frames of the real-light test set (`edge/tests/detect_real_light.rs`) as 8-bit PGM
//! files, with the camera file and the beacon registry they are detected with: the input of the
//! whole-process comparison with OpenCV (`tools/detect_vs_opencv.sh`).
//!
//!     cargo run --release -p edge --example real_light_frames -- DIR [COUNT]
//!
//! Frame k (0-based) is drawn as the test set's frames with robots are, from seed k: its light,
//! spots and 1–3 robots within 8 m.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    missing_debug_implementations
)]

#[path = "../tests/detect_common/mod.rs"]
mod detect_common;

use std::path::{Path, PathBuf};

use detect_common::{
    Light, NoiseTable, Rng, expose, plant_robots, random_spots, signal_ss, three_designs,
};
use schemas::scenario::Scenario;

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(dir) = args.next().map(PathBuf::from) else {
        eprintln!("usage: real_light_frames DIR [COUNT]");
        std::process::exit(2);
    };
    let count: u64 = args
        .next()
        .map_or(300, |c| c.parse().expect("COUNT: a number"));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario_path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/paper-test2.toml");
    let cam = Scenario::load(&scenario_path)
        .unwrap()
        .camera("C1")
        .unwrap()
        .clone();
    cam.save(&dir.join("C1.json")).unwrap();
    let reg = three_designs();
    std::fs::write(dir.join("beacons.json"), reg.to_json_string()).unwrap();
    let noise = NoiseTable::new(2026);
    let (w, h) = (cam.width, cam.height);
    for k in 0..count {
        let mut rng = Rng::new(k);
        let light = Light::random(&mut rng);
        let spot_count = (rng.uniform() * 8.0) as usize;
        let mut signal = signal_ss(
            w,
            h,
            &random_spots(&mut rng, w, h, spot_count),
            light.blur_sigma,
            1,
        );
        let count = 1 + (rng.uniform() * 3.0) as usize;
        let dimming = light.vignetting * 0.5;
        for (_, discs) in plant_robots(&mut rng, &cam, count, 8.0, dimming) {
            for (a, b) in signal
                .iter_mut()
                .zip(signal_ss(w, h, &discs, light.blur_sigma, 4))
            {
                *a += b;
            }
        }
        let data = expose(w, h, &signal, &light, &noise, k);
        let img = image::GrayImage::from_raw(w, h, data).unwrap();
        img.save(dir.join(format!("frame{k:04}.pgm"))).unwrap();
    }
    println!(
        "{count} frames, C1.json and beacons.json in {}",
        dir.display()
    );
}
