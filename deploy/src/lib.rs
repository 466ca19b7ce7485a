//! What the `lps` command runs that tests need too: the embedded world (every role of a
//! scenario in one process on a loopback Zenoh network).

pub mod demo;
pub mod report;
pub mod world;
