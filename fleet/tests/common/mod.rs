//! Fixtures shared by the fleet's integration tests.
#![allow(dead_code)]

pub mod maps;
pub mod selfcal_scene;
pub mod synthetic;
