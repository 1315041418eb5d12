//! The originally programmed motion x_r of the paper: a straight line of the tool centre point,
//! travelled back and forth at constant speed with a constant acceleration at each end, and a
//! fixed tool orientation. Base frame, metres and seconds; time 0 is the start of the first pass,
//! at rest at `start`.
//!
//! ```
//! use edge_servo::reference::{ReferenceMotion, ReferenceParams};
//! let motion = ReferenceMotion::new(&ReferenceParams::default()).unwrap();
//! let s = motion.state(motion.pass_duration() / 2.0);
//! assert!((s.velocity.norm() - 0.7).abs() < 1e-12);
//! ```

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Errors in the reference motion parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// A reference parameter is out of range.
    #[error("reference.{field} = {value} must be {expected}")]
    Invalid {
        /// Name of the parameter under `reference.`, e.g. `speed`.
        field: &'static str,
        /// The value given, formatted.
        value: String,
        /// What the value must be.
        expected: &'static str,
    },
}

/// Parameters of the reference motion (`reference.*` in the parameter files).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceParams {
    /// Tool centre point at the start of the first pass [m], base frame.
    pub start: [f64; 3],
    /// Tool centre point at the end of the first pass [m], base frame.
    pub end: [f64; 3],
    /// Cruise speed [m/s].
    pub speed: f64,
    /// Acceleration and deceleration at each end [m/s^2].
    pub acceleration: f64,
    /// Tool orientation as URDF roll, pitch, yaw about fixed x, y, z [rad]. The default points
    /// the tool straight down with its x axis towards the robot.
    pub rpy: [f64; 3],
}

impl Default for ReferenceParams {
    fn default() -> Self {
        ReferenceParams {
            start: [0.65, -0.35, 0.005],
            end: [0.65, 0.35, 0.005],
            speed: 0.7,
            acceleration: 5.0,
            rpy: [0.0, std::f64::consts::PI, 0.0],
        }
    }
}

impl ReferenceParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ReferenceError> {
        let invalid = |field, value: String, expected| {
            Err(ReferenceError::Invalid {
                field,
                value,
                expected,
            })
        };
        for (field, v) in [
            ("start", &self.start),
            ("end", &self.end),
            ("rpy", &self.rpy),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return invalid(field, format!("{v:?}"), "three finite numbers");
            }
        }
        let length = (Vector3::from(self.end) - Vector3::from(self.start)).norm();
        if length < 1e-3 {
            return invalid(
                "end",
                format!("{:?}", self.end),
                "at least 1 mm from reference.start",
            );
        }
        if !(self.speed.is_finite() && self.speed > 0.0 && self.speed <= 5.0) {
            return invalid("speed", self.speed.to_string(), "in (0, 5] m/s");
        }
        if !(self.acceleration.is_finite() && self.acceleration > 0.0 && self.acceleration <= 100.0)
        {
            return invalid(
                "acceleration",
                self.acceleration.to_string(),
                "in (0, 100] m/s^2",
            );
        }
        Ok(())
    }
}

/// Where the reference is at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceState {
    /// [m]
    pub position: Vector3<f64>,
    /// [m/s]
    pub velocity: Vector3<f64>,
    /// [m/s^2]
    pub acceleration: Vector3<f64>,
    /// Number of the pass, from 0; even passes go from start to end.
    pub pass: u64,
}

/// The back-and-forth line.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceMotion {
    start: Vector3<f64>,
    direction: Vector3<f64>,
    length: f64,
    /// Reached cruise speed (lower than the parameter on a line too short for it).
    cruise: f64,
    acceleration: f64,
    ramp_time: f64,
    pass_time: f64,
    orientation: UnitQuaternion<f64>,
}

impl ReferenceMotion {
    /// Validates the parameters and precomputes the profile.
    pub fn new(params: &ReferenceParams) -> Result<Self, ReferenceError> {
        params.validate()?;
        let start = Vector3::from(params.start);
        let delta = Vector3::from(params.end) - start;
        let length = delta.norm();
        let a = params.acceleration;
        // Triangular profile when the line is too short to reach the speed.
        let cruise = params.speed.min((a * length).sqrt());
        let ramp_time = cruise / a;
        let pass_time = 2.0 * ramp_time + (length - cruise * ramp_time) / cruise;
        let [roll, pitch, yaw] = params.rpy;
        Ok(ReferenceMotion {
            start,
            direction: delta / length,
            length,
            cruise,
            acceleration: a,
            ramp_time,
            pass_time,
            orientation: UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        })
    }

    /// Duration of one pass, from rest to rest [s].
    pub fn pass_duration(&self) -> f64 {
        self.pass_time
    }

    /// Length of the line [m].
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Unit vector from start to end.
    pub fn direction(&self) -> Vector3<f64> {
        self.direction
    }

    /// Tool orientation.
    pub fn orientation(&self) -> UnitQuaternion<f64> {
        self.orientation
    }

    /// Distance along the line, speed and acceleration within one pass at time `t` into it.
    fn profile(&self, t: f64) -> (f64, f64, f64) {
        let (a, v, tr) = (self.acceleration, self.cruise, self.ramp_time);
        if t <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if t < tr {
            (0.5 * a * t * t, a * t, a)
        } else if t < self.pass_time - tr {
            (0.5 * a * tr * tr + v * (t - tr), v, 0.0)
        } else if t < self.pass_time {
            let r = self.pass_time - t;
            (self.length - 0.5 * a * r * r, a * r, -a)
        } else {
            (self.length, 0.0, 0.0)
        }
    }

    /// The reference at time `t` [s] (negative times hold the start).
    pub fn state(&self, t: f64) -> ReferenceState {
        let t = t.max(0.0);
        let pass = (t / self.pass_time).floor();
        let local = t - pass * self.pass_time;
        let (s, v, a) = self.profile(local);
        let pass = pass as u64;
        let (s, sign) = if pass.is_multiple_of(2) {
            (s, 1.0)
        } else {
            (self.length - s, -1.0)
        };
        ReferenceState {
            position: self.start + self.direction * s,
            velocity: self.direction * (sign * v),
            acceleration: self.direction * (sign * a),
            pass,
        }
    }

    /// The time of the pass that `near` lies in (clamped to it) at which the reference is
    /// closest to `p` (its projection on the line) [s].
    pub fn time_nearest(&self, p: &Vector3<f64>, near: f64) -> f64 {
        let near = near.max(0.0);
        let pass = (near / self.pass_time).floor();
        let along = (p - self.start)
            .dot(&self.direction)
            .clamp(0.0, self.length);
        let s = if (pass as u64).is_multiple_of(2) {
            along
        } else {
            self.length - along
        };
        // The distance within a pass grows with time: bisection.
        let (mut lo, mut hi) = (0.0, self.pass_time);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.profile(mid).0 < s {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        pass * self.pass_time + 0.5 * (lo + hi)
    }

    /// Tool centre point pose at time `t`.
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.state(t).position), self.orientation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn back_and_forth_with_bounded_acceleration() {
        let m = ReferenceMotion::new(&ReferenceParams::default()).unwrap();
        let t = m.pass_duration();
        // 0.7 m at 0.7 m/s plus one ramp time (0.14 s).
        assert_relative_eq!(t, 1.0 + 0.14, epsilon = 1e-12);
        assert_relative_eq!(m.state(0.0).position, Vector3::new(0.65, -0.35, 0.005));
        assert_relative_eq!(
            m.state(t).position,
            Vector3::new(0.65, 0.35, 0.005),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            m.state(2.0 * t).position,
            m.state(0.0).position,
            epsilon = 1e-12
        );
        assert_eq!(m.state(1.5 * t).pass, 1);
        assert!(m.state(1.5 * t).velocity.y < 0.0);
        // Numerical derivative matches the profile, and speed and acceleration stay bounded.
        let h = 1e-6;
        for k in 0..1000 {
            let t = k as f64 * 0.003;
            let s = m.state(t);
            assert!(s.velocity.norm() <= 0.7 + 1e-12);
            assert!(s.acceleration.norm() <= 5.0 + 1e-12);
            let v = (m.state(t + h).position - m.state(t - h).position) / (2.0 * h);
            if t > h {
                assert_relative_eq!(v, s.velocity, epsilon = 1e-5);
            }
        }
    }

    #[test]
    fn short_lines_use_a_triangular_profile() {
        let p = ReferenceParams {
            end: [0.65, -0.34, 0.005],
            ..Default::default()
        };
        let m = ReferenceMotion::new(&p).unwrap();
        let peak = (0..=100)
            .map(|k| {
                m.state(k as f64 * m.pass_duration() / 100.0)
                    .velocity
                    .norm()
            })
            .fold(0.0, f64::max);
        assert!(peak < 0.7 && peak > 0.2);
    }

    #[test]
    fn invalid_parameters_are_refused_with_the_field() {
        let cases = [
            ReferenceParams {
                speed: 0.0,
                ..Default::default()
            },
            ReferenceParams {
                speed: f64::NAN,
                ..Default::default()
            },
            ReferenceParams {
                acceleration: -1.0,
                ..Default::default()
            },
            ReferenceParams {
                end: [0.65, -0.35, 0.005],
                ..Default::default()
            },
            ReferenceParams {
                start: [f64::INFINITY, 0.0, 0.0],
                ..Default::default()
            },
        ];
        for (case, field) in cases
            .iter()
            .zip(["speed", "speed", "acceleration", "end", "start"])
        {
            let e = ReferenceMotion::new(case).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
    }
}
