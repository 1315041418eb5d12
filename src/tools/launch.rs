//! The cell as separate processes on DDS: starts the five nodes with the package's parameters
//! (plus the user's files and overrides), records every topic of the cell into a bag while the
//! reference motion runs its passes, stops all processes cleanly (SIGINT, then SIGKILL after a
//! grace period), and computes the same metrics as `edge_servo simulate` from the bag.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use nalgebra::Vector3;

use crate::bag::BagReader;
use crate::cell::CellConfig;
use crate::faults::FaultPlan;
use crate::kinematics::JointVector;
use crate::layout::Layout;
use crate::metrics::{self, CycleSample, Metrics, MetricsOptions};
use crate::nodes::impedance_trajectory::ImpedanceTrajectoryDiagnostics;
use crate::nodes::joint_feedforward::{CommandCounters, JointFeedforwardDiagnostics};
use crate::nodes::sim_joint_state::SimJointStateDiagnostics;
use crate::ros::convert::{seconds, JointOrder};
use crate::ros::msg::{
    DiagnosticArray, DiagnosticStatus, Float64MultiArray, JointState, JointTrajectory,
    Path as PathMsg,
};
use crate::ros::node::DdsDomain;
use crate::ros::topics::{self, CELL_TOPICS};
use crate::tools::record::Recorder;
use crate::trajectory::TrajectoryParams;

/// The nodes of the cell, in start order.
pub use crate::nodes::NODES;

/// What to launch.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// Where the node binaries are.
    pub bin_dir: PathBuf,
    /// Output directory: `bag/`, `logs/`, `metrics.json`.
    pub out: PathBuf,
    /// Extra parameter files for every node.
    pub param_files: Vec<PathBuf>,
    /// `-p name:=value` per node.
    pub overrides: BTreeMap<String, Vec<String>>,
    /// How long the reference motion runs [s], after the cell is up.
    pub run_time: f64,
    /// Longest wait for the first joint state [s].
    pub startup_timeout: f64,
    /// Write timing traces of the nodes into `out/trace` (see [`crate::tools::trace`]).
    pub trace: bool,
    /// Run the nodes under SCHED_FIFO at this priority.
    pub realtime: Option<i32>,
    /// A command to start a node with, as launch_ros's `prefix` (`ip netns exec cam`, `gdb -ex
    /// run --args`): the node's executable and arguments follow it. It must exec the node in
    /// its own process (as `ip netns exec` and `taskset` do) for stalls and signals to reach it.
    pub prefix: BTreeMap<String, Vec<String>>,
    /// Run the nodes on the system clock, the simulated robot catching up after it stalls (the
    /// old way), instead of on the robot's `/clock` with `use_sim_time`.
    pub wall_clock: bool,
    /// Stalls to inject: each node named is stopped (SIGSTOP) at its time after the cell is up
    /// and continued (SIGCONT) after its duration. Losses and late messages are refused (only
    /// `simulate --faults` injects them).
    pub faults: FaultPlan,
    /// Topics the launch does not record (not those its report and metrics come from).
    pub exclude_topics: Vec<String>,
}

/// Stops `pid` with SIGSTOP `at` after `up` for `duration`, on a thread of its own; the process
/// is continued at the latest when `done` is set.
fn stall_thread(
    pid: u32,
    up: Instant,
    at: Duration,
    duration: Duration,
    done: std::sync::Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let wait_until = |until: Instant| {
            while Instant::now() < until && !done.load(Ordering::SeqCst) {
                std::thread::sleep((until - Instant::now()).min(Duration::from_millis(5)));
            }
        };
        wait_until(up + at);
        if done.load(Ordering::SeqCst) {
            return;
        }
        let stopped = Instant::now();
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGSTOP) };
        wait_until(stopped + duration);
        // SAFETY: as above.
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGCONT) };
    })
}

/// The `-p` arguments that put `node` on the cell's clock: `sim_joint_state` publishes
/// `/clock` (and pauses its world when it stalls), every other node follows it.
pub fn sim_time_args(node: &str) -> &'static str {
    if node == "sim_joint_state" {
        "publish_clock:=true"
    } else {
        "use_sim_time:=true"
    }
}

/// What a launch did.
#[derive(Debug)]
pub struct LaunchRun {
    /// The bag the run was recorded into (`bag` in the output directory).
    pub bag: PathBuf,
    /// Messages recorded, over all topics.
    pub messages: u64,
    /// Each node's exit status (None: had to be killed).
    pub exits: Vec<(String, Option<i32>)>,
    /// Each node's CPU use over its life [% of one core].
    pub cpu: Vec<(String, f64)>,
    /// Whether Ctrl-C ended the run before its passes were done.
    pub interrupted: bool,
}

/// CPU time a process used so far [s] (utime + stime of /proc/<pid>/stat).
fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name in parentheses: state is field 3, utime 14, stime 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some(ticks / hz.max(1.0))
}

fn spawn(opts: &LaunchOptions, node: &str) -> Result<Child> {
    let exe = opts.bin_dir.join(node);
    if !exe.is_file() {
        return Err(anyhow!(
            "{} not found; build the nodes first: cargo build --release --bins",
            exe.display()
        ));
    }
    let logs = opts.out.join("logs");
    std::fs::create_dir_all(&logs)?;
    let log = File::create(logs.join(format!("{node}.log")))?;
    let mut cmd = match opts.prefix.get(node).map(Vec::as_slice) {
        Some([program, args @ ..]) => {
            let mut c = Command::new(program);
            c.args(args).arg(&exe);
            c
        }
        _ => Command::new(&exe),
    };
    if opts.trace {
        cmd.env("EDGE_SERVO_TRACE_DIR", opts.out.join("trace"));
    }
    if let Some(p) = opts.realtime {
        cmd.env("EDGE_SERVO_RT_PRIORITY", p.to_string());
    }
    cmd.arg("--ros-args");
    for f in &opts.param_files {
        cmd.arg("--params-file").arg(f);
    }
    if !opts.wall_clock {
        cmd.arg("-p").arg(sim_time_args(node));
    }
    for p in opts.overrides.get(node).into_iter().flatten() {
        cmd.arg("-p").arg(p);
    }
    cmd.stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    cmd.spawn()
        .with_context(|| format!("starting {}", exe.display()))
}

/// Stops `children` as a launcher does: SIGINT to every one, then up to `grace` for them to
/// exit, then SIGKILL to what is left. The exit code of each (None: killed, or ended by a
/// signal), in order.
pub fn interrupt_all(
    children: Vec<(String, Child)>,
    grace: Duration,
) -> Vec<(String, Option<i32>)> {
    for (_, c) in &children {
        // A stopped process takes no SIGINT.
        signal(c, libc::SIGCONT);
        signal(c, libc::SIGINT);
    }
    let deadline = Instant::now() + grace;
    children
        .into_iter()
        .map(|(name, mut c)| {
            let code = loop {
                match c.try_wait() {
                    Ok(Some(s)) => break s.code(),
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    _ => {
                        let _ = c.kill();
                        let _ = c.wait();
                        break None;
                    }
                }
            };
            (name, code)
        })
        .collect()
}

fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig);
    }
}

/// Runs the cell: recorder, nodes, the passes, then a clean stop. `running` turns false on
/// Ctrl-C, which ends the run early (still cleanly). `progress` gets 0..1.
pub fn run(
    opts: &LaunchOptions,
    running: &AtomicBool,
    progress: &mut dyn FnMut(f64),
) -> Result<LaunchRun> {
    std::fs::create_dir_all(&opts.out)?;
    let bag = opts.out.join("bag");
    if bag.exists() {
        std::fs::remove_dir_all(&bag)
            .with_context(|| format!("removing the old bag {}", bag.display()))?;
    }
    if !opts.faults.losses.is_empty() || !opts.faults.late.is_empty() {
        return Err(anyhow!(
            "launch injects only stalls (stall:NODE@T+D); lost and late messages need \
             `edge_servo simulate --faults`"
        ));
    }
    for t in &opts.exclude_topics {
        let needed = [
            topics::JOINT_STATES,
            topics::COMMANDS,
            topics::DIAGNOSTICS,
            topics::DESIRED_TRAJECTORY,
            topics::DESIRED_PATH,
        ];
        if needed.contains(&t.as_str()) {
            return Err(anyhow!(
                "--exclude-topic {t}: the launch's report and metrics need it recorded"
            ));
        }
        if !CELL_TOPICS.iter().any(|c| c.name == t) {
            return Err(anyhow!("--exclude-topic {t}: not a topic of the cell"));
        }
    }
    let topics: Vec<_> = CELL_TOPICS
        .iter()
        .filter(|t| !opts.exclude_topics.iter().any(|x| x == t.name))
        .cloned()
        .collect();
    let recorder = Recorder::start(DdsDomain::from_env()?, &bag, &topics)?;
    let mut children = Vec::new();
    for node in NODES {
        match spawn(opts, node) {
            Ok(c) => children.push((node.to_string(), c)),
            Err(e) => {
                for (_, c) in &children {
                    signal(c, libc::SIGINT);
                }
                return Err(e);
            }
        }
    }
    // Wait for the cell to come up (the first message recorded), then run the passes.
    let started = Instant::now();
    let stalls_done = std::sync::Arc::new(AtomicBool::new(false));
    let mut stalls = Vec::new();
    let mut up: Option<Instant> = None;
    let mut interrupted = false;
    loop {
        std::thread::sleep(Duration::from_millis(20));
        if !running.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let exited = children
            .iter_mut()
            .find_map(|(name, c)| c.try_wait().ok().flatten().map(|s| (name.clone(), s)));
        if let Some((name, status)) = exited {
            running.store(false, Ordering::SeqCst);
            let log = opts.out.join("logs").join(format!("{name}.log"));
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            let tail = lines[lines.len().saturating_sub(5)..].join("\n");
            stalls_done.store(true, Ordering::SeqCst);
            for (_, other) in &children {
                signal(other, libc::SIGCONT);
                signal(other, libc::SIGINT);
            }
            let _ = recorder.finish();
            return Err(anyhow!(
                "{name} exited early ({status}); the end of its log {}:\n{tail}",
                log.display()
            ));
        }
        match up {
            // Up: the robot is commanded (the whole chain runs).
            None if recorder.messages_on(topics::COMMANDS) > 0 => {
                let now = Instant::now();
                up = Some(now);
                for stall in &opts.faults.stalls {
                    let (_, child) = children
                        .iter()
                        .find(|(n, _)| *n == stall.node)
                        .expect("fault plans name nodes of the cell");
                    stalls.push(stall_thread(
                        child.id(),
                        now,
                        Duration::from_secs_f64(stall.at),
                        Duration::from_secs_f64(stall.duration),
                        stalls_done.clone(),
                    ));
                }
            }
            None if started.elapsed().as_secs_f64() > opts.startup_timeout => {
                let counts: Vec<String> = CELL_TOPICS
                    .iter()
                    .map(|t| format!("{} {}", t.name, recorder.messages_on(t.name)))
                    .collect();
                for (_, c) in &children {
                    signal(c, libc::SIGINT);
                }
                let _ = recorder.finish();
                return Err(anyhow!(
                    "no command from the cell after {} s; messages recorded: {} (the nodes' \
                     logs and /diagnostics in the bag say why: {})",
                    opts.startup_timeout,
                    counts.join(", "),
                    opts.out.join("logs").display()
                ));
            }
            Some(t) => {
                let f = t.elapsed().as_secs_f64() / opts.run_time;
                progress(f.min(1.0));
                if f >= 1.0 {
                    break;
                }
            }
            None => {}
        }
    }
    // Every stalled node continued, so that it can take the SIGINT.
    stalls_done.store(true, Ordering::SeqCst);
    for t in stalls {
        let _ = t.join();
    }
    // CPU use so far, then stop the nodes, give them time to leave the graph, then the
    // recorder.
    let alive = started.elapsed().as_secs_f64();
    let cpu = children
        .iter()
        .map(|(n, c)| {
            (
                n.clone(),
                cpu_seconds(c.id()).map_or(f64::NAN, |s| 100.0 * s / alive),
            )
        })
        .collect();
    let exits = interrupt_all(children, Duration::from_secs(5));
    let messages = recorder.messages();
    recorder.finish().context("closing the bag")?;
    Ok(LaunchRun {
        bag,
        messages,
        exits,
        cpu,
        interrupted,
    })
}

/// The metrics of a recorded run, computed as `simulate` computes them: per `/joint_states`
/// cycle, the desired position of that cycle (the last `/edge_servo/desired_path` with its
/// stamp: replans replace earlier ones), the actual TCP position from the measured joint angles,
/// the command sent in the cycle and the true edge of `layout`. The reference motion starts
/// `start_delay` after the first desired trajectory. Also what the nodes' newest diagnostics in
/// the bag report.
pub fn metrics_from_bag(
    bag: &Path,
    cell: &CellConfig,
    layout: &Layout,
    trajectory: &TrajectoryParams,
    passes: usize,
) -> Result<(Metrics, CellReport)> {
    let reader = BagReader::open(bag)?;
    let order = JointOrder::new(cell.model.joint_names());
    // (stamp [ns], publish time [ns], positions)
    let mut states: Vec<(i64, u64, JointVector)> = Vec::new();
    let mut desired: BTreeMap<i64, Vector3<f64>> = BTreeMap::new();
    let mut commands: Vec<(u64, JointVector)> = Vec::new();
    let mut first_trajectory: Option<f64> = None;
    let mut hits = 0u64;
    let mut report = CellReport::default();
    for m in reader.messages() {
        let m = m?;
        match m.topic.name.as_str() {
            topics::JOINT_STATES => {
                let msg: JointState = m.decode()?;
                if let Ok((q, _)) = order.joint_state(&msg) {
                    states.push((msg.header.stamp.to_nanos(), m.publish_time_ns, q));
                }
            }
            topics::DESIRED_PATH => {
                let msg: PathMsg = m.decode()?;
                if let Some(p) = msg.poses.first() {
                    let p = &p.pose.position;
                    desired.insert(msg.header.stamp.to_nanos(), Vector3::new(p.x, p.y, p.z));
                }
            }
            topics::DESIRED_TRAJECTORY => {
                let msg: JointTrajectory = m.decode()?;
                first_trajectory.get_or_insert(seconds(&msg.header.stamp));
            }
            topics::COMMANDS => {
                let msg: Float64MultiArray = m.decode()?;
                if let Ok(q) = order.command(&msg.data) {
                    commands.push((m.publish_time_ns, q));
                }
            }
            topics::DIAGNOSTICS => {
                let msg: DiagnosticArray = m.decode()?;
                for s in &msg.status {
                    if s.name.ends_with("impedance_trajectory") {
                        if let Some(d) = s.decode::<ImpedanceTrajectoryDiagnostics>() {
                            hits = d.generator.accel_limit_hits;
                            report.trajectory = Some(TrajectoryReport::from(&d));
                        }
                    } else if s.name.ends_with("sim_joint_state") {
                        report.robot = RobotReport::from_status(s).or(report.robot);
                    } else if s.name.ends_with("joint_feedforward") {
                        if let Some(d) = s.decode::<JointFeedforwardDiagnostics>() {
                            report.command = Some(d.counters);
                        }
                    }
                }
            }
            _ => {}
        }
    }
    commands.sort_by_key(|c| c.0);
    let t_first = first_trajectory
        .ok_or_else(|| anyhow!("{}: no desired trajectory recorded", bag.display()))?;
    let t0 = trajectory.filter.cycle_time;
    let run_time = passes as f64 * cell.reference.pass_duration();
    let edge = layout.edge();
    let mut trace = Vec::new();
    let mut ci = 0;
    let mut command = cell.start;
    // The command of every cycle, also those without a desired path recorded.
    let mut taken = Vec::with_capacity(states.len());
    for (i, (stamp, _, q)) in states.iter().enumerate() {
        let t = &(*stamp as f64 * 1e-9);
        // The command of this cycle: the newest sent before the robot published its next
        // joint state (it takes the newest command, steps, then publishes). Both are the
        // publishers' DDS source timestamps: on one host, one clock, unlike the times the
        // recorder received them.
        let until = states
            .get(i + 1)
            .map_or(u64::MAX, |(_, published, _)| *published);
        while ci < commands.len() && commands[ci].0 <= until {
            command = commands[ci].1;
            ci += 1;
        }
        taken.push(command);
        let Some(d) = desired.get(stamp) else {
            continue;
        };
        let tau = t - t_first - trajectory.start_delay;
        let reference = cell.reference.state(tau.max(0.0)).position;
        let actual = cell.ik.fk(q).translation.vector;
        trace.push(CycleSample {
            t: t - t_first,
            moving: tau >= 0.0 && tau <= run_time,
            reference: reference.into(),
            desired: (*d).into(),
            actual: actual.into(),
            edge_at_desired: edge.x_at(d.y),
            edge_at_actual: edge.x_at(actual.y),
            edge_at_reference: edge.x_at(reference.y),
            command,
            limited: false,
        });
    }
    if trace.is_empty() {
        return Err(anyhow!(
            "{}: no cycle with both a joint state and a desired path",
            bag.display()
        ));
    }
    let f = &trajectory.filter;
    let options = MetricsOptions {
        cycle_time: t0,
        rest_command: Some(cell.start),
        ..Default::default()
    };
    let mut m = metrics::compute(
        &trace,
        &options,
        (
            f.method.as_str(),
            f.d[0],
            f.m[0],
            &crate::sim::layout_label(layout),
        ),
    );
    m.accel_limit_hits = hits;
    // The commands the stage sent, one per tick in publish order, from the arm at rest.
    let sent: Vec<JointVector> = commands.iter().map(|c| c.1).collect();
    m.peak_joint_accel_command_radps2 =
        metrics::peak_second_difference(&sent, Some(cell.start), t0);
    m.peak_joint_accel_taken_radps2 = metrics::peak_second_difference(&taken, Some(cell.start), t0);
    Ok((m, report))
}

/// What the nodes' last diagnostics of a run say about it.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct CellReport {
    /// `sim_joint_state`'s simulated robot.
    pub robot: Option<RobotReport>,
    /// `joint_feedforward`'s command stage.
    pub command: Option<CommandCounters>,
    /// `impedance_trajectory`.
    pub trajectory: Option<TrajectoryReport>,
}

/// `impedance_trajectory`'s counters of stops and resumptions.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TrajectoryReport {
    /// Transitions from tracking or resuming into stopping.
    pub stops: u64,
    /// Resumptions after a stop.
    pub resumes: u64,
    /// Re-synchronisations to the robot at rest.
    pub resyncs: u64,
    /// Times the robot left the plan.
    pub divergences: u64,
    /// Cycles without a joint state (committed along the last plan).
    pub cycles_without_joint_state: u64,
}

impl From<&ImpedanceTrajectoryDiagnostics> for TrajectoryReport {
    fn from(d: &ImpedanceTrajectoryDiagnostics) -> Self {
        TrajectoryReport {
            stops: d.generator.stops,
            resumes: d.generator.resumes,
            resyncs: d.generator.resyncs,
            divergences: d.node.divergences,
            cycles_without_joint_state: d.node.cycles_without_joint_state,
        }
    }
}

/// How the simulated robot fared, from the last `sim_joint_state` diagnostics of a run: the
/// cycles in which it had to hold its last command because no new one came in time (the chain
/// joint state, trajectory, command missed the cycle), and how late it woke for its own cycles.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RobotReport {
    /// Cycles since the first command.
    pub cycles_commanded: u64,
    /// Of those, cycles without a new command ...
    pub cycles_without_command: u64,
    /// ... and of these, the ones the robot ran late, catching up after it stalled itself.
    pub cycles_without_command_catching_up: u64,
    /// How late the robot woke for its own cycles against its schedule, 99th percentile [s].
    pub wake_late_p99_s: f64,
    /// How late the robot woke for its own cycles against its schedule, maximum [s].
    pub wake_late_max_s: f64,
    /// Times the robot's world paused because the simulator itself stalled (on the cell's
    /// clock).
    pub world_pauses: u64,
    /// How long the robot's world paused in all, on the cell's clock [s].
    pub world_paused_s: f64,
}

impl RobotReport {
    /// From one `sim_joint_state` status; `None` if it lacks the values (another node, an
    /// older version).
    pub fn from_status(status: &DiagnosticStatus) -> Option<Self> {
        Self::from_diagnostics(&status.decode::<SimJointStateDiagnostics>()?)
    }

    /// From the robot's typed report; `None` before it woke for a cycle.
    pub fn from_diagnostics(d: &SimJointStateDiagnostics) -> Option<Self> {
        let [_, p99, max] = d.wake_lateness_p50_p99_max_us.0?;
        Some(RobotReport {
            cycles_commanded: d.cycles_commanded,
            cycles_without_command: d.cycles_without_command,
            cycles_without_command_catching_up: d.cycles_without_command_catching_up,
            wake_late_p99_s: p99,
            wake_late_max_s: max,
            world_pauses: d.world_pauses,
            world_paused_s: d.world_paused_s,
        })
    }

    /// Fraction of the commanded cycles in which the robot held its last command.
    pub fn held_fraction(&self) -> f64 {
        self.cycles_without_command as f64 / self.cycles_commanded.max(1) as f64
    }

    /// What the held cycles (over 1 % of them) mean for the metrics, and whose they are: the
    /// robot's own stall (it woke more than a cycle late) or the chain's alone.
    pub fn verdict(&self, cycle_time: f64) -> Option<&'static str> {
        if self.held_fraction() <= 0.01 {
            return None;
        }
        Some(
            if self.cycles_without_command_catching_up > 0
                || (self.world_pauses == 0 && self.wake_late_max_s > cycle_time)
            {
                "The machine stalled (the robot itself woke more than a cycle late): the command \
                 accelerations and the tracking error above include the cycles held and caught up"
            } else {
                "The chain (joint state, trajectory, command) missed those cycles: the command \
                 accelerations and the tracking error above include them"
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msg::KeyValue;

    fn status(values: &[(&str, &str)]) -> DiagnosticStatus {
        DiagnosticStatus {
            level: DiagnosticStatus::OK,
            name: "sim_joint_state".into(),
            message: "running".into(),
            hardware_id: String::new(),
            values: values
                .iter()
                .map(|(k, v)| KeyValue {
                    key: k.to_string(),
                    value: v.to_string(),
                })
                .collect(),
        }
    }

    #[test]
    fn robot_report_reads_the_sim_joint_state_diagnostics() {
        let r = RobotReport::from_status(&status(&[
            ("cycles", "430"),
            ("cycles_commanded", "400"),
            ("cycles_without_command", "52"),
            ("cycles_without_command_catching_up", "40"),
            ("wake_lateness_p50_p99_max_us", "25 / 26005 / 59025"),
        ]))
        .unwrap();
        assert_eq!(r.cycles_commanded, 400);
        assert_eq!(r.cycles_without_command, 52);
        assert_eq!(r.cycles_without_command_catching_up, 40);
        assert!((r.wake_late_p99_s - 0.026005).abs() < 1e-12);
        assert!((r.wake_late_max_s - 0.059025).abs() < 1e-12);
        assert!((r.held_fraction() - 0.13).abs() < 1e-12);
        assert!(r.verdict(0.012).unwrap().contains("machine stalled"));
        // Held cycles with a robot on time: the chain's; 1 % or less: nothing to say.
        let on_time = RobotReport {
            cycles_without_command_catching_up: 0,
            wake_late_max_s: 0.004,
            ..r
        };
        assert!(on_time.verdict(0.012).unwrap().contains("chain"));
        let few = RobotReport {
            cycles_without_command: 4,
            ..r
        };
        assert_eq!(few.verdict(0.012), None);
        // Before any wake-up, or from a node that does not report them: no report.
        assert_eq!(
            RobotReport::from_status(&status(&[
                ("cycles_commanded", "0"),
                ("cycles_without_command", "0"),
                ("cycles_without_command_catching_up", "0"),
                ("wake_lateness_p50_p99_max_us", "-"),
            ])),
            None
        );
        assert_eq!(RobotReport::from_status(&status(&[("cycles", "3")])), None);
    }
}
