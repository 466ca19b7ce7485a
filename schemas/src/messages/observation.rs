//! `lps/cameras/{cam}/observations` (postcard): what one camera saw in one frame, in raw
//! (distorted) pixels, origin at the centre of the top-left pixel.

use serde::{Deserialize, Serialize};

use super::validate::{Check, Invalid, InvalidReason, at_least, at_most, finite, id};
use super::values::PixelCov;

/// A raw (distorted) pixel centroid of one beacon element, with its covariance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ElementCentroid {
    /// Column, px (raw image, before undistortion).
    pub u_px: f64,
    /// Row, px (raw image, before undistortion).
    pub v_px: f64,
    /// Covariance of (u, v), px².
    pub cov: PixelCov,
}

impl ElementCentroid {
    /// Finite position, valid covariance.
    pub fn validate(&self) -> Check {
        finite("u_px", self.u_px)?;
        finite("v_px", self.v_px)?;
        self.cov.validate().map_err(|e| e.within("cov"))
    }
}

/// One beacon found in a frame: the four element centroids, tagged with a robot if the T's
/// geometry (or tracking) says whose it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeaconObservation {
    /// The robot this beacon was identified as, or `None` if the T matched no single design.
    pub robot: Option<String>,
    /// Centroids of elements A, B, C, D, in that order.
    pub elements: [ElementCentroid; 4],
    /// Detector's confidence that these four blobs are this beacon, in [0, 1] (1 = best).
    pub score: f64,
}

impl BeaconObservation {
    /// Valid robot id if any, valid centroids, score in [0, 1].
    pub fn validate(&self) -> Check {
        if let Some(robot) = &self.robot {
            id("robot", robot)?;
        }
        for (i, e) in self.elements.iter().enumerate() {
            e.validate()
                .map_err(|err| err.within(format_args!("elements[{i}]")))?;
        }
        at_least("score", self.score, 0.0)?;
        at_most("score", self.score, 1.0)
    }
}

/// A bright blob that passed the ellipse filters but belongs to no beacon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Blob {
    /// Centroid column, px (raw image).
    pub u_px: f64,
    /// Centroid row, px (raw image).
    pub v_px: f64,
    /// Area, px² (pixels in the blob).
    pub area_px2: f64,
    /// Covariance of the centroid, px².
    pub cov: PixelCov,
}

impl Blob {
    /// Finite centroid, non-negative area, valid covariance.
    pub fn validate(&self) -> Check {
        finite("u_px", self.u_px)?;
        finite("v_px", self.v_px)?;
        at_least("area_px2", self.area_px2, 0.0)?;
        self.cov.validate().map_err(|e| e.within("cov"))
    }
}

/// A rectangle of the image, half-open: columns `u_min_px..u_max_px`, rows
/// `v_min_px..v_max_px`, px.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelWindow {
    /// First column, px.
    pub u_min_px: u32,
    /// First row, px.
    pub v_min_px: u32,
    /// One past the last column, px.
    pub u_max_px: u32,
    /// One past the last row, px.
    pub v_max_px: u32,
}

/// Which part of the frame the detector scanned (paper §3.1).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scan {
    /// The whole frame (at start, periodically for newcomers, or after misses).
    FullFrame,
    /// Only these windows of interest, from predictions; a robot outside them was not looked
    /// for, which is not the same as not seen.
    Windows(Vec<PixelWindow>),
}

/// `lps/cameras/{cam}/observations`: what one camera saw in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Camera id (the `{cam}` key chunk).
    pub camera: String,
    /// Frame sequence number, counting from 0 at the edge agent's start.
    pub seq: u64,
    /// Capture (trigger) time, ns. Frames of one trigger instant share it.
    pub stamp_ns: u64,
    /// Image width, px.
    pub image_width_px: u32,
    /// Image height, px.
    pub image_height_px: u32,
    /// The part of the frame that was scanned.
    pub scan: Scan,
    /// Beacons found.
    pub beacons: Vec<BeaconObservation>,
    /// Blobs that passed the filters but belong to no beacon.
    pub blobs: Vec<Blob>,
}

impl Observation {
    /// Valid camera id, non-empty image, windows inside it, valid beacons and blobs.
    pub fn validate(&self) -> Check {
        id("camera", &self.camera)?;
        if self.image_width_px == 0 || self.image_height_px == 0 {
            return Err(Invalid::new(
                "image_width_px",
                InvalidReason::Inconsistent("image has no pixels"),
            ));
        }
        if let Scan::Windows(windows) = &self.scan {
            for (i, w) in windows.iter().enumerate() {
                if w.u_min_px >= w.u_max_px
                    || w.v_min_px >= w.v_max_px
                    || w.u_max_px > self.image_width_px
                    || w.v_max_px > self.image_height_px
                {
                    return Err(Invalid::new(
                        format!("scan.windows[{i}]"),
                        InvalidReason::Inconsistent("is empty or not inside the image"),
                    ));
                }
            }
        }
        for (i, b) in self.beacons.iter().enumerate() {
            b.validate()
                .map_err(|e| e.within(format_args!("beacons[{i}]")))?;
        }
        for (i, b) in self.blobs.iter().enumerate() {
            b.validate()
                .map_err(|e| e.within(format_args!("blobs[{i}]")))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_bad_field_with_its_path() {
        let mut obs = Observation {
            camera: "c1".into(),
            seq: 0,
            stamp_ns: 0,
            image_width_px: 10,
            image_height_px: 10,
            scan: Scan::FullFrame,
            beacons: vec![BeaconObservation {
                robot: None,
                elements: [ElementCentroid {
                    u_px: 1.0,
                    v_px: 1.0,
                    cov: PixelCov::isotropic(0.1),
                }; 4],
                score: 1.0,
            }],
            blobs: Vec::new(),
        };
        assert_eq!(obs.validate(), Ok(()));
        if let Some(b) = obs.beacons.first_mut() {
            b.elements[2].cov.uu = -1.0;
        }
        let err = obs.validate().err();
        assert_eq!(
            err.as_ref().map(|e| e.field.as_str()),
            Some("beacons[0].elements[2].cov.uu")
        );
        assert_eq!(
            err.map(|e| e.to_string()).as_deref(),
            Some("beacons[0].elements[2].cov.uu is -1, below the minimum 0")
        );
    }
}
