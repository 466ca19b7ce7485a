//! Grey frames as the detector sees them: a borrowed view of 8- or 16-bit samples.
//!
//! Pixels are addressed (u, v) = (column, row), OpenCV's convention: pixel (u, v) covers
//! [u − ½, u + ½] × [v − ½, v + ½], so its centre has integer coordinates. Sample values stay
//! in their native scale (0–255 or 0–65535): nothing is rescaled or truncated to 8 bits, so
//! 16-bit frames keep their precision in every centroid.

use image::{ImageBuffer, Luma};
use schemas::messages::PixelWindow;

use super::DetectError;

/// The largest of `samples` (0 for none): whole vectors of `N` lanes, then the rest.
macro_rules! lane_max {
    ($samples:expr, $simd:ty, $n:literal) => {{
        let (chunks, rest) = $samples.as_chunks::<$n>();
        let lanes = chunks
            .iter()
            .fold(<$simd>::splat(0), |m, c| m.max(<$simd>::new(*c)));
        rest.iter()
            .copied()
            .fold(lanes.reduce_max(), |m, s| m.max(s))
    }};
}

/// Bit i set where `samples[i] > level`, for up to 64 samples: a compare and a move-mask per
/// vector of `N` lanes, the rest one by one.
macro_rules! mask_above {
    ($samples:expr, $level:expr, $simd:ty, $n:literal) => {{
        let samples = $samples;
        debug_assert!(samples.len() <= 64);
        let level = $level;
        let splat = <$simd>::splat(level);
        let (chunks, rest) = samples.as_chunks::<$n>();
        let mut mask = 0u64;
        for (k, c) in chunks.iter().enumerate() {
            let bits = <$simd>::new(*c).simd_gt(splat).to_bitmask();
            mask |= u64::from(bits) << ($n * k);
        }
        let done = $n * chunks.len();
        for (i, &s) in rest.iter().enumerate() {
            mask |= u64::from(s > level) << (done + i);
        }
        mask
    }};
}

/// A grey sample type the detector reads: `u8` or `u16`.
pub trait Sample: Copy + Send + Sync + 'static {
    /// The largest value of the type (255 or 65535).
    const MAX: u32;
    /// The sample as an integer.
    fn value(self) -> u32;

    /// The largest of `samples` (0 for none), in the samples' own width a vector at a time:
    /// one read of the samples.
    fn max_of(samples: &[Self]) -> u32;

    /// Bit i set where `samples[i]` is above `level`, for up to 64 samples.
    fn mask_above(samples: &[Self], level: u32) -> u64;
}

impl Sample for u8 {
    const MAX: u32 = u8::MAX as u32;
    #[inline]
    fn value(self) -> u32 {
        self as u32
    }
    #[inline]
    fn max_of(samples: &[u8]) -> u32 {
        u32::from(lane_max!(samples, wide::u8x16, 16))
    }
    #[inline]
    fn mask_above(samples: &[u8], level: u32) -> u64 {
        let Ok(level) = u8::try_from(level) else {
            return 0;
        };
        mask_above!(samples, level, wide::u8x16, 16)
    }
}

impl Sample for u16 {
    const MAX: u32 = u16::MAX as u32;
    #[inline]
    fn value(self) -> u32 {
        self as u32
    }
    #[inline]
    fn max_of(samples: &[u16]) -> u32 {
        u32::from(lane_max!(samples, wide::u16x8, 8))
    }
    #[inline]
    fn mask_above(samples: &[u16], level: u32) -> u64 {
        let Ok(level) = u16::try_from(level) else {
            return 0;
        };
        mask_above!(samples, level, wide::u16x8, 8)
    }
}

/// A borrowed grey frame: `height` rows of `width` samples, row-major, no padding.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a, T: Sample> {
    width: u32,
    height: u32,
    data: &'a [T],
}

/// An 8-bit grey frame.
pub type GrayFrame<'a> = FrameView<'a, u8>;
/// A 16-bit grey frame.
pub type Gray16Frame<'a> = FrameView<'a, u16>;

impl<'a, T: Sample> FrameView<'a, T> {
    /// A view of `data` as a `width × height` frame. Refuses an empty frame and a buffer whose
    /// length is not `width · height`.
    pub fn new(width: u32, height: u32, data: &'a [T]) -> Result<Self, DetectError> {
        let expected = width as usize * height as usize;
        if width == 0 || height == 0 || data.len() != expected {
            return Err(DetectError::FrameSize {
                width,
                height,
                len: data.len(),
            });
        }
        Ok(FrameView {
            width,
            height,
            data,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The whole frame as a window.
    pub fn full_window(&self) -> PixelWindow {
        PixelWindow {
            u_min_px: 0,
            v_min_px: 0,
            u_max_px: self.width,
            v_max_px: self.height,
        }
    }

    /// Row `v`, all columns. `v` must be below the height (callers iterate windows that were
    /// clipped to the frame).
    #[inline]
    pub fn row(&self, v: u32) -> &'a [T] {
        let w = self.width as usize;
        let start = v as usize * w;
        &self.data[start..start + w]
    }

    /// The sample at (u, v), or `None` off the frame.
    #[inline]
    pub fn get(&self, u: i64, v: i64) -> Option<u32> {
        if u < 0 || v < 0 || u >= self.width as i64 || v >= self.height as i64 {
            return None;
        }
        self.data
            .get(v as usize * self.width as usize + u as usize)
            .map(|s| s.value())
    }

    /// The sample at (u, v), which must be inside the frame.
    #[inline]
    pub(crate) fn at(&self, u: u32, v: u32) -> u32 {
        self.data[v as usize * self.width as usize + u as usize].value()
    }

    /// `window` clipped to the frame, or `None` if nothing of it is inside.
    pub fn clip(&self, window: &PixelWindow) -> Option<PixelWindow> {
        let w = PixelWindow {
            u_min_px: window.u_min_px.min(self.width),
            v_min_px: window.v_min_px.min(self.height),
            u_max_px: window.u_max_px.min(self.width),
            v_max_px: window.v_max_px.min(self.height),
        };
        (w.u_min_px < w.u_max_px && w.v_min_px < w.v_max_px).then_some(w)
    }
}

impl<'a> From<&'a ImageBuffer<Luma<u8>, Vec<u8>>> for FrameView<'a, u8> {
    fn from(img: &'a ImageBuffer<Luma<u8>, Vec<u8>>) -> Self {
        FrameView {
            width: img.width(),
            height: img.height(),
            data: img.as_raw(),
        }
    }
}

impl<'a> From<&'a ImageBuffer<Luma<u16>, Vec<u16>>> for FrameView<'a, u16> {
    fn from(img: &'a ImageBuffer<Luma<u16>, Vec<u16>>) -> Self {
        FrameView {
            width: img.width(),
            height: img.height(),
            data: img.as_raw(),
        }
    }
}

/// Whether two windows overlap or touch.
pub(crate) fn windows_touch(a: &PixelWindow, b: &PixelWindow) -> bool {
    a.u_min_px <= b.u_max_px
        && b.u_min_px <= a.u_max_px
        && a.v_min_px <= b.v_max_px
        && b.v_min_px <= a.v_max_px
}

/// The smallest window holding both.
pub(crate) fn union(a: &PixelWindow, b: &PixelWindow) -> PixelWindow {
    PixelWindow {
        u_min_px: a.u_min_px.min(b.u_min_px),
        v_min_px: a.v_min_px.min(b.v_min_px),
        u_max_px: a.u_max_px.max(b.u_max_px),
        v_max_px: a.v_max_px.max(b.v_max_px),
    }
}

/// Windows clipped to the frame, overlapping ones merged, so no pixel is scanned twice.
pub(crate) fn merge_windows<T: Sample>(
    frame: &FrameView<'_, T>,
    windows: &[PixelWindow],
) -> Vec<PixelWindow> {
    let mut out: Vec<PixelWindow> = windows.iter().filter_map(|w| frame.clip(w)).collect();
    loop {
        let mut merged = false;
        'outer: for i in 0..out.len() {
            for j in i + 1..out.len() {
                if windows_touch(&out[i], &out[j]) {
                    let u = union(&out[i], &out[j]);
                    out[i] = u;
                    out.swap_remove(j);
                    merged = true;
                    break 'outer;
                }
            }
        }
        if !merged {
            return out;
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn refuses_a_buffer_of_the_wrong_length() {
        let data = vec![0u8; 11];
        let err = FrameView::new(4, 3, &data).unwrap_err();
        assert!(err.to_string().contains("4×3"), "{err}");
        assert!(FrameView::new(0, 3, &data[..0]).is_err());
    }

    #[test]
    fn sixteen_bit_samples_keep_their_value() {
        let data = vec![0u16, 40000, 65535, 7];
        let f = FrameView::new(2, 2, &data).unwrap();
        assert_eq!(f.get(1, 0), Some(40000));
        assert_eq!(f.get(0, 1), Some(65535));
        assert_eq!(f.get(2, 0), None);
        assert_eq!(f.get(-1, 0), None);
    }

    #[test]
    fn overlapping_windows_merge_and_are_clipped() {
        let data = vec![0u8; 100 * 50];
        let f = FrameView::new(100, 50, &data).unwrap();
        let w = |a, b, c, d| PixelWindow {
            u_min_px: a,
            v_min_px: b,
            u_max_px: c,
            v_max_px: d,
        };
        let merged = merge_windows(
            &f,
            &[w(0, 0, 20, 20), w(10, 10, 30, 30), w(90, 40, 200, 200)],
        );
        assert_eq!(merged.len(), 2);
        assert!(merged.contains(&w(0, 0, 30, 30)));
        assert!(merged.contains(&w(90, 40, 100, 50)));
        assert!(merge_windows(&f, &[w(200, 0, 300, 10)]).is_empty());
    }
}
