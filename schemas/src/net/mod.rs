//! Zenoh session set-up and payload intake shared by every role's transport module (feature
//! `zenoh`). Each role's `transport.rs` is a thin adapter over these.
//!
//! - [`NetOptions`]: how a role joins the network. The embedded default is peer mode on
//!   loopback with multicast scouting off and explicit endpoints (CI containers have no
//!   multicast); distributed roles connect as clients to routers, or take a whole Zenoh config
//!   file. [`run_role`] opens the session, serves on it and closes it.
//! - [`Intake`]: decodes payloads with `schemas::decode`, counts every message received and every
//!   malformed one per stream, and logs malformed ones at most once per [`LOG_INTERVAL`] per
//!   stream, so a flood of garbage neither panics nor floods the log.
//! - Declarations every role makes: [`subscribe`], [`publisher`] (express, optionally at
//!   real-time priority), [`serve_json`] (a queryable answering a fixed JSON document),
//!   [`token`] (liveliness), [`get_each`] (a bounded query); and [`publish`] / [`reply_json`].
//! - [`learn_advert`]: the one rule by which every role learns a robot's beacon from an advert.
//! - [`FleetClient`] ([`client`]): the one typed client of the fleet (its state, a robot's
//!   state, missions and their answers, the edges' camera files, the fleet's clock), used by
//!   `lps status`, `lps goto`, the console, the Foxglove server, the demo and the tests.
//! - [`clock`]: the clock exchange on `lps/fleet/clock`, the fleet's side and every other role's.
//! - [`ros2`]: a ROS 2 node as rmw_zenoh makes one: its publishers and subscriptions, with
//!   their keys, attachments and liveliness tokens.

mod advert;
pub mod client;
pub mod clock;
mod intake;
pub mod metrics;
mod options;
pub mod ros2;
mod wire;

pub use advert::{AdvertRefused, BEACONS_STREAM, learn_advert};
pub use client::{ClientError, FleetClient, MissionEnd};
pub use intake::{Intake, LOG_INTERVAL};
pub use options::{
    DEFAULT_LISTEN, LOOPBACK_ANY_PORT, NetError, NetMode, NetOptions, Stop, run_agents, run_role,
};
pub use wire::{
    Urgency, get_each, publish, publisher, put, queryable, reply_error, reply_json, serve_counters,
    serve_json, serve_json_of, subscribe, subscribe_json, subscribe_owned, token, watched,
};
