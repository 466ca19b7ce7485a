//! The calibration target (paper §2.2): an active target of IR dots on black, laid out as
//! OpenCV's asymmetric circle grid, and the pose file that places it in the world.
//!
//! The dot in row i, column j sits at ((2j + i mod 2)·s, i·s, 0) in the target frame (metres);
//! an odd number of rows makes the layout unambiguous under a half-turn. The pose file gives
//! target to world: `x_world = R·x_target + t` (the theodolite's survey in §2.2).

use std::path::Path;

use nalgebra::{IsometryMatrix3, Point3};
use serde_json::{Value, json};

use crate::camera::{pose_to_value, read_pose};
use crate::files::{self, Fields, FileError};

/// The target layout of the pattern file.
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    pub rows: u32,
    pub cols: u32,
    pub spacing_m: f64,
    pub dot_diameter_m: f64,
}

impl Pattern {
    /// Dot centres in the target frame, row by row (row-major: index = i·cols + j).
    pub fn points(&self) -> Vec<Point3<f64>> {
        let s = self.spacing_m;
        (0..self.rows)
            .flat_map(|i| {
                (0..self.cols)
                    .map(move |j| Point3::new((2 * j + i % 2) as f64 * s, i as f64 * s, 0.0))
            })
            .collect()
    }

    pub fn len(&self) -> usize {
        (self.rows * self.cols) as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn load(path: &Path) -> Result<Pattern, FileError> {
        let text = files::read_text(path)?;
        Pattern::from_value(path, &files::parse_json(path, &text)?)
    }

    pub fn from_value(path: &Path, value: &Value) -> Result<Pattern, FileError> {
        let f = Fields::root(path, value)?;
        let kind = f.str("type")?;
        if kind != "asymmetric_circles" {
            return Err(f.invalid(
                "type",
                format!("must be \"asymmetric_circles\", not {kind:?}"),
            ));
        }
        let rows = f.u64("rows")?;
        let cols = f.u64("cols")?;
        if !(3..=99).contains(&rows) || rows % 2 == 0 {
            return Err(f.invalid(
                "rows",
                format!("must be odd and from 3 to 99 (odd rows make the layout unambiguous), not {rows}"),
            ));
        }
        if !(2..=99).contains(&cols) {
            return Err(f.invalid("cols", format!("must be from 2 to 99, not {cols}")));
        }
        let spacing_m = f.f64("spacing")?;
        if spacing_m <= 0.0 {
            return Err(f.invalid("spacing", format!("must be positive, not {spacing_m}")));
        }
        let dot_diameter_m = f.f64("dot_diameter")?;
        // Neighbouring dots are √2·s apart (diagonal neighbours in the staggered layout).
        if dot_diameter_m <= 0.0 || dot_diameter_m >= spacing_m * std::f64::consts::SQRT_2 {
            return Err(f.invalid(
                "dot_diameter",
                format!("must be positive and smaller than √2·spacing, not {dot_diameter_m}"),
            ));
        }
        Ok(Pattern {
            rows: rows as u32,
            cols: cols as u32,
            spacing_m,
            dot_diameter_m,
        })
    }

    pub fn to_json_string(&self) -> String {
        let v = json!({"type": "asymmetric_circles", "rows": self.rows, "cols": self.cols,
            "spacing": self.spacing_m, "dot_diameter": self.dot_diameter_m});
        serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
    }
}

/// The pose file: target to world.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetPose {
    pub world_from_target: IsometryMatrix3<f64>,
}

impl TargetPose {
    pub fn load(path: &Path) -> Result<TargetPose, FileError> {
        let text = files::read_text(path)?;
        let value = files::parse_json(path, &text)?;
        let f = Fields::root(path, &value)?;
        Ok(TargetPose {
            world_from_target: read_pose(&f)?,
        })
    }

    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(&pose_to_value(&self.world_from_target)).unwrap_or_default()
            + "\n"
    }

    pub fn save(&self, path: &Path) -> Result<(), FileError> {
        files::write_text(path, &self.to_json_string())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use std::path::PathBuf;

    fn pattern(text: &str) -> Result<Pattern, FileError> {
        Pattern::from_value(
            &PathBuf::from("p.json"),
            &serde_json::from_str(text).unwrap(),
        )
    }

    #[test]
    fn lays_out_dots_as_opencv_asymmetric_grid() {
        let p = pattern(r#"{"type": "asymmetric_circles", "rows": 5, "cols": 6, "spacing": 0.03, "dot_diameter": 0.01}"#).unwrap();
        let pts = p.points();
        assert_eq!(pts.len(), 30);
        assert_eq!(pts[0], Point3::new(0.0, 0.0, 0.0));
        assert!((pts[1].x - 0.06).abs() < 1e-12);
        // row 1 is shifted by one spacing
        assert!((pts[6].x - 0.03).abs() < 1e-12 && (pts[6].y - 0.03).abs() < 1e-12);
    }

    #[test]
    fn refuses_an_even_number_of_rows() {
        let e = pattern(r#"{"type": "asymmetric_circles", "rows": 4, "cols": 6, "spacing": 0.03, "dot_diameter": 0.01}"#).unwrap_err();
        assert_eq!(e.field(), Some("rows"));
    }
}
