//! `lps/cameras/{id}/image` (postcard): a camera's frames, published only while someone
//! subscribes (a Foxglove viewer, `--record-frames`); they are large, and nothing in the
//! pipeline needs them off the camera's host.

use serde::{Deserialize, Serialize};

use super::validate::{Check, Invalid, InvalidReason, id};

/// The largest frame the wire carries, pixels (a 16-megapixel sensor).
pub const MAX_FRAME_PIXELS: u64 = 1 << 24;

/// One frame as the camera took it: 8-bit grey, rows top to bottom, no padding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    /// Camera id.
    pub camera: String,
    /// Capture time (mid-exposure), ns.
    pub stamp_ns: u64,
    pub width: u32,
    pub height: u32,
    /// `width × height` bytes.
    pub pixels: Vec<u8>,
}

impl CameraFrame {
    /// Valid id, and as many pixels as the size says (no more than [`MAX_FRAME_PIXELS`]).
    pub fn validate(&self) -> Check {
        id("camera", &self.camera)?;
        let n = u64::from(self.width) * u64::from(self.height);
        if n == 0 || n > MAX_FRAME_PIXELS {
            return Err(Invalid::new(
                "width",
                InvalidReason::Inconsistent("width × height must be 1 to 2^24 pixels"),
            ));
        }
        if self.pixels.len() as u64 != n {
            return Err(Invalid::new(
                "pixels",
                InvalidReason::Inconsistent("must hold width × height bytes"),
            ));
        }
        Ok(())
    }
}
