//! Validation of a scenario file, step by step: each step turns one part of the file as
//! written into its validated type, or names the field that is wrong.

use nalgebra::{Point2, Point3, UnitVector3, Vector3};

use super::cameras;
use super::checks::{finite, finite_nonneg, finite_pos};
use super::raw::{
    RawCamera, RawLighting, RawMap, RawMission, RawRobot, RawScenario, RawSensor, RawSim,
};
use super::source::ScenarioText;
use super::{
    LightSpot, Lighting, Map, MissionSpec, Obstacle, OdometryErrorModel, Region, RobotSpec,
    Scenario, ScenarioError, SensorSettings, SimSettings,
};
use crate::beacon::{BeaconRegistry, t_design};
use crate::camera::Camera;
use crate::geometry::{Pose2, Wall, boundary_walls, signed_area, wrap_angle};

/// Slowest integration rate the simulated robot accepts (Hz).
const MIN_PHYSICS_RATE_HZ: f64 = 200.0;
/// A polygon of less area than this (m²) is a line or a point, not a room or an obstacle.
const MIN_POLYGON_AREA_M2: f64 = 1e-6;

/// The validated scenario of a file read as `raw`.
pub(super) fn scenario(src: &ScenarioText, raw: RawScenario) -> Result<Scenario, ScenarioError> {
    if raw.name.trim().is_empty() {
        return Err(src.invalid("name", "must not be empty"));
    }
    let sim = sim(src, &raw.sim)?;
    let sensor = sensor(src, &raw.sensor)?;
    let lighting = lighting(src, &raw.lighting)?;
    let map = map(src, &raw.map)?;
    let mut cameras = cameras(src, &raw.cameras)?;
    let (unsurveyed, knocks) = camera_events(src, &raw.cameras)?;
    let timings = raw
        .cameras
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let seed = sim.seed ^ super::name_hash(&format!("{}/phase", c.name));
            super::timing::timing(src, i, c, &sim, seed)
        })
        .collect::<Result<Vec<_>, _>>()?;
    // The camera files say how each driver stamps, as a user measures it.
    for (c, t) in cameras.iter_mut().zip(&timings) {
        if t.stamp_latency_s > 0.0 {
            c.stamp_latency_s = t.stamp_latency_s;
        }
    }
    let robots = robots(src, &raw.robots, &map)?;
    let missions = missions(src, &raw.missions, &robots, &map)?;
    Ok(Scenario {
        name: raw.name,
        description: raw.description,
        sim,
        sensor,
        lighting,
        map,
        cameras,
        unsurveyed,
        knocks,
        timings,
        robots,
        missions,
    })
}

/// The cameras the system is not told the pose of, and the knocks.
fn camera_events(
    src: &ScenarioText,
    raw: &[RawCamera],
) -> Result<(Vec<String>, Vec<super::CameraKnock>), ScenarioError> {
    let mut unsurveyed = Vec::new();
    let mut knocks = Vec::new();
    for (i, c) in raw.iter().enumerate() {
        if c.surveyed == Some(false) {
            unsurveyed.push(c.name.clone());
        }
        let Some(k) = &c.knock else { continue };
        let f = |name: &str| format!("cameras[{i}].knock.{name}");
        finite_nonneg(src, &f("at_s"), k.at_s)?;
        finite(src, &f("deg"), &[k.deg])?;
        let axis = k.axis.unwrap_or([0.0, 0.0, 1.0]);
        finite(src, &f("axis"), &axis)?;
        let axis = nalgebra::Vector3::from(axis)
            .try_normalize(1e-9)
            .ok_or_else(|| src.invalid(&f("axis"), "must not be zero"))?;
        knocks.push(super::CameraKnock {
            camera: c.name.clone(),
            at_s: k.at_s,
            world_turn: nalgebra::Rotation3::new(axis * k.deg.to_radians()),
        });
    }
    Ok((unsurveyed, knocks))
}

/// `[sim]`: rates, exposure, seed, time scale, range.
fn sim(src: &ScenarioText, s: &RawSim) -> Result<SimSettings, ScenarioError> {
    let sim = SimSettings {
        frame_rate_hz: finite_pos(src, "sim.frame_rate_hz", s.frame_rate_hz)?,
        exposure_s: finite_nonneg(src, "sim.exposure_s", s.exposure_s)?,
        seed: s.seed,
        time_scale: finite_pos(src, "sim.time_scale", s.time_scale)?,
        control_rate_hz: finite_pos(src, "sim.control_rate_hz", s.control_rate_hz)?,
        physics_rate_hz: finite_pos(src, "sim.physics_rate_hz", s.physics_rate_hz)?,
        odometry_rate_hz: finite_pos(src, "sim.odometry_rate_hz", s.odometry_rate_hz)?,
        duration_s: match s.duration_s {
            Some(d) => Some(finite_pos(src, "sim.duration_s", d)?),
            None => None,
        },
        max_range_m: finite_pos(src, "sim.max_range_m", s.max_range_m)?,
        trigger: s.trigger,
    };
    if sim.physics_rate_hz < MIN_PHYSICS_RATE_HZ {
        return Err(src.invalid(
            "sim.physics_rate_hz",
            format!(
                "must be at least 200 Hz (the simulated robot integrates at ≥ 200 Hz), not {}",
                sim.physics_rate_hz
            ),
        ));
    }
    if sim.exposure_s * sim.frame_rate_hz > 1.0 {
        return Err(src.invalid(
            "sim.exposure_s",
            format!(
                "{} s is longer than a frame period at {} Hz",
                sim.exposure_s, sim.frame_rate_hz
            ),
        ));
    }
    Ok(sim)
}

/// `[sensor]`: the camera sensor's noise, blur, supersampling and beacon radiance.
fn sensor(src: &ScenarioText, r: &RawSensor) -> Result<SensorSettings, ScenarioError> {
    let sensor = SensorSettings {
        read_noise_sigma: finite_nonneg(src, "sensor.read_noise_sigma", r.read_noise_sigma)?,
        shot_noise_gain: finite_nonneg(src, "sensor.shot_noise_gain", r.shot_noise_gain)?,
        blur_sigma_px: finite_nonneg(src, "sensor.blur_sigma_px", r.blur_sigma_px)?,
        supersample: r.supersample,
        saturation: finite_pos(src, "sensor.saturation", r.saturation)?,
        beacon_radiance: finite_nonneg(src, "sensor.beacon_radiance", r.beacon_radiance)?,
        beacon_beam_exponent: finite_nonneg(
            src,
            "sensor.beacon_beam_exponent",
            r.beacon_beam_exponent,
        )?,
    };
    if !(1..=64).contains(&sensor.supersample) {
        return Err(src.invalid(
            "sensor.supersample",
            format!("must be from 1 to 64, not {}", sensor.supersample),
        ));
    }
    Ok(sensor)
}

/// `[lighting]`: ambient level and bright spots.
fn lighting(src: &ScenarioText, raw: &RawLighting) -> Result<Lighting, ScenarioError> {
    let mut spots = Vec::new();
    for (i, sp) in raw.spots.iter().enumerate() {
        let f = |name: &str| format!("lighting.spots[{i}].{name}");
        finite(src, &f("centre"), &sp.centre)?;
        finite(src, &f("normal"), &sp.normal)?;
        let normal = Vector3::from(sp.normal);
        let Some(normal) = normal.try_normalize(1e-9) else {
            return Err(src.invalid(&f("normal"), "must not be zero"));
        };
        spots.push(LightSpot {
            kind: sp.kind,
            centre: Point3::from(sp.centre),
            normal: UnitVector3::new_unchecked(normal),
            radius_m: finite_pos(src, &f("radius_m"), sp.radius_m)?,
            level: finite_nonneg(src, &f("level"), sp.level)?,
        });
    }
    Ok(Lighting {
        ambient: finite_nonneg(src, "lighting.ambient", raw.ambient)?,
        spots,
    })
}

/// `[map]`: free space, extra walls, obstacles; the walls of free space computed.
fn map(src: &ScenarioText, raw: &RawMap) -> Result<Map, ScenarioError> {
    if raw.free_space.is_empty() {
        return Err(src.invalid("map.free_space", "needs at least one room or corridor"));
    }
    let mut free_space = Vec::new();
    for (i, r) in raw.free_space.iter().enumerate() {
        free_space.push(Region {
            name: r.name.clone(),
            polygon: polygon(src, &format!("map.free_space[{i}].polygon"), &r.polygon)?,
        });
    }
    let mut extra_walls = Vec::new();
    for (i, w) in raw.walls.iter().enumerate() {
        finite(src, &format!("map.walls[{i}].from"), &w.from)?;
        finite(src, &format!("map.walls[{i}].to"), &w.to)?;
        extra_walls.push(Wall {
            a: Point2::from(w.from),
            b: Point2::from(w.to),
        });
    }
    let mut obstacles = Vec::new();
    for (i, o) in raw.obstacles.iter().enumerate() {
        obstacles.push(Obstacle {
            region: Region {
                name: o.name.clone(),
                polygon: polygon(src, &format!("map.obstacles[{i}].polygon"), &o.polygon)?,
            },
            height_m: finite_pos(src, &format!("map.obstacles[{i}].height_m"), o.height_m)?,
        });
    }
    let polygons: Vec<&[Point2<f64>]> = free_space.iter().map(|r| r.polygon.as_slice()).collect();
    let mut walls = boundary_walls(&polygons);
    walls.extend(extra_walls.iter().copied());
    Ok(Map {
        free_space,
        extra_walls,
        obstacles,
        walls,
    })
}

/// `[[cameras]]`, names unique (ignoring case).
fn cameras(src: &ScenarioText, raw: &[RawCamera]) -> Result<Vec<Camera>, ScenarioError> {
    let mut cameras: Vec<Camera> = Vec::new();
    for (i, c) in raw.iter().enumerate() {
        let camera = cameras::camera(src, i, c)?;
        if cameras
            .iter()
            .any(|o| o.name.eq_ignore_ascii_case(&camera.name))
        {
            return Err(src.invalid(
                &format!("cameras[{i}].name"),
                format!("{:?} is used by another camera", camera.name),
            ));
        }
        cameras.push(camera);
    }
    Ok(cameras)
}

/// `[[robots]]`: ids unique, starts in free space, beacons told apart.
fn robots(
    src: &ScenarioText,
    raw: &[RawRobot],
    map: &Map,
) -> Result<Vec<RobotSpec>, ScenarioError> {
    let mut robots: Vec<RobotSpec> = Vec::new();
    for (i, rr) in raw.iter().enumerate() {
        let robot = robot(src, i, rr)?;
        if robots.iter().any(|o| o.id == robot.id) {
            return Err(src.invalid(
                &format!("robots[{i}].id"),
                format!("{:?} is used by another robot", robot.id),
            ));
        }
        if !map.is_free(&Point2::new(robot.start.x_m, robot.start.y_m)) {
            return Err(src.invalid(
                &format!("robots[{i}].start"),
                format!(
                    "({}, {}) is not in free space",
                    robot.start.x_m, robot.start.y_m
                ),
            ));
        }
        robots.push(robot);
    }
    let registry = BeaconRegistry {
        designs: robots.iter().map(|r| r.beacon.clone()).collect(),
    };
    registry
        .validate()
        .map_err(|reason| src.invalid("robots", format!("beacons: {reason}")))?;
    Ok(robots)
}

/// `[[missions]]`: each for a robot of the scenario, through points in free space.
fn missions(
    src: &ScenarioText,
    raw: &[RawMission],
    robots: &[RobotSpec],
    map: &Map,
) -> Result<Vec<MissionSpec>, ScenarioError> {
    let mut missions = Vec::new();
    for (i, m) in raw.iter().enumerate() {
        let f = |name: &str| format!("missions[{i}].{name}");
        if !robots.iter().any(|r| r.id == m.robot) {
            return Err(src.invalid(
                &f("robot"),
                format!("names robot {:?}, which is not in `robots`", m.robot),
            ));
        }
        if m.waypoints.is_empty() {
            return Err(src.invalid(&f("waypoints"), "needs at least one point (the goal)"));
        }
        for (k, p) in m.waypoints.iter().enumerate() {
            let name = format!("missions[{i}].waypoints[{k}]");
            finite(src, &name, p)?;
            if !map.is_free(&Point2::new(p[0], p[1])) {
                return Err(
                    src.invalid(&name, format!("({}, {}) is not in free space", p[0], p[1]))
                );
            }
        }
        let final_heading_rad = match m.final_heading_deg {
            Some(h) => {
                finite(src, &f("final_heading_deg"), &[h])?;
                Some(wrap_angle(h.to_radians()))
            }
            None => None,
        };
        let speed_mps = match m.speed_mps {
            Some(v) => Some(finite_pos(src, &f("speed_mps"), v)?),
            None => None,
        };
        missions.push(MissionSpec {
            robot: m.robot.clone(),
            waypoints: m.waypoints.clone(),
            final_heading_rad,
            speed_mps,
            start_s: finite_nonneg(src, &f("start_s"), m.start_s)?,
        });
    }
    Ok(missions)
}

/// The `i`-th robot: id, beacon, start, wheels, odometry error model.
fn robot(src: &ScenarioText, i: usize, r: &RawRobot) -> Result<RobotSpec, ScenarioError> {
    let f = |name: &str| format!("robots[{i}].{name}");
    if r.id.is_empty()
        || !r
            .id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(src.invalid(
            &f("id"),
            format!(
                "{:?} must be non-empty ASCII letters, digits, '_' or '-' (it is a key segment)",
                r.id
            ),
        ));
    }
    let b = &r.beacon;
    let mut beacon = t_design(
        &r.id,
        finite_pos(src, &f("beacon.stem_m"), b.stem_m)?,
        finite_pos(src, &f("beacon.half_bar_m"), b.half_bar_m)?,
        finite_pos(src, &f("beacon.height_m"), b.height_m)?,
    );
    beacon.element_diameter_m =
        finite_pos(src, &f("beacon.element_diameter_m"), b.element_diameter_m)?;
    beacon
        .validate()
        .map_err(|reason| src.invalid(&f("beacon"), reason))?;
    finite(src, &f("start"), &r.start)?;
    let o = &r.odometry;
    let rel = |name: &str, v: f64| -> Result<f64, ScenarioError> {
        if v.is_finite() && v.abs() < 0.5 {
            Ok(v)
        } else {
            Err(src.invalid(
                &f(name),
                format!("must be a relative error within ±0.5, not {v}"),
            ))
        }
    };
    let odometry = OdometryErrorModel {
        left_radius_error: rel("odometry.left_radius_error", o.left_radius_error)?,
        right_radius_error: rel("odometry.right_radius_error", o.right_radius_error)?,
        wheel_base_error: rel("odometry.wheel_base_error", o.wheel_base_error)?,
        slip_sigma: finite_nonneg(src, &f("odometry.slip_sigma"), o.slip_sigma)?,
        slip_correlation_s: finite_pos(
            src,
            &f("odometry.slip_correlation_s"),
            o.slip_correlation_s,
        )?,
        encoder_ticks_per_rev: o.encoder_ticks_per_rev,
        encoder_noise_ticks: finite_nonneg(
            src,
            &f("odometry.encoder_noise_ticks"),
            o.encoder_noise_ticks,
        )?,
    };
    if odometry.encoder_ticks_per_rev == 0 {
        return Err(src.invalid(&f("odometry.encoder_ticks_per_rev"), "must be positive"));
    }
    if odometry.slip_sigma >= 0.5 {
        return Err(src.invalid(&f("odometry.slip_sigma"), "must be below 0.5 (relative)"));
    }
    Ok(RobotSpec {
        id: r.id.clone(),
        beacon,
        start: Pose2 {
            x_m: r.start[0],
            y_m: r.start[1],
            yaw_rad: wrap_angle(r.start[2].to_radians()),
        },
        wheel_base_m: finite_pos(src, &f("wheel_base_m"), r.wheel_base_m)?,
        wheel_radius_m: finite_pos(src, &f("wheel_radius_m"), r.wheel_radius_m)?,
        max_speed_mps: finite_pos(src, &f("max_speed_mps"), r.max_speed_mps)?,
        max_accel_mps2: finite_pos(src, &f("max_accel_mps2"), r.max_accel_mps2)?,
        odometry,
    })
}

fn polygon(
    src: &ScenarioText,
    field: &str,
    pts: &[[f64; 2]],
) -> Result<Vec<Point2<f64>>, ScenarioError> {
    if pts.len() < 3 {
        return Err(src.invalid(field, format!("needs at least 3 points, has {}", pts.len())));
    }
    for p in pts {
        finite(src, field, p)?;
    }
    let poly: Vec<Point2<f64>> = pts.iter().map(|p| Point2::new(p[0], p[1])).collect();
    if signed_area(&poly).abs() < MIN_POLYGON_AREA_M2 {
        return Err(src.invalid(field, "encloses no area"));
    }
    Ok(poly)
}
