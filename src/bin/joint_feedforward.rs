//! `joint_feedforward`: eq. (1) of the paper on each desired trajectory, one joint position
//! command per cycle on `/forward_position_controller/commands` (std_msgs/Float64MultiArray, the
//! topic of a ros2_control forward_command_controller, URDF joint order, rad). With
//! `output: joint_trajectory` it publishes the compensated trajectory on
//! `/joint_trajectory_controller/joint_trajectory` instead. When joint states stop it stops
//! commanding; malformed trajectories are dropped and counted.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use edge_servo::cell::CellConfig;
use edge_servo::config::JointFeedforwardConfig;
use edge_servo::feedforward::JointFeedforward;
use edge_servo::ros::convert::{command_message, JointOrder};
use edge_servo::ros::msg::{DiagnosticStatus, Float64MultiArray, JointState, JointTrajectory};
use edge_servo::ros::node::{reliable_qos, RosNode};
use edge_servo::ros::timing::PeriodStats;
use edge_servo::ros::topics;
use edge_servo::ros::trace::Trace;
use futures::{select, StreamExt};

fn main() -> ExitCode {
    edge_servo::ros::node::main_of("joint_feedforward", run)
}

fn run() -> Result<()> {
    let mut node = RosNode::<JointFeedforwardConfig>::init("joint_feedforward")?;
    let mut config = node.config();
    let cell = CellConfig::from_params(&config.cell, node.share())?;
    let names = cell.model.joint_names();
    let order = JointOrder::new(names.clone());
    let mut feedforward = JointFeedforward::new(&config.gains, &names)?;
    let trajectories = node.subscription::<JointTrajectory>(
        topics::DESIRED_TRAJECTORY,
        &topics::qos(topics::DESIRED_TRAJECTORY),
    )?;
    let joints =
        node.subscription::<JointState>(topics::JOINT_STATES, &topics::qos(topics::JOINT_STATES))?;
    let trajectory_output = config.output == "joint_trajectory";
    let commands =
        node.publisher::<Float64MultiArray>(topics::COMMANDS, &topics::qos(topics::COMMANDS))?;
    let trajectory_commands = node.publisher::<JointTrajectory>(
        "/joint_trajectory_controller/joint_trajectory",
        &reliable_qos(10),
    )?;
    let cycle = config.cycle_time;
    let timeout = Duration::from_secs_f64(config.joint_state_timeout);

    let mut last_joint_state: Option<Instant> = None;
    let (mut sent, mut received, mut rejected, mut held, mut bad_states) =
        (0u64, 0u64, 0u64, 0u64, 0u64);
    let mut last_reason = String::new();
    let mut period = PeriodStats::new(cycle, 2000);
    let mut next_diag = Instant::now();
    let mut trace = Trace::from_env("joint_feedforward");

    futures::executor::block_on(async {
        let mut trajectory_stream = Box::pin(trajectories.async_stream());
        let mut joint_stream = Box::pin(joints.async_stream());
        let mut tick = StreamExt::fuse(async_io::Timer::interval(Duration::from_millis(100)));
        let mut last_stamp = None;
        while node.running() {
            select! {
                r = joint_stream.next() => {
                    if let Some(Ok((msg, _))) = r {
                        match order.joint_state(&msg) {
                            Ok(_) => last_joint_state = Some(Instant::now()),
                            Err(e) => {
                                bad_states += 1;
                                last_reason = format!("dropped a joint state: {e}");
                            }
                        }
                    }
                }
                r = trajectory_stream.next() => {
                    let Some(Ok((msg, _))) = r else { continue };
                    received += 1;
                    let points = match order.trajectory(&msg) {
                        Ok(p) => p,
                        Err(e) => {
                            rejected += 1;
                            last_reason = format!("dropped a trajectory: {e}");
                            continue;
                        }
                    };
                    if last_joint_state.is_none_or(|t| t.elapsed() > timeout) {
                        held += 1;
                        last_reason = "joint states stopped: not commanding".into();
                        continue;
                    }
                    if trajectory_output {
                        let compensated: Vec<_> = (0..points.len())
                            .map(|i| feedforward.command(&points[i], &points[i + 1..]))
                            .collect();
                        let dt = msg.points.get(1).map_or(cycle, |p| p.time_from_start.as_secs_f64());
                        let _ = trajectory_commands.publish(order.to_trajectory(msg.header.stamp, &compensated, dt));
                    } else {
                        let q = feedforward.command(&points[0], &points[1..]);
                        let _ = commands.publish(command_message(&q));
                    }
                    trace.event("command", msg.header.stamp.to_nanos(), 0);
                    sent += 1;
                    // A replan re-sends the command of the same cycle: count periods once.
                    if last_stamp != Some(msg.header.stamp) {
                        period.tick(Instant::now());
                        last_stamp = Some(msg.header.stamp);
                    }
                }
                _ = tick.next() => {
                    node.poll_clock();
                    if let Some(c) = node.poll_config() {
                        match JointFeedforward::new(&c.gains, &names) {
                            Ok(f) => {
                                feedforward = f;
                                config = c;
                                node.info("feedforward gains changed");
                            }
                            Err(e) => node.warn(&format!("gains not applied: {e}")),
                        }
                    }
                }
            }
            if Instant::now() >= next_diag {
                next_diag = Instant::now() + Duration::from_secs(1);
                let stale = last_joint_state.is_none_or(|t| t.elapsed() > timeout);
                let (level, message) = if stale && received > 0 {
                    (
                        DiagnosticStatus::ERROR,
                        "joint states stopped: not commanding".to_string(),
                    )
                } else if last_joint_state.is_none() {
                    (
                        DiagnosticStatus::WARN,
                        "waiting for joint states".to_string(),
                    )
                } else if !last_reason.is_empty() {
                    (DiagnosticStatus::WARN, std::mem::take(&mut last_reason))
                } else {
                    (DiagnosticStatus::OK, "commanding".to_string())
                };
                node.diagnostics(
                    level,
                    &message,
                    &[
                        ("commands", sent.to_string()),
                        ("trajectories", received.to_string()),
                        ("trajectories_rejected", rejected.to_string()),
                        ("trajectories_held_no_joint_states", held.to_string()),
                        ("joint_states_dropped", bad_states.to_string()),
                        ("n_d", config.gains.n_d.to_string()),
                        (
                            "command_period_deviation_p50_p99_max_us",
                            period.deviation.summary_us(),
                        ),
                    ],
                );
            }
        }
    });
    drop((trajectories, joints, commands, trajectory_commands));
    node.shutdown();
    Ok(())
}
