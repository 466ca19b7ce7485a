//! Cameras calibrated from the robots they track: every camera's pose estimated together with
//! the robots' poses from the beacon discs the cameras saw, one or more cameras holding the world
//! frame. Each robot carries a rigid, known target (its T, at its design's height on the floor),
//! so robots driving or standing anywhere are a calibration target that covers the whole floor.
//!
//! Steps ([`adjust`]):
//! 1. Each robot pose of a capture starts from one camera already placed (a fixed one first):
//!    the T on the beacon plane (§4.2).
//! 2. A camera without extrinsics is placed from the discs of those poses it saw
//!    ([`place::place_from_plane`]); its own robot poses then start the next round.
//! 3. A view whose T named no robot (a camera without extrinsics cannot tell two designs
//!    apart) is given the robot of its capture whose discs project nearest its own.
//! 4. Every camera must be linked to a fixed one: a chain of robot poses each seen by two
//!    cameras. The bundle ([`bundle`]) then moves every free camera and every robot pose; views
//!    that still miss by far (a look-alike taken for a T, a T given the wrong robot) are left
//!    out and it is solved again.
//! 5. With [`AdjustOptions::refine_intrinsics`], the bundle estimates the cameras' intrinsics
//!    too (fx, fy, cx, cy, k1, k2, p1, p2; k3 held). Where the views leave one undetermined
//!    (its standard deviation moves the image's corner by more than
//!    [`MAX_INTRINSIC_CORNER_PX`]), the worst is held at the value given and the bundle solved
//!    again from the same start, until every one still estimated is determined; a camera with
//!    fewer than [`MIN_INTRINSICS_VIEWS`] views, or whose estimate is not a camera, keeps them
//!    all. [`CameraResult::intrinsics_held`] says why.
//!
//! Observability. The T's metric size and known height fix the scale, and the fixed cameras
//! the world frame. Every T sits on a plane parallel to the floor, so a camera that sees one
//! design height only sees a plane: a plane's image is a homography (8 numbers) against the
//! pose's 6 and the pinhole's 4, and only the lens distortion (which acts about the principal
//! point, in normalized coordinates) tells the remaining two apart. Designs at two or more
//! heights make the points three-dimensional and every intrinsic determined. The covariances
//! say which case a camera is in.
//!
//! Frames and units: world metres, z up; camera and pixels OpenCV's (docs/DESIGN.md). A camera's
//! covariance is that of (δω, δc): a rotation about world axes (radians) and the optical centre
//! in the world (metres); its intrinsics' are in pixels (fx, fy, cx, cy) and unitless (k1, k2,
//! p1, p2).

pub mod bundle;
pub mod place;

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{IsometryMatrix3, Matrix2, Matrix6, Point2, Point3, SMatrix, Vector2, Vector3};
use schemas::beacon::{BeaconDesign, Element};
use schemas::camera::Camera;

use crate::localize::{BeaconView, Centroid, Method, locate};
use bundle::{
    Bundle, CameraPose, Disc, INTRINSIC_NAMES, INTRINSIC_PARAMETERS, IntrinsicsMask, RobotPose,
};

/// Huber's threshold on a disc's whitened residual (σ): residuals of the centroids' own noise
/// (within 3 σ) count in full, beyond it linearly, so a disc a reflection pulls off moves the
/// solution by a bounded amount.
pub const HUBER_K: f64 = 3.0;
/// A view whose worst disc misses by more than this many σ after the adjustment is left out
/// (a look-alike taken for a T, or a T given the wrong robot: tens to hundreds of σ).
pub const GROSS_SIGMA: f64 = 10.0;
/// ... or by more than this many times the median view's RMS (σ), when the centroid
/// covariances understate the noise.
pub const GROSS_FACTOR: f64 = 5.0;
/// Rounds of leaving out gross views and solving again.
pub const MAX_ROUNDS: usize = 4;
/// A T without a robot's name is given the robot whose discs, projected, fall nearest its own,
/// if nearer than this mean distance (px; a camera 2 cm and 0.5° off its start projects a disc
/// about 7 px off at 3 m) and at most half as near as the next robot.
pub const ASSOCIATE_PX: f64 = 25.0;
/// Hypotheses tried to name the T's of a camera with no pose ([`name_by_consensus`]): with a
/// third of the pairings right (three robots in view), one hypothesis in nine is right, so 400
/// miss them all with probability (8/9)^400 ≈ 4e-21.
pub const CONSENSUS_SAMPLES: usize = 400;
/// A view supports a hypothesis when its nearest projected robot is this near (mean px): a
/// camera placed from two T's is off by a few pixels across the image.
pub const CONSENSUS_PX: f64 = 15.0;
/// The two T's of a hypothesis are this far apart at least (metres): closer, they fix the
/// camera's rotation badly.
pub const CONSENSUS_MIN_SEPARATION_M: f64 = 0.5;
/// The best hypothesis names the views only with this many supporting views.
pub const CONSENSUS_MIN_VIEWS: usize = 6;
/// Levenberg–Marquardt iterations per solve (it converges in 5–15 from a start a few
/// centimetres off).
pub const MAX_ITERATIONS: usize = 100;
/// A camera's intrinsics are estimated only from this many views at least: each T is 4 discs
/// where a target calibration's image is 30 dots, and 20 T's spread over the image are about
/// the 3 images a target calibration needs at the least (its own check on the covariances
/// below is what decides).
pub const MIN_INTRINSICS_VIEWS: usize = 20;
/// A camera keeps the intrinsics it was given when the standard deviation of one of the
/// estimated ones moves the image's corner by more than this (px): a target calibration's
/// intrinsics move it by a tenth to a few tenths of a pixel (BENCHMARKS.md), so an estimate
/// less sure than this one is no refinement.
pub const MAX_INTRINSIC_CORNER_PX: f64 = 1.0;

/// Which cameras' intrinsics the adjustment estimates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum RefineIntrinsics {
    /// None: every camera keeps its intrinsics (the poses-only bundle).
    #[default]
    Held,
    /// The free cameras'.
    Free,
    /// Every camera's, the fixed ones' too (their poses still hold the world frame).
    All,
}

/// How [`adjust_with`] adjusts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AdjustOptions {
    pub refine_intrinsics: RefineIntrinsics,
}

/// A camera's intrinsics' covariance, in [`INTRINSIC_NAMES`]' order.
pub type IntrinsicsCovariance = SMatrix<f64, INTRINSIC_PARAMETERS, INTRINSIC_PARAMETERS>;

/// One camera's view of one T at a capture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Index into the cameras given to [`adjust`].
    pub camera: usize,
    /// Index into the designs, when the detector named the robot.
    pub robot: Option<usize>,
    /// The centroids of A, B, C, D (raw pixels, covariance px²).
    pub elements: [Centroid; 4],
}

/// The views of one capture instant (every camera's frame of one trigger).
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// Names the capture in errors and reports (a line of a frames file).
    pub label: String,
    pub views: Vec<View>,
}

/// One camera after the adjustment.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraResult {
    /// The camera with its adjusted extrinsics.
    pub camera: Camera,
    pub fixed: bool,
    /// The camera had no extrinsics and was placed from the robots.
    pub placed_from_robots: bool,
    /// Views used, and views left out as gross misfits.
    pub views: usize,
    pub dropped_views: usize,
    /// RMS of its discs' residuals, raw pixels.
    pub rms_px: f64,
    /// Covariance of (δω, δc) (rad², rad·m, m²), scaled by the variance factor; `None` when
    /// fixed.
    pub covariance: Option<Matrix6<f64>>,
    /// How far the adjustment moved the camera from the extrinsics it was given (metres,
    /// radians); `None` when it had none.
    pub centre_shift_m: Option<f64>,
    pub rotation_shift_rad: Option<f64>,
    /// Covariance of its intrinsics ([`INTRINSIC_NAMES`]' order; px², px, 1), scaled as the
    /// pose's, when some were estimated (`camera.intrinsics` holds the estimate); the rows and
    /// columns of those held are zero. `None` when it kept every intrinsic it was given.
    pub intrinsics_covariance: Option<IntrinsicsCovariance>,
    /// Which intrinsics were estimated.
    pub intrinsics_estimated: IntrinsicsMask,
    /// Why intrinsics that were to be estimated were held, one reason each time some were.
    pub intrinsics_held: Vec<String>,
}

impl CameraResult {
    /// Standard deviations of the optical centre along world x, y, z (metres).
    pub fn centre_std_m(&self) -> Option<Vector3<f64>> {
        self.covariance.as_ref().map(|c| camera_std(c).1)
    }

    /// Standard deviations of the rotation about world x, y, z (radians).
    pub fn rotation_std_rad(&self) -> Option<Vector3<f64>> {
        self.covariance.as_ref().map(|c| camera_std(c).0)
    }

    /// Standard deviations of the intrinsics, [`INTRINSIC_NAMES`]' order (px for fx, fy, cx,
    /// cy), `None` for one held; `None` when none was estimated.
    pub fn intrinsics_std(&self) -> Option<[Option<f64>; INTRINSIC_PARAMETERS]> {
        self.intrinsics_covariance.as_ref().map(|c| {
            std::array::from_fn(|i| self.intrinsics_estimated[i].then(|| c[(i, i)].max(0.0).sqrt()))
        })
    }
}

/// The standard deviations in a camera's covariance of (δω, δc): of its rotation about world
/// x, y, z (radians) and of its optical centre along them (metres).
pub fn camera_std(cov: &Matrix6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let d = cov.diagonal().map(f64::sqrt);
    (
        d.fixed_rows::<3>(0).into_owned(),
        d.fixed_rows::<3>(3).into_owned(),
    )
}

/// The adjustment's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Adjustment {
    /// Every camera, in the order given.
    pub cameras: Vec<CameraResult>,
    /// Robot poses estimated (capture × robot seen by a free camera).
    pub robot_poses: usize,
    /// Views used, left out as gross misfits, and left out without a robot (or with a name the
    /// robot's pose does not bear out).
    pub views: usize,
    pub dropped_views: usize,
    pub unnamed_views: usize,
    /// RMS of every disc's residual, raw pixels.
    pub rms_px: f64,
    /// χ² per degree of freedom (1 when the centroid covariances are right).
    pub variance_factor: f64,
    pub iterations: usize,
}

/// Why the cameras could not be adjusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SelfcalError {
    #[error("no camera is fixed: at least one must hold the world frame")]
    NoFixedCamera,
    #[error("camera {camera} is fixed but has no extrinsics to hold the world frame with")]
    FixedWithoutPose { camera: String },
    #[error("capture {capture}: {what}")]
    BadView { capture: String, what: String },
    #[error(
        "no capture links camera(s) {} to a fixed camera ({}): a robot seen by both at one \
         instant, or a chain of such",
        .cameras.join(", "), .fixed.join(", ")
    )]
    NotLinked {
        cameras: Vec<String>,
        fixed: Vec<String>,
    },
    #[error("camera {camera} has no extrinsics and could not be placed from the robots: {reason}")]
    NotPlaced { camera: String, reason: String },
    #[error("no capture shows a robot to a camera to adjust")]
    NothingToAdjust,
    #[error("the adjustment failed: {what}")]
    Failed { what: String },
}

/// A robot pose's slot: capture index and design index.
type Slot = (usize, usize);

/// A view the bundle uses: capture, view index in it, design.
#[derive(Debug, Clone, Copy)]
struct Used {
    capture: usize,
    view: usize,
    robot: usize,
}

/// Adjust the cameras not in `fixed` (indices into `cameras`) from the captures' views of the
/// robots of `designs`. Cameras without extrinsics are placed first. Every camera keeps its
/// intrinsics ([`adjust_with`] estimates them too).
pub fn adjust(
    cameras: &[Camera],
    designs: &[BeaconDesign],
    fixed: &[usize],
    captures: &[Capture],
) -> Result<Adjustment, SelfcalError> {
    adjust_with(cameras, designs, fixed, captures, &AdjustOptions::default())
}

/// [`adjust`], with the cameras' intrinsics estimated as `options` say.
pub fn adjust_with(
    cameras: &[Camera],
    designs: &[BeaconDesign],
    fixed: &[usize],
    captures: &[Capture],
    options: &AdjustOptions,
) -> Result<Adjustment, SelfcalError> {
    if fixed.is_empty() {
        return Err(SelfcalError::NoFixedCamera);
    }
    for &f in fixed {
        let cam = cameras.get(f).ok_or_else(|| SelfcalError::Failed {
            what: format!("fixed camera index {f} out of range"),
        })?;
        if cam.camera_from_world.is_none() {
            return Err(SelfcalError::FixedWithoutPose {
                camera: cam.name.clone(),
            });
        }
    }
    validate(cameras, designs, captures)?;
    let is_fixed: Vec<bool> = (0..cameras.len()).map(|c| fixed.contains(&c)).collect();
    let refine: Vec<bool> = is_fixed
        .iter()
        .map(|&f| match options.refine_intrinsics {
            RefineIntrinsics::Held => false,
            RefineIntrinsics::Free => !f,
            RefineIntrinsics::All => true,
        })
        .collect();
    // Which intrinsics of each camera are to be estimated, and why others were held.
    let mut to_estimate: Vec<IntrinsicsMask> =
        refine.iter().map(|&r| [r; INTRINSIC_PARAMETERS]).collect();
    let mut held: Vec<Vec<String>> = vec![Vec::new(); cameras.len()];
    let mut current: Vec<Camera> = cameras.to_vec();
    let mut names: Vec<Vec<Option<usize>>> = captures
        .iter()
        .map(|k| k.views.iter().map(|v| v.robot).collect())
        .collect();
    let mut starts: BTreeMap<Slot, RobotPose> = BTreeMap::new();
    let mut place_errors: Vec<Option<String>> = vec![None; cameras.len()];

    // Rounds: poses from placed cameras, names by projection, cameras placed from poses.
    for _ in 0..=cameras.len() {
        start_poses(&current, designs, &is_fixed, captures, &names, &mut starts);
        associate(&current, designs, captures, &mut names, &starts);
        let mut placed_any = false;
        for c in 0..current.len() {
            if current[c].camera_from_world.is_some() {
                continue;
            }
            let placed =
                place_camera(&current[c], c, designs, captures, &names, &starts).or_else(|first| {
                    if name_by_consensus(&current[c], c, designs, captures, &mut names, &starts) > 0
                    {
                        place_camera(&current[c], c, designs, captures, &names, &starts)
                    } else {
                        Err(first)
                    }
                });
            match placed {
                Ok(pose) => {
                    current[c].camera_from_world = Some(pose);
                    place_errors[c] = None;
                    placed_any = true;
                }
                Err(reason) => place_errors[c] = Some(reason),
            }
        }
        if !placed_any {
            break;
        }
    }

    let mut left_out: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut solved_once = None;
    let mut used = Vec::new();
    let mut unnamed_views = 0;
    for round in 0..MAX_ROUNDS {
        let moves: Vec<bool> = (0..cameras.len())
            .map(|c| !is_fixed[c] || to_estimate[c].iter().any(|e| *e))
            .collect();
        (used, unnamed_views) = collect_used(
            &current, designs, &moves, captures, &names, &starts, &left_out,
        );
        check_links(&current, &is_fixed, captures, &used, &place_errors)?;
        let mut views_of = vec![0usize; cameras.len()];
        for u in &used {
            views_of[captures[u.capture].views[u.view].camera] += 1;
        }
        for c in 0..cameras.len() {
            if to_estimate[c].iter().any(|e| *e) && views_of[c] < MIN_INTRINSICS_VIEWS {
                to_estimate[c] = [false; INTRINSIC_PARAMETERS];
                held[c].push(format!(
                    "{} views: at least {MIN_INTRINSICS_VIEWS} to estimate its intrinsics",
                    views_of[c]
                ));
            }
        }
        // Solved with every intrinsic to refine, then again without the one the views
        // determine worst of each camera where one is not determined, from the same start.
        let (bundle, slots, disc_view, solved) = loop {
            let estimated: Vec<IntrinsicsMask> = (0..cameras.len())
                .map(|c| match current[c].camera_from_world {
                    Some(_) => to_estimate[c],
                    None => [false; INTRINSIC_PARAMETERS],
                })
                .collect();
            let (bundle, slots, disc_view) = build(
                &current, designs, &is_fixed, &estimated, captures, &used, &starts,
            );
            if slots.is_empty() {
                return Err(SelfcalError::NothingToAdjust);
            }
            let solved =
                bundle
                    .clone()
                    .solve(MAX_ITERATIONS)
                    .ok_or_else(|| SelfcalError::Failed {
                        what: "a disc falls behind its camera at the start".into(),
                    })?;
            let mut again = false;
            for c in 0..cameras.len() {
                if !estimated[c].iter().any(|e| *e) {
                    continue;
                }
                let undetermined = intrinsics_undetermined(
                    &current[c],
                    &solved.intrinsics[c],
                    &estimated[c],
                    solved.intrinsics_covariances[c].as_ref(),
                );
                let Some((which, reason)) = undetermined else {
                    continue;
                };
                tracing::info!(camera = %cameras[c].name, %reason, "intrinsics held");
                match which {
                    Some(i) => to_estimate[c][i] = false,
                    None => to_estimate[c] = [false; INTRINSIC_PARAMETERS],
                }
                held[c].push(reason);
                again = true;
            }
            if !again {
                break (bundle, slots, disc_view, solved);
            }
        };
        let at_min = Bundle {
            poses_of_cameras: solved.poses_of_cameras.clone(),
            intrinsics: solved.intrinsics.clone(),
            robots: solved.robots.clone(),
            ..bundle
        };
        // The solution is the next round's start.
        for (slot, robot) in slots.iter().zip(&solved.robots) {
            starts.insert(*slot, *robot);
        }
        for (c, pose) in solved.poses_of_cameras.iter().enumerate() {
            current[c].camera_from_world = Some(camera_from_world(pose));
            current[c].intrinsics = solved.intrinsics[c];
        }
        // Each view's worst disc and RMS, whitened.
        let norms = at_min.whitened_norms();
        let mut worst = vec![0.0f64; used.len()];
        let mut sum2 = vec![0.0f64; used.len()];
        for (d, n) in disc_view.iter().zip(&norms) {
            let n = n.unwrap_or(f64::INFINITY);
            worst[*d] = worst[*d].max(n);
            sum2[*d] += n * n;
        }
        let mut rms: Vec<f64> = sum2.iter().map(|s| (s / 4.0).sqrt()).collect();
        rms.sort_by(f64::total_cmp);
        let median = rms.get(rms.len() / 2).copied().unwrap_or(0.0);
        let limit = GROSS_SIGMA.max(GROSS_FACTOR * median);
        let gross: Vec<(usize, usize)> = (0..used.len())
            .filter(|&v| worst[v] > limit)
            .map(|v| (used[v].capture, used[v].view))
            .collect();
        // With the cameras closer, views without a robot's name may find theirs now.
        let named_before = names.iter().flatten().flatten().count();
        associate(&current, designs, captures, &mut names, &starts);
        let named = names.iter().flatten().flatten().count() - named_before;
        if (gross.is_empty() && named == 0) || round + 1 == MAX_ROUNDS {
            solved_once = Some((at_min, solved));
            break;
        }
        tracing::debug!(round, dropped = gross.len(), named, limit, "solving again");
        left_out.extend(gross);
    }
    let Some((at_min, solved)) = solved_once else {
        return Err(SelfcalError::NothingToAdjust);
    };

    let pixel = at_min.pixel_residuals();
    let mut per_cam = vec![(0usize, 0.0f64); cameras.len()];
    let mut views_per_cam = vec![0usize; cameras.len()];
    for u in &used {
        views_per_cam[captures[u.capture].views[u.view].camera] += 1;
    }
    for (d, r) in at_min.discs.iter().zip(&pixel) {
        let e = &mut per_cam[d.camera];
        e.0 += 1;
        e.1 += r.unwrap_or(f64::INFINITY).powi(2);
    }
    let total: (usize, f64) = per_cam
        .iter()
        .fold((0, 0.0), |a, (n, s)| (a.0 + n, a.1 + s));
    let mut dropped = vec![0usize; cameras.len()];
    for &(k, i) in &left_out {
        dropped[captures[k].views[i].camera] += 1;
    }
    let results = cameras
        .iter()
        .enumerate()
        .map(|(c, original)| {
            // A fixed camera keeps its pose to the bit (the round trip through the bundle's
            // parametrization would move it by a rounding).
            let pose = match (&original.camera_from_world, is_fixed[c]) {
                (Some(p), true) => *p,
                _ => camera_from_world(&solved.poses_of_cameras[c]),
            };
            let (centre_shift_m, rotation_shift_rad) = match &original.camera_from_world {
                Some(start) => {
                    let c0 = start.inverse() * Point3::origin();
                    let c1 = pose.inverse() * Point3::origin();
                    (
                        Some((c1 - c0).norm()),
                        Some(bundle::rotation_angle_rad(
                            &(pose.rotation * start.rotation.inverse()),
                        )),
                    )
                }
                None => (None, None),
            };
            let (n, s) = per_cam[c];
            let mut camera = original.clone().with_pose(pose);
            let intrinsics_covariance = solved.intrinsics_covariances[c];
            if intrinsics_covariance.is_some() {
                camera.intrinsics = solved.intrinsics[c];
            }
            CameraResult {
                camera,
                fixed: is_fixed[c],
                placed_from_robots: original.camera_from_world.is_none(),
                views: views_per_cam[c],
                dropped_views: dropped[c],
                rms_px: if n > 0 { (s / n as f64).sqrt() } else { 0.0 },
                covariance: solved.covariances[c],
                centre_shift_m,
                rotation_shift_rad,
                intrinsics_covariance,
                intrinsics_estimated: if intrinsics_covariance.is_some() {
                    to_estimate[c]
                } else {
                    [false; INTRINSIC_PARAMETERS]
                },
                intrinsics_held: held[c].clone(),
            }
        })
        .collect();
    Ok(Adjustment {
        cameras: results,
        robot_poses: solved.robots.len(),
        views: used.len(),
        dropped_views: left_out.len(),
        unnamed_views,
        rms_px: if total.0 > 0 {
            (total.1 / total.0 as f64).sqrt()
        } else {
            0.0
        },
        variance_factor: solved.variance_factor,
        iterations: solved.iterations,
    })
}

/// Why `estimate`, the intrinsics the bundle found for `camera` (those of `estimated`) with
/// covariance `cov`, is no refinement: `None` when it is one; else the intrinsic to hold (its
/// index; `None`: all of them) and the reason. Every intrinsic is held for a covariance the
/// views did not give, a number that is not finite or a focal length not positive, or a lens
/// model that cannot undistort the image's own corners; the one intrinsic whose standard
/// deviation moves the image's corner most, when by more than [`MAX_INTRINSIC_CORNER_PX`].
fn intrinsics_undetermined(
    camera: &Camera,
    estimate: &schemas::camera::Intrinsics,
    estimated: &IntrinsicsMask,
    cov: Option<&IntrinsicsCovariance>,
) -> Option<(Option<usize>, String)> {
    let Some(cov) = cov else {
        return Some((
            None,
            "the views do not determine its intrinsics (a singular system)".into(),
        ));
    };
    let numbers = bundle::intrinsic_values(estimate);
    if numbers.iter().chain(cov.iter()).any(|x| !x.is_finite())
        || estimate.fx <= 0.0
        || estimate.fy <= 0.0
    {
        return Some((
            None,
            "the estimate is not a camera (a number not finite, or fx or fy not positive)".into(),
        ));
    }
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let corners = [
        (-0.5, -0.5),
        (w - 0.5, -0.5),
        (-0.5, h - 0.5),
        (w - 0.5, h - 0.5),
    ];
    let mut worst: Option<(f64, usize)> = None;
    for (u, v) in corners {
        let Ok(n) = estimate.pixel_to_normalized(Point2::new(u, v)) else {
            return Some((
                None,
                format!("the estimated lens model cannot undistort the image's corner ({u}, {v})"),
            ));
        };
        let dist: Vector2<f64> = estimate.distortion.distort(n);
        let jacobian = bundle::intrinsics_jacobian(estimate, n, dist);
        for (i, j) in jacobian.iter().enumerate() {
            if !estimated[i] {
                continue;
            }
            let px = cov[(i, i)].max(0.0).sqrt() * j.norm();
            if worst.is_none_or(|(p, _)| px > p) {
                worst = Some((px, i));
            }
        }
    }
    match worst {
        Some((px, i)) if px > MAX_INTRINSIC_CORNER_PX => Some((
            Some(i),
            format!(
                "{} held: the views do not determine it, its standard deviation {:.3e} moves \
                 the image's corner by {px:.2} px (at most {MAX_INTRINSIC_CORNER_PX} px)",
                INTRINSIC_NAMES[i],
                cov[(i, i)].sqrt()
            ),
        )),
        _ => None,
    }
}

fn validate(
    cameras: &[Camera],
    designs: &[BeaconDesign],
    captures: &[Capture],
) -> Result<(), SelfcalError> {
    for capture in captures {
        let bad = |what: String| SelfcalError::BadView {
            capture: capture.label.clone(),
            what,
        };
        for v in &capture.views {
            if v.camera >= cameras.len() {
                return Err(bad(format!("camera index {} out of range", v.camera)));
            }
            if let Some(r) = v.robot
                && r >= designs.len()
            {
                return Err(bad(format!("robot index {r} out of range")));
            }
            for (e, c) in Element::ALL.iter().zip(&v.elements) {
                let finite = c.pixel.x.is_finite()
                    && c.pixel.y.is_finite()
                    && c.cov_px2.iter().all(|x| x.is_finite());
                if !finite || whiten(&c.cov_px2).is_none() {
                    return Err(bad(format!(
                        "camera {}: disc {}'s centroid or its covariance is not finite and \
                         positive definite",
                        cameras[v.camera].name,
                        e.name()
                    )));
                }
            }
        }
    }
    Ok(())
}

/// W with Wᵀ·W = cov⁻¹.
fn whiten(cov: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let info = cov.try_inverse()?;
    let l = info.cholesky()?.l();
    Some(l.transpose())
}

fn camera_pose(camera_from_world: &IsometryMatrix3<f64>) -> CameraPose {
    CameraPose {
        world_from_camera: camera_from_world.rotation.inverse(),
        centre_m: (camera_from_world.inverse() * Point3::origin()).coords,
    }
}

fn camera_from_world(pose: &CameraPose) -> IsometryMatrix3<f64> {
    let rotation = pose.world_from_camera.inverse();
    IsometryMatrix3::from_parts((-(rotation * pose.centre_m)).into(), rotation)
}

/// Start every unstarted robot pose from one placed camera's view on the beacon plane, a
/// fixed camera's first.
fn start_poses(
    cameras: &[Camera],
    designs: &[BeaconDesign],
    is_fixed: &[bool],
    captures: &[Capture],
    names: &[Vec<Option<usize>>],
    starts: &mut BTreeMap<Slot, RobotPose>,
) {
    for (k, capture) in captures.iter().enumerate() {
        let mut order: Vec<usize> = (0..capture.views.len()).collect();
        order.sort_by_key(|&i| !is_fixed[capture.views[i].camera]);
        for i in order {
            let view = &capture.views[i];
            let Some(robot) = names[k][i] else { continue };
            if starts.contains_key(&(k, robot)) || cameras[view.camera].camera_from_world.is_none()
            {
                continue;
            }
            let design = &designs[robot];
            let bv = BeaconView {
                camera: &cameras[view.camera],
                elements: view.elements,
            };
            if let Ok(p) = locate(design, &[bv], Method::Plane) {
                starts.insert(
                    (k, robot),
                    RobotPose {
                        x_m: p.position_m.x,
                        y_m: p.position_m.y,
                        yaw_rad: p.yaw_rad,
                        height_m: design.height_m(),
                    },
                );
            }
        }
    }
}

/// The design's discs minus disc C, robot frame.
fn arms(design: &BeaconDesign) -> [Vector3<f64>; 4] {
    let c = design.element(Element::C);
    design.elements.map(|e| e - c)
}

fn world_discs(design: &BeaconDesign, pose: &RobotPose) -> [Point3<f64>; 4] {
    design.discs_in_world(pose.x_m, pose.y_m, pose.yaw_rad)
}

/// Name the unnamed views of placed cameras by the nearest projected robot of their capture.
fn associate(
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
fn name_by_consensus(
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
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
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

/// A disc on a beacon plane and its pixel.
type PlanePoint = (Point3<f64>, Point2<f64>);

/// Place an unplaced camera from the started poses of the robots it saw, on the plane of the
/// design height it saw most.
fn place_camera(
    camera: &Camera,
    index: usize,
    designs: &[BeaconDesign],
    captures: &[Capture],
    names: &[Vec<Option<usize>>],
    starts: &BTreeMap<Slot, RobotPose>,
) -> Result<IsometryMatrix3<f64>, String> {
    let mut by_height: Vec<(f64, Vec<PlanePoint>)> = Vec::new();
    let mut views = 0;
    for (k, capture) in captures.iter().enumerate() {
        for (i, view) in capture.views.iter().enumerate() {
            if view.camera != index {
                continue;
            }
            views += 1;
            let Some(robot) = names[k][i] else { continue };
            let Some(pose) = starts.get(&(k, robot)) else {
                continue;
            };
            let design = &designs[robot];
            let h = design.height_m();
            let g = match by_height.iter().position(|(g, _)| (g - h).abs() < 1e-3) {
                Some(g) => g,
                None => {
                    by_height.push((h, Vec::new()));
                    by_height.len() - 1
                }
            };
            for (w, c) in world_discs(design, pose).iter().zip(&view.elements) {
                if (w.z - h).abs() < 1e-3 {
                    by_height[g].1.push((*w, c.pixel));
                }
            }
        }
    }
    let Some((h, points)) = by_height.into_iter().max_by_key(|(_, p)| p.len()) else {
        return Err(format!(
            "none of its {views} views shows a robot that a placed camera saw at the same capture"
        ));
    };
    place::place_from_plane(camera, h, &points).map_err(|e| e.to_string())
}

/// The views the bundle uses: named, of a placed camera, with a started pose seen by a camera
/// that `moves` (something of it is estimated), not left out, and where the started pose
/// projects within [`ASSOCIATE_PX`] of the view (a look-alike given a robot's name in another
/// room would put the robot behind its camera); and the number of views without a robot, or
/// with a name their robot's pose does not bear out.
fn collect_used(
    cameras: &[Camera],
    designs: &[BeaconDesign],
    moves: &[bool],
    captures: &[Capture],
    names: &[Vec<Option<usize>>],
    starts: &BTreeMap<Slot, RobotPose>,
    left_out: &BTreeSet<(usize, usize)>,
) -> (Vec<Used>, usize) {
    let mut used = Vec::new();
    let mut unnamed = 0;
    for (k, capture) in captures.iter().enumerate() {
        for (i, view) in capture.views.iter().enumerate() {
            let camera = &cameras[view.camera];
            match names[k][i] {
                Some(robot)
                    if camera.camera_from_world.is_some() && !left_out.contains(&(k, i)) =>
                {
                    let Some(start) = starts.get(&(k, robot)) else {
                        continue;
                    };
                    let pixels = view.elements.map(|e| e.pixel);
                    let near =
                        mean_distance_px(camera, &world_discs(&designs[robot], start), &pixels)
                            .is_some_and(|d| d <= ASSOCIATE_PX);
                    if near {
                        used.push(Used {
                            capture: k,
                            view: i,
                            robot,
                        });
                    } else {
                        unnamed += 1;
                    }
                }
                Some(_) => {}
                None => unnamed += 1,
            }
        }
    }
    // Only poses a camera to estimate sees move it.
    let seen_by_free: BTreeSet<Slot> = used
        .iter()
        .filter(|u| moves[captures[u.capture].views[u.view].camera])
        .map(|u| (u.capture, u.robot))
        .collect();
    used.retain(|u| seen_by_free.contains(&(u.capture, u.robot)));
    (used, unnamed)
}

/// Every free camera must reach a fixed one through robot poses seen by two cameras.
fn check_links(
    cameras: &[Camera],
    is_fixed: &[bool],
    captures: &[Capture],
    used: &[Used],
    place_errors: &[Option<String>],
) -> Result<(), SelfcalError> {
    let n = cameras.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let mut first: BTreeMap<Slot, usize> = BTreeMap::new();
    let mut shares_with_placed = vec![false; n];
    for u in used {
        let c = captures[u.capture].views[u.view].camera;
        match first.get(&(u.capture, u.robot)) {
            Some(&other) => {
                let (a, b) = (root(&mut parent, c), root(&mut parent, other));
                parent[a] = b;
                shares_with_placed[c] = true;
                shares_with_placed[other] = true;
            }
            None => {
                first.insert((u.capture, u.robot), c);
            }
        }
    }
    let fixed_roots: Vec<usize> = (0..n)
        .filter(|&c| is_fixed[c])
        .map(|c| root(&mut parent, c))
        .collect();
    let mut unlinked = Vec::new();
    for c in 0..n {
        if is_fixed[c] {
            continue;
        }
        if let Some(reason) = &place_errors[c]
            && cameras[c].camera_from_world.is_none()
        {
            if !shares_with_placed[c] {
                unlinked.push(cameras[c].name.clone());
                continue;
            }
            return Err(SelfcalError::NotPlaced {
                camera: cameras[c].name.clone(),
                reason: reason.clone(),
            });
        }
        let r = root(&mut parent, c);
        if !fixed_roots.contains(&r) {
            unlinked.push(cameras[c].name.clone());
        }
    }
    if unlinked.is_empty() {
        Ok(())
    } else {
        Err(SelfcalError::NotLinked {
            cameras: unlinked,
            fixed: (0..n)
                .filter(|&c| is_fixed[c])
                .map(|c| cameras[c].name.clone())
                .collect(),
        })
    }
}

/// The bundle of the used views, each camera's intrinsics as `estimated` says: its poses'
/// slots, and each disc's view (index into `used`).
fn build(
    current: &[Camera],
    designs: &[BeaconDesign],
    is_fixed: &[bool],
    estimated: &[IntrinsicsMask],
    captures: &[Capture],
    used: &[Used],
    starts: &BTreeMap<Slot, RobotPose>,
) -> (Bundle, Vec<Slot>, Vec<usize>) {
    let mut slots: Vec<Slot> = used.iter().map(|u| (u.capture, u.robot)).collect();
    slots.sort_unstable();
    slots.dedup();
    let index: BTreeMap<Slot, usize> = slots.iter().enumerate().map(|(i, s)| (*s, i)).collect();
    let mut discs = Vec::with_capacity(4 * used.len());
    let mut disc_view = Vec::with_capacity(4 * used.len());
    for (v, u) in used.iter().enumerate() {
        let view = &captures[u.capture].views[u.view];
        let arm = arms(&designs[u.robot]);
        for (a, c) in arm.iter().zip(&view.elements) {
            discs.push(Disc {
                camera: view.camera,
                pose: index[&(u.capture, u.robot)],
                arm_m: *a,
                pixel: c.pixel,
                // Validated: every covariance has a whitening.
                whiten: whiten(&c.cov_px2).unwrap_or_else(Matrix2::identity),
            });
            disc_view.push(v);
        }
    }
    let bundle = Bundle {
        intrinsics: current.iter().map(|c| c.intrinsics).collect(),
        poses_of_cameras: current
            .iter()
            .map(|c| {
                c.camera_from_world
                    .as_ref()
                    .map(camera_pose)
                    .unwrap_or(CameraPose {
                        world_from_camera: nalgebra::Rotation3::identity(),
                        centre_m: Vector3::zeros(),
                    })
            })
            .collect(),
        free: is_fixed
            .iter()
            .enumerate()
            .map(|(c, f)| !f && current[c].camera_from_world.is_some())
            .collect(),
        free_intrinsics: if estimated.iter().flatten().any(|e| *e) {
            estimated.to_vec()
        } else {
            Vec::new()
        },
        robots: slots.iter().map(|s| starts[s]).collect(),
        discs,
        huber_k: HUBER_K,
    };
    (bundle, slots, disc_view)
}
