//! The renderer core: the frame a camera captures of a set of luminous discs.
//!
//! A [`Disc`] is a flat luminous disc in the world (a beacon LED, a target dot). Its image is
//! computed exactly through the camera model: every pixel of the disc's footprint is split into
//! `supersample × supersample` samples; each sample point is undistorted to its ray (eq. 3, via
//! the camera's own `pixel_to_normalized`, interpolated bilinearly between pixel corners, where
//! the undistortion map is linear to better than 1e-3 px), the ray is intersected with the
//! disc's plane and the sample counts when the intersection lies within the disc's radius.
//! Perspective, foreshortening and distortion are therefore exact to the sampling.
//!
//! Then, in this order (the physical order of a CCD camera):
//! 1. **Motion blur**: the disc is sampled at several instants over the exposure (the exposure
//!    is centred on the capture time; `Disc::centre_world` is the position at that time, and it
//!    moves with `velocity_world`), enough that it moves ≤ [`MOTION_STEP_PX`] between instants.
//! 2. **Brightness**: a fully covered pixel reads `radiance · cos(θ)^beam_exponent` grey levels
//!    above the background, θ the angle between the disc's normal and the direction to the
//!    camera. Radiance does not fall with distance (radiance is invariant along a ray); the
//!    disc's *flux* falls as 1/d² because its footprint shrinks, so a small, blurred disc's peak
//!    falls with distance exactly as a real LED's does. A disc seen from behind is invisible.
//! 3. **Optical blur**: a Gaussian point-spread function of `blur_sigma_px`, integrated over
//!    each pixel (so a small σ is still exact and unbiased).
//! 4. **Background**: `ambient` grey levels everywhere plus [`Spot`]s (windows, lamps,
//!    reflections on the floor), soft luminous patches in the world.
//! 5. **Noise and quantisation**: shot noise of variance `shot_noise_gain · signal` (gain in
//!    grey levels per electron) plus read noise `read_noise_sigma`, then rounding to 8 bits,
//!    clipped at `saturation` (and at 255).
//!
//! Cost: only each disc's footprint (plus the blur margin) is sampled; the background and its
//! noise σ are computed once per camera ([`SimCamera`]). A frame is then one pass over the
//! pixels (background + σ·z, rounded) plus a second look at the few pixels the discs touch;
//! the full-frame float signal is built only when asked for ([`SimCamera::signal`]).
//!
//! Noise: the z values are read in order from one shared buffer of 2²² N(0, 1) samples, from
//! a random offset with a random sign per frame ([`NoiseStream`]); BENCHMARKS.md ("Render
//! speed") says what that costs and what independence it keeps.
//!
//! Note on centroids: the image of a disc's centre is not exactly the centroid of the disc's
//! image (perspective foreshortens the far half). At the paper's distances the difference is a
//! few thousandths of a pixel; `edge/tests/sim_render.rs` measures it.

use std::sync::OnceLock;

use image::GrayImage;
use nalgebra::{IsometryMatrix3, Point2, Point3, UnitVector3, Vector2, Vector3};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use schemas::beacon::BeaconDesign;
use schemas::camera::{Camera, CameraError};
use schemas::geometry::Pose2;
use schemas::target::Pattern;
use statrs::function::erf::erf;

/// A disc moves at most this far (pixels) between two motion-blur instants: the optical blur
/// (σ ≈ 0.6 px) smooths half-pixel steps into a continuous smear.
pub const MOTION_STEP_PX: f64 = 0.5;
/// At most this many motion-blur instants per disc (a disc smeared over 16 px is far beyond the
/// paper's 0.3 m/s robots; beyond it the smear is sampled more coarsely).
pub const MAX_TIME_SAMPLES: usize = 64;
/// Points on a disc's rim projected to bound its footprint. The rim's image between two of
/// them bulges by at most r·(1 − cos(π/16)) ≈ 2% of the radius: covered by
/// [`FOOTPRINT_PAD_FRACTION`].
const RIM_POINTS: usize = 16;
/// Padding of a disc's footprint box beyond its projected rim points, as a fraction of the
/// box's half-size (the rim's bulge between rim points, 2%, with a margin), plus
/// [`FOOTPRINT_PAD_PX`]. The box holds every pixel whose area the padded rim box touches.
const FOOTPRINT_PAD_FRACTION: f64 = 0.03;
const FOOTPRINT_PAD_PX: f64 = 0.05;
/// The Gaussian point-spread function is cut at this many sigmas (weight beyond: 3e-5).
const PSF_SIGMAS: f64 = 4.0;
/// A disc or spot is rendered only when its centre's normalized radius is within this factor of
/// the largest normalized radius of the image's corners. Beyond the field of view the
/// distortion polynomial folds back (for k1 < 0), and a point far outside would wrongly land
/// inside the image.
const FOV_MARGIN: f64 = 1.25;
/// Points closer than this to the camera's plane (metres) are not rendered.
const NEAR_PLANE_M: f64 = 0.01;
/// Soft spots are cut at this many radii (weight beyond: e^{-8} = 3e-4).
const SPOT_EXTENT: f64 = 4.0;
/// Spots are sampled on a lattice of this step (pixels) and interpolated: a spot is at least a
/// few pixels across, so a bilinear lattice is as good as per-pixel rays at 1/16 of the cost.
const SPOT_LATTICE_PX: usize = 4;
/// log2 of the number of precomputed N(0, 1) samples the noise is read from: 2²² (16 MiB of
/// f32), 9.5 frames of 768×576, so that frames' offsets are spread over many frame lengths.
const NOISE_BUFFER_BITS: u32 = 22;
/// Pixels per chunk of [`SimCamera`]'s flat-background map (a third of a 768 px row: spots'
/// edges cost little, the map is small).
const FLAT_CHUNK: usize = 256;
/// Seed of the noise buffer (fixed: the same frame seed gives the same frame in every run).
const NOISE_BUFFER_SEED: u64 = 0x4c50_535f_6e6f_6973;

/// A flat luminous disc in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Centre at the capture time (the middle of the exposure), world frame, metres.
    pub centre_world: Point3<f64>,
    /// The side that emits: the disc is visible only from where this normal points.
    pub normal_world: UnitVector3<f64>,
    pub diameter_m: f64,
    /// Grey levels above the background of a pixel fully covered by the disc, seen face-on.
    pub radiance: f64,
    /// Radiance falls as cos(θ)^beam_exponent off the normal: 0 is a Lambertian emitter, larger
    /// values a narrower LED beam.
    pub beam_exponent: f64,
    /// Velocity in the world, m/s (motion blur over the exposure).
    pub velocity_world: Vector3<f64>,
}

/// A soft bright patch in the world: a window, a lamp, a reflection on the floor. Its radiance
/// is `level · exp(−ρ²/2r²)` at distance ρ from its centre in its plane; it is seen from both
/// sides (a window is bright from the room; a floor reflection from above).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spot {
    pub centre_world: Point3<f64>,
    pub normal_world: UnitVector3<f64>,
    /// Gaussian radius r, metres.
    pub radius_m: f64,
    /// Grey levels above ambient at the spot's centre.
    pub level: f64,
}

/// How a camera turns light into grey levels, and the scene's lighting.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    /// Background grey level (infrared ambient light through the camera's filter).
    pub ambient: f64,
    /// Read noise, grey levels (1σ).
    pub read_noise_sigma: f64,
    /// Shot noise gain, grey levels per electron: the shot noise variance of a pixel is
    /// `shot_noise_gain · signal` (grey levels²). 0 turns shot noise off.
    pub shot_noise_gain: f64,
    /// Optical blur, Gaussian σ in pixels (0: none beyond the pixel's own area).
    pub blur_sigma_px: f64,
    /// Exposure time, seconds (motion blur).
    pub exposure_s: f64,
    /// Samples per pixel along each axis over a disc's footprint (≥ 1).
    pub supersample: u32,
    /// The grey level at which the sensor saturates (full well); the output also clips at 255.
    pub saturation: f64,
    pub spots: Vec<Spot>,
}

impl Default for RenderSettings {
    /// An XC-ST70CE-like camera behind an IR filter: dark background, bright LEDs. The same
    /// values are the scenario file's defaults (`[sensor]`, `[lighting]`, `sim.exposure_s`:
    /// `deploy/scenarios/README.md`).
    fn default() -> Self {
        RenderSettings {
            ambient: 12.0,
            read_noise_sigma: 1.5,
            shot_noise_gain: 0.25,
            blur_sigma_px: 0.6,
            exposure_s: 0.01,
            supersample: 8,
            saturation: 255.0,
            spots: Vec::new(),
        }
    }
}

impl RenderSettings {
    /// Settings with no noise, no blur and no ambient light: the pure geometric image.
    pub fn noiseless() -> Self {
        RenderSettings {
            ambient: 0.0,
            read_noise_sigma: 0.0,
            shot_noise_gain: 0.0,
            blur_sigma_px: 0.0,
            exposure_s: 0.0,
            supersample: 8,
            saturation: 255.0,
            spots: Vec::new(),
        }
    }

    /// Check every setting, naming the first that is wrong.
    pub fn validate(&self) -> Result<(), SimError> {
        let checks = [
            ("ambient", self.ambient),
            ("read_noise_sigma", self.read_noise_sigma),
            ("shot_noise_gain", self.shot_noise_gain),
            ("blur_sigma_px", self.blur_sigma_px),
            ("exposure_s", self.exposure_s),
            ("saturation", self.saturation),
        ];
        for (name, value) in checks {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SimError::Setting {
                    field: name,
                    reason: format!("must be a finite number ≥ 0, not {value}"),
                });
            }
        }
        if !(1..=64).contains(&self.supersample) {
            return Err(SimError::Setting {
                field: "supersample",
                reason: format!("must be from 1 to 64, not {}", self.supersample),
            });
        }
        for (i, s) in self.spots.iter().enumerate() {
            let finite = s.centre_world.iter().all(|c| c.is_finite())
                && s.radius_m.is_finite()
                && s.level.is_finite();
            if !finite || s.radius_m <= 0.0 || s.level < 0.0 {
                return Err(SimError::Setting {
                    field: "spots",
                    reason: format!("spot {i} needs a finite centre, radius > 0 and level ≥ 0"),
                });
            }
        }
        Ok(())
    }
}

/// Errors of the simulated camera.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("camera {camera}: {source}")]
    Camera {
        camera: String,
        #[source]
        source: CameraError,
    },
    #[error("render setting `{field}` {reason}")]
    Setting { field: &'static str, reason: String },
    #[error("disc {index}: {reason}")]
    Disc { index: usize, reason: String },
}

/// The noise-free expected signal of a frame, grey levels per pixel (row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f32>,
}

impl Signal {
    /// The value at pixel (x, y), or `None` outside the image.
    pub fn get(&self, x: u32, y: u32) -> Option<f32> {
        if x < self.width && y < self.height {
            self.data
                .get(y as usize * self.width as usize + x as usize)
                .copied()
        } else {
            None
        }
    }
}

/// A camera ready to render: its pose, field-of-view limit and background (ambient and
/// spots) computed once.
#[derive(Debug, Clone)]
pub struct SimCamera {
    camera: Camera,
    camera_from_world: IsometryMatrix3<f64>,
    settings: RenderSettings,
    /// Largest squared normalized radius that is rendered (see [`FOV_MARGIN`]).
    max_r2: f64,
    background: Vec<f32>,
    /// The noise σ of each background pixel ([`NoiseModel::sigma`] of `background`).
    background_sigma: Vec<f32>,
    /// Per [`FLAT_CHUNK`] pixels (raster order): whether every background pixel in it is the
    /// bare ambient level, so that the chunk's noise needs only its z values.
    flat_chunks: Vec<bool>,
    response: PixelResponse,
}

impl SimCamera {
    /// Prepare a placed camera (it must have extrinsics) with its settings.
    pub fn new(camera: &Camera, settings: &RenderSettings) -> Result<SimCamera, SimError> {
        settings.validate()?;
        let wrap = |source| SimError::Camera {
            camera: camera.name.clone(),
            source,
        };
        let camera_from_world = *camera.pose().map_err(wrap)?;
        let (w, h) = (camera.width as f64 - 0.5, camera.height as f64 - 0.5);
        let mut max_r2: f64 = 0.0;
        for corner in [
            Point2::new(-0.5, -0.5),
            Point2::new(w, -0.5),
            Point2::new(-0.5, h),
            Point2::new(w, h),
        ] {
            let n = camera.pixel_to_normalized(corner).map_err(wrap)?;
            max_r2 = max_r2.max(n.norm_squared());
        }
        let mut sim = SimCamera {
            camera: camera.clone(),
            camera_from_world,
            settings: settings.clone(),
            max_r2: max_r2 * FOV_MARGIN * FOV_MARGIN,
            background: Vec::new(),
            background_sigma: Vec::new(),
            flat_chunks: Vec::new(),
            response: PixelResponse::new(settings.blur_sigma_px, settings.supersample as usize),
        };
        sim.background = sim.compute_background();
        let noise = NoiseModel::new(settings);
        sim.background_sigma = sim.background.iter().map(|&b| noise.sigma(b)).collect();
        let ambient = settings.ambient as f32;
        sim.flat_chunks = sim
            .background
            .chunks(FLAT_CHUNK)
            .map(|c| c.iter().all(|&b| b.to_bits() == ambient.to_bits()))
            .collect();
        Ok(sim)
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// The noise-free signal of the discs over the background.
    pub fn signal(&self, discs: &[Disc]) -> Result<Signal, SimError> {
        let mut data = self.background.clone();
        for patch in self.disc_patches(discs)? {
            patch.for_each(self.camera.width, self.camera.height, |i, v| {
                if let Some(px) = data.get_mut(i) {
                    *px += v;
                }
            });
        }
        Ok(Signal {
            width: self.camera.width,
            height: self.camera.height,
            data,
        })
    }

    /// The 8-bit frame: signal, shot and read noise (seeded: the same seed gives the same
    /// frame), quantisation and saturation. The same frame as
    /// `quantise(&self.signal(discs)?, self.settings(), seed)`, without building the float
    /// signal: the background (whose σ is cached) is noised and rounded in one pass, then the
    /// pixels the discs reach are done again with their own signal.
    pub fn render(&self, discs: &[Disc], seed: u64) -> Result<GrayImage, SimError> {
        let (width, height) = (self.camera.width, self.camera.height);
        // Every disc contribution as (pixel, value), in disc order within a pixel, so that
        // each pixel's sum is added up in the same order as `signal` does.
        let mut touched: Vec<(usize, f32)> = Vec::new();
        for patch in self.disc_patches(discs)? {
            patch.for_each(width, height, |i, v| touched.push((i, v)));
        }
        touched.sort_by_key(|&(i, _)| i);
        let noise = NoiseModel::new(&self.settings);
        let stream = NoiseStream::new(seed, self.background.len());
        let mut pixels = vec![0u8; self.background.len()];
        let ambient = self.settings.ambient as f32;
        let ambient_sigma = noise.sigma(ambient);
        stream.for_each_run(|start, z| {
            let end = start + z.len();
            let mut p = start;
            while p < end {
                // Up to the next chunk boundary.
                let q = end.min((p / FLAT_CHUNK + 1) * FLAT_CHUNK);
                let (Some(out), Some(zs)) = (pixels.get_mut(p..q), z.get(p - start..q - start))
                else {
                    return;
                };
                if self
                    .flat_chunks
                    .get(p / FLAT_CHUNK)
                    .copied()
                    .unwrap_or(false)
                {
                    noise.apply_flat(out, ambient, ambient_sigma, zs, stream.sign);
                } else if let (Some(bg), Some(sg)) =
                    (self.background.get(p..q), self.background_sigma.get(p..q))
                {
                    noise.apply(out, bg, sg, zs, stream.sign);
                }
                p = q;
            }
        });
        let mut rest = touched.as_slice();
        while let Some(&(i, first)) = rest.first() {
            let run = rest.iter().take_while(|&&(j, _)| j == i).count();
            let s = rest.get(1..run).unwrap_or(&[]).iter().fold(
                self.background.get(i).copied().unwrap_or(0.0) + first,
                |s, &(_, v)| s + v,
            );
            if let Some(px) = pixels.get_mut(i) {
                *px = noise.pixel(s, noise.sigma(s), stream.z(i));
            }
            rest = rest.get(run..).unwrap_or(&[]);
        }
        Ok(GrayImage::from_raw(width, height, pixels)
            .unwrap_or_else(|| GrayImage::new(width, height)))
    }

    /// Each disc's blurred image, checked first.
    fn disc_patches(&self, discs: &[Disc]) -> Result<Vec<Patch>, SimError> {
        let mut patches = Vec::with_capacity(discs.len());
        for (index, disc) in discs.iter().enumerate() {
            validate_disc(index, disc)?;
            patches.extend(self.disc_patch(disc));
        }
        Ok(patches)
    }

    /// Whether a camera-frame point is within the rendered field of view.
    fn in_view(&self, p: &Point3<f64>) -> bool {
        p.z > NEAR_PLANE_M && (p.x * p.x + p.y * p.y) / (p.z * p.z) <= self.max_r2
    }

    /// Project a camera-frame point (in front of the camera) to pixels.
    fn pixel(&self, p: &Point3<f64>) -> Point2<f64> {
        self.camera
            .intrinsics
            .normalized_to_pixel(Vector2::new(p.x / p.z, p.y / p.z))
    }

    fn compute_background(&self) -> Vec<f32> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let mut data = vec![self.settings.ambient as f32; w * h];
        for spot in &self.settings.spots {
            self.add_spot(spot, &mut data);
        }
        data
    }

    /// Add a soft spot to the background: one sample per pixel centre on a lattice.
    fn add_spot(&self, spot: &Spot, data: &mut [f32]) {
        let c = self.camera_from_world * spot.centre_world;
        let n = self.camera_from_world.rotation * spot.normal_world.into_inner();
        if !self.in_view(&c) {
            return;
        }
        // Bound the spot's image by projecting its extent's rim.
        let Some(bbox) = self.project_rim(&c, &n, spot.radius_m * SPOT_EXTENT) else {
            return;
        };
        let Some((x0, y0, x1, y1)) = self.clip(bbox, 0) else {
            return;
        };
        let (bw, bh) = (x1 - x0 + 1, y1 - y0 + 1);
        let grid = NormalizedGrid::new(
            &self.camera,
            x0 as f64,
            y0 as f64,
            bw.div_ceil(SPOT_LATTICE_PX) + 1,
            bh.div_ceil(SPOT_LATTICE_PX) + 1,
            SPOT_LATTICE_PX as f64,
        );
        let nc = n.dot(&c.coords);
        let inv_2r2 = 1.0 / (2.0 * spot.radius_m * spot.radius_m);
        let width = self.camera.width as usize;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let Some(d) = grid.at((x - x0) as f64, (y - y0) as f64) else {
                    continue;
                };
                let dir = Vector3::new(d.x, d.y, 1.0);
                let nd = n.dot(&dir);
                if nd.abs() < 1e-12 {
                    continue;
                }
                let s = nc / nd;
                if s <= 0.0 {
                    continue;
                }
                let rho2 = (dir * s - c.coords).norm_squared();
                let value = spot.level * (-rho2 * inv_2r2).exp();
                if let Some(px) = data.get_mut(y * width + x) {
                    *px += value as f32;
                }
            }
        }
    }

    /// The pixel bounding box (u_min, v_min, u_max, v_max) of the rim of a disc of `radius_m`
    /// centred at camera-frame `c` with normal `n`; `None` when a rim point is behind the
    /// near plane.
    fn project_rim(
        &self,
        c: &Point3<f64>,
        n: &Vector3<f64>,
        radius_m: f64,
    ) -> Option<(f64, f64, f64, f64)> {
        self.project_rim_swept(c, n, radius_m, &Vector3::zeros())
    }

    /// As [`SimCamera::project_rim`], for the disc at both ends of a sweep `c ± sweep/2`.
    fn project_rim_swept(
        &self,
        c: &Point3<f64>,
        n: &Vector3<f64>,
        radius_m: f64,
        sweep: &Vector3<f64>,
    ) -> Option<(f64, f64, f64, f64)> {
        let (e1, e2) = plane_basis(n);
        let mut bbox = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for end in [-0.5, 0.5] {
            let centre = c + sweep * end;
            for k in 0..RIM_POINTS {
                let phi = k as f64 * std::f64::consts::TAU / RIM_POINTS as f64;
                let p = centre + (e1 * phi.cos() + e2 * phi.sin()) * radius_m;
                if p.z <= NEAR_PLANE_M {
                    return None;
                }
                let px = self.pixel(&p);
                bbox.0 = bbox.0.min(px.x);
                bbox.1 = bbox.1.min(px.y);
                bbox.2 = bbox.2.max(px.x);
                bbox.3 = bbox.3.max(px.y);
            }
        }
        Some(bbox)
    }

    /// Integer pixel range of a box, grown by `margin` pixels and clipped to the image.
    fn clip(&self, b: (f64, f64, f64, f64), margin: usize) -> Option<(usize, usize, usize, usize)> {
        let m = margin as f64;
        let (w, h) = (self.camera.width as f64, self.camera.height as f64);
        let x0 = (b.0 - m).round().max(0.0);
        let y0 = (b.1 - m).round().max(0.0);
        let x1 = (b.2 + m).round().min(w - 1.0);
        let y1 = (b.3 + m).round().min(h - 1.0);
        if !(x0 <= x1 && y0 <= y1) {
            return None;
        }
        Some((x0 as usize, y0 as usize, x1 as usize, y1 as usize))
    }

    /// The image of one disc (supersampled coverage, motion blur, optical blur): `None` when
    /// nothing of it reaches the frame.
    fn disc_patch(&self, disc: &Disc) -> Option<Patch> {
        let pose = &self.camera_from_world;
        let c = pose * disc.centre_world;
        let n = pose.rotation * disc.normal_world.into_inner();
        let radius = disc.diameter_m / 2.0;
        if !self.in_view(&c) || radius <= 0.0 || disc.radiance <= 0.0 {
            return None;
        }
        // Seen from behind: invisible. cos θ between the normal and the way to the camera.
        let cos_theta = -n.dot(&c.coords) / c.coords.norm();
        if cos_theta <= 0.0 {
            return None;
        }
        let level = disc.radiance * cos_theta.powf(disc.beam_exponent);
        let sweep = pose.rotation * disc.velocity_world * self.settings.exposure_s;

        // Instants over the exposure: enough that the disc moves ≤ MOTION_STEP_PX between two.
        let time_samples = if sweep.norm() > 0.0 {
            let (a, b) = (c - sweep * 0.5, c + sweep * 0.5);
            if a.z <= NEAR_PLANE_M || b.z <= NEAR_PLANE_M {
                return None;
            }
            let motion_px = (self.pixel(&a) - self.pixel(&b)).norm();
            ((motion_px / MOTION_STEP_PX).ceil() as usize).clamp(1, MAX_TIME_SAMPLES)
        } else {
            1
        };
        let centres: Vec<Vector3<f64>> = (0..time_samples)
            .map(|k| c.coords + sweep * ((k as f64 + 0.5) / time_samples as f64 - 0.5))
            .collect();
        let nc: Vec<f64> = centres.iter().map(|ck| n.dot(ck)).collect();

        let bbox = self.project_rim_swept(&c, &n, radius, &sweep)?;
        let psf_radius = self.response.radius;
        let half_size = ((bbox.2 - bbox.0).max(bbox.3 - bbox.1)) / 2.0;
        let pad = FOOTPRINT_PAD_PX + FOOTPRINT_PAD_FRACTION * half_size;
        // The sampled area is clipped to the image grown by the blur's reach, so that light
        // of a disc just outside the frame still blurs in.
        let (x0, y0, x1, y1) =
            clip_signed(bbox, pad, self.camera.width, self.camera.height, psf_radius)?;
        let (bw, bh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let ss = self.settings.supersample as usize;
        let grid = NormalizedGrid::new(&self.camera, x0 as f64, y0 as f64, bw + 1, bh + 1, 1.0);
        // Anti-aliased edge: a sample within one sample spacing of the rim is weighted by how
        // much of its cell lies inside (a linear ramp across the rim, in pixels), which makes
        // the coverage converge as 1/ss² instead of 1/ss. `jac` maps the disc plane's (e1, e2)
        // metres to pixels at the disc's centre.
        let (e1, e2) = plane_basis(&n);
        let jac = {
            let (p1a, p1b) = (
                self.pixel(&(c + e1 * radius)),
                self.pixel(&(c - e1 * radius)),
            );
            let (p2a, p2b) = (
                self.pixel(&(c + e2 * radius)),
                self.pixel(&(c - e2 * radius)),
            );
            nalgebra::Matrix2::from_columns(&[
                (p1a - p1b) / (2.0 * radius),
                (p2a - p2b) / (2.0 * radius),
            ])
        };
        let min_scale = jac.singular_values().min().max(1e-9);
        let sample_px = 1.0 / ss as f64;
        // Beyond this distance from the rim (metres in the plane) a sample is wholly in or out.
        let ramp_m = 1.5 * sample_px / min_scale;
        let (inner2, outer2) = (
            (radius - ramp_m).max(0.0).powi(2),
            (radius + ramp_m).powi(2),
        );
        let per_sample = level / (ss * ss * time_samples) as f64;
        // Samples on the fine grid (ss × ss per pixel), row-major over the footprint box.
        let (fw, fh) = (bw * ss, bh * ss);
        let mut fine = vec![0.0f64; fw * fh];
        for fy_index in 0..fh {
            let fy = (fy_index as f64 + 0.5) * sample_px;
            for fx_index in 0..fw {
                let fx = (fx_index as f64 + 0.5) * sample_px;
                let Some(d) = grid.at_corner(fx, fy) else {
                    continue;
                };
                let dir = Vector3::new(d.x, d.y, 1.0);
                let nd = n.dot(&dir);
                if nd.abs() < 1e-15 {
                    continue;
                }
                let mut hits = 0.0f64;
                for (ck, nck) in centres.iter().zip(&nc) {
                    let s = nck / nd;
                    if s <= 0.0 {
                        continue;
                    }
                    let offset = dir * s - ck;
                    let rho2 = offset.norm_squared();
                    if rho2 <= inner2 {
                        hits += 1.0;
                    } else if rho2 < outer2 {
                        let rho = rho2.sqrt();
                        let radial = Vector2::new(offset.dot(&e1), offset.dot(&e2)) / rho;
                        let dist_px = (radius - rho) * (jac * radial).norm();
                        hits += (0.5 + dist_px / sample_px).clamp(0.0, 1.0);
                    }
                }
                if let Some(cell) = fine.get_mut(fy_index * fw + fx_index) {
                    *cell = hits * per_sample;
                }
            }
        }
        let (values, w, h) = self.response.apply(&fine, bw, bh);
        let margin = self.response.radius as i64;
        Some(Patch {
            x0: x0 - margin,
            y0: y0 - margin,
            w,
            h,
            values,
        })
    }
}

/// A disc's blurred image: `w × h` values (grey levels, row-major) whose top-left pixel is
/// (x0, y0) of the frame; parts of it may lie outside the frame.
struct Patch {
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    values: Vec<f64>,
}

impl Patch {
    /// Call `f(pixel index, value)` for each of its pixels inside a `width × height` frame.
    fn for_each(&self, width: u32, height: u32, mut f: impl FnMut(usize, f32)) {
        let (fw, fh) = (width as i64, height as i64);
        for (j, row) in self
            .values
            .chunks_exact(self.w.max(1))
            .take(self.h)
            .enumerate()
        {
            let y = self.y0 + j as i64;
            if y < 0 || y >= fh {
                continue;
            }
            for (i, v) in row.iter().enumerate() {
                let x = self.x0 + i as i64;
                if x >= 0 && x < fw {
                    f((y * fw + x) as usize, *v as f32);
                }
            }
        }
    }
}

/// Integer pixel range of a box grown by `pad`, clipped to the image grown by `reach`.
fn clip_signed(
    b: (f64, f64, f64, f64),
    pad: f64,
    width: u32,
    height: u32,
    reach: usize,
) -> Option<(i64, i64, i64, i64)> {
    let r = reach as f64;
    let x0 = (b.0 - pad).round().max(-r);
    let y0 = (b.1 - pad).round().max(-r);
    let x1 = (b.2 + pad).round().min(width as f64 - 1.0 + r);
    let y1 = (b.3 + pad).round().min(height as f64 - 1.0 + r);
    if !(x0 <= x1 && y0 <= y1) {
        return None;
    }
    Some((x0 as i64, y0 as i64, x1 as i64, y1 as i64))
}

fn validate_disc(index: usize, d: &Disc) -> Result<(), SimError> {
    let finite = d.centre_world.iter().all(|c| c.is_finite())
        && d.velocity_world.iter().all(|c| c.is_finite())
        && d.normal_world.iter().all(|c| c.is_finite())
        && d.diameter_m.is_finite()
        && d.radiance.is_finite()
        && d.beam_exponent.is_finite();
    if !finite {
        return Err(SimError::Disc {
            index,
            reason: "has a value that is not finite".into(),
        });
    }
    if d.diameter_m <= 0.0 || d.radiance < 0.0 || d.beam_exponent < 0.0 {
        return Err(SimError::Disc {
            index,
            reason: format!(
                "needs diameter > 0, radiance ≥ 0 and beam exponent ≥ 0 (has {}, {}, {})",
                d.diameter_m, d.radiance, d.beam_exponent
            ),
        });
    }
    Ok(())
}

/// Two unit vectors spanning the plane normal to `n`.
fn plane_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let n = n.normalize();
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = n.cross(&helper).normalize();
    let e2 = n.cross(&e1);
    (e1, e2)
}

/// Undistorted normalized coordinates on a lattice of pixel positions, interpolated
/// bilinearly in between. Lattice point (i, j) is the pixel position
/// (x0 − 0.5 + i·step, y0 − 0.5 + j·step) for [`NormalizedGrid::at_corner`] addressing, i.e.
/// the lattice starts at the top-left corner of pixel (x0, y0).
struct NormalizedGrid {
    cols: usize,
    rows: usize,
    step: f64,
    points: Vec<Option<Vector2<f64>>>,
}

impl NormalizedGrid {
    fn new(camera: &Camera, x0: f64, y0: f64, cols: usize, rows: usize, step: f64) -> Self {
        let mut points = Vec::with_capacity(cols * rows);
        for j in 0..rows {
            for i in 0..cols {
                let p = Point2::new(x0 - 0.5 + i as f64 * step, y0 - 0.5 + j as f64 * step);
                points.push(camera.pixel_to_normalized(p).ok());
            }
        }
        NormalizedGrid {
            cols,
            rows,
            step,
            points,
        }
    }

    /// The normalized point at offset (fx, fy) pixels from the lattice's first point.
    fn at_corner(&self, fx: f64, fy: f64) -> Option<Vector2<f64>> {
        let (gx, gy) = (fx / self.step, fy / self.step);
        let (i, j) = (gx.floor().max(0.0) as usize, gy.floor().max(0.0) as usize);
        let (i, j) = (
            i.min(self.cols.saturating_sub(2)),
            j.min(self.rows.saturating_sub(2)),
        );
        let (tx, ty) = (gx - i as f64, gy - j as f64);
        let p00 = (*self.points.get(j * self.cols + i)?)?;
        let p10 = (*self.points.get(j * self.cols + i + 1)?)?;
        let p01 = (*self.points.get((j + 1) * self.cols + i)?)?;
        let p11 = (*self.points.get((j + 1) * self.cols + i + 1)?)?;
        Some(
            p00 * ((1.0 - tx) * (1.0 - ty))
                + p10 * (tx * (1.0 - ty))
                + p01 * ((1.0 - tx) * ty)
                + p11 * (tx * ty),
        )
    }

    /// The normalized point at the centre of pixel (x0 + dx, y0 + dy).
    fn at(&self, dx: f64, dy: f64) -> Option<Vector2<f64>> {
        self.at_corner(dx + 0.5, dy + 0.5)
    }
}

/// The pixel response to a point: the Gaussian PSF integrated over a pixel's area,
/// `w(t) = Φ((t + ½)/σ) − Φ((t − ½)/σ)` for a point `t` pixels from the pixel's centre (a box
/// for σ = 0). It is applied to each subpixel sample *before* pixel integration, as optics
/// act before the sensor: blurring already-integrated pixels would keep the pixel-locking of
/// a sharp disc's centroid, which the real blur removes.
#[derive(Debug, Clone)]
struct PixelResponse {
    /// Pixels of reach on either side of a sample's own pixel.
    radius: usize,
    supersample: usize,
    /// `weights[s · (2·radius + 1) + m]`: weight given to the pixel `m − radius` away by a
    /// sample at the `s`-th subpixel position of its pixel; each row sums to 1.
    weights: Vec<f64>,
}

impl PixelResponse {
    fn new(sigma_px: f64, supersample: usize) -> Self {
        let ss = supersample.max(1);
        if sigma_px <= 0.0 {
            return PixelResponse {
                radius: 0,
                supersample: ss,
                weights: vec![1.0; ss],
            };
        }
        let radius = (PSF_SIGMAS * sigma_px + 0.5).ceil() as usize;
        let taps = 2 * radius + 1;
        let cdf = |x: f64| 0.5 * (1.0 + erf(x / (sigma_px * std::f64::consts::SQRT_2)));
        let mut weights = Vec::with_capacity(ss * taps);
        for s in 0..ss {
            // The sample's offset from its pixel's centre.
            let offset = (s as f64 + 0.5) / ss as f64 - 0.5;
            let row: Vec<f64> = (0..taps)
                .map(|m| {
                    let t = offset - (m as f64 - radius as f64);
                    cdf(t + 0.5) - cdf(t - 0.5)
                })
                .collect();
            let sum: f64 = row.iter().sum();
            weights.extend(row.iter().map(|w| w / sum));
        }
        PixelResponse {
            radius,
            supersample: ss,
            weights,
        }
    }

    /// Filter a fine sample grid of `bw × bh` pixels (ss × ss samples each) into pixels,
    /// growing it by `radius` on every side. Returns the pixels and their width and height.
    fn apply(&self, fine: &[f64], bw: usize, bh: usize) -> (Vec<f64>, usize, usize) {
        let (ss, r) = (self.supersample, self.radius);
        let taps = 2 * r + 1;
        let (fw, fh) = (bw * ss, bh * ss);
        let (ow, oh) = (bw + 2 * r, bh + 2 * r);
        // Along x: each fine row into ow pixel columns.
        let mut rows = vec![0.0f64; fh * ow];
        for fy in 0..fh {
            for fx in 0..fw {
                let v = fine.get(fy * fw + fx).copied().unwrap_or(0.0);
                if v == 0.0 {
                    continue;
                }
                let (i, s) = (fx / ss, fx % ss);
                for m in 0..taps {
                    let w = self.weights.get(s * taps + m).copied().unwrap_or(0.0);
                    if let Some(o) = rows.get_mut(fy * ow + i + m) {
                        *o += v * w;
                    }
                }
            }
        }
        // Along y: fine rows into oh pixel rows.
        let mut out = vec![0.0f64; oh * ow];
        for fy in 0..fh {
            let (j, s) = (fy / ss, fy % ss);
            for x in 0..ow {
                let v = rows.get(fy * ow + x).copied().unwrap_or(0.0);
                if v == 0.0 {
                    continue;
                }
                for m in 0..taps {
                    let w = self.weights.get(s * taps + m).copied().unwrap_or(0.0);
                    if let Some(o) = out.get_mut((j + m) * ow + x) {
                        *o += v * w;
                    }
                }
            }
        }
        (out, ow, oh)
    }
}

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
struct NoiseStream {
    offset: usize,
    sign: f32,
    pixels: usize,
}

impl NoiseStream {
    fn new(seed: u64, pixels: usize) -> Self {
        let draw = ChaCha8Rng::seed_from_u64(seed).next_u64();
        NoiseStream {
            offset: (draw >> 1) as usize % NOISE_BUFFER_LEN,
            sign: if draw & 1 == 0 { 1.0 } else { -1.0 },
            pixels,
        }
    }

    /// The z value of pixel `i`.
    fn z(&self, i: usize) -> f32 {
        let buffer = noise_buffer();
        self.sign
            * buffer
                .get((self.offset + i) % NOISE_BUFFER_LEN)
                .copied()
                .unwrap_or(0.0)
    }

    /// Hand the frame's buffer samples over in runs that are contiguous in the buffer:
    /// `f(first pixel, samples)`; pixel `first + k` gets `self.sign · samples[k]`.
    fn for_each_run(&self, mut f: impl FnMut(usize, &[f32])) {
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
struct NoiseModel {
    read2: f32,
    gain: f32,
    clip: f32,
}

impl NoiseModel {
    fn new(settings: &RenderSettings) -> Self {
        NoiseModel {
            read2: (settings.read_noise_sigma * settings.read_noise_sigma) as f32,
            gain: settings.shot_noise_gain as f32,
            clip: settings.saturation.min(255.0) as f32,
        }
    }

    /// The noise σ of a pixel whose expected signal is `s` grey levels.
    #[inline]
    fn sigma(&self, s: f32) -> f32 {
        (self.read2 + self.gain * s.max(0.0)).sqrt()
    }

    /// The 8-bit value of a pixel of signal `s`, noise σ `sigma`, drawn z (already signed).
    #[inline]
    fn pixel(&self, s: f32, sigma: f32, z: f32) -> u8 {
        round_to_u8((s + sigma * z).clamp(0.0, self.clip))
    }

    /// `out[i] = pixel(s, sigma, sign · z[i])`: [`NoiseModel::apply`] over a flat signal, with a
    /// third of its memory traffic.
    fn apply_flat(&self, out: &mut [u8], s: f32, sigma: f32, z: &[f32], sign: f32) {
        for (o, &z) in out.iter_mut().zip(z) {
            *o = self.pixel(s, sigma, sign * z);
        }
    }

    /// `out[i] = pixel(s[i], sigma[i], sign · z[i])`: one loop the compiler vectorises
    /// (multiplying by ±1 is exact, so this is the same as [`NoiseModel::pixel`]).
    fn apply(&self, out: &mut [u8], s: &[f32], sigma: &[f32], z: &[f32], sign: f32) {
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
/// [`SimCamera::render`] gives for the same signal and seed).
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

/// The noise-free signal of `discs` seen by `camera`.
pub fn render_signal(
    camera: &Camera,
    discs: &[Disc],
    settings: &RenderSettings,
) -> Result<Signal, SimError> {
    SimCamera::new(camera, settings)?.signal(discs)
}

/// The 8-bit frame `camera` captures of `discs` (seeded noise). For many frames of one camera,
/// build a [`SimCamera`] once instead: it caches the background.
pub fn render_frame(
    camera: &Camera,
    discs: &[Disc],
    settings: &RenderSettings,
    seed: u64,
) -> Result<GrayImage, SimError> {
    SimCamera::new(camera, settings)?.render(discs, seed)
}

/// Radiance of a beacon LED seen face-on, grey levels (our choice; the paper gives no
/// figure): bright enough that a 2 cm disc seen from a camera 2.3 m above it at 5 m (one
/// foreshortened pixel or two across, its light dimmed to cos θ ≈ 0.45 by the beam) still
/// saturates its brightest pixel, and at the paper's 8 m limit still peaks 50 grey levels
/// over the ambient, 13σ of the default noise (measured: `edge/tests/sim_render.rs`).
pub const BEACON_RADIANCE: f64 = 1200.0;
/// Beam exponent of a beacon LED (radiance ∝ cos^1 θ: intensity ∝ cos² θ, half power at 45°,
/// a typical wide-angle IR LED; our choice, the paper does not say).
pub const BEACON_BEAM_EXPONENT: f64 = 1.0;

/// The four discs of a robot's beacon (A, B, C, D) at a pose, facing up, moving with the
/// robot's forward speed `v_mps` and turn rate `omega_rad_s` (each element's own velocity,
/// v + ω × r, for motion blur).
pub fn beacon_discs(
    design: &BeaconDesign,
    pose: &Pose2,
    v_mps: f64,
    omega_rad_s: f64,
    radiance: f64,
) -> [Disc; 4] {
    let (s, c) = pose.yaw_rad.sin_cos();
    let forward = Vector3::new(c * v_mps, s * v_mps, 0.0);
    design.elements.map(|e| {
        let r = Vector3::new(c * e.x - s * e.y, s * e.x + c * e.y, e.z);
        Disc {
            centre_world: Point3::new(pose.x_m + r.x, pose.y_m + r.y, r.z),
            normal_world: Vector3::z_axis(),
            diameter_m: design.element_diameter_m,
            radiance,
            beam_exponent: BEACON_BEAM_EXPONENT,
            velocity_world: forward + Vector3::new(-omega_rad_s * r.y, omega_rad_s * r.x, 0.0),
        }
    })
}

/// The dots of a calibration target placed in the world (static). The dots emit towards −z of
/// the target frame: a camera that sees the pattern's x axis to the right and its y axis
/// down (OpenCV's view of a calibration target) looks along +z at them.
pub fn target_discs(
    pattern: &Pattern,
    world_from_target: &IsometryMatrix3<f64>,
    radiance: f64,
) -> Vec<Disc> {
    let normal = UnitVector3::new_normalize(world_from_target.rotation * -Vector3::z());
    pattern
        .points()
        .iter()
        .map(|p| Disc {
            centre_world: world_from_target * p,
            normal_world: normal,
            diameter_m: pattern.dot_diameter_m,
            radiance,
            beam_exponent: 0.0,
            velocity_world: Vector3::zeros(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn pixel_response_rows_sum_to_one_and_mirror_each_other() {
        for sigma in [0.0, 0.3, 0.6, 1.5] {
            let r = PixelResponse::new(sigma, 8);
            let taps = 2 * r.radius + 1;
            for s in 0..8 {
                let row = &r.weights[s * taps..(s + 1) * taps];
                assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                let mirror = &r.weights[(7 - s) * taps..(8 - s) * taps];
                for m in 0..taps {
                    assert!((row[m] - mirror[taps - 1 - m]).abs() < 1e-12);
                }
            }
        }
    }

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

    #[test]
    fn erf_matches_known_values() {
        assert!((erf(0.5) - 0.520_499_877_8).abs() < 2e-7);
        assert!((erf(-1.0) + 0.842_700_792_9).abs() < 2e-7);
    }
}
