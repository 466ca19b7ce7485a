//! Target points detected by another tool: the dot centres of each frame, read from a file
//! instead of found in images (`lps calibrate intrinsics|chain --points`).
//!
//! Two formats, told apart by their content (docs/DESIGN.md, "Point files"):
//! - **OpenCV FileStorage JSON**, as OpenCV writes it (`cv::FileStorage` with
//!   `FORMAT_JSON`) and as its multi-camera calibration tests store detections: one file per
//!   camera, one `opencv-matrix` per frame name holding the frame's N points as 2N numbers
//!   (`rows × cols × channels` = 2N, `dt` `f`, `d`, `2f` or `2d`), in the order OpenCV's
//!   `findCirclesGrid` returns them. Frames of two cameras with the same name were taken at the
//!   same time. OpenCV's pattern size (width × height) is the pattern file's `cols` × `rows`:
//!   point k is dot (k div cols, k mod cols). The file carries no image size: the command asks
//!   for it (`--image-size`) unless the file has `image_width` and `image_height` integers.
//! - **LPS's own** (what `lps calibrate intrinsics --centres-out` writes): `image_width`,
//!   `image_height`, `images` (the frame names), `views` (per frame, `[x, y]` per dot, ordered as
//!   the pattern file), and optionally the `pattern` they were found with, which must then equal
//!   the pattern given.
//!
//! Pixels are raw (distorted), OpenCV's convention, as every other calibration input.

use std::path::Path;

use nalgebra::Point2;
use schemas::files::{self, FileError};
use schemas::target::Pattern;
use serde_json::{Map, Value};

/// The points of one camera's frames.
#[derive(Debug, Clone, PartialEq)]
pub struct PointFile {
    /// The image size, when the file says it.
    pub size: Option<(u32, u32)>,
    /// Per frame: its name and its dots, ordered as the pattern file.
    pub frames: Vec<(String, Vec<Point2<f64>>)>,
}

impl PointFile {
    /// Read a point file of either format, its frames checked against `pattern` (every frame
    /// holds rows × cols finite points).
    pub fn load(path: &Path, pattern: &Pattern) -> Result<PointFile, FileError> {
        let text = files::read_text(path)?;
        let value = files::parse_json(path, &text)?;
        PointFile::from_value(path, &value, pattern)
    }

    pub fn from_value(
        path: &Path,
        value: &Value,
        pattern: &Pattern,
    ) -> Result<PointFile, FileError> {
        let invalid = |field: &str, reason: String| FileError::Invalid {
            path: path.to_path_buf(),
            field: field.to_string(),
            reason,
        };
        let Some(root) = value.as_object() else {
            return Err(invalid(
                "(root)",
                "must be an object: OpenCV FileStorage JSON or LPS's point file".into(),
            ));
        };
        let size = image_size(root).map_err(|(f, r)| invalid(&f, r))?;
        let frames = if root.contains_key("views") {
            own_frames(root, pattern).map_err(|(f, r)| invalid(&f, r))?
        } else {
            opencv_frames(root, pattern).map_err(|(f, r)| invalid(&f, r))?
        };
        if frames.is_empty() {
            return Err(invalid(
                "(root)",
                "holds no frame: an OpenCV file needs one `opencv-matrix` per frame name".into(),
            ));
        }
        Ok(PointFile { size, frames })
    }

    /// The dots of the frame named `name`.
    pub fn frame(&self, name: &str) -> Option<&[Point2<f64>]> {
        self.frames
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.as_slice())
    }
}

type FieldError = (String, String);
/// A frame's name and its dots.
type Frame = (String, Vec<Point2<f64>>);

fn image_size(root: &Map<String, Value>) -> Result<Option<(u32, u32)>, FieldError> {
    let dim = |key: &str| -> Result<Option<u32>, FieldError> {
        match root.get(key) {
            None => Ok(None),
            Some(v) => v
                .as_u64()
                .and_then(|n| u32::try_from(n).ok())
                .filter(|&n| n > 0)
                .map(Some)
                .ok_or((key.into(), format!("must be a positive integer, not {v}"))),
        }
    };
    match (dim("image_width")?, dim("image_height")?) {
        (Some(w), Some(h)) => Ok(Some((w, h))),
        (None, None) => Ok(None),
        (Some(_), None) => Err((
            "image_height".into(),
            "is missing beside `image_width`".into(),
        )),
        (None, Some(_)) => Err((
            "image_width".into(),
            "is missing beside `image_height`".into(),
        )),
    }
}

/// LPS's own file: `images` and `views` side by side.
fn own_frames(root: &Map<String, Value>, pattern: &Pattern) -> Result<Vec<Frame>, FieldError> {
    if let Some(p) = root.get("pattern") {
        let same = p["rows"].as_u64() == Some(pattern.rows as u64)
            && p["cols"].as_u64() == Some(pattern.cols as u64);
        if !same {
            return Err((
                "pattern".into(),
                format!(
                    "is {}×{} (rows × cols), but the pattern given is {}×{}",
                    p["rows"], p["cols"], pattern.rows, pattern.cols
                ),
            ));
        }
    }
    let views = root["views"].as_array().ok_or((
        "views".to_string(),
        "must be an array of frames".to_string(),
    ))?;
    let names: Vec<String> = match root.get("images") {
        None => (0..views.len())
            .map(|i| format!("frame {}", i + 1))
            .collect(),
        Some(v) => v
            .as_array()
            .filter(|a| a.len() == views.len())
            .and_then(|a| a.iter().map(|s| s.as_str().map(str::to_string)).collect())
            .ok_or((
                "images".to_string(),
                format!("must be {} names, one per view", views.len()),
            ))?,
    };
    views
        .iter()
        .zip(names)
        .enumerate()
        .map(|(i, (v, name))| {
            let field = format!("views[{i}]");
            let numbers: Vec<f64> = v
                .as_array()
                .and_then(|pts| {
                    pts.iter()
                        .map(|p| match p.as_array().map(Vec::as_slice) {
                            Some([x, y]) => Some([x.as_f64()?, y.as_f64()?]),
                            _ => None,
                        })
                        .collect::<Option<Vec<[f64; 2]>>>()
                })
                .ok_or((
                    field.clone(),
                    "must be an array of [x, y] pixels".to_string(),
                ))?
                .concat();
            Ok((name, dots(&field, &numbers, pattern)?))
        })
        .collect()
}

/// OpenCV's FileStorage JSON: one `opencv-matrix` per frame name; other keys are not frames.
fn opencv_frames(root: &Map<String, Value>, pattern: &Pattern) -> Result<Vec<Frame>, FieldError> {
    let mut out = Vec::new();
    for (name, v) in root {
        if v.get("type_id").and_then(Value::as_str) != Some("opencv-matrix") {
            continue;
        }
        let field = |part: &str| format!("{name}.{part}");
        let count = |part: &str| {
            v.get(part)
                .and_then(Value::as_u64)
                .ok_or((field(part), "must be a non-negative integer".to_string()))
        };
        let (rows, cols) = (count("rows")?, count("cols")?);
        let dt = v.get("dt").and_then(Value::as_str).unwrap_or("");
        let channels = match dt {
            "f" | "d" => 1,
            "2f" | "2d" => 2,
            other => {
                return Err((
                    field("dt"),
                    format!(
                        "is {other:?}: points are floats, `f`, `d`, `2f` or `2d` (1 or 2 channels)"
                    ),
                ));
            }
        };
        let numbers: Vec<f64> = v
            .get("data")
            .and_then(Value::as_array)
            .and_then(|a| a.iter().map(Value::as_f64).collect())
            .ok_or((field("data"), "must be an array of numbers".to_string()))?;
        let declared = rows.saturating_mul(cols).saturating_mul(channels);
        if numbers.len() as u64 != declared {
            return Err((
                field("data"),
                format!(
                    "holds {} numbers, but {rows} rows × {cols} cols × {channels} channels make \
                     {declared}",
                    numbers.len()
                ),
            ));
        }
        out.push((name.clone(), dots(&field("data"), &numbers, pattern)?));
    }
    Ok(out)
}

/// 2N numbers as the pattern's N dots.
fn dots(field: &str, numbers: &[f64], pattern: &Pattern) -> Result<Vec<Point2<f64>>, FieldError> {
    let n = (pattern.rows * pattern.cols) as usize;
    if numbers.len() != 2 * n {
        return Err((
            field.to_string(),
            format!(
                "holds {} points, but the pattern has {} rows × {} cols = {n} dots (OpenCV's \
                 pattern size, width × height, is cols × rows: {} × {})",
                numbers.len() / 2,
                pattern.rows,
                pattern.cols,
                pattern.cols,
                pattern.rows
            ),
        ));
    }
    if let Some(k) = numbers.iter().position(|x| !x.is_finite()) {
        return Err((
            field.to_string(),
            format!("point {} is not finite", k / 2 + 1),
        ));
    }
    Ok(numbers
        .chunks_exact(2)
        .map(|p| Point2::new(p[0], p[1]))
        .collect())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use serde_json::json;
    use std::path::PathBuf;

    fn pattern() -> Pattern {
        Pattern::from_value(
            &PathBuf::from("p.json"),
            &json!({"type": "asymmetric_circles", "rows": 3, "cols": 2, "spacing": 0.03, "dot_diameter": 0.01}),
        )
        .unwrap()
    }

    fn read(v: Value) -> Result<PointFile, FileError> {
        PointFile::from_value(&PathBuf::from("cam0.json"), &v, &pattern())
    }

    fn numbers(n: usize) -> Vec<f64> {
        (0..2 * n).map(|k| k as f64 + 0.5).collect()
    }

    #[test]
    fn reads_opencv_matrices_of_one_or_two_channels_by_frame_name() {
        let f = read(json!({
            "frame_0": {"type_id": "opencv-matrix", "rows": 6, "cols": 1, "dt": "2f", "data": numbers(6)},
            "frame_1": {"type_id": "opencv-matrix", "rows": 6, "cols": 2, "dt": "d", "data": numbers(6)},
            "note": "not a frame",
        }))
        .unwrap();
        assert_eq!(f.size, None);
        assert_eq!(f.frames.len(), 2);
        let p = f.frame("frame_1").unwrap();
        assert_eq!(p.len(), 6);
        assert_eq!((p[1].x, p[1].y), (2.5, 3.5));
    }

    #[test]
    fn reads_its_own_centres_file_with_the_image_size() {
        let f = read(json!({
            "pattern": {"rows": 3, "cols": 2},
            "image_width": 768, "image_height": 576,
            "images": ["a.png"],
            "views": [[[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0], [9.0, 10.0], [11.0, 12.0]]],
        }))
        .unwrap();
        assert_eq!(f.size, Some((768, 576)));
        assert_eq!(f.frame("a.png").unwrap()[5], Point2::new(11.0, 12.0));
    }

    #[test]
    fn says_what_is_wrong() {
        let cases = [
            (
                json!({"f0": {"type_id": "opencv-matrix", "rows": 4, "cols": 1, "dt": "2f", "data": numbers(4)}}),
                "`f0.data` holds 4 points, but the pattern has 3 rows × 2 cols = 6 dots (OpenCV's pattern size, width × height, is cols × rows: 2 × 3)",
            ),
            (
                json!({"f0": {"type_id": "opencv-matrix", "rows": 6, "cols": 1, "dt": "2f", "data": numbers(5)}}),
                "holds 10 numbers, but 6 rows × 1 cols × 2 channels make 12",
            ),
            (
                json!({"f0": {"type_id": "opencv-matrix", "rows": 6, "cols": 1, "dt": "2i", "data": numbers(6)}}),
                "`f0.dt` is \"2i\"",
            ),
            (json!({"note": 1}), "holds no frame"),
            (json!([1, 2]), "must be an object"),
            (
                json!({"image_width": 768, "f0": {"type_id": "opencv-matrix", "rows": 6, "cols": 1, "dt": "2f", "data": numbers(6)}}),
                "`image_height` is missing",
            ),
            (
                json!({"pattern": {"rows": 5, "cols": 2}, "views": []}),
                "`pattern` is 5×2 (rows × cols), but the pattern given is 3×2",
            ),
        ];
        for (v, said) in cases {
            let e = read(v).unwrap_err().to_string();
            assert!(e.contains(said) && e.contains("cam0.json"), "{e}");
        }
        let mut nan = numbers(6);
        nan[7] = f64::NAN;
        let e = PointFile::from_value(
            &PathBuf::from("cam0.json"),
            &json!({"f0": {"type_id": "opencv-matrix", "rows": 6, "cols": 1, "dt": "2f", "data": nan}}),
            &pattern(),
        );
        // JSON has no NaN: serde reads it as null, which is not a number.
        assert!(e.unwrap_err().to_string().contains("array of numbers"));
    }
}
