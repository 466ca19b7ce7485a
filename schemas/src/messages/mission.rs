//! `lps/robots/{id}/mission` (JSON): where a robot is sent.

use serde::{Deserialize, Serialize};

use super::MAX_VIA_POINTS;
use super::validate::{Check, Invalid, InvalidReason, finite, id, point2, positive};

/// `lps/robots/{id}/mission`: where to go. JSON, e.g.
/// `{"goal": [2.0, 1.5], "heading_rad": 1.57, "via": [[1.0, 0.5]], "speed_mps": 0.3}`;
/// only `goal` is required.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    /// Destination (x, y) in the world, metres.
    pub goal: [f64; 2],
    /// Heading to arrive with, radians from +X (any finite value; normalized by the planner).
    #[serde(default)]
    pub heading_rad: Option<f64>,
    /// Points (x, y) to pass through on the way, in order, metres.
    #[serde(default)]
    pub via: Vec<[f64; 2]>,
    /// Cruise speed, m/s (capped by the robot's limit); the robot's limit if absent.
    #[serde(default)]
    pub speed_mps: Option<f64>,
    /// The client's name for this mission, echoed in [`MissionProgress::id`].
    #[serde(default)]
    pub id: Option<String>,
}

impl Mission {
    /// A mission to `goal` with nothing else set.
    pub fn to(goal: [f64; 2]) -> Self {
        Self {
            goal,
            heading_rad: None,
            via: Vec::new(),
            speed_mps: None,
            id: None,
        }
    }

    /// Finite points and heading, positive speed, at most [`MAX_VIA_POINTS`] via points.
    pub fn validate(&self) -> Check {
        point2("goal", &self.goal)?;
        if let Some(h) = self.heading_rad {
            finite("heading_rad", h)?;
        }
        if self.via.len() > MAX_VIA_POINTS {
            return Err(Invalid::new(
                "via",
                InvalidReason::TooMany {
                    len: self.via.len(),
                    max: MAX_VIA_POINTS,
                },
            ));
        }
        for (i, p) in self.via.iter().enumerate() {
            point2(&format!("via[{i}]"), p)?;
        }
        if let Some(s) = self.speed_mps {
            positive("speed_mps", s)?;
        }
        if let Some(mission_id) = &self.id {
            id("id", mission_id)?;
        }
        Ok(())
    }
}
