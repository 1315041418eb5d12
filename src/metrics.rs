//! Metrics of a closed-loop run, from its per-cycle trace: distances of the desired and the
//! actual tool path to the true edge, tracking error, peak accelerations, acceleration-limit
//! hits and the lag of the desired path behind the edge. Written as `metrics.json` by
//! `edge_servo simulate` and printed by `edge_servo launch`.
//!
//! The distance to the edge is the paper's `o x_d`: the offset along base x (the edge normal
//! the camera controls) between the tool and the true edge at the tool's y. Units: m, s, rad.

use serde::{Deserialize, Serialize};

use crate::kinematics::{JointVector, N_JOINTS};

/// One control cycle of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleSample {
    /// Time of the cycle [s].
    pub t: f64,
    /// Whether the reference motion is under way (not in the start delay or stopped).
    pub moving: bool,
    /// Reference TCP position of this cycle (base frame).
    pub reference: [f64; 3],
    /// Desired TCP position committed this cycle (base frame).
    pub desired: [f64; 3],
    /// Actual TCP position (from the robot's joint angles at this cycle).
    pub actual: [f64; 3],
    /// True edge x at the desired tool's y (None off the layout).
    pub edge_at_desired: Option<f64>,
    /// True edge x at the actual tool's y (None off the layout).
    pub edge_at_actual: Option<f64>,
    /// True edge x at the reference's y of this cycle (for the lag).
    pub edge_at_reference: Option<f64>,
    /// Joint position command sent this cycle.
    pub command: JointVector,
    /// The committed step hit the Cartesian acceleration limit.
    pub limited: bool,
}

/// The metrics of DESIGN.md (plus a few more).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Filter method of the run (`explicit`, `impedance`, `modified`); a label only.
    pub method: String,
    /// Damping D of the edge-normal axis (base x) [s].
    #[serde(rename = "D")]
    pub d: f64,
    /// Inertia M of the edge-normal axis (base x) [s^2].
    #[serde(rename = "M")]
    pub m: f64,
    /// Name of the layout (in a simulation its file name without the extension); a label only.
    pub layout: String,
    /// Mean distance along x of the desired tool path from the true edge [m].
    pub mean_edge_distance_desired_m: f64,
    /// Mean distance along x of the actual tool path from the true edge [m].
    pub mean_edge_distance_actual_m: f64,
    /// Largest distance along x of the desired tool path from the true edge [m].
    pub max_edge_distance_desired_m: f64,
    /// Largest distance along x of the actual tool path from the true edge [m].
    pub max_edge_distance_actual_m: f64,
    /// Mean distance between the actual and the desired TCP position [m].
    pub mean_tracking_error_m: f64,
    /// Largest distance between the actual and the desired TCP position [m].
    pub max_tracking_error_m: f64,
    /// Peak norm of the desired TCP acceleration over the whole trace [m/s^2].
    pub peak_cartesian_accel_desired_mps2: f64,
    /// Peak absolute x component of the desired TCP acceleration over the whole trace [m/s^2].
    pub peak_cartesian_accel_desired_x_mps2: f64,
    /// Peak second difference of the joint position commands over T0^2, per joint: of the
    /// commands the command stage sent, one per tick in order (from the robot's rest before
    /// the first).
    pub peak_joint_accel_command_radps2: [f64; N_JOINTS],
    /// The same of the commands as the robot took them, cycle by cycle: a cycle whose answer
    /// came too late repeats the last command (the robot holds it), a velocity step the stage
    /// did not send.
    #[serde(default)]
    pub peak_joint_accel_taken_radps2: [f64; N_JOINTS],
    /// Cycles in which the desired path was held to the acceleration limit.
    pub accel_limit_hits: u64,
    /// Delay of the desired path behind the edge (positive: behind).
    pub lag_s: f64,
    /// Cycles used for the distances (moving, after the settling time, on the layout).
    pub evaluated_cycles: usize,
    /// Simulated time of the run [s].
    pub sim_duration_s: f64,
    /// Wall-clock time of the run [s]; [`compute`] leaves it 0 for the caller to fill in.
    pub wall_s: f64,
    /// Wall-clock time of one planning cycle of the trajectory node (the sensed path, the
    /// smoothing, the guard and IK of the preview), median and 99th percentile over the run
    /// [µs]; measured, so like `wall_s` it differs between runs. 0 where not measured.
    #[serde(default)]
    pub planning_us_median: f64,
    /// See `planning_us_median`.
    #[serde(default)]
    pub planning_us_p99: f64,
}

impl Metrics {
    /// The largest of the joints' peak command accelerations [rad/s^2].
    pub fn peak_joint_accel_command_max(&self) -> f64 {
        self.peak_joint_accel_command_radps2
            .iter()
            .copied()
            .fold(0.0, f64::max)
    }
}

/// Settings of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsOptions {
    /// Control cycle T0, the spacing of the trace's samples [s].
    pub cycle_time: f64,
    /// Time after the motion starts that is not evaluated (the approach from the reference line
    /// to the edge) [s].
    pub settle: f64,
    /// Largest lag searched [s].
    pub max_lag: f64,
    /// The joint position the robot held at rest before the trace's first cycle. The step of
    /// the first command away from it counts in the peak command acceleration, as the robot
    /// feels it: without it, a run whose first cycle already carries a command would hide the
    /// start of its approach, and one that held a cycle first would not.
    pub rest_command: Option<JointVector>,
}

impl Default for MetricsOptions {
    fn default() -> Self {
        MetricsOptions {
            cycle_time: 0.012,
            settle: 0.3,
            max_lag: 0.5,
            rest_command: None,
        }
    }
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The peak second difference over T0^2 per joint of a sequence of joint commands, from `rest`
/// (held for two cycles before the first) when given.
pub fn peak_second_difference(
    commands: &[JointVector],
    rest: Option<JointVector>,
    t0: f64,
) -> [f64; N_JOINTS] {
    let all: Vec<JointVector> = rest
        .into_iter()
        .flat_map(|q| [q, q])
        .chain(commands.iter().copied())
        .collect();
    let mut peak = [0.0_f64; N_JOINTS];
    for w in all.windows(3) {
        for (j, p) in peak.iter_mut().enumerate() {
            let a = (w[2][j] - 2.0 * w[1][j] + w[0][j]) / (t0 * t0);
            *p = p.max(a.abs());
        }
    }
    peak
}

/// Computes the metrics of a run (the command peaks of the commands as the robot took them:
/// a caller that has the sequence the stage sent sets `peak_joint_accel_command_radps2` from
/// it with [`peak_second_difference`]). `method`, `d`, `m` and `layout` only label the result.
pub fn compute(
    trace: &[CycleSample],
    options: &MetricsOptions,
    labels: (&str, f64, f64, &str),
) -> Metrics {
    let t0 = options.cycle_time;
    let start = trace.iter().find(|s| s.moving).map(|s| s.t);
    let evaluated: Vec<&CycleSample> = trace
        .iter()
        .filter(|s| s.moving && start.is_some_and(|t| s.t >= t + options.settle))
        .collect();
    let mut dd = Vec::new();
    let mut da = Vec::new();
    let mut track = Vec::new();
    for s in &evaluated {
        if let (Some(ed), Some(ea)) = (s.edge_at_desired, s.edge_at_actual) {
            dd.push((s.desired[0] - ed).abs());
            da.push((s.actual[0] - ea).abs());
        }
        track.push(norm(sub(s.actual, s.desired)));
    }
    let mean = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);

    let mut peak = 0.0_f64;
    let mut peak_x = 0.0_f64;
    for w in trace.windows(3) {
        let a: [f64; 3] = std::array::from_fn(|i| {
            (w[2].desired[i] - 2.0 * w[1].desired[i] + w[0].desired[i]) / (t0 * t0)
        });
        peak = peak.max(norm(a));
        peak_x = peak_x.max(a[0].abs());
    }
    let taken: Vec<JointVector> = trace.iter().map(|s| s.command).collect();
    let peak_joint = peak_second_difference(&taken, options.rest_command, t0);
    Metrics {
        method: labels.0.into(),
        d: labels.1,
        m: labels.2,
        layout: labels.3.into(),
        mean_edge_distance_desired_m: mean(&dd),
        mean_edge_distance_actual_m: mean(&da),
        max_edge_distance_desired_m: max(&dd),
        max_edge_distance_actual_m: max(&da),
        mean_tracking_error_m: mean(&track),
        max_tracking_error_m: max(&track),
        peak_cartesian_accel_desired_mps2: peak,
        peak_cartesian_accel_desired_x_mps2: peak_x,
        peak_joint_accel_command_radps2: peak_joint,
        peak_joint_accel_taken_radps2: peak_joint,
        accel_limit_hits: trace.iter().filter(|s| s.limited).count() as u64,
        lag_s: lag(&evaluated, options),
        evaluated_cycles: dd.len(),
        sim_duration_s: trace.last().map(|s| s.t).unwrap_or(0.0) + t0,
        wall_s: 0.0,
        planning_us_median: 0.0,
        planning_us_p99: 0.0,
    }
}

/// The shift of the edge signal (edge x at the reference, cycle by cycle) that best matches the
/// desired x in the least-squares sense, searched in quarter cycles with linear interpolation.
fn lag(samples: &[&CycleSample], options: &MetricsOptions) -> f64 {
    let edge: Vec<Option<f64>> = samples.iter().map(|s| s.edge_at_reference).collect();
    let desired: Vec<f64> = samples.iter().map(|s| s.desired[0]).collect();
    let n = samples.len();
    if n < 8 {
        return 0.0;
    }
    let at = |pos: f64| -> Option<f64> {
        if pos < 0.0 || pos > (n - 1) as f64 {
            return None;
        }
        let i = pos.floor() as usize;
        let f = pos - i as f64;
        let a = edge[i]?;
        let b = if f > 0.0 {
            edge[(i + 1).min(n - 1)]?
        } else {
            a
        };
        Some(a + f * (b - a))
    };
    let steps = (options.max_lag / options.cycle_time * 4.0).round() as i64;
    let mut best = (f64::INFINITY, 0.0);
    for s in -steps..=steps {
        let shift = s as f64 / 4.0;
        let (mut sum, mut count) = (0.0, 0usize);
        for (k, d) in desired.iter().enumerate() {
            if let Some(e) = at(k as f64 - shift) {
                sum += (d - e) * (d - e);
                count += 1;
            }
        }
        if count > n / 2 {
            let cost = sum / count as f64;
            if cost < best.0 {
                best = (cost, shift * options.cycle_time);
            }
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(delay_cycles: usize) -> Vec<CycleSample> {
        // The edge wiggles along the path; the desired path is it, delayed.
        let edge = |k: usize| 0.65 + 0.01 * (k as f64 * 0.05).sin();
        (0..400)
            .map(|k: usize| {
                let d = edge(k.saturating_sub(delay_cycles));
                CycleSample {
                    t: k as f64 * 0.012,
                    moving: true,
                    reference: [0.65, 0.0, 0.0],
                    desired: [d, 0.0, 0.0],
                    actual: [d + 0.0005, 0.0, 0.0],
                    edge_at_desired: Some(edge(k)),
                    edge_at_actual: Some(edge(k)),
                    edge_at_reference: Some(edge(k)),
                    command: JointVector::repeat(k as f64 * 0.001),
                    limited: k == 10,
                }
            })
            .collect()
    }

    #[test]
    fn lag_and_distances() {
        let m = compute(
            &trace(5),
            &MetricsOptions::default(),
            ("modified", 0.06, 0.001, "x"),
        );
        assert!((m.lag_s - 0.06).abs() < 0.004, "{}", m.lag_s);
        assert!((m.mean_tracking_error_m - 0.0005).abs() < 1e-12);
        assert_eq!(m.accel_limit_hits, 1);
        assert!(m
            .peak_joint_accel_command_radps2
            .iter()
            .all(|a| a.abs() < 1e-6));
        let m = compute(
            &trace(0),
            &MetricsOptions::default(),
            ("explicit", 0.0, 0.0, "x"),
        );
        assert!(m.lag_s.abs() < 1e-9);
        assert!(m.mean_edge_distance_desired_m < 1e-12);
        assert!((m.mean_edge_distance_actual_m - 0.0005).abs() < 1e-12);
    }

    #[test]
    fn the_first_step_away_from_rest_counts() {
        // The commands ramp at 1 mrad per cycle from the first cycle on: from rest at 0, the
        // robot sees a velocity step of 1 mrad / T0, a second difference of 1e-3 / T0^2.
        let options = MetricsOptions {
            rest_command: Some(JointVector::repeat(-0.001)),
            ..Default::default()
        };
        let m = compute(&trace(0), &options, ("explicit", 0.0, 0.0, "x"));
        let expected = 0.001 / (0.012 * 0.012);
        for a in m.peak_joint_accel_command_radps2 {
            assert!(
                (a - expected).abs() < 1e-6 * expected,
                "{a} against {expected}"
            );
        }
    }
}
