//! Naming the views whose T named no robot: by the nearest robot of their capture projected
//! through a placed camera, or, for a camera not yet placed, by a consensus of hypotheses of
//! its pose. Pixels are raw (OpenCV's); robot poses on their design's beacon plane.

use std::collections::BTreeMap;

use nalgebra::{IsometryMatrix3, Point2, Point3};
use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;

use super::bundle::RobotPose;
use super::start::PlanePoint;
use super::{
    ASSOCIATE_PX, CONSENSUS_MIN_SEPARATION_M, CONSENSUS_MIN_VIEWS, CONSENSUS_PX, CONSENSUS_SAMPLES,
    Capture, Slot, View, place, world_discs,
};

/// Name the unnamed views of placed cameras by the nearest projected robot of their capture.
pub(super) fn associate(
    cameras: &[Camera],
    designs: &[BeaconDesign],
    captures: &[Capture],
    names: &mut [Vec<Option<usize>>],
    starts: &BTreeMap<Slot, RobotPose>,
) {
    for (index, camera) in cameras.iter().enumerate() {
        if camera.camera_from_world.is_some() {
            name_views(
                camera,
                index,
                designs,
                captures,
                names,
                starts,
                ASSOCIATE_PX,
            );
        }
    }
}

/// The mean distance (px) between `discs` (world points) projected through `camera` and
/// `pixels`; `None` when one falls behind it.
pub fn mean_distance_px(
    camera: &Camera,
    discs: &[Point3<f64>],
    pixels: &[Point2<f64>],
) -> Option<f64> {
    let mut sum = 0.0;
    for (w, seen) in discs.iter().zip(pixels) {
        sum += (camera.project(w).ok()? - seen).norm();
    }
    Some(sum / discs.len().max(1) as f64)
}

/// Of candidates scored by distance (px), the nearest when it is nearer than `limit_px` and at
/// most half as near as the next: the rule every T without a robot's name is named by.
pub fn unique_nearest<T: Copy>(mut scored: Vec<(f64, T)>, limit_px: f64) -> Option<T> {
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    match scored.as_slice() {
        [(best, t), rest @ ..]
            if *best < limit_px && rest.first().is_none_or(|s| s.0 > 2.0 * best) =>
        {
            Some(*t)
        }
        _ => None,
    }
}

/// The robots of capture `k` not yet named in `view`'s camera, nearest first: the mean
/// distance (px) from the view's discs to the robot's discs projected through `camera`.
fn nearest_robots(
    camera: &Camera,
    k: usize,
    view: &View,
    designs: &[BeaconDesign],
    captures: &[Capture],
    names: &[Vec<Option<usize>>],
    starts: &BTreeMap<Slot, RobotPose>,
) -> Vec<(f64, usize)> {
    let taken: Vec<usize> = captures[k]
        .views
        .iter()
        .zip(&names[k])
        .filter(|(v, _)| v.camera == view.camera)
        .filter_map(|(_, n)| *n)
        .collect();
    let mut scored: Vec<(f64, usize)> = Vec::new();
    for (robot, design) in designs.iter().enumerate() {
        let Some(pose) = starts.get(&(k, robot)) else {
            continue;
        };
        if taken.contains(&robot) {
            continue;
        }
        let pixels = view.elements.map(|c| c.pixel);
        if let Some(d) = mean_distance_px(camera, &world_discs(design, pose), &pixels) {
            scored.push((d, robot));
        }
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    scored
}

/// Name camera `index`'s unnamed views through `camera` (its pose, or a hypothesis of it): the
/// nearest robot, if nearer than `limit_px` and at most half as near as the next. Returns how
/// many were named.
fn name_views(
    camera: &Camera,
    index: usize,
    designs: &[BeaconDesign],
    captures: &[Capture],
    names: &mut [Vec<Option<usize>>],
    starts: &BTreeMap<Slot, RobotPose>,
    limit_px: f64,
) -> usize {
    let mut named = 0;
    for (k, capture) in captures.iter().enumerate() {
        for (i, view) in capture.views.iter().enumerate() {
            if view.camera != index || names[k][i].is_some() {
                continue;
            }
            let scored = nearest_robots(camera, k, view, designs, captures, names, starts);
            if let Some(robot) = unique_nearest(scored, limit_px) {
                names[k][i] = Some(robot);
                named += 1;
            }
        }
    }
    named
}

/// A camera with no pose whose views name no robot (several designs, and no extrinsics to
/// tell them apart by their metric T): which of its capture's robots is each T? A consensus
/// (RANSAC, Fischler & Bolles 1981): a hypothesis pairs two views of two captures with one
/// robot each, places the camera from their eight discs, and counts the views whose nearest
/// projected robot falls within [`CONSENSUS_PX`]; the best hypothesis names the views.
/// Returns how many were named.
pub(super) fn name_by_consensus(
    camera: &Camera,
    index: usize,
    designs: &[BeaconDesign],
    captures: &[Capture],
    names: &mut [Vec<Option<usize>>],
    starts: &BTreeMap<Slot, RobotPose>,
) -> usize {
    let mut candidates: Vec<(usize, usize, usize)> = Vec::new();
    for (k, capture) in captures.iter().enumerate() {
        for (i, view) in capture.views.iter().enumerate() {
            if view.camera != index || names[k][i].is_some() {
                continue;
            }
            for (_, robot) in nearest_robots(camera, k, view, designs, captures, names, starts)
                .into_iter()
                .chain(
                    // Unplaced, nothing projects: every started robot of the capture.
                    (0..designs.len())
                        .filter(|r| starts.contains_key(&(k, *r)))
                        .map(|r| (0.0, r)),
                )
            {
                if !candidates.contains(&(k, i, robot)) {
                    candidates.push((k, i, robot));
                }
            }
        }
    }
    if candidates.len() < 2 {
        return 0;
    }
    // SplitMix64: a fixed sequence, so the same captures give the same names.
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = |n: usize| {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        (schemas::mix::split_mix64(state) % n as u64) as usize
    };
    let mut best: Option<(usize, IsometryMatrix3<f64>)> = None;
    for _ in 0..CONSENSUS_SAMPLES {
        let (a, b) = (
            candidates[next(candidates.len())],
            candidates[next(candidates.len())],
        );
        if a.0 == b.0 {
            continue;
        }
        let (pa, pb) = (starts[&(a.0, a.2)], starts[&(b.0, b.2)]);
        if (pa.height_m - pb.height_m).abs() > 1e-3
            || (pa.x_m - pb.x_m).hypot(pa.y_m - pb.y_m) < CONSENSUS_MIN_SEPARATION_M
        {
            continue;
        }
        let points: Vec<PlanePoint> = [(a, pa), (b, pb)]
            .iter()
            .flat_map(|((k, i, r), pose)| {
                world_discs(&designs[*r], pose)
                    .into_iter()
                    .zip(captures[*k].views[*i].elements.map(|c| c.pixel))
            })
            .collect();
        let Ok(pose) = place::pose_from_plane_points(camera, pa.height_m, &points) else {
            continue;
        };
        let hypothesis = camera.clone().with_pose(pose);
        let mut support = 0;
        for (k, capture) in captures.iter().enumerate() {
            for (i, view) in capture.views.iter().enumerate() {
                if view.camera == index
                    && names[k][i].is_none()
                    && nearest_robots(&hypothesis, k, view, designs, captures, names, starts)
                        .first()
                        .is_some_and(|(d, _)| *d < CONSENSUS_PX)
                {
                    support += 1;
                }
            }
        }
        if best.as_ref().is_none_or(|(s, _)| support > *s) {
            best = Some((support, pose));
        }
    }
    match best {
        Some((support, pose)) if support >= CONSENSUS_MIN_VIEWS => {
            let hypothesis = camera.clone().with_pose(pose);
            name_views(
                &hypothesis,
                index,
                designs,
                captures,
                names,
                starts,
                CONSENSUS_PX,
            )
        }
        _ => 0,
    }
}
