//! From the camera's frame to pixels: the field-of-view test, the pixel box bounding a disc's
//! rim, clipping to the image, and undistorted rays on a lattice of pixel positions.

use nalgebra::{Point2, Point3, Vector2, Vector3};
use schemas::camera::Camera;

use super::SimCamera;

/// Points on a disc's rim projected to bound its footprint. The rim's image between two of
/// them bulges by at most r·(1 − cos(π/16)) ≈ 2% of the radius: covered by
/// `disc::FOOTPRINT_PAD_FRACTION`.
const RIM_POINTS: usize = 16;
/// Points closer than this to the camera's plane (metres) are not rendered.
pub(super) const NEAR_PLANE_M: f64 = 0.01;

impl SimCamera {
    /// Whether a camera-frame point is within the rendered field of view.
    #[inline]
    pub(super) fn in_view(&self, p: &Point3<f64>) -> bool {
        p.z > NEAR_PLANE_M && (p.x * p.x + p.y * p.y) / (p.z * p.z) <= self.max_r2
    }

    /// Project a camera-frame point (in front of the camera) to pixels.
    #[inline]
    pub(super) fn pixel(&self, p: &Point3<f64>) -> Point2<f64> {
        self.camera
            .intrinsics
            .normalized_to_pixel(Vector2::new(p.x / p.z, p.y / p.z))
    }

    /// The pixel bounding box (u_min, v_min, u_max, v_max) of the rim of a disc of `radius_m`
    /// centred at camera-frame `c` with normal `n`; `None` when a rim point is behind the
    /// near plane.
    pub(super) fn project_rim(
        &self,
        c: &Point3<f64>,
        n: &Vector3<f64>,
        radius_m: f64,
    ) -> Option<(f64, f64, f64, f64)> {
        self.project_rim_swept(c, n, radius_m, &Vector3::zeros())
    }

    /// As [`SimCamera::project_rim`], for the disc at both ends of a sweep `c ± sweep/2`.
    pub(super) fn project_rim_swept(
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
    pub(super) fn clip(
        &self,
        b: (f64, f64, f64, f64),
        margin: usize,
    ) -> Option<(usize, usize, usize, usize)> {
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
}

/// Integer pixel range of a box grown by `pad`, clipped to the image grown by `reach`.
pub(super) fn clip_signed(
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

/// Two unit vectors spanning the plane normal to `n`.
pub(super) fn plane_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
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
pub(super) struct NormalizedGrid {
    cols: usize,
    rows: usize,
    step: f64,
    points: Vec<Option<Vector2<f64>>>,
}

impl NormalizedGrid {
    pub(super) fn new(
        camera: &Camera,
        x0: f64,
        y0: f64,
        cols: usize,
        rows: usize,
        step: f64,
    ) -> Self {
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
    #[inline]
    pub(super) fn at_corner(&self, fx: f64, fy: f64) -> Option<Vector2<f64>> {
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
    #[inline]
    pub(super) fn at(&self, dx: f64, dy: f64) -> Option<Vector2<f64>> {
        self.at_corner(dx + 0.5, dy + 0.5)
    }
}
