//! The self-calibration's solve time against cameras × robot poses: a ring of C cameras
//! (radius 4.5 m, 2.6 m up, all looking at the middle) and P robot poses anywhere in the middle
//! 3 × 3 m, each seen by the cameras whose images hold its T (centroid noise 0.05 px); camera 1
//! fixed, the others started 2 cm and 0.5° off. One iteration: `fleet::selfcal::adjust` from
//! the captures to the adjusted cameras (starts, links, the sparse bundle, misfit checks).
//!
//! `cargo bench -p fleet --bench selfcal -- --warm-up-time 1 --measurement-time 10`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use schemas::beacon::t_design;

#[path = "../tests/common/synthetic.rs"]
#[allow(dead_code)]
mod synthetic;

#[path = "../tests/common/selfcal_scene.rs"]
#[allow(dead_code)]
mod selfcal_scene;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("selfcal_adjust");
    group.sample_size(10);
    let design = t_design("r1", 0.1, 0.06, 0.3);
    for (cameras, poses) in [(4, 1_000), (4, 10_000), (10, 1_000), (10, 10_000)] {
        let truth = selfcal_scene::camera_ring(cameras, 4.5, 2.6);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let robot_poses: Vec<Vec<[f64; 3]>> = (0..poses)
            .map(|_| {
                vec![[
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-3.1..3.1),
                ]]
            })
            .collect();
        let designs = vec![design.clone()];
        let captures =
            selfcal_scene::selfcal_captures(&truth, &designs, &robot_poses, 0.05, &mut rng);
        let start: Vec<_> = truth
            .iter()
            .enumerate()
            .map(|(i, cam)| {
                if i == 0 {
                    cam.clone()
                } else {
                    selfcal_scene::perturbed(cam, 0.02, 0.5f64.to_radians(), &mut rng)
                }
            })
            .collect();
        let views: usize = captures.iter().map(|k| k.views.len()).sum();
        group.bench_function(
            BenchmarkId::from_parameter(format!("{cameras}cams_{poses}poses_{views}views")),
            |b| {
                b.iter(|| {
                    fleet::selfcal::adjust(black_box(&start), &designs, &[0], &captures).unwrap()
                })
            },
        );
    }
    // What the running fleet does once a second while it places a camera: one free camera
    // among fixed ones, the latest `MAX_PLACEMENT_CAPTURES` captures of two robots.
    let truth = selfcal_scene::camera_ring(4, 4.5, 2.6);
    let designs = vec![design.clone(), t_design("r2", 0.13, 0.085, 0.3)];
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let robot_poses: Vec<Vec<[f64; 3]>> = (0..fleet::placement::MAX_PLACEMENT_CAPTURES)
        .map(|_| {
            (0..2)
                .map(|r| {
                    [
                        rng.random_range(-1.5..1.5) + r as f64 * 0.1,
                        rng.random_range(-1.5..1.5),
                        rng.random_range(-3.1..3.1),
                    ]
                })
                .collect()
        })
        .collect();
    let captures = selfcal_scene::selfcal_captures(&truth, &designs, &robot_poses, 0.05, &mut rng);
    let mut start = truth.clone();
    start[3] = selfcal_scene::perturbed(&truth[3], 0.02, 0.3f64.to_radians(), &mut rng);
    group.bench_function(
        BenchmarkId::from_parameter(format!(
            "live_placement_1_free_of_4cams_{}captures",
            captures.len()
        )),
        |b| {
            b.iter(|| {
                fleet::selfcal::adjust(black_box(&start), &designs, &[0, 1, 2], &captures).unwrap()
            })
        },
    );
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
