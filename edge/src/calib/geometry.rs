//! Plane geometry for calibration: normalised DLT homographies, Zhang's closed-form intrinsics,
//! a pose from a plane homography, and the projection with its Jacobians with respect to the
//! intrinsic parameters and the camera point.
//!
//! Units: pixels for image points, metres for target points; the target plane is z = 0 of the
//! target frame. Intrinsic parameters are indexed by the `FX`…`K3` constants of the camera
//! model's parameter vector (`schemas::camera`, which also owns its Jacobian).

use nalgebra::{
    DMatrix, IsometryMatrix3, Matrix2x3, Matrix3, Point2, Point3, Rotation3, SMatrix, Translation3,
    Vector2, Vector3,
};
use schemas::camera::{Distortion, Intrinsics};

use super::CalibError;

/// The intrinsic parameter vector is the camera model's (`schemas::camera`): indices, size and
/// names, re-exported for the calibration's modules and reports.
pub use schemas::camera::{CX, CY, FX, FY, INTRINSIC_NAMES, K1, K2, K3, N_INTRINSICS, P1, P2};

/// The starting focal length when neither closed form gives a physical one, in units of the
/// image's larger side: 1 is a 53° field of view across it, a middle guess between long and wide
/// lenses that the fit moves wherever the views constrain the focal length.
pub const DEFAULT_FOCAL_PER_SIZE: f64 = 1.0;

/// The cross-product matrix: `skew(a) * b = a × b`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Apply a pose increment `[δω (rad), δt (m)]`: `R ← exp([δω]×)·R`, `t ← t + δt`.
pub fn retract_pose(pose: &IsometryMatrix3<f64>, delta: &[f64]) -> IsometryMatrix3<f64> {
    let (w, dt) = match delta {
        [a, b, c, d, e, f, ..] => (Vector3::new(*a, *b, *c), Vector3::new(*d, *e, *f)),
        _ => return *pose,
    };
    let r = Rotation3::new(w) * pose.rotation;
    // Re-orthonormalise to keep rounding from accumulating over many iterations.
    let r = Rotation3::from_matrix_eps(r.matrix(), 1e-15, 4, r);
    IsometryMatrix3::from_parts(Translation3::from(pose.translation.vector + dt), r)
}

/// A rotation from any 3×3 matrix: the nearest rotation in the Frobenius sense (SVD, det +1).
pub fn nearest_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Some(Rotation3::from_matrix_unchecked(u * d * v_t))
}

/// Hartley's normalisation: centroid to the origin, mean distance √2.
fn normaliser(points: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    let n = points.len() as f64;
    let c = points.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / n;
    let mean = points.iter().map(|p| (p.coords - c).norm()).sum::<f64>() / n;
    if !(mean.is_finite() && mean > 0.0) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean;
    Some(Matrix3::new(
        s,
        0.0,
        -s * c.x,
        0.0,
        s,
        -s * c.y,
        0.0,
        0.0,
        1.0,
    ))
}

/// The plane homography `dst ~ H·src` by the normalised DLT (Hartley & Zisserman, alg. 4.2),
/// from at least four point pairs, no three of them collinear.
pub fn homography(src: &[Point2<f64>], dst: &[Point2<f64>]) -> Result<Matrix3<f64>, CalibError> {
    if src.len() != dst.len() || src.len() < 4 {
        return Err(CalibError::Degenerate {
            what: format!(
                "a homography needs at least 4 point pairs, got {} and {}",
                src.len(),
                dst.len()
            ),
        });
    }
    let degenerate = |what: &str| CalibError::Degenerate { what: what.into() };
    let ts = normaliser(src).ok_or_else(|| degenerate("source points coincide"))?;
    let td = normaliser(dst).ok_or_else(|| degenerate("image points coincide"))?;
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (s, d) in src.iter().zip(dst) {
        let s = ts * s.to_homogeneous();
        let d = td * d.to_homogeneous();
        let (x, y) = (s.x / s.z, s.y / s.z);
        let (u, v) = (d.x / d.z, d.y / d.z);
        let r1 =
            SMatrix::<f64, 1, 9>::from_row_slice(&[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]);
        let r2 =
            SMatrix::<f64, 1, 9>::from_row_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
        ata += r1.transpose() * r1 + r2.transpose() * r2;
    }
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig.eigenvalues.argmin();
    let mut sorted: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    // A one-dimensional null space: the second smallest eigenvalue must stand clear of zero.
    if sorted
        .get(1)
        .is_none_or(|e| *e < 1e-12 * sorted[8].max(1e-300))
    {
        return Err(degenerate(
            "points are collinear: the homography is not unique",
        ));
    }
    let h = eig.eigenvectors.column(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let td_inv = td
        .try_inverse()
        .ok_or_else(|| degenerate("image normalisation is singular"))?;
    let mut hm = td_inv * hn * ts;
    let scale = hm[(2, 2)];
    if scale.abs() > 1e-300 {
        hm /= scale;
    }
    if hm.iter().any(|v| !v.is_finite()) {
        return Err(degenerate("homography is not finite"));
    }
    Ok(hm)
}

/// Zhang's `v_ij` row of the constraint `h_iᵀ·B·h_j` on `b = [B11, B12, B22, B13, B23, B33]`.
fn zhang_row(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (hi, hj) = (h.column(i), h.column(j));
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// Closed-form focal lengths and principal point from plane homographies (Zhang 2000, §3.1),
/// with zero skew imposed: the starting point of the fit, which alone judges whether the views
/// constrain the focal length (`intrinsics::calibrate_intrinsics`). Homographies map target
/// (x, y) in metres to raw pixels. Falls back to OpenCV's initialisation (principal point at the
/// image centre, focal lengths by least squares, |1/f²| as OpenCV takes it) when the closed form
/// is not physical (fewer than three views, noise, distortion), and to
/// [`DEFAULT_FOCAL_PER_SIZE`] × the image's larger side when that is not physical either:
/// nearly fronto-parallel views or strong distortion leave both closed forms to noise, while
/// the fit from a rough start still converges.
pub fn zhang_intrinsics(homographies: &[Matrix3<f64>], width: u32, height: u32) -> Intrinsics {
    // Condition the pixel side: centre the image, scale by its size.
    let s = f64::from(width.max(height));
    let (c0x, c0y) = (
        (f64::from(width) - 1.0) / 2.0,
        (f64::from(height) - 1.0) / 2.0,
    );
    let n = Matrix3::new(
        1.0 / s,
        0.0,
        -c0x / s,
        0.0,
        1.0 / s,
        -c0y / s,
        0.0,
        0.0,
        1.0,
    );
    let hs: Vec<Matrix3<f64>> = homographies
        .iter()
        .map(|h| {
            let m = n * h;
            m / m.column(0).norm().max(m.column(1).norm())
        })
        .collect();
    let plausible = |i: &Intrinsics| {
        i.fx.is_finite()
            && i.fy.is_finite()
            && i.fx > 0.0
            && i.fy > 0.0
            && (i.fx / i.fy - 1.0).abs() < 0.5
            && i.cx > -0.5
            && i.cy > -0.5
            && i.cx < f64::from(width) - 0.5
            && i.cy < f64::from(height) - 0.5
    };
    if hs.len() >= 3 {
        let mut vtv = SMatrix::<f64, 6, 6>::zeros();
        for h in &hs {
            let v12 = SMatrix::<f64, 1, 6>::from_row_slice(&zhang_row(h, 0, 1));
            let v11 = zhang_row(h, 0, 0);
            let v22 = zhang_row(h, 1, 1);
            let d: Vec<f64> = v11.iter().zip(&v22).map(|(a, b)| a - b).collect();
            let vd = SMatrix::<f64, 1, 6>::from_row_slice(&d);
            vtv += v12.transpose() * v12 + vd.transpose() * vd;
        }
        // Zero skew: B12 = 0, weighted to dominate.
        vtv[(1, 1)] += 1e3 * vtv.norm();
        let eig = vtv.symmetric_eigen();
        let (imin, _) = eig.eigenvalues.argmin();
        let b = eig.eigenvectors.column(imin);
        let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
        let den = b11 * b22 - b12 * b12;
        let v0 = (b12 * b13 - b11 * b23) / den;
        let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
        let alpha = (lambda / b11).sqrt();
        let beta = (lambda * b11 / den).sqrt();
        let u0 = -b13 * alpha * alpha / lambda;
        let k = Intrinsics {
            fx: alpha * s,
            fy: beta * s,
            cx: u0 * s + c0x,
            cy: v0 * s + c0y,
            distortion: Distortion::default(),
        };
        if plausible(&k) {
            return k;
        }
    }
    // OpenCV's initIntrinsicParams2D: principal point at the centre, then for a = 1/fx²,
    // b = 1/fy²: h1ᵀωh2 = 0 and h1ᵀωh1 = h2ᵀωh2 with ω = diag(a, b, 1).
    let mut ata = nalgebra::Matrix2::<f64>::zeros();
    let mut atb = Vector2::<f64>::zeros();
    for h in &hs {
        let rows = [
            (
                [h[(0, 0)] * h[(0, 1)], h[(1, 0)] * h[(1, 1)]],
                -h[(2, 0)] * h[(2, 1)],
            ),
            (
                [
                    h[(0, 0)].powi(2) - h[(0, 1)].powi(2),
                    h[(1, 0)].powi(2) - h[(1, 1)].powi(2),
                ],
                -(h[(2, 0)].powi(2) - h[(2, 1)].powi(2)),
            ),
        ];
        for (a, y) in rows {
            let a = Vector2::new(a[0], a[1]);
            ata += a * a.transpose();
            atb += a * y;
        }
    }
    let centred = |fx: f64, fy: f64| Intrinsics {
        fx,
        fy,
        cx: c0x,
        cy: c0y,
        distortion: Distortion::default(),
    };
    let k = ata
        .try_inverse()
        .map(|m| m * atb)
        .map(|ab| centred(s / ab.x.abs().sqrt(), s / ab.y.abs().sqrt()));
    match k {
        Some(k) if plausible(&k) => k,
        _ => centred(DEFAULT_FOCAL_PER_SIZE * s, DEFAULT_FOCAL_PER_SIZE * s),
    }
}

/// The target's pose in the camera from the homography `x ~ H·(X, Y, 1)` between the target
/// plane (metres) and normalised image coordinates (Zhang 2000, §3.1; rotation made orthonormal
/// by SVD). The target is in front of the camera.
pub fn pose_from_homography(
    h_normalized: &Matrix3<f64>,
) -> Result<IsometryMatrix3<f64>, CalibError> {
    let (m1, m2, m3) = (
        h_normalized.column(0).into_owned(),
        h_normalized.column(1).into_owned(),
        h_normalized.column(2).into_owned(),
    );
    let scale = 2.0 / (m1.norm() + m2.norm());
    if !scale.is_finite() {
        return Err(CalibError::Degenerate {
            what: "homography has a null column".into(),
        });
    }
    let sign = if m3.z < 0.0 { -1.0 } else { 1.0 };
    let (r1, r2, t) = (m1 * scale * sign, m2 * scale * sign, m3 * scale * sign);
    let r = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let rot = nearest_rotation(&r).ok_or_else(|| CalibError::Degenerate {
        what: "rotation from homography".into(),
    })?;
    Ok(IsometryMatrix3::from_parts(Translation3::from(t), rot))
}

/// Project a camera-frame point to raw pixels, with `∂(u, v)/∂(intrinsics)` (2×9, columns in the
/// `FX`…`K3` order) and `∂(u, v)/∂(camera point)` (2×3). `None` when the point is not in front.
pub fn project_with_jacobians(
    k: &Intrinsics,
    p: &Point3<f64>,
) -> Option<(Point2<f64>, SMatrix<f64, 2, N_INTRINSICS>, Matrix2x3<f64>)> {
    if !(p.z > 0.0 && p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
        return None;
    }
    let (j_point, n, d) = k.camera_point_jacobian(p);
    Some((
        k.distorted_to_pixel(d),
        k.intrinsics_jacobian(n, d),
        j_point,
    ))
}

/// Covariance of the camera's optical centre in the world (`c = −Rᵀt`) from the 6×6 covariance
/// of its pose `camera_from_world` in the left-perturbation tangent `[δω, δt]`.
pub fn centre_covariance(
    camera_from_world: &IsometryMatrix3<f64>,
    pose_covariance: &DMatrix<f64>,
) -> Matrix3<f64> {
    let rt = camera_from_world.rotation.matrix().transpose();
    let t = camera_from_world.translation.vector;
    // c' = c − Rᵀ[t]×·δω − Rᵀ·δt
    let mut j = SMatrix::<f64, 3, 6>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-rt * skew(&t)));
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rt));
    let mut c = SMatrix::<f64, 6, 6>::zeros();
    for r in 0..6 {
        for col in 0..6 {
            c[(r, col)] = pose_covariance.get((r, col)).copied().unwrap_or(0.0);
        }
    }
    j * c * j.transpose()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn homography_recovers_a_known_projective_map() {
        let h = Matrix3::new(700.0, 30.0, 300.0, -20.0, 650.0, 200.0, 0.1, -0.2, 1.0);
        let src: Vec<Point2<f64>> = (0..20)
            .map(|i| Point2::new((i % 5) as f64 * 0.1, (i / 5) as f64 * 0.1))
            .collect();
        let dst: Vec<Point2<f64>> = src
            .iter()
            .map(|p| Point2::from_homogeneous(h * p.to_homogeneous()).unwrap())
            .collect();
        let est = homography(&src, &dst).unwrap();
        assert!((est - h).abs().max() < 1e-6 * h.abs().max(), "{est}");
    }

    #[test]
    fn homography_refuses_collinear_points() {
        let src: Vec<Point2<f64>> = (0..6).map(|i| Point2::new(i as f64, 0.0)).collect();
        let dst = src.clone();
        assert!(matches!(
            homography(&src, &dst),
            Err(CalibError::Degenerate { .. })
        ));
    }

    #[test]
    fn projection_jacobians_match_finite_differences() {
        let k = crate::calib::fixtures::lab_intrinsics();
        let a = k.to_params();
        for p in [Point3::new(0.3, -0.2, 1.5), Point3::new(-0.4, 0.35, 1.0)] {
            let (_, ji, jp) = project_with_jacobians(&k, &p).unwrap();
            for c in 0..N_INTRINSICS {
                // A pixel is linear in each intrinsic, so the step only sets the rounding
                // error: not below 1e-6 even where the parameter is zero.
                let h = 1e-6 * a[c].abs().max(1.0);
                let (mut ap, mut am) = (a, a);
                ap[c] += h;
                am[c] -= h;
                let up = project_with_jacobians(&Intrinsics::from_params(&ap), &p)
                    .unwrap()
                    .0;
                let um = project_with_jacobians(&Intrinsics::from_params(&am), &p)
                    .unwrap()
                    .0;
                let num = (up - um) / (2.0 * h);
                for r in 0..2 {
                    let tol = 1e-6 * (1.0 + ji[(r, c)].abs());
                    assert!(
                        (num[r] - ji[(r, c)]).abs() < tol,
                        "{} row {r}",
                        INTRINSIC_NAMES[c]
                    );
                }
            }
            for c in 0..3 {
                let mut dp = Vector3::zeros();
                dp[c] = 1e-7;
                let up = project_with_jacobians(&k, &(p + dp)).unwrap().0;
                let um = project_with_jacobians(&k, &(p - dp)).unwrap().0;
                let num = (up - um) / 2e-7;
                for r in 0..2 {
                    assert!((num[r] - jp[(r, c)]).abs() < 1e-4 * (1.0 + jp[(r, c)].abs()));
                }
            }
        }
    }

    #[test]
    fn pose_from_homography_recovers_the_target_pose() {
        let truth = IsometryMatrix3::from_parts(
            Translation3::new(-0.1, 0.05, 1.2),
            Rotation3::new(Vector3::new(0.3, -0.2, 0.1)),
        );
        let src: Vec<Point2<f64>> = (0..12)
            .map(|i| Point2::new((i % 4) as f64 * 0.05, (i / 4) as f64 * 0.05))
            .collect();
        let dst: Vec<Point2<f64>> = src
            .iter()
            .map(|p| {
                let c = truth * Point3::new(p.x, p.y, 0.0);
                Point2::new(c.x / c.z, c.y / c.z)
            })
            .collect();
        let pose = pose_from_homography(&homography(&src, &dst).unwrap()).unwrap();
        assert!((pose.translation.vector - truth.translation.vector).norm() < 1e-9);
        assert!(
            (pose.rotation.matrix() - truth.rotation.matrix())
                .abs()
                .max()
                < 1e-9
        );
    }

    #[test]
    fn retract_applies_a_left_rotation_increment() {
        let pose = IsometryMatrix3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            Rotation3::new(Vector3::new(0.1, 0.2, 0.3)),
        );
        let p = retract_pose(&pose, &[0.01, -0.02, 0.03, 0.1, 0.0, -0.1]);
        let expect = Rotation3::new(Vector3::new(0.01, -0.02, 0.03)) * pose.rotation;
        assert!((p.rotation.matrix() - expect.matrix()).abs().max() < 1e-12);
        assert!((p.translation.vector - Vector3::new(1.1, 2.0, 2.9)).norm() < 1e-12);
    }
}
