//! A camera host as a user describes it (`lps edge`): its cameras by file or by a scenario's
//! camera name, where their frames come from by name (`sim`, `projected`, `ros2:TOPIC`,
//! `gst:PIPELINE`, a directory of images), the beacon registry to start with; turned into one [`Config`] per
//! camera for [`crate::run_many`]. A simulated host's cameras share one world.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use schemas::beacon::BeaconRegistry;
use schemas::camera::Camera;
use schemas::clock::Clock;
use schemas::net::NetOptions;
use schemas::ros2::rmw::{self, HashMode, RmwError};
use schemas::scenario::Scenario;
use schemas::timesync::RoleTime;

use crate::config::{Config, ConfigError, scenario_camera};
use crate::sim::world::SimWorld;
use crate::source::SourceError;

/// Where a host's frames come from, by the name a user gives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceName {
    /// Rendered from the simulator's truth.
    Sim,
    /// What the detector would report, projected from the truth with its noise, no frames.
    Projected,
    /// A ROS 2 camera's `sensor_msgs/msg/Image` on this topic (fully qualified).
    Ros2(String),
    /// The images of a directory.
    Directory(PathBuf),
    /// A GStreamer pipeline (the user's part: the edge ends it in its own appsink).
    Gst(String),
}

impl std::fmt::Display for SourceName {
    /// The name as a user gives it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceName::Sim => f.write_str("sim"),
            SourceName::Projected => f.write_str("projected"),
            SourceName::Ros2(topic) => write!(f, "ros2:{topic}"),
            SourceName::Directory(dir) => write!(f, "{}", dir.display()),
            SourceName::Gst(pipeline) => write!(f, "gst:{pipeline}"),
        }
    }
}

impl SourceName {
    /// `sim`, `projected`, `ros2:TOPIC` (a relative topic is taken in the root namespace),
    /// `gst:PIPELINE` (refused with GStreamer's message when it does not parse, and in a build
    /// without GStreamer) or a directory of images.
    pub fn parse(text: &str) -> Result<SourceName, HostError> {
        if let Some(pipeline) = text.strip_prefix("gst:") {
            return gst_source(text, pipeline.trim());
        }
        match text {
            "sim" => Ok(SourceName::Sim),
            "projected" => Ok(SourceName::Projected),
            _ => match text.strip_prefix("ros2:") {
                Some(topic) => rmw::full_topic(topic)
                    .map(SourceName::Ros2)
                    .map_err(|e| HostError::Topic(text.to_string(), e)),
                None if Path::new(text).is_dir() => Ok(SourceName::Directory(text.into())),
                None => Err(HostError::Source(text.to_string())),
            },
        }
    }

    /// A simulated source (several cameras may share its process and world).
    pub fn simulated(&self) -> bool {
        matches!(self, SourceName::Sim | SourceName::Projected)
    }
}

/// A `gst:` source, its pipeline checked by GStreamer's parser.
#[cfg(feature = "gstreamer")]
fn gst_source(text: &str, pipeline: &str) -> Result<SourceName, HostError> {
    if pipeline.is_empty() {
        return Err(HostError::NoPipeline(text.to_string()));
    }
    crate::source::gst::check_pipeline(pipeline)?;
    Ok(SourceName::Gst(pipeline.to_string()))
}

/// A `gst:` source in a build without GStreamer: refused, saying how to get it.
#[cfg(not(feature = "gstreamer"))]
fn gst_source(text: &str, _pipeline: &str) -> Result<SourceName, HostError> {
    Err(SourceError::NoGstreamer(text.to_string()).into())
}

/// A camera host that cannot be set up, naming what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    #[error(
        "source {0:?}: neither `sim`, `projected`, `ros2:TOPIC`, `gst:PIPELINE` nor a directory of images"
    )]
    Source(String),
    #[error(
        "source {0:?}: no pipeline after `gst:` (e.g. `gst:v4l2src ! video/x-raw,format=GRAY8`)"
    )]
    NoPipeline(String),
    #[error(transparent)]
    FrameSource(#[from] SourceError),
    #[error("source {0:?}: {1}")]
    Topic(String, RmwError),
    #[error(
        "source {0:?}: one camera per process (several cameras share a process with source sim or projected)"
    )]
    OneCamera(String),
    #[error("source {0:?} needs a scenario (its lighting, sensor and robots)")]
    NoScenario(String),
    #[error("camera {0}: no such camera file (a scenario's camera is named with a scenario)")]
    NoCameraFile(String),
    #[error(
        "camera {name}: neither a camera file nor a camera of {scenario} (its cameras: {known})"
    )]
    NotInScenario {
        name: String,
        scenario: String,
        known: String,
    },
    #[error(transparent)]
    CameraFile(#[from] schemas::files::FileError),
    #[error(transparent)]
    World(#[from] crate::sim::world::WorldError),
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// What a camera host runs.
#[derive(Debug)]
pub struct HostSpec {
    /// Each camera: a camera file, or the name of one of the scenario's cameras.
    pub cameras: Vec<PathBuf>,
    pub source: SourceName,
    /// The scenario (its file, for errors): a simulated source's world; cameras by name.
    pub scenario: Option<(PathBuf, Scenario)>,
    /// The registry to start with (robots' adverts are learned too); a simulated camera takes
    /// its scenario's unless one with designs is given.
    pub registry: Option<BeaconRegistry>,
    /// A directory source's frame rate, frames per second, and whether it starts again.
    pub rate_hz: f64,
    pub looping: bool,
    /// A ROS 2 camera's domain and key format.
    pub ros2: (u32, HashMode),
    pub net: NetOptions,
    /// The host's clock (the true time), shared by its cameras, and their times in fleet time.
    pub clock: Arc<dyn Clock>,
    pub time: Arc<RoleTime>,
}

impl HostSpec {
    /// One edge [`Config`] per camera, in the order given.
    pub fn configs(self) -> Result<Vec<Config>, HostError> {
        let source_text = || self.source.to_string();
        if self.cameras.len() > 1 && !self.source.simulated() {
            return Err(HostError::OneCamera(source_text()));
        }
        let scenario = self.scenario.as_ref().map(|(p, sc)| (p.as_path(), sc));
        // The cameras first: a camera that is not there is the first thing to say.
        let cameras = (self.cameras.iter())
            .map(|name| camera_named(name, scenario))
            .collect::<Result<Vec<_>, _>>()?;
        let world = match (scenario, self.source.simulated()) {
            (_, false) => None,
            (Some((_, sc)), true) => Some(Arc::new(SimWorld::new(sc)?)),
            (None, true) => return Err(HostError::NoScenario(source_text())),
        };
        let mut all = Vec::with_capacity(cameras.len());
        for camera in cameras {
            let (net, clock, time) = (self.net.clone(), self.clock.clone(), self.time.clone());
            let mut config = match (&self.source, &world) {
                (SourceName::Sim, Some(w)) => Config::simulated(w, camera, net, clock, time)?,
                (SourceName::Projected, Some(w)) => Config::projected(w, camera, net, clock, time)?,
                (SourceName::Ros2(topic), _) => {
                    let (domain, mode) = self.ros2;
                    Config::ros2(camera, topic.clone(), domain, mode, net, clock, time)
                }
                (SourceName::Gst(pipeline), _) => {
                    Config::gstreamer(camera, pipeline.clone(), net, clock, time)
                }
                (SourceName::Directory(dir), _) => {
                    let (rate, looping) = (self.rate_hz, self.looping);
                    Config::directory(camera, dir.clone(), rate, looping, net, clock, time)
                }
                (SourceName::Sim | SourceName::Projected, None) => {
                    return Err(HostError::NoScenario(source_text()));
                }
            };
            if let Some(registry) = self.registry.as_ref().filter(|r| !r.designs.is_empty()) {
                config.registry = registry.clone();
            }
            all.push(config);
        }
        Ok(all)
    }
}

/// A camera by what a user names it with: a camera file, or (with a scenario) one of its
/// cameras by name, any case.
pub fn camera_named(arg: &Path, scenario: Option<(&Path, &Scenario)>) -> Result<Camera, HostError> {
    if arg.is_file() {
        return Ok(Camera::load(arg)?);
    }
    let name = arg.to_string_lossy().into_owned();
    let Some((path, sc)) = scenario else {
        return Err(HostError::NoCameraFile(name));
    };
    scenario_camera(sc, &name).ok_or_else(|| HostError::NotInScenario {
        name,
        scenario: path.display().to_string(),
        known: (sc.cameras.iter())
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn sources_are_named_as_a_user_gives_them() {
        assert_eq!(SourceName::parse("sim").unwrap(), SourceName::Sim);
        assert_eq!(
            SourceName::parse("projected").unwrap(),
            SourceName::Projected
        );
        assert_eq!(
            SourceName::parse("ros2:camera/image_raw").unwrap(),
            SourceName::Ros2("/camera/image_raw".into())
        );
        let dir = env!("CARGO_MANIFEST_DIR");
        assert_eq!(
            SourceName::parse(dir).unwrap(),
            SourceName::Directory(dir.into())
        );
        let e = SourceName::parse("ros2:").unwrap_err().to_string();
        assert!(e.starts_with("source \"ros2:\": no ROS 2 topic"), "{e}");
        let e = SourceName::parse("/no/such/dir").unwrap_err().to_string();
        assert!(e.contains("neither `sim`"), "{e}");
    }

    #[cfg(not(feature = "gstreamer"))]
    #[test]
    fn a_gstreamer_source_in_a_build_without_it_says_how_to_get_it() {
        let e = SourceName::parse("gst:videotestsrc")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("built without GStreamer: rebuild with --features gstreamer"),
            "{e}"
        );
    }

    #[cfg(feature = "gstreamer")]
    #[test]
    fn a_gstreamer_source_is_its_pipeline_checked_by_gstreamer() {
        assert_eq!(
            SourceName::parse("gst: videotestsrc ! video/x-raw,format=GRAY8").unwrap(),
            SourceName::Gst("videotestsrc ! video/x-raw,format=GRAY8".into())
        );
        let e = SourceName::parse("gst:").unwrap_err().to_string();
        assert!(e.contains("no pipeline after `gst:`"), "{e}");
        // GStreamer's own words.
        let e = SourceName::parse("gst:nosuchelement ! fakesink")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no element \"nosuchelement\""), "{e}");
    }
}
