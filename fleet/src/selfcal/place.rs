//! A camera with intrinsics and no pose, placed from beacon discs whose world positions are
//! known (robot poses from cameras already placed). The discs of robots of one design lie on
//! one horizontal plane z = h, so the map from the plane to the camera's normalized (undistorted)
//! image is a homography H ∝ [r1 r2 t] (Zhang 2000, §2.3 and Appendix A): the direct linear
//! transform with Hartley's normalization, then the rotation made orthonormal (closest rotation,
//! by SVD). The start of the bundle, which refines it.
//!
//! Frames: world (metres, z up), camera and normalized coordinates OpenCV's.

use nalgebra::{
    DMatrix, IsometryMatrix3, Matrix3, Point2, Point3, Rotation3, Translation3, Vector3,
};
use schemas::camera::Camera;

/// Fewest discs to place a camera from: three robot poses' T's (a homography has 8 degrees of
/// freedom; three T's spread over the view make it well conditioned, one T would not).
pub const MIN_DISCS: usize = 12;
/// The discs must spread over at least this much of the plane (the smaller standard deviation
/// of their positions, metres): points along one line cannot fix a homography.
pub const MIN_SPREAD_M: f64 = 0.1;

/// Why a camera could not be placed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlaceError {
    #[error("{got} discs at known positions, at least {MIN_DISCS} needed")]
    TooFew { got: usize },
    #[error(
        "the discs at known positions lie along a line ({spread_m:.3} m across it, at least \
         {MIN_SPREAD_M} m needed)"
    )]
    Collinear { spread_m: f64 },
    #[error("a disc's pixel cannot be undistorted or is not finite")]
    BadPixel,
    #[error("the homography is degenerate")]
    Degenerate,
    #[error("the camera comes out below the beacons' plane")]
    BelowPlane,
}

/// The camera's pose from discs on the plane z = `height_m`: each (world point, raw pixel).
pub fn place_from_plane(
    camera: &Camera,
    height_m: f64,
    points: &[(Point3<f64>, Point2<f64>)],
) -> Result<IsometryMatrix3<f64>, PlaceError> {
    if points.len() < MIN_DISCS {
        return Err(PlaceError::TooFew { got: points.len() });
    }
    let plane: Vec<Point2<f64>> = points.iter().map(|(w, _)| Point2::new(w.x, w.y)).collect();
    let spread_m = smaller_spread(&plane);
    if spread_m.is_nan() || spread_m < MIN_SPREAD_M {
        return Err(PlaceError::Collinear { spread_m });
    }
    pose_from_plane_points(camera, height_m, points)
}

/// The camera's pose from discs on the plane z = `height_m`, without the checks on their
/// number and spread (a hypothesis from two T's: eight discs, each T's bar a line).
pub fn pose_from_plane_points(
    camera: &Camera,
    height_m: f64,
    points: &[(Point3<f64>, Point2<f64>)],
) -> Result<IsometryMatrix3<f64>, PlaceError> {
    let plane: Vec<Point2<f64>> = points.iter().map(|(w, _)| Point2::new(w.x, w.y)).collect();
    let image: Vec<Point2<f64>> = points
        .iter()
        .map(|(_, px)| {
            camera
                .pixel_to_normalized(*px)
                .ok()
                .filter(|n| n.x.is_finite() && n.y.is_finite())
                .map(Point2::from)
                .ok_or(PlaceError::BadPixel)
        })
        .collect::<Result<_, _>>()?;
    let h = homography(&plane, &image).ok_or(PlaceError::Degenerate)?;
    let (h1, h2, h3) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let mut lambda = 2.0 / (h1.norm() + h2.norm());
    if !lambda.is_finite() {
        return Err(PlaceError::Degenerate);
    }
    // The plane is in front of the camera: t (the plane's origin in the camera) has z > 0.
    if (h3 * lambda).z < 0.0 {
        lambda = -lambda;
    }
    let (r1, r2, t) = (h1 * lambda, h2 * lambda, h3 * lambda);
    let r = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let svd = r.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(PlaceError::Degenerate);
    };
    let mut rot = u * v_t;
    if rot.determinant() < 0.0 {
        rot = -rot;
    }
    let camera_from_plane =
        IsometryMatrix3::from_parts(Translation3::from(t), Rotation3::from_matrix_unchecked(rot));
    let plane_from_world = IsometryMatrix3::translation(0.0, 0.0, -height_m);
    let camera_from_world = camera_from_plane * plane_from_world;
    let centre = camera_from_world.inverse() * Point3::origin();
    if centre.z.is_nan() || centre.z <= height_m {
        return Err(PlaceError::BelowPlane);
    }
    Ok(camera_from_world)
}

/// The smaller standard deviation of 2D points (metres).
fn smaller_spread(points: &[Point2<f64>]) -> f64 {
    let n = points.len() as f64;
    let mean = points
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::new(p.x, p.y, 0.0) / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p.x - mean.x, p.y - mean.y);
        sxx += dx * dx / n;
        sxy += dx * dy / n;
        syy += dy * dy / n;
    }
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let smaller = tr / 2.0 - ((tr * tr / 4.0 - det).max(0.0)).sqrt();
    smaller.max(0.0).sqrt()
}

/// Hartley's normalization: centroid to the origin, mean distance √2.
fn normalizer(points: &[Point2<f64>]) -> Matrix3<f64> {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.x / n, y + p.y / n));
    let mean_d = points
        .iter()
        .map(|p| ((p.x - mx).powi(2) + (p.y - my).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    let s = if mean_d > 0.0 {
        std::f64::consts::SQRT_2 / mean_d
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

/// The homography `to ∝ H·from` by the normalized direct linear transform.
fn homography(from: &[Point2<f64>], to: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    let (tf, tt) = (normalizer(from), normalizer(to));
    let mut a = DMatrix::<f64>::zeros(2 * from.len(), 9);
    for (i, (p, q)) in from.iter().zip(to).enumerate() {
        let p = tf * Vector3::new(p.x, p.y, 1.0);
        let q = tt * Vector3::new(q.x, q.y, 1.0);
        let (x, y, u, v) = (p.x / p.z, p.y / p.z, q.x / q.z, q.y / q.z);
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (k, row) in rows.iter().enumerate() {
            for (j, value) in row.iter().enumerate() {
                a[(2 * i + k, j)] = *value;
            }
        }
    }
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(k);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let h = tt.try_inverse()? * hn * tf;
    h.iter().all(|x| x.is_finite()).then_some(h)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use schemas::camera::look_at;

    #[test]
    fn places_a_camera_from_discs_on_a_plane_it_sees() {
        let intrinsics = super::super::bundle::tests::camera().intrinsics;
        let truth = look_at(
            &Point3::new(-1.8, 1.8, 2.6),
            &Point3::new(1.6, -1.0, 0.3),
            &Vector3::z(),
        )
        .expect("a valid look-at");
        let camera = Camera::new("c", 768, 576, intrinsics).with_pose(truth);
        let points: Vec<(Point3<f64>, Point2<f64>)> = (0..5)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .map(|(i, j)| Point3::new(0.3 * i as f64, -0.4 * j as f64, 0.3))
            .map(|w| (w, camera.project(&w).expect("in view")))
            .collect();
        let unplaced = Camera::new("c", 768, 576, intrinsics);
        let placed = place_from_plane(&unplaced, 0.3, &points).expect("placed");
        let c_true = truth.inverse() * Point3::origin();
        let c = placed.inverse() * Point3::origin();
        assert!((c - c_true).norm() < 1e-6, "centre {c} against {c_true}");
        let angle = crate::selfcal::bundle::rotation_angle_rad(
            &(placed.rotation * truth.rotation.inverse()),
        );
        assert!(angle < 1e-8, "rotation off by {angle} rad");
    }

    #[test]
    fn refuses_discs_along_a_line() {
        // The world points are checked before any pixel is undistorted.
        let camera = super::super::bundle::tests::camera();
        let points: Vec<(Point3<f64>, Point2<f64>)> = (0..12)
            .map(|i| {
                (
                    Point3::new(0.1 * i as f64, 0.0, 0.3),
                    Point2::new(100.0 + 10.0 * i as f64, 200.0),
                )
            })
            .collect();
        assert!(matches!(
            place_from_plane(&camera, 0.3, &points),
            Err(PlaceError::Collinear { .. })
        ));
    }
}
