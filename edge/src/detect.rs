//! Beacon detection and tagging (paper §3): find every robot's T beacon in a grey frame, tell
//! which robot it is, and give each disc's centre with its covariance.
//!
//! Pipeline, per window of interest ([`window`], §3.1; the whole frame when there is none):
//! 1. **Segmentation** (§3.2). [`Method::Default`]: the window's background level and noise
//!    are estimated from a sparse sample, pixels above level + max(6σ, 5 % of full scale) are
//!    found 64 at a time (a dark chunk passed over after one vector read, the others compared
//!    into a bit mask) and grouped into 8-connected
//!    components on row runs ([`blobs`]); a blob that is not a disc is thresholded again at
//!    half its height, which splits discs merged by blur and discs standing on a bright patch. [`Method::Paper`]: Prewitt 3×3 edges and an Otsu
//!    threshold on the window's histogram of edge magnitude, components of edge pixels
//!    ([`paper`]).
//! 2. **Identification** (§3.3). Area filter; per blob a direct least-squares ellipse
//!    ([`ellipse`], eq. 7–13) and the algebraic-distance, eccentricity (eq. 14–17) and
//!    perimeter-ratio (eq. 18–19) filters; grouping into T's and the T-geometry check, with the
//!    metric match against the registry when a calibrated camera is given ([`tee`]; a far T
//!    whose centroids' noise hides its design, its discs on the beacon plane within a χ² of
//!    a design, is reported unnamed).
//! 3. **Second look** ([`faint`]), with a calibrated camera: around each disc left out of
//!    every T, and each single pixel over the threshold, where a design's disc is at most
//!    3 px across, the frame is thresholded again at 4 noise deviations above the local
//!    background and the T's are grouped again; a far T whose other discs did not cross the
//!    frame's threshold is completed.
//! 4. **Centroid** (§3.4). [`CentroidMethod::Intensity`] (default: the most accurate on the
//!    accuracy benchmark, see BENCHMARKS.md), the ellipse centre, or the paper's bounding-box
//!    centre.
//!
//! Frames: 8- or 16-bit grey ([`frame`]). Pixels (u, v) raw (distorted), OpenCV convention,
//! origin at the centre of the top-left pixel; covariances px². Pure functions: no I/O.

pub mod blobs;
pub mod ellipse;
pub mod faint;
pub mod frame;
pub mod paper;
pub mod tee;
pub mod window;

use nalgebra::{Matrix2, Point2};
use schemas::beacon::BeaconRegistry;
use schemas::camera::{Camera, CameraError};
use schemas::messages::{self, Observation, PixelCov, PixelWindow, Scan};

use blobs::Speck;

pub use blobs::{
    Background, BlobConfig, BlobStats, ShapeFigures, Threshold, estimate_background, extract_blobs,
    extract_blobs_with,
};
pub use ellipse::{Ellipse, fit_ellipse};
pub use frame::{FrameView, Gray16Frame, GrayFrame, Sample};
pub use window::{PosePrediction, predicted_in_frame, window_of_interest};

/// Errors of detection.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    #[error("a {width}×{height} frame needs {} samples, the buffer has {len}", *width as usize * *height as usize)]
    FrameSize { width: u32, height: u32, len: usize },
    #[error(
        "the image is {width}×{height} px but camera {camera} is {camera_width}×{camera_height} px"
    )]
    SizeMismatch {
        camera: String,
        camera_width: u32,
        camera_height: u32,
        width: u32,
        height: u32,
    },
    #[error(transparent)]
    Camera(CameraError),
    #[error("the predicted pose or its covariance is not finite")]
    BadPrediction,
}

/// Which pipeline runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Background-relative threshold, components, the paper's filters, intensity centroid.
    #[default]
    Default,
    /// Every step as the paper has it: Prewitt + Otsu, components of edge pixels, the filters,
    /// bounding-box centroid.
    Paper,
}

/// How an element's centre is taken from its blob.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CentroidMethod {
    /// Intensity-weighted centroid on background-subtracted pixels.
    Intensity,
    /// Centre of the direct least-squares ellipse (falls back to the intensity centroid for
    /// blobs too small to fit).
    EllipseCentre,
    /// Centre of the bounding box (§3.4).
    BoxCentre,
}

/// The paper's algebraic-distance threshold (§3.3: d_w ≤ 0.5 px).
pub const MAX_ALGEBRAIC_DISTANCE_PX: f64 = 0.5;
/// Largest eccentricity kept. A horizontal disc seen at elevation α has axis ratio sin α
/// (E = cos α); the lowest view in the paper's rooms (8 m away, camera 2.5 m up) is α ≈ 16°:
/// E ≈ 0.96. 0.97 keeps it and drops lines and streaks.
pub const MAX_ECCENTRICITY: f64 = 0.97;
/// Perimeter ratio R_p kept (eq. 18): the contour through boundary pixel centres of a digital
/// disc is 0.9–1.1 times its ellipse's perimeter (measured on discs of 4–20 px in the unit
/// tests); ragged or cut blobs fall outside.
pub const PERIMETER_RATIO_RANGE: (f64, f64) = (0.8, 1.2);
/// Below this area (px) the ellipse fit of a blob's boundary is dominated by pixelisation: the
/// default method filters such blobs on their moment eccentricity only.
pub const MIN_ELLIPSE_FILTER_AREA_PX: u32 = 20;
/// A blob that passes as a disc but whose intensity moments are more eccentric than this is
/// also tried at half height: two discs merged by blur have an eccentricity of ≈ 0.9, one
/// round disc 0.3–0.7 (noise) and a foreshortened one stays one piece.
pub const SPLIT_TRY_ECCENTRICITY: f64 = 0.8;
/// Standard deviation of a bounding-box centre per axis, px, used as the paper method's
/// covariance. Measured by the accuracy benchmark (`edge/tests/detect_accuracy.rs`): the 2-D RMS
/// error of box centres is 0.21–0.26 px for discs of 3–20 px, ≈ 0.17 px per axis.
pub const BOX_CENTRE_SIGMA_PX: f64 = 0.17;

/// Everything the detector can be told.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectConfig {
    pub method: Method,
    /// `None`: the method's own (intensity for the default method, box centre for the paper's).
    pub centroid: Option<CentroidMethod>,
    pub blobs: BlobConfig,
    pub max_algebraic_distance_px: f64,
    pub max_eccentricity: f64,
    pub perimeter_ratio_range: (f64, f64),
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            method: Method::Default,
            centroid: None,
            blobs: BlobConfig::default(),
            max_algebraic_distance_px: MAX_ALGEBRAIC_DISTANCE_PX,
            max_eccentricity: MAX_ECCENTRICITY,
            perimeter_ratio_range: PERIMETER_RATIO_RANGE,
        }
    }
}

impl DetectConfig {
    /// The paper's pipeline.
    pub fn paper() -> Self {
        DetectConfig {
            method: Method::Paper,
            ..DetectConfig::default()
        }
    }

    /// The centroid method in force.
    pub fn centroid_method(&self) -> CentroidMethod {
        self.centroid.unwrap_or(match self.method {
            Method::Default => CentroidMethod::Intensity,
            Method::Paper => CentroidMethod::BoxCentre,
        })
    }

    /// Whether a blob passes the disc filters of §3.3.
    pub fn is_disc(&self, b: &BlobStats) -> bool {
        if b.touches_frame_edge || b.touches_window_edge {
            return false;
        }
        let shape_ok = |s: &ShapeFigures| {
            s.algebraic_distance_px <= self.max_algebraic_distance_px
                && s.eccentricity <= self.max_eccentricity
                && s.perimeter_ratio >= self.perimeter_ratio_range.0
                && s.perimeter_ratio <= self.perimeter_ratio_range.1
        };
        match self.method {
            Method::Paper => b.shape.as_ref().is_some_and(shape_ok),
            Method::Default => {
                b.moment_eccentricity <= self.max_eccentricity
                    && (b.area_px < MIN_ELLIPSE_FILTER_AREA_PX
                        || b.shape.as_ref().is_some_and(shape_ok))
            }
        }
    }

    /// A blob's centre and covariance under the configured centroid method.
    pub fn element_of(&self, b: &BlobStats) -> ElementEstimate {
        let box_cov = Matrix2::identity() * BOX_CENTRE_SIGMA_PX * BOX_CENTRE_SIGMA_PX;
        match self.centroid_method() {
            CentroidMethod::Intensity => ElementEstimate {
                centroid: b.centroid,
                cov: b.cov,
            },
            CentroidMethod::EllipseCentre => match &b.ellipse {
                Some(e) if b.area_px >= MIN_ELLIPSE_FILTER_AREA_PX => ElementEstimate {
                    centroid: e.centre,
                    cov: b.cov.zip_map(&box_cov, f64::max),
                },
                _ => ElementEstimate {
                    centroid: b.centroid,
                    cov: b.cov,
                },
            },
            CentroidMethod::BoxCentre => ElementEstimate {
                centroid: b.bbox_centre,
                cov: box_cov,
            },
        }
    }
}

/// One element's centre, px, and its covariance, px².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElementEstimate {
    pub centroid: Point2<f64>,
    pub cov: Matrix2<f64>,
}

impl ElementEstimate {
    /// √ of the largest eigenvalue of the covariance, px.
    pub fn sigma_px(&self) -> f64 {
        let m = self.cov;
        let tr = m[(0, 0)] + m[(1, 1)];
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        (tr / 2.0 + (tr * tr / 4.0 - det).max(0.0).sqrt())
            .max(0.0)
            .sqrt()
    }

    fn to_message(self) -> messages::ElementCentroid {
        messages::ElementCentroid {
            u_px: self.centroid.x,
            v_px: self.centroid.y,
            cov: PixelCov::from_matrix(&self.cov),
        }
    }
}

/// A beacon found in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectedBeacon {
    /// The robot, if its T names one (see [`tee`]).
    pub robot: Option<String>,
    /// Confidence in [0, 1].
    pub score: f64,
    /// Elements A, B, C, D.
    pub elements: [ElementEstimate; 4],
    /// The four blobs, A, B, C, D.
    pub blobs: [BlobStats; 4],
    /// With a calibrated camera: worst metric deviation from the matched design, m.
    pub metric_residual_m: Option<f64>,
}

impl DetectedBeacon {
    /// The beacon of `m`, whose members index `elements` and `blobs`.
    fn of(m: tee::TeeMatch, elements: &[ElementEstimate], blobs: &[BlobStats]) -> Self {
        DetectedBeacon {
            robot: m.robot,
            score: m.score,
            elements: m.members.map(|i| elements[i]),
            blobs: m.members.map(|i| blobs[i].clone()),
            metric_residual_m: m.metric_residual_m,
        }
    }
}

/// What one frame gave.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionResult {
    pub beacons: Vec<DetectedBeacon>,
    /// Blobs that passed the disc filters but belong to no beacon.
    pub blobs: Vec<BlobStats>,
    /// What was scanned.
    pub scan: Scan,
}

impl DetectionResult {
    /// The wire message for this frame.
    pub fn to_observation(
        &self,
        camera: &str,
        seq: u64,
        stamp_ns: u64,
        image_width_px: u32,
        image_height_px: u32,
    ) -> Observation {
        Observation {
            camera: camera.to_string(),
            seq,
            stamp_ns,
            image_width_px,
            image_height_px,
            scan: self.scan.clone(),
            beacons: self
                .beacons
                .iter()
                .map(|b| messages::BeaconObservation {
                    robot: b.robot.clone(),
                    elements: b.elements.map(ElementEstimate::to_message),
                    score: b.score.clamp(0.0, 1.0),
                })
                .collect(),
            blobs: self
                .blobs
                .iter()
                .map(|b| messages::Blob {
                    u_px: b.centroid.x,
                    v_px: b.centroid.y,
                    area_px2: b.area_px as f64,
                    cov: PixelCov::from_matrix(&b.cov),
                })
                .collect(),
        }
    }
}

/// Every blob of the windows (merged where they overlap; the whole frame if `windows` is
/// empty), measured by the configured method's segmentation.
pub fn segment<T: Sample>(
    frame: &FrameView<'_, T>,
    windows: &[PixelWindow],
    config: &DetectConfig,
) -> (Vec<BlobStats>, Scan) {
    let (regions, scan) = regions_of(frame, windows);
    let (blobs, _) = segment_regions(frame, &regions, config, false);
    (blobs, scan)
}

/// What is scanned for `windows` (merged; the whole frame if there are none).
fn regions_of<T: Sample>(
    frame: &FrameView<'_, T>,
    windows: &[PixelWindow],
) -> (Vec<PixelWindow>, Scan) {
    if windows.is_empty() {
        (vec![frame.full_window()], Scan::FullFrame)
    } else {
        let merged = frame::merge_windows(frame, windows);
        (merged.clone(), Scan::Windows(merged))
    }
}

/// [`segment`] over `regions` (clipped and merged), and with `specks` the default method's
/// one-pixel components.
fn segment_regions<T: Sample>(
    frame: &FrameView<'_, T>,
    regions: &[PixelWindow],
    config: &DetectConfig,
    specks: bool,
) -> (Vec<BlobStats>, Vec<Speck>) {
    let mut all = Vec::new();
    let mut found = Vec::new();
    for w in regions {
        let background = estimate_background(frame, w);
        match config.method {
            Method::Default => {
                let into = specks.then_some(&mut found);
                all.extend(segment_window(frame, w, background, config, into));
            }
            Method::Paper => all.extend(paper::paper_blobs(frame, w, &config.blobs, background)),
        }
    }
    (all, found)
}

/// The default method's blobs of one window on `background`, with blobs that are not discs
/// (or elongated ones) split at half height where that gives discs.
pub(crate) fn segment_window<T: Sample>(
    frame: &FrameView<'_, T>,
    w: &PixelWindow,
    background: Background,
    config: &DetectConfig,
    specks: Option<&mut Vec<Speck>>,
) -> Vec<BlobStats> {
    let mut all = Vec::new();
    for b in blobs::extract_blobs_and_specks(frame, w, &config.blobs, background, specks) {
        // Discs merged by blur, or a disc standing on a bright patch: split at half height.
        // An elongated blob that passes as a disc may be two or three discs of a
        // foreshortened bar: it is replaced only by two or more.
        let edge = b.touches_frame_edge || b.touches_window_edge;
        let disc = config.is_disc(&b);
        if !edge && (!disc || b.moment_eccentricity > SPLIT_TRY_ECCENTRICITY) {
            let min_parts = if disc { 2 } else { 1 };
            // On the blob's own background (a ramp moves it across the frame).
            let local = Background {
                level: b.background,
                ..background
            };
            let parts = blobs::split_blob(frame, &b, w, local, &config.blobs, min_parts);
            if parts.len() >= min_parts {
                all.extend(parts);
                continue;
            }
        }
        all.push(b);
    }
    all
}

/// The paper's choice of the beacon's four objects in a window of interest (§3.3): the four
/// of lowest eccentricity (Π) must be the four of highest perimeter ratio (η); otherwise the
/// window holds no beacon (the caller enlarges it). Applied per window, where the paper uses
/// it (one predicted robot per window); a full-frame scan keeps every disc for the T grouping,
/// which handles several robots.
pub fn paper_select(discs: Vec<BlobStats>, windows: &[PixelWindow]) -> Vec<BlobStats> {
    let mut keep = vec![false; discs.len()];
    for w in windows {
        let inside: Vec<usize> = (0..discs.len())
            .filter(|&i| {
                let b = &discs[i].bbox;
                b.u_min_px >= w.u_min_px
                    && b.v_min_px >= w.v_min_px
                    && b.u_max_px <= w.u_max_px
                    && b.v_max_px <= w.v_max_px
            })
            .collect();
        if inside.len() < 4 {
            continue;
        }
        let figure =
            |i: usize, f: fn(&ShapeFigures) -> f64| discs[i].shape.as_ref().map_or(f64::NAN, f);
        let mut by_e = inside.clone();
        by_e.sort_by(|&a, &b| {
            figure(a, |s| s.eccentricity).total_cmp(&figure(b, |s| s.eccentricity))
        });
        let mut by_rp = inside;
        by_rp.sort_by(|&a, &b| {
            figure(b, |s| s.perimeter_ratio).total_cmp(&figure(a, |s| s.perimeter_ratio))
        });
        let mut pi = by_e[..4].to_vec();
        let mut eta = by_rp[..4].to_vec();
        pi.sort_unstable();
        eta.sort_unstable();
        if pi == eta {
            for i in pi {
                keep[i] = true;
            }
        }
    }
    discs
        .into_iter()
        .zip(keep)
        .filter_map(|(d, k)| k.then_some(d))
        .collect()
}

/// The smallest disc (pixels above the threshold) taken into a T when no camera pose checks
/// the T on the beacon plane: blobs of 2 or 3 pixels (a far disc seen at a grazing angle) are
/// kept only for the metric check, where they make no false T in the real-light test set; in
/// the image alone their look-alikes are many (a camera placed from such T's lands metres
/// off).
pub const MIN_DISC_AREA_WITHOUT_POSE_PX: u32 = 4;

/// Find and tag the beacons of `registry` in `frame` (see the module docs). `camera`, if
/// given, must have the frame's size; with extrinsics it names robots by their metric T.
/// `windows`: the windows of interest ([`window_of_interest`]); empty = the whole frame.
pub fn detect_beacons<T: Sample>(
    frame: &FrameView<'_, T>,
    registry: &BeaconRegistry,
    camera: Option<&Camera>,
    windows: &[PixelWindow],
    config: &DetectConfig,
) -> Result<DetectionResult, DetectError> {
    if let Some(cam) = camera
        && (cam.width != frame.width() || cam.height != frame.height())
    {
        return Err(DetectError::SizeMismatch {
            camera: cam.name.clone(),
            camera_width: cam.width,
            camera_height: cam.height,
            width: frame.width(),
            height: frame.height(),
        });
    }
    // Without the metric check (no camera pose) a T is told from a look-alike by the image
    // alone, and the smallest blobs make more look-alikes than T's.
    let metric = camera.is_some_and(|c| c.camera_from_world.is_some());
    let second = metric && config.method == Method::Default;
    let (regions, scan) = regions_of(frame, windows);
    let (blobs, specks) = segment_regions(frame, &regions, config, second);
    let min_area = if metric {
        0
    } else {
        MIN_DISC_AREA_WITHOUT_POSE_PX
    };
    let mut discs: Vec<BlobStats> = blobs
        .into_iter()
        .filter(|b| config.is_disc(b) && b.area_px >= min_area)
        .collect();
    if config.method == Method::Paper
        && let Scan::Windows(regions) = &scan
    {
        discs = paper_select(discs, regions);
    }
    let elements: Vec<ElementEstimate> = discs.iter().map(|b| config.element_of(b)).collect();
    let points: Vec<Point2<f64>> = elements.iter().map(|e| e.centroid).collect();
    let matches = tee::group_tees(&discs, &points, registry, camera);
    let mut used = vec![false; discs.len()];
    let mut beacons = Vec::with_capacity(matches.len());
    for m in matches {
        if far_and_blended(&m, &discs) {
            continue;
        }
        for &i in &m.members {
            used[i] = true;
        }
        beacons.push(DetectedBeacon::of(m, &elements, &discs));
    }
    if second && let Some(cam) = camera {
        beacons.extend(second_look(
            frame, &discs, &specks, &mut used, &regions, registry, cam, config,
        ));
    }
    let blobs = discs
        .into_iter()
        .zip(used)
        .filter_map(|(b, u)| (!u).then_some(b))
        .collect();
    Ok(DetectionResult {
        beacons,
        blobs,
        scan,
    })
}

/// The T's that [`faint`]'s second look completes: the discs in no T (`used` false) with the
/// fainter blobs found around them and around the one-pixel `specks`, grouped again. Only T's
/// holding a faint blob are new; the discs they take are marked used.
#[allow(clippy::too_many_arguments)]
fn second_look<T: Sample>(
    frame: &FrameView<'_, T>,
    discs: &[BlobStats],
    specks: &[Speck],
    used: &mut [bool],
    regions: &[PixelWindow],
    registry: &BeaconRegistry,
    camera: &Camera,
    config: &DetectConfig,
) -> Vec<DetectedBeacon> {
    let left: Vec<usize> = (0..discs.len()).filter(|&i| !used[i]).collect();
    let known: Vec<Point2<f64>> = discs.iter().map(|b| b.centroid).collect();
    let seeds = faint::seeds(left.iter().map(|&i| &discs[i]), specks);
    let faint = faint::faint_blobs(frame, &seeds, &known, regions, registry, camera, config);
    if faint.is_empty() {
        return Vec::new();
    }
    let candidates: Vec<BlobStats> = left
        .iter()
        .map(|&i| discs[i].clone())
        .chain(faint)
        .collect();
    let elements: Vec<ElementEstimate> = candidates.iter().map(|b| config.element_of(b)).collect();
    let points: Vec<Point2<f64>> = elements.iter().map(|e| e.centroid).collect();
    let mut out = Vec::new();
    for m in tee::group_tees(&candidates, &points, registry, Some(camera)) {
        if m.members.iter().all(|&i| i < left.len()) || far_and_blended(&m, &candidates) {
            continue;
        }
        for &i in &m.members {
            if i < left.len() {
                used[left[i]] = true;
            }
        }
        out.push(DetectedBeacon::of(m, &elements, &candidates));
    }
    out
}

/// Two discs of a far T closer than this (px) between their edges (each the circle of its
/// blob's area) are taken as blended.
pub const MIN_FAR_GAP_PX: f64 = 1.0;

/// Whether `m` is a far T (beyond [`tee::METRIC_ID_TOLERANCE_M`] of every design, reported
/// unnamed, or with centroids noisier than [`tee::NAMING_CHECK_SIGMA_PX`]) two of whose discs
/// nearly touch: the centroids of discs whose blur overlaps pull towards each other, and a
/// far T's tolerance is wide enough for such discs to pass as another reading of the T (its
/// stem and an arm traded, or another design), with a wrong heading or name.
fn far_and_blended(m: &tee::TeeMatch, blobs: &[BlobStats]) -> bool {
    let b = m.members.map(|i| &blobs[i]);
    let far = m
        .metric_residual_m
        .is_some_and(|r| r > tee::METRIC_ID_TOLERANCE_M);
    let noisy = b.iter().any(|x| x.sigma_px() > tee::NAMING_CHECK_SIGMA_PX);
    if !far && !noisy {
        return false;
    }
    (0..4).any(|i| {
        (i + 1..4).any(|j| {
            let reach = (b[i].equivalent_diameter_px() + b[j].equivalent_diameter_px()) / 2.0;
            (b[i].centroid - b[j].centroid).norm() < reach + MIN_FAR_GAP_PX
        })
    })
}
