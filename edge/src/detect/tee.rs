//! Grouping candidate discs into T beacons and telling whose they are (paper §3.3, last step,
//! extended to several robots per frame).
//!
//! In the image (raw pixels, u right, v down): B–C–D collinear with C between B and D, at the
//! design's ratio |BC|/|BD| (a ratio along a line survives the projection); A off that line, its
//! foot on the line near the bar; the four discs alike in size and light. Seen from above (every
//! camera of the building is above the beacon plane) a left turn on the floor is a turn with
//! negative cross product in (u, v), so B (the robot's left, +y) is the bar end X with
//! (A − C) × (X − C) < 0.
//!
//! With a calibrated camera the four centroids are back-projected onto each design's beacon
//! plane (world z = the design's height, metres), and the metric T (stem, left and right arms,
//! squareness) is matched against the registry: the best design within
//! [`METRIC_ID_TOLERANCE_M`] names the robot, unless centroids noisier than
//! [`NAMING_CHECK_SIGMA_PX`] fit another design as well. A far T beyond that tolerance is kept
//! unnamed when a design fits its discs within their covariances carried to the plane
//! ([`unnamed_t_max_chi2`], [`MAX_UNNAMED_RESIDUAL_M`]) and its discs read as no other T. With
//! a camera the image checks leave room for the centroids' noise ([`CENTROID_SIGMAS`]).
//! Without a camera the robot is known only when the registry holds a single design. Overlapping candidates (two robots side by side offer
//! mixed T's) are resolved greedily by score, each disc used once.

use std::collections::{HashMap, HashSet};
use std::sync::LazyLock;

use nalgebra::{Matrix2, Point2, Point3, Vector2};
use schemas::beacon::{BeaconDesign, BeaconRegistry, SAME_DESIGN_TOLERANCE_M, design_distance_m};
use schemas::camera::{Camera, Ray};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::blobs::BlobStats;

/// C may be this far from the line B–D, px, plus [`COLLINEAR_TOLERANCE_FRACTION`] of |BD|:
/// centroids are good to ~0.05 px, lens distortion bends a 20 px bar by < 0.1 px.
pub const COLLINEAR_TOLERANCE_PX: f64 = 0.6;
/// Relative part of the collinearity tolerance.
pub const COLLINEAR_TOLERANCE_FRACTION: f64 = 0.03;
/// |BC|/|BD| may differ from the design's by this: perspective across a 12 cm bar seen from
/// 3 m changes the ratio by < 2 %.
pub const RATIO_TOLERANCE: f64 = 0.06;
/// Largest ratio of area (or of light) between two discs of one beacon: identical LEDs at the
/// same range; small discs' thresholded areas vary by up to ×2 with their sub-pixel phase.
pub const MAX_SIZE_RATIO: f64 = 3.0;
/// With a camera, two discs' areas are compared only if both have at least this many pixels:
/// a far disc a few noise deviations above its background has 2 pixels above the threshold in
/// one frame and 8 in the next, and its light says more.
pub const MIN_AREA_COMPARED_PX: u32 = 6;
/// An arm may be at most this many times the longest design arm in disc diameters, times the
/// blob's equivalent diameter: slack for a dim disc whose thresholded area is smaller than the
/// disc (blur and threshold make it larger, which only helps).
pub const ARM_LENGTH_SLACK: f64 = 2.0;
/// With a camera, a T whose metric arms are within this of a design's (m) is that design:
/// half of the registry's minimum separation between designs
/// ([`schemas::beacon::MIN_DESIGN_SEPARATION_M`]). A T further than this from every design is
/// a look-alike and is not reported.
pub const METRIC_ID_TOLERANCE_M: f64 = 0.0075;
/// Degrees of freedom of a T's fit to a design on the beacon plane ([`plane_chi2`]).
pub const UNNAMED_T_DOF: usize = 5;
/// Share of true T's whose plane χ² exceeds [`unnamed_t_max_chi2`]: 1 in 10 000.
pub const UNNAMED_T_TAIL: f64 = 1e-4;

/// A T beyond [`METRIC_ID_TOLERANCE_M`] of every design is still a T, left unnamed, when its
/// discs carried onto the beacon plane with their covariances fit a design within their noise:
/// χ² at most this, the χ²([`UNNAMED_T_DOF`]) quantile exceeded with probability
/// [`UNNAMED_T_TAIL`] (25.7; statrs' quantile, computed once). Far away and seen obliquely, a
/// 0.15 px centroid error moves a disc by a centimetre along the floor, and no design can be
/// told from another (the fleet names such a T by tracking).
pub fn unnamed_t_max_chi2() -> f64 {
    static GATE: LazyLock<f64> = LazyLock::new(|| {
        ChiSquared::new(UNNAMED_T_DOF as f64)
            .map_or(f64::INFINITY, |chi2| chi2.inverse_cdf(1.0 - UNNAMED_T_TAIL))
    });
    *GATE
}
/// A T whose centroids are all good to this (px) is named by its residual alone: up to the
/// beacon's range (8 m, the floor seen at 15°, 40 mm a pixel along the view) its discs are
/// placed on the floor to 4 mm, under a third of the designs' separation. A noisier one is
/// named only if no other design fits it within its noise.
pub const NAMING_CHECK_SIGMA_PX: f64 = 0.1;
/// Standard deviation (m) of a disc's place on the beacon plane that no centroid noise
/// explains: the camera file's error and the beacon's build.
pub const PLANE_MODEL_SIGMA_M: f64 = 0.0015;
/// The largest deviation from every design (m) of a T kept unnamed, however noisy its
/// centroids: twice the designs' smallest separation, half the shortest arm of the paper's
/// designs. Far T's of the real-light test set deviate by up to 37 mm at their worst arm;
/// patterns of unrelated discs within this and within their noise of a design were none in its
/// 70 000 frames (seven sets of seeds).
pub const MAX_UNNAMED_RESIDUAL_M: f64 = 4.0 * METRIC_ID_TOLERANCE_M;
/// A's perpendicular foot on the line B–D may fall this far (in bar lengths) beyond B or D:
/// the stem is perpendicular to the bar at C on the floor, and an oblique view shears it.
pub const A_FOOT_SLACK: f64 = 0.25;
/// The same with a calibrated camera, whose metric check of the T on the beacon plane refuses
/// what the image-space slack let through: a T near the image's edge seen from 5 m is sheared
/// so far that A's foot lies 0.3 bar lengths beyond the bar's end.
pub const A_FOOT_SLACK_WITH_CAMERA: f64 = 1.0;
/// With a camera, each disc's equivalent diameter must be within this factor of the design's
/// disc seen at its back-projected range (f·d/range, px): blur and a low threshold widen a
/// small disc up to ×2 (3 px disc, blur σ 1.5 px), a split at half height narrows it.
pub const DISC_SIZE_FACTOR: f64 = 2.5;
/// With a camera, the image checks' tolerances (collinearity, bar ratio) widen by this many
/// times what the centroids' own noise makes of them: a far disc's centroid is good to
/// 0.2–0.4 px, a near one's to 0.02 px.
pub const CENTROID_SIGMAS: f64 = 3.0;
/// With a camera, A must stand at least this far (px) off the bar's line, whatever its
/// centroid's noise.
pub const MIN_STEM_PX: f64 = 1.0;
/// At most this many neighbours of each C are considered as its A, B, D (nearest first).
const MAX_NEIGHBOURS: usize = 12;

/// A beacon found: indices into the candidate list for A, B, C, D.
#[derive(Debug, Clone, PartialEq)]
pub struct TeeMatch {
    pub members: [usize; 4],
    pub robot: Option<String>,
    pub score: f64,
    /// With a camera: the worst metric deviation from the matched design, m.
    pub metric_residual_m: Option<f64>,
}

/// Arms of the registry's designs in disc diameters, and their bar ratios.
struct DesignShapes {
    max_arm_diameters: f64,
    ratios: Vec<f64>,
}

impl DesignShapes {
    fn new(registry: &BeaconRegistry) -> Self {
        let mut max_arm_diameters: f64 = 0.0;
        let mut ratios = Vec::new();
        for d in &registry.designs {
            let [stem, left, right] = d.arms_m();
            max_arm_diameters =
                max_arm_diameters.max(stem.max(left).max(right) / d.element_diameter_m);
            ratios.push(left / (left + right));
        }
        DesignShapes {
            max_arm_diameters,
            ratios,
        }
    }
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Group `blobs` (already filtered to disc-like candidates; `points[i]` is blob i's chosen
/// centroid) into T's. `camera` is used only if it has extrinsics.
pub fn group_tees(
    blobs: &[BlobStats],
    points: &[Point2<f64>],
    registry: &BeaconRegistry,
    camera: Option<&Camera>,
) -> Vec<TeeMatch> {
    let n = blobs.len().min(points.len());
    if n < 4 || registry.designs.is_empty() {
        return Vec::new();
    }
    let shapes = DesignShapes::new(registry);
    let camera = camera.filter(|c| c.camera_from_world.is_some());
    let foot_slack = if camera.is_some() {
        A_FOOT_SLACK_WITH_CAMERA
    } else {
        A_FOOT_SLACK
    };
    let diam: Vec<f64> = blobs
        .iter()
        .map(BlobStats::equivalent_diameter_px)
        .collect();
    // With the metric check to come, the image checks leave room for the centroids' noise and
    // for the areas of small discs; in the image alone they stay tight.
    let (sigmas, min_compared) = if camera.is_some() {
        (CENTROID_SIGMAS, MIN_AREA_COMPARED_PX)
    } else {
        (0.0, 0)
    };
    let sigma: Vec<f64> = blobs.iter().map(BlobStats::sigma_px).collect();
    // Each centroid's ray, computed the first time a candidate needs it (undistorting is most
    // of a candidate's cost, and one disc is in many candidates).
    let rays: Vec<std::cell::OnceCell<Option<Ray>>> = (0..n).map(|_| Default::default()).collect();
    let mut candidates = Vec::new();
    for c in 0..n {
        let reach = shapes.max_arm_diameters * ARM_LENGTH_SLACK * diam[c];
        let mut nbrs: Vec<(f64, usize)> = (0..n)
            .filter(|&j| j != c)
            .map(|j| ((points[j] - points[c]).norm(), j))
            .filter(|&(d, j)| d <= reach && alike(&blobs[c], &blobs[j], min_compared))
            .collect();
        if nbrs.len() < 3 {
            continue;
        }
        nbrs.sort_by(|a, b| a.0.total_cmp(&b.0));
        nbrs.truncate(MAX_NEIGHBOURS);
        let pc = points[c];
        for (ix, &(_, x)) in nbrs.iter().enumerate() {
            for &(_, y) in &nbrs[ix + 1..] {
                if !alike(&blobs[x], &blobs[y], min_compared) {
                    continue;
                }
                let (px, py) = (points[x], points[y]);
                let bar = py - px;
                let bar_len = bar.norm();
                if bar_len < 1e-9 {
                    continue;
                }
                let dir = bar / bar_len;
                let along = (pc - px).dot(&dir) / bar_len;
                let off = cross(dir, pc - px).abs();
                // C's offset from the line and its place along the bar, with what the three
                // centroids' noise makes of them.
                let noise = ((1.0 - along).powi(2) * sigma[x].powi(2)
                    + sigma[c].powi(2)
                    + along.powi(2) * sigma[y].powi(2))
                .sqrt();
                let col_tol = COLLINEAR_TOLERANCE_PX
                    + COLLINEAR_TOLERANCE_FRACTION * bar_len
                    + sigmas * noise;
                if off > col_tol || !(0.0..=1.0).contains(&along) {
                    continue;
                }
                let ratio_slack = sigmas * noise / bar_len;
                for &(_, a) in &nbrs {
                    if a == x
                        || a == y
                        || !alike(&blobs[a], &blobs[x], min_compared)
                        || !alike(&blobs[a], &blobs[y], min_compared)
                    {
                        continue;
                    }
                    let pa = points[a];
                    let stem = pa - pc;
                    let a_off = cross(dir, pa - px).abs();
                    // A off the bar's line: by a disc's width in the image alone; with the
                    // metric check to come, by more than the centroids' noise (a far T seen at
                    // a grazing angle has its stem foreshortened to a few pixels).
                    let min_off = if camera.is_some() {
                        (CENTROID_SIGMAS * sigma[a].hypot(sigma[c])).max(MIN_STEM_PX)
                    } else {
                        diam[a].max(diam[c])
                    };
                    if a_off < min_off {
                        continue;
                    }
                    // A's foot on the bar's line lies along the bar (a T, not an L).
                    let foot = (pa - px).dot(&dir) / bar_len;
                    if !(-foot_slack..=1.0 + foot_slack).contains(&foot) {
                        continue;
                    }
                    // B is the bar end on the robot's left: negative image cross product.
                    let (b, d) = if cross(stem, px - pc) < 0.0 {
                        (x, y)
                    } else {
                        (y, x)
                    };
                    let t = (points[b] - pc).norm() / bar_len;
                    let members = [a, b, c, d];
                    if let Some(m) = score_candidate(
                        members,
                        t,
                        ratio_slack,
                        off / col_tol,
                        blobs,
                        points,
                        &rays,
                        registry,
                        &shapes,
                        camera,
                    ) {
                        candidates.push(m);
                    }
                }
            }
        }
    }
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    drop_ambiguous_far_tees(&mut candidates);
    let mut used = vec![false; n];
    let mut out = Vec::new();
    for m in candidates {
        if m.members.iter().any(|&i| used[i]) {
            continue;
        }
        for &i in &m.members {
            used[i] = true;
        }
        out.push(m);
    }
    out
}

/// Drop the far T's (beyond [`METRIC_ID_TOLERANCE_M`] of every design) whose four discs read
/// as another T as well, with other discs as the stem and the bar: seen at a grazing angle
/// from far away, a T's stem and an arm can trade places within the centroids' noise, and
/// the robot's heading is then unknown. Then drop the T's further than
/// [`MAX_UNNAMED_RESIDUAL_M`] from every design (they count as readings above, so that the
/// bound does not pick the reading). `candidates` sorted best first.
fn drop_ambiguous_far_tees(candidates: &mut Vec<TeeMatch>) {
    let far = |m: &TeeMatch| {
        m.metric_residual_m
            .is_some_and(|r| r > METRIC_ID_TOLERANCE_M)
    };
    if !candidates.iter().any(far) {
        return;
    }
    let keys: Vec<[usize; 4]> = candidates
        .iter()
        .map(|m| {
            let mut k = m.members;
            k.sort_unstable();
            k
        })
        .collect();
    // The best reading of a set of discs is its first; the set is dropped if that is far and
    // not alone.
    let mut best: HashMap<[usize; 4], usize> = HashMap::new();
    let mut ambiguous: HashSet<[usize; 4]> = HashSet::new();
    for (i, k) in keys.iter().enumerate() {
        let first = *best.entry(*k).or_insert(i);
        if first != i && far(&candidates[first]) {
            ambiguous.insert(*k);
        }
    }
    let mut i = 0;
    candidates.retain(|m| {
        let keep = !ambiguous.contains(&keys[i])
            && m.metric_residual_m
                .is_none_or(|r| r <= MAX_UNNAMED_RESIDUAL_M);
        i += 1;
        keep
    });
}

/// Two discs of one beacon: similar light, and similar area when both were cut at the same
/// level (a disc split from its neighbours at half height has a smaller area than one
/// thresholded just above the background) and both have `min_compared_px` pixels or more.
fn alike(a: &BlobStats, b: &BlobStats, min_compared_px: u32) -> bool {
    let ratio = |x: f64, y: f64| if x > y { x / y } else { y / x };
    let comparable = a.level == b.level && a.area_px.min(b.area_px) >= min_compared_px;
    (!comparable || ratio(a.area_px as f64, b.area_px as f64) <= MAX_SIZE_RATIO)
        && a.flux > 0.0
        && b.flux > 0.0
        && ratio(a.flux, b.flux) <= MAX_SIZE_RATIO
}

/// How unlike four discs are in size, in units of [`MAX_SIZE_RATIO`]'s logarithm: by area if
/// they were all cut at one level, by light otherwise.
fn size_spread(members: [usize; 4], blobs: &[BlobStats]) -> f64 {
    let one_level = members
        .iter()
        .all(|&i| blobs[i].level == blobs[members[0]].level);
    let sizes = members.map(|i| {
        if one_level {
            blobs[i].area_px as f64
        } else {
            blobs[i].flux
        }
    });
    let max = sizes.iter().cloned().fold(0.0, f64::max);
    let min = sizes.iter().cloned().fold(f64::INFINITY, f64::min);
    (max / min).ln() / MAX_SIZE_RATIO.ln()
}

#[allow(clippy::too_many_arguments)]
fn score_candidate(
    mut members: [usize; 4],
    ratio: f64,
    ratio_slack: f64,
    collinear_err: f64,
    blobs: &[BlobStats],
    points: &[Point2<f64>],
    rays: &[std::cell::OnceCell<Option<Ray>>],
    registry: &BeaconRegistry,
    shapes: &DesignShapes,
    camera: Option<&Camera>,
) -> Option<TeeMatch> {
    let ratio_err = shapes
        .ratios
        .iter()
        .map(|r| (ratio - r).abs())
        .fold(f64::INFINITY, f64::min)
        / (RATIO_TOLERANCE + ratio_slack);
    if ratio_err > 1.0 {
        return None;
    }
    let size_err = size_spread(members, blobs);
    let mut err2 = collinear_err.powi(2) + ratio_err.powi(2) + size_err.powi(2);
    let (robot, metric_residual_m) = match camera {
        Some(cam) => {
            // Each centroid's ray, computed once for every check below.
            let mut rays = [0, 1, 2, 3].map(|k| {
                *rays[members[k]].get_or_init(|| cam.pixel_to_ray(points[members[k]]).ok())
            });
            let (design, residual, swapped) = metric_match(&rays, registry)?;
            if !sizes_fit(members, &rays, blobs, design, cam) {
                return None;
            }
            if swapped {
                members = [members[0], members[3], members[2], members[1]];
                rays = [rays[0], rays[3], rays[2], rays[1]];
            }
            // Further than this from every design: a look-alike (or a beacon whose disc a spot
            // touches, which would only mislead the fusion), unless its centroids are too
            // noisy to tell (a far T, kept unnamed). Noisy centroids may also land within the
            // tolerance of one design while fitting another as well: such a T is not named.
            let noisy = members
                .iter()
                .any(|&i| blobs[i].sigma_px() > NAMING_CHECK_SIGMA_PX);
            let mut planes = OnPlanes::new(members, &rays, blobs, points, cam);
            let named = residual <= METRIC_ID_TOLERANCE_M
                && !(noisy
                    && registry
                        .designs
                        .iter()
                        .filter(|d| design_distance_m(d, design) > SAME_DESIGN_TOLERANCE_M)
                        .any(|d| planes.fit(d)));
            if !named {
                // A design it fits within its noise (the worst arm may pick another than the
                // one that fits), tried from the nearest by arms. The bound on the residual is
                // applied once every reading of these discs is known (see
                // `drop_ambiguous_far_tees`); twice that bound, no reading counts.
                if residual > 2.0 * MAX_UNNAMED_RESIDUAL_M
                    || !(planes.fit(design)
                        || registry
                            .designs
                            .iter()
                            .filter(|d| !std::ptr::eq(*d, design))
                            .any(|d| planes.fit(d)))
                {
                    return None;
                }
            }
            err2 += (residual / METRIC_ID_TOLERANCE_M).powi(2);
            let robot = if named {
                unique_robot(registry, design)
            } else {
                None
            };
            (robot, Some(residual))
        }
        None => {
            let robot = match registry.designs.as_slice() {
                [only] => Some(only.robot.clone()),
                _ => None,
            };
            (robot, None)
        }
    };
    Some(TeeMatch {
        members,
        robot,
        score: (-0.5 * err2).exp(),
        metric_residual_m,
    })
}

/// Four discs on a beacon plane (x, y, m), each with its covariance (m²).
type PlaneDiscs = [(Vector2<f64>, Matrix2<f64>); 4];

/// A candidate's four discs carried onto the designs' beacon planes, once per plane height,
/// and fitted there.
struct OnPlanes<'a> {
    members: [usize; 4],
    /// The members' rays.
    rays: &'a [Option<Ray>; 4],
    blobs: &'a [BlobStats],
    points: &'a [Point2<f64>],
    camera: &'a Camera,
    /// Per height (m): the discs there with their covariances.
    seen: Vec<(f64, Option<PlaneDiscs>)>,
}

impl<'a> OnPlanes<'a> {
    fn new(
        members: [usize; 4],
        rays: &'a [Option<Ray>; 4],
        blobs: &'a [BlobStats],
        points: &'a [Point2<f64>],
        camera: &'a Camera,
    ) -> Self {
        OnPlanes {
            members,
            rays,
            blobs,
            points,
            camera,
            seen: Vec::new(),
        }
    }

    /// Whether the discs fit `design` within their noise: [`plane_chi2`] at most
    /// [`unnamed_t_max_chi2`].
    fn fit(&mut self, design: &BeaconDesign) -> bool {
        let h = design.height_m();
        let seen = match self.seen.iter().find(|(at, _)| *at == h) {
            Some((_, seen)) => *seen,
            None => {
                let seen = on_plane_with_cov(
                    self.members,
                    self.rays,
                    self.blobs,
                    self.points,
                    h,
                    self.camera,
                );
                self.seen.push((h, seen));
                seen
            }
        };
        seen.and_then(|s| plane_chi2(&s, design))
            .is_some_and(|c| c <= unnamed_t_max_chi2())
    }
}

/// Whether each blob's size is that of the design's disc at its range.
fn sizes_fit(
    members: [usize; 4],
    rays: &[Option<Ray>; 4],
    blobs: &[BlobStats],
    design: &BeaconDesign,
    camera: &Camera,
) -> bool {
    let f = camera.intrinsics.fx.max(camera.intrinsics.fy);
    members.iter().zip(rays).all(|(&i, ray)| {
        let Some(ray) = ray else {
            return false;
        };
        let Some(s) = range_to_plane(ray, design.height_m()) else {
            return false;
        };
        let expected = f * design.element_diameter_m / s;
        let seen = blobs[i].equivalent_diameter_px();
        seen <= expected * DISC_SIZE_FACTOR && seen * DISC_SIZE_FACTOR >= expected
    })
}

/// Each centroid carried onto the beacon plane at height `h` (m): its point there (x, y, m)
/// and its covariance (m²), the centroid's covariance through the ray's intersection with the
/// plane (its Jacobian by central differences of half a pixel), plus [`PLANE_MODEL_SIGMA_M`]²
/// for what the camera file and the beacon's build leave. `None` if a ray misses the plane.
fn on_plane_with_cov(
    members: [usize; 4],
    rays: &[Option<Ray>; 4],
    blobs: &[BlobStats],
    points: &[Point2<f64>],
    h: f64,
    camera: &Camera,
) -> Option<PlaneDiscs> {
    let meet = |ray: &Ray| -> Option<Vector2<f64>> {
        let q = ray.origin + ray.direction.into_inner() * range_to_plane(ray, h)?;
        Some(Vector2::new(q.x, q.y))
    };
    let on_plane = |p: Point2<f64>| meet(&camera.pixel_to_ray(p).ok()?);
    let mut out = [(Vector2::zeros(), Matrix2::zeros()); 4];
    for (k, &i) in members.iter().enumerate() {
        let p = points[i];
        let du = on_plane(p + Vector2::new(0.5, 0.0))? - on_plane(p - Vector2::new(0.5, 0.0))?;
        let dv = on_plane(p + Vector2::new(0.0, 0.5))? - on_plane(p - Vector2::new(0.0, 0.5))?;
        let j = Matrix2::from_columns(&[du, dv]);
        let cov = j * blobs[i].cov * j.transpose()
            + Matrix2::identity() * PLANE_MODEL_SIGMA_M * PLANE_MODEL_SIGMA_M;
        out[k] = (meet(rays[k].as_ref()?)?, cov);
    }
    Some(out)
}

/// χ² of the four discs `seen` on the beacon plane (A, B, C, D with B on the left, each with
/// its covariance) against `design` placed where it fits them best (its position and heading,
/// weighted by each disc's covariance: 8 coordinates, 3 unknowns, 5 degrees of freedom).
/// `None` if a covariance is singular.
fn plane_chi2(seen: &PlaneDiscs, design: &BeaconDesign) -> Option<f64> {
    let c = design.elements[2];
    let q: [Vector2<f64>; 4] = design.elements.map(|e| Vector2::new(e.x - c.x, e.y - c.y));
    let weights: Option<Vec<Matrix2<f64>>> = seen.iter().map(|(_, s)| s.try_inverse()).collect();
    let weights = weights?;
    // Start: the unweighted fit (centroid, then the rotation of the centred shapes).
    let mean_p = seen.iter().map(|(p, _)| p).sum::<Vector2<f64>>() / 4.0;
    let mean_q = q.iter().sum::<Vector2<f64>>() / 4.0;
    let (mut sin, mut cos) = (0.0, 0.0);
    for k in 0..4 {
        let (a, b) = (q[k] - mean_q, seen[k].0 - mean_p);
        cos += a.dot(&b);
        sin += cross(a, b);
    }
    let mut theta = sin.atan2(cos);
    let rot = |t: f64, v: Vector2<f64>| {
        let (s, c) = t.sin_cos();
        Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
    };
    let mut t = mean_p - rot(theta, mean_q);
    let chi2 = |t: Vector2<f64>, theta: f64| -> f64 {
        (0..4)
            .map(|k| {
                let r = seen[k].0 - t - rot(theta, q[k]);
                r.dot(&(weights[k] * r))
            })
            .sum()
    };
    // Gauss–Newton on (tx, ty, θ); the shapes are rigid, a few steps converge.
    for _ in 0..4 {
        let mut h = nalgebra::Matrix3::<f64>::zeros();
        let mut g = nalgebra::Vector3::<f64>::zeros();
        for k in 0..4 {
            let r = seen[k].0 - t - rot(theta, q[k]);
            let dq = rot(theta + std::f64::consts::FRAC_PI_2, q[k]);
            // d r / d (tx, ty, θ) = −[I | dq]
            let j = nalgebra::Matrix2x3::new(1.0, 0.0, dq.x, 0.0, 1.0, dq.y);
            let jw = j.transpose() * weights[k];
            h += jw * j;
            g += jw * r;
        }
        let step = h.lu().solve(&g)?;
        t += Vector2::new(step.x, step.y);
        theta += step.z;
    }
    let value = chi2(t, theta);
    value.is_finite().then_some(value)
}

/// How far along `ray` (m) it meets the horizontal plane at height `h_m`, `None` when it does
/// not ahead of the camera.
pub(crate) fn range_to_plane(ray: &Ray, h_m: f64) -> Option<f64> {
    let s = (h_m - ray.origin.z) / ray.direction.z;
    (s.is_finite() && s > 0.0).then_some(s)
}

/// The robot of `design` unless another robot shares its shape (then tracking must tell).
fn unique_robot(registry: &BeaconRegistry, design: &BeaconDesign) -> Option<String> {
    let sharing = registry
        .designs
        .iter()
        .filter(|d| design_distance_m(d, design) <= SAME_DESIGN_TOLERANCE_M)
        .count();
    (sharing == 1).then(|| design.robot.clone())
}

/// Back-project the four centroids (their `rays`) onto each design's plane and return the best
/// design and its worst deviation (m): arms, C's distance from the bar line, A's offset from
/// the perpendicular to the bar through C. `None` if a ray is missing or misses the plane.
fn metric_match<'r>(
    rays: &[Option<Ray>; 4],
    registry: &'r BeaconRegistry,
) -> Option<(&'r BeaconDesign, f64, bool)> {
    let [Some(a), Some(b), Some(c), Some(d)] = *rays else {
        return None;
    };
    let rays = [a, b, c, d];
    let mut best: Option<(&BeaconDesign, f64, bool)> = None;
    for design in &registry.designs {
        let h = design.height_m();
        let mut p = [Point3::origin(); 4];
        for (k, ray) in rays.iter().enumerate() {
            if ray.direction.z.abs() < 1e-9 {
                return None;
            }
            p[k] = ray.origin + ray.direction.into_inner() * range_to_plane(ray, h)?;
        }
        let [a, mut b, c, mut d] = p;
        // Left/right from the metric T itself (z up): B is on the left of C→A.
        let swapped = (a - c).cross(&(b - c)).z < 0.0;
        if swapped {
            std::mem::swap(&mut b, &mut d);
        }
        let bar = d - b;
        let bar_len = bar.norm();
        if bar_len < 1e-9 {
            return None;
        }
        let dir = bar / bar_len;
        let c_off = ((c - b) - dir * (c - b).dot(&dir)).norm();
        let a_skew = (a - c).dot(&dir).abs();
        let arms = [(a - c).norm(), (b - c).norm(), (d - c).norm()];
        let want = design.arms_m();
        let mut residual = c_off.max(a_skew);
        for k in 0..3 {
            residual = residual.max((arms[k] - want[k]).abs());
        }
        if best.is_none_or(|(_, r, _)| residual < r) {
            best = Some((design, residual, swapped));
        }
    }
    best
}

#[cfg(test)]
mod tests;
