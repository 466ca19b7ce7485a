//! Measuring one blob: its contour and brightest sample, the local background plane under it,
//! the intensity-weighted centroid of the background-subtracted grey levels with its 2×2
//! covariance (pixel noise, background, pixel locking), its intensity moments and its ellipse.
//! Coordinates are raw pixels (u, v), OpenCV's convention; grey levels the frame's own.

use std::sync::LazyLock;

use nalgebra::{Matrix2, Point2};
use schemas::messages::PixelWindow;
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::{
    Background, BlobConfig, BlobStats, CENTROID_MARGIN_PX, NOISE_FLOOR, Run, ShapeFigures,
    equivalent_diameter_px, extent, median, median_of_counts,
};
use crate::detect::ellipse::{self, Ellipse};
use crate::detect::frame::{FrameView, Sample};

/// What every blob of one thresholding shares.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MeasureContext<'w> {
    pub window: &'w PixelWindow,
    pub background: Background,
    /// The grey level the blobs were thresholded at.
    pub level: u32,
    /// The scanned window's own background, when each blob must stand out of its own
    /// surroundings by the threshold's margin ([`stands_out`]); `None`: every blob is kept.
    pub window_background: Option<Background>,
}

/// The buffers a blob's measurement fills, kept from one blob to the next so that measuring
/// allocates nothing per blob.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The blob's padded mask, and the flood fill's stack.
    mask: Vec<u8>,
    stack: Vec<(usize, usize)>,
    contour: Vec<Point2<f64>>,
    ring: Vec<RingSample>,
    /// The contour's points by their angle about the ellipse's centre.
    by_angle: Vec<(f64, Point2<f64>)>,
}

/// Measure one component. `None` when it has no light above its local background.
pub(crate) fn measure<T: Sample>(
    frame: &FrameView<'_, T>,
    runs: &[Run],
    ctx: &MeasureContext<'_>,
    config: &BlobConfig,
    others: &[Point2<f64>],
    scratch: &mut Scratch,
) -> Option<BlobStats> {
    let (bbox, area) = extent(runs)?;
    let (touches_frame_edge, touches_window_edge) =
        edges_touched(&bbox, ctx.window, frame.width(), frame.height());
    let peak = outline(frame, runs, &bbox, scratch);

    // Local background: a plane fitted to the ring just outside the centroid box, after
    // dropping the ring's samples lit by a neighbouring disc (a spot's gradient under a disc
    // would otherwise pull its centroid uphill).
    let grown = GrownBox::around(&bbox);
    background_ring(frame, &grown, &mut scratch.ring);
    // The blob's own frame: coordinates about `own` (x, y).
    let (u0, v0, u1, v1) = (bbox.u_min_px, bbox.v_min_px, bbox.u_max_px, bbox.v_max_px);
    let own = Point2::new((u0 + u1) as f64 / 2.0 - 0.5, (v0 + v1) as f64 / 2.0 - 0.5);
    let noise_sigma = ctx.background.noise_sigma;
    let plane = fit_background_plane(&scratch.ring, own, noise_sigma, ctx.background.level);
    if let Some(window) = &ctx.window_background
        && !stands_out::<T>(peak, plane.level_at(0.0, 0.0), config, window)
    {
        return None;
    }

    let sums = CentroidSums::over(frame, &grown, own, &plane, others, config, ctx);
    let c = sums.centroid(&plane, area)?;
    let (ellipse, shape) = shape_figures(&scratch.contour, &mut scratch.by_angle);
    Some(BlobStats {
        area_px: area,
        bbox,
        centroid: own + c.offset,
        cov: c.cov,
        bbox_centre: Point2::new(
            (u0 as f64 + u1 as f64 - 1.0) / 2.0,
            (v0 as f64 + v1 as f64 - 1.0) / 2.0,
        ),
        ellipse,
        shape,
        moment_eccentricity: c.moment_eccentricity,
        background: plane.level_at(0.0, 0.0),
        peak: peak as f64,
        flux: c.flux,
        noise_sigma,
        saturated_px: sums.saturated_px,
        level: ctx.level,
        touches_frame_edge,
        touches_window_edge,
    })
}

/// Whether a blob whose brightest sample is `peak` stands above its own background (the plane
/// of the ring around it, `background`) by the threshold's margin, the noise there being
/// `window`'s with the shot noise of that background's light above `window`'s level. A tile's
/// threshold stands on the tile's median: where the background climbs across a tile (the glow
/// of a lit window) its noise passes the threshold in lumps, and a lump too large to be a disc,
/// cut again at half its height, falls into noise blobs that are disc-like.
pub(crate) fn stands_out<T: Sample>(
    peak: u32,
    background: f64,
    config: &BlobConfig,
    window: &Background,
) -> bool {
    let super::Threshold::Auto { .. } = config.threshold else {
        return true;
    };
    let local = window.lit_to(background, config.shot_noise_gain);
    peak > super::threshold_level::<T>(&config.threshold, &local)
}

/// Whether a blob's box reaches the frame's edge, and the scanned window's edge inside the
/// frame.
fn edges_touched(bbox: &PixelWindow, window: &PixelWindow, fw: u32, fh: u32) -> (bool, bool) {
    let (u0, v0, u1, v1) = (bbox.u_min_px, bbox.v_min_px, bbox.u_max_px, bbox.v_max_px);
    let frame_edge = u0 == 0 || v0 == 0 || u1 == fw || v1 == fh;
    let window_edge = (u0 == window.u_min_px && u0 > 0)
        || (v0 == window.v_min_px && v0 > 0)
        || (u1 == window.u_max_px && u1 < fw)
        || (v1 == window.v_max_px && v1 < fh);
    (frame_edge, window_edge)
}

/// The blob's contour (its boundary pixels, holes filled: the paper's edge rings become
/// discs) into `scratch.contour`, and its brightest sample.
fn outline<T: Sample>(
    frame: &FrameView<'_, T>,
    runs: &[Run],
    bbox: &PixelWindow,
    scratch: &mut Scratch,
) -> u32 {
    let (u0, v0, u1, v1) = (bbox.u_min_px, bbox.v_min_px, bbox.u_max_px, bbox.v_max_px);
    // Local mask with one pixel of padding all round: index (u − u0 + 1, v − v0 + 1).
    let (bw, bh) = ((u1 - u0 + 2) as usize, (v1 - v0 + 2) as usize);
    let mask = &mut scratch.mask;
    mask.clear();
    mask.resize(bw * bh, 0);
    let mut peak = 0u32;
    for r in runs {
        let row = (r.v - v0 + 1) as usize * bw;
        for u in r.u0..r.u1 {
            mask[row + (u - u0 + 1) as usize] = 1;
            peak = peak.max(frame.at(u, r.v));
        }
    }
    // A hole is enclosed, so the row through it holds two runs or more: a blob of one run a
    // row has none, and its outside is what is not set.
    let holes_possible = runs.windows(2).any(|w| w[0].v == w[1].v);
    let outside = if holes_possible {
        mark_outside(mask, bw, bh, &mut scratch.stack);
        2
    } else {
        0
    };
    let inside = |x: usize, y: usize| mask[y * bw + x] != outside;
    let contour = &mut scratch.contour;
    contour.clear();
    for y in 1..bh - 1 {
        for x in 1..bw - 1 {
            if inside(x, y)
                && (!inside(x - 1, y)
                    || !inside(x + 1, y)
                    || !inside(x, y - 1)
                    || !inside(x, y + 1))
            {
                contour.push(Point2::new(
                    (x + u0 as usize - 1) as f64,
                    (y + v0 as usize - 1) as f64,
                ));
            }
        }
    }
    peak
}

/// Fills holes: floods the outside of a padded `bw × bh` mask from its corner, marking it 2;
/// what stays 0 or 1 is inside the blob.
fn mark_outside(mask: &mut [u8], bw: usize, bh: usize, stack: &mut Vec<(usize, usize)>) {
    stack.clear();
    stack.push((0, 0));
    mask[0] = 2;
    while let Some((x, y)) = stack.pop() {
        let mut visit = |x: usize, y: usize| {
            let j = y * bw + x;
            if mask[j] == 0 {
                mask[j] = 2;
                stack.push((x, y));
            }
        };
        if x > 0 {
            visit(x - 1, y);
        }
        if x + 1 < bw {
            visit(x + 1, y);
        }
        if y > 0 {
            visit(x, y - 1);
        }
        if y + 1 < bh {
            visit(x, y + 1);
        }
    }
}

/// A blob's bounding box grown by [`CENTROID_MARGIN_PX`], half-open, px; it may stick out of
/// the frame.
struct GrownBox {
    u0: i64,
    v0: i64,
    u1: i64,
    v1: i64,
}

impl GrownBox {
    fn around(bbox: &PixelWindow) -> Self {
        let m = CENTROID_MARGIN_PX as i64;
        GrownBox {
            u0: bbox.u_min_px as i64 - m,
            v0: bbox.v_min_px as i64 - m,
            u1: bbox.u_max_px as i64 + m,
            v1: bbox.v_max_px as i64 + m,
        }
    }
}

/// One background sample: its pixel and grey level.
#[derive(Debug, Clone, Copy)]
struct RingSample {
    u: i32,
    v: i32,
    z: i32,
}

/// The samples (u, v, grey level) of the ring [`RING_WIDTH_PX`] wide just outside `grown`,
/// clipped to the frame, into `ring`.
fn background_ring<T: Sample>(
    frame: &FrameView<'_, T>,
    grown: &GrownBox,
    ring: &mut Vec<RingSample>,
) {
    let (fw, fh) = (frame.width(), frame.height());
    let (bx0, by0, bx1, by1) = (grown.u0, grown.v0, grown.u1, grown.v1);
    ring.clear();
    let w = RING_WIDTH_PX;
    let clip_u = |a: i64, b: i64| {
        (
            a.clamp(0, fw as i64) as usize,
            b.clamp(0, fw as i64) as usize,
        )
    };
    for v in (by0 - w).max(0)..(by1 + w).min(fh as i64) {
        let row = frame.row(v as u32);
        let spans = if v < by0 || v >= by1 {
            [clip_u(bx0 - w, bx1 + w), (0, 0)]
        } else {
            [clip_u(bx0 - w, bx0), clip_u(bx1, bx1 + w)]
        };
        for (a, b) in spans {
            for (u, sample) in row.iter().enumerate().take(b).skip(a) {
                ring.push(RingSample {
                    u: u as i32,
                    v: v as i32,
                    z: sample.value() as i32,
                });
            }
        }
    }
}

/// Sums over a blob's grown box, in coordinates about its own centre, from which the centroid,
/// its covariance and the second moments follow exactly: `n` = [n, Σx, Σy, Σx², Σxy, Σy²]
/// unweighted, `w` = the first three weighted by w (the background-subtracted grey level), `p`
/// = all six weighted by max(w, 0), `v` = all six weighted by each pixel's noise variance.
struct CentroidSums {
    n: [f64; 6],
    w: [f64; 3],
    p: [f64; 6],
    v: [f64; 6],
    /// Pixels at the saturation level (clipped).
    saturated_px: u32,
}

/// Adds a row's sums (Σ1, Σx, Σx²), all of one weight, at height `y` to the totals
/// [Σ1, Σx, Σy, Σx², Σxy, Σy²].
#[inline]
fn fold_row(total: &mut [f64; 6], row: &[f64; 3], y: f64) {
    total[0] += row[0];
    total[1] += row[1];
    total[2] += y * row[0];
    total[3] += row[2];
    total[4] += y * row[1];
    total[5] += y * y * row[0];
}

/// An intensity-weighted centroid, about the blob's own centre.
struct Centroid {
    offset: nalgebra::Vector2<f64>,
    /// Covariance, px²: pixel noise, background plane and pixel locking.
    cov: Matrix2<f64>,
    /// Eccentricity of the positive-weight second moments.
    moment_eccentricity: f64,
    /// Total background-subtracted light W = Σ wᵢ, grey levels·px.
    flux: f64,
}

impl CentroidSums {
    /// The sums over the pixels of `grown` inside the frame that are nearer to `own` than to
    /// any of `others`, with weights above `plane`.
    fn over<T: Sample>(
        frame: &FrameView<'_, T>,
        grown: &GrownBox,
        own: Point2<f64>,
        plane: &BackgroundPlane,
        others: &[Point2<f64>],
        config: &BlobConfig,
        ctx: &MeasureContext<'_>,
    ) -> Self {
        let (fw, fh) = (frame.width(), frame.height());
        let (cx0, cy0) = (grown.u0.max(0) as u32, grown.v0.max(0) as u32);
        let (cx1, cy1) = (
            grown.u1.min(fw as i64) as u32,
            grown.v1.min(fh as i64) as u32,
        );
        // A pixel nearer to another blob's centre than to this one's belongs to that blob (the
        // tails of two close discs overlap; each keeps its side of the bisector).
        let mine = |u: usize, v: u32| {
            let p = Point2::new(u as f64, v as f64);
            let d = (p - own).norm_squared();
            others.iter().all(|o| (p - o).norm_squared() >= d)
        };
        let saturated = config.saturation.unwrap_or(T::MAX).min(T::MAX);
        let noise_sigma = ctx.background.noise_sigma;
        let var0 = noise_sigma * noise_sigma;
        let gain = config.shot_noise_gain.max(0.0);
        // Each row's sums in x alone (1, x, x²), folded into the totals with the row's y once
        // the row is done: the sums in y follow from them, and the eleven row sums stay in
        // registers.
        let mut s_n = [0.0f64; 6];
        let mut s_w = [0.0f64; 3];
        let mut s_p = [0.0f64; 6];
        let mut s_v = [0.0f64; 6];
        let mut saturated_px = 0u32;
        for v in cy0..cy1 {
            let row = frame.row(v);
            let y = v as f64 - own.y;
            let (mut r_n, mut r_w, mut r_p, mut r_v) =
                ([0.0f64; 3], [0.0f64; 2], [0.0f64; 3], [0.0f64; 3]);
            for (u, sample) in row.iter().enumerate().take(cx1 as usize).skip(cx0 as usize) {
                if !others.is_empty() && !mine(u, v) {
                    continue;
                }
                let x = u as f64 - own.x;
                let xx = x * x;
                let value = sample.value();
                let wgt = value as f64 - plane.level_at(x, y);
                r_n[0] += 1.0;
                r_n[1] += x;
                r_n[2] += xx;
                r_w[0] += wgt;
                r_w[1] += wgt * x;
                let wp = wgt.max(0.0);
                r_p[0] += wp;
                r_p[1] += wp * x;
                r_p[2] += wp * xx;
                // Shot noise grows with all the light above the window's background (a disc on
                // a lit patch is noisier than the window); a clipped sample has lost its light's
                // noise (and is no more than quantised).
                let var = if value >= saturated {
                    saturated_px += 1;
                    NOISE_FLOOR * NOISE_FLOOR
                } else {
                    var0 + gain * (value as f64 - ctx.background.level).max(0.0)
                };
                r_v[0] += var;
                r_v[1] += var * x;
                r_v[2] += var * xx;
            }
            fold_row(&mut s_n, &r_n, y);
            fold_row(&mut s_p, &r_p, y);
            fold_row(&mut s_v, &r_v, y);
            s_w[0] += r_w[0];
            s_w[1] += r_w[1];
            s_w[2] += y * r_w[0];
        }
        CentroidSums {
            n: s_n,
            w: s_w,
            p: s_p,
            v: s_v,
            saturated_px,
        }
    }

    /// The centroid and its covariance for a blob of `area` pixels whose background `plane`
    /// was subtracted; `None` when no light is left above it.
    fn centroid(&self, plane: &BackgroundPlane, area: u32) -> Option<Centroid> {
        let (s_n, s_p, s_v) = (&self.n, &self.p, &self.v);
        let sw = self.w[0];
        if sw <= 0.0 {
            return None;
        }
        let (cx, cy) = (self.w[1] / sw, self.w[2] / sw);
        // Positive-weight second moments about the centroid.
        let mw = s_p[0];
        let muu = s_p[3] - 2.0 * cx * s_p[1] + cx * cx * mw;
        let muv = s_p[4] - cx * s_p[2] - cy * s_p[1] + cx * cy * mw;
        let mvv = s_p[5] - 2.0 * cy * s_p[2] + cy * cy * mw;
        // Pixel noise: ∂c/∂wᵢ = (xᵢ − c)/W, so Cov = Σ varᵢ (xᵢ − c)(xᵢ − c)ᵀ / W² (see
        // [`centroid_covariance`] for uniform noise).
        let vuu = s_v[3] - 2.0 * cx * s_v[1] + s_v[0] * cx * cx;
        let vuv = s_v[4] - cx * s_v[2] - cy * s_v[1] + s_v[0] * cx * cy;
        let vvv = s_v[5] - 2.0 * cy * s_v[2] + s_v[0] * cy * cy;
        // Background plane θ = (level, slope x, slope y), subtracted from every pixel:
        // ∂c/∂θ = −Σ (xᵢ − c) φᵢᵀ / W with φᵢ = (1, xᵢ, yᵢ).
        let d = nalgebra::Matrix2x3::new(
            s_n[1] - s_n[0] * cx,
            s_n[3] - cx * s_n[1],
            s_n[4] - cx * s_n[2],
            s_n[2] - s_n[0] * cy,
            s_n[4] - cy * s_n[1],
            s_n[5] - cy * s_n[2],
        );
        let from_background = d * plane.cov * d.transpose();
        // Sampling: the centroid of a pixelated disc depends on its sub-pixel phase ("pixel
        // locking"), and far more once clipping has flattened its top and sharpened its rim.
        let locking = pixel_locking_sigma_px(equivalent_diameter_px(area), self.saturated_px > 0);
        let cov = (Matrix2::new(vuu, vuv, vuv, vvv) + from_background) / (sw * sw)
            + Matrix2::identity() * (locking * locking);
        Some(Centroid {
            offset: nalgebra::Vector2::new(cx, cy),
            cov,
            moment_eccentricity: moment_eccentricity(muu, muv, mvv, mw),
            flux: sw,
        })
    }
}

/// Eccentricity of second moments (muu, muv, mvv) of total weight `mw`: √(1 − λ₂/λ₁) of their
/// eigenvalues; 0 without weight.
fn moment_eccentricity(muu: f64, muv: f64, mvv: f64, mw: f64) -> f64 {
    if mw > 0.0 {
        let (a, b, c) = (muu / mw, muv / mw, mvv / mw);
        let tr = a + c;
        let disc = ((a - c) * (a - c) / 4.0 + b * b).sqrt();
        let (l1, l2) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(0.0));
        if l1 > 0.0 {
            (1.0 - l2 / l1).max(0.0).sqrt()
        } else {
            0.0
        }
    } else {
        0.0
    }
}

/// The direct least-squares ellipse of a blob's contour and the paper's figures of it.
fn shape_figures(
    contour: &[Point2<f64>],
    by_angle: &mut Vec<(f64, Point2<f64>)>,
) -> (Option<Ellipse>, Option<ShapeFigures>) {
    let ellipse = ellipse::fit_ellipse(contour);
    let shape = ellipse.map(|e| {
        let pc = ellipse::contour_length_in(contour, &e.centre, by_angle);
        ShapeFigures {
            algebraic_distance_px: e.mean_distance_px(contour),
            eccentricity: e.eccentricity(),
            perimeter_ratio: if pc > 0.0 { e.perimeter_px() / pc } else { 0.0 },
        }
    });
    (ellipse, shape)
}

/// Phase error of the intensity centroid per axis times the disc's diameter, px², for a disc
/// with no clipped pixel and for one with some: the upper end of what noise-free renders of the
/// paper's building measure (BENCHMARKS.md, "Accuracy on rendered frames", pixel locking).
pub const PIXEL_LOCKING_PX2: f64 = 0.03;
/// See [`PIXEL_LOCKING_PX2`].
pub const PIXEL_LOCKING_CLIPPED_PX2: f64 = 0.10;

/// The RMS phase error per axis of the intensity centroid of a disc `diameter_px` across,
/// with or without clipped pixels: a systematic error (the same at the same sub-pixel
/// position), carried in the covariance as if it were noise.
pub fn pixel_locking_sigma_px(diameter_px: f64, clipped: bool) -> f64 {
    let k = if clipped {
        PIXEL_LOCKING_CLIPPED_PX2
    } else {
        PIXEL_LOCKING_PX2
    };
    k / diameter_px.max(1.0)
}

/// A background plane b(x, y) = θ₀ + θ₁x + θ₂y about a blob's centre, with the covariance of θ.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BackgroundPlane {
    theta: nalgebra::Vector3<f64>,
    cov: nalgebra::Matrix3<f64>,
}

impl BackgroundPlane {
    fn level_at(&self, x: f64, y: f64) -> f64 {
        self.theta.x + self.theta.y * x + self.theta.z * y
    }
}

/// Width of the ring of background samples around a blob's centroid box, px: a plane's slope
/// from a ring three pixels wide is ~5 × less uncertain than from one.
const RING_WIDTH_PX: i64 = 3;
/// Probability that a flat background's two fitted slopes are as significant as
/// [`slope_chi2_gate`] requires.
const SLOPE_TAIL: f64 = 0.003;

/// The plane's slope is used only when it is this significant: the χ² of the two slopes
/// (2 dof) exceeded with probability [`SLOPE_TAIL`] (11.6; statrs' quantile, computed once).
/// On a flat background the flat median is exact and its slope adds no noise.
fn slope_chi2_gate() -> f64 {
    static GATE: LazyLock<f64> = LazyLock::new(|| {
        ChiSquared::new(2.0).map_or(f64::INFINITY, |chi2| chi2.inverse_cdf(1.0 - SLOPE_TAIL))
    });
    *GATE
}
/// Ring samples further than this many noise σ above the ring's median are a neighbouring
/// disc's light, not background.
const RING_OUTLIER_SIGMAS: f64 = 4.0;
/// Below this many usable ring samples the plane is not fitted: the median stands alone.
const MIN_RING_FOR_PLANE: usize = 12;

/// Fit the background plane to `ring` samples (u, v, grey level) in coordinates about `own`:
/// samples more than [`RING_OUTLIER_SIGMAS`] above the median dropped, least squares, then once
/// more without the samples whose residual exceeds that many σ. A slope that is not
/// significant ([`slope_chi2_gate`]), or too few samples (a blob at the frame's corner), give the
/// flat median (the window's level if the ring is empty), its variance that of a median,
/// (π/2)·σ²/n.
fn fit_background_plane(
    ring: &[RingSample],
    own: Point2<f64>,
    noise_sigma: f64,
    fallback_level: f64,
) -> BackgroundPlane {
    let var = noise_sigma * noise_sigma;
    let Some(med) = ring_median(ring) else {
        return BackgroundPlane {
            theta: nalgebra::Vector3::new(fallback_level, 0.0, 0.0),
            cov: nalgebra::Matrix3::from_diagonal_element(var),
        };
    };
    let flat = |n: usize| {
        let mut cov = nalgebra::Matrix3::zeros();
        cov[(0, 0)] = std::f64::consts::FRAC_PI_2 * var / n.max(1) as f64;
        BackgroundPlane {
            theta: nalgebra::Vector3::new(med as f64, 0.0, 0.0),
            cov,
        }
    };
    let cut = RING_OUTLIER_SIGMAS * noise_sigma;
    let gate = slope_chi2_gate();
    // The sums are taken exactly, in integers about the pixel (iu, iv) at or just before
    // `own`, and moved to `own` once per pass.
    let (iu, iv) = (own.x.floor(), own.y.floor());
    let origin = (iu as i64, iv as i64);
    let (fx, fy) = (own.x - iu, own.y - iv);
    // The first pass keeps the samples not far above the median, the second those near the
    // first plane.
    let first_limit = (med as f64 + cut).floor() as i64;
    let mut plane: Option<BackgroundPlane> = None;
    let mut n = 0;
    for _ in 0..2 {
        let mut sums = RingSums::default();
        match &plane {
            None => {
                for r in ring {
                    if i64::from(r.z) <= first_limit {
                        sums.add(r, origin);
                    }
                }
            }
            Some(p) => {
                for r in ring {
                    let (x, y) = (f64::from(r.u) - own.x, f64::from(r.v) - own.y);
                    if (f64::from(r.z) - p.level_at(x, y)).abs() <= cut {
                        sums.add(r, origin);
                    }
                }
            }
        }
        n = sums.n as usize;
        if n < MIN_RING_FOR_PLANE {
            return flat(n);
        }
        let (ata, atz) = sums.about(fx, fy);
        let Some(inv) = ata.try_inverse() else {
            return flat(n);
        };
        let fitted = BackgroundPlane {
            theta: inv * atz,
            cov: inv * var,
        };
        // A slope far from significant after the first pass stays so: flat, without the
        // second pass (most discs, on a dark background).
        if slope_chi2(&fitted) < gate / 4.0 {
            return flat(n);
        }
        plane = Some(fitted);
    }
    match plane {
        Some(p) if slope_chi2(&p) >= gate => p,
        _ => flat(n),
    }
}

/// The sums of a plane's normal equations, [1, u, v]ᵀ[1, u, v] and [1, u, v]ᵀ·z, in integers
/// (exact) with (u, v) about an integer origin.
#[derive(Debug, Default)]
struct RingSums {
    n: i64,
    u: i64,
    v: i64,
    uu: i64,
    uv: i64,
    vv: i64,
    z: i64,
    uz: i64,
    vz: i64,
}

impl RingSums {
    #[inline]
    fn add(&mut self, r: &RingSample, origin: (i64, i64)) {
        let (u, v, z) = (
            i64::from(r.u) - origin.0,
            i64::from(r.v) - origin.1,
            i64::from(r.z),
        );
        self.n += 1;
        self.u += u;
        self.v += v;
        self.uu += u * u;
        self.uv += u * v;
        self.vv += v * v;
        self.z += z;
        self.uz += u * z;
        self.vz += v * z;
    }

    /// The normal equations in x = u − fx, y = v − fy.
    fn about(&self, fx: f64, fy: f64) -> (nalgebra::Matrix3<f64>, nalgebra::Vector3<f64>) {
        let [n, u, v, uu, uv, vv, z, uz, vz] = [
            self.n, self.u, self.v, self.uu, self.uv, self.vv, self.z, self.uz, self.vz,
        ]
        .map(|s| s as f64);
        let sx = u - n * fx;
        let sy = v - n * fy;
        let sxx = uu - 2.0 * fx * u + n * fx * fx;
        let sxy = uv - fx * v - fy * u + n * fx * fy;
        let syy = vv - 2.0 * fy * v + n * fy * fy;
        let ata = nalgebra::Matrix3::new(n, sx, sy, sx, sxx, sxy, sy, sxy, syy);
        let atz = nalgebra::Vector3::new(z, uz - fx * z, vz - fy * z);
        (ata, atz)
    }
}

/// χ² of a plane's two slopes against their covariance (0 if that is singular).
fn slope_chi2(plane: &BackgroundPlane) -> f64 {
    let slopes = nalgebra::Vector2::new(plane.theta.y, plane.theta.z);
    let cov = plane.cov.fixed_view::<2, 2>(1, 1).into_owned();
    cov.try_inverse()
        .map_or(0.0, |inv| slopes.dot(&(inv * slopes)))
}

/// Median grey level of ring samples (by counting for 8-bit values).
fn ring_median(ring: &[RingSample]) -> Option<i64> {
    if ring.is_empty() {
        return None;
    }
    let mut h = [0u32; 256];
    for r in ring {
        match usize::try_from(r.z).ok().and_then(|z| h.get_mut(z)) {
            Some(count) => *count += 1,
            None => {
                let mut values: Vec<i64> = ring.iter().map(|r| i64::from(r.z)).collect();
                return median(&mut values);
            }
        }
    }
    Some(median_of_counts(&h, ring.len()).0)
}

/// The centroid covariance of an intensity-weighted centroid c = Σ xᵢwᵢ / Σ wᵢ when each wᵢ
/// carries independent noise of standard deviation σ: ∂c/∂wᵢ = (xᵢ − c)/W, so
/// Cov(c) = σ²/W² · Σ (xᵢ − c)(xᵢ − c)ᵀ. Exposed for the calibration dots, which use the same
/// model.
pub fn centroid_covariance(offsets: &[(f64, f64)], flux: f64, noise_sigma: f64) -> Matrix2<f64> {
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for &(du, dv) in offsets {
        a += du * du;
        b += du * dv;
        c += dv * dv;
    }
    let k = noise_sigma * noise_sigma / (flux * flux);
    Matrix2::new(a * k, b * k, b * k, c * k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_gate_is_the_chi2_2dof_quantile_at_0_003() {
        // The value the gate was written as before it was computed: 11.6 to its last digit.
        assert!(
            (slope_chi2_gate() - 11.6).abs() < 0.05,
            "{}",
            slope_chi2_gate()
        );
        // χ²(2) has a closed-form quantile: −2 ln p.
        assert!((slope_chi2_gate() + 2.0 * SLOPE_TAIL.ln()).abs() < 1e-9);
    }
}
