//! `joint_feedforward`: the command stage on the robot's cycle. Every joint state (the robot's
//! tick) gets exactly one command for the robot's next cycle on
//! `/forward_position_controller/commands` (std_msgs/Float64MultiArray, the topic of a
//! ros2_control forward_command_controller, URDF joint order, rad): eq. (1) of the paper on the
//! newest desired trajectory sampled at the tick's stamp, bridged from its preview when the
//! trajectory of the tick is late or lost, a controlled stop when the preview runs out, and a
//! last guard on the command's second difference (`edge_servo::nodes::joint_feedforward`). It
//! answers as soon as the trajectory of the tick arrives, or `command_deadline` after the
//! robot's cycle of the tick began (estimated from the ticks' phase, so a joint state published
//! late still gets its answer before the next cycle). With `output: joint_trajectory` it publishes the compensated trajectory on
//! `/joint_trajectory_controller/joint_trajectory` instead. Malformed messages are dropped and
//! counted.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use edge_servo::cell::CellConfig;
use edge_servo::config::{CommandOutput, JointFeedforwardConfig};
use edge_servo::kinematics::JointVector;
use edge_servo::nodes::diagnostics::Health;
use edge_servo::nodes::joint_feedforward::{
    CommandStage, CyclePhase, JointFeedforwardDiagnostics, Source,
};
use edge_servo::ros::convert::{command_message, seconds, JointOrder};
use edge_servo::ros::msg::{Float64MultiArray, JointState, JointTrajectory};
use edge_servo::ros::node::{reliable_qos, RosNode};
use edge_servo::ros::timing::PeriodStats;
use edge_servo::ros::topics;
use edge_servo::tools::trace::Trace;
use futures::{select, FutureExt, StreamExt};
use ros2_client::builtin_interfaces::Time;

fn main() -> ExitCode {
    edge_servo::ros::node::main_of("joint_feedforward", run)
}

/// A tick waiting for its answer.
struct Pending {
    stamp: Time,
    measured: JointVector,
    /// When the robot published it, on this process's monotonic clock.
    arrived: Instant,
}

/// The system clock [ns since the epoch], as DDS source timestamps are.
fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

fn run() -> Result<()> {
    let mut node = RosNode::<JointFeedforwardConfig>::init("joint_feedforward")?;
    let config = node.config();
    let cell = CellConfig::from_params(&config.cell, node.share())?;
    let names = cell.model.joint_names();
    let order = JointOrder::new(names.clone());
    let mut stage = CommandStage::new(
        &config.command,
        &config.gains,
        &names,
        &cell.limits.max_acceleration,
    )?;
    let trajectories = node.subscription::<JointTrajectory>(
        topics::DESIRED_TRAJECTORY,
        &topics::qos(topics::DESIRED_TRAJECTORY),
    )?;
    let joints =
        node.subscription::<JointState>(topics::JOINT_STATES, &topics::qos(topics::JOINT_STATES))?;
    let trajectory_output = config.output == CommandOutput::JointTrajectory;
    let commands =
        node.publisher::<Float64MultiArray>(topics::COMMANDS, &topics::qos(topics::COMMANDS))?;
    let trajectory_commands = node.publisher::<JointTrajectory>(
        "/joint_trajectory_controller/joint_trajectory",
        &reliable_qos(10),
    )?;
    let cycle = config.command.cycle_time;
    let deadline = Duration::from_secs_f64(config.command.command_deadline);
    let timeout = Duration::from_secs_f64(config.joint_state_timeout);
    node.info(&format!(
        "guard on the command's second difference [rad/s^2]: {:?}",
        stage
            .guard_bound_acceleration()
            .iter()
            .map(|b| (b * 10.0).round() / 10.0)
            .collect::<Vec<_>>()
    ));

    let mut out = Output {
        order,
        commands,
        trajectory_commands,
        trajectory_output,
        cycle,
        period: PeriodStats::new(cycle, 2000),
        trace: Trace::from_env("joint_feedforward"),
    };
    let mut pending: Option<Pending> = None;
    let mut phase = CyclePhase::new(16);
    let mut ticks_past = 0u64;
    let mut last_joint_state: Option<Instant> = None;
    let mut last_fresh: Option<Instant> = None;
    let (mut bad_states, mut bad_trajectories, mut superseded) = (0u64, 0u64, 0u64);
    let mut last_reason = String::new();
    let mut next_housekeeping = Instant::now();
    let mut reported: (Option<Source>, bool, u64) = (None, false, 0);
    // Holds already reported: a hold after this process itself stalled can end at the very
    // next tick (a trajectory from the held position is already waiting), so it is reported
    // as an event, at once and once, not only while it lasts.
    let mut holds_reported = 0u64;
    // Ticks unanswered as of the last report (a stall's gap may reach the stage in parts, as
    // RustDDS hands over the backlog).
    let mut missed_reported = 0u64;

    futures::executor::block_on(async {
        let mut trajectory_stream = Box::pin(trajectories.async_stream());
        let mut joint_stream = Box::pin(joints.async_stream());
        while node.running() {
            let wake_at = pending.as_ref().map_or(next_housekeeping, |p| {
                (p.arrived + deadline).min(next_housekeeping)
            });
            let mut wake = FutureExt::fuse(async_io::Timer::at(wake_at));
            select! {
                r = joint_stream.next() => {
                    let Some(Ok((mut msg, mut info))) = r else { continue };
                    // Joint states already waiting behind this one (this process was stopped
                    // or descheduled): the robot has left those ticks, it took no command for
                    // them. Only the newest is answered; the stage sees the gap, as simulate
                    // does, instead of answering the backlog in a burst.
                    while let Ok(Some((newer, newer_info))) = joints.take() {
                        ticks_past += 1;
                        (msg, info) = (newer, newer_info);
                    }
                    match out.order.joint_state(&msg) {
                        Ok((q, _)) => {
                            let now = Instant::now();
                            last_joint_state = Some(now);
                            // A newer tick before the answer of the last one: that one is
                            // past (the robot took no command for it), answer the new one.
                            if pending.is_some() {
                                superseded += 1;
                            }
                            // The deadline counts from when the robot published the joint
                            // state (its DDS source timestamp, when the clocks agree within a
                            // cycle), so a joint state that came late is answered at once.
                            // And from when its cycle began: a robot that woke late for
                            // this tick still runs its next cycle on time.
                            let since_cycle = info
                                .source_timestamp()
                                .map(|t| {
                                    let source = t.to_nanos();
                                    let late = phase.lateness(msg.header.stamp.to_nanos(), source);
                                    (wall_ns() - source + late) as f64 * 1e-9
                                })
                                .filter(|d| (0.0..cycle).contains(d))
                                .unwrap_or(0.0);
                            let p = Pending {
                                stamp: msg.header.stamp,
                                measured: q,
                                arrived: now - Duration::from_secs_f64(since_cycle),
                            };
                            if stage.has_fresh(seconds(&p.stamp)) {
                                out.answer(&mut stage, &p);
                                pending = None;
                            } else {
                                pending = Some(p);
                            }
                        }
                        Err(e) => {
                            bad_states += 1;
                            last_reason = format!("dropped a joint state: {e}");
                        }
                    }
                }
                r = trajectory_stream.next() => {
                    let Some(Ok((msg, _))) = r else { continue };
                    let times: Vec<f64> =
                        msg.points.iter().map(|p| p.time_from_start.as_secs_f64()).collect();
                    let taken = out
                        .order
                        .trajectory(&msg)
                        .map_err(|e| e.to_string())
                        .and_then(|points| {
                            stage
                                .on_trajectory(seconds(&msg.header.stamp), &times, &points)
                                .map_err(|e| e.to_string())
                        });
                    if let Err(e) = taken {
                        bad_trajectories += 1;
                        last_reason = format!("dropped a trajectory: {e}");
                        continue;
                    }
                    if let Some(p) = pending.take_if(|p| stage.has_fresh(seconds(&p.stamp))) {
                        out.answer(&mut stage, &p);
                    }
                }
                _ = wake => {}
            }
            let now = Instant::now();
            if let Some(p) = pending.take_if(|p| now >= p.arrived + deadline) {
                out.answer(&mut stage, &p);
            }
            if stage.last_source() == Some(Source::Fresh) {
                last_fresh = Some(now);
            }
            if let Some(why) = stage.take_rejection() {
                if why != last_reason {
                    node.warn(&why);
                }
                last_reason = why;
            }
            // A change of where the commands come from, or of joint states coming, is reported
            // at once.
            let stale = last_joint_state.is_some_and(|t| t.elapsed() > timeout);
            let now_reported = (stage.last_source(), stale, stage.counters().holds);
            if now_reported != reported {
                next_housekeeping = now;
                node.report_soon();
            }
            if now < next_housekeeping {
                continue;
            }
            next_housekeeping = now + Duration::from_millis(100);
            node.poll_clock();
            if let Some(c) = node.poll_config() {
                match stage.set_gains(&c.gains, &names) {
                    Ok(()) => node.info(&format!(
                        "feedforward gains changed; guard [rad/s^2]: {:?}",
                        stage.guard_bound_acceleration().as_slice()
                    )),
                    Err(e) => node.warn(&format!("gains not applied: {e}")),
                }
            }
            if !node.report_due() {
                continue;
            }
            reported = now_reported;
            let since_fresh = last_fresh.map_or("no trajectory yet".to_string(), |t| {
                format!(
                    "no fresh trajectory for {:.0} ms",
                    1e3 * t.elapsed().as_secs_f64()
                )
            });
            let unanswered = stage.counters().missed - missed_reported;
            let source = stage.last_source();
            let health = Health::cascade(
                [
                    last_joint_state
                        .is_none()
                        .then(|| Health::warn("waiting for joint states")),
                    last_joint_state
                        .map(|t| t.elapsed())
                        .filter(|d| *d > timeout)
                        .map(|d| {
                            Health::error(format!(
                                "joint states stopped {:.1} s ago: not commanding",
                                d.as_secs_f64()
                            ))
                        }),
                    source.is_none().then(|| {
                        Health::warn(format!(
                            "waiting for a trajectory that starts at the robot's position ({})",
                            if last_reason.is_empty() {
                                "none yet"
                            } else {
                                &last_reason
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
                    (source == Some(Source::Holding)).then(|| {
                        Health::error(format!(
                            "holding the robot's last command ({unanswered} cycles unanswered \
                             since the last report), until a trajectory from there arrives"
                        ))
                    }),
                    (stage.counters().holds > holds_reported).then(|| {
                        Health::error(format!(
                            "held the robot's last command ({unanswered} cycles unanswered since \
                             the last report: this node did not run), then took a trajectory \
                             from there"
                        ))
                    }),
                    (source == Some(Source::Bridged))
                        .then(|| Health::warn(format!("{since_fresh}: bridging from the preview"))),
                    (!last_reason.is_empty()).then(|| Health::warn(last_reason.clone())),
                ],
                Health::ok("commanding"),
            );
            last_reason.clear();
            holds_reported = stage.counters().holds;
            missed_reported = stage.counters().missed;
            let report = JointFeedforwardDiagnostics {
                counters: *stage.counters(),
                trajectories_dropped: bad_trajectories,
                joint_states_dropped: bad_states,
                ticks_superseded: superseded,
                ticks_past,
                n_d: config.gains.n_d,
                guard_bound_radps2: stage.guard_bound_acceleration().into(),
                command_period_deviation_p50_p99_max_us: out.period.deviation.percentiles(),
            };
            node.report(&health, &report);
        }
    });
    drop(out);
    drop((trajectories, joints));
    node.shutdown()
}

/// Where the answers go.
struct Output {
    order: JointOrder,
    commands: ros2_client::dds::Publisher<Float64MultiArray>,
    trajectory_commands: ros2_client::dds::Publisher<JointTrajectory>,
    trajectory_output: bool,
    cycle: f64,
    period: PeriodStats,
    trace: Trace,
}

impl Output {
    /// Answers the tick `p` (once: a tick already answered gets nothing).
    fn answer(&mut self, stage: &mut CommandStage, p: &Pending) {
        let t = seconds(&p.stamp);
        let Some(a) = stage.answer(t, &p.measured) else {
            return;
        };
        if self.trajectory_output {
            let points = stage.compensated(t, &a.command);
            let _ = self
                .trajectory_commands
                .publish(self.order.to_trajectory(p.stamp, &points, self.cycle));
        } else {
            let _ = self.commands.publish(command_message(&a.command));
        }
        self.trace.event("command", p.stamp.to_nanos(), 0);
        self.period.tick(Instant::now());
    }
}
