//! The desired trajectory, computed anew every control cycle (the core of the
//! `impedance_trajectory` node and of `edge_servo simulate`): the sensed edge for the steps of
//! the horizon, the impedance filter relative to the reference motion, the Cartesian
//! acceleration limit (footnote 1 of the paper), and inverse kinematics of the next n_d + 1
//! tool poses.
//!
//! The edge is kept per absolute control step: each observation (one camera image) gives the
//! edge x at the reference's position for the steps it saw, and later cycles read what they need
//! from that store. A camera slower than the control cycle (20 ms fields, 12 ms cycles) is thus
//! bridged without extra logic, and when images stop or the edge is lost the trajectory goes on
//! along the path already predicted to the end of that horizon; after that the reference motion
//! is brought to rest within `stop_deceleration` and the edge offset is held.
//!
//! Only the edge-normal component (base x) is sensed. Base y and z follow the reference, offset
//! by `-s_r` (section 2.2: components the sensor does not give stay nominal). Units: m, s, rad.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::cell::CellConfig;
use crate::edge::{predict_edge_x, EdgePoint, PredictionParams};
use crate::impedance::{self, ImpedanceError, ImpedanceFilter, ImpedanceParams};
use crate::kinematics::{IkError, IkSolver, JointVector};
use crate::reference::ReferenceMotion;

/// Invalid trajectory parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// The impedance filter parameters (method, E, D, M, n_i, n_d, cycle_time) are invalid.
    #[error(transparent)]
    Filter(#[from] ImpedanceError),
    /// A trajectory parameter is not finite or outside its allowed range.
    #[error("{name} = {value} must be {expected}")]
    Range {
        /// Parameter name.
        name: &'static str,
        /// The rejected value, formatted.
        value: String,
        /// Allowed range, as text with unit.
        expected: &'static str,
    },
}

/// Parameters of `impedance_trajectory` that shape the desired path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct TrajectoryParams {
    /// method, E, D, M, n_i, n_d, cycle_time.
    #[serde(flatten)]
    pub filter: ImpedanceParams,
    /// Reference sensor value: desired offset of the tool from the edge [m], base x, y, z.
    pub s_r: [f64; 3],
    /// Cartesian acceleration limit of the desired path per base axis [m/s^2].
    pub max_acceleration: [f64; 3],
    /// Fraction of each joint's acceleration limit the desired path may use; the rest is left
    /// to the robot's own dynamics and the feedforward. Along x (the compliant axis) the limit
    /// is what this fraction of the joint limits leaves after the reference motion's own
    /// acceleration, through the Jacobian, capped by `max_acceleration`.
    pub joint_acceleration_fraction: f64,
    /// Deceleration along the reference when the edge is lost for a whole horizon [m/s^2].
    pub stop_deceleration: f64,
    /// Time at rest at the start before the reference motion begins, so the feedforward's
    /// preview can start the robot in time [s].
    #[schemars(range(min = 0.0, max = 60.0))]
    pub start_delay: f64,
    /// After a stop (the edge lost, or a re-synchronisation), resume along the reference as
    /// soon as an image shows the edge ahead again, accelerating at `stop_deceleration`.
    pub resume_on_edge: bool,
}

impl Default for TrajectoryParams {
    fn default() -> Self {
        TrajectoryParams {
            filter: ImpedanceParams::default(),
            s_r: [0.0; 3],
            max_acceleration: [8.0, 8.0, 4.0],
            joint_acceleration_fraction: 0.8,
            stop_deceleration: 2.0,
            start_delay: 0.5,
            resume_on_edge: true,
        }
    }
}

impl TrajectoryParams {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        self.filter.validate()?;
        if self.s_r.iter().any(|v| !v.is_finite() || v.abs() > 1.0) {
            return Err(TrajectoryError::Range {
                name: "s_r",
                value: format!("{:?}", self.s_r),
                expected: "three finite numbers within 1 m",
            });
        }
        if self
            .max_acceleration
            .iter()
            .any(|a| !(a.is_finite() && *a > 0.0 && *a <= 1000.0))
        {
            return Err(TrajectoryError::Range {
                name: "max_acceleration",
                value: format!("{:?}", self.max_acceleration),
                expected: "three numbers in (0, 1000] m/s^2",
            });
        }
        let f = self.joint_acceleration_fraction;
        if !(f.is_finite() && f > 0.0 && f <= 1.0) {
            return Err(TrajectoryError::Range {
                name: "joint_acceleration_fraction",
                value: f.to_string(),
                expected: "in (0, 1]",
            });
        }
        if !(self.stop_deceleration.is_finite() && self.stop_deceleration > 0.0) {
            return Err(TrajectoryError::Range {
                name: "stop_deceleration",
                value: self.stop_deceleration.to_string(),
                expected: "above 0 m/s^2",
            });
        }
        if !(self.start_delay.is_finite() && (0.0..=60.0).contains(&self.start_delay)) {
            return Err(TrajectoryError::Range {
                name: "start_delay",
                value: self.start_delay.to_string(),
                expected: "in [0, 60] s",
            });
        }
        Ok(())
    }
}

/// The state of the trajectory generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Following the edge.
    Tracking,
    /// The edge is no longer known for the whole horizon: decelerating along the reference.
    Stopping,
    /// At rest after a stop; resumes when an image shows the edge ahead again (with
    /// `resume_on_edge`), or on `reset`.
    Stopped,
    /// Accelerating back along the reference after a stop.
    Resuming,
}

/// One cycle's result.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleOutput {
    /// Desired joint angles for steps k .. k + n_d (fewer if IK failed part way).
    pub joints: Vec<JointVector>,
    /// Desired TCP positions for steps k .. k + n_i (base frame); empty when IK failed at k.
    pub positions: Vec<Vector3<f64>>,
    /// The sensed path used this cycle for steps k - 1 .. k + n_i, absolute (base frame), with
    /// whether each step was seen.
    pub sensed: Vec<(Vector3<f64>, bool)>,
    /// Per axis: the committed step's acceleration is at the limit.
    pub limited: [bool; 3],
    /// The filter's own (not acceleration-limited) position for step k.
    pub filtered: Vector3<f64>,
    /// Reference position of step k (base frame) [m].
    pub reference: Vector3<f64>,
    /// Reference time of step k, negative during the start delay [s].
    pub tau: f64,
    /// State of the generator after this cycle, as it enters step k + 1.
    pub mode: Mode,
    /// IK failed this cycle at that point of the horizon (0: the robot holds its last command).
    pub ik_error: Option<(usize, IkError)>,
}

/// Counters for diagnostics. In a report beside the node's own `cycles` and `observations`
/// (`crate::nodes::impedance_trajectory`), these two are `generator_cycles` and
/// `generator_observations`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrajectoryCounters {
    /// Cycles committed, planned or skipped.
    #[serde(rename = "generator_cycles")]
    pub cycles: u64,
    /// Images that showed the edge for at least one step.
    #[serde(rename = "generator_observations")]
    pub observations: u64,
    /// Cycles in which the committed step's acceleration was at the limit (any axis).
    pub accel_limit_hits: u64,
    /// Cycles in which the limit changed the committed step (at the limit, or anticipating it).
    pub accel_limited_cycles: u64,
    /// Steps of the horizon filled in because the camera did not see them.
    pub unseen_steps: u64,
    /// Cycles in which IK failed at some step of the horizon.
    pub ik_failures: u64,
    /// Transitions from tracking or resuming into [`Mode::Stopping`].
    pub stops: u64,
    /// Resumptions after a stop.
    pub resumes: u64,
    /// Cycles committed along the last plan without planning (their joint states came late).
    pub cycles_skipped: u64,
    /// Re-synchronisations to the robot at rest.
    pub resyncs: u64,
    /// Cycles in which method `ruckig` refused its input (the sensed path went to the guard
    /// unsmoothed instead).
    pub smoothing_refusals: u64,
}

/// The last plan: steps `k ..` of the horizon as committed by [`TrajectoryGenerator::update`].
#[derive(Debug, Clone)]
struct LastPlan {
    k: u64,
    positions: Vec<Vector3<f64>>,
    rel: Vec<Vector3<f64>>,
    joints: Vec<JointVector>,
}

/// The desired-trajectory generator.
#[derive(Debug, Clone)]
pub struct TrajectoryGenerator {
    params: TrajectoryParams,
    filter: ImpedanceFilter,
    /// Method `ruckig`: the peer, in place of the filter.
    #[cfg(feature = "ruckig")]
    ruckig: Option<crate::ruckig_tracking::RuckigTracker>,
    ik: IkSolver,
    reference: ReferenceMotion,
    /// Cycle index of the next update.
    k: u64,
    /// Reference time of step k, and its rate (1 while tracking, falling to 0 when stopping).
    tau: f64,
    rate: f64,
    mode: Mode,
    /// The filter's output for the last two steps, relative to the reference (its initial
    /// conditions), and the committed absolute positions after the acceleration limit.
    history_rel: [Vector3<f64>; 2],
    history_abs: [Vector3<f64>; 2],
    /// Last commanded joint angles (IK seed and continuity).
    q: JointVector,
    /// The robot's joint acceleration limits [rad/s^2].
    max_joint_acceleration: JointVector,
    /// Sensed edge x per absolute step, from the newest observation: (first step, values).
    store_start: u64,
    store: VecDeque<Option<f64>>,
    /// Last step the store has a seen value for.
    last_seen: Option<u64>,
    /// After a stop: the step from which the reference accelerates again.
    resume_at: Option<u64>,
    plan: Option<LastPlan>,
    /// After a re-synchronisation: the tool orientation turns from the measured one back to the
    /// reference's, so that the first plan starts at the measured joint angles.
    orientation_blend: Option<OrientationBlend>,
    counters: TrajectoryCounters,
    // Buffers reused every cycle.
    sensed_rel: Vec<Vector3<f64>>,
    out_rel: Vec<Vector3<f64>>,
}

impl TrajectoryGenerator {
    /// A generator at rest at the start of the cell's reference motion, with the robot at the
    /// start configuration.
    pub fn new(params: &TrajectoryParams, cell: &CellConfig) -> Result<Self, TrajectoryError> {
        params.validate()?;
        let (ik, reference, start) = (cell.ik.clone(), cell.reference.clone(), cell.start);
        let filter = ImpedanceFilter::new(&params.filter)?;
        // The robot is at rest at the start of the reference.
        let p0 = reference.state(0.0).position;
        let n_i = params.filter.n_i;
        Ok(TrajectoryGenerator {
            tau: -params.start_delay,
            rate: 1.0,
            mode: Mode::Tracking,
            history_rel: [Vector3::zeros(); 2],
            history_abs: [p0; 2],
            q: start,
            k: 0,
            store_start: 0,
            store: VecDeque::new(),
            last_seen: None,
            resume_at: None,
            plan: None,
            orientation_blend: None,
            counters: TrajectoryCounters::default(),
            sensed_rel: vec![Vector3::zeros(); n_i + 2],
            out_rel: vec![Vector3::zeros(); params.filter.n_i + 1],
            params: params.clone(),
            filter,
            #[cfg(feature = "ruckig")]
            ruckig: ruckig_for(&params.filter, None),
            ik,
            reference,
            max_joint_acceleration: cell.limits.max_acceleration,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &TrajectoryParams {
        &self.params
    }

    /// The reference motion.
    pub fn reference(&self) -> &ReferenceMotion {
        &self.reference
    }

    /// Counters so far.
    pub fn counters(&self) -> &TrajectoryCounters {
        &self.counters
    }

    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Index of the next cycle.
    pub fn cycle(&self) -> u64 {
        self.k
    }

    /// Replaces the parameters (a live parameter change). The filter is recomputed only when its
    /// own parameters changed; the state carries over.
    pub fn set_params(&mut self, params: &TrajectoryParams) -> Result<(), TrajectoryError> {
        params.validate()?;
        if params.filter != self.params.filter {
            self.filter = ImpedanceFilter::new(&params.filter)?;
            #[cfg(feature = "ruckig")]
            {
                self.ruckig = ruckig_for(&params.filter, self.ruckig.take());
            }
            self.sensed_rel
                .resize(params.filter.n_i + 2, Vector3::zeros());
            self.out_rel.resize(params.filter.n_i + 1, Vector3::zeros());
        }
        self.params = params.clone();
        Ok(())
    }

    /// After a stop, tracking resumes from the current pose with the next observation.
    pub fn reset(&mut self) {
        if self.mode != Mode::Tracking {
            self.mode = Mode::Tracking;
            self.rate = 1.0;
            self.resume_at = None;
        }
    }

    /// The mode and rate of the reference on entering step `l` from `(mode, rate)` with the
    /// reference at `tau`: one schedule for the plan's horizon ([`Self::tau_at`]) and for the
    /// cycles themselves ([`Self::advance_reference`]), so that a stop or a resumption is in
    /// the horizon before it happens (the command stage's preview sees it coming, and eq. (1)
    /// does not jump when it starts). The reference decelerates by `rate_drop` per cycle from
    /// the first step the camera has not seen, and accelerates again from `resume_at` on.
    fn schedule(&self, mode: Mode, rate: f64, tau: f64, l: u64) -> (Mode, f64) {
        let drop = self.rate_drop();
        let unseen = self.last_seen.is_none_or(|s| l > s);
        let resume = self.resume_at.is_some_and(|a| l > a);
        let up = |rate: f64| {
            let r = (rate + drop).min(1.0);
            (
                if r >= 1.0 {
                    Mode::Tracking
                } else {
                    Mode::Resuming
                },
                r,
            )
        };
        let down = |rate: f64| {
            let r = (rate - drop).max(0.0);
            (
                if r <= 0.0 {
                    Mode::Stopped
                } else {
                    Mode::Stopping
                },
                r,
            )
        };
        match mode {
            Mode::Tracking if unseen && tau >= 0.0 => down(1.0),
            Mode::Tracking => (Mode::Tracking, 1.0),
            Mode::Resuming if unseen => down(rate),
            Mode::Resuming => up(rate),
            Mode::Stopping | Mode::Stopped if resume && !unseen => up(rate),
            Mode::Stopping => down(rate),
            Mode::Stopped => (Mode::Stopped, 0.0),
        }
    }

    /// Reference time of step `k + i` as the generator plans it now.
    fn tau_at(&self, i: i64) -> f64 {
        let t0 = self.params.filter.cycle_time;
        if i < 0 {
            return self.tau + i as f64 * self.rate * t0;
        }
        let (mut mode, mut rate, mut tau) = (self.mode, self.rate, self.tau);
        for m in 1..=i as u64 {
            (mode, rate) = self.schedule(mode, rate, tau, self.k + m);
            tau += rate * t0;
        }
        tau
    }

    /// Advances the reference by one cycle (into step k + 1).
    fn advance_reference(&mut self) {
        let t0 = self.params.filter.cycle_time;
        let (mode, rate) = self.schedule(self.mode, self.rate, self.tau, self.k + 1);
        if mode == Mode::Stopping && matches!(self.mode, Mode::Tracking | Mode::Resuming) {
            self.counters.stops += 1;
        }
        if matches!(mode, Mode::Tracking | Mode::Resuming) {
            self.resume_at = None;
        }
        (self.mode, self.rate) = (mode, rate);
        self.tau += rate * t0;
    }

    /// The position the last plan committed for the next cycle, if it reaches that far.
    pub fn planned_position(&self) -> Option<Vector3<f64>> {
        let plan = self.plan.as_ref()?;
        let j = self.k.checked_sub(plan.k)? as usize;
        plan.joints.get(j)?;
        plan.positions.get(j).copied()
    }

    /// Commits the next cycle as the last plan has it, without planning: for a cycle whose joint
    /// state came too late (the command stage bridged it from that plan's preview, so this
    /// keeps the generator where the robot was commanded). False, and nothing changes, when the
    /// cycle lies beyond the plan's joint angles (the command stage's preview ran out: it stopped
    /// the arm, and the generator must re-synchronise, [`Self::resync_at_rest`]).
    pub fn skip(&mut self) -> bool {
        let Some(plan) = &self.plan else {
            return false;
        };
        let Some(j) = self.k.checked_sub(plan.k).map(|j| j as usize) else {
            return false;
        };
        let (Some(q), Some(p), Some(r)) = (
            plan.joints.get(j).copied(),
            plan.positions.get(j).copied(),
            plan.rel.get(j).copied(),
        ) else {
            return false;
        };
        self.history_rel = [self.history_rel[1], r];
        self.history_abs = [self.history_abs[1], p];
        self.q = q;
        self.advance_reference();
        self.k += 1;
        self.counters.cycles += 1;
        self.counters.cycles_skipped += 1;
        true
    }

    /// The tool centre point of the joint angles `q` (base frame) [m].
    pub fn tool_position(&self, q: &JointVector) -> Vector3<f64> {
        self.ik.fk(q).translation.vector
    }

    /// A cycle in which the generator plans nothing (it waits for the robot to come to rest).
    pub fn idle(&mut self) {
        self.k += 1;
    }

    /// Starts over from the robot at rest at `q` (measured joint angles), after it stopped off
    /// the plan (the command stage ran out of preview, held after its own stall, or the robot
    /// was stopped): the reference time becomes that of the nearest point of the current pass,
    /// the edge offset where the tool is, the mode [`Mode::Stopped`] (tracking resumes with the
    /// next image that shows the edge ahead), and what was seen is forgotten (it was sampled
    /// along the old schedule). The tool orientation starts from the measured one and turns
    /// back to the reference's ([`OrientationBlend`]): the first plan starts at `q` itself, which
    /// the command stage takes. (A held command carries eq. (1)'s lead, which differs per
    /// joint, so an arm that rests there is off the reference orientation: 0.04 to 0.07 rad in
    /// a5 and a6 after a 400 ms stall at the paper's speed, beyond the stage's
    /// `rejoin_tolerance`.)
    pub fn resync_at_rest(&mut self, q: &JointVector) {
        let p = self.ik.fk(q).translation.vector;
        if self.tau >= 0.0 {
            self.tau = self.reference.time_nearest(&p, self.tau);
        }
        let r = self.reference.state(self.tau.max(0.0)).position;
        self.history_rel = [p - r; 2];
        self.history_abs = [p; 2];
        self.q = *q;
        self.rate = 0.0;
        self.mode = Mode::Stopped;
        self.store.clear();
        self.last_seen = None;
        self.resume_at = None;
        self.plan = None;
        let t0 = self.params.filter.cycle_time;
        let measured = self.ik.fk(q).rotation;
        self.orientation_blend =
            OrientationBlend::new(measured, self.reference.orientation(), self.k, t0);
        self.counters.resyncs += 1;
    }

    fn rate_drop(&self) -> f64 {
        let t0 = self.params.filter.cycle_time;
        (self.params.stop_deceleration * t0 / self.reference_speed()).min(1.0)
    }

    fn reference_speed(&self) -> f64 {
        // Cruise speed of the reference (half-way through a pass).
        self.reference
            .state(self.reference.pass_duration() / 2.0)
            .velocity
            .norm()
            .max(1e-6)
    }

    /// Reference y (and position) of the steps an observation made now should be sampled at:
    /// steps k - 1 .. k + n_i + `extra`. Returns the first step index and the positions.
    pub fn sample_steps(&self, extra: usize) -> (u64, Vec<Vector3<f64>>) {
        let n = self.params.filter.n_i + 2 + extra;
        let first = self.k.saturating_sub(1);
        let positions = (0..n)
            .map(|j| {
                let i = first as i64 + j as i64 - self.k as i64;
                self.reference.state(self.tau_at(i).max(0.0)).position
            })
            .collect();
        (first, positions)
    }

    /// Steps to sample beyond the horizon for observations `interval` [s] apart (clamped to one
    /// cycle .. 0.2 s): those until the next observation, plus two.
    pub fn extra_steps(&self, interval: f64) -> usize {
        let t0 = self.params.filter.cycle_time;
        ((interval.clamp(t0, 0.2) / t0).ceil() as usize) + 2
    }

    /// Takes the edge as an ideal camera sees it: `edge(y)` is the edge x at y (None where it is
    /// not seen), sampled at the steps k - 1 .. k + n_i + `extra` ([`Self::sample_steps`]),
    /// then [`Self::observe`]. For the tuning search and the tests, where the edge is known.
    pub fn observe_edge(&mut self, edge: impl Fn(f64) -> Option<f64>, extra: usize) {
        let (first, positions) = self.sample_steps(extra);
        let xs: Vec<Option<f64>> = positions.iter().map(|p| edge(p.y)).collect();
        self.observe(first, &xs);
    }

    /// Takes the edge points of one image (base frame, any order, non-finite ones dropped) for
    /// the steps k - 1 .. k + n_i + `extra` (`extra` covers the cycles until the next image):
    /// the edge x at the reference's y of each step (section 2.3, [`predict_edge_x`]), then
    /// [`Self::observe`]. After a stop, with `resume_on_edge`, an image that shows the edge over
    /// the whole horizon ahead resumes the motion: it is sampled along the reference
    /// accelerating again. `xs` is a buffer for the prediction.
    pub fn observe_points(
        &mut self,
        points: &mut Vec<EdgePoint>,
        prediction: &PredictionParams,
        extra: usize,
        xs: &mut Vec<Option<f64>>,
    ) {
        // Points must be finite and ordered by y for the prediction.
        points.retain(|p| p.point.coords.iter().all(|v| v.is_finite()));
        points.sort_by(|a, b| a.point.y.total_cmp(&b.point.y));
        // A resumption starts n_d cycles from now, so the command stage's preview sees it
        // coming; the image is sampled along that schedule.
        let resume = self.params.resume_on_edge
            && matches!(self.mode, Mode::Stopping | Mode::Stopped)
            && self.resume_at.is_none();
        let last_seen = self.last_seen;
        if resume {
            self.resume_at = Some(self.k + self.params.filter.n_d as u64);
            // The schedule resumes only where the camera saw: count this image as seen ahead
            // while sampling it.
            self.last_seen = Some(u64::MAX);
        }
        let (first, positions) = self.sample_steps(extra);
        let ys: Vec<f64> = positions.iter().map(|p| p.y).collect();
        predict_edge_x(points, &ys, prediction, xs);
        if resume {
            self.last_seen = last_seen;
            let horizon = self.k + self.params.filter.n_i as u64;
            let sees_ahead = xs
                .iter()
                .rposition(Option::is_some)
                .is_some_and(|last| first + last as u64 >= horizon);
            if !sees_ahead {
                self.resume_at = None;
                return;
            }
            self.counters.resumes += 1;
        }
        self.observe(first, xs);
    }

    /// Takes the edge seen in one image: `edge_x[j]` is the edge x at the reference position of
    /// step `first + j` (as [`Self::sample_steps`] gave them), `None` where the image did not
    /// show it. An observation that saw nothing changes nothing.
    pub fn observe(&mut self, first: u64, edge_x: &[Option<f64>]) {
        let Some(last) = edge_x.iter().rposition(Option::is_some) else {
            return;
        };
        self.counters.observations += 1;
        self.store_start = first;
        self.store.clear();
        self.store.extend(edge_x.iter().copied());
        self.last_seen = Some(first + last as u64);
    }

    /// Cartesian acceleration limits for steps k .. k + count: along x what the joints' budget
    /// leaves after the reference's own acceleration (Jacobian at the current configuration),
    /// capped by `max_acceleration`; y and z as given.
    fn acceleration_limits(&self, count: usize) -> Vec<Vector3<f64>> {
        let cap = Vector3::from(self.params.max_acceleration);
        let jac = self.ik.model().jacobian(self.ik.target_frame(), &self.q);
        let Some(inv) = jac.try_inverse() else {
            return vec![cap; count];
        };
        let per_x = inv.column(0).into_owned();
        let budget = self.max_joint_acceleration * self.params.joint_acceleration_fraction;
        (0..count)
            .map(|i| {
                let tau = self.tau_at(i as i64).max(0.0);
                let a_ref = self.reference.state(tau).acceleration;
                let reference = inv.fixed_columns::<3>(0) * a_ref;
                let mut limit_x = cap.x;
                for j in 0..6 {
                    if per_x[j].abs() > 1e-9 {
                        let left = (budget[j] - reference[j].abs()).max(0.0);
                        limit_x = limit_x.min(left / per_x[j].abs());
                    }
                }
                Vector3::new(limit_x.max(0.05), cap.y, cap.z)
            })
            .collect()
    }

    /// Method `ruckig`: plans this cycle's `out_rel` with Ruckig towards the sensed path within
    /// `limit` (the first step's acceleration limits). False when the method is another, or
    /// Ruckig refused (counted; the caller's filter then passes the sensed path on).
    fn smooth_with_ruckig(&mut self, k: u64, limit: Vector3<f64>) -> bool {
        #[cfg(feature = "ruckig")]
        if let Some(r) = &mut self.ruckig {
            let t0 = self.params.filter.cycle_time;
            let jerk = Vector3::from(self.params.max_acceleration)
                / (crate::ruckig_tracking::JERK_CYCLES * t0);
            let planned = r.update(
                k,
                &self.sensed_rel,
                &self.history_rel,
                limit,
                jerk,
                &mut self.out_rel,
            );
            self.counters.smoothing_refusals += u64::from(planned.is_err());
            return planned.is_ok();
        }
        let _ = (k, limit);
        false
    }

    /// The stored edge x for step `l`, if it was seen.
    fn stored(&self, l: u64) -> Option<f64> {
        l.checked_sub(self.store_start)
            .and_then(|j| self.store.get(j as usize).copied().flatten())
    }

    /// One control cycle.
    pub fn update(&mut self) -> CycleOutput {
        let (n_i, n_d, t0) = (
            self.params.filter.n_i,
            self.params.filter.n_d,
            self.params.filter.cycle_time,
        );
        let s_r = Vector3::from(self.params.s_r);
        let k = self.k;

        // Sensed edge for steps k - 1 .. k + n_i: what the camera saw, the last seen edge held
        // beyond it (also while stopping and stopped).
        let mut raw: Vec<Option<f64>> = (0..n_i + 2)
            .map(|j| (k + j as u64).checked_sub(1).and_then(|l| self.stored(l)))
            .collect();
        let seen: Vec<bool> = raw.iter().map(Option::is_some).collect();
        self.counters.unseen_steps += seen.iter().filter(|s| !**s).count() as u64;
        // Steps the camera did not see: linear between seen neighbours, held beyond the last
        // seen one and before the first; nothing seen holds the last desired offset.
        fill_gaps(&mut raw, self.history_abs[1].x + s_r.x);
        let mut sensed = Vec::with_capacity(n_i + 2);
        for (j, edge) in raw.iter().enumerate() {
            let r = self
                .reference
                .state(self.tau_at(j as i64 - 1).max(0.0))
                .position;
            let edge = edge.unwrap_or(r.x + s_r.x);
            self.sensed_rel[j] = Vector3::new(edge - s_r.x - r.x, -s_r.y, -s_r.z);
            sensed.push((r + self.sensed_rel[j], seen[j]));
        }

        let limits = self.acceleration_limits(n_i + 1);
        if !self.smooth_with_ruckig(k, limits[0]) {
            self.filter
                .update(&self.sensed_rel, &self.history_rel, &mut self.out_rel);
        }
        let ruckig = self.params.filter.method == impedance::Method::Ruckig;
        // The whole horizon goes through the acceleration limit, so it can anticipate.
        let mut positions: Vec<Vector3<f64>> = (0..=n_i)
            .map(|i| {
                self.reference
                    .state(self.tau_at(i as i64).max(0.0))
                    .position
                    + self.out_rel[i]
            })
            .collect();
        let changed = impedance::limit_acceleration(&self.history_abs, &mut positions, &limits, t0);
        if changed.iter().any(|c| *c) {
            self.counters.accel_limited_cycles += 1;
        }
        // At the limit: the committed step's acceleration is the limit itself (reached by the
        // guard, or by Ruckig, which runs at its limits by design).
        let a0 = (positions[0] - 2.0 * self.history_abs[1] + self.history_abs[0]) / (t0 * t0);
        let at_limit: [bool; 3] =
            std::array::from_fn(|i| (changed[i] || ruckig) && a0[i].abs() >= 0.999 * limits[0][i]);
        if at_limit.iter().any(|l| *l) {
            self.counters.accel_limit_hits += 1;
        }

        // IK along the horizon from the last command.
        let reference_orientation = self.reference.orientation();
        if self.orientation_blend.is_some_and(|b| b.done(k)) {
            self.orientation_blend = None;
        }
        let mut joints = Vec::with_capacity(n_d + 1);
        let mut q = self.q;
        let mut ik_error = None;
        for (i, pos) in positions.iter().take(n_d + 1).enumerate() {
            let orientation = self
                .orientation_blend
                .map_or(reference_orientation, |b| b.at(k + i as u64));
            let pose = Isometry3::from_parts(Translation3::from(*pos), orientation);
            match self.ik.solve(&pose, &q, t0) {
                Ok(next) => {
                    q = next;
                    joints.push(q);
                }
                Err(e) => {
                    ik_error = Some((i, e));
                    self.counters.ik_failures += 1;
                    break;
                }
            }
        }
        if joints.is_empty() {
            positions.clear();
        }
        #[cfg(feature = "ruckig")]
        if let Some(p) = positions.first() {
            let reference = self.reference.state(self.tau_at(0).max(0.0)).position;
            if let Some(r) = &mut self.ruckig {
                r.commit(k, p - reference);
            }
        }

        // The filter's own output is its initial condition next cycle (section 3.3). The
        // acceleration limit and IK act on a copy: fed back, a limited step would make the
        // filter replan from it, and the two would chase each other.
        let r0 = self.reference.state(self.tau.max(0.0)).position;
        let tau0 = self.tau;
        self.history_rel = [self.history_rel[1], self.out_rel[0]];
        if let Some(q0) = joints.first() {
            self.q = *q0;
            self.history_abs = [self.history_abs[1], positions[0]];
        } else {
            // IK failed at step k: hold the last pose.
            self.history_abs = [self.history_abs[1], self.history_abs[1]];
        }

        self.plan = (!joints.is_empty()).then(|| LastPlan {
            k,
            positions: positions.clone(),
            rel: self.out_rel.clone(),
            joints: joints.clone(),
        });
        self.advance_reference();
        self.k += 1;
        self.counters.cycles += 1;
        CycleOutput {
            joints,
            positions,
            sensed,
            limited: at_limit,
            filtered: r0 + self.history_rel[1],
            reference: r0,
            tau: tau0,
            mode: self.mode,
            ik_error,
        }
    }
}

/// The Ruckig tracker for `filter`: `current` kept while the method stays `ruckig` at the same
/// cycle time, a new one when it becomes `ruckig`, none otherwise.
#[cfg(feature = "ruckig")]
fn ruckig_for(
    filter: &ImpedanceParams,
    current: Option<crate::ruckig_tracking::RuckigTracker>,
) -> Option<crate::ruckig_tracking::RuckigTracker> {
    use crate::ruckig_tracking::RuckigTracker;
    (filter.method == impedance::Method::Ruckig).then(|| {
        current
            .filter(|r| r.cycle_time() == filter.cycle_time)
            .unwrap_or_else(|| RuckigTracker::new(filter.cycle_time))
    })
}

/// The tool orientation from `from` (measured at a re-synchronisation, step `start`) to `to`
/// (the reference's) along the quintic smoothstep over whole cycles: zero angular velocity and
/// acceleration at both ends, the peak angular acceleration at most
/// [`OrientationBlend::ACCELERATION`], never shorter than [`OrientationBlend::MIN_DURATION`].
#[derive(Debug, Clone, Copy)]
pub struct OrientationBlend {
    from: UnitQuaternion<f64>,
    to: UnitQuaternion<f64>,
    start: u64,
    steps: u64,
}

impl OrientationBlend {
    /// Peak angular acceleration of the turn [rad/s^2]: a few percent of the wrist joints'
    /// limits (133 to 268 rad/s^2 on the KR6), so the turn needs no more than the arm at rest
    /// can give at once, whichever joints make it.
    pub const ACCELERATION: f64 = 5.0;
    /// Shortest turn [s].
    pub const MIN_DURATION: f64 = 0.1;
    /// Peak of the smoothstep's second derivative over a unit turn in unit time: 10 / sqrt(3).
    const PEAK: f64 = 5.773_502_691_896_258;

    /// The turn from `from` to `to` beginning at step `start` (cycle time `t0` [s]); None when
    /// they are the same orientation.
    pub fn new(
        from: UnitQuaternion<f64>,
        to: UnitQuaternion<f64>,
        start: u64,
        t0: f64,
    ) -> Option<Self> {
        let angle = from.angle_to(&to);
        if angle.is_nan() || angle <= 1e-9 {
            return None;
        }
        let duration = (Self::PEAK * angle / Self::ACCELERATION)
            .sqrt()
            .max(Self::MIN_DURATION);
        Some(OrientationBlend {
            from,
            to,
            start,
            steps: (duration / t0).ceil() as u64,
        })
    }

    /// The orientation at step `k`.
    pub fn at(&self, k: u64) -> UnitQuaternion<f64> {
        let u = (k.saturating_sub(self.start) as f64 / self.steps as f64).min(1.0);
        let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        self.from.slerp(&self.to, s)
    }

    /// Whether the turn is over by step `k`.
    pub fn done(&self, k: u64) -> bool {
        k >= self.start + self.steps
    }
}

/// Replaces `None`s: linear between seen neighbours, the nearest seen value at either end, and
/// `fallback` when nothing was seen.
fn fill_gaps(values: &mut [Option<f64>], fallback: f64) {
    let seen: Vec<usize> = (0..values.len()).filter(|&j| values[j].is_some()).collect();
    let (Some(&first), Some(&last)) = (seen.first(), seen.last()) else {
        values.iter_mut().for_each(|v| *v = Some(fallback));
        return;
    };
    let (vf, vl) = (values[first].unwrap(), values[last].unwrap());
    for v in values[..first].iter_mut() {
        *v = Some(vf);
    }
    for v in values[last + 1..].iter_mut() {
        *v = Some(vl);
    }
    for pair in seen.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let (va, vb) = (values[a].unwrap(), values[b].unwrap());
        for (j, v) in values.iter_mut().enumerate().take(b).skip(a + 1) {
            let f = (j - a) as f64 / (b - a) as f64;
            *v = Some(va + f * (vb - va));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::{source_share_dir, CellConfig};
    use crate::impedance::Method;

    fn generator(method: Method) -> (TrajectoryGenerator, CellConfig) {
        let cell = CellConfig::from_share_dir(source_share_dir()).unwrap();
        let mut p = TrajectoryParams::default();
        p.filter.method = method;
        let g = TrajectoryGenerator::new(&p, &cell).unwrap();
        (g, cell)
    }

    /// Feeds an observation of `edge(y)` (None where unseen) every cycle, for `cycles` cycles.
    fn run(
        g: &mut TrajectoryGenerator,
        edge: impl Fn(f64) -> Option<f64>,
        cycles: usize,
        observe_until: usize,
    ) -> Vec<CycleOutput> {
        (0..cycles)
            .map(|c| {
                if c < observe_until {
                    g.observe_edge(&edge, 10);
                }
                g.update()
            })
            .collect()
    }

    #[test]
    fn follows_an_edge_parallel_to_the_reference() {
        let mut methods = vec![Method::Explicit, Method::Impedance, Method::Modified];
        if cfg!(feature = "ruckig") {
            methods.push(Method::Ruckig);
        }
        for method in methods {
            let (mut g, cell) = generator(method);
            let x_edge = cell.reference.state(0.0).position.x + 0.01;
            let out = run(&mut g, |_| Some(x_edge), 300, 300);
            let last = out.last().unwrap();
            assert!(
                (last.positions[0].x - x_edge).abs() < 1e-6,
                "{method}: {:?}",
                last.positions[0]
            );
            assert!(out
                .iter()
                .all(|o| o.ik_error.is_none() && o.joints.len() == 16));
            // The approach from the reference to the edge respects the acceleration limit.
            let xs: Vec<f64> = out.iter().map(|o| o.positions[0].x).collect();
            for w in xs.windows(3) {
                let a = (w[2] - 2.0 * w[1] + w[0]) / (0.012 * 0.012);
                assert!(a.abs() <= 4.0 + 1e-6, "{method}: {a}");
            }
            assert_eq!(g.counters().stops, 0);
        }
    }

    #[test]
    fn a_lost_edge_is_followed_to_the_end_of_the_horizon_then_the_tool_stops() {
        let (mut g, cell) = generator(Method::Modified);
        let x_edge = cell.reference.state(0.0).position.x;
        // Observations stop at cycle 55, at full speed mid-pass (after the 0.5 s start delay).
        let out = run(&mut g, |_| Some(x_edge), 400, 55);
        let stop_at = out.iter().position(|o| o.mode != Mode::Tracking).unwrap();
        // The last image saw n_i + 10 steps beyond its cycle, minus the one behind.
        assert!(stop_at > 55 + 25, "stopped at {stop_at}");
        assert_eq!(out.last().unwrap().mode, Mode::Stopped);
        // Deceleration along the reference stays within the limit, and the tool comes to rest.
        let ys: Vec<f64> = out.iter().map(|o| o.positions[0].y).collect();
        for w in ys[stop_at..].windows(3) {
            let a = (w[2] - 2.0 * w[1] + w[0]) / (0.012 * 0.012);
            assert!(a.abs() <= 2.0 * 1.01 + 1e-9, "{a}");
        }
        let n = ys.len();
        assert!((ys[n - 1] - ys[n - 2]).abs() < 1e-12);
        assert_eq!(g.counters().stops, 1);
        // Reset and new observations resume tracking.
        g.reset();
        let out = run(&mut g, |_| Some(x_edge), 50, 50);
        assert!(out.iter().all(|o| o.mode == Mode::Tracking));
    }

    #[test]
    fn a_resync_off_the_reference_orientation_starts_at_the_measured_angles() {
        // The arm rests where a held command left it: the wrist off the reference orientation
        // by what eq. (1)'s lead gives (0.04 to 0.07 rad seen in a5 and a6).
        let (mut g, cell) = generator(Method::Modified);
        let x_edge = cell.reference.state(0.0).position.x;
        let out = run(&mut g, |_| Some(x_edge), 100, 100);
        let q = out.last().unwrap().joints[0] + JointVector::new(0.0, 0.0, 0.0, 0.0, 0.05, -0.06);
        g.resync_at_rest(&q);
        let out = run(&mut g, |_| Some(x_edge), 120, 120);
        // The first plan starts with the measured orientation, at the angles the command
        // stage takes (within its rejoin_tolerance of 0.02 rad; the tool's position moves by
        // the plan's first step, 2 mm here).
        let first = out[0].joints[0];
        assert!((first - q).abs().max() < 0.005, "{first:?} against {q:?}");
        let measured = cell.ik.fk(&q).rotation;
        let start = cell.ik.fk(&first).rotation.angle_to(&measured);
        assert!(start < 1e-6, "{start}");
        // Then the orientation turns back to the reference's, monotonically and smoothly: its
        // angular acceleration within OrientationBlend::ACCELERATION.
        let reference = cell.reference.orientation();
        let angles: Vec<f64> = out
            .iter()
            .map(|o| cell.ik.fk(&o.joints[0]).rotation.angle_to(&reference))
            .collect();
        assert!(angles[0] > 0.05, "{}", angles[0]);
        assert!(angles.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{angles:?}");
        assert!(*angles.last().unwrap() < 1e-6, "{angles:?}");
        let t0 = 0.012;
        let peak = angles
            .windows(3)
            .map(|w| ((w[2] - 2.0 * w[1] + w[0]) / (t0 * t0)).abs())
            .fold(0.0, f64::max);
        assert!(peak <= OrientationBlend::ACCELERATION * 1.05, "{peak}");
        assert!(peak > 0.5 * OrientationBlend::ACCELERATION, "{peak}");
    }

    #[test]
    fn unseen_steps_are_filled_and_counted() {
        let (mut g, cell) = generator(Method::Modified);
        let x_edge = cell.reference.state(0.0).position.x + 0.005;
        // A missing stretch of 2 cm of edge around y = -0.3.
        let out = run(
            &mut g,
            |y| (!(-0.31..-0.29).contains(&y)).then_some(x_edge),
            200,
            200,
        );
        assert!(g.counters().unseen_steps > 0);
        let worst = out[100..]
            .iter()
            .map(|o| (o.positions[0].x - x_edge).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "{worst}");
    }

    #[test]
    #[cfg(feature = "ruckig")]
    fn ruckig_is_switched_on_and_off_live_within_the_limits() {
        let (mut g, cell) = generator(Method::Modified);
        let x_edge = cell.reference.state(0.0).position.x + 0.01;
        run(&mut g, |_| Some(x_edge), 40, 40);
        let mut p = g.params().clone();
        p.filter.method = Method::Ruckig;
        g.set_params(&p).unwrap();
        let out = run(&mut g, |_| Some(x_edge), 200, 200);
        let last = out.last().unwrap();
        assert!((last.positions[0].x - x_edge).abs() < 1e-6, "{last:?}");
        assert_eq!(g.counters().smoothing_refusals, 0);
        // The switch continued from the committed path: no step beyond the limit.
        let xs: Vec<f64> = out.iter().map(|o| o.positions[0].x).collect();
        for w in xs.windows(3) {
            let a = (w[2] - 2.0 * w[1] + w[0]) / 0.012f64.powi(2);
            assert!(a.abs() <= g.params().max_acceleration[0] + 1e-6, "{a}");
        }
        p.filter.method = Method::Explicit;
        g.set_params(&p).unwrap();
        assert!(g.ruckig.is_none());
    }

    #[test]
    fn parameters_change_live_and_bad_ones_are_refused() {
        let (mut g, _) = generator(Method::Modified);
        let mut p = g.params().clone();
        p.filter.d = [-1.0, 0.0, 0.0];
        assert!(g.set_params(&p).unwrap_err().to_string().contains("D[0]"));
        p.filter.d = [0.2, 0.0, 0.0];
        p.filter.m = [0.01, 0.0, 0.0];
        g.set_params(&p).unwrap();
        assert_eq!(g.params().filter.d[0], 0.2);
        p.max_acceleration = [0.0; 3];
        assert!(g.set_params(&p).is_err());
        assert_eq!(g.params().filter.d[0], 0.2);
    }
}
