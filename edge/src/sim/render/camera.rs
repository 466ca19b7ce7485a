//! A camera ready to render: its field of view and background (ambient light and spots)
//! computed once, then the noise-free signal or the noised 8-bit frame of a set of discs.

use image::GrayImage;
use nalgebra::{IsometryMatrix3, Point2, Vector3};
use schemas::camera::Camera;

use super::noise::{NoiseModel, NoiseStream};
use super::projection::NormalizedGrid;
use super::response::PixelResponse;
use super::{Disc, RenderSettings, Signal, SimError, Spot};

/// A disc or spot is rendered only when its centre's normalized radius is within this factor of
/// the largest normalized radius of the image's corners. Beyond the field of view the
/// distortion polynomial folds back (for k1 < 0), and a point far outside would wrongly land
/// inside the image.
const FOV_MARGIN: f64 = 1.25;
/// Soft spots are cut at this many radii (weight beyond: e^{-8} = 3e-4).
const SPOT_EXTENT: f64 = 4.0;
/// Spots are sampled on a lattice of this step (pixels) and interpolated: a spot is at least a
/// few pixels across, so a bilinear lattice is as good as per-pixel rays at 1/16 of the cost.
const SPOT_LATTICE_PX: usize = 4;
/// Pixels per chunk of [`SimCamera`]'s flat-background map (a third of a 768 px row: spots'
/// edges cost little, the map is small).
const FLAT_CHUNK: usize = 256;

/// A camera ready to render: its pose, field-of-view limit and background (ambient and
/// spots) computed once.
#[derive(Debug, Clone)]
pub struct SimCamera {
    pub(super) camera: Camera,
    pub(super) camera_from_world: IsometryMatrix3<f64>,
    pub(super) settings: RenderSettings,
    /// Largest squared normalized radius that is rendered (see [`FOV_MARGIN`]).
    pub(super) max_r2: f64,
    background: Vec<f32>,
    /// The noise σ of each background pixel ([`NoiseModel::sigma`] of `background`).
    background_sigma: Vec<f32>,
    /// Per [`FLAT_CHUNK`] pixels (raster order): whether every background pixel in it is the
    /// bare ambient level, so that the chunk's noise needs only its z values.
    flat_chunks: Vec<bool>,
    pub(super) response: PixelResponse,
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
}
