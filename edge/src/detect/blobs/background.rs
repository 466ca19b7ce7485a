//! The background level and noise of a window, from a sparse grid of samples: the median
//! grey level, and the noise from the MAD of horizontal neighbours' differences.

use schemas::messages::PixelWindow;

use crate::detect::frame::{FrameView, Sample};

/// Floor on the noise estimate, grey levels: the quantisation noise of one grey level, 1/√12.
/// Without it a noiseless frame would give σ = 0 and zero covariances.
pub const NOISE_FLOOR: f64 = 0.288_675_134_594_812_9;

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

impl Background {
    /// The background at `level` within this one's window: this noise, with the shot noise
    /// of the light above this level added (variance `shot_noise_gain` per grey level). A lit
    /// patch is noisier than the dark window whose noise was measured.
    pub fn lit_to(&self, level: f64, shot_noise_gain: f64) -> Background {
        let lit = (level - self.level).max(0.0);
        Background {
            level,
            noise_sigma: (self.noise_sigma.powi(2) + shot_noise_gain.max(0.0) * lit).sqrt(),
        }
    }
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

/// Side of the square tiles a large window's background is followed over, px: a ramp of 40
/// grey levels across a 768-px frame moves 3–4 levels a tile, a vignetted corner up to ~9.
pub const TILE_PX: u32 = 64;
/// Every this many pixels along and across a tile is sampled for its median: 16 a tile, a
/// median good to a third of the noise σ (1.25 σ/√16).
const TILE_STEP_PX: u32 = 16;

/// The background level of each [`TILE_PX`] tile of `window` from its corner, row by row (the
/// last row and column may be cut short), and the grid's columns: the median of a sparse grid of
/// its samples. A tile a lit patch fills more than half of takes the patch's level.
pub(crate) fn tile_levels<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
) -> (Vec<f64>, usize) {
    let Some(w) = frame.clip(window) else {
        return (Vec::new(), 0);
    };
    let cols = (w.u_max_px - w.u_min_px).div_ceil(TILE_PX) as usize;
    let rows = (w.v_max_px - w.v_min_px).div_ceil(TILE_PX) as usize;
    let mut out = Vec::with_capacity(cols * rows);
    let mut samples: Vec<u32> = Vec::with_capacity(((TILE_PX / TILE_STEP_PX) as usize).pow(2));
    for r in 0..rows as u32 {
        let v0 = w.v_min_px + r * TILE_PX;
        let v1 = (v0 + TILE_PX).min(w.v_max_px);
        for c in 0..cols as u32 {
            let u0 = w.u_min_px + c * TILE_PX;
            let u1 = (u0 + TILE_PX).min(w.u_max_px);
            samples.clear();
            // Sample points in the middle of each step's square, or the tile's first pixel.
            let mut v = (v0 + TILE_STEP_PX / 2).min(v1 - 1);
            while v < v1 {
                let row = frame.row(v);
                let mut u = (u0 + TILE_STEP_PX / 2).min(u1 - 1);
                while u < u1 {
                    samples.push(row[u as usize].value());
                    u += TILE_STEP_PX;
                }
                v += TILE_STEP_PX;
            }
            let mid = samples.len() / 2;
            let (_, m, _) = samples.select_nth_unstable(mid);
            out.push(f64::from(*m));
        }
    }
    (out, cols)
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
pub(super) fn histogram_median(values: &[i64]) -> Option<i64> {
    if values.is_empty() {
        return None;
    }
    Some(median_of_counts(&histogram(values), values.len()).0)
}

/// The value of rank n/2 of the `n` values counted in `h`, and how many lie below it.
pub(super) fn median_of_counts(h: &[u32; 256], n: usize) -> (i64, u32) {
    let rank = (n / 2) as u32;
    let mut seen = 0;
    for (v, &c) in h.iter().enumerate() {
        if seen + c > rank {
            return (v as i64, seen);
        }
        seen += c;
    }
    (255, seen)
}

/// [`median_f`] by counting, for 8-bit values.
fn histogram_median_f(values: &[i64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let h = histogram(values);
    let (m, below) = median_of_counts(&h, values.len());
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

pub(super) fn median(values: &mut [i64]) -> Option<i64> {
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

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
}
