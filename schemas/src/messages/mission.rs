//! `lps/robots/{id}/mission` (JSON): where a robot is sent, or `{"cancel": true}` to stop it.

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
    /// Wait behind the robot's mission under way (and those already queued) instead of
    /// replacing them.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub queue: bool,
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
            queue: false,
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

/// `{"cancel": true}` on `lps/robots/{id}/mission`: end the robot's mission where it is (it
/// stops; the mission's status becomes `cancelled`). `id`, when given, must be the mission's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionCancel {
    /// Must be `true`.
    pub cancel: bool,
    /// Cancel only the mission of this id.
    #[serde(default)]
    pub id: Option<String>,
}

/// What a client puts on `lps/robots/{id}/mission`: a cancel (any object with `"cancel"`) or a
/// mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MissionRequest {
    Cancel(MissionCancel),
    Go(Mission),
}

impl MissionRequest {
    /// A cancel says `true`; a mission is valid.
    pub fn validate(&self) -> Check {
        match self {
            MissionRequest::Cancel(c) => {
                if !c.cancel {
                    return Err(Invalid::new(
                        "cancel",
                        InvalidReason::Inconsistent(
                            "is false: to cancel say true, to send a mission leave cancel out",
                        ),
                    ));
                }
                match &c.id {
                    Some(mission_id) => id("id", mission_id),
                    None => Ok(()),
                }
            }
            MissionRequest::Go(m) => m.validate(),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::codec::{decode_json, encode_json};

    #[test]
    fn a_request_is_a_cancel_when_it_says_cancel_and_a_mission_otherwise() {
        let cancel: MissionRequest = decode_json(br#"{"cancel": true}"#).unwrap();
        assert_eq!(
            cancel,
            MissionRequest::Cancel(MissionCancel {
                cancel: true,
                id: None
            })
        );
        let go: MissionRequest = decode_json(br#"{"goal": [1.0, 2.0], "id": "m1"}"#).unwrap();
        assert!(matches!(go, MissionRequest::Go(m) if m.goal == [1.0, 2.0]));
        let err = decode_json::<MissionRequest>(br#"{"cancel": false}"#).unwrap_err();
        assert!(err.to_string().contains("cancel"), "{err}");
        assert!(decode_json::<MissionRequest>(br#"{"goal": [1.0]}"#).is_err());
        // Both round trip through the one codec.
        let bytes = encode_json(&cancel).unwrap();
        assert_eq!(decode_json::<MissionRequest>(&bytes).unwrap(), cancel);
    }
}
