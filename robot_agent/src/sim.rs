//! The simulated differential-drive robot: a drive backend with wheel-size and wheel-base
//! error, slip, acceleration limits and quantised, noisy encoders (docs/DESIGN.md "Simulation").
//!
//! Kinematics are the paper's (eq. 37–39): with ground speeds V_L, V_R of the wheels and wheel
//! base b, the robot moves at v = (V_R + V_L)/2 and turns at ω = (V_R − V_L)/b. The simulation
//! integrates them at a fixed physics rate (≥ 200 Hz), each step along the exact arc.
//!
//! What is true and what the robot believes differ as the scenario's odometry error model says:
//! - the robot commands wheel speeds in its *nominal* model: a wheel commanded to V turns at
//!   V / r_nominal rad/s, limited in speed and acceleration;
//! - its true radius is r_nominal·(1 + e_L or e_R), its true wheel base b_nominal·(1 + e_b);
//! - each wheel slips: its ground speed is rim speed × (1 − s), s a Gauss–Markov process
//!   (zero mean, σ = `slip_sigma`, correlation time `slip_correlation_s`);
//! - the encoders count whole ticks of true wheel rotation, read with white noise; odometry
//!   reports cumulative distances = ticks × 2π r_nominal / ticks_per_rev.
//!
//! Frames and units: world frame of docs/DESIGN.md (metres, yaw from +X counter-clockwise in
//! (−π, π]); speeds m/s; time `u64` ns of sim time.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use schemas::geometry::Pose2;
use schemas::messages::{Odometry, SimTruth};
use schemas::scenario::{OdometryErrorModel, RobotSpec};

/// The slowest physics rate accepted: the simulated robot integrates at ≥ 200 Hz.
pub const MIN_PHYSICS_RATE_HZ: f64 = 200.0;
/// Nanoseconds per second.
const NS_PER_S: f64 = 1e9;

/// Errors of the simulated robot.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimRobotError {
    #[error("robot {robot}: physics rate must be at least {MIN_PHYSICS_RATE_HZ} Hz, not {rate_hz}")]
    PhysicsRate { robot: String, rate_hz: f64 },
    #[error("robot {robot}: {field} must be finite and positive, not {value}")]
    Parameter {
        robot: String,
        field: &'static str,
        value: f64,
    },
}

/// One simulated robot: its true state, its wheels and encoders.
#[derive(Debug, Clone)]
pub struct SimRobot {
    id: String,
    nominal_radius_m: f64,
    true_radius_m: [f64; 2],
    true_base_m: f64,
    max_speed_mps: f64,
    max_accel_mps2: f64,
    model: OdometryErrorModel,
    step_ns: u64,
    time_ns: u64,
    pose: Pose2,
    /// Commanded wheel speeds (nominal ground speed, m/s), after the speed limit.
    target_mps: [f64; 2],
    /// Wheel angular speeds now (rad/s), after the acceleration limit.
    wheel_radps: [f64; 2],
    /// True ground speeds of the last step, m/s.
    ground_mps: [f64; 2],
    slip: [f64; 2],
    /// True ground distance rolled by each wheel since the start, metres.
    travel_m: [f64; 2],
    /// True wheel rotation since the start, radians.
    wheel_angle_rad: [f64; 2],
    rng: ChaCha8Rng,
}

impl SimRobot {
    /// A robot at its start pose at sim time `start_ns`, integrating at `physics_rate_hz`,
    /// its random processes seeded by `seed`.
    pub fn new(
        spec: &RobotSpec,
        physics_rate_hz: f64,
        start_ns: u64,
        seed: u64,
    ) -> Result<SimRobot, SimRobotError> {
        if !(physics_rate_hz.is_finite() && physics_rate_hz >= MIN_PHYSICS_RATE_HZ) {
            return Err(SimRobotError::PhysicsRate {
                robot: spec.id.clone(),
                rate_hz: physics_rate_hz,
            });
        }
        for (field, value) in [
            ("wheel_radius_m", spec.wheel_radius_m),
            ("wheel_base_m", spec.wheel_base_m),
            ("max_speed_mps", spec.max_speed_mps),
            ("max_accel_mps2", spec.max_accel_mps2),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SimRobotError::Parameter {
                    robot: spec.id.clone(),
                    field,
                    value,
                });
            }
        }
        let m = spec.odometry;
        Ok(SimRobot {
            id: spec.id.clone(),
            nominal_radius_m: spec.wheel_radius_m,
            true_radius_m: [
                spec.wheel_radius_m * (1.0 + m.left_radius_error),
                spec.wheel_radius_m * (1.0 + m.right_radius_error),
            ],
            true_base_m: spec.wheel_base_m * (1.0 + m.wheel_base_error),
            max_speed_mps: spec.max_speed_mps,
            max_accel_mps2: spec.max_accel_mps2,
            model: m,
            step_ns: (NS_PER_S / physics_rate_hz).floor().max(1.0) as u64,
            time_ns: start_ns,
            pose: spec.start,
            target_mps: [0.0; 2],
            wheel_radps: [0.0; 2],
            ground_mps: [0.0; 2],
            slip: [0.0; 2],
            travel_m: [0.0; 2],
            wheel_angle_rad: [0.0; 2],
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    /// Sim time of the state, ns.
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// The true pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// True forward speed and turn rate of the last step (m/s, rad/s).
    pub fn twist(&self) -> (f64, f64) {
        let [l, r] = self.ground_mps;
        ((l + r) / 2.0, (r - l) / self.true_base_m)
    }

    /// True ground distances (left, right) the wheels have rolled since the start, metres:
    /// what perfect odometry would report.
    pub fn true_travel_m(&self) -> (f64, f64) {
        (self.travel_m[0], self.travel_m[1])
    }

    /// Command wheel speeds V_L, V_R (m/s, in the robot's nominal model), clamped to the speed
    /// limit; the wheels reach them within the acceleration limit. Non-finite speeds stop it.
    pub fn command(&mut self, v_left_mps: f64, v_right_mps: f64) {
        let clamp = |v: f64| {
            if v.is_finite() {
                v.clamp(-self.max_speed_mps, self.max_speed_mps)
            } else {
                0.0
            }
        };
        self.target_mps = [clamp(v_left_mps), clamp(v_right_mps)];
    }

    /// Apply the setpoint intake's wheel command (`crate::intake`): the drive backend's input.
    pub fn apply(&mut self, cmd: &crate::intake::WheelCommand) {
        self.command(cmd.v_left_mps, cmd.v_right_mps);
    }

    /// Stop both wheels (within the acceleration limit).
    pub fn stop(&mut self) {
        self.target_mps = [0.0; 2];
    }

    /// Integrate up to sim time `t_ns` in steps of at most one physics period. A time in the
    /// past does nothing.
    pub fn advance_to(&mut self, t_ns: u64) {
        while self.time_ns < t_ns {
            let step = self.step_ns.min(t_ns - self.time_ns);
            self.step(step as f64 / NS_PER_S);
            self.time_ns += step;
        }
    }

    fn step(&mut self, dt: f64) {
        let max_dw = self.max_accel_mps2 / self.nominal_radius_m * dt;
        let decay = (-dt / self.model.slip_correlation_s).exp();
        let drive = self.model.slip_sigma * (1.0 - decay * decay).sqrt();
        for side in 0..2 {
            let target = self.target_mps[side] / self.nominal_radius_m;
            let w = self.wheel_radps[side];
            self.wheel_radps[side] = w + (target - w).clamp(-max_dw, max_dw);
            let z: f64 = StandardNormal.sample(&mut self.rng);
            self.slip[side] = self.slip[side] * decay + drive * z;
        }
        for side in 0..2 {
            self.wheel_angle_rad[side] += self.wheel_radps[side] * dt;
            self.ground_mps[side] =
                self.wheel_radps[side] * self.true_radius_m[side] * (1.0 - self.slip[side]);
            self.travel_m[side] += self.ground_mps[side] * dt;
        }
        let [vl, vr] = self.ground_mps;
        self.pose = self
            .pose
            .after_wheel_travel(vl * dt, vr * dt, self.true_base_m);
    }

    /// The encoders' cumulative distances (left, right), metres: whole ticks of the true
    /// rotation, with read noise, scaled by the nominal radius.
    pub fn read_encoders(&mut self) -> (f64, f64) {
        let ticks = self.model.encoder_ticks_per_rev as f64;
        let per_tick = std::f64::consts::TAU * self.nominal_radius_m / ticks;
        let read = |angle: f64, rng: &mut ChaCha8Rng| {
            let noise: f64 = StandardNormal.sample(rng);
            let counted = (angle / std::f64::consts::TAU * ticks
                + noise * self.model.encoder_noise_ticks)
                .floor();
            counted * per_tick
        };
        let l = read(self.wheel_angle_rad[0], &mut self.rng);
        let r = read(self.wheel_angle_rad[1], &mut self.rng);
        (l, r)
    }

    /// The odometry message at the current time (encoders read now).
    pub fn odometry(&mut self, seq: u64) -> Odometry {
        let (left_m, right_m) = self.read_encoders();
        Odometry {
            robot: self.id.clone(),
            seq,
            stamp_ns: self.time_ns,
            left_m,
            right_m,
        }
    }

    /// The ground-truth message at the current time (`lps/sim/truth/{id}`).
    pub fn truth(&self) -> SimTruth {
        SimTruth {
            robot: self.id.clone(),
            stamp_ns: self.time_ns,
            pose: self.pose,
            v_left_mps: self.ground_mps[0],
            v_right_mps: self.ground_mps[1],
        }
    }
}

/// One simulated robot per robot of a scenario, at its start pose at sim time 0, integrating
/// at the scenario's physics rate, each seeded from the scenario seed and its index.
pub fn robots_from_scenario(
    scenario: &schemas::scenario::Scenario,
) -> Result<Vec<SimRobot>, SimRobotError> {
    scenario
        .robots
        .iter()
        .enumerate()
        .map(|(i, spec)| {
            let seed = scenario
                .sim
                .seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(i as u64 + 1);
            SimRobot::new(spec, scenario.sim.physics_rate_hz, 0, seed)
        })
        .collect()
}
