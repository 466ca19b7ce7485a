//! Key expressions of the LPS wire (docs/DESIGN.md, "Wire: keys and messages").
//!
//! Every key is built here, never by `format!` at a call site. Builders take ids that have
//! already passed [`validate_id`] (each role checks its own ids once, at start, and
//! [`crate::decode`] checks every id that arrives in a message); debug builds assert it.
//!
//! | key | builder |
//! | --- | --- |
//! | `lps/cameras/{cam}/observations` | [`observations`], wildcard [`all_observations`] |
//! | `lps/cameras/{cam}/info` | [`camera_info`], wildcard [`all_camera_info`] |
//! | `lps/cameras/{cam}/source` | [`camera_source`], wildcard [`all_camera_sources`] |
//! | `lps/robots/{id}/prediction` | [`prediction`], wildcard [`all_predictions`] |
//! | `lps/robots/{id}/odometry` | [`odometry`], wildcard [`all_odometry`] |
//! | `lps/robots/{id}/setpoint` | [`setpoint`], wildcard [`all_setpoints`] |
//! | `lps/robots/{id}/mission` | [`mission`], wildcard [`all_missions`] |
//! | `lps/robots/{id}/state` | [`robot_state`], wildcard [`all_robot_states`] |
//! | `lps/robots/{id}/beacon` | [`beacon`], wildcard [`all_beacons`] |
//! | `lps/fleet/state` | [`FLEET_STATE`] |
//! | `lps/fleet/clock` | [`FLEET_CLOCK`] |
//! | `lps/alive/{role}/{id}` | [`alive`], wildcards [`all_alive`], [`alive_of_role`] |
//! | `lps/sim/truth/{id}` | [`sim_truth`], wildcard [`all_sim_truth`] |
//! | `lps/sim/clock` | [`SIM_CLOCK`] |
//!
//! [`parse_key`] turns a concrete key back into a [`Key`]; [`robot_from_key`] and
//! [`camera_from_key`] pull out the id chunk.

use std::fmt;

/// Root of every LPS key.
pub const ROOT: &str = "lps";
/// Everything LPS publishes: `lps/**`.
pub const ALL: &str = "lps/**";
/// Fleet-wide state queryable (JSON [`crate::messages::FleetState`]).
pub const FLEET_STATE: &str = "lps/fleet/state";
/// The fleet's clock queryable (postcard [`crate::messages::ClockQuery`] in,
/// [`crate::messages::ClockReply`] out): every role's clock is set against it.
pub const FLEET_CLOCK: &str = "lps/fleet/clock";
/// Simulation clock (postcard [`crate::messages::SimClock`]).
pub const SIM_CLOCK: &str = "lps/sim/clock";

/// Longest id accepted, in bytes. Ours, not Zenoh's: ids appear in logs, tables and every key,
/// and a short bound keeps a hostile payload from making them large.
pub const MAX_ID_LEN: usize = 64;

/// Why a string is not a usable id (a single Zenoh key chunk).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// The id is the empty string.
    #[error("id is empty")]
    Empty,
    /// The id is longer than [`MAX_ID_LEN`] bytes.
    #[error("id is {len} bytes long, the limit is {max}")]
    TooLong {
        /// Length of the id, bytes.
        len: usize,
        /// [`MAX_ID_LEN`].
        max: usize,
    },
    /// The id contains a character that a Zenoh key chunk may not hold.
    #[error("id {id:?} contains {found:?}, which a key chunk may not hold")]
    ForbiddenChar {
        /// The offending id.
        id: String,
        /// The first forbidden character.
        found: char,
    },
    /// The id starts with `@`, which Zenoh reserves (`@/...` admin space).
    #[error("id {id:?} starts with '@', which Zenoh reserves")]
    Reserved {
        /// The offending id.
        id: String,
    },
}

/// Checks that `id` can stand as one chunk of a Zenoh key expression: non-empty, at most
/// [`MAX_ID_LEN`] bytes, no `/`, `*`, `$`, `?`, `#`, whitespace or control characters, and not
/// starting with `@`.
pub fn validate_id(id: &str) -> Result<(), KeyError> {
    if id.is_empty() {
        return Err(KeyError::Empty);
    }
    if id.len() > MAX_ID_LEN {
        return Err(KeyError::TooLong {
            len: id.len(),
            max: MAX_ID_LEN,
        });
    }
    if let Some(found) = id
        .chars()
        .find(|&c| matches!(c, '/' | '*' | '$' | '?' | '#') || c.is_whitespace() || c.is_control())
    {
        return Err(KeyError::ForbiddenChar {
            id: id.to_owned(),
            found,
        });
    }
    if id.starts_with('@') {
        return Err(KeyError::Reserved { id: id.to_owned() });
    }
    Ok(())
}

/// Kind of node holding a liveliness token under `lps/alive/{role}/{id}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// A camera host (`lps edge`); its id is the camera id.
    Edge,
    /// The central fleet service (`lps fleet`).
    Fleet,
    /// A robot agent (`lps robot`); its id is the robot id.
    Robot,
    /// The simulator.
    Sim,
}

impl Role {
    /// Every role, in a fixed order.
    pub const ALL: [Role; 4] = [Role::Edge, Role::Fleet, Role::Robot, Role::Sim];

    /// The key chunk of this role.
    pub const fn as_str(self) -> &'static str {
        match self {
            Role::Edge => "edge",
            Role::Fleet => "fleet",
            Role::Robot => "robot",
            Role::Sim => "sim",
        }
    }

    /// The role whose key chunk is `chunk`.
    pub fn from_chunk(chunk: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.as_str() == chunk)
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

fn camera_key(cam: &str, leaf: &str) -> String {
    debug_assert!(validate_id(cam).is_ok(), "invalid camera id {cam:?}");
    format!("{ROOT}/cameras/{cam}/{leaf}")
}

fn robot_key(robot: &str, leaf: &str) -> String {
    debug_assert!(validate_id(robot).is_ok(), "invalid robot id {robot:?}");
    format!("{ROOT}/robots/{robot}/{leaf}")
}

/// `lps/cameras/{cam}/observations`: postcard [`crate::messages::Observation`].
pub fn observations(cam: &str) -> String {
    camera_key(cam, "observations")
}

/// `lps/cameras/{cam}/image`: postcard [`crate::messages::CameraFrame`], put only while
/// someone subscribes.
pub fn image(cam: &str) -> String {
    camera_key(cam, "image")
}

/// `lps/cameras/{cam}/info`: queryable, the camera file as JSON.
pub fn camera_info(cam: &str) -> String {
    camera_key(cam, "info")
}

/// `lps/cameras/{cam}/source`: whether the edge's frame source gives frames, and why not
/// (queryable, JSON [`crate::messages::CameraSource`]).
pub fn camera_source(cam: &str) -> String {
    camera_key(cam, "source")
}

/// `lps/cameras/{cam}/counters`: the edge's own message counters (queryable, JSON).
pub fn camera_counters(cam: &str) -> String {
    camera_key(cam, "counters")
}

/// `lps/robots/{id}/counters`: the robot agent's own message counters (queryable, JSON).
pub fn robot_counters(robot: &str) -> String {
    robot_key(robot, "counters")
}

/// `lps/robots/{robot}/prediction`: postcard [`crate::messages::Prediction`].
pub fn prediction(robot: &str) -> String {
    robot_key(robot, "prediction")
}

/// `lps/robots/{robot}/odometry`: postcard [`crate::messages::Odometry`].
pub fn odometry(robot: &str) -> String {
    robot_key(robot, "odometry")
}

/// `lps/robots/{robot}/setpoint`: postcard [`crate::messages::Setpoint`].
pub fn setpoint(robot: &str) -> String {
    robot_key(robot, "setpoint")
}

/// `lps/robots/{robot}/mission`: JSON [`crate::messages::Mission`].
pub fn mission(robot: &str) -> String {
    robot_key(robot, "mission")
}

/// `lps/robots/{robot}/state`: queryable, JSON [`crate::messages::RobotState`].
pub fn robot_state(robot: &str) -> String {
    robot_key(robot, "state")
}

/// `lps/robots/{robot}/beacon`: queryable, JSON [`crate::messages::BeaconAdvert`].
pub fn beacon(robot: &str) -> String {
    robot_key(robot, "beacon")
}

/// `lps/alive/{role}/{id}`: liveliness token of one node.
pub fn alive(role: Role, id: &str) -> String {
    debug_assert!(validate_id(id).is_ok(), "invalid node id {id:?}");
    format!("{ROOT}/alive/{role}/{id}")
}

/// `lps/sim/truth/{robot}`: postcard [`crate::messages::SimTruth`].
pub fn sim_truth(robot: &str) -> String {
    debug_assert!(validate_id(robot).is_ok(), "invalid robot id {robot:?}");
    format!("{ROOT}/sim/truth/{robot}")
}

/// `lps/cameras/*/observations`.
pub fn all_observations() -> &'static str {
    "lps/cameras/*/observations"
}

/// `lps/cameras/*/image`.
pub fn all_images() -> &'static str {
    "lps/cameras/*/image"
}

/// Every key the roles put on, but the camera frames: what a recorder or a viewer takes of the
/// wire. (`lps/**` would take the frames too, and so make every edge send them.)
pub const ALL_BUT_FRAMES: [&str; 6] = [
    "lps/cameras/*/observations",
    "lps/cameras/*/info",
    "lps/robots/**",
    "lps/fleet/**",
    "lps/sim/**",
    "lps/alive/**",
];

/// `lps/cameras/*/info`.
pub fn all_camera_info() -> &'static str {
    "lps/cameras/*/info"
}

/// `lps/cameras/*/source`.
pub fn all_camera_sources() -> &'static str {
    "lps/cameras/*/source"
}

/// `lps/robots/*/prediction`.
pub fn all_predictions() -> &'static str {
    "lps/robots/*/prediction"
}

/// `lps/robots/*/odometry`.
pub fn all_odometry() -> &'static str {
    "lps/robots/*/odometry"
}

/// `lps/robots/*/setpoint`.
pub fn all_setpoints() -> &'static str {
    "lps/robots/*/setpoint"
}

/// `lps/robots/*/mission`.
pub fn all_missions() -> &'static str {
    "lps/robots/*/mission"
}

/// `lps/robots/*/state`.
pub fn all_robot_states() -> &'static str {
    "lps/robots/*/state"
}

/// `lps/robots/*/beacon`.
pub fn all_beacons() -> &'static str {
    "lps/robots/*/beacon"
}

/// `lps/alive/**`: every liveliness token.
pub fn all_alive() -> &'static str {
    "lps/alive/**"
}

/// `lps/alive/{role}/*`: the liveliness tokens of one role.
pub fn alive_of_role(role: Role) -> String {
    format!("{ROOT}/alive/{role}/*")
}

/// `lps/sim/truth/*`.
pub fn all_sim_truth() -> &'static str {
    "lps/sim/truth/*"
}

/// A concrete LPS key, parsed. The ids borrow from the parsed string.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key<'a> {
    /// `lps/cameras/{camera}/observations`
    Observations {
        /// Camera id.
        camera: &'a str,
    },
    /// `lps/cameras/{camera}/info`
    CameraInfo {
        /// Camera id.
        camera: &'a str,
    },
    /// `lps/cameras/{camera}/image`
    Image {
        /// Camera id.
        camera: &'a str,
    },
    /// `lps/cameras/{camera}/source`
    CameraSource {
        /// Camera id.
        camera: &'a str,
    },
    /// `lps/robots/{robot}/prediction`
    Prediction {
        /// Robot id.
        robot: &'a str,
    },
    /// `lps/robots/{robot}/odometry`
    Odometry {
        /// Robot id.
        robot: &'a str,
    },
    /// `lps/robots/{robot}/setpoint`
    Setpoint {
        /// Robot id.
        robot: &'a str,
    },
    /// `lps/robots/{robot}/mission`
    Mission {
        /// Robot id.
        robot: &'a str,
    },
    /// `lps/robots/{robot}/state`
    RobotState {
        /// Robot id.
        robot: &'a str,
    },
    /// `lps/robots/{robot}/beacon`
    Beacon {
        /// Robot id.
        robot: &'a str,
    },
    /// `lps/fleet/state`
    FleetState,
    /// `lps/fleet/clock`
    FleetClock,
    /// `lps/alive/{role}/{id}`
    Alive {
        /// Kind of node.
        role: Role,
        /// Node id.
        id: &'a str,
    },
    /// `lps/sim/truth/{robot}`
    SimTruth {
        /// Robot id.
        robot: &'a str,
    },
    /// `lps/sim/clock`
    SimClock,
}

impl<'a> Key<'a> {
    /// The robot id this key is about, if any (robot keys and sim truth).
    pub fn robot(&self) -> Option<&'a str> {
        match *self {
            Key::Prediction { robot }
            | Key::Odometry { robot }
            | Key::Setpoint { robot }
            | Key::Mission { robot }
            | Key::RobotState { robot }
            | Key::Beacon { robot }
            | Key::SimTruth { robot } => Some(robot),
            Key::Alive {
                role: Role::Robot,
                id,
            } => Some(id),
            _ => None,
        }
    }

    /// The camera id this key is about, if any.
    pub fn camera(&self) -> Option<&'a str> {
        match *self {
            Key::Observations { camera }
            | Key::CameraInfo { camera }
            | Key::Image { camera }
            | Key::CameraSource { camera } => Some(camera),
            Key::Alive {
                role: Role::Edge,
                id,
            } => Some(id),
            _ => None,
        }
    }
}

/// Parses a concrete key (no wildcards) into a [`Key`]; `None` if it is not one of the keys
/// above or if its id chunk is not a valid id.
pub fn parse_key(key: &str) -> Option<Key<'_>> {
    // The longest LPS key has four chunks; collect at most that many without allocating.
    let mut chunks = [""; 4];
    let mut count = 0;
    for chunk in key.split('/') {
        *chunks.get_mut(count)? = chunk;
        count += 1;
    }
    let parsed = match chunks.get(..count)? {
        [ROOT, "fleet", "state"] => Key::FleetState,
        [ROOT, "fleet", "clock"] => Key::FleetClock,
        [ROOT, "sim", "clock"] => Key::SimClock,
        [ROOT, "sim", "truth", robot] => Key::SimTruth { robot },
        [ROOT, "cameras", camera, "observations"] => Key::Observations { camera },
        [ROOT, "cameras", camera, "info"] => Key::CameraInfo { camera },
        [ROOT, "cameras", camera, "image"] => Key::Image { camera },
        [ROOT, "cameras", camera, "source"] => Key::CameraSource { camera },
        [ROOT, "robots", robot, "prediction"] => Key::Prediction { robot },
        [ROOT, "robots", robot, "odometry"] => Key::Odometry { robot },
        [ROOT, "robots", robot, "setpoint"] => Key::Setpoint { robot },
        [ROOT, "robots", robot, "mission"] => Key::Mission { robot },
        [ROOT, "robots", robot, "state"] => Key::RobotState { robot },
        [ROOT, "robots", robot, "beacon"] => Key::Beacon { robot },
        [ROOT, "alive", role, id] => Key::Alive {
            role: Role::from_chunk(role)?,
            id,
        },
        _ => return None,
    };
    let id = match parsed {
        Key::FleetState | Key::FleetClock | Key::SimClock => return Some(parsed),
        Key::Alive { id, .. } => id,
        other => other.robot().or(other.camera())?,
    };
    validate_id(id).ok().map(|()| parsed)
}

/// The robot id of a concrete robot key: `robot_from_key("lps/robots/r1/odometry")` is
/// `Some("r1")`. Also answers for `lps/sim/truth/{id}` and `lps/alive/robot/{id}`.
pub fn robot_from_key(key: &str) -> Option<&str> {
    parse_key(key)?.robot()
}

/// The camera id of a concrete camera key: `camera_from_key("lps/cameras/c1/observations")` is
/// `Some("c1")`. Also answers for `lps/alive/edge/{id}`.
pub fn camera_from_key(key: &str) -> Option<&str> {
    parse_key(key)?.camera()
}

/// Whose a message is by its payload: the camera or the robot it names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner<'a> {
    Camera(&'a str),
    Robot(&'a str),
}

/// The one rule by which a message on a concrete key is taken: its payload names the camera or
/// robot of its key (a role subscribed to every camera's observations must not file one camera's
/// under another's). The reason when it does not.
pub fn check_owner(key: &str, owner: Owner<'_>) -> Result<(), &'static str> {
    match owner {
        Owner::Camera(id) if camera_from_key(key) != Some(id) => {
            Err("camera id differs from the key's")
        }
        Owner::Robot(id) if robot_from_key(key) != Some(id) => {
            Err("robot id differs from the key's")
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_payload_must_name_its_keys_camera_or_robot() {
        let obs = observations("c1");
        assert_eq!(check_owner(&obs, Owner::Camera("c1")), Ok(()));
        assert_eq!(
            check_owner(&obs, Owner::Camera("c2")),
            Err("camera id differs from the key's")
        );
        // A robot's message on a camera's key names no robot of that key.
        assert!(check_owner(&obs, Owner::Robot("c1")).is_err());
        let odo = odometry("r1");
        assert_eq!(check_owner(&odo, Owner::Robot("r1")), Ok(()));
        assert_eq!(
            check_owner(&odo, Owner::Robot("r2")),
            Err("robot id differs from the key's")
        );
        assert!(check_owner("lps/robots", Owner::Robot("r1")).is_err());
    }

    #[test]
    fn builds_every_key_of_the_design() {
        assert_eq!(observations("c1"), "lps/cameras/c1/observations");
        assert_eq!(camera_info("c1"), "lps/cameras/c1/info");
        assert_eq!(prediction("r1"), "lps/robots/r1/prediction");
        assert_eq!(odometry("r1"), "lps/robots/r1/odometry");
        assert_eq!(setpoint("r1"), "lps/robots/r1/setpoint");
        assert_eq!(mission("r1"), "lps/robots/r1/mission");
        assert_eq!(robot_state("r1"), "lps/robots/r1/state");
        assert_eq!(beacon("r1"), "lps/robots/r1/beacon");
        assert_eq!(FLEET_STATE, "lps/fleet/state");
        assert_eq!(alive(Role::Edge, "c1"), "lps/alive/edge/c1");
        assert_eq!(alive(Role::Fleet, "main"), "lps/alive/fleet/main");
        assert_eq!(alive(Role::Robot, "r1"), "lps/alive/robot/r1");
        assert_eq!(alive(Role::Sim, "sim"), "lps/alive/sim/sim");
        assert_eq!(sim_truth("r1"), "lps/sim/truth/r1");
        assert_eq!(SIM_CLOCK, "lps/sim/clock");
    }

    #[test]
    fn builds_wildcards() {
        assert_eq!(all_predictions(), "lps/robots/*/prediction");
        assert_eq!(all_observations(), "lps/cameras/*/observations");
        assert_eq!(all_odometry(), "lps/robots/*/odometry");
        assert_eq!(all_setpoints(), "lps/robots/*/setpoint");
        assert_eq!(all_missions(), "lps/robots/*/mission");
        assert_eq!(all_robot_states(), "lps/robots/*/state");
        assert_eq!(all_beacons(), "lps/robots/*/beacon");
        assert_eq!(all_camera_info(), "lps/cameras/*/info");
        assert_eq!(all_camera_sources(), "lps/cameras/*/source");
        assert_eq!(camera_source("c1"), "lps/cameras/c1/source");
        assert_eq!(all_sim_truth(), "lps/sim/truth/*");
        assert_eq!(all_alive(), "lps/alive/**");
        assert_eq!(alive_of_role(Role::Robot), "lps/alive/robot/*");
    }

    #[test]
    fn accepts_ordinary_ids() {
        for id in ["r1", "c1", "robot-07", "cam_north.2", "Ünïcode", "a"] {
            assert_eq!(validate_id(id), Ok(()), "{id}");
        }
        assert_eq!(validate_id(&"x".repeat(MAX_ID_LEN)), Ok(()));
    }

    #[test]
    fn rejects_ids_that_are_not_one_key_chunk() {
        assert_eq!(validate_id(""), Err(KeyError::Empty));
        for (id, c) in [
            ("r/1", '/'),
            ("r*", '*'),
            ("**", '*'),
            ("$*", '$'),
            ("r?x", '?'),
            ("r#1", '#'),
            ("r 1", ' '),
            ("r\t1", '\t'),
            ("r1\n", '\n'),
            ("r\u{0}", '\u{0}'),
        ] {
            assert_eq!(
                validate_id(id),
                Err(KeyError::ForbiddenChar {
                    id: id.to_owned(),
                    found: c
                }),
                "{id:?}"
            );
        }
        assert_eq!(
            validate_id("@admin"),
            Err(KeyError::Reserved {
                id: "@admin".into()
            })
        );
        assert!(matches!(
            validate_id(&"x".repeat(MAX_ID_LEN + 1)),
            Err(KeyError::TooLong { .. })
        ));
    }

    #[test]
    fn errors_say_what_is_wrong() {
        let err = validate_id("r/1").err().map(|e| e.to_string());
        assert_eq!(
            err.as_deref(),
            Some("id \"r/1\" contains '/', which a key chunk may not hold")
        );
    }

    #[test]
    fn parses_back_every_built_key() {
        let cases = [
            (observations("c1"), Key::Observations { camera: "c1" }),
            (camera_info("c2"), Key::CameraInfo { camera: "c2" }),
            (image("c3"), Key::Image { camera: "c3" }),
            (camera_source("c3"), Key::CameraSource { camera: "c3" }),
            (prediction("r1"), Key::Prediction { robot: "r1" }),
            (odometry("r1"), Key::Odometry { robot: "r1" }),
            (setpoint("r1"), Key::Setpoint { robot: "r1" }),
            (mission("r1"), Key::Mission { robot: "r1" }),
            (robot_state("r1"), Key::RobotState { robot: "r1" }),
            (beacon("r1"), Key::Beacon { robot: "r1" }),
            (FLEET_STATE.to_owned(), Key::FleetState),
            (
                alive(Role::Edge, "c1"),
                Key::Alive {
                    role: Role::Edge,
                    id: "c1",
                },
            ),
            (sim_truth("r9"), Key::SimTruth { robot: "r9" }),
            (SIM_CLOCK.to_owned(), Key::SimClock),
        ];
        for (key, expected) in cases {
            assert_eq!(parse_key(&key), Some(expected), "{key}");
        }
    }

    #[test]
    fn extracts_robot_and_camera_ids() {
        assert_eq!(robot_from_key("lps/robots/r1/odometry"), Some("r1"));
        assert_eq!(robot_from_key("lps/robots/r-2/setpoint"), Some("r-2"));
        assert_eq!(robot_from_key("lps/sim/truth/r3"), Some("r3"));
        assert_eq!(robot_from_key("lps/alive/robot/r4"), Some("r4"));
        assert_eq!(robot_from_key("lps/cameras/c1/observations"), None);
        assert_eq!(camera_from_key("lps/cameras/c1/observations"), Some("c1"));
        assert_eq!(camera_from_key("lps/cameras/c1/info"), Some("c1"));
        assert_eq!(camera_from_key("lps/alive/edge/c1"), Some("c1"));
        assert_eq!(camera_from_key("lps/robots/r1/odometry"), None);
    }

    #[test]
    fn refuses_keys_that_are_not_ours() {
        for key in [
            "",
            "lps",
            "lps/",
            "lps/robots",
            "lps/robots/r1",
            "lps/robots/r1/odometry/extra",
            "lps/robots/*/odometry",
            "lps/robots/**/odometry",
            "lps/robots//odometry",
            "lps/robots/r1/unknown",
            "lps/cameras/c1/prediction",
            "other/robots/r1/odometry",
            "lps/fleet/state/x",
            "lps/fleet/state/",
            "lps/robots/r1/odometry/",
            "lps/sim/clock/x",
            "lps/sim/truth",
            "lps/sim/truth/r1/x",
            "lps/alive/robot",
            "lps/alive/nobody/x",
            "lps/alive/robot/@x",
            "/lps/robots/r1/odometry",
        ] {
            assert_eq!(parse_key(key), None, "{key:?}");
        }
    }

    #[test]
    fn role_chunks_round_trip() {
        for role in Role::ALL {
            assert_eq!(Role::from_chunk(role.as_str()), Some(role));
        }
        assert_eq!(Role::from_chunk("Robot"), None);
    }
}
