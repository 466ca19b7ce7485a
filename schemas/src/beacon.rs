//! The T beacon (paper §2.1) and the beacon registry file of docs/DESIGN.md.
//!
//! Four IR discs A, B, C, D in a "T": the crossbar B–C–D (B on the robot's left, +y), the stem
//! C→A pointing forward (+x). C's centre is the robot's position, C→A its heading. Element
//! positions are in the robot frame (x forward, y left, z up, origin on the floor at the middle
//! of the wheel axis), metres.

use std::path::Path;

use nalgebra::{Point3, Vector3};
use serde_json::{Value, json};

use crate::files::{self, Fields, FileError};

/// The four elements, in the order A, B, C, D used by every array of this crate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Element {
    A,
    B,
    C,
    D,
}

impl Element {
    pub const ALL: [Element; 4] = [Element::A, Element::B, Element::C, Element::D];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        ["A", "B", "C", "D"][self.index()]
    }
}

/// C must sit on the robot's vertical axis and A on its +x axis to within this (metres): the
/// registry's positions define the robot's origin and heading (docs/DESIGN.md), so an offset here
/// would silently shift every pose.
pub const ORIGIN_TOLERANCE_M: f64 = 1e-4;
/// All four discs at one height to within this (metres): single-camera localization
/// intersects rays with the beacon's plane (§4.2), which must be horizontal.
pub const PLANE_TOLERANCE_M: f64 = 1e-3;
/// B, C, D collinear to within this (metres from C to the line BD).
pub const COLLINEAR_TOLERANCE_M: f64 = 1e-3;
/// The stem must be at least this many element diameters long, and each half of the bar too:
/// discs closer than that merge in the image at the paper's 8 m range.
pub const MIN_ARM_DIAMETERS: f64 = 2.0;
/// Two designs closer than this in every arm (stem, left bar, right bar) are the same design,
/// shared by several robots (told apart by tracking, docs/DESIGN.md).
pub const SAME_DESIGN_TOLERANCE_M: f64 = 1e-3;
/// Two different designs must differ by at least this in one arm to be told apart by their
/// metric shape. At the paper's worst range (8 m, f ≈ 1000 px) a pixel is 8 mm and centroids are
/// good to ~0.05 px (0.4 mm), so 15 mm is over 30 standard deviations on one arm.
pub const MIN_DESIGN_SEPARATION_M: f64 = 0.015;

/// One robot's beacon design.
#[derive(Debug, Clone, PartialEq)]
pub struct BeaconDesign {
    pub robot: String,
    pub element_diameter_m: f64,
    /// A, B, C, D in the robot frame, metres.
    pub elements: [Point3<f64>; 4],
}

impl BeaconDesign {
    pub fn element(&self, e: Element) -> Point3<f64> {
        self.elements[e.index()]
    }

    /// The four discs in the world (A, B, C, D; metres) with disc C at (`x_m`, `y_m`) on the
    /// beacon plane and the robot heading `yaw_rad`: C + R_z(yaw)·(e − C) for each disc e.
    pub fn discs_in_world(&self, x_m: f64, y_m: f64, yaw_rad: f64) -> [Point3<f64>; 4] {
        let c = self.element(Element::C);
        let (s, cos) = yaw_rad.sin_cos();
        self.elements.map(|e| {
            let a = e - c;
            Point3::new(
                x_m + cos * a.x - s * a.y,
                y_m + s * a.x + cos * a.y,
                c.z + a.z,
            )
        })
    }

    /// The beacon plane's height above the floor (C's z).
    pub fn height_m(&self) -> f64 {
        self.element(Element::C).z
    }

    /// Stem length |CA|.
    pub fn stem_m(&self) -> f64 {
        (self.element(Element::A) - self.element(Element::C)).norm()
    }

    /// Left half of the bar |CB|.
    pub fn left_m(&self) -> f64 {
        (self.element(Element::B) - self.element(Element::C)).norm()
    }

    /// Right half of the bar |CD|.
    pub fn right_m(&self) -> f64 {
        (self.element(Element::D) - self.element(Element::C)).norm()
    }

    /// The shape as (stem, left, right) arm lengths: what tells designs apart.
    pub fn arms_m(&self) -> [f64; 3] {
        [self.stem_m(), self.left_m(), self.right_m()]
    }

    /// Check that the design is a real T whose C is the robot's origin and whose stem points
    /// forward. Returns the reason it is not.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.element_diameter_m.is_finite() && self.element_diameter_m > 0.0) {
            return Err(format!(
                "element_diameter must be positive, not {}",
                self.element_diameter_m
            ));
        }
        for e in Element::ALL {
            let p = self.element(e);
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(format!("element {} is not finite", e.name()));
            }
        }
        let [a, b, c, d] = self.elements;
        if c.x.abs() > ORIGIN_TOLERANCE_M || c.y.abs() > ORIGIN_TOLERANCE_M {
            return Err(format!(
                "C must be the robot's position, at x = y = 0 in the robot frame, not ({}, {})",
                c.x, c.y
            ));
        }
        if c.z < 0.0 {
            return Err(format!("C is below the floor (z = {})", c.z));
        }
        for (e, p) in [(Element::A, a), (Element::B, b), (Element::D, d)] {
            if (p.z - c.z).abs() > PLANE_TOLERANCE_M {
                return Err(format!(
                    "element {} is at height {} but C is at {}: the beacon must be flat and level",
                    e.name(),
                    p.z,
                    c.z
                ));
            }
        }
        let bar = d - b;
        let bar_len = bar.norm();
        let min_arm = MIN_ARM_DIAMETERS * self.element_diameter_m;
        if bar_len < 2.0 * min_arm {
            return Err(format!("the bar B–D is only {bar_len} m long"));
        }
        let bar_dir = bar / bar_len;
        let off_line = (c - b) - bar_dir * (c - b).dot(&bar_dir);
        if off_line.norm() > COLLINEAR_TOLERANCE_M {
            return Err(format!(
                "B, C, D are not collinear: C is {:.4} m off the line B–D",
                off_line.norm()
            ));
        }
        let along = (c - b).dot(&bar_dir);
        if along < min_arm || along > bar_len - min_arm {
            return Err("C must lie between B and D, clear of both".into());
        }
        if a.y.abs() > ORIGIN_TOLERANCE_M || a.x <= 0.0 {
            return Err(format!(
                "A must lie ahead of C on the robot's +x axis (the heading), not at ({}, {})",
                a.x, a.y
            ));
        }
        let stem = a - c;
        if stem.norm() < min_arm {
            return Err(format!("the stem C–A is only {} m long", stem.norm()));
        }
        if b.y <= 0.0 {
            return Err("B must be on the robot's left (+y)".into());
        }
        let cos = stem.normalize().dot(&bar_dir).abs();
        if cos > 0.035 {
            // 0.035 = cos(88°): the stem must be perpendicular to the bar (a T, not a Y).
            return Err(format!(
                "the stem is not perpendicular to the bar (angle {:.1}°)",
                cos.acos().to_degrees()
            ));
        }
        Ok(())
    }

    fn to_value(&self) -> Value {
        let p = |e: Element| {
            let v = self.element(e);
            json!([v.x, v.y, v.z])
        };
        json!({
            "robot": self.robot,
            "element_diameter": self.element_diameter_m,
            "elements": {"A": p(Element::A), "B": p(Element::B), "C": p(Element::C), "D": p(Element::D)},
        })
    }

    /// Parse one design object (an entry of the registry's `beacons` array, or a lone design
    /// such as a robot agent's `--beacon` file).
    pub fn from_fields(f: &Fields) -> Result<BeaconDesign, FileError> {
        let robot = f.str("robot")?.to_string();
        crate::keys::validate_id(&robot).map_err(|e| f.invalid("robot", e.to_string()))?;
        let element_diameter_m = f.f64("element_diameter")?;
        let mut prefix = String::new();
        let el = f.object("elements", &mut prefix)?;
        let mut elements = [Point3::origin(); 4];
        for e in Element::ALL {
            let v = el.numbers(e.name(), Some(3))?;
            elements[e.index()] = Point3::new(v[0], v[1], v[2]);
        }
        let design = BeaconDesign {
            robot,
            element_diameter_m,
            elements,
        };
        design
            .validate()
            .map_err(|reason| f.invalid("elements", reason))?;
        Ok(design)
    }

    /// Load a file holding either one design object or a registry with a single entry.
    pub fn load(path: &Path) -> Result<BeaconDesign, FileError> {
        let text = files::read_text(path)?;
        let value = files::parse_json(path, &text)?;
        let f = Fields::root(path, &value)?;
        if f.get("beacons").is_some() {
            let registry = BeaconRegistry::from_value(path, &value)?;
            return match <[BeaconDesign; 1]>::try_from(registry.designs) {
                Ok([one]) => Ok(one),
                Err(v) => Err(f.invalid(
                    "beacons",
                    format!("must hold exactly one design here, not {}", v.len()),
                )),
            };
        }
        BeaconDesign::from_fields(&f)
    }
}

/// The beacon registry: every robot's design.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BeaconRegistry {
    pub designs: Vec<BeaconDesign>,
}

impl BeaconRegistry {
    pub fn load(path: &Path) -> Result<BeaconRegistry, FileError> {
        let text = files::read_text(path)?;
        BeaconRegistry::from_json_str(path, &text)
    }

    pub fn from_json_str(path: &Path, text: &str) -> Result<BeaconRegistry, FileError> {
        BeaconRegistry::from_value(path, &files::parse_json(path, text)?)
    }

    pub fn from_value(path: &Path, value: &Value) -> Result<BeaconRegistry, FileError> {
        let f = Fields::root(path, value)?;
        let items = f
            .require("beacons")?
            .as_array()
            .ok_or_else(|| f.invalid("beacons", "must be an array of designs"))?;
        let mut designs = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let prefix = format!("beacons[{i}]");
            let object = item
                .as_object()
                .ok_or_else(|| f.invalid(&prefix, "must be an object"))?;
            let entry = Fields {
                path,
                prefix: &prefix,
                object,
            };
            designs.push(BeaconDesign::from_fields(&entry)?);
        }
        let registry = BeaconRegistry { designs };
        registry
            .validate()
            .map_err(|reason| f.invalid("beacons", reason))?;
        Ok(registry)
    }

    /// Every design valid, robot ids unique, and any two designs either the same shape (shared)
    /// or far enough apart to be told apart.
    pub fn validate(&self) -> Result<(), String> {
        for (i, a) in self.designs.iter().enumerate() {
            a.validate()
                .map_err(|r| format!("robot {}: {r}", a.robot))?;
            for b in &self.designs[i + 1..] {
                if a.robot == b.robot {
                    return Err(format!("robot {} is listed twice", a.robot));
                }
                let diff = design_distance_m(a, b);
                if diff > SAME_DESIGN_TOLERANCE_M && diff < MIN_DESIGN_SEPARATION_M {
                    return Err(format!(
                        "robots {} and {} have designs only {:.1} mm apart: too close to tell \
                         apart (make them equal, to share a design, or at least {} mm apart)",
                        a.robot,
                        b.robot,
                        diff * 1000.0,
                        MIN_DESIGN_SEPARATION_M * 1000.0
                    ));
                }
            }
        }
        Ok(())
    }

    pub fn get(&self, robot: &str) -> Option<&BeaconDesign> {
        self.designs.iter().find(|d| d.robot == robot)
    }

    /// The number of distinct shapes (designs shared by several robots count once).
    pub fn distinct_shapes(&self) -> usize {
        let mut shapes: Vec<&BeaconDesign> = Vec::new();
        for d in &self.designs {
            if !shapes
                .iter()
                .any(|s| design_distance_m(s, d) <= SAME_DESIGN_TOLERANCE_M)
            {
                shapes.push(d);
            }
        }
        shapes.len()
    }

    pub fn to_json_string(&self) -> String {
        let v =
            json!({"beacons": self.designs.iter().map(BeaconDesign::to_value).collect::<Vec<_>>()});
        serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
    }
}

/// How far apart two designs are: the largest difference of their arms (stem, left, right).
pub fn design_distance_m(a: &BeaconDesign, b: &BeaconDesign) -> f64 {
    let (x, y) = (a.arms_m(), b.arms_m());
    (0..3).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max)
}

/// The paper's beacon (Fig. 2): 2 cm discs; arms chosen per robot.
pub fn t_design(robot: &str, stem_m: f64, half_bar_m: f64, height_m: f64) -> BeaconDesign {
    BeaconDesign {
        robot: robot.to_string(),
        element_diameter_m: 0.02,
        elements: [
            Point3::new(stem_m, 0.0, height_m),
            Point3::new(0.0, half_bar_m, height_m),
            Point3::new(0.0, 0.0, height_m),
            Point3::new(0.0, -half_bar_m, height_m),
        ],
    }
}

/// The unit vector of a robot's heading in the world for a yaw angle (radians from +X, CCW).
pub fn heading(yaw_rad: f64) -> Vector3<f64> {
    Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use std::path::PathBuf;

    fn parse(text: &str) -> Result<BeaconRegistry, FileError> {
        BeaconRegistry::from_json_str(&PathBuf::from("beacons.json"), text)
    }

    const DESIGN_EXAMPLE: &str = r#"{ "beacons": [ { "robot": "r1", "element_diameter": 0.02,
        "elements": { "A": [0.10, 0.0, 0.30], "B": [0.0, 0.06, 0.30], "C": [0.0, 0.0, 0.30], "D": [0.0, -0.06, 0.30] } } ] }"#;

    #[test]
    fn reads_the_design_md_example() {
        let r = parse(DESIGN_EXAMPLE).unwrap();
        assert_eq!(r.designs.len(), 1);
        let d = &r.designs[0];
        assert_eq!(d.robot, "r1");
        assert!((d.stem_m() - 0.10).abs() < 1e-12);
        assert!((d.height_m() - 0.30).abs() < 1e-12);
        let again = parse(&r.to_json_string()).unwrap();
        assert_eq!(again, r);
    }

    #[test]
    fn refuses_a_bar_that_is_not_straight() {
        let bent =
            DESIGN_EXAMPLE.replace("\"D\": [0.0, -0.06, 0.30]", "\"D\": [0.02, -0.06, 0.30]");
        let e = parse(&bent).unwrap_err().to_string();
        assert!(e.contains("collinear"), "{e}");
        assert!(e.contains("beacons[0].elements"), "{e}");
    }

    #[test]
    fn refuses_a_stem_on_the_bar() {
        let flat = DESIGN_EXAMPLE.replace("\"A\": [0.10, 0.0, 0.30]", "\"A\": [0.0, 0.0, 0.30]");
        assert!(
            parse(&flat)
                .unwrap_err()
                .to_string()
                .contains("A must lie ahead")
        );
    }

    #[test]
    fn refuses_designs_too_close_to_tell_apart_but_accepts_shared_ones() {
        let two = |stem2: f64| {
            let mut r = BeaconRegistry {
                designs: vec![
                    t_design("r1", 0.10, 0.06, 0.3),
                    t_design("r2", stem2, 0.06, 0.3),
                ],
            };
            parse(&std::mem::take(&mut r).to_json_string())
        };
        assert!(two(0.10).is_ok(), "a shared design is allowed");
        let e = two(0.105).unwrap_err().to_string();
        assert!(e.contains("too close"), "{e}");
        assert!(two(0.13).is_ok());
    }

    #[test]
    fn refuses_a_missing_element_naming_it() {
        let missing = DESIGN_EXAMPLE.replace("\"B\": [0.0, 0.06, 0.30],", "");
        let e = parse(&missing).unwrap_err();
        assert_eq!(e.field(), Some("beacons[0].elements.B"));
    }

    #[test]
    fn refuses_a_duplicate_robot() {
        let r = BeaconRegistry {
            designs: vec![
                t_design("r1", 0.10, 0.06, 0.3),
                t_design("r1", 0.14, 0.06, 0.3),
            ],
        };
        assert!(
            parse(&r.to_json_string())
                .unwrap_err()
                .to_string()
                .contains("twice")
        );
    }
}
