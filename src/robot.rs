//! Simulated robot: the stand-in for a KUKA controller seen through a cyclic joint position
//! interface (RSI-like). Each cycle it takes the newest joint position command and reports the
//! measured joint angles one cycle later.
//!
//! Per joint: a dead time, then a second-order position loop (natural frequency, damping),
//! with the joint's velocity and acceleration limits (an acceleration beyond its limit is scaled
//! to the feasible value, as the paper's footnote 1 does) and its position limits. Optional
//! Gaussian encoder noise from a seeded generator. Deterministic: the same parameters and
//! commands give the same measurements. Units: rad, rad/s, rad/s^2, s.
//!
//! ```
//! use edge_servo::kinematics::{JointLimits, JointVector};
//! use edge_servo::robot::{SimRobotParams, SimulatedRobot};
//! let limits = JointLimits {
//!     names: (1..=6).map(|i| format!("joint_a{i}")).collect(),
//!     lower: JointVector::repeat(-3.0),
//!     upper: JointVector::repeat(3.0),
//!     max_velocity: JointVector::repeat(5.0),
//!     max_acceleration: JointVector::repeat(50.0),
//! };
//! let mut robot = SimulatedRobot::new(&SimRobotParams::default(), limits, JointVector::zeros()).unwrap();
//! let mut q = JointVector::zeros();
//! for _ in 0..50 {
//!     q = robot.step(&JointVector::repeat(0.1)).position;
//! }
//! assert!((q[0] - 0.1).abs() < 1e-3);
//! ```

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::kinematics::{JointLimits, JointVector, N_JOINTS};

/// Invalid simulated-robot parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// A parameter of [`SimRobotParams`] is NaN or out of range.
    #[error("{field} = {value} must be {expected}")]
    Invalid {
        /// Name of the parameter, with the joint index for per-joint arrays (`dead_time[2]`).
        field: String,
        /// The value given, formatted.
        value: String,
        /// What the value must be.
        expected: &'static str,
    },
    /// The initial joint angle of a joint is outside its position limits.
    #[error("initial position of {joint} = {value} rad is outside [{min}, {max}]")]
    InitialOutOfLimit {
        /// Name of the joint.
        joint: String,
        /// The initial angle [rad].
        value: f64,
        /// Lower position limit of the joint [rad].
        min: f64,
        /// Upper position limit of the joint [rad].
        max: f64,
    },
}

/// Parameters of `sim_joint_state` that shape the simulated dynamics. Arrays are per joint in
/// URDF order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SimRobotParams {
    /// Cycle of the position interface [s] (0.012 for KUKA RSI, 0.004 in its fast mode).
    pub cycle_time: f64,
    /// Integration steps per cycle.
    pub substeps: u32,
    /// Dead time from receiving a command to the drives acting on it [s], per joint.
    pub dead_time: [f64; N_JOINTS],
    /// Natural frequency of the closed position loop [rad/s], per joint.
    pub natural_frequency: [f64; N_JOINTS],
    /// Damping ratio of the position loop, per joint.
    pub damping_ratio: [f64; N_JOINTS],
    /// Standard deviation of the encoder noise [rad]; 0 for none.
    pub encoder_noise: f64,
    /// Seed of the noise generator.
    pub seed: u64,
}

impl Default for SimRobotParams {
    fn default() -> Self {
        // Dead time of two 12 ms cycles and position loops of 6 to 8 Hz: a step reaches 63 %
        // after 65 to 80 ms, as a position-controlled industrial arm does.
        SimRobotParams {
            cycle_time: 0.012,
            substeps: 12,
            dead_time: [0.024; N_JOINTS],
            natural_frequency: [38.0, 38.0, 42.0, 48.0, 48.0, 52.0],
            damping_ratio: [0.9; N_JOINTS],
            encoder_noise: 1e-5,
            seed: 1,
        }
    }
}

impl SimRobotParams {
    /// Checks ranges; errors name the parameter.
    pub fn validate(&self) -> Result<(), RobotError> {
        let bad = |field: String, value: String, expected| {
            Err(RobotError::Invalid {
                field,
                value,
                expected,
            })
        };
        if !(self.cycle_time.is_finite() && self.cycle_time >= 1e-4 && self.cycle_time <= 0.1) {
            return bad(
                "cycle_time".into(),
                self.cycle_time.to_string(),
                "in [0.0001, 0.1] s",
            );
        }
        if !(1..=1000).contains(&self.substeps) {
            return bad("substeps".into(), self.substeps.to_string(), "in 1..=1000");
        }
        for j in 0..N_JOINTS {
            let d = self.dead_time[j];
            if !(d.is_finite() && (0.0..=1.0).contains(&d)) {
                return bad(format!("dead_time[{j}]"), d.to_string(), "in [0, 1] s");
            }
            let w = self.natural_frequency[j];
            if !(w.is_finite() && w > 0.0 && w * self.cycle_time / self.substeps as f64 <= 0.5) {
                return bad(
                    format!("natural_frequency[{j}]"),
                    w.to_string(),
                    "above 0 and at most 0.5 / (cycle_time / substeps) rad/s",
                );
            }
            let z = self.damping_ratio[j];
            if !(z.is_finite() && z > 0.0 && z <= 10.0) {
                return bad(format!("damping_ratio[{j}]"), z.to_string(), "in (0, 10]");
            }
        }
        if !(self.encoder_noise.is_finite()
            && self.encoder_noise >= 0.0
            && self.encoder_noise < 0.01)
        {
            return bad(
                "encoder_noise".into(),
                self.encoder_noise.to_string(),
                "in [0, 0.01) rad",
            );
        }
        Ok(())
    }
}

/// What the robot reports after a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Measured joint angles (with encoder noise) [rad].
    pub position: JointVector,
    /// Joint velocities [rad/s].
    pub velocity: JointVector,
    /// Mean joint accelerations over the last cycle [rad/s^2].
    pub acceleration: JointVector,
}

/// How often the limits acted, per joint (integration steps in which the limit was active).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LimitCounters {
    /// Steps in which the commanded acceleration was cut to the acceleration limit.
    pub acceleration: [u64; N_JOINTS],
    /// Steps in which the velocity was cut to the velocity limit.
    pub velocity: [u64; N_JOINTS],
    /// Steps in which the position was clamped to a position limit (and the velocity zeroed).
    pub position: [u64; N_JOINTS],
    /// Commands refused as not finite (the previous one was held).
    pub rejected_commands: u64,
}

/// The simulated arm.
#[derive(Debug, Clone)]
pub struct SimulatedRobot {
    params: SimRobotParams,
    limits: JointLimits,
    h: f64,
    /// Delay line of commands per integration step, per joint.
    delay: Vec<[f64; N_JOINTS]>,
    delay_steps: [usize; N_JOINTS],
    head: usize,
    command: JointVector,
    position: JointVector,
    velocity: JointVector,
    counters: LimitCounters,
    rng: ChaCha8Rng,
    noise: Option<Normal<f64>>,
}

impl SimulatedRobot {
    /// A robot at rest at `initial`.
    pub fn new(
        params: &SimRobotParams,
        limits: JointLimits,
        initial: JointVector,
    ) -> Result<Self, RobotError> {
        params.validate()?;
        for j in 0..N_JOINTS {
            if !(initial[j] >= limits.lower[j] && initial[j] <= limits.upper[j]) {
                return Err(RobotError::InitialOutOfLimit {
                    joint: limits.names[j].clone(),
                    value: initial[j],
                    min: limits.lower[j],
                    max: limits.upper[j],
                });
            }
        }
        let h = params.cycle_time / params.substeps as f64;
        let delay_steps = std::array::from_fn(|j| (params.dead_time[j] / h).round() as usize);
        let longest = delay_steps.iter().copied().max().unwrap_or(0);
        let noise = (params.encoder_noise > 0.0)
            .then(|| Normal::new(0.0, params.encoder_noise).expect("validated noise"));
        Ok(SimulatedRobot {
            params: params.clone(),
            limits,
            h,
            delay: vec![initial.into(); longest + 1],
            delay_steps,
            head: 0,
            command: initial,
            position: initial,
            velocity: JointVector::zeros(),
            counters: LimitCounters::default(),
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            noise,
        })
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &SimRobotParams {
        &self.params
    }

    /// The joint limits it enforces.
    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }

    /// True joint angles (without encoder noise).
    pub fn true_position(&self) -> JointVector {
        self.position
    }

    /// How often each limit acted so far.
    pub fn counters(&self) -> &LimitCounters {
        &self.counters
    }

    /// Measured state now, without advancing time.
    pub fn measure(&mut self) -> RobotState {
        RobotState {
            position: self.noisy(self.position),
            velocity: self.velocity,
            acceleration: JointVector::zeros(),
        }
    }

    fn noisy(&mut self, q: JointVector) -> JointVector {
        match &self.noise {
            Some(n) => {
                let n = *n;
                q.map(|v| v + n.sample(&mut self.rng))
            }
            None => q,
        }
    }

    /// Takes the command for this cycle, advances one cycle and returns the state measured at
    /// its end. A command that is not finite is refused and the previous one held.
    pub fn step(&mut self, command: &JointVector) -> RobotState {
        if command.iter().all(|v| v.is_finite()) {
            self.command = *command;
        } else {
            self.counters.rejected_commands += 1;
        }
        let start_velocity = self.velocity;
        let len = self.delay.len();
        for _ in 0..self.params.substeps {
            self.head = (self.head + 1) % len;
            self.delay[self.head] = self.command.into();
            for j in 0..N_JOINTS {
                let delayed = self.delay[(self.head + len - self.delay_steps[j]) % len][j];
                let w = self.params.natural_frequency[j];
                let z = self.params.damping_ratio[j];
                let (q, v) = (self.position[j], self.velocity[j]);
                let mut a = w * w * (delayed - q) - 2.0 * z * w * v;
                let a_max = self.limits.max_acceleration[j];
                if a.abs() > a_max {
                    a = a.signum() * a_max;
                    self.counters.acceleration[j] += 1;
                }
                // Semi-implicit Euler: velocity first, then position with the new velocity.
                let mut v_new = v + a * self.h;
                let v_max = self.limits.max_velocity[j];
                if v_new.abs() > v_max {
                    v_new = v_new.signum() * v_max;
                    self.counters.velocity[j] += 1;
                }
                let mut q_new = q + v_new * self.h;
                if q_new < self.limits.lower[j] || q_new > self.limits.upper[j] {
                    q_new = q_new.clamp(self.limits.lower[j], self.limits.upper[j]);
                    v_new = 0.0;
                    self.counters.position[j] += 1;
                }
                self.position[j] = q_new;
                self.velocity[j] = v_new;
            }
        }
        let acceleration = (self.velocity - start_velocity) / self.params.cycle_time;
        RobotState {
            position: self.noisy(self.position),
            velocity: self.velocity,
            acceleration,
        }
    }
}

/// Time for a joint to reach 63 % of a small step command [s], measured on a noise-free copy of
/// the model (for documentation and tests of the parameter choice).
pub fn step_response_63(params: &SimRobotParams, limits: &JointLimits, joint: usize) -> f64 {
    let mut p = params.clone();
    p.encoder_noise = 0.0;
    let start = (limits.lower + limits.upper) / 2.0;
    let mut robot = SimulatedRobot::new(&p, limits.clone(), start).expect("valid parameters");
    let mut target = start;
    let step = 1e-3;
    target[joint] += step;
    // Integrate with a fine clock: one substep per call is not exposed, so interpolate the
    // crossing between cycle ends.
    let mut previous = 0.0;
    for k in 1..1000 {
        let now = robot.step(&target).position[joint] - start[joint];
        if now >= 0.632 * step {
            let frac = (0.632 * step - previous) / (now - previous);
            return (k as f64 - 1.0 + frac) * p.cycle_time;
        }
        previous = now;
    }
    f64::INFINITY
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> JointLimits {
        crate::cell::CellConfig::from_share_dir(crate::cell::source_share_dir())
            .unwrap()
            .limits
    }

    #[test]
    fn default_step_response_is_that_of_an_industrial_arm() {
        let p = SimRobotParams::default();
        for j in 0..N_JOINTS {
            let t = step_response_63(&p, &limits(), j);
            assert!((0.060..=0.090).contains(&t), "joint {j}: 63 % after {t} s");
        }
    }

    #[test]
    fn deterministic() {
        let run = || {
            let mut r =
                SimulatedRobot::new(&SimRobotParams::default(), limits(), JointVector::zeros())
                    .unwrap();
            (0..100)
                .map(|k| {
                    r.step(&JointVector::repeat((k as f64 * 0.05).sin() * 0.3))
                        .position
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn limits_hold_and_are_counted() {
        let p = SimRobotParams {
            encoder_noise: 0.0,
            ..Default::default()
        };
        let lim = limits();
        let mut r = SimulatedRobot::new(&p, lim.clone(), JointVector::zeros()).unwrap();
        let mut prev_v = JointVector::zeros();
        // A large step: every joint saturates in acceleration and some in velocity.
        for _ in 0..200 {
            let s = r.step(&JointVector::repeat(0.3));
            for j in 0..N_JOINTS {
                assert!(s.velocity[j].abs() <= lim.max_velocity[j] + 1e-12);
                let a = (s.velocity[j] - prev_v[j]) / p.cycle_time;
                assert!(
                    a.abs() <= lim.max_acceleration[j] * (1.0 + 1e-9),
                    "joint {j}: {a}"
                );
                assert!(s.position[j] <= lim.upper[j] + 1e-12);
            }
            prev_v = s.velocity;
        }
        let c = r.counters();
        assert!(c.acceleration.iter().all(|&n| n > 0));
        // joint_a2's upper limit is 0.7854: a command of 1.0 runs into it.
        let mut r = SimulatedRobot::new(&p, lim.clone(), JointVector::zeros()).unwrap();
        for _ in 0..200 {
            let s = r.step(&JointVector::repeat(1.0));
            assert!(s.position[1] <= lim.upper[1]);
        }
        assert!(r.counters().position[1] > 0);
        r.step(&JointVector::repeat(f64::NAN));
        assert_eq!(r.counters().rejected_commands, 1);
    }

    #[test]
    fn dead_time_delays_the_response() {
        let p = SimRobotParams {
            encoder_noise: 0.0,
            ..Default::default()
        };
        let mut r = SimulatedRobot::new(&p, limits(), JointVector::zeros()).unwrap();
        // Two cycles of dead time: nothing moves after the first cycle.
        let s = r.step(&JointVector::repeat(0.01));
        assert_eq!(s.position, JointVector::zeros());
        r.step(&JointVector::repeat(0.01));
        let s = r.step(&JointVector::repeat(0.01));
        assert!(s.position[0] > 0.0);
    }

    #[test]
    fn invalid_parameters_are_refused() {
        for (p, field) in [
            (
                SimRobotParams {
                    cycle_time: 0.0,
                    ..Default::default()
                },
                "cycle_time",
            ),
            (
                SimRobotParams {
                    substeps: 0,
                    ..Default::default()
                },
                "substeps",
            ),
            (
                SimRobotParams {
                    dead_time: [f64::NAN; 6],
                    ..Default::default()
                },
                "dead_time[0]",
            ),
            (
                SimRobotParams {
                    natural_frequency: [1e6; 6],
                    ..Default::default()
                },
                "natural_frequency[0]",
            ),
            (
                SimRobotParams {
                    damping_ratio: [0.0; 6],
                    ..Default::default()
                },
                "damping_ratio[0]",
            ),
            (
                SimRobotParams {
                    encoder_noise: -1.0,
                    ..Default::default()
                },
                "encoder_noise",
            ),
        ] {
            let e = SimulatedRobot::new(&p, limits(), JointVector::zeros())
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{e}");
        }
        let e = SimulatedRobot::new(
            &SimRobotParams::default(),
            limits(),
            JointVector::repeat(5.0),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("joint_a1"), "{e}");
    }
}
