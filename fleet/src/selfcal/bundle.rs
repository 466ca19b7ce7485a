//! The sparse bundle of the self-calibration: every free camera's pose and every robot pose at
//! once, from the beacon discs the cameras saw, minimising the robust reprojection error.
//!
//! Model. A robot pose is (x, y, θ) of its disc C on the floor-parallel beacon plane (z is the
//! design's height of C: robots drive on the floor). Disc e sits in the world at
//! X = (x, y, h_C) + R_z(θ)·(e − C) (robot frame, metres), and a camera of rotation
//! `world_from_camera` = R_w and optical centre c (world, metres) sees it at
//! x_cam = R_wᵀ·(X − c), projected by its fixed intrinsics to raw pixels. A camera's increment
//! is (δω, δc): R_w ← exp([δω]×)·R_w (a rotation about world axes, radians), c ← c + δc
//! (metres), so the covariance blocks read directly as the centre's and the rotation's
//! uncertainty in the world.
//!
//! Each disc's residual (predicted − observed pixel) is whitened by its centroid covariance
//! and weighted by Huber's loss on its whitened norm (IRLS: the weight k/s beyond k σ). The
//! normal equations are sparse: each robot pose is a 3 × 3 block tied only to the cameras that
//! saw it. Levenberg–Marquardt eliminates the pose blocks (Schur complement), solves the
//! 6F × 6F camera system (F free cameras) by Cholesky and back-substitutes the poses: the cost
//! of a step is linear in the poses and cubic in the free cameras only.

use std::ops::{AddAssign, SubAssign};

use nalgebra::{DMatrix, DVector, Point2, Point3, Rotation3, SMatrix, Vector2, Vector3};
use schemas::camera::Camera;

type Matrix2 = SMatrix<f64, 2, 2>;
type Matrix3 = SMatrix<f64, 3, 3>;
type Matrix6 = SMatrix<f64, 6, 6>;
type Matrix2x3 = SMatrix<f64, 2, 3>;
type Matrix6x3 = SMatrix<f64, 6, 3>;
type Matrix2x6 = SMatrix<f64, 2, 6>;
type Vector6 = SMatrix<f64, 6, 1>;

/// Floor under a diagonal entry before it is damped (a parameter the residuals barely see).
const DIAGONAL_FLOOR: f64 = 1e-12;
/// Marquardt's starting damping for a start believed close (Madsen, Nielsen & Tingleff 2004,
/// §3.2: τ = 1e-3 of the diagonal).
const INITIAL_DAMPING: f64 = 1e-3;
/// Damping beyond which no step lowers the cost: the estimate is a minimum.
const MAX_DAMPING: f64 = 1e12;
/// Stop when a step lowers the cost by less than this fraction of it (1e-6 of the RMS).
const RELATIVE_COST_TOLERANCE: f64 = 1e-12;
/// A disc nearer the camera than this (metres) is behind it for the cost: the step is refused.
const MIN_DEPTH_M: f64 = 0.05;

/// The angle of a rotation (radians), accurate near zero as well (atan2 of the skew part's
/// norm and the trace), where `acos` of the trace loses half the digits or returns NaN.
pub fn rotation_angle_rad(r: &Rotation3<f64>) -> f64 {
    let m = r.matrix();
    let sin = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
    .norm()
        / 2.0;
    let cos = (m.trace() - 1.0) / 2.0;
    sin.atan2(cos)
}

/// A camera's pose as the bundle moves it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    pub world_from_camera: Rotation3<f64>,
    /// The optical centre in the world, metres.
    pub centre_m: Vector3<f64>,
}

impl CameraPose {
    fn camera_point(&self, world: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_camera.inverse() * (world - self.centre_m)
    }
}

/// A robot pose: disc C at (x, y, height) with heading θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotPose {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// Height of disc C (the design's), metres: known, not estimated.
    pub height_m: f64,
}

impl RobotPose {
    fn disc(&self, arm: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let (s, c) = self.yaw_rad.sin_cos();
        let world = Vector3::new(
            self.x_m + c * arm.x - s * arm.y,
            self.y_m + s * arm.x + c * arm.y,
            self.height_m + arm.z,
        );
        let d_yaw = Vector3::new(-s * arm.x - c * arm.y, c * arm.x - s * arm.y, 0.0);
        (world, d_yaw)
    }
}

/// One disc seen by one camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Index into the bundle's cameras and poses.
    pub camera: usize,
    pub pose: usize,
    /// The disc minus disc C in the robot frame (the design's), metres.
    pub arm_m: Vector3<f64>,
    pub pixel: Point2<f64>,
    /// W such that Wᵀ·W is the inverse of the centroid's covariance (px⁻¹).
    pub whiten: Matrix2,
}

/// The problem: cameras (intrinsics, pose, free or fixed), robot poses, discs.
#[derive(Debug, Clone)]
pub struct Bundle<'a> {
    /// Intrinsics (and names) of every camera.
    pub cameras: &'a [Camera],
    pub poses_of_cameras: Vec<CameraPose>,
    /// Which cameras are estimated.
    pub free: Vec<bool>,
    pub robots: Vec<RobotPose>,
    pub discs: Vec<Disc>,
    /// Huber's threshold on a disc's whitened residual norm (σ).
    pub huber_k: f64,
}

/// A disc's whitened residual and its Jacobians (camera increment, robot increment).
struct Linear {
    r: Vector2<f64>,
    j_cam: Matrix2x6,
    j_robot: Matrix2x3,
}

/// Normal equations at the current estimate, in blocks.
struct Normal {
    /// Per free camera (by free index): Hcc block and gradient.
    hcc: Vec<Matrix6>,
    gc: Vec<Vector6>,
    /// Per robot pose: Hpp block and gradient.
    hpp: Vec<Matrix3>,
    gp: Vec<Vector3<f64>>,
    /// Per robot pose: (free camera index, Hcp block).
    hcp: Vec<Vec<(usize, Matrix6x3)>>,
    cost: f64,
}

/// The minimum: the estimate and what it is worth.
#[derive(Debug, Clone)]
pub struct Solved {
    pub poses_of_cameras: Vec<CameraPose>,
    pub robots: Vec<RobotPose>,
    /// Robust cost Σ ρ(s²) at the minimum (whitened units).
    pub cost: f64,
    pub iterations: usize,
    /// Covariance of each free camera's (δω, δc), scaled by the posterior variance factor
    /// (χ² / degrees of freedom, at least 1): rad², rad·m, m². `None` for fixed cameras.
    pub covariances: Vec<Option<Matrix6>>,
    /// χ² / (residuals − parameters), from the robust cost.
    pub variance_factor: f64,
}

impl Bundle<'_> {
    /// Index of each free camera among the free ones.
    fn free_index(&self) -> Vec<Option<usize>> {
        let mut next = 0;
        self.free
            .iter()
            .map(|&f| {
                f.then(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect()
    }

    fn residual(&self, d: &Disc) -> Option<Vector2<f64>> {
        let (world, _) = self.robots[d.pose].disc(&d.arm_m);
        let xc = self.poses_of_cameras[d.camera].camera_point(&world);
        if xc.z.is_nan() || xc.z < MIN_DEPTH_M {
            return None;
        }
        let px = self.cameras[d.camera]
            .intrinsics
            .normalized_to_pixel(Vector2::new(xc.x / xc.z, xc.y / xc.z));
        Some(d.whiten * (px - d.pixel))
    }

    fn linear(&self, d: &Disc) -> Option<Linear> {
        let robot = &self.robots[d.pose];
        let cam = &self.poses_of_cameras[d.camera];
        let (world, d_yaw) = robot.disc(&d.arm_m);
        let r_cw = cam.world_from_camera.inverse();
        let rel = world - cam.centre_m;
        let xc = r_cw * rel;
        if xc.z.is_nan() || xc.z < MIN_DEPTH_M {
            return None;
        }
        let camera = &self.cameras[d.camera];
        let px = camera
            .intrinsics
            .normalized_to_pixel(Vector2::new(xc.x / xc.z, xc.y / xc.z));
        let (j_proj, _) = camera.camera_point_jacobian(&Point3::from(xc));
        let j_proj = d.whiten * j_proj;
        let r = d.whiten * (px - d.pixel);
        // x_cam = R_wᵀ(X − c): ∂/∂δω = R_wᵀ[X − c]×, ∂/∂δc = −R_wᵀ.
        let rm = r_cw.matrix();
        let mut j_cam = Matrix2x6::zeros();
        j_cam
            .fixed_view_mut::<2, 3>(0, 0)
            .copy_from(&(j_proj * rm * rel.cross_matrix()));
        j_cam
            .fixed_view_mut::<2, 3>(0, 3)
            .copy_from(&(-(j_proj * rm)));
        let d_world = Matrix3::from_columns(&[Vector3::x(), Vector3::y(), d_yaw]);
        let j_robot = j_proj * rm * d_world;
        Some(Linear { r, j_cam, j_robot })
    }

    /// Huber's ρ of a squared whitened norm, and the IRLS weight.
    fn huber(&self, s2: f64) -> (f64, f64) {
        let k = self.huber_k;
        if s2 <= k * k {
            (s2, 1.0)
        } else {
            let s = s2.sqrt();
            (2.0 * k * s - k * k, k / s)
        }
    }

    /// The robust cost, `None` when a disc falls behind its camera.
    pub fn cost(&self) -> Option<f64> {
        let mut cost = 0.0;
        for d in &self.discs {
            cost += self.huber(self.residual(d)?.norm_squared()).0;
        }
        Some(cost)
    }

    fn normal(&self, free: &[Option<usize>], n_free: usize) -> Option<Normal> {
        let n_poses = self.robots.len();
        let mut n = Normal {
            hcc: vec![Matrix6::zeros(); n_free],
            gc: vec![Vector6::zeros(); n_free],
            hpp: vec![Matrix3::zeros(); n_poses],
            gp: vec![Vector3::zeros(); n_poses],
            hcp: vec![Vec::new(); n_poses],
            cost: 0.0,
        };
        for d in &self.discs {
            let l = self.linear(d)?;
            let (rho, w) = self.huber(l.r.norm_squared());
            n.cost += rho;
            let jp_t = l.j_robot.transpose() * w;
            n.hpp[d.pose] += jp_t * l.j_robot;
            n.gp[d.pose] += jp_t * l.r;
            if let Some(f) = free[d.camera] {
                let jc_t = l.j_cam.transpose() * w;
                n.hcc[f] += jc_t * l.j_cam;
                n.gc[f] += jc_t * l.r;
                let block = jc_t * l.j_robot;
                let list = &mut n.hcp[d.pose];
                match list.iter_mut().find(|(c, _)| *c == f) {
                    Some((_, b)) => *b += block,
                    None => list.push((f, block)),
                }
            }
        }
        Some(n)
    }

    /// The damped step (cameras by free index, robot poses), `None` when the damped system
    /// cannot be factored.
    fn step(n: &Normal, damping: f64) -> Option<(Vec<Vector6>, Vec<Vector3<f64>>)> {
        let n_free = n.hcc.len();
        let mut s = DMatrix::<f64>::zeros(6 * n_free, 6 * n_free);
        let mut rhs = DVector::<f64>::zeros(6 * n_free);
        for (f, (h, g)) in n.hcc.iter().zip(&n.gc).enumerate() {
            let mut h = *h;
            for i in 0..6 {
                h[(i, i)] += damping * h[(i, i)].max(DIAGONAL_FLOOR);
            }
            s.fixed_view_mut::<6, 6>(6 * f, 6 * f).add_assign(&h);
            rhs.fixed_rows_mut::<6>(6 * f).sub_assign(g);
        }
        let mut inverses = Vec::with_capacity(n.hpp.len());
        for (p, h) in n.hpp.iter().enumerate() {
            let mut h = *h;
            for i in 0..3 {
                h[(i, i)] += damping * h[(i, i)].max(DIAGONAL_FLOOR);
            }
            let inv = h.try_inverse()?;
            let gp = inv * n.gp[p];
            for (a, wa) in &n.hcp[p] {
                let wa_inv = wa * inv;
                rhs.fixed_rows_mut::<6>(6 * a).add_assign(&(wa * gp));
                for (b, wb) in &n.hcp[p] {
                    s.fixed_view_mut::<6, 6>(6 * a, 6 * b)
                        .sub_assign(&(wa_inv * wb.transpose()));
                }
            }
            inverses.push(inv);
        }
        let dc = if n_free > 0 {
            s.cholesky()?.solve(&rhs)
        } else {
            DVector::zeros(0)
        };
        let cams: Vec<Vector6> = (0..n_free)
            .map(|f| dc.fixed_rows::<6>(6 * f).into_owned())
            .collect();
        let robots = inverses
            .iter()
            .enumerate()
            .map(|(p, inv)| {
                let mut g = -n.gp[p];
                for (a, wa) in &n.hcp[p] {
                    g -= wa.transpose() * cams[*a];
                }
                inv * g
            })
            .collect();
        Some((cams, robots))
    }

    fn moved(&self, free: &[Option<usize>], dc: &[Vector6], dp: &[Vector3<f64>]) -> Self {
        let mut next = self.clone();
        for (c, pose) in next.poses_of_cameras.iter_mut().enumerate() {
            if let Some(f) = free[c] {
                let d = &dc[f];
                pose.world_from_camera =
                    Rotation3::new(d.fixed_rows::<3>(0).into_owned()) * pose.world_from_camera;
                pose.centre_m += d.fixed_rows::<3>(3);
            }
        }
        for (robot, d) in next.robots.iter_mut().zip(dp) {
            robot.x_m += d.x;
            robot.y_m += d.y;
            robot.yaw_rad += d.z;
        }
        next
    }

    /// Levenberg–Marquardt from the current estimate. `None` when the start puts a disc behind
    /// its camera.
    pub fn solve(self, max_iterations: usize) -> Option<Solved> {
        let free = self.free_index();
        let n_free = free.iter().flatten().count();
        let mut current = self;
        let mut normal = current.normal(&free, n_free)?;
        let mut damping = INITIAL_DAMPING;
        let mut iterations = 0;
        while iterations < max_iterations && damping < MAX_DAMPING {
            iterations += 1;
            let Some((dc, dp)) = Self::step(&normal, damping) else {
                damping *= 10.0;
                continue;
            };
            let candidate = current.moved(&free, &dc, &dp);
            match candidate.cost() {
                Some(cost) if cost < normal.cost => {
                    let gain = (normal.cost - cost) / normal.cost.max(f64::MIN_POSITIVE);
                    let Some(next) = candidate.normal(&free, n_free) else {
                        damping *= 10.0;
                        continue;
                    };
                    current = candidate;
                    normal = next;
                    damping = (damping * 0.3).max(1e-15);
                    if gain < RELATIVE_COST_TOLERANCE {
                        break;
                    }
                }
                _ => damping *= 10.0,
            }
        }
        let residuals = 2 * current.discs.len();
        let params = 6 * n_free + 3 * current.robots.len();
        let variance_factor = normal.cost / residuals.saturating_sub(params).max(1) as f64;
        let covs = Self::covariances(&normal, variance_factor.max(1.0));
        let covariances = free
            .iter()
            .map(|f| f.and_then(|f| covs.as_ref().map(|c| c[f])))
            .collect();
        Some(Solved {
            poses_of_cameras: current.poses_of_cameras,
            robots: current.robots,
            cost: normal.cost,
            iterations,
            covariances,
            variance_factor,
        })
    }

    /// The free cameras' marginal covariances: the inverse of the undamped Schur complement.
    fn covariances(n: &Normal, scale: f64) -> Option<Vec<Matrix6>> {
        let n_free = n.hcc.len();
        let mut s = DMatrix::<f64>::zeros(6 * n_free, 6 * n_free);
        for (f, h) in n.hcc.iter().enumerate() {
            s.fixed_view_mut::<6, 6>(6 * f, 6 * f).add_assign(h);
        }
        for (p, h) in n.hpp.iter().enumerate() {
            let inv = h.try_inverse()?;
            for (a, wa) in &n.hcp[p] {
                let wa_inv = wa * inv;
                for (b, wb) in &n.hcp[p] {
                    s.fixed_view_mut::<6, 6>(6 * a, 6 * b)
                        .sub_assign(&(wa_inv * wb.transpose()));
                }
            }
        }
        let inv = s.cholesky()?.inverse();
        Some(
            (0..n_free)
                .map(|f| inv.fixed_view::<6, 6>(6 * f, 6 * f).into_owned() * scale)
                .collect(),
        )
    }

    /// Each disc's whitened residual norm at the current estimate (`None`: behind its camera).
    pub fn whitened_norms(&self) -> Vec<Option<f64>> {
        self.discs
            .iter()
            .map(|d| self.residual(d).map(|r| r.norm()))
            .collect()
    }

    /// Each disc's residual in raw pixels at the current estimate.
    pub fn pixel_residuals(&self) -> Vec<Option<f64>> {
        self.discs
            .iter()
            .map(|d| {
                let (world, _) = self.robots[d.pose].disc(&d.arm_m);
                let xc = self.poses_of_cameras[d.camera].camera_point(&world);
                (xc.z >= MIN_DEPTH_M).then(|| {
                    let px = self.cameras[d.camera]
                        .intrinsics
                        .normalized_to_pixel(Vector2::new(xc.x / xc.z, xc.y / xc.z));
                    (px - d.pixel).norm()
                })
            })
            .collect()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use schemas::camera::{Distortion, Intrinsics};

    /// A camera of the paper's room: its intrinsics (scenario paper-test2), no pose.
    pub(crate) fn camera() -> Camera {
        Camera::new(
            "c",
            768,
            576,
            Intrinsics {
                fx: 748.0,
                fy: 759.0,
                cx: 383.5,
                cy: 287.5,
                distortion: Distortion::from_array([-0.18, 0.08, 0.0004, -0.0003, 0.0]),
            },
        )
    }

    #[test]
    fn analytic_jacobians_match_central_differences() {
        let cams = [camera()];
        let bundle = Bundle {
            cameras: &cams,
            poses_of_cameras: vec![CameraPose {
                world_from_camera: Rotation3::new(Vector3::new(2.2, 0.3, -0.4)),
                centre_m: Vector3::new(-1.0, 0.5, 2.6),
            }],
            free: vec![true],
            robots: vec![RobotPose {
                x_m: 0.8,
                y_m: -1.2,
                yaw_rad: 0.7,
                height_m: 0.3,
            }],
            discs: vec![Disc {
                camera: 0,
                pose: 0,
                arm_m: Vector3::new(0.08, 0.05, 0.01),
                pixel: Point2::new(300.0, 200.0),
                whiten: Matrix2::new(2.0, 0.3, 0.0, 1.5),
            }],
            huber_k: 3.0,
        };
        let d = bundle.discs[0];
        let lin = bundle.linear(&d).expect("in front");
        let free = bundle.free_index();
        let h = 1e-6;
        for k in 0..9 {
            let shifted = |sign: f64| {
                let mut dc = vec![Vector6::zeros()];
                let mut dp = vec![Vector3::zeros()];
                if k < 6 {
                    dc[0][k] = sign * h;
                } else {
                    dp[0][k - 6] = sign * h;
                }
                bundle
                    .moved(&free, &dc, &dp)
                    .residual(&d)
                    .expect("in front")
            };
            let numeric = (shifted(1.0) - shifted(-1.0)) / (2.0 * h);
            let analytic = if k < 6 {
                lin.j_cam.column(k).into_owned()
            } else {
                lin.j_robot.column(k - 6).into_owned()
            };
            assert!(
                (numeric - analytic).norm() < 1e-4 * (1.0 + analytic.norm()),
                "parameter {k}: numeric {numeric:?}, analytic {analytic:?}"
            );
        }
    }
}
