//! The one typed client of the fleet (feature `zenoh`): what `lps status`, `lps goto`, the
//! console, the Foxglove server, the demo and the tests ask of the fleet, and how they command
//! it. Every query and put on the fleet's keys (docs/DESIGN.md, "Wire: keys and messages") is
//! built here; the keys and the JSON are those any other Zenoh client (Python) uses.
//!
//! - [`FleetClient::fleet_state`]: `lps/fleet/state`; [`FleetClient::robot_state`] and
//!   [`FleetClient::robot_states`]: `lps/robots/{id}/state` (JSON [`RobotState`]).
//! - [`FleetClient::put_mission`] and [`FleetClient::cancel_mission`]: a put on
//!   `lps/robots/{id}/mission`; the fleet answers in the robot's state, which
//!   [`FleetClient::follow_mission`], [`FleetClient::next_answer`] and
//!   [`FleetClient::watch_robot`] poll, within a timeout the caller gives (host time).
//! - [`FleetClient::camera_infos`]: the edges' camera files on `lps/cameras/*/info`.
//! - [`FleetClient::fleet_clock`]: one exchange with the fleet's clock on `lps/fleet/clock`.
//!
//! A query waits at most the client's timeout ([`DEFAULT_TIMEOUT`] unless set). Each error
//! names the key it is about.

use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::bytes::Encoding;

use super::{NetError, get_each};
use crate::camera::Camera;
use crate::codec::{JSON_ENCODING, JsonMessage, POSTCARD_ENCODING, decode_json, encode_json};
use crate::keys::{self, KeyError};
use crate::messages::{
    CameraSource, ClockQuery, ClockReply, FleetState, Mission, MissionAnswer, MissionCancel,
    MissionProgress, MissionRequest, MissionStatus, RobotState,
};

/// How long one query waits unless [`FleetClient::with_timeout`] says otherwise: the fleet
/// answers from memory in well under a millisecond; two seconds leave room for a loaded host
/// and a router between.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(2);

/// Why the fleet did not give what was asked.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Nothing answered on `key` within the timeout: no fleet runs, or it is not reachable.
    #[error("no fleet answered on {key} within {timeout:?}")]
    NoFleet {
        /// The key asked.
        key: String,
        /// How long the query waited.
        timeout: Duration,
    },
    /// The fleet answers, but not for this robot.
    #[error("robot {robot} is unknown to the fleet (nothing answered on {key})")]
    UnknownRobot {
        /// The robot's id.
        robot: String,
        /// The robot's key that got no answer.
        key: String,
    },
    /// What was waited for on `key` did not come within `after`.
    #[error("no answer on {key} within {after:?}")]
    Timeout {
        /// The key polled.
        key: String,
        /// How long the caller gave.
        after: Duration,
    },
    /// The put on `key` failed (or its message did not encode).
    #[error("putting on {key}: {message}")]
    Put {
        /// The key put on.
        key: String,
        /// Why.
        message: String,
    },
    /// The query on `key` could not be sent.
    #[error("querying {key}: {message}")]
    Query {
        /// The selector asked.
        key: String,
        /// Zenoh's reason.
        message: String,
    },
    /// Something answered on `key`, but not with the message expected.
    #[error("the reply on {key}: {message}")]
    BadReply {
        /// The key of the reply.
        key: String,
        /// Why it was refused.
        message: String,
    },
    /// The id cannot be a key chunk, so no key can be built for it.
    #[error("id `{id}`: {source}")]
    BadId {
        /// The id given.
        id: String,
        /// Why it is not an id.
        #[source]
        source: KeyError,
    },
}

impl ClientError {
    fn from_get(e: NetError, key: &str) -> Self {
        match e {
            NetError::Get { selector, message } => ClientError::Query {
                key: selector,
                message,
            },
            other => ClientError::Query {
                key: key.to_string(),
                message: other.to_string(),
            },
        }
    }
}

/// How a followed mission ended.
#[derive(Debug, Clone, PartialEq)]
pub enum MissionEnd {
    /// The fleet refused it (the robot's answer says so and why; the mission under way, if
    /// any, goes on).
    Refused(MissionAnswer),
    /// The robot's mission of that id ended: reached, aborted, refused or cancelled.
    Ended(MissionProgress),
}

/// A typed client of the fleet over a Zenoh session. Cheap to clone (the session is shared).
#[derive(Debug, Clone)]
pub struct FleetClient {
    session: Session,
    timeout: Duration,
}

impl FleetClient {
    /// A client on `session`, each query waiting [`DEFAULT_TIMEOUT`].
    pub fn new(session: Session) -> FleetClient {
        FleetClient {
            session,
            timeout: DEFAULT_TIMEOUT,
        }
    }

    /// A client on a session of its own, opened with `net` (a front end such as `lps status`:
    /// [`FleetClient::close`] closes it).
    pub async fn connect(net: &super::NetOptions) -> Result<FleetClient, NetError> {
        Ok(FleetClient::new(net.open().await?))
    }

    /// Close the client's session (every clone's: it is shared), letting its last puts go out.
    pub async fn close(self) {
        if let Err(e) = self.session.close().await {
            tracing::debug!("closing the fleet client's session: {e}");
        }
    }

    /// The same client, each query waiting `timeout`.
    pub fn with_timeout(mut self, timeout: Duration) -> FleetClient {
        self.timeout = timeout;
        self
    }

    /// How long each query waits.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// The session the client asks on.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The fleet's state.
    pub async fn fleet_state(&self) -> Result<FleetState, ClientError> {
        self.fleet_state_json().await.map(|(state, _)| state)
    }

    /// The fleet's state, and the JSON it came as (a relay such as the console passes that on
    /// rather than encoding it again).
    pub async fn fleet_state_json(&self) -> Result<(FleetState, String), ClientError> {
        let key = keys::FLEET_STATE;
        let mut got: Option<Result<(FleetState, String), ClientError>> = None;
        self.get_each(key, |reply_key, bytes| {
            if matches!(got, Some(Ok(_))) {
                return;
            }
            let decoded = decode_json::<FleetState>(bytes)
                .map_err(|e| e.to_string())
                .and_then(|state| {
                    // It decoded, so it is UTF-8; the check costs nothing and keeps this total.
                    std::str::from_utf8(bytes)
                        .map(|json| (state, json.to_string()))
                        .map_err(|e| e.to_string())
                });
            got = Some(decoded.map_err(|message| ClientError::BadReply {
                key: reply_key.to_string(),
                message,
            }));
        })
        .await?;
        got.unwrap_or_else(|| Err(self.no_fleet(key)))
    }

    /// One robot's state. A robot the fleet does not answer for is [`ClientError::UnknownRobot`]
    /// when the fleet answers otherwise, [`ClientError::NoFleet`] when it does not.
    pub async fn robot_state(&self, robot: &str) -> Result<RobotState, ClientError> {
        if let Some(state) = self.find_robot_state(robot).await? {
            return Ok(state);
        }
        let key = keys::robot_state(robot);
        match self.fleet_state().await {
            Ok(_) => Err(ClientError::UnknownRobot {
                robot: robot.to_string(),
                key,
            }),
            Err(_) => Err(self.no_fleet(&key)),
        }
    }

    /// Every robot's state the fleet answers with (none when no fleet answers).
    pub async fn robot_states(&self) -> Result<Vec<RobotState>, ClientError> {
        let selector = keys::all_robot_states();
        let (mut states, mut bad) = (Vec::new(), None);
        self.get_each(selector, |key, bytes| {
            match decode_json::<RobotState>(bytes) {
                Ok(s) => states.push(s),
                Err(e) => {
                    bad.get_or_insert(ClientError::BadReply {
                        key: key.to_string(),
                        message: e.to_string(),
                    });
                }
            }
        })
        .await?;
        match bad {
            Some(e) if states.is_empty() => Err(e),
            _ => Ok(states),
        }
    }

    /// Put `mission` on `robot`'s mission key. The fleet answers in the robot's state
    /// ([`FleetClient::follow_mission`], [`FleetClient::next_answer`]).
    pub async fn put_mission(&self, robot: &str, mission: &Mission) -> Result<(), ClientError> {
        self.put_json(robot, mission).await
    }

    /// Put a cancel of `robot`'s mission (only the mission `id`, when given): the robot stops
    /// where it is.
    pub async fn cancel_mission(&self, robot: &str, id: Option<&str>) -> Result<(), ClientError> {
        let request = MissionRequest::Cancel(MissionCancel {
            cancel: true,
            id: id.map(str::to_string),
        });
        self.put_json(robot, &request).await
    }

    /// Put `request` (a mission or a cancel) on `robot`'s mission key.
    pub async fn put_request(
        &self,
        robot: &str,
        request: &MissionRequest,
    ) -> Result<(), ClientError> {
        self.put_json(robot, request).await
    }

    async fn put_json<T: JsonMessage>(&self, robot: &str, request: &T) -> Result<(), ClientError> {
        let key = keys::mission(checked(robot)?);
        let put_error = |message: String| ClientError::Put {
            key: key.clone(),
            message,
        };
        let bytes = encode_json(request).map_err(|e| put_error(e.to_string()))?;
        self.session
            .put(&key, bytes)
            .encoding(Encoding::from(JSON_ENCODING))
            .await
            .map_err(|e| put_error(e.to_string()))
    }

    /// Ask for `robot`'s state every `period` and hand each answer to `check` until it returns
    /// `Some`, which is returned; [`ClientError::Timeout`] once `timeout` has passed (host
    /// time). A query nobody answers is skipped (the next may be).
    pub async fn watch_robot<R>(
        &self,
        robot: &str,
        period: Duration,
        timeout: Duration,
        mut check: impl FnMut(&RobotState) -> Option<R>,
    ) -> Result<R, ClientError> {
        // No deadline when `timeout` is too long to add to the clock.
        let deadline = Instant::now().checked_add(timeout);
        loop {
            if let Some(state) = self.find_robot_state(robot).await?
                && let Some(r) = check(&state)
            {
                return Ok(r);
            }
            if deadline.is_some_and(|d| Instant::now() + period > d) {
                return Err(ClientError::Timeout {
                    key: keys::robot_state(robot),
                    after: timeout,
                });
            }
            tokio::time::sleep(period).await;
        }
    }

    /// Follow the mission `mission_id` of `robot` until it ends, asking every `period` and
    /// giving up after `timeout`: `on_state` sees each state in which the robot's mission is
    /// that one (the previous mission's are skipped).
    pub async fn follow_mission(
        &self,
        robot: &str,
        mission_id: &str,
        period: Duration,
        timeout: Duration,
        mut on_state: impl FnMut(&RobotState),
    ) -> Result<MissionEnd, ClientError> {
        self.watch_robot(robot, period, timeout, |state| {
            // A refusal leaves the mission under way in the state: the answer says it.
            if let Some(a) = &state.answer
                && a.id.as_deref() == Some(mission_id)
                && a.status == MissionStatus::Refused
            {
                return Some(MissionEnd::Refused(a.clone()));
            }
            let m = &state.mission;
            if m.id.as_deref() != Some(mission_id) {
                return None;
            }
            on_state(state);
            matches!(
                m.status,
                MissionStatus::Reached
                    | MissionStatus::Aborted
                    | MissionStatus::Refused
                    | MissionStatus::Cancelled
            )
            .then(|| MissionEnd::Ended(m.clone()))
        })
        .await
    }

    /// The fleet's next answer to a request on `robot`'s mission key: the first answer in the
    /// robot's state that is not `before` (the answer there before the request went out) and,
    /// when `id` is given, is for that id; asked every `period`, within `timeout`.
    pub async fn next_answer(
        &self,
        robot: &str,
        before: Option<&MissionAnswer>,
        id: Option<&str>,
        period: Duration,
        timeout: Duration,
    ) -> Result<MissionAnswer, ClientError> {
        self.watch_robot(robot, period, timeout, |state| {
            state
                .answer
                .as_ref()
                .filter(|a| Some(*a) != before)
                .filter(|a| id.is_none_or(|id| a.id.as_deref() == Some(id)))
                .cloned()
        })
        .await
    }

    /// The camera files the edges serve on `lps/cameras/*/info` (none when no edge answers).
    /// A reply that is not a camera file, or is the file of another camera than its key's, is
    /// logged and left out.
    pub async fn camera_infos(&self) -> Result<Vec<Camera>, ClientError> {
        let mut found = Vec::new();
        self.get_each(keys::all_camera_info(), |key, bytes| {
            let cam = std::str::from_utf8(bytes)
                .map_err(|e| e.to_string())
                .and_then(|t| {
                    Camera::from_json_str(std::path::Path::new(key), t).map_err(|e| e.to_string())
                });
            match cam {
                Ok(c) if keys::check_owner(key, keys::Owner::Camera(&c.name)).is_ok() => {
                    found.push(c)
                }
                Ok(c) => tracing::warn!("{key} answered with camera {}", c.name),
                Err(e) => tracing::warn!("camera info on {key}: {e}"),
            }
        })
        .await?;
        Ok(found)
    }

    /// What the edges say of their frame sources on `lps/cameras/*/source` (none when no edge
    /// answers): whether each gives frames and why not. A reply that does not decode, or names
    /// another camera than its key, is logged and left out.
    pub async fn camera_sources(&self) -> Result<Vec<CameraSource>, ClientError> {
        let mut found = Vec::new();
        self.get_each(keys::all_camera_sources(), |key, bytes| {
            match decode_json::<CameraSource>(bytes) {
                Ok(s) if keys::check_owner(key, keys::Owner::Camera(&s.camera)).is_ok() => {
                    found.push(s)
                }
                Ok(s) => tracing::warn!("{key} answered for camera {}", s.camera),
                Err(e) => tracing::warn!("camera source on {key}: {e}"),
            }
        })
        .await?;
        found.sort_by(|a, b| a.camera.cmp(&b.camera));
        Ok(found)
    }

    /// One exchange with the fleet's clock: `query` says who asks and its estimate (the fleet
    /// lists it among the clocks of its state); the reply is the fleet's clock as it answered.
    pub async fn fleet_clock(&self, query: &ClockQuery) -> Result<ClockReply, ClientError> {
        let key = keys::FLEET_CLOCK;
        let payload = crate::encode(query).map_err(|e| ClientError::Query {
            key: key.to_string(),
            message: e.to_string(),
        })?;
        let replies = self
            .session
            .get(key)
            .payload(payload)
            .encoding(Encoding::from(POSTCARD_ENCODING))
            .timeout(self.timeout)
            .await
            .map_err(|e| ClientError::Query {
                key: key.to_string(),
                message: e.to_string(),
            })?;
        let mut bad = None;
        while let Ok(reply) = replies.recv_async().await {
            let Ok(sample) = reply.result() else {
                continue;
            };
            match crate::decode::<ClockReply>(&sample.payload().to_bytes()) {
                Ok(r) => return Ok(r),
                Err(e) => {
                    bad.get_or_insert(ClientError::BadReply {
                        key: sample.key_expr().to_string(),
                        message: e.to_string(),
                    });
                }
            }
        }
        Err(bad.unwrap_or_else(|| self.no_fleet(key)))
    }

    /// `robot`'s state, `None` when nothing answers for it (no fleet, or a robot it does not
    /// know: [`FleetClient::robot_state`] tells which).
    pub async fn find_robot_state(&self, robot: &str) -> Result<Option<RobotState>, ClientError> {
        let key = keys::robot_state(checked(robot)?);
        let mut got: Option<Result<RobotState, ClientError>> = None;
        self.get_each(&key, |reply_key, bytes| {
            if matches!(got, Some(Ok(_))) {
                return;
            }
            got = Some(
                decode_json::<RobotState>(bytes).map_err(|e| ClientError::BadReply {
                    key: reply_key.to_string(),
                    message: e.to_string(),
                }),
            );
        })
        .await?;
        got.transpose()
    }

    async fn get_each(
        &self,
        selector: &str,
        handle: impl FnMut(&str, &[u8]),
    ) -> Result<(), ClientError> {
        get_each(&self.session, selector, self.timeout, handle)
            .await
            .map_err(|e| ClientError::from_get(e, selector))
    }

    fn no_fleet(&self, key: &str) -> ClientError {
        ClientError::NoFleet {
            key: key.to_string(),
            timeout: self.timeout,
        }
    }
}

/// `id`, if it can be a key chunk.
fn checked(id: &str) -> Result<&str, ClientError> {
    keys::validate_id(id).map_err(|source| ClientError::BadId {
        id: id.to_string(),
        source,
    })?;
    Ok(id)
}

#[cfg(test)]
mod tests;
