//! Learning the joint feedforward on the simulated robot and measuring what it buys: a seeded
//! multi-sine training motion in joint space, open-loop runs that log commanded and measured
//! angles exactly as `/joint_states` and the command topic would, the least-squares fit of
//! [`crate::feedforward::learn`], and tracking errors (actual against desired, joint and TCP)
//! along the paper's reference motion. Units: rad, m, s.

use std::f64::consts::PI;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::cell::CellConfig;
use crate::feedforward::{
    self, FeedforwardError, FeedforwardGains, JointFeedforward, JointLog, LearnReport,
};
use crate::kinematics::{IkError, JointLimits, JointVector, N_JOINTS};
use crate::robot::{RobotError, SimRobotParams, SimulatedRobot};

/// Errors of a learning run.
#[derive(Debug, thiserror::Error)]
pub enum TrainingError {
    /// The gains are invalid for the robot's joints, or fitting them failed.
    #[error(transparent)]
    Feedforward(#[from] FeedforwardError),
    /// The simulated robot cannot be built from its parameters and start configuration.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// Inverse kinematics failed at a point of the reference motion.
    #[error("the reference motion has no IK solution at cycle {cycle} ({time:.3} s): {source}")]
    Reference {
        /// Cycle of the reference path, counted from its start (without the lead-in).
        cycle: usize,
        /// Reference time of that cycle [s].
        time: f64,
        /// Why IK failed.
        #[source]
        source: IkError,
    },
    /// A training parameter is outside its allowed range.
    #[error("{field} = {value} must be {expected}")]
    Invalid {
        /// Parameter name.
        field: &'static str,
        /// The rejected value, formatted.
        value: String,
        /// Allowed range, as text with unit.
        expected: &'static str,
    },
}

/// Parameters of the training motion and of the fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingParams {
    /// Length of one training run [s].
    pub duration: f64,
    /// Fraction of each joint's velocity and acceleration limits the motion may use.
    pub limit_fraction: f64,
    /// Largest excursion of a joint from the centre configuration [rad].
    pub max_amplitude: f64,
    /// Lowest frequency of the multi-sine [Hz].
    pub min_frequency: f64,
    /// Highest frequency of the multi-sine, above `min_frequency`; the sines are spaced
    /// logarithmically between the two [Hz].
    pub max_frequency: f64,
    /// Sines per joint.
    pub components: usize,
    /// Seed of the phases.
    pub seed: u64,
    /// Training runs; each after the first uses the gains of the one before, and every fit uses
    /// all logs so far (adaptation).
    pub iterations: usize,
    /// Preview horizon n_d of eq. (1) [cycles].
    pub n_d: usize,
    /// Relative ridge regularisation of the fit.
    pub ridge: f64,
    /// Gains before learning: a pure preview by this many cycles (0 for none).
    pub initial_delay_cycles: usize,
}

impl Default for TrainingParams {
    fn default() -> Self {
        TrainingParams {
            duration: 20.0,
            limit_fraction: 0.3,
            max_amplitude: 0.25,
            min_frequency: 0.2,
            max_frequency: 4.0,
            components: 10,
            seed: 7,
            iterations: 2,
            n_d: 15,
            ridge: 1e-6,
            initial_delay_cycles: 5,
        }
    }
}

impl TrainingParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), TrainingError> {
        let bad = |field, value: f64, expected| {
            Err(TrainingError::Invalid {
                field,
                value: value.to_string(),
                expected,
            })
        };
        if !(self.duration.is_finite() && self.duration >= 1.0) {
            return bad("duration", self.duration, "at least 1 s");
        }
        if !(self.limit_fraction > 0.0 && self.limit_fraction <= 1.0) {
            return bad("limit_fraction", self.limit_fraction, "in (0, 1]");
        }
        if !(self.max_amplitude > 0.0 && self.max_amplitude <= 1.0) {
            return bad("max_amplitude", self.max_amplitude, "in (0, 1] rad");
        }
        if !(self.min_frequency > 0.0 && self.max_frequency > self.min_frequency) {
            return bad(
                "max_frequency",
                self.max_frequency,
                "above min_frequency > 0",
            );
        }
        if self.components == 0 {
            return bad("components", 0.0, "at least 1");
        }
        if self.iterations == 0 {
            return bad("iterations", 0.0, "at least 1");
        }
        if !(self.ridge >= 0.0 && self.ridge.is_finite()) {
            return bad("ridge", self.ridge, "finite and not negative");
        }
        Ok(())
    }
}

/// A seeded multi-sine around `centre`, one sample per cycle, faded in and out over a second so
/// it starts and ends at rest, scaled to stay within the given fraction of every joint's velocity
/// and acceleration limits and within its position limits.
pub fn multisine(
    centre: &JointVector,
    limits: &JointLimits,
    params: &TrainingParams,
    cycle_time: f64,
) -> Vec<JointVector> {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let n = (params.duration / cycle_time).round() as usize;
    let ratio = params.max_frequency / params.min_frequency;
    let m = params.components;
    let freqs: Vec<f64> = (0..m)
        .map(|i| {
            let x = if m == 1 {
                0.0
            } else {
                i as f64 / (m - 1) as f64
            };
            params.min_frequency * ratio.powf(x)
        })
        .collect();
    let fade = 1.0_f64.min(params.duration / 4.0);
    let window = |t: f64| {
        let edge = t.min(params.duration - t).max(0.0);
        if edge >= fade {
            1.0
        } else {
            0.5 * (1.0 - (PI * edge / fade).cos())
        }
    };
    let mut out = vec![*centre; n];
    for j in 0..N_JOINTS {
        let phases: Vec<f64> = (0..m).map(|_| rng.random_range(0.0..2.0 * PI)).collect();
        // Equal velocity amplitude per component: amplitude ~ 1 / frequency.
        let raw: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 * cycle_time;
                let s: f64 = freqs
                    .iter()
                    .zip(&phases)
                    .map(|(f, p)| (2.0 * PI * f * t + p).sin() / f)
                    .sum();
                s * window(t)
            })
            .collect();
        let amp = raw.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let vel = raw
            .windows(2)
            .map(|w| ((w[1] - w[0]) / cycle_time).abs())
            .fold(0.0, f64::max);
        let acc = raw
            .windows(3)
            .map(|w| ((w[2] - 2.0 * w[1] + w[0]) / (cycle_time * cycle_time)).abs())
            .fold(0.0, f64::max);
        let room = (limits.upper[j] - centre[j]).min(centre[j] - limits.lower[j]) * 0.9;
        let scale = [
            params.max_amplitude.min(room) / amp,
            params.limit_fraction * limits.max_velocity[j] / vel,
            params.limit_fraction * limits.max_acceleration[j] / acc,
        ]
        .into_iter()
        .filter(|s| s.is_finite())
        .fold(f64::INFINITY, f64::min);
        for (k, q) in out.iter_mut().enumerate() {
            q[j] += raw[k] * scale;
        }
    }
    out
}

/// Runs `desired` through the feedforward on the robot: per cycle k the robot's measurement
/// q_a(k), the command q_c(k) = FF(q_d(k..k+n_d)), then the robot steps. Returns the log.
pub fn run(robot: &mut SimulatedRobot, ff: &JointFeedforward, desired: &[JointVector]) -> JointLog {
    let mut log = JointLog {
        commanded: Vec::with_capacity(desired.len()),
        measured: Vec::with_capacity(desired.len()),
    };
    let mut measured = robot.measure().position;
    for k in 0..desired.len() {
        let end = (k + 1 + ff.n_d()).min(desired.len());
        let command = ff.command(&desired[k], &desired[k + 1..end]);
        log.commanded.push(command);
        log.measured.push(measured);
        measured = robot.step(&command).position;
    }
    log
}

/// Tracking error of measured against desired joint angles, and of the TCP positions they give.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackingErrors {
    /// RMS of measured minus desired angle per joint [rad].
    pub joint_rms_rad: [f64; N_JOINTS],
    /// Largest absolute difference of measured and desired angle per joint [rad].
    pub joint_max_rad: [f64; N_JOINTS],
    /// RMS distance of the measured from the desired TCP position [m].
    pub cartesian_rms_m: f64,
    /// Largest distance of the measured from the desired TCP position [m].
    pub cartesian_max_m: f64,
}

/// Errors of `measured` against `desired`, cycle by cycle; TCP positions by `cell`'s IK model.
pub fn tracking_errors(
    cell: &CellConfig,
    desired: &[JointVector],
    measured: &[JointVector],
) -> TrackingErrors {
    let n = desired.len().min(measured.len()).max(1);
    let mut sq = [0.0; N_JOINTS];
    let mut max = [0.0_f64; N_JOINTS];
    let (mut csq, mut cmax) = (0.0, 0.0_f64);
    for (d, m) in desired.iter().zip(measured) {
        for j in 0..N_JOINTS {
            let e = (m[j] - d[j]).abs();
            sq[j] += e * e;
            max[j] = max[j].max(e);
        }
        let e = (cell.ik.fk(m).translation.vector - cell.ik.fk(d).translation.vector).norm();
        csq += e * e;
        cmax = cmax.max(e);
    }
    TrackingErrors {
        joint_rms_rad: sq.map(|s| (s / n as f64).sqrt()),
        joint_max_rad: max,
        cartesian_rms_m: (csq / n as f64).sqrt(),
        cartesian_max_m: cmax,
    }
}

/// Desired joint angles along the reference motion for `passes` passes, one per cycle, by IK
/// from the start configuration with the velocity-limited solve, after `lead_in` cycles at rest
/// at the start (a planned motion is known before it begins, so the preview can start the robot
/// in time).
pub fn reference_joint_path(
    cell: &CellConfig,
    passes: usize,
    cycle_time: f64,
    lead_in: usize,
) -> Result<Vec<JointVector>, TrainingError> {
    let n = (passes as f64 * cell.reference.pass_duration() / cycle_time).ceil() as usize + 1;
    let mut out = vec![cell.start; lead_in];
    out.reserve(n);
    let mut q = cell.start;
    for k in 0..n {
        let t = k as f64 * cycle_time;
        q = cell
            .ik
            .solve(&cell.reference.pose(t), &q, cycle_time)
            .map_err(|source| TrainingError::Reference {
                cycle: k,
                time: t,
                source,
            })?;
        out.push(q);
    }
    Ok(out)
}

/// One training iteration as reported.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterationReport {
    /// Tracking error of this training run (with the gains it was run with).
    pub training: TrackingErrors,
    /// The fit after this run.
    pub fit: LearnReport,
}

/// Everything a learning run measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LearningOutcome {
    /// Gains of the last fit, over the logs of all training runs.
    pub gains: FeedforwardGains,
    /// One report per training run, in order.
    pub iterations: Vec<IterationReport>,
    /// Along the reference motion: no feedforward (command = desired).
    pub without_feedforward: TrackingErrors,
    /// Along the reference motion: the initial gains (before learning).
    pub before_learning: TrackingErrors,
    /// Along the reference motion: the learned gains.
    pub after_learning: TrackingErrors,
    /// Cycles of the reference evaluation.
    pub reference_cycles: usize,
}

/// Learns the feedforward on a simulated robot and evaluates it along the reference motion.
pub fn learn_on_simulator(
    cell: &CellConfig,
    robot_params: &SimRobotParams,
    params: &TrainingParams,
    passes: usize,
) -> Result<LearningOutcome, TrainingError> {
    params.validate()?;
    let names = cell.model.joint_names();
    let dt = robot_params.cycle_time;
    // Half a second at rest before the motion starts, as the cell does.
    let lead_in = (0.5 / dt).round() as usize;
    let reference = reference_joint_path(cell, passes, dt, lead_in)?;
    // Train around the middle of the work line, away from where the evaluation starts.
    let centre = reference[reference.len() / 4];
    let training = multisine(&centre, &cell.limits, params, dt);

    let initial = FeedforwardGains::delay(&names, params.n_d, params.initial_delay_cycles);
    let mut gains = initial.clone();
    let mut logs = Vec::new();
    let mut iterations = Vec::new();
    for _ in 0..params.iterations {
        let ff = JointFeedforward::new(&gains, &names)?;
        let mut robot = SimulatedRobot::new(robot_params, cell.limits.clone(), training[0])?;
        let log = run(&mut robot, &ff, &training);
        let errors = tracking_errors(cell, &training, &log.measured);
        logs.push(log);
        let (learned, fit) = feedforward::learn(&logs, &names, params.n_d, params.ridge)?;
        gains = learned;
        iterations.push(IterationReport {
            training: errors,
            fit,
        });
    }

    let evaluate = |g: &FeedforwardGains| -> Result<TrackingErrors, TrainingError> {
        let ff = JointFeedforward::new(g, &names)?;
        let mut robot = SimulatedRobot::new(robot_params, cell.limits.clone(), reference[0])?;
        let log = run(&mut robot, &ff, &reference);
        Ok(tracking_errors(cell, &reference, &log.measured))
    };
    Ok(LearningOutcome {
        without_feedforward: evaluate(&FeedforwardGains::zero(&names, params.n_d))?,
        before_learning: evaluate(&initial)?,
        after_learning: evaluate(&gains)?,
        gains,
        iterations,
        reference_cycles: reference.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::source_share_dir;

    fn cell() -> CellConfig {
        CellConfig::from_share_dir(source_share_dir()).unwrap()
    }

    #[test]
    fn multisine_respects_the_limits_and_starts_at_rest() {
        let c = cell();
        let p = TrainingParams::default();
        let dt = 0.012;
        let q = multisine(&c.start, &c.limits, &p, dt);
        assert_eq!(q[0], c.start);
        for j in 0..N_JOINTS {
            let moved = q
                .iter()
                .map(|v| (v[j] - c.start[j]).abs())
                .fold(0.0, f64::max);
            assert!(
                moved > 0.01 && moved <= p.max_amplitude + 1e-12,
                "joint {j}: {moved}"
            );
            for w in q.windows(3) {
                let v = (w[1][j] - w[0][j]) / dt;
                let a = (w[2][j] - 2.0 * w[1][j] + w[0][j]) / (dt * dt);
                assert!(v.abs() <= p.limit_fraction * c.limits.max_velocity[j] * (1.0 + 1e-9));
                assert!(a.abs() <= p.limit_fraction * c.limits.max_acceleration[j] * (1.0 + 1e-9));
            }
        }
    }

    #[test]
    fn learned_feedforward_cuts_the_tracking_error_by_more_than_400() {
        let c = cell();
        let robot = SimRobotParams::default();
        let out = learn_on_simulator(&c, &robot, &TrainingParams::default(), 2).unwrap();
        let none = out.without_feedforward.cartesian_rms_m;
        let before = out.before_learning.cartesian_rms_m;
        let after = out.after_learning.cartesian_rms_m;
        assert!(before < none, "initial gains {before} vs none {none}");
        // Measured (`cargo test --release --lib learned_feedforward -- --nocapture`; the
        // simulator is deterministic): none 4.40e-2 m, initial gains 9.63e-3 m (4.6x), learned
        // 5.84e-5 m (754x). Bounds at about half of each.
        eprintln!(
            "none {none:.3e} m, initial gains {before:.3e} m, learned {after:.3e} m: {:.0}x",
            none / after
        );
        assert!(before * 2.0 < none, "initial gains {before} vs none {none}");
        assert!(after * 400.0 < none, "learned {after} m vs none {none} m");
        for j in 0..N_JOINTS {
            let (n, a) = (
                out.without_feedforward.joint_rms_rad[j],
                out.after_learning.joint_rms_rad[j],
            );
            assert!(a <= n, "joint {j}: learned {a} vs none {n}");
        }
    }

    #[test]
    fn invalid_training_parameters_are_refused() {
        let c = cell();
        let p = TrainingParams {
            iterations: 0,
            ..Default::default()
        };
        let e = learn_on_simulator(&c, &SimRobotParams::default(), &p, 1).unwrap_err();
        assert!(e.to_string().contains("iterations"), "{e}");
    }
}
