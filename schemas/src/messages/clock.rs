//! The clock exchange (postcard) on `lps/fleet/clock`: a role asks for the fleet's time and
//! tells what it knows of its own clock's offset; the fleet answers with its clock's reading.

use serde::{Deserialize, Serialize};

use super::validate::{Check, finite, id};
use crate::keys::Role;

/// A role's estimate of its host clock's offset to the fleet's clock.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockReport {
    /// The role's clock minus the fleet's at the last exchange, ns (positive: the role's clock
    /// is ahead).
    pub offset_ns: i64,
    /// How far the true offset may be from `offset_ns`, ns (half the best round trip plus what
    /// the fit leaves).
    pub uncertainty_ns: u64,
    /// How fast the offset grows, parts per million of the role's clock.
    pub drift_ppm: f64,
    /// The fleet's time in the last reply, ns.
    pub last_exchange_ns: u64,
    /// The last exchange's round trip, ns.
    pub round_trip_ns: u64,
    /// Exchanges taken so far.
    pub exchanges: u64,
}

impl ClockReport {
    /// A finite drift.
    pub fn validate(&self) -> Check {
        finite("drift_ppm", self.drift_ppm)
    }
}

/// A query's payload on `lps/fleet/clock`: who asks, and its estimate so far (none before its
/// first exchange).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClockQuery {
    /// `edge` or `robot` (the role's liveliness role).
    pub role: String,
    /// The camera's or robot's id.
    pub id: String,
    pub report: Option<ClockReport>,
}

impl ClockQuery {
    /// A known role, a valid id, a valid report.
    pub fn validate(&self) -> Check {
        if Role::from_chunk(&self.role).is_none() {
            return Err(super::Invalid::new(
                "role",
                super::InvalidReason::Inconsistent("is not edge, fleet, robot or sim"),
            ));
        }
        id("id", &self.id)?;
        if let Some(r) = &self.report {
            r.validate().map_err(|e| e.within("report"))?;
        }
        Ok(())
    }
}

/// The fleet's answer on `lps/fleet/clock`: its clock's reading when the query arrived.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockReply {
    pub fleet_ns: u64,
}

impl ClockReply {
    pub fn validate(&self) -> Check {
        Ok(())
    }
}

/// One role's clock as the fleet state shows it (JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoleClock {
    pub role: String,
    pub id: String,
    /// Its latest report; absent before its first exchange.
    #[serde(default)]
    pub report: Option<ClockReport>,
    /// When the fleet last heard from it, on the fleet's clock, ns.
    pub heard_ns: u64,
}

impl RoleClock {
    pub fn validate(&self) -> Check {
        id("id", &self.id)?;
        if let Some(r) = &self.report {
            r.validate().map_err(|e| e.within("report"))?;
        }
        Ok(())
    }
}
