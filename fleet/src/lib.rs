//! The central fleet service's logic: multi-view fusion (paper §4), one EKF per robot and one
//! planner and tracking controller per robot (paper §5). Pure functions and structs over
//! nalgebra types; [`service`] is the core that holds every rule of the service, and
//! [`transport`] the one module that knows Zenoh (wire → transport → service → transport →
//! wire). A fleet is started one way: a [`Config`] (from a scenario, from files, or field by
//! field) handed to [`run`].

pub mod clocks;
pub mod config;
pub mod ekf;
pub mod estimator;
pub mod fusion;
pub mod grouping;
pub mod keep;
pub mod localize;
pub mod missions;
pub mod placement;
pub mod plan;
pub mod read_model;
pub mod ros2;
pub mod selfcal;
pub mod service;
pub mod stats;
pub mod tap;
pub mod transport;

pub use config::{Config, ConfigError, Ros2Options};
pub use transport::{FleetError, run};
