//! Maximum-likelihood triangulation of one point from N ≥ 2 calibrated cameras (the default
//! method; the paper's §4.1 says more than two cameras follow "a similar process").
//!
//! Minimises Σ_k r_kᵀ Σ_k⁻¹ r_k, r_k = project_k(X) − z_k, over the world point X (metres),
//! with z_k the raw pixel centroid and Σ_k its 2×2 covariance (px²): the reprojection error in
//! the raw image, where the covariances are given, through the full camera model (distortion
//! included). Start: the point nearest all rays in the least-squares sense (linear); then
//! Levenberg–Marquardt (`lsq`). Covariance: the inverse of the information
//! matrix Σ_k J_kᵀ Σ_k⁻¹ J_k at the solution (m²).

use lsq::{Normal, Problem, Settings};
use nalgebra::{Matrix3, Point3, U3, Vector3};

use super::{LocalizeError, MIN_DEPTH_M, MIN_PARALLAX_RAD, PointEstimate, PointView, information};

/// Levenberg–Marquardt from the linear start, which is within a fraction of a pixel: little
/// damping, converged in 3–5 steps.
const SETTINGS: Settings = Settings {
    max_iterations: 50,
    initial_damping: 1e-6,
    accept_factor: 0.1,
    reject_factor: 10.0,
    min_damping: 1e-12,
    max_damping: 1e12,
    // Metres: far below any centroid noise (0.05 px at 8 m ≈ 0.4 mm).
    step_tolerance: 1e-13,
    // Once converged, the steps the rounding of χ² leaves promise less than this.
    relative_cost_tolerance: 1e-12,
};

struct Prepared<'a> {
    view: &'a PointView<'a>,
    info: nalgebra::Matrix2<f64>,
}

/// The reprojection error of one world point in every view, as a least-squares problem.
struct Triangulation<'p, 'v> {
    prepared: &'p [Prepared<'v>],
    point: Point3<f64>,
}

impl Problem for Triangulation<'_, '_> {
    type Dim = U3;
    type Error = LocalizeError;

    fn linearize(&self) -> Result<Normal<U3>, LocalizeError> {
        let (chi2, h, g) = cost_at(self.prepared, &self.point)?;
        Ok(Normal {
            jtj: h,
            jtr: g,
            cost: chi2,
            residuals: 2 * self.prepared.len(),
        })
    }

    fn cost(&self) -> Option<f64> {
        self.prepared.iter().try_fold(0.0, |chi2, p| {
            let r = p.view.camera.project(&self.point).ok()? - p.view.centroid.pixel;
            Some(chi2 + r.dot(&(p.info * r)))
        })
    }

    fn retract(&self, delta: &Vector3<f64>) -> Self {
        Triangulation {
            prepared: self.prepared,
            point: self.point + delta,
        }
    }
}

/// The point seen by every view, with its covariance. Errors: fewer than two views, a bad
/// pixel or covariance, a camera without extrinsics, rays within [`MIN_PARALLAX_RAD`] of
/// parallel, a solution behind (or within [`MIN_DEPTH_M`] of) a camera.
pub fn triangulate(views: &[PointView]) -> Result<PointEstimate, LocalizeError> {
    if views.len() < 2 {
        return Err(LocalizeError::WrongViewCount {
            method: "triangulation",
            needed: "at least 2",
            got: views.len(),
        });
    }
    let mut prepared = Vec::with_capacity(views.len());
    let mut rays = Vec::with_capacity(views.len());
    for view in views {
        let info = information(view)?;
        let ray = view
            .camera
            .pixel_to_ray(view.centroid.pixel)
            .map_err(|e| LocalizeError::camera(view.camera, e))?;
        prepared.push(Prepared { view, info });
        rays.push(ray);
    }

    // Parallax: the widest angle between any two rays.
    let mut widest: f64 = 0.0;
    for (i, a) in rays.iter().enumerate() {
        for b in &rays[i + 1..] {
            let angle = a
                .direction
                .cross(&b.direction)
                .norm()
                .atan2(a.direction.dot(&b.direction));
            widest = widest.max(angle);
        }
    }
    if widest < MIN_PARALLAX_RAD {
        return Err(LocalizeError::NearlyParallel {
            angle_deg: widest.to_degrees(),
            min_deg: MIN_PARALLAX_RAD.to_degrees(),
        });
    }

    // Linear start: argmin Σ |(I − d dᵀ)(X − o)|².
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for ray in &rays {
        let d = ray.direction.into_inner();
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        b += p * ray.origin.coords;
    }
    let start =
        a.try_inverse()
            .map(|inv| Point3::from(inv * b))
            .ok_or(LocalizeError::Singular {
                what: "linear triangulation",
            })?;
    check_depths(&prepared, &start)?;

    let solution = lsq::solve(
        Triangulation {
            prepared: &prepared,
            point: start,
        },
        &SETTINGS,
    )?;
    let point = solution.problem.point;
    check_depths(&prepared, &point)?;
    let cov_m2 = solution
        .inverse_information()
        .ok_or(LocalizeError::Singular {
            what: "triangulation",
        })?;
    Ok(PointEstimate {
        point,
        cov_m2,
        chi2: solution.normal.cost,
        dof: 2 * views.len() - 3,
    })
}

fn check_depths(prepared: &[Prepared], x: &Point3<f64>) -> Result<(), LocalizeError> {
    for p in prepared {
        let cam = p.view.camera;
        let pose = cam.pose().map_err(|e| LocalizeError::camera(cam, e))?;
        let depth_m = (pose * x).z;
        if depth_m.is_nan() || depth_m < MIN_DEPTH_M {
            return Err(LocalizeError::BehindCamera {
                camera: cam.name.clone(),
                depth_m,
            });
        }
    }
    Ok(())
}

/// χ², the information matrix JᵀWJ and the gradient JᵀWr at X.
fn cost_at(
    prepared: &[Prepared],
    x: &Point3<f64>,
) -> Result<(f64, Matrix3<f64>, Vector3<f64>), LocalizeError> {
    let mut chi2 = 0.0;
    let mut h = Matrix3::zeros();
    let mut g = Vector3::zeros();
    for p in prepared {
        let cam = p.view.camera;
        let (pixel, j) = cam
            .project_with_jacobian(x)
            .map_err(|e| LocalizeError::camera(cam, e))?;
        let r = pixel - p.view.centroid.pixel;
        let wj = p.info * j;
        chi2 += r.dot(&(p.info * r));
        h += j.transpose() * wj;
        g += wj.transpose() * r;
    }
    Ok((chi2, h, g))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::super::synthetic::{paper_camera, paper_cameras};
    use super::super::{Centroid, triangulate_paper};
    use super::*;
    use nalgebra::{Matrix2, Point2};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};
    use schemas::camera::{Camera, Distortion};

    fn exact_views<'a>(cams: &'a [Camera], p: &Point3<f64>, sigma: f64) -> Vec<PointView<'a>> {
        cams.iter()
            .map(|c| PointView {
                camera: c,
                centroid: Centroid::isotropic(c.project(p).unwrap(), sigma),
            })
            .collect()
    }

    #[test]
    fn zero_noise_gives_the_true_point_to_a_nanometre() {
        let cams = paper_cameras();
        for &(x, y, z) in &[
            (1.2, -0.7, 0.3),
            (0.0, 0.0, 0.3),
            (2.8, -1.6, 0.3),
            (0.5, -2.0, 1.0),
        ] {
            let p = Point3::new(x, y, z);
            for n in [2, 3] {
                let est = triangulate(&exact_views(&cams[..n], &p, 0.05)).unwrap();
                assert!((est.point - p).norm() < 1e-9, "{p} with {n}: {}", est.point);
                assert!(est.chi2 < 1e-12);
                assert_eq!(est.dof, 2 * n - 3);
            }
        }
    }

    #[test]
    fn rejects_nearly_parallel_rays() {
        let d = Distortion::default();
        let cams = [
            paper_camera("a", [-1.8, 1.8, 2.6], d),
            paper_camera("b", [-1.78, 1.8, 2.6], d),
        ];
        let e = triangulate(&exact_views(&cams, &Point3::new(1.4, -0.8, 0.3), 0.05)).unwrap_err();
        assert!(matches!(e, LocalizeError::NearlyParallel { .. }), "{e}");
    }

    #[test]
    fn rejects_a_point_behind_a_camera() {
        // Two cameras facing each other across the point; the second one's pixel is its image of
        // a point behind the first camera, so the rays meet behind camera a.
        let cams = paper_cameras();
        let behind = Point3::new(-3.0, 3.0, 3.0);
        let c2 = &cams[1];
        // A point on c1's optical axis behind c1 is not projectable by c1: take c1's mirrored
        // pixel instead (the ray through the point reflected through c1's centre).
        let c1 = &cams[0];
        let centre = c1.centre_in_world().unwrap();
        let mirrored = centre + (centre - behind);
        let views = [
            PointView {
                camera: c1,
                centroid: Centroid::isotropic(c1.project(&mirrored).unwrap(), 0.05),
            },
            PointView {
                camera: c2,
                centroid: Centroid::isotropic(c2.project(&behind).unwrap(), 0.05),
            },
        ];
        let e = triangulate(&views).unwrap_err();
        assert!(matches!(e, LocalizeError::BehindCamera { .. }), "{e}");
    }

    #[test]
    fn refuses_one_view_and_a_camera_without_extrinsics() {
        let cams = paper_cameras();
        let p = Point3::new(1.0, -1.0, 0.3);
        let v = exact_views(&cams, &p, 0.05);
        assert!(matches!(
            triangulate(&v[..1]),
            Err(LocalizeError::WrongViewCount { got: 1, .. })
        ));
        let mut bare = cams[1].clone();
        bare.camera_from_world = None;
        let views = [
            v[0],
            PointView {
                camera: &bare,
                centroid: v[1].centroid,
            },
        ];
        let e = triangulate(&views).unwrap_err();
        assert!(e.to_string().contains("no extrinsics"), "{e}");
    }

    #[test]
    fn refuses_a_covariance_that_is_not_positive_definite_or_a_nan_pixel() {
        let cams = paper_cameras();
        let mut v = exact_views(&cams, &Point3::new(1.0, -1.0, 0.3), 0.05);
        v[1].centroid.cov_px2 = Matrix2::new(0.01, 0.0, 0.0, 0.0);
        assert!(matches!(
            triangulate(&v),
            Err(LocalizeError::BadCovariance { .. })
        ));
        v[1].centroid.cov_px2 = Matrix2::identity();
        v[1].centroid.pixel = Point2::new(f64::NAN, 3.0);
        assert!(matches!(
            triangulate(&v),
            Err(LocalizeError::PixelNotFinite { .. })
        ));
    }

    /// Mean squared error over the same noisy frames, for a subset of cameras.
    fn mse(cams: &[Camera], subset: &[usize], sigmas: &[f64], p: &Point3<f64>, seed: u64) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let trials = 400;
        let mut sum = 0.0;
        for _ in 0..trials {
            let noisy: Vec<PointView> = cams
                .iter()
                .zip(sigmas)
                .map(|(c, &s)| {
                    let px = c.project(p).unwrap();
                    let n = Point2::new(
                        px.x + s * unit.sample(&mut rng),
                        px.y + s * unit.sample(&mut rng),
                    );
                    PointView {
                        camera: c,
                        centroid: Centroid::isotropic(n, s),
                    }
                })
                .collect();
            let chosen: Vec<PointView> = subset.iter().map(|&i| noisy[i]).collect();
            sum += (triangulate(&chosen).unwrap().point - p).norm_squared();
        }
        sum / trials as f64
    }

    #[test]
    fn three_cameras_are_at_least_as_accurate_as_the_best_two() {
        let cams = paper_cameras();
        let sigmas = [0.05, 0.08, 0.12];
        for (i, &(x, y)) in [(1.2, -0.7), (0.2, 0.4), (2.6, -2.0)].iter().enumerate() {
            let p = Point3::new(x, y, 0.3);
            let seed = 7 + i as u64;
            let three = mse(&cams, &[0, 1, 2], &sigmas, &p, seed);
            let best_two = [[0, 1], [0, 2], [1, 2]]
                .iter()
                .map(|pair| mse(&cams, pair, &sigmas, &p, seed))
                .fold(f64::INFINITY, f64::min);
            assert!(
                three <= best_two,
                "{p}: three cameras {:.4} mm rms, best two {:.4} mm",
                three.sqrt() * 1e3,
                best_two.sqrt() * 1e3
            );
        }
    }

    #[test]
    fn agrees_with_the_paper_method_when_both_cameras_err_alike() {
        // Two cameras placed symmetrically about the point, same distance and height, same
        // centroid noise: eq. 29 gives the midpoint of the two closest points, which is then the
        // maximum-likelihood point up to second-order terms.
        let d = Distortion::default();
        let target = Point3::new(1.4, -0.8, 0.3);
        let cams = [
            paper_camera("a", [1.4 - 3.0, -0.8 + 2.0, 2.6], d),
            paper_camera("b", [1.4 + 3.0, -0.8 + 2.0, 2.6], d),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let unit = Normal::new(0.0, 0.2).unwrap();
        let (mut worst_ratio, mut sum_err): (f64, f64) = (0.0, 0.0);
        for _ in 0..200 {
            let v: Vec<PointView> = cams
                .iter()
                .map(|c| {
                    let px = c.project(&target).unwrap();
                    PointView {
                        camera: c,
                        centroid: Centroid::isotropic(
                            Point2::new(px.x + unit.sample(&mut rng), px.y + unit.sample(&mut rng)),
                            0.2,
                        ),
                    }
                })
                .collect();
            let ml = triangulate(&v).unwrap();
            let paper = triangulate_paper(&v[0], &v[1]).unwrap();
            let err = (ml.point - target).norm();
            let diff = (ml.point - paper.estimate.point).norm();
            sum_err += err;
            worst_ratio = worst_ratio.max(diff / err);
        }
        // The two estimates differ by under 2 % of the error itself (0.2 px noise).
        assert!(
            worst_ratio < 0.02,
            "paper and ML differ by up to {:.2} % of the error (mean error {:.3} mm)",
            worst_ratio * 100.0,
            sum_err / 200.0 * 1e3
        );
    }

    #[test]
    fn covariance_matches_the_scatter_of_noisy_triangulations() {
        let cams = paper_cameras();
        let p = Point3::new(1.8, -1.1, 0.3);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let sigma = 0.1;
        let unit = Normal::new(0.0, sigma).unwrap();
        let n = 2000;
        let mut nees = 0.0;
        for _ in 0..n {
            let v: Vec<PointView> = cams
                .iter()
                .map(|c| {
                    let px = c.project(&p).unwrap();
                    PointView {
                        camera: c,
                        centroid: Centroid::isotropic(
                            Point2::new(px.x + unit.sample(&mut rng), px.y + unit.sample(&mut rng)),
                            sigma,
                        ),
                    }
                })
                .collect();
            let est = triangulate(&v).unwrap();
            let e = est.point - p;
            nees += e.dot(&(est.cov_m2.try_inverse().unwrap() * e));
        }
        let mean = nees / n as f64;
        // Mean of χ²(3) over 2000 samples: 3 ± 3·0.032 (1σ); allow 4σ.
        assert!((mean - 3.0).abs() < 0.39, "mean NEES {mean}");
    }
}
