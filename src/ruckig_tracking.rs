//! The peer a user would reach for instead of the paper's filter: Ruckig (Berscheid and Kröger,
//! "Jerk-limited Real-time Trajectory Generation with Arbitrary Target States", RSS 2021), the
//! time-optimal, jerk-limited online trajectory generator. Method `ruckig` of the trajectory
//! generator uses it in place of the impedance filter, so that the two are compared on the same
//! cell, limits and guard (`edge_servo sweep --grid paper`, `docs/measurements.md`).
//!
//! Every cycle k, per base axis and independently (no synchronisation), Ruckig plans from the
//! state committed for step k - 1 to the sensed edge point of step k, in position mode:
//!
//! - target position: the sensed path at step k, `u(0)` (relative to the reference, as the
//!   filter's input);
//! - target velocity 0. With the sensed path's velocity as the target's (its central
//!   difference) Ruckig must arrive moving at that velocity, so whenever it is behind it
//!   overshoots, and on an edge that needs more acceleration than the limit it oscillates: 50 mm
//!   mean distance on the `curve` layout against 17 mm at rest, and at an edge's step the
//!   difference claims 1.9 m/s (measured 2026-12-18, `docs/measurements.md`);
//! - the acceleration limit of the cycle's first step (the same per-axis limit the guard of
//!   every method enforces: along x what the joint budget leaves, y and z as configured);
//! - a jerk limit that reaches the configured acceleration cap (`max_acceleration`) in
//!   [`JERK_CYCLES`] cycles (8 m/s^2 in 24 ms: 333 m/s^3 on x and y with the defaults), and a
//!   speed of at most [`MAX_SPEED`] relative to the reference.
//!
//! The desired path of the horizon is the planned trajectory sampled at steps k .. k + n_i
//! (beyond its end Ruckig holds the target's velocity). Ruckig starts from the state that was
//! committed, after the guard: a state-feedback planner that continued its own plan while the
//! guard held the robot elsewhere would make the two chase each other (the filters, which are
//! not state feedback, keep their own output instead, `crate::trajectory`). Ruckig is time-optimal towards the one
//! target it is given; it sees none of the preview that the filter uses, which is the difference
//! this comparison shows.
//!
//! The crate is `ruckig`, the binding the Ruckig authors publish from the C++ reference
//! implementation (through cxx), rather than `rsruckig`, a port: a comparison should be against
//! the implementation users trust and cite. Its cost is a C++20 compiler at build time (feature
//! `ruckig`, on by default).

use nalgebra::Vector3;
use ruckig::{ControlInterface, InputParameter, Ruckig, Synchronization, Trajectory};

/// The jerk limit reaches the acceleration limit in this many cycles.
pub const JERK_CYCLES: f64 = 2.0;

/// Largest speed of the desired path relative to the reference [m/s] (not reached on the
/// layouts: it keeps Ruckig's velocity limit finite).
pub const MAX_SPEED: f64 = 2.0;

/// A committed step this close to the last trajectory [m] continues it.
const CONTINUED: f64 = 1e-9;

/// Why Ruckig planned nothing this cycle (its result code, see `ruckig::Result`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("ruckig refused the cycle's input (result code {0})")]
pub struct RuckigRefused(pub i32);

/// The state and target of one calculation, kept as plain values so that a clone can plan the
/// same trajectory again (the crate's C++ objects cannot be cloned).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Plan {
    /// The cycle whose plan this is: it starts at step `k - 1`.
    k: u64,
    state: [Vector3<f64>; 3],
    target: [Vector3<f64>; 2],
    max_acceleration: Vector3<f64>,
    max_jerk: Vector3<f64>,
}

/// Ruckig as the smoothing of the trajectory generator, relative to the reference motion.
pub struct RuckigTracker {
    cycle_time: f64,
    ruckig: Ruckig,
    input: InputParameter,
    trajectory: Trajectory,
    plan: Option<Plan>,
    /// The positions committed for the last steps, newest last: (step, position).
    committed: std::collections::VecDeque<(u64, Vector3<f64>)>,
}

// SAFETY: the tracker owns its C++ Ruckig, InputParameter and Trajectory exclusively; they are
// plain numeric data without thread affinity (no thread-locals, no shared state), so moving them
// to another thread is sound. cxx marks opaque C++ types !Send only because it cannot know.
unsafe impl Send for RuckigTracker {}

impl std::fmt::Debug for RuckigTracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RuckigTracker")
            .field("cycle_time", &self.cycle_time)
            .field("plan", &self.plan)
            .finish_non_exhaustive()
    }
}

impl Clone for RuckigTracker {
    /// The same tracker: its last trajectory is planned again from the same input, so a clone
    /// continues exactly as the original would.
    fn clone(&self) -> Self {
        let mut clone = RuckigTracker::new(self.cycle_time);
        clone.committed.clone_from(&self.committed);
        if let Some(plan) = self.plan {
            if clone.calculate(&plan).is_ok() {
                clone.plan = Some(plan);
            }
        }
        clone
    }
}

impl RuckigTracker {
    /// A tracker for control cycle `cycle_time` [s], with no trajectory yet.
    pub fn new(cycle_time: f64) -> Self {
        let mut input = InputParameter::new(3);
        input.control_interface = ControlInterface::Position;
        input.synchronization = Synchronization::None;
        input.max_velocity = vec![MAX_SPEED; 3];
        RuckigTracker {
            cycle_time,
            ruckig: Ruckig::new_direct(3, cycle_time),
            input,
            trajectory: Trajectory::new_direct(3),
            plan: None,
            committed: std::collections::VecDeque::with_capacity(4),
        }
    }

    /// The control cycle it plans for [s].
    pub fn cycle_time(&self) -> f64 {
        self.cycle_time
    }

    /// Plans cycle `k`: from the state of step k - 1 towards the sensed path, and writes the
    /// desired positions of steps k, k + 1, .. into `out` (relative to the reference).
    ///
    /// `sensed` is the filter's input, u(-1) .. u(n_i); `history` the generator's positions for
    /// steps k - 2 and k - 1. The state of step k - 1 is, in this order: that of this tracker's
    /// last trajectory if step k - 1 was committed ([`Self::commit`]) where it put it; the finite
    /// differences of the last three committed steps if they are k - 3 .. k - 1 (the guard
    /// changed the step); else `history` at rest in acceleration (the first cycle, a
    /// re-synchronisation, a switch of method). `max_jerk` per axis [m/s^3]. On a refusal `out`
    /// is unchanged.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        k: u64,
        sensed: &[Vector3<f64>],
        history: &[Vector3<f64>; 2],
        max_acceleration: Vector3<f64>,
        max_jerk: Vector3<f64>,
        out: &mut [Vector3<f64>],
    ) -> Result<(), RuckigRefused> {
        let t0 = self.cycle_time;
        let committed = |back: u64| {
            let i = self.committed.len().checked_sub(back as usize)?;
            let (step, p) = self.committed[i];
            (step + back == k).then_some(p)
        };
        let continued = self.plan.zip(committed(1)).and_then(|(plan, p1)| {
            let steps = k.checked_sub(plan.k).filter(|s| *s >= 1)?;
            let state = self.at(steps as f64 * t0);
            // Equal but for the rounding of the way through the absolute position.
            ((state[0] - p1).amax() < CONTINUED).then_some([p1, state[1], state[2]])
        });
        let differences = || {
            // The parabola through the last three committed steps, at the newest.
            let (p1, p2, p3) = (committed(1)?, committed(2)?, committed(3)?);
            let v = (3.0 * p1 - 4.0 * p2 + p3) / (2.0 * t0);
            Some([p1, v, (p1 - 2.0 * p2 + p3) / (t0 * t0)])
        };
        let state = continued.or_else(differences).unwrap_or([
            history[1],
            (history[1] - history[0]) / t0,
            Vector3::zeros(),
        ]);
        // At rest at the target: see the module's doc for why not with the path's velocity.
        let target = [sensed[1], Vector3::zeros()];
        let plan = Plan {
            k,
            state,
            target,
            max_acceleration,
            max_jerk,
        };
        let finite = plan
            .state
            .iter()
            .chain(&plan.target)
            .all(|v| v.iter().all(|x| x.is_finite()));
        let positive = max_acceleration
            .iter()
            .chain(max_jerk.iter())
            .all(|a| a.is_finite() && *a > 0.0);
        if !(finite && positive) {
            // Ruckig would refuse it too; this keeps the refusal on our side of the FFI.
            return Err(RuckigRefused(ruckig::Result::ErrorInvalidInput as i32));
        }
        self.calculate(&plan)?;
        self.plan = Some(plan);
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.at((i + 1) as f64 * t0)[0];
        }
        Ok(())
    }

    fn calculate(&mut self, plan: &Plan) -> Result<(), RuckigRefused> {
        let v = |x: &Vector3<f64>| x.as_slice().to_vec();
        self.input.current_position = v(&plan.state[0]);
        self.input.current_velocity = v(&plan.state[1]);
        self.input.current_acceleration = v(&plan.state[2]);
        self.input.target_position = v(&plan.target[0]);
        self.input.target_velocity = v(&plan.target[1]);
        self.input.target_acceleration = vec![0.0; 3];
        self.input.max_acceleration = v(&plan.max_acceleration);
        self.input.max_jerk = v(&plan.max_jerk);
        match self.ruckig.calculate(&mut self.input, &mut self.trajectory) {
            ruckig::Result::Working | ruckig::Result::Finished => Ok(()),
            other => Err(RuckigRefused(other as i32)),
        }
    }

    /// The position committed for step `k` (after the guard), relative to the reference: where
    /// the next cycle starts from.
    pub fn commit(&mut self, k: u64, position: Vector3<f64>) {
        if self.committed.len() == 3 {
            self.committed.pop_front();
        }
        self.committed.push_back((k, position));
    }

    /// Position, velocity and acceleration of the last trajectory at `time` after its start.
    fn at(&self, time: f64) -> [Vector3<f64>; 3] {
        let (p, v, a) = self.trajectory.at_time(time);
        let vec = |x: Vec<f64>| Vector3::new(x[0], x[1], x[2]);
        [vec(p), vec(v), vec(a)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step of 10 mm in x at step 0, the edge at rest before and after.
    fn step(k: u64, n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|j| {
                let step = k as i64 + j as i64 - 1;
                Vector3::new(if step >= 0 { 0.01 } else { 0.0 }, 0.0, 0.0)
            })
            .collect()
    }

    #[test]
    fn it_reaches_a_step_within_the_limits_and_a_clone_continues_the_same() {
        let t0 = 0.012;
        let limit = Vector3::new(8.0, 8.0, 4.0);
        let jerk = limit / (JERK_CYCLES * t0);
        let mut tracker = RuckigTracker::new(t0);
        let mut history = [Vector3::zeros(); 2];
        let mut committed = vec![Vector3::zeros(); 2];
        let mut out = vec![Vector3::zeros(); 26];
        let mut clone = None;
        for k in 0..60 {
            tracker
                .update(k, &step(k, 27), &history, limit, jerk, &mut out)
                .expect("planned");
            tracker.commit(k, out[0]);
            if k == 5 {
                clone = Some((tracker.clone(), history));
            }
            history = [history[1], out[0]];
            committed.push(out[0]);
        }
        let last = committed.last().unwrap();
        assert!((last.x - 0.01).abs() < 1e-9, "reached the step: {last:?}");
        for w in committed.windows(3) {
            let a = (w[2] - 2.0 * w[1] + w[0]) / (t0 * t0);
            assert!(a.x.abs() <= limit.x * (1.0 + 1e-9), "acceleration {a:?}");
        }
        // Time-optimal with a = 8 m/s^2 and j = 333 m/s^3: 10 mm take about 80 ms, 7 cycles.
        let reached = committed
            .iter()
            .position(|p| (p.x - 0.01).abs() < 1e-6)
            .unwrap()
            - 2;
        assert!((6..=10).contains(&reached), "reached at step {reached}");
        // A clone taken at cycle 5 plans cycle 6 exactly as the original did.
        let (mut clone, h) = clone.unwrap();
        let h = [h[1], committed[2 + 5]];
        clone
            .update(6, &step(6, 27), &h, limit, jerk, &mut out)
            .unwrap();
        assert_eq!(out[0], committed[2 + 6]);
    }

    #[test]
    fn non_finite_input_is_refused_and_changes_nothing() {
        let mut tracker = RuckigTracker::new(0.012);
        let mut sensed = step(0, 27);
        sensed[1].x = f64::NAN;
        let mut out = vec![Vector3::new(1.0, 2.0, 3.0); 3];
        let history = [Vector3::zeros(); 2];
        let limit = Vector3::new(8.0, 8.0, 4.0);
        let jerk = limit * 100.0;
        assert!(tracker
            .update(0, &sensed, &history, limit, jerk, &mut out)
            .is_err());
        let no_x = Vector3::new(0.0, 1.0, 1.0);
        assert!(tracker
            .update(0, &step(0, 27), &history, no_x, jerk, &mut out)
            .is_err());
        assert_eq!(out[0], Vector3::new(1.0, 2.0, 3.0));
    }
}
