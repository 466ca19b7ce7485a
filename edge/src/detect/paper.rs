//! The paper's segmentation (§3.2): Prewitt 3×3 edge magnitude over the window of interest,
//! an Otsu threshold computed on the window's histogram of that magnitude, and connected
//! components of the edge pixels (each disc becomes a ring of edge pixels, filled for its
//! contour).
//!
//! Pixels (u, v) as everywhere in [`super`]; magnitudes in grey levels (|Gu| + |Gv| of the
//! Prewitt masks, each normalised by 1/3 so that a unit step gives 1).

use schemas::messages::PixelWindow;

use super::blobs::{self, Background, BlobConfig, BlobStats, MeasureContext, Run};
use super::frame::{FrameView, Sample};

/// Bins of the magnitude histogram Otsu's method runs on.
pub const OTSU_BINS: usize = 256;

/// Prewitt edge magnitude |Gu| + |Gv| (each mask scaled by 1/3) over `window`, row-major,
/// window-sized. The window's one-pixel border, where the 3×3 mask does not fit in the frame,
/// is 0.
pub fn prewitt_magnitude<T: Sample>(frame: &FrameView<'_, T>, window: &PixelWindow) -> Vec<f32> {
    let (ww, wh) = (
        (window.u_max_px - window.u_min_px) as usize,
        (window.v_max_px - window.v_min_px) as usize,
    );
    let mut out = vec![0f32; ww * wh];
    let (fw, fh) = (frame.width(), frame.height());
    for y in 0..wh {
        let v = window.v_min_px + y as u32;
        if v == 0 || v + 1 >= fh {
            continue;
        }
        let (r0, r1, r2) = (frame.row(v - 1), frame.row(v), frame.row(v + 1));
        for x in 0..ww {
            let u = (window.u_min_px as usize) + x;
            if u == 0 || u + 1 >= fw as usize {
                continue;
            }
            let p = |r: &[T], i: usize| r[i].value() as i32;
            let gu = (p(r0, u + 1) + p(r1, u + 1) + p(r2, u + 1))
                - (p(r0, u - 1) + p(r1, u - 1) + p(r2, u - 1));
            let gv =
                (p(r2, u - 1) + p(r2, u) + p(r2, u + 1)) - (p(r0, u - 1) + p(r0, u) + p(r0, u + 1));
            out[y * ww + x] = (gu.abs() + gv.abs()) as f32 / 3.0;
        }
    }
    out
}

/// Otsu's threshold of `values`: the level maximising the between-class variance of a
/// [`OTSU_BINS`]-bin histogram over [0, max]. Returns a value in the data's units; `None` if
/// all values are equal.
pub fn otsu_threshold(values: &[f32]) -> Option<f32> {
    let max = values.iter().fold(0f32, |m, &v| m.max(v));
    if max <= 0.0 || !max.is_finite() {
        return None;
    }
    let scale = (OTSU_BINS as f32 - 1.0) / max;
    let mut hist = [0u64; OTSU_BINS];
    for &v in values {
        let b = ((v.max(0.0) * scale) as usize).min(OTSU_BINS - 1);
        hist[b] += 1;
    }
    let total = values.len() as f64;
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &c)| i as f64 * c as f64)
        .sum();
    let (mut w0, mut sum0) = (0.0, 0.0);
    let (mut best, mut best_bin) = (-1.0, None);
    for (i, &c) in hist.iter().enumerate().take(OTSU_BINS - 1) {
        w0 += c as f64;
        sum0 += i as f64 * c as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            best_bin = Some(i);
        }
    }
    // Pixels strictly above the upper edge of the best bin are "on".
    best_bin.map(|b| (b as f32 + 1.0) / scale)
}

/// The paper's segmentation of a window: Prewitt, Otsu, components of edge pixels with the
/// area filter of `config`, each measured (the ellipse is fitted to the object's contour: the
/// boundary pixels of the edge ring with its hole filled).
pub fn paper_blobs<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
    config: &BlobConfig,
    background: Background,
) -> Vec<BlobStats> {
    let Some(w) = frame.clip(window) else {
        return Vec::new();
    };
    let mag = prewitt_magnitude(frame, &w);
    let Some(t) = otsu_threshold(&mag) else {
        return Vec::new();
    };
    let ww = (w.u_max_px - w.u_min_px) as usize;
    let mut runs = Vec::new();
    for (y, row) in mag.chunks(ww).enumerate() {
        let v = w.v_min_px + y as u32;
        let mut start: Option<usize> = None;
        for (x, &m) in row.iter().enumerate() {
            match (m > t, start) {
                (true, None) => start = Some(x),
                (false, Some(s)) => {
                    runs.push(Run {
                        v,
                        u0: w.u_min_px + s as u32,
                        u1: w.u_min_px + x as u32,
                    });
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            runs.push(Run {
                v,
                u0: w.u_min_px + s as u32,
                u1: w.u_max_px,
            });
        }
    }
    let ctx = MeasureContext {
        window: &w,
        background,
        level: t.max(0.0).round() as u32,
        window_background: None,
    };
    blobs::measure_components(frame, &blobs::components(&runs), &ctx, config)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn prewitt_of_a_unit_step_is_one_on_both_sides_of_it() {
        // Columns 0..5 at 0, 5..10 at 3: the magnitude is 3 at columns 4 and 5, 0 elsewhere.
        let d: Vec<u8> = (0..10 * 6)
            .map(|i| if i % 10 >= 5 { 3 } else { 0 })
            .collect();
        let f = FrameView::new(10, 6, &d).unwrap();
        let m = prewitt_magnitude(&f, &f.full_window());
        let row = &m[2 * 10..3 * 10];
        assert_eq!(row[3], 0.0);
        assert_eq!(row[4], 3.0);
        assert_eq!(row[5], 3.0);
        assert_eq!(row[6], 0.0);
        assert_eq!(m[0], 0.0, "frame border is left at 0");
    }

    #[test]
    fn otsu_splits_a_bimodal_histogram_between_its_modes() {
        let mut v = vec![10f32; 900];
        v.extend(std::iter::repeat_n(200f32, 100));
        let t = otsu_threshold(&v).unwrap();
        assert!(t > 10.0 && t < 200.0, "{t}");
        assert!(otsu_threshold(&[0.0; 10]).is_none());
    }
}
