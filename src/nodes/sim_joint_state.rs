//! `sim_joint_state`'s report on `/diagnostics`. The simulated arm itself is [`crate::robot`];
//! the node's loop (one cycle: publish the joint state, wait for the cycle's end, take the
//! newest command, step the arm) is in `src/bin/sim_joint_state.rs`.

use serde::{Deserialize, Serialize};

use super::diagnostics::Percentiles;

/// What the simulated robot reports once a second (counts since it started). Fields an older
/// version did not report read as zero (bags of earlier runs stay readable).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct SimJointStateDiagnostics {
    /// Cycles run.
    pub cycles: u64,
    pub cycle_time_s: f64,
    pub commands_received: u64,
    /// Malformed commands, dropped (the last one held).
    pub commands_rejected: u64,
    /// Cycles since the first command ...
    pub cycles_commanded: u64,
    /// ... of those without a new command (the robot held its last one) ...
    pub cycles_without_command: u64,
    /// ... and of these the ones the simulator ran late, catching up after it stalled itself.
    pub cycles_without_command_catching_up: u64,
    /// Commands that answered an earlier cycle's joint state.
    pub late_answers: u64,
    /// From publishing a joint state to the command that answers it leaving the stage.
    pub answer_latency_p50_p99_max_us: Percentiles,
    /// Times the world paused because the simulator itself stalled (on the cell's clock), and
    /// for how long in all [s].
    pub world_pauses: u64,
    pub world_paused_s: f64,
    /// Of the robot's own cycle period.
    pub wake_deviation_p50_p99_max_us: Percentiles,
    /// How late it woke for its cycles against its schedule.
    pub wake_lateness_p50_p99_max_us: Percentiles,
    /// Steps in which each joint's acceleration, velocity or position limit held the arm.
    pub accel_saturation_steps: [u64; 6],
    pub velocity_saturation_steps: [u64; 6],
    pub position_limit_steps: [u64; 6],
}
