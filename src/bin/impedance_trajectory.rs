//! `impedance_trajectory`: every cycle (each `/joint_states`) the desired trajectory from the
//! newest edge observation: the sensed path, the impedance filter, the acceleration limit and
//! IK of the next n_d + 1 points, published as `/edge_servo/desired_trajectory`
//! (trajectory_msgs/JointTrajectory at cycle spacing) with `/edge_servo/sensed_path` and
//! `/edge_servo/desired_path` (nav_msgs/Path, base frame). A new observation replans the
//! current cycle at once, so its edge reaches the command without waiting for the next cycle.
//! When images stop or the edge is lost it goes on along the path already predicted to the end of
//! that horizon, then brings the tool to rest along the reference within the limits.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use edge_servo::cell::CellConfig;
use edge_servo::config::ImpedanceTrajectoryConfig;
use edge_servo::edge::{predict_edge_x, EdgePoint};
use edge_servo::ros::convert::{path, seconds, JointOrder};
use edge_servo::ros::msg::{
    DiagnosticStatus, EdgeObservation, Header, JointState, JointTrajectory, Path,
};
use edge_servo::ros::node::RosNode;
use edge_servo::ros::timing::Window;
use edge_servo::ros::topics;
use edge_servo::ros::trace::Trace;
use edge_servo::trajectory::{CycleOutput, Mode, TrajectoryGenerator};
use futures::{select, StreamExt};
use nalgebra::Point3;
use ros2_client::builtin_interfaces::Time;

fn main() -> ExitCode {
    edge_servo::ros::node::main_of("impedance_trajectory", run)
}

#[derive(Default)]
struct Counters {
    cycles: u64,
    replans: u64,
    observations: u64,
    invalid_observations: u64,
    stale_observations: u64,
    bad_joint_states: u64,
    skipped_cycles: u64,
    last_reason: String,
}

fn run() -> Result<()> {
    let mut node = RosNode::<ImpedanceTrajectoryConfig>::init("impedance_trajectory")?;
    let mut config = node.config();
    let cell = CellConfig::from_params(&config.cell, node.share())?;
    let order = JointOrder::new(cell.model.joint_names());
    let base = config.cell.base_frame.clone();
    let edges = node.subscription::<EdgeObservation>(topics::EDGE, &topics::qos(topics::EDGE))?;
    let joints =
        node.subscription::<JointState>(topics::JOINT_STATES, &topics::qos(topics::JOINT_STATES))?;
    let trajectories = node.publisher::<JointTrajectory>(
        topics::DESIRED_TRAJECTORY,
        &topics::qos(topics::DESIRED_TRAJECTORY),
    )?;
    let sensed_paths =
        node.publisher::<Path>(topics::SENSED_PATH, &topics::qos(topics::SENSED_PATH))?;
    let desired_paths =
        node.publisher::<Path>(topics::DESIRED_PATH, &topics::qos(topics::DESIRED_PATH))?;

    let mut generator = TrajectoryGenerator::new(&config.trajectory, &cell)?;
    // The generator as it was before this cycle's update, to replan the cycle.
    let mut before: Option<(TrajectoryGenerator, Time)> = None;
    let mut last_stamp: Option<f64> = None;
    let mut newest_observation = f64::NEG_INFINITY;
    let mut newest_observation_ns = 0i64;
    let mut observed_at: Option<Instant> = None;
    let mut n = Counters::default();
    let mut compute = Window::new(1000);
    let mut points: Vec<EdgePoint> = Vec::new();
    let mut xs = Vec::new();
    let mut next_diag = Instant::now();
    let t0 = config.trajectory.filter.cycle_time;
    let extra_steps = 4;

    let trace = std::cell::RefCell::new(Trace::from_env("impedance_trajectory"));
    let publish = |out: &CycleOutput, stamp: Time, g: &TrajectoryGenerator, used: i64| {
        if out.joints.is_empty() {
            return;
        }
        let header = Header {
            stamp,
            frame_id: base.clone(),
        };
        let _ = trajectories.publish(order.to_trajectory(stamp, &out.joints, t0));
        trace
            .borrow_mut()
            .event("trajectory", stamp.to_nanos(), used);
        let orientation = g.reference().orientation();
        let _ = sensed_paths.publish(path(
            header.clone(),
            out.sensed.iter().map(|s| s.0),
            &orientation,
        ));
        let _ = desired_paths.publish(path(header, out.positions.iter().copied(), &orientation));
    };

    futures::executor::block_on(async {
        let mut edge_stream = Box::pin(edges.async_stream());
        let mut joint_stream = Box::pin(joints.async_stream());
        let mut tick = StreamExt::fuse(async_io::Timer::interval(Duration::from_millis(100)));
        while node.running() {
            select! {
                r = joint_stream.next() => {
                    let Some(Ok((msg, _))) = r else { continue };
                    if let Err(e) = order.joint_state(&msg) {
                        n.bad_joint_states += 1;
                        n.last_reason = format!("dropped a joint state: {e}");
                        continue;
                    }
                    let stamp = seconds(&msg.header.stamp);
                    // One update per cycle; cycles whose joint state was lost still advance.
                    let steps = match last_stamp {
                        None => 1,
                        Some(last) if stamp <= last => continue,
                        Some(last) => ((stamp - last) / t0).round().max(1.0) as u64,
                    };
                    last_stamp = Some(stamp);
                    for _ in 1..steps {
                        generator.update();
                        n.skipped_cycles += 1;
                    }
                    let started = Instant::now();
                    before = Some((generator.clone(), msg.header.stamp));
                    let out = generator.update();
                    compute.push(started.elapsed().as_secs_f64());
                    n.cycles += 1;
                    publish(&out, msg.header.stamp, &generator, newest_observation_ns);
                    if let Some((i, e)) = &out.ik_error {
                        n.last_reason = format!("IK failed at point {i} of the horizon: {e}");
                    }
                }
                r = edge_stream.next() => {
                    let Some(Ok((obs, _))) = r else { continue };
                    let exposure = seconds(&obs.header.stamp);
                    if !obs.valid {
                        n.invalid_observations += 1;
                        n.last_reason = format!("edge not seen: {}", obs.reason);
                        continue;
                    }
                    if exposure <= newest_observation {
                        n.stale_observations += 1;
                        continue;
                    }
                    newest_observation = exposure;
                    newest_observation_ns = obs.header.stamp.to_nanos();
                    n.observations += 1;
                    observed_at = Some(Instant::now());
                    points.clear();
                    points.extend(obs.points.iter().map(|p| EdgePoint {
                        u: 0.0,
                        v: 0.0,
                        point: Point3::new(p.x, p.y, p.z),
                    }));
                    // Points must be ordered by y for the prediction; drop what is not.
                    points.retain(|p| p.point.coords.iter().all(|v| v.is_finite()));
                    points.sort_by(|a, b| a.point.y.total_cmp(&b.point.y));
                    // Replan this cycle from the state before its update; before the first
                    // cycle, only take the observation in.
                    let replan = before.take();
                    let mut g = match &replan {
                        Some((b, _)) => b.clone(),
                        None => generator.clone(),
                    };
                    let (first, positions) = g.sample_steps(extra_steps + 2);
                    let ys: Vec<f64> = positions.iter().map(|p| p.y).collect();
                    predict_edge_x(&points, &ys, &config.prediction, &mut xs);
                    g.observe(first, &xs);
                    if let Some((_, stamp)) = replan {
                        before = Some((g.clone(), stamp));
                        let started = Instant::now();
                        let out = g.update();
                        compute.push(started.elapsed().as_secs_f64());
                        n.replans += 1;
                        publish(&out, stamp, &g, newest_observation_ns);
                    }
                    generator = g;
                }
                _ = tick.next() => {
                    node.poll_clock();
                    if let Some(c) = node.poll_config() {
                        match generator.set_params(&c.trajectory) {
                            Ok(()) => {
                                node.info(&format!(
                                    "parameters changed: method {}, D {:?}, M {:?}",
                                    c.trajectory.filter.method, c.trajectory.filter.d, c.trajectory.filter.m
                                ));
                                config = c;
                            }
                            Err(e) => node.warn(&format!("parameters not applied: {e}")),
                        }
                    }
                }
            }
            if Instant::now() >= next_diag {
                next_diag = Instant::now() + Duration::from_secs(1);
                let c = generator.counters();
                let mode = generator.mode();
                let since = observed_at.map(|t| t.elapsed().as_secs_f64());
                let (level, message) = match (mode, last_stamp) {
                    (_, None) => (
                        DiagnosticStatus::WARN,
                        "waiting for joint states".to_string(),
                    ),
                    (Mode::Stopping, _) => (
                        DiagnosticStatus::ERROR,
                        "edge lost for the whole horizon: stopping along the reference".to_string(),
                    ),
                    (Mode::Stopped, _) => (
                        DiagnosticStatus::ERROR,
                        "stopped: the edge was lost".to_string(),
                    ),
                    (Mode::Tracking, _) if !n.last_reason.is_empty() => {
                        (DiagnosticStatus::WARN, std::mem::take(&mut n.last_reason))
                    }
                    (Mode::Tracking, _) => (DiagnosticStatus::OK, "tracking".to_string()),
                };
                node.diagnostics(
                    level,
                    &message,
                    &[
                        ("mode", format!("{mode:?}")),
                        ("method", config.trajectory.filter.method.to_string()),
                        ("cycles", n.cycles.to_string()),
                        ("replans", n.replans.to_string()),
                        ("observations", n.observations.to_string()),
                        ("observations_invalid", n.invalid_observations.to_string()),
                        (
                            "observations_out_of_order",
                            n.stale_observations.to_string(),
                        ),
                        ("joint_states_dropped", n.bad_joint_states.to_string()),
                        ("cycles_without_joint_state", n.skipped_cycles.to_string()),
                        (
                            "seconds_since_observation",
                            since.map_or("-".into(), |s| format!("{s:.3}")),
                        ),
                        ("accel_limit_hits", c.accel_limit_hits.to_string()),
                        ("unseen_steps", c.unseen_steps.to_string()),
                        ("ik_failures", c.ik_failures.to_string()),
                        ("stops", c.stops.to_string()),
                        ("compute_p50_p99_max_us", compute.summary_us()),
                    ],
                );
            }
        }
    });
    drop((edges, joints, trajectories, sensed_paths, desired_paths));
    node.shutdown();
    Ok(())
}
