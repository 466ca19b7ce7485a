//! The lab camera the calibration tests share: 768×576, f ≈ 740 px, strong barrel distortion.
//! One home for the unit tests here and the integration tests (`edge/tests/calib_common`
//! includes this file by path).

use schemas::camera::{Camera, Distortion, Intrinsics};

/// The lab camera's intrinsics: unequal focal lengths, off-centre tangential terms, strong k1.
pub fn lab_intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 740.0,
        fy: 745.0,
        cx: 383.5,
        cy: 287.5,
        distortion: Distortion {
            k1: -0.35,
            k2: 0.12,
            p1: 0.001,
            p2: -0.0015,
            k3: 0.0,
        },
    }
}

/// The lab camera, named "lab", at the identity pose.
pub fn lab_camera() -> Camera {
    Camera::new("lab", 768, 576, lab_intrinsics())
}
