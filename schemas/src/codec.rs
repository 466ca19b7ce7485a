//! The one codec of the LPS wire: [`encode`]/[`decode`] for postcard messages,
//! [`encode_json`]/[`decode_json`] for JSON ones. No other code encodes or decodes.
//!
//! **Postcard layout**: the varint-encoded `u16` [`WIRE_VERSION`] (one byte, `0x01`, today),
//! then the message's fields in declaration order, postcard's rules (unsigned integers as
//! varints, `f64` as 8 little-endian bytes, strings and vectors as a varint length and their
//! contents, `Option` as a `0`/`1` tag, enums as a varint variant index, arrays without a length).
//! [`decode`] refuses another version, a truncated payload, trailing bytes, and any message that
//! fails its `validate()`; it never panics on any input.
//!
//! **JSON**: the message's fields plus `"wire_version": JSON_VERSION`. On input
//! `"wire_version"` may be absent (hand-written missions); if present it must match. Unknown keys
//! are ignored.
//!
//! [`encode`] and [`encode_json`] validate too, so a sender learns of a NaN pose before its
//! peers refuse it.

mod request;

pub use request::{BadRequest, SHOWN_REQUEST_CHARS, shown_request};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::messages::{
    AgentCounters, BeaconAdvert, CameraFrame, CameraSource, ClockQuery, ClockReply, FleetState,
    Invalid, JSON_VERSION, Mission, MissionAnswer, MissionRequest, Observation, Odometry,
    Prediction, RobotState, Setpoint, SimClock, SimTruth, WIRE_VERSION,
};

/// Zenoh encoding to set on postcard puts (`Encoding::from(POSTCARD_ENCODING)`), with the
/// message's [`Message::NAME`] as its schema.
pub const POSTCARD_ENCODING: &str = "application/x-postcard";
/// Zenoh encoding to set on JSON puts and replies.
pub const JSON_ENCODING: &str = "application/json";

/// Name of the JSON key that carries [`JSON_VERSION`].
pub const JSON_VERSION_KEY: &str = "wire_version";

/// A message of the LPS wire.
pub trait Message: Serialize + DeserializeOwned {
    /// Its type name, as it appears in errors and as the encoding's schema.
    const NAME: &'static str;
    /// Refuses values that would corrupt a receiver (NaN, negative variance, bad id, ...).
    fn validate(&self) -> Result<(), Invalid>;
}

/// A hot-path message, encoded with postcard by [`encode`]/[`decode`].
pub trait WireMessage: Message {}

/// A monitoring or command message, encoded as JSON by [`encode_json`]/[`decode_json`].
pub trait JsonMessage: Message {}

macro_rules! message {
    ($kind:ident: $($ty:ident),+) => {$(
        impl Message for $ty {
            const NAME: &'static str = stringify!($ty);
            fn validate(&self) -> Result<(), Invalid> {
                $ty::validate(self)
            }
        }
        impl $kind for $ty {}
    )+};
}

message!(WireMessage: Observation, Prediction, Odometry, Setpoint, SimTruth, SimClock, CameraFrame, ClockQuery, ClockReply);
message!(JsonMessage: Mission, MissionRequest, MissionAnswer, RobotState, FleetState, BeaconAdvert, AgentCounters, CameraSource);

/// Which part of a postcard payload was being read when it ended or broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The leading wire version.
    Version,
    /// The message's fields.
    Body,
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Part::Version => "wire version",
            Part::Body => "fields",
        })
    }
}

/// Why a payload was refused. Every variant names the message type expected.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The payload ended before the message did.
    #[error("{message}: payload of {len} bytes ends while reading its {part}")]
    Truncated {
        /// Message type expected.
        message: &'static str,
        /// Payload length, bytes.
        len: usize,
        /// What was being read.
        part: Part,
    },
    /// Written by a peer speaking another version of the wire.
    #[error("{message}: wire version {found}, this build speaks {expected}")]
    WrongVersion {
        /// Message type expected.
        message: &'static str,
        /// Version in the payload.
        found: u64,
        /// Version this build speaks.
        expected: u16,
    },
    /// A whole message and then more bytes: not this message (or a corrupted one).
    #[error("{message}: {trailing} trailing bytes after the message, in a payload of {len} bytes")]
    TrailingBytes {
        /// Message type expected.
        message: &'static str,
        /// Payload length, bytes.
        len: usize,
        /// Bytes left over.
        trailing: usize,
    },
    /// Bytes that are not a postcard encoding of the message (bad varint, bad UTF-8, bad tag).
    #[error("{message}: malformed {part} in a payload of {len} bytes: {source}")]
    Malformed {
        /// Message type expected.
        message: &'static str,
        /// Payload length, bytes.
        len: usize,
        /// What was being read.
        part: Part,
        /// Postcard's reason.
        #[source]
        source: postcard::Error,
    },
    /// Not JSON, or JSON of another shape.
    #[error("{message}: malformed JSON in a payload of {len} bytes: {source}")]
    Json {
        /// Message type expected.
        message: &'static str,
        /// Payload length, bytes.
        len: usize,
        /// serde_json's reason (with line and column).
        #[source]
        source: serde_json::Error,
    },
    /// Well-formed, but a value that would corrupt state.
    #[error("{message}: invalid: {source}")]
    Invalid {
        /// Message type expected.
        message: &'static str,
        /// The field and what is wrong with it.
        #[source]
        source: Invalid,
    },
}

impl DecodeError {
    /// The message type that was expected.
    pub fn message(&self) -> &'static str {
        match self {
            DecodeError::Truncated { message, .. }
            | DecodeError::WrongVersion { message, .. }
            | DecodeError::TrailingBytes { message, .. }
            | DecodeError::Malformed { message, .. }
            | DecodeError::Json { message, .. }
            | DecodeError::Invalid { message, .. } => message,
        }
    }
}

/// Why a message could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// The message fails its own validation (its peers would refuse it).
    #[error("{message}: refusing to encode: {source}")]
    Invalid {
        /// Message type.
        message: &'static str,
        /// The field and what is wrong with it.
        #[source]
        source: Invalid,
    },
    /// Postcard refused it (not expected for any message of this crate).
    #[error("{message}: postcard: {source}")]
    Postcard {
        /// Message type.
        message: &'static str,
        /// Postcard's reason.
        #[source]
        source: postcard::Error,
    },
    /// serde_json refused it (not expected for any message of this crate).
    #[error("{message}: JSON: {source}")]
    Json {
        /// Message type.
        message: &'static str,
        /// serde_json's reason.
        #[source]
        source: serde_json::Error,
    },
}

fn validated<T: Message>(msg: &T) -> Result<(), EncodeError> {
    msg.validate().map_err(|source| EncodeError::Invalid {
        message: T::NAME,
        source,
    })
}

/// Encodes a hot-path message: [`WIRE_VERSION`], then its fields (postcard). Refuses a message
/// that fails its `validate()`.
pub fn encode<T: WireMessage>(msg: &T) -> Result<Vec<u8>, EncodeError> {
    validated(msg)?;
    postcard::to_allocvec(&(WIRE_VERSION, msg)).map_err(|source| EncodeError::Postcard {
        message: T::NAME,
        source,
    })
}

fn postcard_error(
    message: &'static str,
    len: usize,
    part: Part,
    e: postcard::Error,
) -> DecodeError {
    match e {
        postcard::Error::DeserializeUnexpectedEnd => DecodeError::Truncated { message, len, part },
        source => DecodeError::Malformed {
            message,
            len,
            part,
            source,
        },
    }
}

/// Decodes a hot-path message written by [`encode`]: checks the version, refuses trailing bytes,
/// validates. Never panics.
pub fn decode<T: WireMessage>(bytes: &[u8]) -> Result<T, DecodeError> {
    let message = T::NAME;
    let len = bytes.len();
    let (found, body) = postcard::take_from_bytes::<u16>(bytes)
        .map_err(|e| postcard_error(message, len, Part::Version, e))?;
    if found != WIRE_VERSION {
        return Err(DecodeError::WrongVersion {
            message,
            found: found.into(),
            expected: WIRE_VERSION,
        });
    }
    let (msg, rest) = postcard::take_from_bytes::<T>(body)
        .map_err(|e| postcard_error(message, len, Part::Body, e))?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes {
            message,
            len,
            trailing: rest.len(),
        });
    }
    msg.validate()
        .map_err(|source| DecodeError::Invalid { message, source })?;
    Ok(msg)
}

/// The message with [`JSON_VERSION_KEY`] in front, for serialization.
#[derive(Serialize)]
struct Versioned<'a, T> {
    wire_version: u16,
    #[serde(flatten)]
    body: &'a T,
}

/// Encodes a JSON message (compact), with `"wire_version"` first. Refuses a message that fails
/// its `validate()`.
pub fn encode_json<T: JsonMessage>(msg: &T) -> Result<Vec<u8>, EncodeError> {
    validated(msg)?;
    serde_json::to_vec(&Versioned {
        wire_version: JSON_VERSION,
        body: msg,
    })
    .map_err(|source| EncodeError::Json {
        message: T::NAME,
        source,
    })
}

/// Decodes a JSON message: `"wire_version"` optional but, if present, equal to
/// [`JSON_VERSION`]; unknown keys ignored; validates. Never panics.
pub fn decode_json<T: JsonMessage>(bytes: &[u8]) -> Result<T, DecodeError> {
    let message = T::NAME;
    let len = bytes.len();
    let json_error = |source| DecodeError::Json {
        message,
        len,
        source,
    };
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(json_error)?;
    if let Some(version) = value.get(JSON_VERSION_KEY) {
        let found = u64::deserialize(version).map_err(json_error)?;
        if found != u64::from(JSON_VERSION) {
            return Err(DecodeError::WrongVersion {
                message,
                found,
                expected: JSON_VERSION,
            });
        }
    }
    let msg: T = serde_json::from_value(value).map_err(json_error)?;
    msg.validate()
        .map_err(|source| DecodeError::Invalid { message, source })?;
    Ok(msg)
}
