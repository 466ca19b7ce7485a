//! The camera file of docs/DESIGN.md: JSON with ROS `camera_info` keys (ROS YAML read too), and
//! the pose object it shares with the pose file. Unknown keys are kept for the round trip.

use std::path::Path;

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3};
use serde_json::{Map, Value, json};

use super::{Camera, Distortion, Intrinsics, ROTATION_TOLERANCE};
use crate::files::{self, Fields, FileError};

impl Camera {
    /// Read a camera file: JSON (docs/DESIGN.md), or a ROS `camera_info` YAML file (`.yaml`, `.yml`).
    pub fn load(path: &Path) -> Result<Camera, FileError> {
        let text = files::read_text(path)?;
        let is_yaml = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("yaml") || e.eq_ignore_ascii_case("yml"));
        if is_yaml {
            Camera::from_yaml_str(path, &text)
        } else {
            Camera::from_json_str(path, &text)
        }
    }

    /// Parse a camera file's JSON text; `path` names it in errors.
    pub fn from_json_str(path: &Path, text: &str) -> Result<Camera, FileError> {
        Camera::from_value(path, &files::parse_json(path, text)?)
    }

    /// Parse a ROS `camera_info` YAML text; `path` names it in errors.
    pub fn from_yaml_str(path: &Path, text: &str) -> Result<Camera, FileError> {
        Camera::from_value(path, &files::parse_yaml(path, text)?)
    }

    /// Build and validate a camera from a parsed file.
    pub fn from_value(path: &Path, value: &Value) -> Result<Camera, FileError> {
        let f = Fields::root(path, value)?;
        let name = f.opt_str("camera_name")?.unwrap_or("camera").to_string();
        if name.is_empty() {
            return Err(f.invalid("camera_name", "must not be empty"));
        }
        let width = positive_u32(&f, "image_width")?;
        let height = positive_u32(&f, "image_height")?;

        let mut prefix = String::new();
        let km = f.object("camera_matrix", &mut prefix)?;
        check_shape(&km, 3, 3)?;
        let k = km.numbers("data", Some(9))?;
        let (fx, skew, cx, fy, cy) = (k[0], k[1], k[2], k[4], k[5]);
        if fx <= 0.0 {
            return Err(km.invalid(
                "data",
                format!("focal length fx must be positive, not {fx}"),
            ));
        }
        if fy <= 0.0 {
            return Err(km.invalid(
                "data",
                format!("focal length fy must be positive, not {fy}"),
            ));
        }
        if skew != 0.0 {
            return Err(km.invalid(
                "data",
                format!("skew must be 0 (no skew model), not {skew}"),
            ));
        }
        if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
            return Err(km.invalid("data", "rows 2 and 3 must be [0, fy, cy] and [0, 0, 1]"));
        }

        let model = f.opt_str("distortion_model")?.unwrap_or("plumb_bob");
        if model != "plumb_bob" {
            return Err(f.invalid(
                "distortion_model",
                format!("must be \"plumb_bob\" (k1, k2, p1, p2[, k3]), not {model:?}"),
            ));
        }
        let mut dprefix = String::new();
        let distortion = match f.get("distortion_coefficients") {
            None => Distortion::default(),
            Some(_) => {
                let dm = f.object("distortion_coefficients", &mut dprefix)?;
                let d = dm.numbers("data", None)?;
                if !(d.len() == 4 || d.len() == 5) {
                    return Err(dm.invalid(
                        "data",
                        format!(
                            "must have 5 numbers [k1, k2, p1, p2, k3] (or 4), not {}",
                            d.len()
                        ),
                    ));
                }
                if dm.get("rows").is_some() || dm.get("cols").is_some() {
                    let rows = dm.u64("rows")?;
                    let cols = dm.u64("cols")?;
                    if rows * cols != d.len() as u64 || rows.min(cols) != 1 {
                        return Err(dm.invalid(
                            "rows",
                            format!("{rows}×{cols} does not fit {} coefficients", d.len()),
                        ));
                    }
                }
                Distortion {
                    k1: d[0],
                    k2: d[1],
                    p1: d[2],
                    p2: d[3],
                    k3: d.get(4).copied().unwrap_or(0.0),
                }
            }
        };

        let mut eprefix = String::new();
        let camera_from_world = match f.get("extrinsics") {
            None => None,
            Some(_) => {
                let e = f.object("extrinsics", &mut eprefix)?;
                Some(read_pose(&e)?)
            }
        };

        let stamp_latency_s = match f.get("stamp_latency_s") {
            None => 0.0,
            Some(v) => match v.as_f64() {
                Some(x) if x.is_finite() && (0.0..1.0).contains(&x) => x,
                _ => {
                    return Err(f.invalid(
                        "stamp_latency_s",
                        format!("must be a number of seconds in [0, 1), not {v}"),
                    ));
                }
            },
        };

        let known = [
            "stamp_latency_s",
            "camera_name",
            "image_width",
            "image_height",
            "camera_matrix",
            "distortion_model",
            "distortion_coefficients",
            "extrinsics",
        ];
        let extra = f
            .object
            .iter()
            .filter(|(k, _)| !known.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();

        Ok(Camera {
            name,
            width,
            height,
            intrinsics: Intrinsics {
                fx,
                fy,
                cx,
                cy,
                distortion,
            },
            camera_from_world,
            stamp_latency_s,
            extra,
        })
    }

    /// The camera file (docs/DESIGN.md), with the extra keys it was read with.
    pub fn to_value(&self) -> Value {
        let i = &self.intrinsics;
        let mut m = Map::new();
        m.insert("camera_name".into(), json!(self.name));
        m.insert("image_width".into(), json!(self.width));
        m.insert("image_height".into(), json!(self.height));
        m.insert(
            "camera_matrix".into(),
            json!({"rows": 3, "cols": 3, "data": i.matrix().transpose().as_slice()}),
        );
        m.insert("distortion_model".into(), json!("plumb_bob"));
        m.insert(
            "distortion_coefficients".into(),
            json!({"rows": 1, "cols": 5, "data": i.distortion.to_array()}),
        );
        if let Some(pose) = &self.camera_from_world {
            m.insert("extrinsics".into(), pose_to_value(pose));
        }
        if self.stamp_latency_s != 0.0 {
            m.insert("stamp_latency_s".into(), json!(self.stamp_latency_s));
        }
        for (k, v) in &self.extra {
            m.insert(k.clone(), v.clone());
        }
        Value::Object(m)
    }

    pub fn to_json_string(&self) -> String {
        // Serializing a Value of plain numbers and strings cannot fail.
        serde_json::to_string_pretty(&self.to_value()).unwrap_or_default() + "\n"
    }

    /// Write the camera file (atomically: a failed write leaves the old file in place).
    pub fn save(&self, path: &Path) -> Result<(), FileError> {
        files::write_text(path, &self.to_json_string())
    }
}

fn positive_u32(f: &Fields, field: &str) -> Result<u32, FileError> {
    let n = f.u64(field)?;
    if n == 0 || n > u32::MAX as u64 {
        return Err(f.invalid(field, format!("must be a positive pixel count, not {n}")));
    }
    Ok(n as u32)
}

fn check_shape(m: &Fields, rows: u64, cols: u64) -> Result<(), FileError> {
    let r = m.u64("rows")?;
    let c = m.u64("cols")?;
    if r != rows || c != cols {
        return Err(m.invalid("rows", format!("must be {rows}×{cols}, not {r}×{c}")));
    }
    Ok(())
}

/// Read `{"rotation": [9, row-major], "translation": [3]}` into a rigid transform, refusing a
/// rotation that is not orthonormal with determinant +1.
pub fn read_pose(f: &Fields) -> Result<IsometryMatrix3<f64>, FileError> {
    let r = f.numbers("rotation", Some(9))?;
    let t = f.numbers("translation", Some(3))?;
    let m = Matrix3::from_row_slice(&r);
    let err = (m.transpose() * m - Matrix3::identity()).abs().max();
    if err > ROTATION_TOLERANCE {
        return Err(f.invalid(
            "rotation",
            format!("is not orthonormal (|RᵀR − I| = {err:.3e} > {ROTATION_TOLERANCE:e})"),
        ));
    }
    let det = m.determinant();
    if (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(f.invalid(
            "rotation",
            format!("must have determinant +1 (a rotation, not a reflection), not {det:.6}"),
        ));
    }
    Ok(IsometryMatrix3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        Rotation3::from_matrix_unchecked(m),
    ))
}

/// The pose object of the camera file and the pose file: rotation row-major, translation.
pub fn pose_to_value(pose: &IsometryMatrix3<f64>) -> Value {
    let r = pose.rotation.matrix();
    let rows: Vec<f64> = (0..3)
        .flat_map(|i| (0..3).map(move |j| r[(i, j)]))
        .collect();
    let t = pose.translation.vector;
    json!({"rotation": rows, "translation": [t.x, t.y, t.z]})
}
