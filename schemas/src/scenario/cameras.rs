//! Placing a scenario's cameras: the camera model from a camera file or inline intrinsics, and
//! its mounting pose from a `look_at` point or heading and pitch angles (degrees in the file).

use std::path::Path;

use nalgebra::{IsometryMatrix3, Point3, Rotation3, Translation3, Vector3};

use super::ScenarioError;
use super::checks::{finite, finite_pos};
use super::raw::RawCamera;
use super::source::ScenarioText;
use crate::camera::{Camera, Distortion, Intrinsics, look_at};

/// World-to-camera pose of a camera at `centre` whose optical axis has heading `yaw` (from +X,
/// counter-clockwise) and looks `pitch` below the horizon, rolled by `roll` about its axis
/// (all radians). Zero roll keeps the image's up direction towards +Z.
pub fn pose_from_angles(
    centre: &Point3<f64>,
    yaw_rad: f64,
    pitch_rad: f64,
    roll_rad: f64,
) -> Option<IsometryMatrix3<f64>> {
    let dir = Vector3::new(
        pitch_rad.cos() * yaw_rad.cos(),
        pitch_rad.cos() * yaw_rad.sin(),
        -pitch_rad.sin(),
    );
    let base = look_at(centre, &(centre + dir), &Vector3::z())?;
    // Roll about the camera's own z axis: x_cam' = Rz(roll) x_cam.
    let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), roll_rad);
    let rotation = roll * base.rotation;
    let t = -(rotation * centre.coords);
    Some(IsometryMatrix3::from_parts(Translation3::from(t), rotation))
}

/// The `i`-th camera of the file: its model, named as the scenario names it, and its mounting.
pub(super) fn camera(src: &ScenarioText, i: usize, c: &RawCamera) -> Result<Camera, ScenarioError> {
    let f = |name: &str| format!("cameras[{i}].{name}");
    if c.name.trim().is_empty() {
        return Err(src.invalid(&f("name"), "must not be empty"));
    }
    let mut camera = match &c.file {
        Some(file) => from_file(src, i, c, file)?,
        None => inline(src, i, c)?,
    };
    camera.name = c.name.clone();
    mount(src, i, c, &mut camera)?;
    Ok(camera)
}

/// The camera model of a camera file named relative to the scenario.
fn from_file(
    src: &ScenarioText,
    i: usize,
    c: &RawCamera,
    file: &str,
) -> Result<Camera, ScenarioError> {
    let f = |name: &str| format!("cameras[{i}].{name}");
    let inline = [
        c.width.is_some(),
        c.height.is_some(),
        c.fx.is_some(),
        c.fy.is_some(),
    ];
    if inline.iter().any(|x| *x) {
        return Err(src.invalid(
            &f("file"),
            "is given together with inline intrinsics: use one or the other",
        ));
    }
    let base = src.path.parent().unwrap_or(Path::new("."));
    let path = base.join(file);
    Camera::load(&path).map_err(|e| src.invalid(&f("file"), format!("cannot be used: {e}")))
}

/// The camera model given inline: size, focal lengths, principal point, distortion.
fn inline(src: &ScenarioText, i: usize, c: &RawCamera) -> Result<Camera, ScenarioError> {
    let f = |name: &str| format!("cameras[{i}].{name}");
    let need = |v: Option<f64>, name: &str| {
        v.ok_or_else(|| {
            src.invalid(
                &f(name),
                "is missing (give a camera `file` or inline intrinsics)",
            )
        })
    };
    let width = c
        .width
        .ok_or_else(|| src.invalid(&f("width"), "is missing"))?;
    let height = c
        .height
        .ok_or_else(|| src.invalid(&f("height"), "is missing"))?;
    if width == 0 || height == 0 {
        return Err(src.invalid(&f("width"), "and height must be positive"));
    }
    let fx = finite_pos(src, &f("fx"), need(c.fx, "fx")?)?;
    let fy = finite_pos(src, &f("fy"), need(c.fy, "fy")?)?;
    let cx = c.cx.unwrap_or((width as f64 - 1.0) / 2.0);
    let cy = c.cy.unwrap_or((height as f64 - 1.0) / 2.0);
    finite(src, &f("cx"), &[cx, cy])?;
    let distortion = match &c.distortion {
        None => Distortion::default(),
        Some(d) => {
            finite(src, &f("distortion"), d)?;
            match d.as_slice() {
                [k1, k2, p1, p2] => Distortion::from_array([*k1, *k2, *p1, *p2, 0.0]),
                [k1, k2, p1, p2, k3] => Distortion::from_array([*k1, *k2, *p1, *p2, *k3]),
                _ => {
                    return Err(src.invalid(
                        &f("distortion"),
                        format!(
                            "must be [k1, k2, p1, p2] or [k1, k2, p1, p2, k3], not {} numbers",
                            d.len()
                        ),
                    ));
                }
            }
        }
    };
    Ok(Camera::new(
        c.name.clone(),
        width,
        height,
        Intrinsics {
            fx,
            fy,
            cx,
            cy,
            distortion,
        },
    ))
}

/// The world-to-camera pose, from the file's extrinsics, a `look_at` point or angles.
fn mount(
    src: &ScenarioText,
    i: usize,
    c: &RawCamera,
    camera: &mut Camera,
) -> Result<(), ScenarioError> {
    let f = |name: &str| format!("cameras[{i}].{name}");
    let angles = c.yaw_deg.is_some() || c.pitch_deg.is_some();
    match (c.position, c.look_at, angles) {
        (None, None, false) => {
            if camera.camera_from_world.is_none() {
                return Err(src.invalid(
                    &f("position"),
                    "is missing: the camera file has no extrinsics, so give a mounting \
                     position and a look_at point or yaw_deg/pitch_deg",
                ));
            }
        }
        (Some(_), Some(_), true) => {
            return Err(src.invalid(&f("look_at"), "and yaw_deg/pitch_deg are exclusive"));
        }
        (None, _, _) => {
            return Err(src.invalid(&f("position"), "is missing (needed with look_at or angles)"));
        }
        (Some(_), None, false) => {
            return Err(src.invalid(
                &f("look_at"),
                "is missing: give a look_at point or yaw_deg and pitch_deg",
            ));
        }
        (Some(pos), Some(target), false) => {
            finite(src, &f("position"), &pos)?;
            finite(src, &f("look_at"), &target)?;
            let (p, t) = (Point3::from(pos), Point3::from(target));
            let pose = look_at(&p, &t, &Vector3::z()).ok_or_else(|| {
                src.invalid(
                    &f("look_at"),
                    "must differ from the position and not be straight below or above it",
                )
            })?;
            let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), c.roll_deg.to_radians());
            let rotation = roll * pose.rotation;
            camera.camera_from_world = Some(IsometryMatrix3::from_parts(
                Translation3::from(-(rotation * p.coords)),
                rotation,
            ));
        }
        (Some(pos), None, true) => {
            finite(src, &f("position"), &pos)?;
            let yaw = c
                .yaw_deg
                .ok_or_else(|| src.invalid(&f("yaw_deg"), "is missing"))?;
            let pitch = c
                .pitch_deg
                .ok_or_else(|| src.invalid(&f("pitch_deg"), "is missing"))?;
            finite(src, &f("yaw_deg"), &[yaw, pitch, c.roll_deg])?;
            if pitch.abs() >= 89.9 {
                return Err(src.invalid(
                    &f("pitch_deg"),
                    "must be within ±89.9° (straight down has no heading)",
                ));
            }
            camera.camera_from_world = pose_from_angles(
                &Point3::from(pos),
                yaw.to_radians(),
                pitch.to_radians(),
                c.roll_deg.to_radians(),
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn angles_pose_looks_along_its_heading_and_down() {
        let c = Point3::new(1.0, 2.0, 2.5);
        let pose = pose_from_angles(&c, 0.0, 30f64.to_radians(), 0.0).unwrap();
        let axis = pose.rotation.inverse() * Vector3::z();
        assert!((axis - Vector3::new(30f64.to_radians().cos(), 0.0, -0.5)).norm() < 1e-12);
        assert!((pose * c).coords.norm() < 1e-12);
    }
}
