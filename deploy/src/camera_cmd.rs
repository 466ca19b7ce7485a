//! `lps camera check FILE`: validate a camera file and say what it describes.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;
use schemas::camera::Camera;

#[derive(Debug, Subcommand)]
pub enum CameraCommand {
    /// Validate a camera file (JSON, or ROS camera_info YAML) and print its focal lengths, field
    /// of view and the world position of its optical centre.
    Check {
        /// The camera file.
        file: PathBuf,
    },
}

pub fn run(cmd: CameraCommand) -> Result<ExitCode> {
    match cmd {
        CameraCommand::Check { file } => {
            let camera = Camera::load(&file)?;
            print!("{}", describe(&camera)?);
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn describe(camera: &Camera) -> Result<String> {
    let i = &camera.intrinsics;
    let d = &i.distortion;
    let (h, v, diag) = camera.field_of_view_rad()?;
    let mut s = format!(
        "camera {}: {}×{} px\n\
         focal length   fx = {:.3} px, fy = {:.3} px\n\
         principal pt   u0 = {:.3} px, v0 = {:.3} px\n\
         distortion     k1 = {}, k2 = {}, p1 = {}, p2 = {}, k3 = {}\n\
         field of view  {:.2}° horizontal, {:.2}° vertical, {:.2}° diagonal\n",
        camera.name,
        camera.width,
        camera.height,
        i.fx,
        i.fy,
        i.cx,
        i.cy,
        d.k1,
        d.k2,
        d.p1,
        d.p2,
        d.k3,
        h.to_degrees(),
        v.to_degrees(),
        diag.to_degrees()
    );
    match camera.centre_in_world() {
        Ok(c) => {
            s += &format!(
                "optical centre ({:.4}, {:.4}, {:.4}) m in the world\n",
                c.x, c.y, c.z
            )
        }
        Err(_) => s += "extrinsics     none (intrinsics only)\n",
    }
    Ok(s)
}
