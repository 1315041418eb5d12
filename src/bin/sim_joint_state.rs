//! `sim_joint_state`: the simulated robot, the clock of the cell. Every cycle (12 ms, or 4 ms in
//! RSI's fast mode) it takes the newest joint position command from
//! `/forward_position_controller/commands`, advances the simulated arm by one cycle and
//! publishes `/joint_states` stamped with the cycle time. Without commands it holds the last one
//! (at start: the start pose of the reference motion), as a forward_command_controller does, and
//! counts the cycle as a missed answer. Malformed commands are dropped and counted. With
//! `publish_clock` it is the cell's clock: `/clock` every cycle, and when this process is
//! descheduled its world pauses instead of running the missed cycles at once.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use edge_servo::cell::CellConfig;
use edge_servo::config::SimJointStateConfig;
use edge_servo::nodes::diagnostics::Health;
use edge_servo::nodes::sim_joint_state::SimJointStateDiagnostics;
use edge_servo::robot::SimulatedRobot;
use edge_servo::ros::convert::{time, JointOrder};
use edge_servo::ros::msg::{Clock, Float64MultiArray, JointState};
use edge_servo::ros::node::{sensor_qos_depth, RosNode};
use edge_servo::ros::timing::{sleep_until, PeriodStats, Window};
use edge_servo::ros::topics;

fn main() -> ExitCode {
    edge_servo::ros::node::main_of("sim_joint_state", run)
}

/// The system clock [ns since the epoch], as DDS source timestamps are.
fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

fn run() -> Result<()> {
    let mut node = RosNode::<SimJointStateConfig>::init("sim_joint_state")?;
    let config = node.config();
    let cell = CellConfig::from_params(&config.cell, node.share())?;
    let order = JointOrder::new(cell.model.joint_names());
    let mut robot = SimulatedRobot::new(&config.robot, cell.limits.clone(), cell.start)?;
    let states =
        node.publisher::<JointState>(topics::JOINT_STATES, &topics::qos(topics::JOINT_STATES))?;
    let commands =
        node.subscription::<Float64MultiArray>(topics::COMMANDS, &topics::qos(topics::COMMANDS))?;
    let clock = if config.publish_clock {
        Some(node.publisher::<Clock>(topics::CLOCK, &sensor_qos_depth(1))?)
    } else {
        None
    };
    let period = config.robot.cycle_time;
    node.info(&format!(
        "simulated {} at {:.1} ms cycles, starting at the reference's start {:?}{}",
        cell.model.source(),
        period * 1e3,
        cell.start.as_slice(),
        if clock.is_some() {
            "; the cell's clock (/clock), pausing when stalled"
        } else {
            ""
        }
    ));

    let mut command = cell.start;
    let mut state = robot.measure();
    let (mut received, mut rejected, mut missed, mut since_command) = (0u64, 0u64, 0u64, 0u64);
    // Cycles since the first command; cycles without a new command while the simulator itself
    // was a cycle or more behind its schedule (it stalled, and runs the missed cycles at once).
    let (mut commanded, mut missed_catching_up) = (0u64, 0u64);
    let mut last_error = String::new();
    let mut wake = PeriodStats::new(period, 2000);
    // How late the robot woke for its cycles, against its schedule [s].
    let mut lateness = Window::new(2000);
    // The wall time of cycle 0; it moves on by the time the world paused.
    let mut origin = Instant::now();
    let t_start = node.now();
    let mut k: u64 = 0;
    let (mut pauses, mut paused) = (0u64, 0.0f64);
    // From publishing a joint state to the command that answers it being sent [s] (both on this
    // host's clock: the command's DDS source timestamp), and answers that came a cycle late.
    let mut answer_latency = Window::new(2000);
    let mut late_answers = 0u64;
    while node.running() {
        node.poll_clock();
        let stamp = if node.use_sim_time() && clock.is_none() {
            node.stamp()
        } else {
            time(t_start + k as f64 * period)
        };
        if let Some(c) = &clock {
            let _ = c.publish(Clock { clock: stamp });
        }
        let _ = states.publish(order.to_joint_state(stamp, &state.position, &state.velocity));
        let published = wall_ns();

        // The command for this cycle is the newest that arrives before it ends.
        let deadline = origin + Duration::from_secs_f64((k + 1) as f64 * period);
        sleep_until(deadline);
        let woke = Instant::now();
        wake.tick(woke);
        let late = woke.saturating_duration_since(deadline);
        lateness.push(late.as_secs_f64());
        let stalled = late > Duration::from_secs_f64(period);
        // The cell's clock pauses with this process; without it, the missed cycles run at once.
        let catching_up = stalled && clock.is_none();
        if stalled && clock.is_some() {
            origin += late;
            pauses += 1;
            paused += late.as_secs_f64();
        }
        let mut got = false;
        while let Ok(Some((msg, info))) = commands.take() {
            match order.command(&msg.data) {
                Ok(q) => {
                    command = q;
                    got = true;
                    received += 1;
                    // Sent before this cycle's joint state: the late answer of an earlier one.
                    match info.source_timestamp().map(|t| t.to_nanos()) {
                        Some(sent) if sent >= published => {
                            answer_latency.push((sent - published) as f64 * 1e-9)
                        }
                        Some(_) => late_answers += 1,
                        None => {}
                    }
                }
                Err(e) => {
                    rejected += 1;
                    last_error = e.to_string();
                }
            }
        }
        if received > 0 {
            commanded += 1;
        }
        if got {
            since_command = 0;
        } else if received > 0 {
            // Held: commanding had started, but no new command came in this cycle.
            missed += 1;
            since_command += 1;
            if catching_up {
                missed_catching_up += 1;
            }
        }
        state = robot.step(&command);
        k += 1;

        if node.report_due() {
            let c = robot.counters();
            let health = Health::cascade(
                [
                    (rejected > 0 && !last_error.is_empty())
                        .then(|| Health::warn(format!("dropped malformed commands: {last_error}"))),
                    (received > 0 && since_command > 10).then(|| {
                        Health::error(format!(
                            "no command for {since_command} cycles, holding the last one (a real \
                             controller would stop with a fault)"
                        ))
                    }),
                ],
                Health::ok("running"),
            );
            node.report(
                &health,
                &SimJointStateDiagnostics {
                    cycles: k,
                    cycle_time_s: period,
                    commands_received: received,
                    commands_rejected: rejected,
                    cycles_commanded: commanded,
                    cycles_without_command: missed,
                    cycles_without_command_catching_up: missed_catching_up,
                    late_answers,
                    answer_latency_p50_p99_max_us: answer_latency.percentiles(),
                    world_pauses: pauses,
                    world_paused_s: (paused * 1e3).round() / 1e3,
                    wake_deviation_p50_p99_max_us: wake.deviation.percentiles(),
                    wake_lateness_p50_p99_max_us: lateness.percentiles(),
                    accel_saturation_steps: c.acceleration,
                    velocity_saturation_steps: c.velocity,
                    position_limit_steps: c.position,
                },
            );
            last_error.clear();
        }
    }
    node.shutdown()
}
