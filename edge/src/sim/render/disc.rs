//! One disc's image: supersampled coverage of its footprint, motion blur over the exposure,
//! brightness off its normal, and the optical blur ([`super::response`]).

use nalgebra::{Vector2, Vector3};

use super::projection::{NEAR_PLANE_M, NormalizedGrid, clip_signed, plane_basis};
use super::{Disc, SimCamera, SimError};

/// A disc moves at most this far (pixels) between two motion-blur instants: the optical blur
/// (σ ≈ 0.6 px) smooths half-pixel steps into a continuous smear.
pub const MOTION_STEP_PX: f64 = 0.5;
/// At most this many motion-blur instants per disc (a disc smeared over 16 px is far beyond the
/// paper's 0.3 m/s robots; beyond it the smear is sampled more coarsely).
pub const MAX_TIME_SAMPLES: usize = 64;
/// Padding of a disc's footprint box beyond its projected rim points, as a fraction of the
/// box's half-size (the rim's bulge between rim points, 2%, with a margin), plus
/// [`FOOTPRINT_PAD_PX`]. The box holds every pixel whose area the padded rim box touches.
const FOOTPRINT_PAD_FRACTION: f64 = 0.03;
const FOOTPRINT_PAD_PX: f64 = 0.05;

impl SimCamera {
    /// Each disc's blurred image, checked first.
    pub(super) fn disc_patches(&self, discs: &[Disc]) -> Result<Vec<Patch>, SimError> {
        let mut patches = Vec::with_capacity(discs.len());
        for (index, disc) in discs.iter().enumerate() {
            validate_disc(index, disc)?;
            patches.extend(self.disc_patch(disc));
        }
        Ok(patches)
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
pub(super) struct Patch {
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    values: Vec<f64>,
}

impl Patch {
    /// Call `f(pixel index, value)` for each of its pixels inside a `width × height` frame.
    pub(super) fn for_each(&self, width: u32, height: u32, mut f: impl FnMut(usize, f32)) {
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
