//! One camera on the beacon's known plane (§4.2).
//!
//! The robot moves on the floor (Z = 0) and each disc of its beacon sits at a known height h
//! above it (the design's z, metres), so a disc lies on the horizontal plane Z = h: its ray
//! X = o + λ·d (d = Rᵀ·(x, y, 1), eq. 30) meets that plane at λ = (h − o_Z)/d_Z, which is eq. 30
//! with Z_k replaced by the plane's height, as the paper says. Intersecting with the floor
//! instead (Z = 0) would push every point away from the camera by h·(horizontal range)/(camera
//! height − h): at the paper's 2.6 m cameras and a 0.3 m beacon, 13 % of the range.
//!
//! The (x, y) covariance (m²) is the pixel covariance through ∂(X, Y)/∂(u, v).

use nalgebra::{Matrix2, Point3, Vector2};

use super::{LocalizeError, MIN_DEPTH_M, PointView, information, ray_direction_jacobian};

/// A ray meeting the plane at less than this angle is refused: at 1° the along-ray error is
/// 57 times the lateral one (the same reasoning as [`super::MIN_PARALLAX_RAD`]).
pub const MIN_GRAZING_RAD: f64 = 1.0 * std::f64::consts::PI / 180.0;

/// A point on a horizontal plane: position (z = the plane's height), covariance of (x, y), and
/// when several cameras were fused, the χ² of their disagreement and its degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanePoint {
    pub point: Point3<f64>,
    pub cov_xy_m2: Matrix2<f64>,
    pub chi2: f64,
    pub dof: usize,
}

/// Where the ray of one centroid meets the plane Z = `plane_z_m`.
pub fn intersect_plane(view: &PointView, plane_z_m: f64) -> Result<PlanePoint, LocalizeError> {
    let cam = view.camera;
    information(view)?;
    let o = cam
        .centre_in_world()
        .map_err(|e| LocalizeError::camera(cam, e))?;
    let (d, dd) = ray_direction_jacobian(cam, view.centroid.pixel)?;
    let misses = || LocalizeError::MissesPlane {
        camera: cam.name.clone(),
        plane_z_m,
    };
    if !plane_z_m.is_finite() || d.z.abs() < d.norm() * MIN_GRAZING_RAD.sin() {
        return Err(misses());
    }
    let lambda = (plane_z_m - o.z) / d.z;
    if lambda <= 0.0 {
        return Err(misses());
    }
    if lambda < MIN_DEPTH_M {
        return Err(LocalizeError::BehindCamera {
            camera: cam.name.clone(),
            depth_m: lambda,
        });
    }
    let point = o + d * lambda;
    // dX = λ (dd − d dd_z / d_z): the point slides along the plane.
    let j3 = (dd - d * dd.row(2) / d.z) * lambda;
    let j: Matrix2<f64> = j3.fixed_view::<2, 2>(0, 0).into_owned();
    let cov = j * view.centroid.cov_px2 * j.transpose();
    Ok(PlanePoint {
        point: Point3::new(point.x, point.y, plane_z_m),
        cov_xy_m2: 0.5 * (cov + cov.transpose()),
        chi2: 0.0,
        dof: 0,
    })
}

/// Several cameras' plane points of one disc, fused by their information (inverse covariance).
pub fn fuse_plane(points: &[PlanePoint]) -> Result<PlanePoint, LocalizeError> {
    match points {
        [] => Err(LocalizeError::WrongViewCount {
            method: "the plane method",
            needed: "at least 1",
            got: 0,
        }),
        [one] => Ok(*one),
        _ => {
            let singular = LocalizeError::Singular {
                what: "plane point",
            };
            let mut info = Matrix2::zeros();
            let mut rhs = Vector2::zeros();
            let mut weights = Vec::with_capacity(points.len());
            for p in points {
                let w = p.cov_xy_m2.try_inverse().ok_or(singular.clone())?;
                info += w;
                rhs += w * p.point.xy().coords;
                weights.push(w);
            }
            let cov = info.try_inverse().ok_or(singular)?;
            let xy = cov * rhs;
            let chi2 = points
                .iter()
                .zip(&weights)
                .map(|(p, w)| {
                    let r = p.point.xy().coords - xy;
                    r.dot(&(w * r))
                })
                .sum();
            Ok(PlanePoint {
                point: Point3::new(xy.x, xy.y, points[0].point.z),
                cov_xy_m2: 0.5 * (cov + cov.transpose()),
                chi2,
                dof: 2 * (points.len() - 1),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::super::Centroid;
    use super::super::synthetic::paper_cameras;
    use super::*;
    use nalgebra::Point2;

    #[test]
    fn zero_noise_gives_the_true_point_on_the_beacon_plane() {
        let cams = paper_cameras();
        for cam in &cams {
            for &(x, y) in &[(1.2, -0.7), (0.0, 0.0), (2.8, -1.6)] {
                let p = Point3::new(x, y, 0.3);
                let v = PointView {
                    camera: cam,
                    centroid: Centroid::isotropic(cam.project(&p).unwrap(), 0.05),
                };
                let est = intersect_plane(&v, 0.3).unwrap();
                assert!((est.point - p).norm() < 1e-9, "{}: {}", cam.name, est.point);
            }
        }
    }

    #[test]
    fn the_floor_instead_of_the_beacon_plane_pushes_points_outward() {
        // The pitfall: a disc 0.3 m above the floor intersected with Z = 0 lands farther from
        // the camera, by h·range/(camera height − h).
        let cams = paper_cameras();
        let cam = &cams[0];
        let p = Point3::new(1.2, -0.7, 0.3);
        let v = PointView {
            camera: cam,
            centroid: Centroid::isotropic(cam.project(&p).unwrap(), 0.05),
        };
        let on_floor = intersect_plane(&v, 0.0).unwrap();
        let c = cam.centre_in_world().unwrap();
        let range = (p.xy() - c.xy()).norm();
        let pushed = (on_floor.point.xy() - c.xy()).norm() - range;
        let expected = 0.3 * range / (c.z - 0.3);
        assert!((pushed - expected).abs() < 1e-9, "{pushed} vs {expected}");
    }

    #[test]
    fn covariance_is_the_pixel_covariance_through_the_jacobian() {
        let cams = paper_cameras();
        let cam = &cams[1];
        let p = Point3::new(2.0, -0.5, 0.3);
        let px = cam.project(&p).unwrap();
        let at = |q: Point2<f64>| {
            intersect_plane(
                &PointView {
                    camera: cam,
                    centroid: Centroid::isotropic(q, 1.0),
                },
                0.3,
            )
            .unwrap()
        };
        let h = 1e-4;
        let mut j = Matrix2::zeros();
        for k in 0..2 {
            let mut a = px;
            let mut b = px;
            a[k] += h;
            b[k] -= h;
            let dv = (at(a).point.xy() - at(b).point.xy()) / (2.0 * h);
            j.set_column(k, &dv);
        }
        let err = (j * j.transpose() - at(px).cov_xy_m2).abs().max();
        assert!(err < 1e-7 * at(px).cov_xy_m2.abs().max(), "{err:e}");
    }

    #[test]
    fn refuses_a_ray_that_points_above_the_plane() {
        let cams = paper_cameras();
        let cam = &cams[0];
        // A point higher than the camera: its ray rises and never meets Z = 0.3 ahead.
        let p = Point3::new(3.0, -2.0, 3.5);
        let v = PointView {
            camera: cam,
            centroid: Centroid::isotropic(cam.project(&p).unwrap(), 0.05),
        };
        assert!(matches!(
            intersect_plane(&v, 0.3),
            Err(LocalizeError::MissesPlane { .. })
        ));
    }

    #[test]
    fn fusing_two_cameras_weights_by_information() {
        let a = PlanePoint {
            point: Point3::new(1.0, 0.0, 0.3),
            cov_xy_m2: Matrix2::identity() * 1e-6,
            chi2: 0.0,
            dof: 0,
        };
        let b = PlanePoint {
            point: Point3::new(1.003, 0.0, 0.3),
            cov_xy_m2: Matrix2::identity() * 2e-6,
            chi2: 0.0,
            dof: 0,
        };
        let f = fuse_plane(&[a, b]).unwrap();
        assert!((f.point.x - 1.001).abs() < 1e-12);
        assert!((f.cov_xy_m2[(0, 0)] - 2e-6 / 3.0).abs() < 1e-18);
        // χ² = 0.001²/1e-6 + 0.002²/2e-6 = 1 + 2
        assert!((f.chi2 - 3.0).abs() < 1e-9 && f.dof == 2);
    }
}
