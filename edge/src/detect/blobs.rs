//! Bright blobs: the machinery both beacon detection (paper §3.2–3.4) and calibration-target
//! dot detection use. [`extract_blobs`] gives every bright blob of a window with its
//! intensity-weighted, background-subtracted centroid and 2×2 covariance. Coordinates are raw
//! pixels (u, v), OpenCV's convention (pixel centres at integers); intensities are the frame's
//! native grey levels (8- or 16-bit), never rescaled.
//!
//! The code, by subject: `background` (background level and noise of a window), `components`
//! (thresholding into bit masks, connected components on row runs), `measure` (one
//! blob's centroid, covariance, ellipse and shape figures), `split` (thresholding a blob again
//! at half its height to part merged discs); this module holds the configuration and results
//! and runs the steps in order.

use nalgebra::{Matrix2, Point2};
use schemas::messages::PixelWindow;

use super::ellipse::Ellipse;
use super::frame::{FrameView, Sample};

mod background;
mod components;
mod measure;
mod split;

use background::tile_levels;
pub use background::{Background, NOISE_FLOOR, TILE_PX, estimate_background};
use background::{median, median_of_counts};
pub use components::threshold_level;
pub(crate) use components::{Levels, Run, components, threshold_runs, threshold_runs_by};
use components::{area_of, extent};
pub(crate) use measure::MeasureContext;
use measure::measure;
pub use measure::{
    PIXEL_LOCKING_CLIPPED_PX2, PIXEL_LOCKING_PX2, centroid_covariance, pixel_locking_sigma_px,
};
use split::half_height_level;
pub use split::{SPLIT_LEVEL_FRACTION, split_blob};

/// Pixels kept around a blob's thresholded extent when its centroid is computed, px: the blur
/// tails of a disc (σ ≤ 1.5 px in the lighting tests) below the threshold carry part of its
/// light, and leaving them out biases the centroid towards the blob's pixel grid.
pub const CENTROID_MARGIN_PX: u32 = 2;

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

/// A disc 3 px across has ~7 pixels above a low threshold, but a far disc seen at a grazing
/// angle (under 1.5 px across its narrowest) may have only 2; one pixel alone is a hot pixel or
/// noise. On the real-light test set (BENCHMARKS.md, "In real light") robots with such discs
/// are found 93 % of the time keeping blobs of 2 pixels, 76 % keeping 4; keeping single pixels
/// finds 94 % but takes the benchmark frame 1.5 times as long (its spots' fringes).
pub const DEFAULT_MIN_AREA_PX: u32 = 2;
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
pub(crate) fn equivalent_diameter_px(area_px: u32) -> f64 {
    2.0 * (area_px as f64 / std::f64::consts::PI).sqrt()
}

/// A blob whose bounding box is more than this many times the largest blob area is a streak
/// or a frame edge (a disc fills π/4 of its box): it is not measured, which also bounds the
/// measurement's work and memory by the box.
pub const MAX_BOX_FILL_RATIO: u64 = 8;

/// Measure the components whose area is within the configured bounds, each knowing the
/// centres of its neighbours (components of at least the minimum area whose boxes come within
/// the centroid margin of its own).
pub(crate) fn measure_components<T: Sample>(
    frame: &FrameView<'_, T>,
    comps: &[Vec<Run>],
    ctx: &MeasureContext<'_>,
    config: &BlobConfig,
) -> Vec<BlobStats> {
    measure_components_on(frame, comps, |_| *ctx, config)
}

/// [`measure_components`], each component on the context `ctx_of` gives it (its tile's
/// threshold and background).
fn measure_components_on<'w, T: Sample>(
    frame: &FrameView<'_, T>,
    comps: &[Vec<Run>],
    ctx_of: impl Fn(&[Run]) -> MeasureContext<'w>,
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
    let mut others: Vec<Point2<f64>> = Vec::new();
    let mut scratch = measure::Scratch::default();
    for (i, c) in comps.iter().enumerate() {
        let (area, b, _) = boxes[i];
        let box_area = (b[2] - b[0]) as u64 * (b[3] - b[1]) as u64;
        if area < config.min_area_px
            || area > config.max_area_px
            || box_area > MAX_BOX_FILL_RATIO * config.max_area_px as u64
        {
            continue;
        }
        others.clear();
        others.extend(
            boxes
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
                .map(|(_, (_, _, centre))| *centre),
        );
        if let Some(stats) = measure(frame, c, &ctx_of(c), config, &others, &mut scratch) {
            out.push(stats);
        }
    }
    out
}

/// The threshold over `window`: one level on `background` for a window of fewer than three
/// [`TILE_PX`] tiles either way (a window of interest), else each tile's own on its median, so
/// that a ramp or a vignetted sensor does not lift the background of one side above the
/// threshold of the other. The noise is the window's (measured on neighbours' differences, a
/// smooth background does not count in it), and on a tile brighter than the window the shot
/// noise of its extra light (`shot_noise_gain`).
fn local_levels<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
    threshold: &Threshold,
    background: &Background,
    shot_noise_gain: f64,
) -> Levels {
    let big = window.u_max_px - window.u_min_px >= 3 * TILE_PX
        && window.v_max_px - window.v_min_px >= 3 * TILE_PX;
    if !big || matches!(threshold, Threshold::Fixed(_)) {
        let level = threshold_level::<T>(threshold, background);
        return Levels::uniform(window, level, background.level);
    }
    let (backgrounds, cols) = tile_levels(frame, window);
    Levels::tiled::<T>(
        window,
        TILE_PX,
        backgrounds,
        cols,
        threshold,
        background,
        shot_noise_gain,
    )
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
    extract_blobs_and_specks(frame, window, config, background, None)
}

/// A component smaller than the smallest blob kept: one pixel above the threshold, not
/// measured. A far disc whose light falls mostly on one pixel shows as one; see
/// [`crate::detect::faint`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Speck {
    pub u: u32,
    pub v: u32,
    /// The background level and noise of its tile.
    pub background: Background,
}

/// A speck's surroundings are the samples this far from it (Chebyshev), px: past the blur of a
/// far disc whose light falls mostly on one pixel.
const SPECK_RING_PX: u32 = 3;

/// A speck is looked around only if it stands this many noise deviations above its
/// surroundings: the second look's own threshold ([`crate::detect::faint`]).
const SPECK_K_SIGMA: f64 = 4.0;

/// The median of the square ring of samples [`SPECK_RING_PX`] from (u, v) inside the frame;
/// `None` when fewer than half of the ring is inside.
fn speck_ring_median<T: Sample>(frame: &FrameView<'_, T>, u: u32, v: u32) -> Option<f64> {
    let r = SPECK_RING_PX as i64;
    let (fw, fh) = (frame.width() as i64, frame.height() as i64);
    let mut ring: Vec<i64> = Vec::with_capacity(8 * SPECK_RING_PX as usize);
    for dv in -r..=r {
        for du in -r..=r {
            if du.abs() != r && dv.abs() != r {
                continue;
            }
            let (x, y) = (u as i64 + du, v as i64 + dv);
            if x >= 0 && y >= 0 && x < fw && y < fh {
                ring.push(i64::from(frame.at(x as u32, y as u32)));
            }
        }
    }
    if ring.len() < 4 * SPECK_RING_PX as usize {
        return None;
    }
    median(&mut ring).map(|m| m as f64)
}

/// [`extract_blobs_with`], and into `specks` (if given) the components below the smallest
/// area kept.
pub(crate) fn extract_blobs_and_specks<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
    config: &BlobConfig,
    background: Background,
    specks: Option<&mut Vec<Speck>>,
) -> Vec<BlobStats> {
    let Some(w) = frame.clip(window) else {
        return Vec::new();
    };
    let levels = local_levels::<T>(
        frame,
        &w,
        &config.threshold,
        &background,
        config.shot_noise_gain,
    );
    let runs = threshold_runs_by(frame, &w, &levels);
    let comps = components(&runs);
    // Each component measured on the level of the tile its first run starts in.
    let local = |c: &[Run]| -> MeasureContext<'_> {
        let (u, v) = c.first().map_or((w.u_min_px, w.v_min_px), |r| (r.u0, r.v));
        MeasureContext {
            window: &w,
            background: Background {
                level: levels.background_at(u, v),
                noise_sigma: background.noise_sigma,
            },
            level: levels.at(u, v),
            window_background: Some(background),
        }
    };
    let background_of_window = background;
    if let Some(specks) = specks {
        // A component of fewer pixels than the smallest blob has fewer runs too.
        let small = |c: &&Vec<Run>| {
            c.len() < config.min_area_px as usize
                && c.iter().map(|r| r.u1 - r.u0).sum::<u32>() < config.min_area_px
        };
        for c in comps.iter().filter(small) {
            let Some(first) = c.first() else {
                continue;
            };
            let (u, v) = (first.u0, first.v);
            // A speck stands out of its own surroundings by the second look's margin (on the
            // glow of a lit window the tile's threshold lets noise through, and a second look
            // there finds only the glow's noise).
            let background = local(c).background;
            if let Some(ring) = speck_ring_median(frame, u, v)
                && matches!(config.threshold, Threshold::Auto { .. })
            {
                let sigma = background_of_window
                    .lit_to(ring, config.shot_noise_gain)
                    .noise_sigma;
                if f64::from(frame.at(u, v)) <= ring + SPECK_K_SIGMA * sigma {
                    continue;
                }
            }
            specks.push(Speck { u, v, background });
        }
    }
    let mut out = measure_components_on(frame, &comps, local, config);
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
        let outer = local(c);
        let half = half_height_level::<T>(outer.background.level, peak as f64);
        if half <= outer.level {
            continue;
        }
        let inner = MeasureContext {
            level: half,
            ..outer
        };
        let parts = components(&threshold_runs(frame, &bbox, half));
        out.extend(measure_components(frame, &parts, &inner, config));
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    pub(super) fn frame_with(w: u32, h: u32, on: &[(u32, u32, u8)]) -> Vec<u8> {
        let mut d = vec![10u8; (w * h) as usize];
        for &(u, v, s) in on {
            d[(v * w + u) as usize] = s;
        }
        d
    }

    #[test]
    fn a_ramp_across_the_frame_leaves_only_the_disc() {
        // 40 grey levels from left to right over noise σ 2 (a fixed xorshift sequence, the sum
        // of four uniforms), and one disc 60 levels above the ramp's bright end.
        let (w, h) = (768u32, 576u32);
        let mut state: u64 = 0x2545_f491_4f6c_dd1d;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut d = vec![0u8; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                let noise = 2.0 * 3f64.sqrt() * ((0..4).map(|_| uniform()).sum::<f64>() - 2.0);
                let ramp = 20.0 + 40.0 * u as f64 / w as f64;
                let disc = if (u as f64 - 700.0).hypot(v as f64 - 300.0) < 3.0 {
                    120.0
                } else {
                    0.0
                };
                d[(v * w + u) as usize] = (ramp + disc + noise).round().clamp(0.0, 255.0) as u8;
            }
        }
        let f = FrameView::new(w, h, &d).unwrap();
        let blobs = extract_blobs(&f, None, &BlobConfig::default());
        assert_eq!(
            blobs.len(),
            1,
            "{:?}",
            blobs.iter().map(|b| b.centroid).collect::<Vec<_>>()
        );
        assert!((blobs[0].centroid - Point2::new(700.0, 300.0)).norm() < 0.2);
        // With one threshold for the frame the bright side's noise crosses it.
        let (backgrounds, _) = tile_levels(&f, &f.full_window());
        let spread = backgrounds.iter().cloned().fold(f64::NAN, f64::max)
            - backgrounds.iter().cloned().fold(f64::NAN, f64::min);
        assert!(spread > 30.0, "the tiles follow the ramp: {spread}");
    }

    #[test]
    fn a_long_thin_streak_is_not_measured_but_a_short_one_is() {
        // A 1 px diagonal of 900 px: within the area bound, but its box is 900×900, far over
        // MAX_BOX_FILL_RATIO times the largest area.
        let streak = |len: u32| -> Vec<BlobStats> {
            let px: Vec<_> = (0..len).map(|i| (i + 10, i + 10, 250)).collect();
            let d = frame_with(900, 900, &px);
            let f = FrameView::new(900, 900, &d).unwrap();
            extract_blobs(&f, None, &BlobConfig::default())
        };
        let long = streak(900 - 20);
        assert!(long.is_empty(), "{long:?}");
        // The same streak 60 px long: its box (3600 px²) is within the bound, so it is one
        // blob of its 60 pixels, centred on its middle.
        let short = streak(60);
        assert_eq!(short.len(), 1, "{short:?}");
        assert_eq!(short[0].area_px, 60);
        let middle = Point2::new(10.0 + 29.5, 10.0 + 29.5);
        assert!(
            (short[0].centroid - middle).norm() < 0.5,
            "{:?}",
            short[0].centroid
        );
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
