//! The command stage of `joint_feedforward` as a plain state machine: times come in as
//! arguments (seconds of the cell's time: the joint states' and trajectories' stamps), it never
//! reads a clock and never touches the middleware, so the node, `edge_servo simulate` and the
//! tests drive the very same code.
//!
//! Every joint state is the robot's tick. The stage answers each tick (its stamp `t`) with
//! exactly one command for the robot's next cycle: eq. (1) of the paper on the desired joint
//! angles `q_d(t), q_d(t + T0), ..., q_d(t + n_d T0)` sampled by time from the newest desired
//! trajectory (header stamp + time_from_start, linear between points), so which cycle a point
//! serves never depends on when the trajectory happened to arrive.
//!
//! - **Fresh**: the trajectory planned for this tick is here.
//! - **Bridged**: it is late or lost; the previous trajectory's preview (n_d + 1 points, 180 ms
//!   ahead at 12 ms) still covers the tick.
//! - **Stopping**: the preview ran out. Every trajectory is extended beyond its last point by a
//!   controlled stop: the joints go on along the direction of its last segment and decelerate
//!   together (the velocity vector scales down linearly, so the joint-space path keeps its
//!   direction) at `stop_acceleration_fraction` of each joint's acceleration limit. Eq. (1)
//!   sees that extension in its preview, so the command does not jump when the trajectory
//!   ends and the robot's dynamics are compensated during the stop as well.
//! - **Stopped**: at rest at the end of the stop.
//! - **Holding**: more than `max_missed_cycles` ticks in a row went unanswered (the stage
//!   itself stalled): the robot held its last command meanwhile (a ros2_control
//!   forward_command_controller keeps the last one), so the stage holds it too instead of
//!   jumping to where the plan has gone. After fewer, the guard brings the command back onto the
//!   plan from the held one: its bound holds for the commands as the robot took them.
//!
//! A trajectory is taken only when its desired angles at the tick are within
//! `rejoin_tolerance` of what the stage would command otherwise (the current trajectory, the
//! stop, the held position; at start, the measured joint angles), and, with the arm at rest,
//! only when it starts at rest (its first step one the guard lets through from rest): after a
//! stop or a hold the trajectory generator must plan from where the arm is (it
//! re-synchronises from the measured joint states), and a trajectory from elsewhere never makes
//! the arm jump.
//!
//! Whatever comes in, a last guard keeps the command's second difference per joint within
//! `B_j = (|1 - sum_i K_ij| + sum_i |K_ij|) a_max_j T0^2` (a_max_j: the joint's acceleration
//! limit, K_ij: the gains of eq. (1)). Eq. (1) gives
//! `Δ²q_c(k) = (1 - Σ K_i) Δ²q_d(k) + Σ K_i Δ²q_d(k + i)`, so a desired trajectory within the
//! joint's limit never needs more. Where the raw command would exceed it, the guard steers the
//! command onto it time-optimally within the bound (Han's discrete-time `fhan` synthesis on the
//! error to the raw command) and counts the cycle. Units: rad, s.
//!
//! ```
//! use edge_servo::feedforward::FeedforwardGains;
//! use edge_servo::kinematics::JointVector;
//! use edge_servo::nodes::joint_feedforward::{CommandParams, CommandStage, Source};
//! let names: Vec<String> = (1..=6).map(|i| format!("joint_a{i}")).collect();
//! let gains = FeedforwardGains::zero(&names, 3);
//! let params = CommandParams::default();
//! let mut stage = CommandStage::new(&params, &gains, &names, &JointVector::repeat(10.0)).unwrap();
//! // A trajectory stamped at the tick t = 1 s: 4 points 12 ms apart, moving joint a1.
//! let points: Vec<JointVector> =
//!     (0..4).map(|i| JointVector::new(0.001 * i as f64, 0.0, 0.0, 0.0, 0.0, 0.0)).collect();
//! let times: Vec<f64> = (0..4).map(|i| 0.012 * i as f64).collect();
//! stage.on_trajectory(1.0, &times, &points).unwrap();
//! let a = stage.answer(1.0, &JointVector::zeros()).unwrap();
//! assert_eq!(a.source, Source::Fresh);
//! // The next trajectory is lost: the tick is bridged from the preview.
//! let b = stage.answer(1.012, &JointVector::zeros()).unwrap();
//! assert_eq!(b.source, Source::Bridged);
//! assert!((b.command[0] - 0.001).abs() < 1e-12);
//! ```

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::diagnostics::{Health, Percentiles};
use crate::cell::CellConfig;
use crate::config::{CommandOutput, JointFeedforwardConfig};
use crate::feedforward::{FeedforwardError, FeedforwardGains, JointFeedforward};
use crate::kinematics::{JointVector, N_JOINTS};

/// Invalid parameters or trajectories.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// The gains of eq. (1) are invalid (horizon, a joint without gains, their number or value).
    #[error(transparent)]
    Gains(#[from] FeedforwardError),
    /// A parameter is outside its allowed range.
    #[error("{name} = {value} must be {expected}")]
    Range {
        /// Parameter name.
        name: &'static str,
        /// The rejected value, as text.
        value: String,
        /// Allowed range, as text.
        expected: &'static str,
    },
    /// A joint's acceleration limit is not finite and positive.
    #[error("acceleration limit of joint {joint} = {value} rad/s^2 must be finite and above 0")]
    Limit {
        /// Index of the joint, from 0 (URDF order).
        joint: usize,
        /// The rejected limit [rad/s^2].
        value: f64,
    },
    /// A trajectory without points, or with not one time_from_start per point.
    #[error("a trajectory needs at least one point ({times} times, {points} points)")]
    Shape {
        /// Number of time_from_start values.
        times: usize,
        /// Number of points.
        points: usize,
    },
    /// A trajectory point with a time or angle not finite, or a time that does not increase.
    #[error("trajectory point {index}: {reason}")]
    Point {
        /// Index of the point (0 also for a header stamp not finite).
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
}

/// Parameters of the command stage (`joint_feedforward`'s parameters of the same names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct CommandParams {
    /// Control cycle T0 [s].
    pub cycle_time: f64,
    /// How long after a joint state the stage waits for the trajectory of that cycle before it
    /// answers from the preview [s] (wall time: the robot takes the newest command before its
    /// next cycle).
    pub command_deadline: f64,
    /// Fraction of each joint's acceleration limit a controlled stop decelerates with.
    pub stop_acceleration_fraction: f64,
    /// A trajectory is taken only if its desired angles at the tick are this close to the
    /// stage's own (per joint) [rad].
    pub rejoin_tolerance: f64,
    /// Unanswered ticks in a row across which the stage keeps to the plan; after more it holds
    /// the robot's last command.
    pub max_missed_cycles: u32,
}

impl Default for CommandParams {
    fn default() -> Self {
        CommandParams {
            cycle_time: 0.012,
            command_deadline: 0.006,
            stop_acceleration_fraction: 0.5,
            rejoin_tolerance: 0.02,
            max_missed_cycles: 1,
        }
    }
}

impl CommandParams {
    /// Checks every value; the error names the parameter and its range.
    pub fn validate(&self) -> Result<(), CommandError> {
        let range = |name, value: f64, expected, ok: bool| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(CommandError::Range {
                    name,
                    value: value.to_string(),
                    expected,
                })
            }
        };
        let t0 = self.cycle_time;
        range(
            "cycle_time",
            t0,
            "in [0.0001, 0.1] s",
            (0.0001..=0.1).contains(&t0),
        )?;
        range(
            "command_deadline",
            self.command_deadline,
            "in [0, cycle_time] s",
            (0.0..=t0).contains(&self.command_deadline),
        )?;
        range(
            "stop_acceleration_fraction",
            self.stop_acceleration_fraction,
            "in (0, 1]",
            self.stop_acceleration_fraction > 0.0 && self.stop_acceleration_fraction <= 1.0,
        )?;
        range(
            "rejoin_tolerance",
            self.rejoin_tolerance,
            "in (0, 1] rad",
            self.rejoin_tolerance > 0.0 && self.rejoin_tolerance <= 1.0,
        )?;
        if self.max_missed_cycles > 100 {
            return Err(CommandError::Range {
                name: "max_missed_cycles",
                value: self.max_missed_cycles.to_string(),
                expected: "in 0..=100",
            });
        }
        Ok(())
    }
}

/// Where a command came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Source {
    /// The trajectory planned for this tick.
    Fresh,
    /// The preview of an earlier trajectory.
    Bridged,
    /// The controlled stop after the preview ran out.
    Stopping,
    /// At rest after the stop.
    Stopped,
    /// The robot's last command, held after unanswered ticks.
    Holding,
}

/// One tick's answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Answer {
    /// The command for the robot's next cycle [rad], URDF joint order.
    pub command: JointVector,
    /// Where the command came from.
    pub source: Source,
    /// The guard changed the command.
    pub guarded: bool,
    /// Ticks before this one that went unanswered.
    pub missed: u64,
}

/// What `joint_feedforward` reports once a second: the stage's counters and the node's own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointFeedforwardDiagnostics {
    /// What the stage did so far.
    #[serde(flatten)]
    pub counters: CommandCounters,
    /// Malformed trajectories, dropped.
    pub trajectories_dropped: u64,
    /// Malformed joint states, dropped.
    pub joint_states_dropped: u64,
    /// Ticks whose answer was still pending when the next tick came (answered the new one).
    pub ticks_superseded: u64,
    /// Joint states that waited behind a newer one while the node did not run (only the newest
    /// of them is answered).
    #[serde(default)]
    pub ticks_past: u64,
    /// Preview horizon n_d of eq. (1) [cycles].
    pub n_d: usize,
    /// The guard's bound B_j per joint [rad/s^2].
    pub guard_bound_radps2: [f64; 6],
    /// Of the period between commands from the cycle time.
    pub command_period_deviation_p50_p99_max_us: super::diagnostics::Percentiles,
}

/// What the stage did so far, for `/diagnostics` (every count in cycles unless named).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandCounters {
    /// Ticks answered.
    pub commands: u64,
    /// Answers from the trajectory planned for the tick.
    pub fresh: u64,
    /// Answers from the preview of an earlier trajectory.
    pub bridged: u64,
    /// Answers from the controlled stop after the preview ran out.
    pub stopping: u64,
    /// Answers at rest after a stop.
    pub stopped: u64,
    /// Answers holding the robot's last command after unanswered ticks.
    pub holding: u64,
    /// Controlled stops begun (the preview ran out).
    pub stops: u64,
    /// Holds begun (more than `max_missed_cycles` ticks unanswered).
    pub holds: u64,
    /// Answers in which the guard changed the command.
    pub guard_acted: u64,
    /// Ticks that went unanswered (gaps in the stamps of the answered ticks).
    pub missed: u64,
    /// Trajectories received (well formed).
    pub trajectories: u64,
    /// Trajectories not taken: not newer than the one in use or waiting.
    pub trajectories_stale: u64,
    /// Trajectories not taken: starting too far (over two cycles) ahead of the robot's tick.
    pub trajectories_ahead: u64,
    /// Trajectories not taken: not continuous with the stage's command (beyond
    /// `rejoin_tolerance`, or moving off faster than the guard allows from rest).
    pub trajectories_discontinuous: u64,
}

impl CommandCounters {
    /// One line for a person: where the answers came from and what the stage did.
    pub fn summary(&self) -> String {
        format!(
            "{} cycles fresh, {} bridged from the preview, {} controlled stops ({} cycles \
             stopping or stopped), {} holds after missed answers ({} cycles held); the guard \
             acted in {}",
            self.fresh,
            self.bridged,
            self.stops,
            self.stopping + self.stopped,
            self.holds,
            self.holding,
            self.guard_acted
        )
    }
}

/// A desired trajectory, absolute times, with its controlled stop.
#[derive(Debug, Clone)]
struct Plan {
    stamp: f64,
    times: Vec<f64>,
    points: Vec<JointVector>,
    /// Velocity at the last point [rad/s] and how long the stop after it takes [s].
    end_velocity: JointVector,
    stop_time: f64,
}

impl Plan {
    fn new(
        stamp: f64,
        times: Vec<f64>,
        points: Vec<JointVector>,
        stop_acceleration: &JointVector,
    ) -> Self {
        let n = points.len();
        let end_velocity = if n >= 2 {
            (points[n - 1] - points[n - 2]) / (times[n - 1] - times[n - 2])
        } else {
            JointVector::zeros()
        };
        // Together: the joint that needs longest to stop at its deceleration sets the time.
        let stop_time = (0..N_JOINTS)
            .map(|j| end_velocity[j].abs() / stop_acceleration[j])
            .fold(0.0, f64::max);
        Plan {
            stamp,
            times,
            points,
            end_velocity,
            stop_time,
        }
    }

    fn first(&self) -> f64 {
        self.times[0]
    }

    fn end(&self) -> f64 {
        self.times[self.times.len() - 1]
    }

    /// The desired angles at `t`: linear between points, the stop after the last one, at rest
    /// after the stop; the first point before the first time.
    fn sample(&self, t: f64) -> JointVector {
        let n = self.times.len();
        if t <= self.times[0] {
            return self.points[0];
        }
        if t >= self.times[n - 1] {
            let tau = (t - self.times[n - 1]).min(self.stop_time);
            // Velocity falls linearly to 0 over stop_time: distance v (tau - tau^2 / 2 T).
            let travel = if self.stop_time > 0.0 {
                tau - tau * tau / (2.0 * self.stop_time)
            } else {
                0.0
            };
            return self.points[n - 1] + self.end_velocity * travel;
        }
        let i = self.times.partition_point(|&x| x <= t) - 1;
        let f = (t - self.times[i]) / (self.times[i + 1] - self.times[i]);
        self.points[i] + (self.points[i + 1] - self.points[i]) * f
    }
}

/// What the stage follows.
#[derive(Debug, Clone)]
enum Following {
    /// Nothing yet: the robot holds where it is.
    Nothing,
    Plan(Plan),
    Hold(JointVector),
}

/// The command stage.
#[derive(Debug, Clone)]
pub struct CommandStage {
    params: CommandParams,
    feedforward: JointFeedforward,
    /// Guard bound per joint [rad per cycle^2].
    bound: JointVector,
    stop_acceleration: JointVector,
    max_acceleration: JointVector,
    following: Following,
    /// Trajectories received, not yet taken (newest last).
    waiting: VecDeque<Plan>,
    /// The last answered tick and the commands of the two ticks before the next one.
    last_tick: Option<f64>,
    history: Option<[JointVector; 2]>,
    last_source: Option<Source>,
    counters: CommandCounters,
    /// Why the last trajectory was not taken.
    last_rejection: Option<String>,
    // Reused per answer.
    preview: Vec<JointVector>,
}

impl CommandStage {
    /// A stage for the joints `names` (URDF order) with their acceleration limits [rad/s^2].
    pub fn new(
        params: &CommandParams,
        gains: &FeedforwardGains,
        names: &[String],
        max_acceleration: &JointVector,
    ) -> Result<Self, CommandError> {
        params.validate()?;
        if let Some(joint) =
            (0..N_JOINTS).find(|&j| !(max_acceleration[j].is_finite() && max_acceleration[j] > 0.0))
        {
            return Err(CommandError::Limit {
                joint,
                value: max_acceleration[joint],
            });
        }
        let feedforward = JointFeedforward::new(gains, names)?;
        let mut stage = CommandStage {
            params: params.clone(),
            bound: JointVector::zeros(),
            stop_acceleration: max_acceleration * params.stop_acceleration_fraction,
            max_acceleration: *max_acceleration,
            feedforward,
            following: Following::Nothing,
            waiting: VecDeque::new(),
            last_tick: None,
            history: None,
            last_source: None,
            counters: CommandCounters::default(),
            last_rejection: None,
            preview: Vec::new(),
        };
        stage.bound = stage.guard_bound();
        Ok(stage)
    }

    /// `B_j = (|1 - sum K| + sum |K|) a_max T0^2` per joint [rad per cycle^2].
    fn guard_bound(&self) -> JointVector {
        let t0 = self.params.cycle_time;
        let gains = self.feedforward.gains();
        JointVector::from_fn(|j, _| {
            let sum: f64 = gains.iter().map(|k| k[j]).sum();
            let abs: f64 = gains.iter().map(|k| k[j].abs()).sum();
            ((1.0 - sum).abs() + abs) * self.max_acceleration[j] * t0 * t0
        })
    }

    /// The guard's bound on the command's second difference, per joint, as an acceleration
    /// [rad/s^2] (the bound divided by T0^2).
    pub fn guard_bound_acceleration(&self) -> JointVector {
        let t0 = self.params.cycle_time;
        self.bound / (t0 * t0)
    }

    /// New gains of eq. (1) (a live parameter change); the guard's bound follows.
    pub fn set_gains(
        &mut self,
        gains: &FeedforwardGains,
        names: &[String],
    ) -> Result<(), CommandError> {
        self.feedforward = JointFeedforward::new(gains, names)?;
        self.bound = self.guard_bound();
        Ok(())
    }

    /// The stage's parameters.
    pub fn params(&self) -> &CommandParams {
        &self.params
    }

    /// What the stage did so far.
    pub fn counters(&self) -> &CommandCounters {
        &self.counters
    }

    /// The source of the last answer.
    pub fn last_source(&self) -> Option<Source> {
        self.last_source
    }

    /// Why the last trajectory was not taken, once (then cleared).
    pub fn take_rejection(&mut self) -> Option<String> {
        self.last_rejection.take()
    }

    /// The last answered tick [s].
    pub fn last_tick(&self) -> Option<f64> {
        self.last_tick
    }

    /// Takes a desired trajectory: header stamp [s], each point's time_from_start [s] and its
    /// joint angles [rad]. It is used from the first tick it covers. Errors name what is wrong
    /// (the trajectory is then dropped).
    pub fn on_trajectory(
        &mut self,
        stamp: f64,
        time_from_start: &[f64],
        points: &[JointVector],
    ) -> Result<(), CommandError> {
        if points.is_empty() || time_from_start.len() != points.len() {
            return Err(CommandError::Shape {
                times: time_from_start.len(),
                points: points.len(),
            });
        }
        if !stamp.is_finite() {
            return Err(CommandError::Point {
                index: 0,
                reason: format!("header stamp {stamp} is not finite"),
            });
        }
        for (index, (t, q)) in time_from_start.iter().zip(points).enumerate() {
            if !t.is_finite() || q.iter().any(|v| !v.is_finite()) {
                return Err(CommandError::Point {
                    index,
                    reason: "a time or position is not finite".into(),
                });
            }
            if index > 0 && *t <= time_from_start[index - 1] {
                return Err(CommandError::Point {
                    index,
                    reason: format!(
                        "time_from_start {t} s does not increase (previous {} s)",
                        time_from_start[index - 1]
                    ),
                });
            }
        }
        self.counters.trajectories += 1;
        let times = time_from_start.iter().map(|t| stamp + t).collect();
        let plan = Plan::new(stamp, times, points.to_vec(), &self.stop_acceleration);
        let newest = self
            .waiting
            .back()
            .map(|p| p.stamp)
            .or(match &self.following {
                Following::Plan(p) => Some(p.stamp),
                _ => None,
            });
        if newest.is_some_and(|s| plan.stamp <= s) {
            self.counters.trajectories_stale += 1;
            return Ok(());
        }
        self.waiting.push_back(plan);
        // A few are enough: only the newest that has started is ever taken.
        while self.waiting.len() > 4 {
            self.waiting.pop_front();
        }
        Ok(())
    }

    /// Half a cycle: how close a time must be to a tick to be that tick.
    fn tolerance(&self) -> f64 {
        0.5 * self.params.cycle_time
    }

    /// Whether a trajectory planned for the tick `t` has arrived (answer at once).
    pub fn has_fresh(&self, t: f64) -> bool {
        let tol = self.tolerance();
        self.waiting.iter().any(|p| (p.first() - t).abs() < tol)
            || matches!(&self.following, Following::Plan(p) if (p.first() - t).abs() < tol)
    }

    /// The desired angles at `t` from what the stage follows; None before anything.
    fn desired(&self, t: f64) -> Option<JointVector> {
        match &self.following {
            Following::Nothing => None,
            Following::Plan(p) => Some(p.sample(t)),
            Following::Hold(q) => Some(*q),
        }
    }

    /// Eq. (1) at `t` on what the stage follows.
    fn raw_command(&mut self, t: f64) -> Option<JointVector> {
        let t0 = self.params.cycle_time;
        let q0 = self.desired(t)?;
        self.preview.clear();
        for i in 1..=self.feedforward.n_d() {
            let q = self
                .desired(t + i as f64 * t0)
                .expect("following something");
            self.preview.push(q);
        }
        Some(self.feedforward.command(&q0, &self.preview))
    }

    /// Takes the newest waiting trajectory that has started by `t`, if it is continuous with
    /// what the stage would command (or, before anything, with the measured angles).
    fn take_trajectory(&mut self, t: f64, measured: &JointVector) {
        let tol = self.tolerance();
        let Some(i) = self.waiting.iter().rposition(|p| p.first() < t + tol) else {
            if let Some(p) = self.waiting.front() {
                if p.first() > t + 2.0 * self.params.cycle_time + tol {
                    self.counters.trajectories_ahead += 1;
                    self.last_rejection = Some(format!(
                        "a trajectory starts {:.3} s ahead of the robot's tick",
                        p.first() - t
                    ));
                    self.waiting.pop_front();
                }
            }
            return;
        };
        let candidate = self.waiting.remove(i).expect("index found");
        // Older ones are superseded.
        self.waiting.drain(..i);
        let own = self.desired(t).unwrap_or(*measured);
        let theirs = candidate.sample(t);
        let gap = (theirs - own).abs().max();
        // From rest the first step is a second difference: the guard's bound. (Not the joint's
        // own limit a_max T0^2: after a hold of a few cycles, when the stage itself was
        // descheduled, the plan it left is still within rejoin_tolerance and moving; the guard
        // steers the command back onto it within B, while a test against a_max would hold the
        // arm until impedance_trajectory re-synchronised from rest, a stop of half a second
        // for a hiccup of 50 ms.)
        let t0 = self.params.cycle_time;
        let step = (candidate.sample(t + t0) - theirs).abs();
        let too_fast = (0..N_JOINTS).find(|&j| step[j] > self.bound[j]);
        let at_rest = match &self.following {
            Following::Nothing | Following::Hold(_) => true,
            Following::Plan(p) => t >= p.end() + p.stop_time,
        };
        if let (true, true, Some(j)) = (at_rest, gap <= self.params.rejoin_tolerance, too_fast) {
            self.counters.trajectories_discontinuous += 1;
            self.last_rejection = Some(format!(
                "a trajectory moving where the arm is at rest (joint {j} steps {:.4} rad in its \
                 first cycle, the guard lets {:.4} rad through from rest): not taken",
                step[j], self.bound[j]
            ));
        } else if gap <= self.params.rejoin_tolerance {
            self.following = Following::Plan(candidate);
        } else {
            self.counters.trajectories_discontinuous += 1;
            self.last_rejection = Some(format!(
                "a trajectory {gap:.4} rad away from the {} at its first tick (tolerance {} rad): \
                 not taken",
                match self.following {
                    Following::Nothing => "measured joint angles",
                    _ => "stage's own command",
                },
                self.params.rejoin_tolerance
            ));
        }
    }

    /// The answer for the tick at `t` [s] (the joint state's stamp; `measured` its positions),
    /// or None: before any trajectory was taken (the robot holds where it is), or for a tick
    /// not newer than the last answered one (a tick is answered once).
    pub fn answer(&mut self, t: f64, measured: &JointVector) -> Option<Answer> {
        let t0 = self.params.cycle_time;
        if !t.is_finite() {
            return None;
        }
        let mut missed = 0u64;
        if let Some(last) = self.last_tick {
            let steps = ((t - last) / t0).round();
            if steps < 1.0 {
                return None;
            }
            missed = steps as u64 - 1;
        }
        if missed > 0 {
            self.counters.missed += missed;
            if missed > u64::from(self.params.max_missed_cycles) {
                // The robot held its last command all along: hold it too, at rest.
                if let Some([_, c]) = self.history {
                    if !matches!(self.following, Following::Hold(_)) {
                        self.counters.holds += 1;
                    }
                    self.following = Following::Hold(c);
                    self.history = Some([c, c]);
                }
            } else if let Some([_, c]) = self.history {
                // A hiccup: the robot held the last command for the ticks missed; the guard
                // brings it back onto the plan from there.
                self.history = Some([c, c]);
            }
        }
        self.take_trajectory(t, measured);
        let raw = self.raw_command(t)?;
        let tol = self.tolerance();
        let source = match &self.following {
            Following::Plan(p) if (p.first() - t).abs() < tol => Source::Fresh,
            Following::Plan(p) if t <= p.end() + tol => Source::Bridged,
            Following::Plan(p) if t < p.end() + p.stop_time + tol => Source::Stopping,
            Following::Plan(_) => Source::Stopped,
            Following::Hold(_) => Source::Holding,
            Following::Nothing => unreachable!("raw_command gave a command"),
        };
        // Before the first command the robot holds the measured angles.
        let [p2, p1] = self.history.unwrap_or([*measured, *measured]);
        let (command, guarded) = if exceeds(&raw, &p1, &p2, &self.bound) {
            let next = self.raw_command(t + t0).unwrap_or(raw);
            (guard(&raw, &next, &p1, &p2, &self.bound), true)
        } else {
            (raw, false)
        };
        if source == Source::Stopping && self.last_source != Some(Source::Stopping) {
            self.counters.stops += 1;
        }
        let n = &mut self.counters;
        n.commands += 1;
        match source {
            Source::Fresh => n.fresh += 1,
            Source::Bridged => n.bridged += 1,
            Source::Stopping => n.stopping += 1,
            Source::Stopped => n.stopped += 1,
            Source::Holding => n.holding += 1,
        }
        if guarded {
            n.guard_acted += 1;
        }
        self.history = Some(match self.history {
            Some([_, p1]) => [p1, command],
            None => [*measured, command],
        });
        self.last_tick = Some(t);
        self.last_source = Some(source);
        Some(Answer {
            command,
            source,
            guarded,
            missed,
        })
    }

    /// The compensated trajectory from the tick `t` for a joint_trajectory_controller: the
    /// answer's command first, then eq. (1) at each later cycle of the preview. Empty before
    /// anything is followed.
    pub fn compensated(&mut self, t: f64, first: &JointVector) -> Vec<JointVector> {
        let t0 = self.params.cycle_time;
        let mut out = vec![*first];
        for i in 1..=self.feedforward.n_d() {
            match self.raw_command(t + i as f64 * t0) {
                Some(q) => out.push(q),
                None => return Vec::new(),
            }
        }
        out
    }
}

/// Whether the raw command's second difference against the last two commands (`p2`, then
/// `p1`) exceeds `bound` for any joint.
fn exceeds(raw: &JointVector, p1: &JointVector, p2: &JointVector, bound: &JointVector) -> bool {
    (0..N_JOINTS).any(|j| (raw[j] - 2.0 * p1[j] + p2[j]).abs() > bound[j])
}

/// The last guard on one command: per joint, the raw command `raw` when its second difference
/// against the last two commands (`p2`, then `p1`) is within `bound`; otherwise the command
/// steered towards the raw ones with its second difference at most `bound`. `raw_next` is the
/// raw command of the next cycle (the target's velocity, from the preview).
///
/// The target is taken as the line through `raw` with that velocity w. Relative to it the
/// command is a double integrator driven by its second difference u: the error this cycle would
/// have at the old velocity, `e = c(k-1) + (c(k-1) - c(k-2)) - x(k)`, and the relative velocity
/// `v = (c(k-1) - c(k-2)) - w` go to `(e + v + u, v + u)`, and Han's synthesis fhan(e, v, B)
/// brings both to 0 as fast as |u| <= B allows. A jump of the target is reached without
/// overshoot (`the_guard_steers_a_jump_onto_the_target_within_the_bound`).
fn guard(
    raw: &JointVector,
    raw_next: &JointVector,
    p1: &JointVector,
    p2: &JointVector,
    bound: &JointVector,
) -> JointVector {
    JointVector::from_fn(|j, _| {
        let (x, c1, c2, b) = (raw[j], p1[j], p2[j], bound[j]);
        if (x - 2.0 * c1 + c2).abs() <= b {
            return x;
        }
        let w = raw_next[j] - x;
        let e = 2.0 * c1 - c2 - x;
        let v = (c1 - c2) - w;
        let u = fhan(e, v, b).clamp(-b, b);
        2.0 * c1 - c2 + u
    })
}

/// Han's time-optimal synthesis for the discrete double integrator `x1' = x1 + x2`,
/// `x2' = x2 + u` with `|u| <= r` (one step per cycle): the `u` that brings (x1, x2) to rest at
/// 0 fastest without overshoot. (J. Han, "From PID to active disturbance rejection control",
/// IEEE Trans. Ind. Electron. 56(3), 2009, eq. (6)); written out here, no crate has it.
fn fhan(x1: f64, x2: f64, r: f64) -> f64 {
    let d = r;
    let y = x1 + x2;
    let a0 = (d * d + 8.0 * r * y.abs()).sqrt();
    let a = if y.abs() > d {
        x2 + 0.5 * (a0 - d) * y.signum()
    } else {
        x2 + y
    };
    if a.abs() > d {
        -r * a.signum()
    } else {
        -r * a / d
    }
}

/// When the robot's cycle of a tick began, on the wall clock of the joint state's DDS source
/// timestamp, estimated from the ticks' phase: the command for tick k is due before the robot's
/// cycle k + 1, and a robot that woke late for tick k published its joint state late, but its
/// next cycle comes on time. So the answer's deadline counts from the cycle's start, not from
/// the publish.
///
/// The robot's cycles are `stamp + offset` on the wall clock (its own cycle time, or the cell's
/// when it is the clock), and it publishes at or after that: the offset is the smallest
/// `source - stamp` over the last `window` ticks. A world that paused shifts the offset up;
/// until the window has forgotten the older ticks, the estimate is early, which only makes the
/// stage answer from the preview sooner (the safe side).
#[derive(Debug, Clone)]
pub struct CyclePhase {
    offsets: VecDeque<i64>,
    window: usize,
}

impl CyclePhase {
    /// An estimate over the last `window` ticks (at least 1).
    pub fn new(window: usize) -> Self {
        CyclePhase {
            offsets: VecDeque::with_capacity(window),
            window: window.max(1),
        }
    }

    /// Takes one tick (its stamp and its publish time [ns]); returns how late the robot
    /// published it after its cycle began [ns], 0 when it is the earliest in the window.
    pub fn lateness(&mut self, stamp_ns: i64, source_ns: i64) -> i64 {
        if self.offsets.len() == self.window {
            self.offsets.pop_front();
        }
        let offset = source_ns - stamp_ns;
        self.offsets.push_back(offset);
        offset - self.offsets.iter().copied().min().unwrap_or(offset)
    }
}

/// A joint state waiting for its answer.
#[derive(Debug, Clone, Copy)]
struct Tick {
    stamp_ns: i64,
    measured: JointVector,
    /// When the robot's cycle of this tick began, on the node's clock [s].
    began: f64,
}

/// A command to publish: the tick it answers (its stamp [ns]), the stage's answer, and with
/// `output: joint_trajectory` the compensated trajectory from it (n_d + 1 points at cycle
/// spacing).
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// Stamp of the joint state answered [ns].
    pub stamp_ns: i64,
    /// The stage's answer to it.
    pub answer: Answer,
    /// With `output: joint_trajectory`, the compensated trajectory [rad]; else `None`.
    pub trajectory: Option<Vec<JointVector>>,
}

/// How a joint state came: its DDS source timestamp (when the robot published it, on the
/// robot's wall clock) and this process's wall clock when it arrived [ns since the epoch].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Arrival {
    /// DDS source timestamp: when the robot published it, on the robot's clock [ns].
    pub source_ns: i64,
    /// This process's wall clock when it arrived [ns].
    pub wall_ns: i64,
}

/// The node's own counts, beside the stage's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct NodeCounters {
    trajectories_dropped: u64,
    joint_states_dropped: u64,
    ticks_superseded: u64,
    ticks_past: u64,
}

/// `joint_feedforward` without the middleware: the [`CommandStage`] and when each tick is
/// answered. A tick (joint state) is answered at once when the trajectory planned for it is
/// here, else as soon as that trajectory arrives, else `command_deadline` after the robot's
/// cycle of the tick began (from the preview, [`CyclePhase`]). Joint states that waited behind
/// a newer one are past (the robot took no command for them): only the newest is answered, and
/// the stage sees the gap. Times `now` are the node's monotonic clock [s]; stamps are the
/// cell's. It also keeps what the node reports: the health cascade and the counters.
#[derive(Debug, Clone)]
pub struct FeedforwardNode {
    stage: CommandStage,
    /// The joints, in URDF order.
    names: Vec<String>,
    output: CommandOutput,
    n_d: usize,
    deadline: f64,
    joint_state_timeout: f64,
    pending: Option<Tick>,
    phase: CyclePhase,
    counters: NodeCounters,
    last_joint_state: Option<f64>,
    last_fresh: Option<f64>,
    /// The last problem since the last report, and one to log once (a new rejection).
    last_reason: String,
    warning: Option<String>,
    /// What the last report said: source, joint states stale, holds.
    reported: (Option<Source>, bool, u64),
    /// Holds already reported: a hold after this process itself stalled can end at the very
    /// next tick (a trajectory from the held position is already waiting), so it is reported
    /// as an event, at once and once, not only while it lasts.
    holds_reported: u64,
    /// Ticks unanswered as of the last report (a stall's gap may reach the stage in parts, as
    /// RustDDS hands over the backlog).
    missed_reported: u64,
}

impl FeedforwardNode {
    /// The node of `config` for the cell's robot (its joints and acceleration limits).
    pub fn new(config: &JointFeedforwardConfig, cell: &CellConfig) -> Result<Self, CommandError> {
        let names = cell.model.joint_names();
        let stage = CommandStage::new(
            &config.command,
            &config.gains,
            &names,
            &cell.limits.max_acceleration,
        )?;
        Ok(FeedforwardNode {
            stage,
            names,
            output: config.output,
            n_d: config.gains.n_d,
            deadline: config.command.command_deadline,
            joint_state_timeout: config.joint_state_timeout,
            pending: None,
            phase: CyclePhase::new(16),
            counters: NodeCounters::default(),
            last_joint_state: None,
            last_fresh: None,
            last_reason: String::new(),
            warning: None,
            reported: (None, false, 0),
            holds_reported: 0,
            missed_reported: 0,
        })
    }

    /// The command stage.
    pub fn stage(&self) -> &CommandStage {
        &self.stage
    }

    /// New gains of eq. (1) (a live parameter change) for the joints `names`.
    pub fn set_gains(
        &mut self,
        gains: &FeedforwardGains,
        names: &[String],
    ) -> Result<(), CommandError> {
        self.stage.set_gains(gains, names)?;
        self.n_d = gains.n_d;
        Ok(())
    }

    /// The guard's bound on the command's second difference per joint, as the log shows it
    /// [rad/s^2, to 0.1].
    pub fn guard_summary(&self) -> Vec<f64> {
        self.stage
            .guard_bound_acceleration()
            .iter()
            .map(|b| (b * 10.0).round() / 10.0)
            .collect()
    }

    /// A problem to log, once (a trajectory refused for a new reason).
    pub fn take_warning(&mut self) -> Option<String> {
        self.warning.take()
    }

    /// When the pending tick's deadline falls [s, node clock], if a tick is pending.
    pub fn wake_at(&self) -> Option<f64> {
        self.pending.map(|p| p.began + self.deadline)
    }

    /// The joint state stamped `stamp_ns` with the measured angles `q` (or why it was
    /// malformed: dropped and counted), the newest of `past + 1` that waited (the others are
    /// past). `arrival`, when the clocks agree within a cycle, dates the robot's cycle: a joint
    /// state published late is answered at once.
    pub fn on_joint_state(
        &mut self,
        now: f64,
        stamp_ns: i64,
        q: Result<JointVector, String>,
        past: u64,
        arrival: Option<Arrival>,
    ) -> Option<Reply> {
        self.counters.ticks_past += past;
        let q = match q {
            Ok(q) => q,
            Err(e) => {
                self.counters.joint_states_dropped += 1;
                self.last_reason = format!("dropped a joint state: {e}");
                return None;
            }
        };
        self.last_joint_state = Some(now);
        // A newer tick before the answer of the last one: that one is past (the robot took no
        // command for it), answer the new one.
        if self.pending.is_some() {
            self.counters.ticks_superseded += 1;
        }
        // The deadline counts from when the robot published the joint state, and from when its
        // cycle began: a robot that woke late for this tick still runs its next cycle on time.
        let cycle = self.stage.params().cycle_time;
        let since_cycle = arrival
            .map(|a| {
                let late = self.phase.lateness(stamp_ns, a.source_ns);
                (a.wall_ns - a.source_ns + late) as f64 * 1e-9
            })
            .filter(|d| (0.0..cycle).contains(d))
            .unwrap_or(0.0);
        let tick = Tick {
            stamp_ns,
            measured: q,
            began: now - since_cycle,
        };
        self.pending = None;
        if self.stage.has_fresh(stamp_ns as f64 * 1e-9) {
            self.answer(now, tick)
        } else {
            self.pending = Some(tick);
            self.poll(now)
        }
    }

    /// A desired trajectory: header stamp [s], each point's time_from_start [s] and its joint
    /// angles (or why they could not be read: dropped and counted). Answers the pending tick
    /// when this is its trajectory.
    pub fn on_trajectory(
        &mut self,
        now: f64,
        stamp: f64,
        time_from_start: &[f64],
        points: Result<Vec<JointVector>, String>,
    ) -> Option<Reply> {
        let taken = points.and_then(|points| {
            self.stage
                .on_trajectory(stamp, time_from_start, &points)
                .map_err(|e| e.to_string())
        });
        if let Err(e) = taken {
            self.counters.trajectories_dropped += 1;
            self.last_reason = format!("dropped a trajectory: {e}");
            return None;
        }
        self.note_rejection();
        if let Some(tick) = self
            .pending
            .take_if(|p| self.stage.has_fresh(p.stamp_ns as f64 * 1e-9))
        {
            return self.answer(now, tick);
        }
        self.poll(now)
    }

    /// The pending tick's answer from the preview, once its deadline has passed.
    pub fn poll(&mut self, now: f64) -> Option<Reply> {
        let deadline = self.deadline;
        let tick = self.pending.take_if(|p| now >= p.began + deadline)?;
        self.answer(now, tick)
    }

    fn answer(&mut self, now: f64, tick: Tick) -> Option<Reply> {
        let t = tick.stamp_ns as f64 * 1e-9;
        let answer = self.stage.answer(t, &tick.measured);
        self.note_rejection();
        let answer = answer?;
        if answer.source == Source::Fresh {
            self.last_fresh = Some(now);
        }
        let trajectory = (self.output == CommandOutput::JointTrajectory)
            .then(|| self.stage.compensated(t, &answer.command));
        Some(Reply {
            stamp_ns: tick.stamp_ns,
            answer,
            trajectory,
        })
    }

    /// A trajectory the stage refused for a new reason is logged once.
    fn note_rejection(&mut self) {
        if let Some(why) = self.stage.take_rejection() {
            if why != self.last_reason {
                self.warning = Some(why.clone());
            }
            self.last_reason = why;
        }
    }

    fn status(&self, now: f64) -> (Option<Source>, bool, u64) {
        let stale = self
            .last_joint_state
            .is_some_and(|t| now - t > self.joint_state_timeout);
        (self.stage.last_source(), stale, self.stage.counters().holds)
    }

    /// Whether what the node would report changed since the last report (where the commands
    /// come from, joint states coming or not, a new hold): reported at once.
    pub fn changed(&self, now: f64) -> bool {
        self.status(now) != self.reported
    }

    /// The report: the health (the first that applies of: no joint states yet, joint states
    /// stopped `joint_state_timeout` ago, no trajectory yet, the controlled stop, at rest, a
    /// hold, bridging, a problem since the last report) and the counters. `command_period` is
    /// the deviation of the period between published commands from the cycle time.
    pub fn diagnostics(
        &mut self,
        now: f64,
        command_period: Percentiles,
    ) -> (Health, JointFeedforwardDiagnostics) {
        self.reported = self.status(now);
        let counters = *self.stage.counters();
        let since_fresh = self
            .last_fresh
            .map_or("no trajectory yet".to_string(), |t| {
                format!("no fresh trajectory for {:.0} ms", 1e3 * (now - t))
            });
        let unanswered = counters.missed - self.missed_reported;
        let source = self.stage.last_source();
        let silent = self.last_joint_state.map(|t| now - t);
        let reason = std::mem::take(&mut self.last_reason);
        // A hold since the last report that ended before it: said with whatever state comes
        // first (a stop or the state at rest must not swallow it).
        let held =
            (counters.holds > self.holds_reported && source != Some(Source::Holding)).then(|| {
                Health::error(format!(
                    "held the robot's last command ({unanswered} cycles unanswered since the \
                     last report: this node did not run), then took a trajectory from there"
                ))
            });
        let holding = (source == Some(Source::Holding)).then(|| {
            Health::error(format!(
                "holding the robot's last command ({unanswered} cycles unanswered since the \
                 last report), until a trajectory from there arrives"
            ))
        });
        let health = Health::cascade(
            [
                silent
                    .is_none()
                    .then(|| Health::warn("waiting for joint states")),
                silent.filter(|d| *d > self.joint_state_timeout).map(|d| {
                    Health::error(format!("joint states stopped {d:.1} s ago: not commanding"))
                }),
                source.is_none().then(|| {
                    Health::warn(format!(
                        "waiting for a trajectory that starts at the robot's position ({})",
                        if reason.is_empty() {
                            "none yet"
                        } else {
                            &reason
                        }
                    ))
                }),
                (source == Some(Source::Stopping)).then(|| {
                    Health::error(format!(
                        "{since_fresh}: the preview ran out, stopping the arm within its limits"
                    ))
                }),
                (source == Some(Source::Stopped))
                    .then(|| Health::error(format!("{since_fresh}: stopped at rest"))),
                holding,
                (source == Some(Source::Bridged))
                    .then(|| Health::warn(format!("{since_fresh}: bridging from the preview"))),
                (!reason.is_empty()).then(|| Health::warn(reason.clone())),
            ],
            Health::ok("commanding"),
        )
        .with_event(held);
        self.holds_reported = counters.holds;
        self.missed_reported = counters.missed;
        let report = JointFeedforwardDiagnostics {
            counters,
            trajectories_dropped: self.counters.trajectories_dropped,
            joint_states_dropped: self.counters.joint_states_dropped,
            ticks_superseded: self.counters.ticks_superseded,
            ticks_past: self.counters.ticks_past,
            n_d: self.n_d,
            guard_bound_radps2: self.stage.guard_bound_acceleration().into(),
            command_period_deviation_p50_p99_max_us: command_period,
        };
        (health, report)
    }
}

impl super::Reconfigure<JointFeedforwardConfig> for FeedforwardNode {
    fn reconfigure(&mut self, c: &JointFeedforwardConfig) -> Result<String, String> {
        let names = self.names.clone();
        match self.set_gains(&c.gains, &names) {
            Ok(()) => Ok(format!(
                "feedforward gains changed; guard [rad/s^2]: {:?}",
                self.guard_summary()
            )),
            Err(e) => Err(format!("gains not applied: {e}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const T0: f64 = 0.012;

    fn names() -> Vec<String> {
        (1..=6).map(|i| format!("joint_a{i}")).collect()
    }

    fn limits() -> JointVector {
        JointVector::new(21.666, 6.889, 31.416, 133.056, 135.558, 268.383)
    }

    fn stage_with(gains: &FeedforwardGains) -> CommandStage {
        CommandStage::new(&CommandParams::default(), gains, &names(), &limits()).unwrap()
    }

    fn stage() -> CommandStage {
        stage_with(&FeedforwardGains::zero(&names(), 15))
    }

    /// The shipped, learned gains.
    fn learned() -> FeedforwardGains {
        let share = crate::cell::source_share_dir();
        let c: crate::config::JointFeedforwardConfig =
            crate::config::load(&share, "joint_feedforward", &[], &[]).unwrap();
        c.gains
    }

    /// A smooth motion from rest at t = 100 s, within the joint limits.
    fn motion(t: f64) -> JointVector {
        JointVector::from_fn(|j, _| 0.02 * (j as f64 + 1.0) * (1.0 - (3.0 * (t - 100.0)).cos()))
    }

    /// The trajectory a generator would publish at tick `k`: n_d + 1 points from t_k.
    fn plan_at(k: u64, n: usize) -> (f64, Vec<f64>, Vec<JointVector>) {
        let t = 100.0 + k as f64 * T0;
        let times = (0..n).map(|i| i as f64 * T0).collect();
        let points = (0..n).map(|i| motion(t + i as f64 * T0)).collect();
        (t, times, points)
    }

    fn tick(k: u64) -> f64 {
        100.0 + k as f64 * T0
    }

    fn send(stage: &mut CommandStage, k: u64) {
        let (t, times, points) = plan_at(k, 16);
        stage.on_trajectory(t, &times, &points).unwrap();
    }

    fn second_differences(c: &[JointVector]) -> Vec<JointVector> {
        c.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect()
    }

    #[test]
    fn every_tick_gets_eq_1_on_the_trajectory_planned_for_it() {
        let gains = learned();
        let ff = JointFeedforward::new(&gains, &names()).unwrap();
        let mut s = stage_with(&gains);
        for k in 0..200 {
            send(&mut s, k);
            assert!(s.has_fresh(tick(k)));
            let a = s.answer(tick(k), &motion(tick(k))).unwrap();
            let (_, _, points) = plan_at(k, 16);
            let want = ff.command(&points[0], &points[1..]);
            assert_eq!(a.source, Source::Fresh);
            assert!((a.command - want).abs().max() < 1e-12, "tick {k}");
            assert!(!a.guarded, "tick {k}");
            // A tick is answered once.
            assert!(s.answer(tick(k), &motion(tick(k))).is_none());
        }
        assert_eq!(s.counters().fresh, 200);
        assert_eq!(s.counters().guard_acted, 0);
    }

    #[test]
    fn the_cycle_index_comes_from_the_stamps_not_the_arrival() {
        let mut s = stage();
        send(&mut s, 0);
        s.answer(tick(0), &motion(tick(0))).unwrap();
        // The trajectory of tick 2 arrives before tick 1 is answered: tick 1 still comes from
        // the preview of tick 0's, tick 2 from its own.
        send(&mut s, 2);
        assert!(!s.has_fresh(tick(1)));
        let a = s.answer(tick(1), &motion(tick(1))).unwrap();
        assert_eq!(a.source, Source::Bridged);
        assert!((a.command - motion(tick(1))).abs().max() < 1e-12);
        let b = s.answer(tick(2), &motion(tick(2))).unwrap();
        assert_eq!(b.source, Source::Fresh);
        // An older trajectory arriving late is not taken.
        send(&mut s, 1);
        assert_eq!(s.counters().trajectories_stale, 1);
    }

    #[test]
    fn a_lost_trajectory_is_bridged_then_the_arm_stops_within_its_limits() {
        let mut s = stage();
        let mut commands = Vec::new();
        for k in 0..10 {
            send(&mut s, k);
            commands.push(s.answer(tick(k), &motion(tick(k))).unwrap().command);
        }
        // Trajectories stop: 15 ticks bridged, then the stop, then at rest.
        let mut sources = Vec::new();
        for k in 10..80 {
            let a = s.answer(tick(k), &motion(tick(k))).unwrap();
            sources.push(a.source);
            commands.push(a.command);
            if k < 25 {
                assert_eq!(a.source, Source::Bridged, "tick {k}");
                assert!(
                    (a.command - motion(tick(k))).abs().max() < 1e-12,
                    "tick {k}"
                );
            }
        }
        assert!(sources.contains(&Source::Stopping));
        assert_eq!(*sources.last().unwrap(), Source::Stopped);
        assert_eq!(s.counters().stops, 1);
        // Deceleration within half the joint limits (no feedforward here), and the stop
        // continues the motion without a step: the second difference stays within what the
        // motion itself had and the stop asks for.
        let limit = limits() * 0.5 * T0 * T0;
        let own = second_differences(&(0..30).map(|k| motion(tick(k))).collect::<Vec<_>>())
            .iter()
            .fold(JointVector::zeros(), |m, d| m.sup(&d.abs()));
        for (i, d) in second_differences(&commands).iter().enumerate() {
            for j in 0..N_JOINTS {
                assert!(
                    d[j].abs() <= limit[j] + own[j] + 1e-12,
                    "cycle {i}, joint {j}: {} rad/s^2",
                    d[j] / (T0 * T0)
                );
            }
        }
        // At rest: the last commands are equal.
        let n = commands.len();
        assert!((commands[n - 1] - commands[n - 2]).abs().max() < 1e-15);
    }

    #[test]
    fn one_missed_tick_keeps_to_the_plan_more_hold_the_last_command() {
        let mut s = stage();
        // A faster motion than `motion`, so that a held cycle needs the guard.
        let fast = |k: u64| motion(tick(k.saturating_sub(5))) * 10.0;
        let times: Vec<f64> = (0..16).map(|i| i as f64 * T0).collect();
        let send_fast = |s: &mut CommandStage, k: u64| {
            let points: Vec<JointVector> = (0..16).map(|i| fast(k + i)).collect();
            s.on_trajectory(tick(k), &times, &points).unwrap();
        };
        let mut taken = Vec::new();
        for k in 0..10 {
            send_fast(&mut s, k);
            taken.push(s.answer(tick(k), &fast(k)).unwrap().command);
        }
        // Tick 10 was never answered (its joint state lost): the robot held the command of tick
        // 9; from tick 11 the guard brings it back onto the plan within its bound.
        taken.push(taken[9]);
        for k in 11..60 {
            send_fast(&mut s, k);
            let a = s.answer(tick(k), &fast(k)).unwrap();
            assert_eq!((a.missed, a.source), (u64::from(k == 11), Source::Fresh));
            taken.push(a.command);
        }
        let bound = s.guard_bound_acceleration() * T0 * T0;
        for (i, d) in second_differences(&taken).iter().enumerate().skip(9) {
            for j in 0..N_JOINTS {
                assert!(
                    d[j].abs() <= bound[j] * (1.0 + 1e-12),
                    "cycle {i}, joint {j}"
                );
            }
        }
        assert!(s.counters().guard_acted > 0);
        assert!(
            (taken[59] - fast(59)).abs().max() < 1e-9,
            "back on the plan"
        );
        // Many in a row: the robot held the last command, the stage holds it too (and does not
        // take the trajectory of where the plan has gone meanwhile).
        let last = taken[59];
        send(&mut s, 90);
        let b = s.answer(tick(90), &motion(tick(90))).unwrap();
        assert_eq!((b.missed, b.source), (30, Source::Holding));
        assert_eq!(b.command, last);
        assert_eq!(s.counters().holds, 1);
        assert_eq!(s.counters().trajectories_discontinuous, 1);
        // A trajectory from where the arm is ends the hold.
        let times: Vec<f64> = (0..16).map(|i| i as f64 * T0).collect();
        let from_rest: Vec<JointVector> = (0..16)
            .map(|i| last + JointVector::repeat(1e-5 * (i * i) as f64))
            .collect();
        s.on_trajectory(tick(91), &times, &from_rest).unwrap();
        let c = s.answer(tick(91), &last).unwrap();
        assert_eq!(c.source, Source::Fresh);
    }

    #[test]
    fn after_a_hold_a_trajectory_is_taken_only_if_the_guard_can_start_it_from_rest() {
        let mut s = stage_with(&learned());
        for k in 0..10 {
            send(&mut s, k);
            s.answer(tick(k), &motion(tick(k))).unwrap();
        }
        // The stage stalled for 20 ticks: it holds.
        let held = s.answer(tick(30), &motion(tick(30))).unwrap();
        assert_eq!(held.source, Source::Holding);
        let q = held.command;
        let times: Vec<f64> = (0..16).map(|i| i as f64 * T0).collect();
        let b = s.guard_bound_acceleration() * (T0 * T0);
        // Where the arm is, but its first step beyond what the guard lets through from rest.
        let moving: Vec<JointVector> = (0..16).map(|i| q + b * (1.5 * i as f64)).collect();
        s.on_trajectory(tick(31), &times, &moving).unwrap();
        assert_eq!(s.answer(tick(31), &q).unwrap().source, Source::Holding);
        let why = s.take_rejection().unwrap();
        assert!(why.contains("moving where the arm is at rest"), "{why}");
        // Within it (a plan the stage left a few cycles ago, still moving): taken, and the
        // guard keeps every command within its bound from the held one.
        let rejoin: Vec<JointVector> = (0..16).map(|i| q + b * (0.5 * i as f64)).collect();
        s.on_trajectory(tick(32), &times, &rejoin).unwrap();
        let mut commands = vec![q, q];
        for k in 32..40 {
            let a = s.answer(tick(k), &q).unwrap();
            assert_ne!(a.source, Source::Holding, "tick {k}");
            commands.push(a.command);
        }
        for (i, d) in second_differences(&commands).iter().enumerate() {
            for jnt in 0..N_JOINTS {
                assert!(
                    d[jnt].abs() <= b[jnt] * (1.0 + 1e-9),
                    "cycle {i}, joint {jnt}"
                );
            }
        }
    }

    #[test]
    fn a_first_trajectory_far_from_the_robot_is_not_taken() {
        let mut s = stage();
        send(&mut s, 0);
        let elsewhere = motion(tick(0)) + JointVector::repeat(0.5);
        assert!(s.answer(tick(0), &elsewhere).is_none());
        assert_eq!(s.counters().trajectories_discontinuous, 1);
        assert!(s
            .take_rejection()
            .unwrap()
            .contains("measured joint angles"));
    }

    #[test]
    fn the_guard_bound_follows_eq_1() {
        let gains = learned();
        let s = stage_with(&gains);
        let b = s.guard_bound_acceleration();
        for (j, name) in names().iter().enumerate() {
            let k = &gains.gains[name];
            let factor =
                (1.0 - k.iter().sum::<f64>()).abs() + k.iter().map(|v| v.abs()).sum::<f64>();
            assert!((b[j] - factor * limits()[j]).abs() < 1e-9 * b[j]);
            assert!(factor >= 1.0);
        }
        // Without feedforward the bound is the joint's limit itself.
        let z = stage().guard_bound_acceleration();
        assert!((z - limits()).abs().max() < 1e-9);
    }

    #[test]
    fn the_guard_steers_a_jump_onto_the_target_within_the_bound() {
        let mut s = stage();
        let times: Vec<f64> = (0..16).map(|i| i as f64 * T0).collect();
        let rest = JointVector::zeros();
        let mut commands = vec![rest, rest];
        for k in 0..200u64 {
            // A target 0.01 rad off on joint a2 from tick 5 on, moving slowly.
            let target = |t: f64| {
                let mut q = JointVector::zeros();
                if t >= tick(5) - 1e-9 {
                    q[1] = 0.01 + 0.01 * (t - tick(5));
                }
                q
            };
            let points: Vec<JointVector> =
                (0..16).map(|i| target(tick(k) + i as f64 * T0)).collect();
            // Taken although off: within the rejoin tolerance (0.02 rad).
            s.on_trajectory(tick(k), &times, &points).unwrap();
            commands.push(s.answer(tick(k), &rest).unwrap().command);
        }
        let bound = s.guard_bound_acceleration() * T0 * T0;
        for d in second_differences(&commands) {
            for j in 0..N_JOINTS {
                assert!(d[j].abs() <= bound[j] * (1.0 + 1e-12), "{d:?}");
            }
        }
        assert!(s.counters().guard_acted > 0);
        // On the target after a while, without overshooting it by more than a hair.
        let end = commands.last().unwrap()[1];
        let want = 0.01 + 0.01 * (tick(199) - tick(5));
        assert!((end - want).abs() < 1e-9, "{end} vs {want}");
        let overshoot = commands
            .iter()
            .enumerate()
            .skip(7)
            .map(|(i, c)| c[1] - (0.01 + 0.01 * (tick(i as u64 - 2) - tick(5))))
            .fold(0.0, f64::max);
        assert!(overshoot < 1e-9, "overshoot {overshoot}");
    }

    #[test]
    fn bad_trajectories_are_refused_with_the_reason() {
        let mut s = stage();
        let q = JointVector::zeros();
        assert!(matches!(
            s.on_trajectory(0.0, &[], &[]),
            Err(CommandError::Shape { .. })
        ));
        let e = s
            .on_trajectory(0.0, &[0.0, 0.0], &[q, q])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("point 1") && e.contains("does not increase"),
            "{e}"
        );
        let mut nan = q;
        nan[3] = f64::NAN;
        let e = s
            .on_trajectory(0.0, &[0.0], &[nan])
            .unwrap_err()
            .to_string();
        assert!(e.contains("not finite"), "{e}");
        assert!(matches!(
            s.on_trajectory(f64::INFINITY, &[0.0], &[q]),
            Err(CommandError::Point { .. })
        ));
        assert_eq!(s.counters().trajectories, 0);
        let p = CommandParams {
            command_deadline: 1.0,
            ..Default::default()
        };
        assert!(CommandStage::new(
            &p,
            &FeedforwardGains::zero(&names(), 3),
            &names(),
            &limits()
        )
        .unwrap_err()
        .to_string()
        .contains("command_deadline"));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Whatever trajectories come in (any stamps, spacing, sizes, jumps) and whichever
        /// ticks are answered, every command is finite and within the guard's bound over
        /// consecutive ticks.
        #[test]
        fn every_command_is_finite_and_within_the_bound(
            events in proptest::collection::vec(
                (0u8..4, -3i64..40, 1usize..30, 0.001f64..0.05, -2.0f64..2.0, -0.5f64..0.5),
                1..150,
            ),
        ) {
            let mut s = stage_with(&learned());
            let bound = s.guard_bound_acceleration() * T0 * T0;
            let mut k = 0u64;
            let mut answered: Vec<(u64, JointVector)> = Vec::new();
            for (kind, offset, n, dt, base, slope) in events {
                match kind {
                    0 | 1 => {
                        let stamp = tick((k as i64 + offset).max(0) as u64);
                        let times: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
                        let points: Vec<JointVector> = (0..n)
                            .map(|i| JointVector::repeat(base * 0.01 + slope * i as f64 * dt))
                            .collect();
                        let _ = s.on_trajectory(stamp, &times, &points);
                    }
                    2 => {
                        k += 1 + (offset.rem_euclid(3) == 0) as u64;
                        if let Some(a) = s.answer(tick(k), &JointVector::repeat(base * 0.01)) {
                            prop_assert!(a.command.iter().all(|v| v.is_finite()));
                            answered.push((k, a.command));
                        }
                    }
                    _ => {
                        k += 1;
                        if let Some(a) = s.answer(tick(k), &JointVector::zeros()) {
                            answered.push((k, a.command));
                        }
                    }
                }
            }
            for w in answered.windows(3) {
                if w[1].0 == w[0].0 + 1 && w[2].0 == w[1].0 + 1 {
                    let d = w[2].1 - 2.0 * w[1].1 + w[0].1;
                    for j in 0..N_JOINTS {
                        prop_assert!(d[j].abs() <= bound[j] * (1.0 + 1e-9) + 1e-15,
                            "joint {j}: {} > {}", d[j], bound[j]);
                    }
                }
            }
        }
    }

    #[test]
    fn the_cycle_phase_is_the_earliest_publish_of_the_window() {
        let mut phase = CyclePhase::new(4);
        // Cycles at 1000 + stamp; published 0, 3, 1 late.
        assert_eq!(phase.lateness(0, 1000), 0);
        assert_eq!(phase.lateness(12, 1015), 3);
        assert_eq!(phase.lateness(24, 1025), 1);
        // A pause of 500: the offset rises; early until the older ticks leave the window.
        assert_eq!(phase.lateness(36, 1536), 500);
        assert_eq!(phase.lateness(48, 1548), 499);
        assert_eq!(phase.lateness(60, 1562), 501);
        assert_eq!(phase.lateness(72, 1573), 1);
        assert_eq!(phase.lateness(84, 1584), 0);
        assert_eq!(phase.lateness(96, 1598), 2);
    }
}

#[cfg(test)]
mod node_tests {
    use super::*;
    use crate::nodes::diagnostics::Level;

    const T0: f64 = 0.012;

    fn node(output: CommandOutput) -> (FeedforwardNode, JointVector) {
        let (mut config, cell): (JointFeedforwardConfig, _) =
            crate::nodes::shipped("joint_feedforward");
        config.output = output;
        (FeedforwardNode::new(&config, &cell).unwrap(), cell.start)
    }

    #[test]
    fn live_gains_are_taken_or_refused_with_the_reason_and_the_old_ones_kept() {
        use crate::nodes::Reconfigure;
        let (mut config, _): (JointFeedforwardConfig, _) =
            crate::nodes::shipped("joint_feedforward");
        let (mut ff, _) = node(CommandOutput::ForwardCommand);
        let before = ff.guard_summary();
        let said = ff.reconfigure(&config).unwrap();
        assert!(
            said.starts_with("feedforward gains changed; guard"),
            "{said}"
        );
        assert_eq!(ff.guard_summary(), before);
        let joint = config.gains.gains.keys().next().unwrap().clone();
        config.gains.gains.get_mut(&joint).unwrap()[0] = f64::NAN;
        let why = ff.reconfigure(&config).unwrap_err();
        assert!(why.starts_with("gains not applied: "), "{why}");
        assert_eq!(ff.guard_summary(), before);
    }

    /// Tick k's stamp [ns] (1 s + k cycles).
    fn tick(k: i64) -> i64 {
        1_000_000_000 + k * 12_000_000
    }

    /// A trajectory stamped at tick k that keeps the arm at `q` (16 points).
    fn at_rest(node: &mut FeedforwardNode, now: f64, k: i64, q: JointVector) -> Option<Reply> {
        let times: Vec<f64> = (0..16).map(|i| i as f64 * T0).collect();
        node.on_trajectory(now, tick(k) as f64 * 1e-9, &times, Ok(vec![q; 16]))
    }

    #[test]
    fn a_tick_is_answered_with_its_trajectory_or_from_the_preview_at_its_deadline() {
        let (mut n, q) = node(CommandOutput::ForwardCommand);
        let deadline = n.stage().params().command_deadline;
        // Its trajectory first: the tick is answered as it comes.
        assert_eq!(at_rest(&mut n, 0.0, 0, q), None);
        let r = n.on_joint_state(0.001, tick(0), Ok(q), 0, None).unwrap();
        assert_eq!((r.stamp_ns, r.answer.source), (tick(0), Source::Fresh));
        assert_eq!(r.trajectory, None);
        assert_eq!(n.wake_at(), None);
        // No trajectory for tick 1: it waits for its deadline, then comes from the preview.
        assert_eq!(n.on_joint_state(0.012, tick(1), Ok(q), 0, None), None);
        assert_eq!(n.wake_at(), Some(0.012 + deadline));
        assert_eq!(n.poll(0.012 + deadline - 1e-4), None);
        let r = n.poll(0.012 + deadline).unwrap();
        assert_eq!((r.stamp_ns, r.answer.source), (tick(1), Source::Bridged));
        assert_eq!(n.poll(0.1), None, "a tick is answered once");
        // Tick 2's trajectory comes after the tick, before the deadline: answered on arrival.
        assert_eq!(n.on_joint_state(0.024, tick(2), Ok(q), 0, None), None);
        let r = at_rest(&mut n, 0.026, 2, q).unwrap();
        assert_eq!((r.stamp_ns, r.answer.source), (tick(2), Source::Fresh));
        // A newer tick before tick 3's answer: tick 3 is past, tick 4 is answered.
        assert_eq!(n.on_joint_state(0.036, tick(3), Ok(q), 0, None), None);
        assert_eq!(n.on_joint_state(0.037, tick(4), Ok(q), 2, None), None);
        let r = n.poll(0.037 + deadline).unwrap();
        assert_eq!(r.stamp_ns, tick(4));
        let (_, d) = n.diagnostics(0.05, Percentiles(None));
        assert_eq!((d.ticks_superseded, d.ticks_past), (1, 2));
        assert_eq!(d.counters.missed, 1);
        assert_eq!(d.counters.commands, 4);
    }

    #[test]
    fn a_joint_state_published_late_is_answered_at_once_from_the_preview() {
        let (mut n, q) = node(CommandOutput::ForwardCommand);
        let deadline = n.stage().params().command_deadline;
        at_rest(&mut n, 0.0, 0, q);
        // Robot cycles at tick stamp + 1 ms on the wall clock; it publishes 1 ms into them,
        // the node gets them 0.1 ms later.
        let wall = |k: i64, late_ns: i64| Arrival {
            source_ns: tick(k) + 1_000_000 + late_ns,
            wall_ns: tick(k) + 1_100_000 + late_ns,
        };
        n.on_joint_state(0.0, tick(0), Ok(q), 0, Some(wall(0, 0)))
            .unwrap();
        assert_eq!(
            n.on_joint_state(0.012, tick(1), Ok(q), 0, Some(wall(1, 0))),
            None
        );
        assert!((n.wake_at().unwrap() - (0.012 - 0.0001 + deadline)).abs() < 1e-9);
        n.poll(1.0).unwrap();
        // Tick 2 published 5.95 ms late: its cycle began 6.05 ms ago, past the 6 ms deadline.
        let r = n.on_joint_state(0.03, tick(2), Ok(q), 0, Some(wall(2, 5_950_000)));
        assert_eq!(r.unwrap().answer.source, Source::Bridged);
    }

    #[test]
    fn malformed_input_is_counted_and_reported_once_and_stopped_joint_states_are_an_error() {
        let (mut n, q) = node(CommandOutput::ForwardCommand);
        let (h, _) = n.diagnostics(0.0, Percentiles(None));
        assert_eq!(
            (h.level, h.message.as_str()),
            (Level::Warn, "waiting for joint states")
        );
        assert_eq!(
            n.on_joint_state(0.0, tick(0), Err("7 names for 6 joints".into()), 0, None),
            None
        );
        at_rest(&mut n, 0.0, 0, q);
        n.on_joint_state(0.001, tick(0), Ok(q), 0, None).unwrap();
        let times: Vec<f64> = (0..16).map(|i| i as f64 * T0).collect();
        let bad = n.on_trajectory(0.002, 1.012, &times, Err("point 3: NaN".into()));
        assert_eq!(bad, None);
        let (h, d) = n.diagnostics(0.01, Percentiles(None));
        assert_eq!(h.level, Level::Warn);
        assert!(
            h.message.contains("dropped a trajectory: point 3: NaN"),
            "{h:?}"
        );
        assert_eq!((d.joint_states_dropped, d.trajectories_dropped), (1, 1));
        // Reported once; then what the stage does.
        let (h, _) = n.diagnostics(0.02, Percentiles(None));
        assert_eq!((h.level, h.message.as_str()), (Level::Ok, "commanding"));
        assert!(!n.changed(0.05));
        // Joint states stop for longer than joint_state_timeout (0.1 s): reported at once.
        assert!(n.changed(0.2));
        let (h, _) = n.diagnostics(0.2, Percentiles(None));
        assert_eq!(h.level, Level::Error);
        assert!(
            h.message.contains("joint states stopped 0.2 s ago"),
            "{h:?}"
        );
        assert!(!n.changed(0.3));
    }

    #[test]
    fn a_hold_is_reported_even_when_it_ended_before_the_report() {
        let (mut n, q) = node(CommandOutput::ForwardCommand);
        at_rest(&mut n, 0.0, 0, q);
        n.on_joint_state(0.0, tick(0), Ok(q), 0, None).unwrap();
        at_rest(&mut n, 0.0, 1, q);
        n.on_joint_state(0.012, tick(1), Ok(q), 0, None).unwrap();
        n.diagnostics(0.02, Percentiles(None));
        // The node stalled for 30 ticks; a trajectory from the held position is waiting.
        at_rest(&mut n, 0.4, 31, q);
        let r = n.on_joint_state(0.4, tick(31), Ok(q), 0, None).unwrap();
        assert_eq!(r.answer.missed, 29);
        assert!(n.changed(0.4));
        let (h, _) = n.diagnostics(0.4, Percentiles(None));
        assert_eq!(h.level, Level::Error, "{h:?}");
        assert!(h.message.contains("29 cycles unanswered"), "{h:?}");
        let (h, _) = n.diagnostics(0.5, Percentiles(None));
        assert_ne!(h.level, Level::Error, "a hold is reported once: {h:?}");
    }

    #[test]
    fn a_hold_is_said_with_the_stop_that_comes_first_in_the_report() {
        let (mut n, q) = node(CommandOutput::ForwardCommand);
        let deadline = n.stage().params().command_deadline;
        let answer = |n: &mut FeedforwardNode, k: i64, now: f64| {
            n.on_joint_state(now, tick(k), Ok(q), 0, None)
                .or_else(|| n.poll(now + deadline))
                .unwrap()
                .answer
        };
        at_rest(&mut n, 0.0, 0, q);
        answer(&mut n, 0, 0.0);
        n.diagnostics(0.01, Percentiles(None));
        // The node stalled for 60 ticks, with no trajectory since: it holds; a trajectory
        // from there is taken, then none comes, and the preview runs out before the report.
        let held = answer(&mut n, 61, 0.73);
        assert_eq!((held.source, held.missed), (Source::Holding, 60));
        at_rest(&mut n, 0.74, 62, q);
        let mut now = 0.0;
        let mut source = Source::Holding;
        for k in 62..100 {
            now = 0.74 + (k - 62) as f64 * T0;
            source = answer(&mut n, k, now).source;
        }
        assert_eq!(source, Source::Stopped);
        // The stop comes first in the report, and the hold is said with it.
        let (h, d) = n.diagnostics(now, Percentiles(None));
        assert_eq!(d.counters.holds, 1);
        assert_eq!(h.level, Level::Error, "{h:?}");
        assert!(
            h.message.contains("stopped at rest; since the last report: held the robot's last command (60 cycles unanswered"),
            "the hold was swallowed: {h:?}"
        );
        answer(&mut n, 100, now + T0);
        let (h, _) = n.diagnostics(now + T0, Percentiles(None));
        assert!(h.message.ends_with("stopped at rest"), "said once: {h:?}");
    }

    #[test]
    fn with_joint_trajectory_output_the_reply_is_the_compensated_preview() {
        let (mut n, q) = node(CommandOutput::JointTrajectory);
        at_rest(&mut n, 0.0, 0, q);
        let r = n.on_joint_state(0.0, tick(0), Ok(q), 0, None).unwrap();
        let points = r.trajectory.unwrap();
        assert_eq!(
            points.len(),
            n.diagnostics(0.0, Percentiles(None)).1.n_d + 1
        );
        assert!((points[0] - r.answer.command).abs().max() < 1e-12);
    }
}
