//! The paper's two-camera method (§4.1, eq. 20–33).
//!
//! Each camera k's ray is P_k = λ_k·d_k + o_k with d_k = R_kᵀ·(x_k, y_k, 1) (eq. 20–22; (x, y)
//! the undistorted normalized coordinates of the raw centroid, o_k = −R_kᵀT_k the optical
//! centre, λ_k the depth along the camera's axis, metres). The depths solve
//! [d_i, −d_j]·(λ_i, λ_j)ᵀ = o_j − o_i in the least-squares sense (eq. 23–26), giving the closest
//! points P_i, P_j of the two rays. Their covariances C_k (eq. 28, m²) come from the pixel
//! covariances through the Jacobians of P_k with respect to all four pixel coordinates (eq.
//! 30–33: λ_k depends on both cameras' pixels, so the chain runs through eq. 26). The point is
//! the minimiser of eq. 27, Σ_k (P − P_k)ᵀ C_k⁻¹ (P − P_k), with the inverses taken by SVD
//! (pseudo-inverse, the paper's remedy for the singular case).
//!
//! Two departures from the printed text, both in PAPER.md: eq. 29 as printed weights each
//! point by its *own* variance (σ²_Xi·X_i + σ²_Xj·X_j)/(σ²_Xi + σ²_Xj), which maximises rather
//! than minimises eq. 27 (the minimiser weights by the *other* point's variance); and eq. 31
//! treats λ_k as independent of (u_k, v_k), which it is not. Here eq. 27 is minimised exactly,
//! with the full 3×3 C_k of eq. 28, and the chain rule is followed through eq. 26. The reported
//! covariance of P is propagated from the four pixel coordinates through the whole method.

use nalgebra::{Matrix3, Matrix3x4, Matrix4, Point3, Vector2, Vector3};

use super::{
    LocalizeError, MIN_DEPTH_M, MIN_PARALLAX_RAD, PointEstimate, PointView, information,
    ray_direction_jacobian,
};

/// Relative tolerance of the SVD pseudo-inverse: singular values below this times the largest
/// are treated as zero (the singular case of eq. 33).
const PINV_RELATIVE_TOLERANCE: f64 = 1e-12;

/// The paper method's result: the fused point, and the two closest points with their
/// covariances (eq. 26, 28).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperPoint {
    /// The point of eq. 27 with its propagated covariance; `chi2` is the reprojection χ² at it
    /// (1 degree of freedom).
    pub estimate: PointEstimate,
    /// P_i, P_j: the closest points on the two rays (eq. 22, 26).
    pub closest: [Point3<f64>; 2],
    /// C_i, C_j (eq. 28), m².
    pub closest_cov_m2: [Matrix3<f64>; 2],
    /// λ_i, λ_j: depths along each camera's axis, metres.
    pub depths_m: [f64; 2],
}

/// One point from two cameras by the paper's method.
pub fn triangulate_paper(a: &PointView, b: &PointView) -> Result<PaperPoint, LocalizeError> {
    if a.camera.name == b.camera.name {
        return Err(LocalizeError::DuplicateCamera {
            camera: a.camera.name.clone(),
        });
    }
    let info = [information(a)?, information(b)?];
    let views = [a, b];
    let mut o = [Point3::origin(); 2];
    let mut d = [Vector3::zeros(); 2];
    let mut dd = [nalgebra::Matrix3x2::zeros(); 2];
    for k in 0..2 {
        let cam = views[k].camera;
        o[k] = cam
            .centre_in_world()
            .map_err(|e| LocalizeError::camera(cam, e))?;
        (d[k], dd[k]) = ray_direction_jacobian(cam, views[k].centroid.pixel)?;
    }
    let angle = d[0].cross(&d[1]).norm().atan2(d[0].dot(&d[1]));
    if angle < MIN_PARALLAX_RAD {
        return Err(LocalizeError::NearlyParallel {
            angle_deg: angle.to_degrees(),
            min_deg: MIN_PARALLAX_RAD.to_degrees(),
        });
    }

    // Eq. 24–26: A·(λ_i, λ_j)ᵀ = T with A = [d_i, −d_j], T = o_j − o_i.
    let a_mat = nalgebra::Matrix3x2::from_columns(&[d[0], -d[1]]);
    let t = o[1] - o[0];
    let n = a_mat.transpose() * a_mat;
    let n_inv = n.try_inverse().ok_or(LocalizeError::Singular {
        what: "two-ray least-squares (eq. 26)",
    })?;
    let lambda: Vector2<f64> = n_inv * a_mat.transpose() * t;
    for k in 0..2 {
        if lambda[k].is_nan() || lambda[k] < MIN_DEPTH_M {
            return Err(LocalizeError::BehindCamera {
                camera: views[k].camera.name.clone(),
                depth_m: lambda[k],
            });
        }
    }
    let p = [o[0] + d[0] * lambda[0], o[1] + d[1] * lambda[1]];
    let residual = t - a_mat * lambda;

    // Jacobians of P_i, P_j w.r.t. q = (u_i, v_i, u_j, v_j) (eq. 30–32, chain rule through 26).
    let mut jp = [Matrix3x4::zeros(); 2];
    for c in 0..4 {
        let (k, col) = (c / 2, c % 2);
        let mut dd_c = [Vector3::zeros(); 2];
        dd_c[k] = dd[k].column(col).into_owned();
        let da = nalgebra::Matrix3x2::from_columns(&[dd_c[0], -dd_c[1]]);
        let dlambda = n_inv * (da.transpose() * residual - a_mat.transpose() * da * lambda);
        for m in 0..2 {
            let dp = d[m] * dlambda[m] + dd_c[m] * lambda[m];
            jp[m].set_column(c, &dp);
        }
    }
    let mut sigma = Matrix4::zeros();
    sigma
        .fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&a.centroid.cov_px2);
    sigma
        .fixed_view_mut::<2, 2>(2, 2)
        .copy_from(&b.centroid.cov_px2);
    let c = [
        jp[0] * sigma * jp[0].transpose(),
        jp[1] * sigma * jp[1].transpose(),
    ];

    // Eq. 27: P = (W_i + W_j)⁻¹ (W_i P_i + W_j P_j), W_k = C_k⁺ by SVD.
    let w = [pinv(&c[0])?, pinv(&c[1])?];
    let m = pinv(&(w[0] + w[1]))?;
    let point = Point3::from(m * (w[0] * p[0].coords + w[1] * p[1].coords));
    let j_point = m * (w[0] * jp[0] + w[1] * jp[1]);
    let cov = j_point * sigma * j_point.transpose();

    let mut chi2 = 0.0;
    for k in 0..2 {
        let cam = views[k].camera;
        let px = cam
            .project(&point)
            .map_err(|e| LocalizeError::camera(cam, e))?;
        let r = px - views[k].centroid.pixel;
        chi2 += r.dot(&(info[k] * r));
    }
    Ok(PaperPoint {
        estimate: PointEstimate {
            point,
            cov_m2: 0.5 * (cov + cov.transpose()),
            chi2,
            dof: 1,
        },
        closest: p,
        closest_cov_m2: c,
        depths_m: [lambda[0], lambda[1]],
    })
}

/// Moore–Penrose pseudo-inverse of a symmetric 3×3 matrix by SVD.
fn pinv(m: &Matrix3<f64>) -> Result<Matrix3<f64>, LocalizeError> {
    let svd = m.svd(true, true);
    let largest = svd.singular_values.max();
    if !(largest > 0.0 && largest.is_finite()) {
        return Err(LocalizeError::Singular {
            what: "closest-point covariance (eq. 28)",
        });
    }
    svd.pseudo_inverse(largest * PINV_RELATIVE_TOLERANCE)
        .map_err(|_| LocalizeError::Singular {
            what: "closest-point covariance (eq. 28)",
        })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::super::Centroid;
    use super::super::synthetic::paper_cameras;
    use super::*;
    use nalgebra::Point2;

    #[test]
    fn zero_noise_gives_the_true_point_and_both_closest_points_on_it() {
        let cams = paper_cameras();
        for &(x, y, z) in &[(1.2, -0.7, 0.3), (0.0, 0.0, 0.3), (2.8, -1.6, 0.3)] {
            let p = Point3::new(x, y, z);
            let v: Vec<PointView> = cams[..2]
                .iter()
                .map(|c| PointView {
                    camera: c,
                    centroid: Centroid::isotropic(c.project(&p).unwrap(), 0.05),
                })
                .collect();
            let r = triangulate_paper(&v[0], &v[1]).unwrap();
            assert!((r.estimate.point - p).norm() < 1e-9);
            assert!((r.closest[0] - p).norm() < 1e-9 && (r.closest[1] - p).norm() < 1e-9);
            for (cam, depth_m) in cams.iter().zip(r.depths_m) {
                let depth = (cam.pose().unwrap() * p).z;
                assert!((depth_m - depth).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn closest_point_jacobian_matches_finite_differences() {
        let cams = paper_cameras();
        let p = Point3::new(1.5, -1.2, 0.3);
        // Off-ray pixels so that the rays are skew and the residual of eq. 26 is not zero.
        let px = [
            cams[0].project(&p).unwrap() + nalgebra::Vector2::new(0.7, -0.4),
            cams[1].project(&p).unwrap() + nalgebra::Vector2::new(-0.5, 0.9),
        ];
        let view = |q: [Point2<f64>; 2], k: usize| PointView {
            camera: &cams[k],
            centroid: Centroid::isotropic(q[k], 1.0),
        };
        // With unit isotropic covariances, C_k = J_k J_kᵀ: compare against numerical J_k.
        let r = triangulate_paper(&view(px, 0), &view(px, 1)).unwrap();
        let h = 1e-5;
        let mut num = [Matrix3x4::<f64>::zeros(); 2];
        for c in 0..4 {
            let (k, axis) = (c / 2, c % 2);
            let mut plus = px;
            let mut minus = px;
            plus[k][axis] += h;
            minus[k][axis] -= h;
            let fp = triangulate_paper(&view(plus, 0), &view(plus, 1))
                .unwrap()
                .closest;
            let fm = triangulate_paper(&view(minus, 0), &view(minus, 1))
                .unwrap()
                .closest;
            for m in 0..2 {
                num[m].set_column(c, &((fp[m] - fm[m]) / (2.0 * h)));
            }
        }
        for (m, (j, c)) in num.iter().zip(&r.closest_cov_m2).enumerate() {
            let c_num = j * j.transpose();
            let err = (c_num - c).abs().max();
            assert!(err < 1e-6 * c.abs().max(), "C_{m}: {err:e}");
        }
    }

    #[test]
    fn eq_29_as_printed_is_less_accurate_than_the_minimum_of_eq_27() {
        // Eq. 29 as printed weights each closest point by its own variance; the minimiser of
        // eq. 27 (what triangulate_paper computes) weights by the other's. With one camera five
        // times noisier than the other, the printed form errs more.
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let cams = paper_cameras();
        let p = Point3::new(1.5, -1.2, 0.3);
        let sigmas = [0.05, 0.25];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(29);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let (mut ours, mut printed) = (0.0, 0.0);
        let n = 500;
        for _ in 0..n {
            let v: Vec<PointView> = (0..2)
                .map(|k| {
                    let px = cams[k].project(&p).unwrap();
                    let s = sigmas[k];
                    PointView {
                        camera: &cams[k],
                        centroid: Centroid::isotropic(
                            Point2::new(
                                px.x + s * unit.sample(&mut rng),
                                px.y + s * unit.sample(&mut rng),
                            ),
                            s,
                        ),
                    }
                })
                .collect();
            let r = triangulate_paper(&v[0], &v[1]).unwrap();
            let [pi, pj] = r.closest;
            let [ci, cj] = r.closest_cov_m2;
            let eq29 = Point3::from(Vector3::from_fn(|a, _| {
                (ci[(a, a)] * pi[a] + cj[(a, a)] * pj[a]) / (ci[(a, a)] + cj[(a, a)])
            }));
            ours += (r.estimate.point - p).norm_squared();
            printed += (eq29 - p).norm_squared();
        }
        let (ours, printed) = ((ours / n as f64).sqrt(), (printed / n as f64).sqrt());
        println!(
            "RMS error: eq. 27 minimised {:.4} mm, eq. 29 as printed {:.4} mm",
            ours * 1e3,
            printed * 1e3
        );
        // 500 draws: each RMS is good to about 3 %, so a 10 % margin is over 3σ.
        assert!(printed > 1.1 * ours, "{printed} vs {ours}");
    }

    #[test]
    fn weights_the_better_camera_more() {
        // Camera 0 ten times more precise: the fused point lies next to its closest point.
        let cams = paper_cameras();
        let p = Point3::new(1.5, -1.2, 0.3);
        let px0 = cams[0].project(&p).unwrap() + nalgebra::Vector2::new(0.05, 0.0);
        let px1 = cams[1].project(&p).unwrap() + nalgebra::Vector2::new(0.5, -0.5);
        let a = PointView {
            camera: &cams[0],
            centroid: Centroid::isotropic(px0, 0.05),
        };
        let b = PointView {
            camera: &cams[1],
            centroid: Centroid::isotropic(px1, 0.5),
        };
        let r = triangulate_paper(&a, &b).unwrap();
        let to_0 = (r.estimate.point - r.closest[0]).norm();
        let to_1 = (r.estimate.point - r.closest[1]).norm();
        assert!(to_0 < 0.1 * to_1, "to P_i {to_0}, to P_j {to_1}");
    }
}
