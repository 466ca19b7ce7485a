//! Bright blobs: background and noise estimation, thresholding with a cheap pre-scan,
//! connected components on row runs, and per-blob measurement (submodule `measure`: centroids,
//! covariance, ellipse, shape figures).
//!
//! This is the machinery both beacon detection (paper §3.2–3.4) and calibration-target dot
//! detection use: [`extract_blobs`] gives every bright blob of a window with its
//! intensity-weighted, background-subtracted centroid and 2×2 covariance. Coordinates are raw
//! pixels (u, v), OpenCV's convention (pixel centres at integers); intensities are the frame's
//! native grey levels (8- or 16-bit), never rescaled.

use nalgebra::{Matrix2, Point2};
use schemas::messages::PixelWindow;

use super::ellipse::Ellipse;
use super::frame::{FrameView, Sample};

mod measure;

pub(crate) use measure::MeasureContext;
use measure::measure;
pub use measure::{
    PIXEL_LOCKING_CLIPPED_PX2, PIXEL_LOCKING_PX2, centroid_covariance, pixel_locking_sigma_px,
};

/// Floor on the noise estimate, grey levels: the quantisation noise of one grey level, 1/√12.
/// Without it a noiseless frame would give σ = 0 and zero covariances.
pub const NOISE_FLOOR: f64 = 0.288_675_134_594_812_9;

/// Pixels kept around a blob's thresholded extent when its centroid is computed, px: the blur
/// tails of a disc (σ ≤ 1.5 px in the lighting tests) below the threshold carry part of its
/// light, and leaving them out biases the centroid towards the blob's pixel grid.
pub const CENTROID_MARGIN_PX: u32 = 2;

/// MAD to standard deviation for a normal distribution: 1/Φ⁻¹(3/4).
const MAD_TO_SIGMA: f64 = 1.482_602_218_505_602;

/// Roughly this many pixels are sampled for the background estimate of a window: enough for a
/// median good to 0.1 σ (1.25 σ/√256), few enough that a 64×64 window spends ~1 µs on it.
const BACKGROUND_SAMPLES: usize = 256;

/// Background level and noise of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Background {
    /// Median grey level.
    pub level: f64,
    /// Standard deviation of the pixel noise, grey levels (from the MAD of differences of
    /// horizontal neighbours, so a smooth gradient does not count as noise), at least
    /// [`NOISE_FLOOR`].
    pub noise_sigma: f64,
}

/// Estimate the background level and noise of `window` from a sparse grid of samples.
pub fn estimate_background<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
) -> Background {
    let Some(w) = frame.clip(window) else {
        return Background {
            level: 0.0,
            noise_sigma: NOISE_FLOOR,
        };
    };
    let (ww, wh) = (
        (w.u_max_px - w.u_min_px) as usize,
        (w.v_max_px - w.v_min_px) as usize,
    );
    let step = (((ww * wh) as f64 / BACKGROUND_SAMPLES as f64)
        .sqrt()
        .floor() as usize)
        .max(1);
    let mut values = Vec::with_capacity(BACKGROUND_SAMPLES + ww);
    let mut diffs = Vec::with_capacity(BACKGROUND_SAMPLES + ww);
    let mut v = w.v_min_px;
    while v < w.v_max_px {
        let row = frame.row(v);
        let mut u = w.u_min_px as usize;
        while u < w.u_max_px as usize {
            let a = row[u].value() as i64;
            values.push(a);
            if u + 1 < w.u_max_px as usize {
                diffs.push((row[u + 1].value() as i64 - a).abs());
            }
            u += step;
        }
        v += step as u32;
    }
    let (level, diff_median) = if T::MAX <= 255 {
        (
            histogram_median(&values).unwrap_or(0) as f64,
            histogram_median_f(&diffs),
        )
    } else {
        (
            median(&mut values).unwrap_or(0) as f64,
            median_f(&mut diffs),
        )
    };
    // MAD of the differences (whose median is 0): σ_diff = √2·σ.
    let noise = match diff_median {
        Some(m) => m * MAD_TO_SIGMA / std::f64::consts::SQRT_2,
        None => 0.0,
    };
    Background {
        level,
        noise_sigma: noise.max(NOISE_FLOOR),
    }
}

/// Counts of 8-bit values (anything above 255 counts as 255).
fn histogram(values: &[i64]) -> [u32; 256] {
    let mut h = [0u32; 256];
    for &v in values {
        h[v.clamp(0, 255) as usize] += 1;
    }
    h
}

/// Median of 8-bit values by counting (no sort): the value of rank n/2.
fn histogram_median(values: &[i64]) -> Option<i64> {
    if values.is_empty() {
        return None;
    }
    let h = histogram(values);
    let rank = (values.len() / 2) as u32;
    let mut seen = 0;
    for (v, &c) in h.iter().enumerate() {
        seen += c;
        if seen > rank {
            return Some(v as i64);
        }
    }
    Some(255)
}

/// [`median_f`] by counting, for 8-bit values.
fn histogram_median_f(values: &[i64]) -> Option<f64> {
    let m = histogram_median(values)?;
    let h = histogram(values);
    let below: u32 = h[..m as usize].iter().sum();
    Some(grouped_median(
        values.len(),
        m,
        below as usize,
        h[m as usize] as usize,
    ))
}

/// The median inside the integer bin [m − ½, m + ½] (clipped at 0) of grouped data.
fn grouped_median(n: usize, m: i64, below: usize, at: usize) -> f64 {
    let lower = (m as f64 - 0.5).max(0.0);
    let width = m as f64 + 0.5 - lower;
    lower + width * ((n as f64 / 2.0 - below as f64) / at.max(1) as f64).clamp(0.0, 1.0)
}

fn median(values: &mut [i64]) -> Option<i64> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable(mid);
    Some(*m)
}

/// Median of non-negative integers, interpolated inside the median's integer bin so that a
/// small noise (σ ≈ 1 grey level, differences mostly 0 or 1) is not rounded to 0 or 1.
fn median_f(values: &mut [i64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let n = values.len();
    let m = median(values)?;
    let below = values.iter().filter(|&&x| x < m).count();
    let at = values.iter().filter(|&&x| x == m).count();
    Some(grouped_median(n, m, below, at))
}

/// How the threshold separating blobs from background is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// Background level + max(k·σ, contrast): `k_sigma` noise deviations, and at least
    /// `min_contrast_fraction` of the sample type's full scale.
    Auto {
        k_sigma: f64,
        min_contrast_fraction: f64,
    },
    /// Pixels strictly above this grey level.
    Fixed(u32),
}

/// Six noise deviations: a background pixel exceeds it with probability 1e-9, so a full
/// 768×576 frame of pure noise gives no blob.
pub const DEFAULT_K_SIGMA: f64 = 6.0;
/// At least 5 % of full scale (13 grey levels of 255) above the background: below that a blob
/// is not an IR LED under the paper's filter (its discs are near saturation, Fig. 6).
pub const DEFAULT_MIN_CONTRAST_FRACTION: f64 = 0.05;

impl Default for Threshold {
    fn default() -> Self {
        Threshold::Auto {
            k_sigma: DEFAULT_K_SIGMA,
            min_contrast_fraction: DEFAULT_MIN_CONTRAST_FRACTION,
        }
    }
}

/// What [`extract_blobs`] keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlobConfig {
    pub threshold: Threshold,
    /// Smallest blob kept, px (pixels above the threshold).
    pub min_area_px: u32,
    /// Largest blob kept, px: larger ones (a sunlit wall) are dropped before measurement.
    pub max_area_px: u32,
    /// The sensor's shot-noise gain, grey levels per photo-electron: a pixel whose light above
    /// the background is w grey levels has noise variance σ² + gain·w, σ the background's
    /// (measured) noise. 0 models uniform noise. The centroid covariance depends on it: bright
    /// discs' edge pixels carry most of the centroid's information and most of its noise.
    pub shot_noise_gain: f64,
    /// Samples at or above this grey level are saturated (clipped, so without the noise of
    /// their light); `None`: the sample type's maximum.
    pub saturation: Option<u32>,
}

/// A disc 3 px across has ~7 pixels above a low threshold; fewer is noise or a hot pixel.
pub const DEFAULT_MIN_AREA_PX: u32 = 4;
/// A 2 cm disc at the paper's nearest range (≈1.5 m, f ≈ 1000 px) is ~13 px across, ~140 px;
/// the bound leaves room for blur and closer views.
pub const DEFAULT_MAX_AREA_PX: u32 = 2000;

/// The shot-noise gain of the XC-ST70CE-like sensor the simulator renders by default
/// (`edge::sim::RenderSettings::default`, the scenarios' `[sensor] shot_noise_gain`). A real
/// camera's is measured (variance against mean of a flat field) and set in the config.
pub const DEFAULT_SHOT_NOISE_GAIN: f64 = 0.25;

impl Default for BlobConfig {
    fn default() -> Self {
        BlobConfig {
            threshold: Threshold::default(),
            min_area_px: DEFAULT_MIN_AREA_PX,
            max_area_px: DEFAULT_MAX_AREA_PX,
            shot_noise_gain: DEFAULT_SHOT_NOISE_GAIN,
            saturation: None,
        }
    }
}

/// The paper's shape figures of a blob's fitted ellipse (§3.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeFigures {
    /// Mean first-order distance of the fit points to the ellipse, px (eq. 7; see
    /// [`Ellipse::distance_px`]).
    pub algebraic_distance_px: f64,
    /// Eccentricity E (eq. 14).
    pub eccentricity: f64,
    /// R_p = P_e / P_c (eq. 18): the ellipse's perimeter (eq. 19) over the blob's contour.
    pub perimeter_ratio: f64,
}

/// One bright blob and everything measured on it.
#[derive(Debug, Clone, PartialEq)]
pub struct BlobStats {
    /// Pixels in the blob (above the threshold, or edge pixels for the paper's segmentation).
    pub area_px: u32,
    /// Bounding box of the blob's pixels, half-open.
    pub bbox: PixelWindow,
    /// Intensity-weighted centroid of the background-subtracted grey levels over the bounding
    /// box grown by [`CENTROID_MARGIN_PX`], px.
    pub centroid: Point2<f64>,
    /// Covariance of `centroid` from the pixel noise: σ²·Σ wᵢ-derivatives (see
    /// [`centroid_covariance`]), px².
    pub cov: Matrix2<f64>,
    /// Centre of the bounding box (§3.4: the intersection of the diagonals of the smallest
    /// rectangle holding the blob), px.
    pub bbox_centre: Point2<f64>,
    /// Direct least-squares ellipse of the blob's boundary (or edge) points, if one fits.
    pub ellipse: Option<Ellipse>,
    /// The paper's figures of that ellipse.
    pub shape: Option<ShapeFigures>,
    /// Eccentricity of the blob's intensity second moments: defined for blobs too small for an
    /// ellipse fit.
    pub moment_eccentricity: f64,
    /// Local background level (median of a ring around the blob), grey levels.
    pub background: f64,
    /// Brightest sample in the blob, grey levels.
    pub peak: f64,
    /// Total background-subtracted light W = Σ wᵢ, grey levels·px.
    pub flux: f64,
    /// The noise σ used for the covariance, grey levels.
    pub noise_sigma: f64,
    /// Pixels of the centroid box at the saturation level (clipped).
    pub saturated_px: u32,
    /// The level its pixels were thresholded at (grey levels; the edge-magnitude level for the
    /// paper's segmentation): areas of blobs cut at different levels do not compare.
    pub level: u32,
    /// The blob reaches the frame's edge: it may be cut, its centroid is not trusted.
    pub touches_frame_edge: bool,
    /// The blob reaches the scanned window's edge (inside the frame).
    pub touches_window_edge: bool,
}

impl BlobStats {
    /// Diameter of the disc of the same area, px.
    pub fn equivalent_diameter_px(&self) -> f64 {
        equivalent_diameter_px(self.area_px)
    }

    /// Standard deviation of the centroid along its worst direction, px.
    pub fn sigma_px(&self) -> f64 {
        let m = self.cov;
        let tr = m[(0, 0)] + m[(1, 1)];
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        (tr / 2.0 + disc).max(0.0).sqrt()
    }
}

/// Diameter of the disc of `area_px` pixels, px.
fn equivalent_diameter_px(area_px: u32) -> f64 {
    2.0 * (area_px as f64 / std::f64::consts::PI).sqrt()
}

/// A blob whose bounding box is more than this many times the largest blob area is a streak
/// or a frame edge (a disc fills π/4 of its box): it is not measured, which also bounds the
/// measurement's work and memory by the box.
pub const MAX_BOX_FILL_RATIO: u64 = 8;

/// A horizontal run of pixels of one row: columns `u0..u1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Run {
    pub v: u32,
    pub u0: u32,
    pub u1: u32,
}

/// The threshold grey level: pixels strictly above it are blob pixels.
pub fn threshold_level<T: Sample>(threshold: &Threshold, background: &Background) -> u32 {
    match *threshold {
        Threshold::Fixed(t) => t,
        Threshold::Auto {
            k_sigma,
            min_contrast_fraction,
        } => {
            let above =
                (k_sigma * background.noise_sigma).max(min_contrast_fraction * T::MAX as f64);
            (background.level + above).floor().clamp(0.0, T::MAX as f64) as u32
        }
    }
}

/// Chunk of samples checked at once by the dark pre-scan: most chunks of a frame are dark, and
/// one max over 32 samples is far cheaper than 32 branches.
const PRESCAN_CHUNK: usize = 32;

/// Runs of samples above `level` in `window`, row by row, columns increasing.
pub(crate) fn threshold_runs<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
    level: u32,
) -> Vec<Run> {
    let mut runs = Vec::new();
    let (u_min, u_max) = (window.u_min_px as usize, window.u_max_px as usize);
    for v in window.v_min_px..window.v_max_px {
        let row = &frame.row(v)[u_min..u_max];
        let mut base = 0;
        let mut open: Option<usize> = None;
        for chunk in row.chunks(PRESCAN_CHUNK) {
            let max = chunk.iter().fold(0u32, |m, s| m.max(s.value()));
            if max <= level && open.is_none() {
                base += chunk.len();
                continue;
            }
            for (i, s) in chunk.iter().enumerate() {
                let on = s.value() > level;
                match (on, open) {
                    (true, None) => open = Some(base + i),
                    (false, Some(start)) => {
                        runs.push(Run {
                            v,
                            u0: (u_min + start) as u32,
                            u1: (u_min + base + i) as u32,
                        });
                        open = None;
                    }
                    _ => {}
                }
            }
            base += chunk.len();
        }
        if let Some(start) = open {
            runs.push(Run {
                v,
                u0: (u_min + start) as u32,
                u1: u_max as u32,
            });
        }
    }
    runs
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Group runs (sorted by row, then column) into 8-connected components.
pub(crate) fn components(runs: &[Run]) -> Vec<Vec<Run>> {
    let n = runs.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let (mut prev_start, mut prev_end) = (0usize, 0usize);
    let mut i = 0;
    while i < n {
        let v = runs[i].v;
        let cur_start = i;
        while i < n && runs[i].v == v {
            i += 1;
        }
        let cur_end = i;
        if prev_end > prev_start && runs[prev_start].v + 1 == v {
            let mut k0 = prev_start;
            for j in cur_start..cur_end {
                let cur = runs[j];
                while k0 < prev_end && runs[k0].u1 < cur.u0 {
                    k0 += 1;
                }
                let mut k = k0;
                while k < prev_end && runs[k].u0 <= cur.u1 {
                    let (a, b) = (find(&mut parent, k as u32), find(&mut parent, j as u32));
                    if a != b {
                        parent[a.max(b) as usize] = a.min(b);
                    }
                    k += 1;
                }
            }
        }
        prev_start = cur_start;
        prev_end = cur_end;
    }
    let mut index_of_root = vec![u32::MAX; n];
    let mut out: Vec<Vec<Run>> = Vec::new();
    for (j, run) in runs.iter().enumerate() {
        let r = find(&mut parent, j as u32) as usize;
        if index_of_root[r] == u32::MAX {
            index_of_root[r] = out.len() as u32;
            out.push(Vec::new());
        }
        out[index_of_root[r] as usize].push(*run);
    }
    out
}

/// Measure the components whose area is within the configured bounds, each knowing the
/// centres of its neighbours (components of at least the minimum area whose boxes come within
/// the centroid margin of its own).
pub(crate) fn measure_components<T: Sample>(
    frame: &FrameView<'_, T>,
    comps: &[Vec<Run>],
    ctx: &MeasureContext<'_>,
    config: &BlobConfig,
) -> Vec<BlobStats> {
    let boxes: Vec<(u32, [u32; 4], Point2<f64>)> = comps
        .iter()
        .filter_map(|c| {
            let (e, area) = extent(c)?;
            let b = [e.u_min_px, e.v_min_px, e.u_max_px, e.v_max_px];
            let centre = Point2::new(
                (b[0] + b[2]) as f64 / 2.0 - 0.5,
                (b[1] + b[3]) as f64 / 2.0 - 0.5,
            );
            Some((area, b, centre))
        })
        .collect();
    let reach = 2 * CENTROID_MARGIN_PX + 2;
    let mut out = Vec::new();
    for (i, c) in comps.iter().enumerate() {
        let (area, b, _) = boxes[i];
        let box_area = (b[2] - b[0]) as u64 * (b[3] - b[1]) as u64;
        if area < config.min_area_px
            || area > config.max_area_px
            || box_area > MAX_BOX_FILL_RATIO * config.max_area_px as u64
        {
            continue;
        }
        let others: Vec<Point2<f64>> = boxes
            .iter()
            .enumerate()
            .filter(|&(j, (a, o, _))| {
                j != i
                    && *a >= config.min_area_px
                    && o[0] < b[2] + reach
                    && b[0] < o[2] + reach
                    && o[1] < b[3] + reach
                    && b[1] < o[3] + reach
            })
            .map(|(_, (_, _, centre))| *centre)
            .collect();
        if let Some(stats) = measure(frame, c, ctx, config, &others) {
            out.push(stats);
        }
    }
    out
}

/// Every bright blob of `window` (clipped to the frame; `None` = the whole frame), with its
/// centroid, covariance, ellipse and shape figures. Blobs are the 8-connected components of
/// the pixels above the threshold ([`BlobConfig::threshold`], from the window's background
/// and noise), kept when their area is within the configured bounds. Order: by first row, then
/// column.
pub fn extract_blobs<T: Sample>(
    frame: &FrameView<'_, T>,
    window: Option<&PixelWindow>,
    config: &BlobConfig,
) -> Vec<BlobStats> {
    let full = frame.full_window();
    let Some(w) = frame.clip(window.unwrap_or(&full)) else {
        return Vec::new();
    };
    let background = estimate_background(frame, &w);
    extract_blobs_with(frame, &w, config, background)
}

/// [`extract_blobs`] with a known background (one estimate shared by several windows).
pub fn extract_blobs_with<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
    config: &BlobConfig,
    background: Background,
) -> Vec<BlobStats> {
    let Some(w) = frame.clip(window) else {
        return Vec::new();
    };
    let level = threshold_level::<T>(&config.threshold, &background);
    let runs = threshold_runs(frame, &w, level);
    let ctx = MeasureContext {
        window: &w,
        background,
        level,
    };
    let comps = components(&runs);
    let mut out = measure_components(frame, &comps, &ctx, config);
    // A component too large to be a disc (a lit window, a lamp's glare) may hold discs in
    // front of it: they stand out above it at half the component's height.
    for c in &comps {
        let Some((bbox, area)) = extent(c) else {
            continue;
        };
        if area <= config.max_area_px {
            continue;
        }
        let peak = c
            .iter()
            .flat_map(|r| &frame.row(r.v)[r.u0 as usize..r.u1 as usize])
            .fold(0, |m, s| m.max(s.value()));
        let half = half_height_level::<T>(background.level, peak as f64);
        if half <= level {
            continue;
        }
        let inner = MeasureContext {
            window: &w,
            background,
            level: half,
        };
        let parts = components(&threshold_runs(frame, &bbox, half));
        out.extend(measure_components(frame, &parts, &inner, config));
    }
    out
}

fn area_of(runs: &[Run]) -> u32 {
    runs.iter().map(|r| r.u1 - r.u0).sum()
}

/// The bounding box (half-open) of a component's runs and its area, px; `None` for no runs.
fn extent(runs: &[Run]) -> Option<(PixelWindow, u32)> {
    let first = runs.first()?;
    let mut b = PixelWindow {
        u_min_px: first.u0,
        v_min_px: first.v,
        u_max_px: first.u1,
        v_max_px: first.v + 1,
    };
    for r in runs {
        b.u_min_px = b.u_min_px.min(r.u0);
        b.u_max_px = b.u_max_px.max(r.u1);
        b.v_min_px = b.v_min_px.min(r.v);
        b.v_max_px = b.v_max_px.max(r.v + 1);
    }
    Some((b, area_of(runs)))
}

/// The grey level [`SPLIT_LEVEL_FRACTION`] of the way from `background` to `peak`.
fn half_height_level<T: Sample>(background: f64, peak: f64) -> u32 {
    let level = background + SPLIT_LEVEL_FRACTION * (peak - background);
    level.floor().clamp(0.0, T::MAX as f64) as u32
}

/// Fraction of the way from a blob's local background to its peak at which a blob that is not
/// a disc is thresholded again to split it: two blurred discs closer than their blur merge at
/// the low global threshold but are separate at half their height.
pub const SPLIT_LEVEL_FRACTION: f64 = 0.5;

/// Threshold `blob`'s box again at [`SPLIT_LEVEL_FRACTION`] of its height and measure the parts
/// (each knowing its neighbours, edges judged against `window`): several discs merged by blur,
/// or one disc cut off the bright patch it stands on. Empty if that gives the blob back or
/// fewer than `min_parts` pieces (before they are measured).
pub fn split_blob<T: Sample>(
    frame: &FrameView<'_, T>,
    blob: &BlobStats,
    window: &PixelWindow,
    background: Background,
    config: &BlobConfig,
    min_parts: usize,
) -> Vec<BlobStats> {
    let level = half_height_level::<T>(blob.background, blob.peak);
    let runs = threshold_runs(frame, &blob.bbox, level);
    let comps = components(&runs);
    // Fewer parts than asked for, or one part that is the whole blob again: nothing to split.
    // One smaller part: a disc standing on a bright patch, cut off the patch.
    if comps.len() < min_parts.max(1) || (comps.len() == 1 && area_of(&comps[0]) >= blob.area_px) {
        return Vec::new();
    }
    let ctx = MeasureContext {
        window,
        background,
        level,
    };
    // Cut at half height, a small disc split from its neighbour keeps fewer pixels than the
    // smallest blob of the full threshold.
    let parts = BlobConfig {
        min_area_px: (config.min_area_px / 2).max(1),
        ..*config
    };
    measure_components(frame, &comps, &ctx, &parts)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn frame_with(w: u32, h: u32, on: &[(u32, u32, u8)]) -> Vec<u8> {
        let mut d = vec![10u8; (w * h) as usize];
        for &(u, v, s) in on {
            d[(v * w + u) as usize] = s;
        }
        d
    }

    #[test]
    fn runs_join_diagonally_into_one_component() {
        // An X of five pixels: 8-connected, one blob; and a separate pixel far away.
        let px = [
            (5, 5, 200),
            (6, 6, 200),
            (7, 7, 200),
            (7, 5, 200),
            (5, 7, 200),
            (20, 3, 200),
        ];
        let d = frame_with(40, 12, &px);
        let f = FrameView::new(40, 12, &d).unwrap();
        let runs = threshold_runs(&f, &f.full_window(), 100);
        let comps = components(&runs);
        assert_eq!(comps.len(), 2);
        let sizes: Vec<u32> = comps
            .iter()
            .map(|c| c.iter().map(|r| r.u1 - r.u0).sum())
            .collect();
        assert!(sizes.contains(&5) && sizes.contains(&1), "{sizes:?}");
    }

    #[test]
    fn a_long_thin_streak_is_not_measured() {
        // A 1 px diagonal of 900 px: within the area bound, but its box is 900×900.
        let px: Vec<_> = (0..900).map(|i| (i, i, 250)).collect();
        let d = frame_with(900, 900, &px);
        let f = FrameView::new(900, 900, &d).unwrap();
        assert!(extract_blobs(&f, None, &BlobConfig::default()).is_empty());
    }

    #[test]
    fn u_shape_merges_two_branches() {
        let mut px = vec![];
        for v in 2..8 {
            px.push((3, v, 200));
            px.push((8, v, 200));
        }
        for u in 3..=8 {
            px.push((u, 8, 200));
        }
        let d = frame_with(12, 10, &px);
        let f = FrameView::new(12, 10, &d).unwrap();
        let comps = components(&threshold_runs(&f, &f.full_window(), 100));
        assert_eq!(comps.len(), 1);
    }

    #[test]
    fn prescan_finds_runs_across_chunk_boundaries_and_row_ends() {
        let w = 100;
        let px: Vec<_> = (28..40)
            .map(|u| (u, 1, 255))
            .chain([(99, 2, 255)])
            .collect();
        let d = frame_with(w, 4, &px);
        let f = FrameView::new(w, 4, &d).unwrap();
        let runs = threshold_runs(&f, &f.full_window(), 100);
        assert_eq!(
            runs,
            vec![
                Run {
                    v: 1,
                    u0: 28,
                    u1: 40
                },
                Run {
                    v: 2,
                    u0: 99,
                    u1: 100
                }
            ]
        );
    }

    #[test]
    fn background_and_noise_of_a_gradient_are_its_median_and_not_its_slope() {
        // A horizontal ramp 0..199 with no noise: the noise estimate stays at the floor's
        // order (differences are all 1), not the ramp's spread.
        let (w, h) = (200u32, 50u32);
        let d: Vec<u8> = (0..w * h).map(|i| (i % w) as u8).collect();
        let f = FrameView::new(w, h, &d).unwrap();
        let b = estimate_background(&f, &f.full_window());
        assert!((b.level - 100.0).abs() < 3.0, "{b:?}");
        assert!(b.noise_sigma < 1.5, "{b:?}");
    }

    /// A round blob of `level` centred on (cu, cv), radius 2.5 px, over `background(u, v)`.
    fn disc_over(
        w: u32,
        h: u32,
        cu: f64,
        cv: f64,
        level: f64,
        bg: impl Fn(f64, f64) -> f64,
    ) -> Vec<u8> {
        let mut d = vec![0u8; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                let (x, y) = (u as f64, v as f64);
                let r = ((x - cu).powi(2) + (y - cv).powi(2)).sqrt();
                let on = if r <= 2.5 { level } else { 0.0 };
                d[(v * w + u) as usize] = (bg(x, y) + on).round().clamp(0.0, 255.0) as u8;
            }
        }
        d
    }

    #[test]
    fn a_background_gradient_under_a_disc_does_not_pull_its_centroid() {
        // 1.5 grey levels per pixel uphill to the right, as at a lit patch's edge: a flat
        // background would leave a ramp under the disc and pull the centroid ≈ 0.1 px right.
        let d = disc_over(40, 40, 20.0, 20.0, 150.0, |u, _| 20.0 + 1.5 * u);
        let f = FrameView::new(40, 40, &d).unwrap();
        let cfg = BlobConfig {
            threshold: Threshold::Fixed(110),
            ..BlobConfig::default()
        };
        let blobs = extract_blobs(&f, None, &cfg);
        assert_eq!(blobs.len(), 1);
        let e = blobs[0].centroid - Point2::new(20.0, 20.0);
        assert!(e.norm() < 0.01, "centroid off by {e:?}");
    }

    #[test]
    fn shot_noise_makes_a_bright_disc_less_certain_than_uniform_noise() {
        let d = disc_over(40, 40, 20.0, 20.0, 200.0, |_, _| 12.0);
        let f = FrameView::new(40, 40, &d).unwrap();
        let at = |gain: f64| {
            let cfg = BlobConfig {
                shot_noise_gain: gain,
                ..BlobConfig::default()
            };
            extract_blobs(&f, None, &cfg)[0].cov
        };
        let (uniform, shot) = (at(0.0), at(0.25));
        // The disc's 200 grey levels add 0.25 · 200 = 50 grey levels² to each lit pixel.
        assert!(shot[(0, 0)] > 2.0 * uniform[(0, 0)], "{shot} vs {uniform}");
    }

    #[test]
    fn discs_in_front_of_a_large_bright_patch_are_found_above_it() {
        // A lit window 60 × 60 px at 70 grey levels (larger than the largest blob kept) with
        // two saturated discs on it.
        let mut d = vec![10u8; 100 * 100];
        for v in 20..80 {
            for u in 20..80 {
                d[v * 100 + u] = 70;
            }
        }
        for (cu, cv) in [(40.0f64, 50.0f64), (60.0, 50.0)] {
            for v in 0..100 {
                for u in 0..100 {
                    if ((u as f64 - cu).powi(2) + (v as f64 - cv).powi(2)).sqrt() <= 3.0 {
                        d[v * 100 + u] = 255;
                    }
                }
            }
        }
        let f = FrameView::new(100, 100, &d).unwrap();
        let cfg = BlobConfig {
            threshold: Threshold::Fixed(30),
            max_area_px: 2000,
            ..BlobConfig::default()
        };
        let mut found: Vec<Point2<f64>> = extract_blobs(&f, None, &cfg)
            .iter()
            .map(|b| b.centroid)
            .collect();
        found.sort_by(|a, b| a.x.total_cmp(&b.x));
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(
            (found[0] - Point2::new(40.0, 50.0)).norm() < 0.05,
            "{found:?}"
        );
        assert!(
            (found[1] - Point2::new(60.0, 50.0)).norm() < 0.05,
            "{found:?}"
        );
    }

    #[test]
    fn symmetric_blob_centroid_is_its_centre_and_covariance_scales_with_noise() {
        // A plus-shaped blob centred on (10, 7).
        let px = [
            (10, 7, 250),
            (9, 7, 150),
            (11, 7, 150),
            (10, 6, 150),
            (10, 8, 150),
        ];
        let d = frame_with(30, 20, &px);
        let f = FrameView::new(30, 20, &d).unwrap();
        let cfg = BlobConfig {
            threshold: Threshold::Fixed(100),
            min_area_px: 1,
            max_area_px: 100,
            shot_noise_gain: 0.0,
            saturation: None,
        };
        let blobs = extract_blobs(&f, None, &cfg);
        assert_eq!(blobs.len(), 1);
        let b = &blobs[0];
        assert!((b.centroid - Point2::new(10.0, 7.0)).norm() < 1e-12);
        assert_eq!(b.bbox_centre, Point2::new(10.0, 7.0));
        assert_eq!(b.area_px, 5);
        assert_eq!(b.background, 10.0);
        assert!(b.cov[(0, 0)] > 0.0 && (b.cov[(0, 0)] - b.cov[(1, 1)]).abs() < 1e-15);
        // σ = floor (noise-free frame); doubling σ would quadruple the covariance. The flat
        // background (no slope) centred on the blob adds nothing; the phase error of a 5 px,
        // unclipped blob does.
        let locking = pixel_locking_sigma_px(b.equivalent_diameter_px(), false);
        let expect = centroid_covariance(
            // The 3×3 box grown by the 2 px margin: offsets −3..=3.
            &(-3..=3)
                .flat_map(|dv| (-3..=3).map(move |du| (du as f64, dv as f64)))
                .collect::<Vec<_>>(),
            b.flux,
            b.noise_sigma,
        ) + Matrix2::identity() * locking * locking;
        assert!(
            (b.cov - expect).norm() < 1e-12 * expect.norm(),
            "{} vs {expect}",
            b.cov
        );
    }
}
