//! The cell's node binaries as child processes for the integration tests: each test picks a
//! ROS_DOMAIN_ID of its own (so parallel runs do not hear each other) and stays on the loopback
//! interface; dropped, the nodes are stopped with SIGINT (then killed).
#![allow(dead_code)]

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

use edge_servo::ros::node::DdsDomain;
use edge_servo::ros::topics::CellTopic;
use edge_servo::tools::record::Recorder;

/// The nodes of the cell, in start order.
pub const NODES: [&str; 5] = edge_servo::tools::launch::NODES;

/// The path of a node's binary.
pub fn binary(node: &str) -> &'static str {
    match node {
        "sim_joint_state" => env!("CARGO_BIN_EXE_sim_joint_state"),
        "sim_camera" => env!("CARGO_BIN_EXE_sim_camera"),
        "edge_extractor" => env!("CARGO_BIN_EXE_edge_extractor"),
        "impedance_trajectory" => env!("CARGO_BIN_EXE_impedance_trajectory"),
        "joint_feedforward" => env!("CARGO_BIN_EXE_joint_feedforward"),
        other => panic!("no node {other}"),
    }
}

/// A ROS_DOMAIN_ID no other test of this process took, spread by the process id so that two
/// test runs on one host are unlikely to meet: one of 50..=101. Not above 101: domain d uses
/// the UDP ports from 7400 + 250 d, and from d = 102 to 214 those lie in Linux's ephemeral
/// range (32768..=60999), where any process's outgoing socket may hold one of them (the ROS 2
/// documentation's advice, "The ROS_DOMAIN_ID": 0 to 101).
pub fn fresh_domain() -> u16 {
    static NEXT: AtomicU16 = AtomicU16::new(0);
    let n = NEXT.fetch_add(1, Ordering::SeqCst);
    let spread = (std::process::id() % 47) as u16;
    50 + (spread + 11 * n) % 52
}

/// Node processes on one domain.
pub struct Cell {
    pub domain: u16,
    children: Vec<(String, Child)>,
}

impl Cell {
    pub fn new(domain: u16) -> Self {
        Cell {
            domain,
            children: Vec::new(),
        }
    }

    /// Where `node` logs (stdout and stderr).
    pub fn log_path(&self, node: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!(
            "edge_servo_test_{}_{}_{node}.log",
            std::process::id(),
            self.domain
        ))
    }

    /// The end of `node`'s log.
    pub fn log_tail(&self, node: &str) -> String {
        let text = std::fs::read_to_string(self.log_path(node)).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(20)..].join("\n")
    }

    /// Starts `node` with `--ros-args args` (none if empty), logging to [`Self::log_path`].
    pub fn start(&mut self, node: &str, args: &[&str]) -> &mut Self {
        let mut cmd = Command::new(binary(node));
        if !args.is_empty() {
            cmd.arg("--ros-args").args(args);
        }
        let log = std::fs::File::create(self.log_path(node)).expect("a log file");
        let child = cmd
            .env("ROS_DOMAIN_ID", self.domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .stdin(Stdio::null())
            .stdout(log.try_clone().expect("a log file"))
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {node}: {e}"));
        self.children.push((node.into(), child));
        self
    }

    fn child(&self, node: &str) -> &Child {
        &self
            .children
            .iter()
            .find(|(n, _)| n == node)
            .unwrap_or_else(|| panic!("{node} was not started"))
            .1
    }

    /// The process id of `node`.
    pub fn pid(&self, node: &str) -> u32 {
        self.child(node).id()
    }

    /// Sends `sig` to `node`.
    pub fn signal(&self, node: &str, sig: libc::c_int) {
        // SAFETY: kill(2) on our own child's pid.
        let rc = unsafe { libc::kill(self.pid(node) as libc::pid_t, sig) };
        assert_eq!(rc, 0, "kill({node}, {sig})");
    }

    /// Stops `node` with `stop` (SIGSTOP or SIGTSTP) for `d`, then continues it.
    pub fn pause(&self, node: &str, stop: libc::c_int, d: Duration) {
        self.signal(node, stop);
        std::thread::sleep(d);
        self.signal(node, libc::SIGCONT);
    }

    /// The names of `node`'s threads, sorted (/proc/PID/task/*/comm).
    pub fn threads(&self, node: &str) -> Vec<String> {
        let dir = format!("/proc/{}/task", self.pid(node));
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{dir}: {e}"))
            .flatten()
            .filter_map(|t| std::fs::read_to_string(t.path().join("comm")).ok())
            .map(|s| s.trim_end().to_string())
            .collect();
        names.sort();
        names
    }

    /// Nodes that have exited, with their status.
    pub fn exited(&mut self) -> Vec<(String, std::process::ExitStatus)> {
        self.children
            .iter_mut()
            .filter_map(|(n, c)| c.try_wait().ok().flatten().map(|s| (n.clone(), s)))
            .collect()
    }

    /// Stops every node with SIGINT; their exit codes (None: had to be killed).
    pub fn stop(&mut self) -> Vec<(String, Option<i32>)> {
        edge_servo::tools::launch::interrupt_all(
            self.children.drain(..).collect(),
            Duration::from_secs(5),
        )
    }
}

impl Drop for Cell {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Wall-clock time [ns since the epoch], the clock of a recorder's log times.
pub fn ns_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// This process's participant on `domain`, localhost only. Named explicitly, never through the
/// process's environment: tests run in parallel threads, and one test's `set_var` of
/// `ROS_DOMAIN_ID` once put another test's recorder on its cell.
pub fn dds_domain(domain: u16) -> DdsDomain {
    DdsDomain {
        id: domain,
        localhost_only: true,
    }
}

/// The whole cell on a fresh domain, with a recorder of `topics` (this process, on the same
/// domain, localhost only) in `dir/bag`, once it has recorded 200 messages (the cell is up:
/// commands flow). Within 30 s, with no node exited, or it panics.
pub fn recorded_cell(topics: &[CellTopic]) -> (Cell, Recorder, tempfile::TempDir) {
    let domain = fresh_domain();
    let dir = tempfile::tempdir().unwrap();
    let recorder = Recorder::start(dds_domain(domain), &dir.path().join("bag"), topics).unwrap();
    let mut cell = Cell::new(domain);
    for node in NODES {
        cell.start(node, &[]);
    }
    let up = Instant::now();
    while recorder.messages() < 200 {
        assert!(
            up.elapsed() < Duration::from_secs(30),
            "the cell did not come up: {} messages",
            recorder.messages()
        );
        assert!(cell.exited().is_empty(), "{:?}", cell.exited());
        std::thread::sleep(Duration::from_millis(50));
    }
    (cell, recorder, dir)
}
