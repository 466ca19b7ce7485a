//! Noise and quantisation: the shared buffer of N(0, 1) samples a frame's z values are read
//! from, shot and read noise, rounding to 8 bits and saturation.

use std::sync::OnceLock;

use image::GrayImage;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::{RenderSettings, Signal};

/// log2 of the number of precomputed N(0, 1) samples the noise is read from: 2²² (16 MiB of
/// f32), 9.5 frames of 768×576, so that frames' offsets are spread over many frame lengths.
const NOISE_BUFFER_BITS: u32 = 22;
/// Seed of the noise buffer (fixed: the same frame seed gives the same frame in every run).
const NOISE_BUFFER_SEED: u64 = 0x4c50_535f_6e6f_6973;

/// Samples in the noise buffer.
const NOISE_BUFFER_LEN: usize = 1 << NOISE_BUFFER_BITS;

/// 2²² standard normal samples (ziggurat, seeded), made once per process and shared by every
/// camera: what a frame's noise is read from (module docs).
fn noise_buffer() -> &'static [f32] {
    static BUFFER: OnceLock<Vec<f32>> = OnceLock::new();
    BUFFER.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(NOISE_BUFFER_SEED);
        (0..NOISE_BUFFER_LEN)
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut rng);
                z as f32
            })
            .collect()
    })
}

/// The z values of one frame: pixel `i` gets `sign · buffer[(offset + i) mod 2²²]`, offset and
/// sign drawn from the frame's seed.
#[derive(Debug, Clone, Copy)]
pub(super) struct NoiseStream {
    offset: usize,
    pub(super) sign: f32,
    pixels: usize,
}

impl NoiseStream {
    pub(super) fn new(seed: u64, pixels: usize) -> Self {
        let draw = ChaCha8Rng::seed_from_u64(seed).next_u64();
        NoiseStream {
            offset: (draw >> 1) as usize % NOISE_BUFFER_LEN,
            sign: if draw & 1 == 0 { 1.0 } else { -1.0 },
            pixels,
        }
    }

    /// The z value of pixel `i`.
    #[inline]
    pub(super) fn z(&self, i: usize) -> f32 {
        let buffer = noise_buffer();
        self.sign
            * buffer
                .get((self.offset + i) % NOISE_BUFFER_LEN)
                .copied()
                .unwrap_or(0.0)
    }

    /// Hand the frame's buffer samples over in runs that are contiguous in the buffer:
    /// `f(first pixel, samples)`; pixel `first + k` gets `self.sign · samples[k]`.
    pub(super) fn for_each_run(&self, mut f: impl FnMut(usize, &[f32])) {
        let buffer = noise_buffer();
        let mut start = 0;
        while start < self.pixels {
            let from = (self.offset + start) % NOISE_BUFFER_LEN;
            let len = (self.pixels - start).min(NOISE_BUFFER_LEN - from);
            let Some(samples) = buffer.get(from..from + len) else {
                return;
            };
            f(start, samples);
            start += len;
        }
    }
}

/// A camera's noise and 8-bit conversion: shot noise of variance `gain · signal` plus read
/// noise, rounding, clipping at the saturation level (and 255).
#[derive(Debug, Clone, Copy)]
pub(super) struct NoiseModel {
    read2: f32,
    gain: f32,
    clip: f32,
}

impl NoiseModel {
    pub(super) fn new(settings: &RenderSettings) -> Self {
        NoiseModel {
            read2: (settings.read_noise_sigma * settings.read_noise_sigma) as f32,
            gain: settings.shot_noise_gain as f32,
            clip: settings.saturation.min(255.0) as f32,
        }
    }

    /// The noise σ of a pixel whose expected signal is `s` grey levels.
    #[inline]
    pub(super) fn sigma(&self, s: f32) -> f32 {
        (self.read2 + self.gain * s.max(0.0)).sqrt()
    }

    /// The 8-bit value of a pixel of signal `s`, noise σ `sigma`, drawn z (already signed).
    #[inline]
    pub(super) fn pixel(&self, s: f32, sigma: f32, z: f32) -> u8 {
        round_to_u8((s + sigma * z).clamp(0.0, self.clip))
    }

    /// `out[i] = pixel(s, sigma, sign · z[i])`: [`NoiseModel::apply`] over a flat signal, with a
    /// third of its memory traffic.
    pub(super) fn apply_flat(&self, out: &mut [u8], s: f32, sigma: f32, z: &[f32], sign: f32) {
        for (o, &z) in out.iter_mut().zip(z) {
            *o = self.pixel(s, sigma, sign * z);
        }
    }

    /// `out[i] = pixel(s[i], sigma[i], sign · z[i])`: one loop the compiler vectorises
    /// (multiplying by ±1 is exact, so this is the same as [`NoiseModel::pixel`]).
    pub(super) fn apply(&self, out: &mut [u8], s: &[f32], sigma: &[f32], z: &[f32], sign: f32) {
        for (((o, &s), &sg), &z) in out.iter_mut().zip(s).zip(sigma).zip(z) {
            *o = self.pixel(s, sg, sign * z);
        }
    }
}

/// `x` in [0, 255] rounded to the nearest integer (ties to even): adding 2²³ leaves the rounded
/// value in the float's low mantissa bits. Unlike an `as u8` cast (saturating, scalar on x86)
/// this vectorises.
#[inline]
fn round_to_u8(x: f32) -> u8 {
    const TWO_POW_23: f32 = 8_388_608.0;
    (x + TWO_POW_23).to_bits() as u8
}

/// Add shot and read noise to a signal, round to 8 bits and saturate (seeded; the frame
/// [`crate::sim::render::SimCamera::render`] gives for the same signal and seed).
pub fn quantise(signal: &Signal, settings: &RenderSettings, seed: u64) -> GrayImage {
    let noise = NoiseModel::new(settings);
    let stream = NoiseStream::new(seed, signal.data.len());
    let mut pixels = vec![0u8; signal.data.len()];
    let sigma: Vec<f32> = signal.data.iter().map(|&v| noise.sigma(v)).collect();
    stream.for_each_run(|start, z| {
        let end = start + z.len();
        let (Some(out), Some(s), Some(sg)) = (
            pixels.get_mut(start..end),
            signal.data.get(start..end),
            sigma.get(start..end),
        ) else {
            return;
        };
        noise.apply(out, s, sg, z, stream.sign);
    });
    GrayImage::from_raw(signal.width, signal.height, pixels)
        .unwrap_or_else(|| GrayImage::new(signal.width, signal.height))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn noise_buffer_has_unit_variance_and_zero_mean() {
        let t = noise_buffer();
        let n = t.len() as f64;
        let mean: f64 = t.iter().map(|&z| z as f64).sum::<f64>() / n;
        let var: f64 = t.iter().map(|&z| (z as f64 - mean).powi(2)).sum::<f64>() / n;
        let kurt: f64 = t.iter().map(|&z| (z as f64 - mean).powi(4)).sum::<f64>() / n / (var * var);
        // Sampling error of 2^22 draws: mean 1σ = 5e-4, variance 1σ = 7e-4, kurtosis 1σ = 2.4e-3.
        assert!(mean.abs() < 3e-3, "mean {mean}");
        assert!((var - 1.0).abs() < 4e-3, "variance {var}");
        assert!((kurt - 3.0).abs() < 1.5e-2, "kurtosis {kurt}");
    }

    #[test]
    fn neighbouring_noise_samples_are_uncorrelated() {
        let t = noise_buffer();
        let n = (t.len() - 1) as f64;
        for lag in [1, 2, 768] {
            let c: f64 = t
                .iter()
                .zip(&t[lag..])
                .map(|(&a, &b)| a as f64 * b as f64)
                .sum::<f64>()
                / n;
            assert!(c.abs() < 3e-3, "lag {lag}: correlation {c}");
        }
    }

    #[test]
    fn a_frame_wrapping_the_buffer_end_reads_on_from_its_start() {
        let stream = NoiseStream {
            offset: NOISE_BUFFER_LEN - 3,
            sign: -1.0,
            pixels: 10,
        };
        let mut seen = Vec::new();
        stream.for_each_run(|start, z| {
            seen.extend(z.iter().enumerate().map(|(k, &v)| (start + k, -v)))
        });
        assert_eq!(seen.len(), 10);
        for (i, z) in seen {
            assert_eq!(z, stream.z(i));
            assert_eq!(
                z,
                -noise_buffer()[(NOISE_BUFFER_LEN - 3 + i) % NOISE_BUFFER_LEN]
            );
        }
    }

    #[test]
    fn rounding_to_u8_is_to_the_nearest_level() {
        for (x, want) in [
            (0.0, 0),
            (0.49, 0),
            (0.51, 1),
            (1.5, 2),
            (2.5, 2),
            (254.6, 255),
            (255.0, 255),
        ] {
            assert_eq!(round_to_u8(x), want, "{x}");
        }
        for k in 0..=255u8 {
            assert_eq!(round_to_u8(k as f32 + 0.3), k);
        }
    }
}
