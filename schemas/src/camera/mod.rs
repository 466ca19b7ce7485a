//! The camera model of paper §2.2 (eq. 1–4); the camera file is the `file` module's, the
//! intrinsics as a calibration's parameter vector (and the pixel's Jacobian) the `params` one's.
//!
//! Frames: `camera_from_world` maps world points (metres, Z up) into the camera frame
//! (OpenCV's: x right, y down, z forward): `x_cam = R·x_world + t`, as in eq. 4 and eq. 20–22.
//! Normalized coordinates are `(X/Z, Y/Z)` in the camera frame. Raw pixels `(u, v)` have their
//! origin at the centre of the top-left pixel (OpenCV), so the image spans
//! `[-0.5, width - 0.5] × [-0.5, height - 0.5]`.
//!
//! Distortion is OpenCV's "plumb_bob" (eq. 1, with the paper's b1, b2 = OpenCV's p1, p2, plus an
//! optional k3). Undistortion is Melen's fixed-point iteration (eq. 3), run to convergence and
//! finished by Newton steps where the fixed point converges slowly (image corners under strong
//! distortion: PAPER.md records how far the paper's three iterations are from converged).

use nalgebra::{
    IsometryMatrix3, Matrix2, Matrix2x3, Matrix3, Point2, Point3, Rotation3, Translation3,
    UnitVector3, Vector2, Vector3,
};
use serde_json::{Map, Value};

mod file;
mod params;

pub use file::{pose_to_value, read_pose};
pub use params::{
    CX, CY, FX, FY, INTRINSIC_NAMES, IntrinsicsJacobian, K1, K2, K3, N_INTRINSICS, P1, P2,
};

/// Tolerance on the orthonormality of a rotation read from a file: |RᵀR − I| entries and
/// |det R − 1|. Rotations written with 9 significant digits pass; hand-typed approximations of
/// a rotation do not.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// Undistortion stops when an iteration moves the point by less than this, in normalized
/// coordinates (1e-13 × a 1000 px focal length = 1e-10 px, far below any centroid noise).
pub const UNDISTORT_TOLERANCE: f64 = 1e-13;

/// Melen's fixed point converges linearly; after this many iterations Newton's method finishes.
const MELEN_MAX_ITERATIONS: usize = 30;
/// Newton on the distortion map converges quadratically from Melen's estimate.
const NEWTON_MAX_ITERATIONS: usize = 30;

/// Lens distortion coefficients, OpenCV's order `[k1, k2, p1, p2, k3]` (eq. 1; b1 = p1, b2 = p2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// The coefficients in OpenCV's order.
    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    pub fn from_array(c: [f64; 5]) -> Self {
        Distortion {
            k1: c[0],
            k2: c[1],
            p1: c[2],
            p2: c[3],
            k3: c[4],
        }
    }

    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|c| *c == 0.0)
    }

    /// Eq. 1: the distorted normalized point p' = p + δ(p).
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xy2 = 2.0 * x * y;
        Vector2::new(
            x * radial + self.p1 * xy2 + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + self.p2 * xy2,
        )
    }

    /// The distorted point and the Jacobian ∂p'/∂p.
    pub fn distort_with_jacobian(&self, p: Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r2)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let j = Matrix2::new(
            radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        );
        (self.distort(p), j)
    }

    /// Eq. 3 with a fixed number of iterations, as the paper runs it (three):
    /// p_{t+1} = p' − δ(p_t), starting from p_0 = p'.
    pub fn undistort_melen(&self, distorted: Vector2<f64>, iterations: usize) -> Vector2<f64> {
        let mut p = distorted;
        for _ in 0..iterations {
            p = distorted - (self.distort(p) - p);
        }
        p
    }

    /// Undistort to convergence: Melen's iteration (eq. 3) until a step is below
    /// [`UNDISTORT_TOLERANCE`], finished by Newton's method when the fixed point converges slowly.
    pub fn undistort(&self, distorted: Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        if !(distorted.x.is_finite() && distorted.y.is_finite()) {
            return Err(CameraError::NotFinite);
        }
        if self.is_zero() {
            return Ok(distorted);
        }
        let mut p = distorted;
        for _ in 0..MELEN_MAX_ITERATIONS {
            let next = distorted - (self.distort(p) - p);
            let step = (next - p).norm();
            p = next;
            if !step.is_finite() {
                break;
            }
            if step < UNDISTORT_TOLERANCE {
                return Ok(p);
            }
        }
        if !(p.x.is_finite() && p.y.is_finite()) {
            p = distorted;
        }
        for _ in 0..NEWTON_MAX_ITERATIONS {
            let (d, j) = self.distort_with_jacobian(p);
            let Some(j_inv) = j.try_inverse() else { break };
            let step = j_inv * (d - distorted);
            p -= step;
            if step.norm() < UNDISTORT_TOLERANCE {
                return Ok(p);
            }
        }
        Err(CameraError::UndistortDiverged {
            x: distorted.x,
            y: distorted.y,
        })
    }
}

/// Pinhole intrinsics (focal lengths and principal point, pixels) with distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub distortion: Distortion,
}

impl Intrinsics {
    /// Normalized (undistorted) coordinates to raw pixels: distortion (eq. 1), then pinhole.
    pub fn normalized_to_pixel(&self, p: Vector2<f64>) -> Point2<f64> {
        self.distorted_to_pixel(self.distortion.distort(p))
    }

    /// Distorted normalized coordinates to raw pixels (the camera matrix alone).
    pub fn distorted_to_pixel(&self, d: Vector2<f64>) -> Point2<f64> {
        Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// Raw pixels to normalized (undistorted) coordinates, the inverse of
    /// [`Intrinsics::normalized_to_pixel`].
    pub fn pixel_to_normalized(&self, pixel: Point2<f64>) -> Result<Vector2<f64>, CameraError> {
        let d = Vector2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        self.distortion.undistort(d)
    }

    /// ∂(u, v)/∂(camera point), the normalized point and the distorted one (eq. 1), for a point
    /// in front of the camera.
    pub fn camera_point_jacobian(
        &self,
        p: &Point3<f64>,
    ) -> (Matrix2x3<f64>, Vector2<f64>, Vector2<f64>) {
        let inv_z = 1.0 / p.z;
        let n = Vector2::new(p.x * inv_z, p.y * inv_z);
        let j_norm = Matrix2x3::new(
            inv_z,
            0.0,
            -p.x * inv_z * inv_z,
            0.0,
            inv_z,
            -p.y * inv_z * inv_z,
        );
        let (distorted, j_dist) = self.distortion.distort_with_jacobian(n);
        let k = Matrix2::new(self.fx, 0.0, 0.0, self.fy);
        (k * j_dist * j_norm, n, distorted)
    }

    /// The camera matrix K (no skew).
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }
}

/// A ray in the world: from the camera's optical centre through a pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Point3<f64>,
    pub direction: UnitVector3<f64>,
}

/// Errors of the camera model's computations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("camera {camera} has no extrinsics: it is calibrated for intrinsics only")]
    NoExtrinsics { camera: String },
    #[error("point is behind camera {camera} (depth {depth_m} m)")]
    BehindCamera { camera: String, depth_m: f64 },
    #[error("input is not finite (NaN or infinite)")]
    NotFinite,
    #[error("undistortion did not converge for normalized point ({x}, {y})")]
    UndistortDiverged { x: f64, y: f64 },
}

/// One camera: its file's name and image size, its intrinsics, and its pose in the world when it
/// has been placed (phase two of §2.2).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    /// World to camera (eq. 4's R and T): `x_cam = camera_from_world * x_world`.
    pub camera_from_world: Option<IsometryMatrix3<f64>>,
    /// How long after the middle of its exposure the camera's driver stamps a frame (the end of
    /// the transfer), seconds: an edge takes it off every capture stamp. 0 when not given.
    pub stamp_latency_s: f64,
    /// Keys of the file this camera came from that the model does not use (ROS's
    /// `rectification_matrix`, a `calibration` report...): written back unchanged on save.
    pub extra: Map<String, Value>,
}

impl Camera {
    /// An intrinsics-only camera.
    pub fn new(name: impl Into<String>, width: u32, height: u32, intrinsics: Intrinsics) -> Self {
        Camera {
            name: name.into(),
            width,
            height,
            intrinsics,
            camera_from_world: None,
            stamp_latency_s: 0.0,
            extra: Map::new(),
        }
    }

    pub fn with_pose(mut self, camera_from_world: IsometryMatrix3<f64>) -> Self {
        self.camera_from_world = Some(camera_from_world);
        self
    }

    /// The camera with its optical centre moved by `shift_m` (world, metres) and turned about
    /// it by `world_turn` (a rotation about world axes): a camera knocked or re-mounted. A
    /// camera without extrinsics is returned as it is.
    pub fn moved(&self, shift_m: &Vector3<f64>, world_turn: &Rotation3<f64>) -> Camera {
        let Some(pose) = self.camera_from_world else {
            return self.clone();
        };
        let centre = pose.inverse() * Point3::origin() + shift_m;
        let rotation = (world_turn * pose.rotation.inverse()).inverse();
        self.clone().with_pose(IsometryMatrix3::from_parts(
            Translation3::from(-(rotation * centre.coords)),
            rotation,
        ))
    }

    /// The world-to-camera transform, or an error naming the camera when it has none.
    pub fn pose(&self) -> Result<&IsometryMatrix3<f64>, CameraError> {
        self.camera_from_world
            .as_ref()
            .ok_or_else(|| CameraError::NoExtrinsics {
                camera: self.name.clone(),
            })
    }

    /// The optical centre in the world frame (−Rᵀt).
    pub fn centre_in_world(&self) -> Result<Point3<f64>, CameraError> {
        Ok(self.pose()?.inverse() * Point3::origin())
    }

    /// A point in the camera frame to raw pixels.
    pub fn project_camera_point(&self, p: &Point3<f64>) -> Result<Point2<f64>, CameraError> {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(CameraError::NotFinite);
        }
        if p.z <= 0.0 {
            return Err(CameraError::BehindCamera {
                camera: self.name.clone(),
                depth_m: p.z,
            });
        }
        Ok(self
            .intrinsics
            .normalized_to_pixel(Vector2::new(p.x / p.z, p.y / p.z)))
    }

    /// A world point to raw pixels: extrinsics, pinhole, distortion.
    pub fn project(&self, world: &Point3<f64>) -> Result<Point2<f64>, CameraError> {
        let p = self.pose()? * world;
        self.project_camera_point(&p)
    }

    /// A world point to raw pixels, with the Jacobian ∂(u, v)/∂(X, Y, Z) of the world point.
    pub fn project_with_jacobian(
        &self,
        world: &Point3<f64>,
    ) -> Result<(Point2<f64>, Matrix2x3<f64>), CameraError> {
        let pose = self.pose()?;
        let p = pose * world;
        let pixel = self.project_camera_point(&p)?;
        let (j_cam, _) = self.camera_point_jacobian(&p);
        Ok((pixel, j_cam * pose.rotation.matrix()))
    }

    /// ∂(u, v)/∂(camera point) and the normalized point, for a point in front of the camera.
    pub fn camera_point_jacobian(&self, p: &Point3<f64>) -> (Matrix2x3<f64>, Vector2<f64>) {
        let (j, n, _) = self.intrinsics.camera_point_jacobian(p);
        (j, n)
    }

    /// Raw pixel to normalized coordinates (undistorted).
    pub fn pixel_to_normalized(&self, pixel: Point2<f64>) -> Result<Vector2<f64>, CameraError> {
        self.intrinsics.pixel_to_normalized(pixel)
    }

    /// Raw pixel to its ray in the camera frame (unit direction, z > 0).
    pub fn pixel_to_camera_ray(&self, pixel: Point2<f64>) -> Result<UnitVector3<f64>, CameraError> {
        let n = self.pixel_to_normalized(pixel)?;
        Ok(UnitVector3::new_normalize(Vector3::new(n.x, n.y, 1.0)))
    }

    /// Raw pixel to its ray in the world (eq. 4): origin the optical centre, direction Rᵀ·(x, y, 1).
    pub fn pixel_to_ray(&self, pixel: Point2<f64>) -> Result<Ray, CameraError> {
        let world_from_camera = self.pose()?.inverse();
        let d = self.pixel_to_camera_ray(pixel)?;
        Ok(Ray {
            origin: world_from_camera * Point3::origin(),
            direction: UnitVector3::new_normalize(world_from_camera.rotation * d.into_inner()),
        })
    }

    /// Whether a raw pixel lies on the image.
    pub fn contains_pixel(&self, pixel: &Point2<f64>) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x <= self.width as f64 - 0.5
            && pixel.y <= self.height as f64 - 0.5
    }

    /// Horizontal, vertical and diagonal field of view in radians, through the distortion
    /// (angles between the rays of opposite image edges).
    pub fn field_of_view_rad(&self) -> Result<(f64, f64, f64), CameraError> {
        let (w, h) = (self.width as f64 - 0.5, self.height as f64 - 0.5);
        let (cx, cy) = (self.intrinsics.cx, self.intrinsics.cy);
        let angle = |a: Point2<f64>, b: Point2<f64>| -> Result<f64, CameraError> {
            let ra = self.pixel_to_camera_ray(a)?;
            let rb = self.pixel_to_camera_ray(b)?;
            Ok(ra.dot(&rb).clamp(-1.0, 1.0).acos())
        };
        Ok((
            angle(Point2::new(-0.5, cy), Point2::new(w, cy))?,
            angle(Point2::new(cx, -0.5), Point2::new(cx, h))?,
            angle(Point2::new(-0.5, -0.5), Point2::new(w, h))?,
        ))
    }
}

/// A camera pose from its centre in the world and a point it looks at, with the image's "up"
/// towards world +Z (the usual way to mount a camera on a wall). Returns world to camera.
pub fn look_at(
    centre: &Point3<f64>,
    target: &Point3<f64>,
    world_up: &Vector3<f64>,
) -> Option<IsometryMatrix3<f64>> {
    let z = (target - centre).try_normalize(1e-12)?;
    // OpenCV camera: y points down in the image, so x = z × up... chosen so that image-up is +Z.
    let x = z.cross(world_up).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let rotation = Rotation3::from_matrix_unchecked(r);
    let t = -(rotation * centre.coords);
    Some(IsometryMatrix3::from_parts(Translation3::from(t), rotation))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn strong() -> Intrinsics {
        Intrinsics {
            fx: 740.0,
            fy: 745.0,
            cx: 383.5,
            cy: 287.5,
            distortion: Distortion {
                k1: -0.35,
                k2: 0.12,
                p1: 0.001,
                p2: -0.0015,
                k3: -0.02,
            },
        }
    }

    fn camera() -> Camera {
        let pose = look_at(
            &Point3::new(-1.8, 1.8, 2.6),
            &Point3::new(1.0, -1.5, 0.0),
            &Vector3::z(),
        )
        .unwrap();
        Camera::new("c1", 768, 576, strong()).with_pose(pose)
    }

    #[test]
    fn a_moved_camera_has_its_centre_shifted_and_its_axes_turned_about_the_world_axis() {
        let c = camera();
        let shift = Vector3::new(0.012, -0.011, 0.011);
        let turn = Rotation3::new(Vector3::new(0.3, -0.5, 0.8).normalize() * 0.5f64.to_radians());
        let m = c.moved(&shift, &turn);
        let moved_by = m.centre_in_world().unwrap() - c.centre_in_world().unwrap();
        assert!((moved_by - shift).norm() < 1e-12, "{moved_by}");
        // world_from_camera turned on the left: each camera axis in the world is turned.
        let (before, after) = (c.pose().unwrap().rotation, m.pose().unwrap().rotation);
        let axis_before = before.inverse() * Vector3::z();
        let axis_after = after.inverse() * Vector3::z();
        assert!((turn * axis_before - axis_after).norm() < 1e-12);
        let unplaced = Camera::new("c0", 768, 576, strong());
        assert_eq!(unplaced.moved(&shift, &turn), unplaced);
    }

    #[test]
    fn undistort_inverts_distort_over_the_whole_image() {
        let i = strong();
        let mut worst: f64 = 0.0;
        for v in (0..576).step_by(8) {
            for u in (0..768).step_by(8) {
                let px = Point2::new(u as f64, v as f64);
                let n = i.pixel_to_normalized(px).unwrap();
                let back = i.normalized_to_pixel(n);
                worst = worst.max((back - px).norm());
            }
        }
        assert!(worst < 1e-9, "worst round trip {worst} px");
    }

    #[test]
    fn distortion_jacobian_matches_finite_differences() {
        let d = strong().distortion;
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4), (0.1, 0.6)] {
            let p = Vector2::new(x, y);
            let (_, j) = d.distort_with_jacobian(p);
            let h = 1e-7;
            for k in 0..2 {
                let mut dp = Vector2::zeros();
                dp[k] = h;
                let num = (d.distort(p + dp) - d.distort(p - dp)) / (2.0 * h);
                for r in 0..2 {
                    assert!((num[r] - j[(r, k)]).abs() < 1e-7, "({x},{y}) [{r},{k}]");
                }
            }
        }
    }

    #[test]
    fn projection_jacobian_matches_finite_differences() {
        let cam = camera();
        for &(x, y, z) in &[
            (1.0, -1.5, 0.3),
            (0.0, 0.0, 0.0),
            (2.5, -3.0, 0.3),
            (-0.5, 0.5, 1.0),
        ] {
            let p = Point3::new(x, y, z);
            let (_, j) = cam.project_with_jacobian(&p).unwrap();
            let h = 1e-6;
            for k in 0..3 {
                let mut dp = Vector3::zeros();
                dp[k] = h;
                let num =
                    (cam.project(&(p + dp)).unwrap() - cam.project(&(p - dp)).unwrap()) / (2.0 * h);
                for r in 0..2 {
                    let tol = 1e-5 * (1.0 + j[(r, k)].abs());
                    assert!((num[r] - j[(r, k)]).abs() < tol, "{p} [{r},{k}]");
                }
            }
        }
    }

    #[test]
    fn pixel_ray_passes_through_the_projected_point() {
        let cam = camera();
        for &(x, y, z) in &[(1.0, -1.5, 0.3), (0.0, 0.0, 0.0), (2.5, -3.0, 0.3)] {
            let p = Point3::new(x, y, z);
            let px = cam.project(&p).unwrap();
            let ray = cam.pixel_to_ray(px).unwrap();
            let to_p = p - ray.origin;
            let off_axis = (to_p - ray.direction.into_inner() * to_p.dot(&ray.direction)).norm();
            assert!(off_axis < 1e-9, "ray misses by {off_axis} m");
        }
    }

    #[test]
    fn refuses_points_behind_the_camera_and_missing_extrinsics() {
        let cam = camera();
        let behind = Point3::new(-5.0, 5.0, 4.0);
        assert!(matches!(
            cam.project(&behind),
            Err(CameraError::BehindCamera { .. })
        ));
        let bare = Camera::new("c9", 768, 576, strong());
        assert!(matches!(
            bare.project(&Point3::origin()),
            Err(CameraError::NoExtrinsics { .. })
        ));
    }

    #[test]
    fn look_at_puts_the_target_on_the_optical_axis_with_world_up_above() {
        let centre = Point3::new(-1.8, 1.8, 2.6);
        let target = Point3::new(1.0, -1.5, 0.0);
        let pose = look_at(&centre, &target, &Vector3::z()).unwrap();
        let t = pose * target;
        assert!(t.x.abs() < 1e-12 && t.y.abs() < 1e-12 && t.z > 0.0);
        // a point above the target appears higher in the image (smaller v)
        let above = pose * (target + Vector3::new(0.0, 0.0, 0.5));
        assert!(above.y / above.z < 0.0);
        assert!((pose.inverse() * Point3::origin() - centre).norm() < 1e-12);
    }

    #[test]
    fn melen_three_iterations_fall_short_at_the_corners() {
        let i = strong();
        let corner = Point2::new(-0.5, -0.5);
        let d = Vector2::new((corner.x - i.cx) / i.fx, (corner.y - i.cy) / i.fy);
        let converged = i.distortion.undistort(d).unwrap();
        let three = i.distortion.undistort_melen(d, 3);
        let err_px = ((three - converged).component_mul(&Vector2::new(i.fx, i.fy))).norm();
        assert!(err_px > 0.05, "three iterations already within {err_px} px");
    }
}
