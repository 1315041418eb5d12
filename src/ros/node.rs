//! The runtime every edge_servo node shares: the standard ROS arguments, parameters from the
//! package's files, `--params-file` and `-p`, declared through the ROS 2 parameter services
//! with validation, `use_sim_time` with `/clock`, logging to `/rosout` and stderr,
//! `/diagnostics`, and a clean exit on SIGINT and SIGTERM so peers see the node leave.
//!
//! What ros2-client leaves to its user, handled here: it reads neither `ROS_DOMAIN_ID` nor the localhost-only settings; its own `/clock`
//! listener uses the wrong type for a real ROS `/clock`; a SIGINT must be taken on one thread
//! with the signals blocked everywhere else before DDS starts its threads.

use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Context as _, Result};
use ros2_client::builtin_interfaces::Time;
use ros2_client::dds::rustdds::{policy, DomainParticipantBuilder, GUID};
use ros2_client::dds::{Context, NodeLoggingHandle, RosoutRaw, Subscription};
use ros2_client::log::LogLevel as RosLogLevel;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{Name, NodeName, NodeOptions, ParameterValue, QosProfile};
use serde::{Deserialize, Serialize};
use serde_yaml_ng::Value;

use crate::cell;
use crate::config::NodeConfig;
use crate::nodes::diagnostics::{Health, Level};
use crate::nodes::Reconfigure;
use crate::params::{self, ParamFile};
use crate::ros::args::{self, LogLevel, RosArgs};
use crate::ros::doctor;
use crate::ros::msg::{Clock, DiagnosticArray, DiagnosticStatus, Header, KeyValue};
use crate::ros::parameters;
use crate::ros::publisher::{Publisher, Refusals};
use crate::ros::RosMessage;

/// Sensor data: best effort, keep the last few (REP 2003).
pub fn sensor_qos() -> QosProfile {
    sensor_qos_depth(5)
}

/// Sensor data, keeping the last `depth`.
pub fn sensor_qos_depth(depth: usize) -> QosProfile {
    QosProfile::default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// State, trajectories and commands: reliable, but a publisher never blocks the control loop
/// when a subscriber stops acknowledging (it fails at once and the loop goes on).
pub fn reliable_qos(depth: usize) -> QosProfile {
    QosProfile::default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// The node's parameters plus the one ros2-client handles itself.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(default)]
struct WithSimTime<C> {
    #[serde(flatten)]
    config: C,
    use_sim_time: bool,
}

/// Parameters shared between the parameter callbacks (spinner thread) and the node's loop.
struct ParamState<C> {
    tree: Value,
    config: C,
    version: u64,
}

/// The simulated clock fed by `/clock`, or none.
#[derive(Debug, Default)]
struct SimClock {
    enabled: AtomicBool,
    nanos: AtomicI64,
}

/// A running node.
pub struct RosNode<C: NodeConfig> {
    default_name: String,
    fqn: String,
    args: RosArgs,
    share: PathBuf,
    /// The domain the node joined, read from the environment once, at the start.
    domain: DdsDomain,
    ctx: Option<Context>,
    node: Option<ros2_client::dds::Node>,
    spinner: Option<std::thread::JoinHandle<()>>,
    running: Arc<AtomicBool>,
    params: Arc<Mutex<ParamState<C>>>,
    seen_version: u64,
    clock: Arc<SimClock>,
    clock_sub: Option<Subscription<Clock>>,
    logger: NodeLoggingHandle,
    diagnostics: Option<Publisher<DiagnosticArray>>,
    /// What each publisher of the node could not publish, reported on `/diagnostics`.
    refusals: Refusals,
    /// What the subscriptions received but could not read, reported the same way.
    unreadable: Unreadable,
    /// When the next report on `/diagnostics` is due (once a second, or at once after
    /// [`Self::report_soon`]).
    next_report: std::time::Instant,
    dds: Arc<DdsWatch>,
    /// What the node's subscriptions and publishers are, for the hints of [`doctor`].
    doctor: Doctor,
}

/// Samples the node's subscriptions received but could not read (they did not deserialize as
/// the topic's type: a writer of another type under the same name, or a malformed payload),
/// per topic: (since the last report, since the start, DDS's last error).
#[derive(Debug, Default)]
struct Unreadable {
    topics: std::collections::BTreeMap<String, (u64, u64, String)>,
}

impl Unreadable {
    fn count(&mut self, topic: &str, why: String) {
        let entry = self.topics.entry(topic.to_string()).or_default();
        entry.0 += 1;
        entry.1 += 1;
        entry.2 = why;
    }

    /// (topic, count, last error) of each topic with unreadable samples since the last call,
    /// and the total since the start.
    fn since_last(&mut self) -> (Vec<(String, u64, String)>, u64) {
        let mut new = Vec::new();
        let mut total = 0;
        for (topic, (since, all, why)) in &mut self.topics {
            total += *all;
            if *since > 0 {
                new.push((topic.clone(), *since, why.clone()));
                *since = 0;
            }
        }
        (new, total)
    }
}

/// The node's side of [`doctor`]: its inputs, its fragmented outputs and what it said already.
struct Doctor {
    started: std::time::Instant,
    inputs: Vec<doctor::Input>,
    /// Topics the node publishes in many fragments (images).
    fragmented: Vec<String>,
    /// The Fast DDS readers of those warned about, and when that was.
    warned_readers: std::collections::BTreeMap<String, std::time::Instant>,
    /// The input hints of the last report, logged when they change.
    said: Vec<String>,
}

impl Doctor {
    /// Discovery takes a moment; before that every input looks unpublished.
    const GRACE: Duration = Duration::from_secs(5);
    /// How long the reports stay WARN after a new Fast DDS image reader: long enough for a
    /// monitor that reads `/diagnostics` now and then to see it.
    const WARN_FOR: Duration = Duration::from_secs(10);
}

/// The threads of this process whose name starts with `prefix`: (thread id, name as /proc
/// shows it, at most 15 bytes). Linux only; elsewhere none.
pub fn threads_named(prefix: &str) -> Vec<(u32, String)> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    let mut found: Vec<(u32, String)> = tasks
        .flatten()
        .filter_map(|t| {
            let tid = t.file_name().to_str()?.parse().ok()?;
            let comm = std::fs::read_to_string(t.path().join("comm")).ok()?;
            let comm = comm.trim_end().to_string();
            comm.starts_with(prefix).then_some((tid, comm))
        })
        .collect();
    found.sort();
    found
}

/// Watches the DDS threads of the node's participant: RustDDS runs its event loop ("RustDDS
/// Participant N event loop") and discovery ("RustDDS discovery thread") on threads of their
/// own, and if either ends the node can neither send nor receive again while its own loop goes
/// on. (RustDDS 0.15.1 ended both on EINTR after a stop and continue: `patches/rustdds`; this
/// catches whatever else may end them.) A thread of its own checks `/proc/self/task` every
/// 100 ms; `lost()` tells the node's loop, and should that loop not end within
/// [`DdsWatch::GRACE`], the watch ends the process with exit code 1 itself.
///
/// It also watches the node's own loop, which calls [`RosNode::running`] at least every 100 ms
/// (each node's loop has a 100 ms tick): a loop that has not come round for
/// [`DdsWatch::LOOP_STALL`] is stuck (in a computation, or waiting on a lock that RustDDS's
/// thread holds: a forged sequence number once kept a topic cache's lock for good,
/// `patches/rustdds`), the node does its job no more and says nothing, so the watch ends it
/// the same way. Time the watch itself did not run (the process stopped and continued, the
/// machine suspended) does not count as the loop's.
#[derive(Debug)]
pub struct DdsWatch {
    threads: Vec<(u32, String)>,
    lost: Mutex<Option<String>>,
    stopping: AtomicBool,
    /// The clock of `beat`.
    epoch: std::time::Instant,
    /// When the node's loop last came round [ns since `epoch`], 0 before its first time.
    beat: AtomicU64,
    /// A `/diagnostics` publisher of the watch's own, for saying at ERROR that the loop is
    /// stuck (the node's own publisher belongs to that loop): the node's name and it.
    alarm: Mutex<Option<(String, Publisher<DiagnosticArray>)>>,
}

impl DdsWatch {
    /// How long the node's own loop has to end after the DDS threads are gone.
    pub const GRACE: Duration = Duration::from_secs(3);

    /// How long the node's loop may not come round before the node counts as stuck.
    pub const LOOP_STALL: Duration = Duration::from_secs(3);

    /// A pause of the watch's own 100 ms sleep longer than this is a stop of the process (or
    /// of the machine), after which the loop gets its [`Self::LOOP_STALL`] again.
    const RESUMED_AFTER: Duration = Duration::from_secs(1);

    /// Watches the threads named `RustDDS...` that exist now.
    pub fn current() -> Self {
        Self::of(threads_named("RustDDS"))
    }

    /// Watches these threads (id, name).
    pub fn of(threads: Vec<(u32, String)>) -> Self {
        DdsWatch {
            threads,
            lost: Mutex::new(None),
            stopping: AtomicBool::new(false),
            epoch: std::time::Instant::now(),
            beat: AtomicU64::new(0),
            alarm: Mutex::new(None),
        }
    }

    /// Where the watch says that the node's loop is stuck: `publisher` on `/diagnostics`, as
    /// the status of `node`.
    pub fn set_alarm(&self, node: String, publisher: Publisher<DiagnosticArray>) {
        if let Ok(mut a) = self.alarm.lock() {
            *a = Some((node, publisher));
        }
    }

    /// Says `why` at ERROR on `/diagnostics`, if [`Self::set_alarm`] gave a publisher.
    fn raise_alarm(&self, why: &str) {
        if let Ok(a) = self.alarm.lock() {
            if let Some((node, publisher)) = a.as_ref() {
                publisher.publish(DiagnosticArray {
                    header: Header {
                        stamp: Time::now(),
                        frame_id: String::new(),
                    },
                    status: vec![DiagnosticStatus {
                        level: DiagnosticStatus::ERROR,
                        name: node.clone(),
                        message: why.to_string(),
                        hardware_id: "edge_servo".into(),
                        values: Vec::new(),
                    }],
                });
            }
        }
    }

    /// The node's loop came round (called by [`RosNode::running`]).
    pub fn beat(&self) {
        let now = self.epoch.elapsed().as_nanos() as u64;
        self.beat.store(now.max(1), Ordering::SeqCst);
    }

    /// How long the node's loop has not come round, if that is longer than
    /// [`Self::LOOP_STALL`], at `now` and with the watch last resumed from a stop at `resumed`
    /// (both since the watch's epoch); None before the loop's first time.
    fn stalled(&self, now: Duration, resumed: Duration) -> Option<Duration> {
        let beat = self.beat.load(Ordering::SeqCst);
        if beat == 0 {
            return None;
        }
        let since = now.saturating_sub(Duration::from_nanos(beat).max(resumed));
        (since > Self::LOOP_STALL).then_some(since)
    }

    /// The watched threads.
    pub fn threads(&self) -> &[(u32, String)] {
        &self.threads
    }

    /// Looks once: which watched threads are gone, as a message, or None while all run.
    pub fn check(&self) -> Option<String> {
        let now = threads_named("RustDDS");
        let gone: Vec<String> = self
            .threads
            .iter()
            .filter(|t| !now.contains(t))
            .map(|(tid, name)| format!("'{name}' (thread {tid})"))
            .collect();
        (!gone.is_empty()).then(|| {
            format!(
                "the DDS threads {} ended: the node can no longer send or receive",
                gone.join(" and ")
            )
        })
    }

    /// Why DDS is lost, once the watch found it.
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|l| l.clone())
    }

    /// Checks every 100 ms on a thread of its own until [`Self::stop`]; when the threads are
    /// gone it records why and, after [`Self::GRACE`] without a stop, prints it and ends the
    /// process with exit code 1.
    pub fn spawn(self: &Arc<Self>, node: String) -> std::io::Result<()> {
        let watch = self.clone();
        std::thread::Builder::new()
            .name("dds-watch".into())
            .spawn(move || {
                let mut looked = watch.epoch.elapsed();
                let mut resumed = looked;
                while !watch.stopping.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_millis(100));
                    if watch.stopping.load(Ordering::SeqCst) {
                        return;
                    }
                    let now = watch.epoch.elapsed();
                    if now.saturating_sub(looked) > Self::RESUMED_AFTER {
                        resumed = now;
                    }
                    looked = now;
                    let stuck = watch.stalled(now, resumed).map(|d| {
                        format!(
                            "the node's loop has not come round for {:.1} s (stuck): it no \
                             longer does its job",
                            d.as_secs_f64()
                        )
                    });
                    if let Some(why) = watch.check().or(stuck) {
                        // With its DDS threads gone nothing would reach the graph; with only
                        // the loop stuck, this does. On a thread of its own: should the write
                        // wait on whatever is stuck, the exit below must not.
                        let (alarm, said) = (watch.clone(), why.clone());
                        let _ = std::thread::Builder::new()
                            .name("dds-alarm".into())
                            .spawn(move || alarm.raise_alarm(&said));
                        if let Ok(mut l) = watch.lost.lock() {
                            *l = Some(why.clone());
                        }
                        std::thread::sleep(Self::GRACE);
                        if !watch.stopping.load(Ordering::SeqCst) {
                            eprintln!("[FATAL] [{node}]: {why}; exiting");
                            std::process::exit(1);
                        }
                        return;
                    }
                }
            })
            .map(|_| ())
    }

    /// The node is leaving: its DDS threads end on purpose now.
    pub fn stop(&self) {
        self.stopping.store(true, Ordering::SeqCst);
    }
}

fn block_term_signals() -> libc::sigset_t {
    // SAFETY: plain libc calls on a zeroed, locally owned sigset; run before threads exist.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        set
    }
}

/// The `main` of a node binary: runs `run`, and turns an error into one line on stderr and exit
/// code 1.
pub fn main_of(name: &str, run: impl FnOnce() -> Result<()>) -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// With `EDGE_SERVO_RT_PRIORITY=N` (1..=99) the process runs under SCHED_FIFO at priority N,
/// as the control loop of a robot cell should (it needs CAP_SYS_NICE or root). Call it before
/// any thread starts: threads inherit the policy.
pub fn realtime_from_env() -> Result<Option<i32>> {
    let Ok(text) = std::env::var("EDGE_SERVO_RT_PRIORITY") else {
        return Ok(None);
    };
    let priority: i32 = text
        .trim()
        .parse()
        .ok()
        .filter(|p| (1..=99).contains(p))
        .ok_or_else(|| anyhow!("EDGE_SERVO_RT_PRIORITY = '{text}' must be a number in 1..=99"))?;
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: sched_setscheduler on this process with a valid parameter struct.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(anyhow!(
            "EDGE_SERVO_RT_PRIORITY = {priority}: SCHED_FIFO refused ({}); it needs CAP_SYS_NICE",
            std::io::Error::last_os_error()
        ));
    }
    Ok(Some(priority))
}

/// Blocks SIGINT and SIGTERM in this thread (and the threads it starts later, DDS's among them)
/// and takes them on a thread of their own, which clears the returned flag. Call it before any
/// other thread starts: RustDDS's threads must never see the signals (its poll loop dies on
/// EINTR).
pub fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let sigset = block_term_signals();
    let running = Arc::new(AtomicBool::new(true));
    let flag = running.clone();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || loop {
            let mut sig = 0;
            // SAFETY: sigwait on the set blocked above.
            unsafe { libc::sigwait(&sigset, &mut sig) };
            flag.store(false, Ordering::SeqCst);
        })
        .context("starting the signal thread")?;
    Ok(running)
}

/// Whether DDS should stay on the loopback interface: `ROS_LOCALHOST_ONLY=1` (Humble) or
/// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (Jazzy).
pub fn localhost_only() -> bool {
    std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v == "1")
        || std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .is_ok_and(|v| v.eq_ignore_ascii_case("LOCALHOST"))
}

/// `ROS_DOMAIN_ID`, 0 by default.
pub fn domain_id() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => match v.trim().parse::<u16>() {
            Ok(d) if d <= 232 => Ok(d),
            _ => Err(anyhow!("ROS_DOMAIN_ID = '{v}' must be a number in 0..=232")),
        },
    }
}

/// Why the domain's ports may be taken, for a domain whose UDP ports (from 7400 + 250 d) lie in
/// Linux's default ephemeral range 32768..=60999 (d = 102..=214): any process's outgoing socket
/// may hold one of them, and a participant that cannot bind its port is not discovered. The
/// ROS 2 documentation's advice is 0 to 101.
pub fn ephemeral_port_overlap(domain: u16) -> Option<String> {
    let first = 7400 + 250 * u32::from(domain);
    (32768..=60999).contains(&first).then(|| {
        format!(
            "ROS_DOMAIN_ID {domain} uses UDP ports from {first}, inside Linux's ephemeral range \
             (32768..=60999): another process's socket may take one and hide a node from \
             discovery; choose a domain in 0..=101"
        )
    })
}

/// Where a DDS participant joins: its domain, and whether it stays on the loopback.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DdsDomain {
    /// The ROS_DOMAIN_ID.
    pub id: u16,
    /// Only the loopback interface ([`localhost_only`]).
    pub localhost_only: bool,
}

impl DdsDomain {
    /// The process's environment: `ROS_DOMAIN_ID` and the discovery range.
    pub fn from_env() -> Result<Self> {
        Ok(DdsDomain {
            id: domain_id()?,
            localhost_only: localhost_only(),
        })
    }

    /// A DDS participant on this domain, as a ROS 2 context.
    pub fn context(self) -> Result<Context> {
        let mut builder = DomainParticipantBuilder::new(self.id);
        if self.localhost_only {
            builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]);
        }
        let participant = builder.build().context("creating the DDS participant")?;
        Context::from_domain_participant(participant).context("creating the ROS 2 context")
    }
}

/// A DDS participant for one node, on the domain the environment names
/// ([`DdsDomain::from_env`]).
pub fn make_context() -> Result<Context> {
    DdsDomain::from_env()?.context()
}

fn ros_level(level: LogLevel) -> RosLogLevel {
    match level {
        LogLevel::Debug => RosLogLevel::Debug,
        LogLevel::Info => RosLogLevel::Info,
        LogLevel::Warn => RosLogLevel::Warn,
        LogLevel::Error => RosLogLevel::Error,
        LogLevel::Fatal => RosLogLevel::Fatal,
    }
}

/// `given` (files, each with the node name its sections are matched against) without each file
/// that is given again later for the same name (a launch file that passes the package's files,
/// which the node reads by itself anyway). Loading a file again overrides every value its
/// earlier load set, so dropping the earlier load changes no parameter.
fn without_earlier_copies(given: Vec<(PathBuf, String)>) -> Vec<(PathBuf, String)> {
    let key = |(p, name): &(PathBuf, String)| {
        (
            std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()),
            name.clone(),
        )
    };
    let keys: Vec<(PathBuf, String)> = given.iter().map(key).collect();
    given
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !keys[i + 1..].contains(&keys[*i]))
        .map(|(_, g)| g)
        .collect()
}

impl<C: NodeConfig> RosNode<C> {
    /// Starts a node from the process's command line: arguments, parameters, DDS, parameter
    /// services, `/clock`, `/diagnostics`, signal handling. `default_name` is the node name
    /// unless `__node` renames it.
    pub fn init(default_name: &str) -> Result<Self> {
        let argv: Vec<String> = std::env::args().skip(1).collect();
        Self::init_from(default_name, &argv)
    }

    /// As [`Self::init`], with the arguments given.
    pub fn init_from(default_name: &str, argv: &[String]) -> Result<Self> {
        // Before any thread starts, so that every thread of the node inherits it.
        let realtime = realtime_from_env()?;
        let running = stop_on_signals()?;
        let args = args::parse(argv)?;
        let share = cell::find_share_dir();
        let fqn = args.node_fqn(default_name);

        // Parameters: the package's files (the node's defaults, matched against the name the
        // node was built with even when `__node` renames it), the user's files (matched
        // against the name it runs under), then -p.
        let built_as = match fqn.rsplit_once('/') {
            Some((ns, _)) => format!("{ns}/{default_name}"),
            None => format!("/{default_name}"),
        };
        let mut given: Vec<(PathBuf, String)> =
            crate::config::node_param_files(&share, default_name, &[])
                .into_iter()
                .map(|p| (p, built_as.clone()))
                .collect();
        given.extend(args.params_files.iter().map(|p| (p.clone(), fqn.clone())));
        let given = without_earlier_copies(given);
        let files = given
            .iter()
            .map(|(p, _)| ParamFile::load(p))
            .collect::<Result<Vec<_>, _>>()?;
        let matched: Vec<(&ParamFile, &str)> = files
            .iter()
            .zip(&given)
            .map(|(f, (_, name))| (f, name.as_str()))
            .collect();
        let loaded: WithSimTime<C> =
            params::node_params_matched(&matched, &fqn, &args.param_overrides(default_name))?;
        loaded
            .config
            .validate(&share)
            .map_err(|e| anyhow!("{fqn}: {e}"))?;
        let tree = parameters::tree(&loaded.config).map_err(|e| anyhow!("{fqn}: {e}"))?;
        let state = Arc::new(Mutex::new(ParamState {
            tree: tree.clone(),
            config: loaded.config.clone(),
            version: 0,
        }));
        let clock = Arc::new(SimClock::default());
        clock.enabled.store(loaded.use_sim_time, Ordering::SeqCst);

        // The validator tries a value on a copy; the set action applies it.
        let validator = {
            let state = state.clone();
            let share = share.clone();
            move |name: &str, value: &ParameterValue| -> Result<(), String> {
                if name == "use_sim_time" {
                    return Ok(());
                }
                let st = state
                    .lock()
                    .map_err(|_| "parameter state poisoned".to_string())?;
                // Ok(None): the value it has already (the declaration itself, or a repeated set).
                parameters::try_set::<C>(&st.tree, name, value, &share).map(|_| ())
            }
        };
        let set_action = {
            let state = state.clone();
            let clock = clock.clone();
            move |name: &str, value: &ParameterValue| -> Result<(), String> {
                if name == "use_sim_time" {
                    if let ParameterValue::Boolean(b) = value {
                        clock.enabled.store(*b, Ordering::SeqCst);
                    }
                    return Ok(());
                }
                let mut st = state
                    .lock()
                    .map_err(|_| "parameter state poisoned".to_string())?;
                let mut tree = st.tree.clone();
                parameters::set(&mut tree, name, value)?;
                let config: C = parameters::decode(&tree)?;
                if tree != st.tree {
                    st.tree = tree;
                    st.config = config;
                    st.version += 1;
                }
                Ok(())
            }
        };
        let mut options = NodeOptions::new()
            .enable_rosout(args.rosout_logs)
            .start_parameter_services(true);
        let schema = parameters::Described::of::<C>();
        for (name, value) in parameters::flatten(&tree) {
            let read_only = !C::live(&name);
            let description = ros2_client::ParameterDescription {
                description: schema.description(&name).unwrap_or_default(),
                additional_constraints: if read_only {
                    "taken at start-up (parameter files, -p); refused while the node runs".into()
                } else {
                    "can be set while the node runs".into()
                },
                read_only,
                range: schema.range(&name),
            };
            options = options
                .describe_parameter(&name, description)
                .declare_parameter(&name, value);
        }
        options = options
            .describe_parameter(
                "use_sim_time",
                ros2_client::ParameterDescription {
                    description: "Take ROS time from /clock (rosgraph_msgs/msg/Clock) instead of \
                                  the system clock."
                        .into(),
                    additional_constraints: "can be set while the node runs".into(),
                    read_only: false,
                    range: None,
                },
            )
            .parameter_validator(Box::new(validator))
            .parameter_set_action(Box::new(set_action));

        let domain = DdsDomain::from_env()?;
        let ctx = domain.context()?;
        let node_name = NodeName::new(args.namespace(), args.node_name(default_name))
            .map_err(|e| anyhow!("node name {fqn}: {e:?}"))?;
        let mut node = ctx
            .new_node(node_name, options)
            .map_err(|e| anyhow!("creating node {fqn}: {e:?}"))?;
        if loaded.use_sim_time {
            node.set_parameter("use_sim_time", ParameterValue::Boolean(true))
                .map_err(|e| anyhow!("use_sim_time: {e}"))?;
        }
        let spin = node
            .spinner()
            .map_err(|e| anyhow!("starting the spinner of {fqn}: {e:?}"))?
            .spin();
        let spinner = std::thread::Builder::new()
            .name("ros-spin".into())
            .spawn(move || {
                let _ = futures::executor::block_on(spin);
            })
            .context("starting the spinner thread")?;
        let logger = node.logging_handle();
        let mut this = RosNode {
            default_name: default_name.into(),
            fqn,
            args,
            share,
            domain,
            ctx: Some(ctx),
            node: Some(node),
            spinner: Some(spinner),
            running,
            params: state,
            seen_version: 0,
            clock,
            clock_sub: None,
            logger,
            diagnostics: None,
            refusals: Refusals::default(),
            unreadable: Unreadable::default(),
            next_report: std::time::Instant::now(),
            dds: Arc::new(DdsWatch::current()),
            doctor: Doctor {
                started: std::time::Instant::now(),
                inputs: Vec::new(),
                fragmented: Vec::new(),
                warned_readers: Default::default(),
                said: Vec::new(),
            },
        };
        if this.dds.threads().len() < 2 {
            this.warn(&format!(
                "found {} DDS threads to watch ({:?}), expected the event loop and discovery",
                this.dds.threads().len(),
                this.dds.threads()
            ));
        }
        this.dds
            .spawn(this.fqn.clone())
            .context("starting the DDS watch thread")?;
        this.clock_sub = Some(this.subscription::<Clock>("/clock", &sensor_qos())?);
        this.diagnostics =
            Some(this.publisher::<DiagnosticArray>("/diagnostics", &reliable_qos(10))?);
        let alarm = this.publisher::<DiagnosticArray>("/diagnostics", &reliable_qos(10))?;
        this.dds
            .set_alarm(this.fqn.trim_start_matches('/').to_string(), alarm);
        this.info(&format!(
            "started (domain {}, {}{}, parameters from {})",
            domain.id,
            if domain.localhost_only {
                "localhost only"
            } else {
                "all interfaces"
            },
            realtime.map_or(String::new(), |p| format!(", SCHED_FIFO priority {p}")),
            given
                .iter()
                .map(|(p, _)| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ));
        if let Some(why) = ephemeral_port_overlap(domain.id) {
            this.warn(&why);
        }
        this.debug(&format!(
            "parameters: {}",
            parameters::flatten(&tree)
                .iter()
                .map(|(name, value)| format!("{name} = {value:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        Ok(this)
    }

    fn node_mut(&mut self) -> &mut ros2_client::dds::Node {
        self.node.as_mut().expect("the node lives until shutdown")
    }

    /// The fully qualified node name.
    pub fn fqn(&self) -> &str {
        &self.fqn
    }

    /// The package share directory the parameters came from.
    pub fn share(&self) -> &Path {
        &self.share
    }

    /// A topic name after namespace expansion and remapping.
    pub fn topic(&self, name: &str) -> String {
        self.args.resolve_topic(&self.default_name, name)
    }

    fn name_of(&self, topic: &str) -> Result<Name> {
        let full = self.topic(topic);
        let (ns, base) = full.rsplit_once('/').unwrap_or(("", &full));
        Name::new(if ns.is_empty() { "/" } else { ns }, base)
            .map_err(|e| anyhow!("topic name {full}: {e:?}"))
    }

    /// A publisher of `M` on `topic` (remapped).
    pub fn publisher<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Publisher<M>> {
        let name = self.name_of(topic)?;
        let node = self.node_mut();
        let t = node
            .create_topic(&name, M::message_type_name(), qos)
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        let inner = node
            .create_publisher::<M>(&t, None)
            .map_err(|e| anyhow!("publisher on {topic}: {e:?}"))?;
        let (publisher, unpublished) = Publisher::new(inner, topic);
        self.refusals.watch(unpublished);
        if doctor::FRAGMENTED_TYPES.contains(&M::message_type_name().dds_msg_type().as_str()) {
            self.doctor.fragmented.push(self.topic(topic));
        }
        Ok(publisher)
    }

    /// A subscription to `M` on `topic` (remapped).
    pub fn subscription<M: RosMessage + 'static>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Subscription<M>> {
        let name = self.name_of(topic)?;
        self.doctor.inputs.push(doctor::Input {
            topic: self.topic(topic),
            dds_type: M::message_type_name().dds_msg_type(),
            reliable: matches!(qos.reliability, Reliability::Reliable { .. }),
        });
        let node = self.node_mut();
        let t = node
            .create_topic(&name, M::message_type_name(), qos)
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        node.create_subscription::<M>(&t, None)
            .map_err(|e| anyhow!("subscription to {topic}: {e:?}"))
    }

    /// The remote endpoints on ROS topics that the participant has discovered: (writers,
    /// readers).
    fn discovered(&self) -> (Vec<doctor::Remote>, Vec<doctor::Remote>) {
        let Some(ctx) = &self.ctx else {
            return Default::default();
        };
        let participant = ctx.domain_participant();
        let remote = |topic: &str, dds_type: &str, reliability, guid: GUID, default_reliable| {
            Some(doctor::Remote {
                topic: doctor::Remote::ros_topic(topic)?,
                dds_type: dds_type.to_string(),
                reliable: match reliability {
                    Some(policy::Reliability::BestEffort) => false,
                    Some(policy::Reliability::Reliable { .. }) => true,
                    None => default_reliable,
                },
                guid: format!("{guid:?}"),
                vendor: {
                    let p = guid.prefix.as_ref();
                    [p[0], p[1]]
                },
            })
        };
        // DDS's defaults when an endpoint does not say: writers reliable, readers best effort.
        let writers = participant
            .discovered_writers()
            .iter()
            .filter_map(|w| {
                let d = &w.publication_topic_data;
                remote(
                    &d.topic_name,
                    &d.type_name,
                    d.reliability,
                    w.writer_proxy.remote_writer_guid,
                    true,
                )
            })
            .collect();
        let readers = participant
            .discovered_readers()
            .iter()
            .filter_map(|r| {
                let d = &r.subscription_topic_data;
                remote(
                    d.topic_name(),
                    d.type_name(),
                    d.qos().reliability(),
                    r.reader_proxy.remote_reader_guid,
                    false,
                )
            })
            .collect();
        (writers, readers)
    }

    /// The hints of [`doctor`] for this report: a WARN health gains why its inputs may be
    /// silent; a new Fast DDS reader of an image topic makes the reports WARN for
    /// [`Doctor::WARN_FOR`]. New hints go to the log (stderr and `/rosout`) too. The values it
    /// adds: `fast_dds_image_readers` for a node that publishes images.
    fn diagnose(&mut self, health: &mut Health) -> Vec<KeyValue> {
        let mut values = Vec::new();
        if self.doctor.started.elapsed() < Doctor::GRACE
            || (self.doctor.fragmented.is_empty() && health.level < Level::Warn)
        {
            self.doctor.said.clear();
            if !self.doctor.fragmented.is_empty() {
                values.push(KeyValue {
                    key: "fast_dds_image_readers".into(),
                    value: "0".into(),
                });
            }
            return values;
        }
        let (writers, readers) = self.discovered();
        let mut said: Vec<String> = Vec::new();
        let profile = self.share.join("params/fastdds_rclpy.xml");
        let now = std::time::Instant::now();
        let mut fast_dds = 0;
        for reader in &readers {
            if !self.doctor.fragmented.contains(&reader.topic) {
                continue;
            }
            let Some(hint) = doctor::fragment_loss_hint(reader, &profile) else {
                continue;
            };
            fast_dds += 1;
            let first = match self.doctor.warned_readers.get(&reader.guid) {
                Some(first) => *first,
                None => {
                    self.warn(&hint);
                    self.doctor.warned_readers.insert(reader.guid.clone(), now);
                    now
                }
            };
            if now.duration_since(first) < Doctor::WARN_FOR && !said.contains(&hint) {
                said.push(hint);
            }
        }
        if !self.doctor.fragmented.is_empty() {
            values.push(KeyValue {
                key: "fast_dds_image_readers".into(),
                value: fast_dds.to_string(),
            });
        }
        if health.level >= Level::Warn {
            let use_sim_time = self.use_sim_time();
            let inputs: Vec<doctor::Input> = self
                .doctor
                .inputs
                .iter()
                .filter(|i| use_sim_time || i.topic != self.topic("/clock"))
                .cloned()
                .collect();
            let hints = doctor::input_hints(&inputs, &writers, &self.domain);
            for hint in hints.iter().filter(|h| !self.doctor.said.contains(h)) {
                self.warn(hint);
            }
            self.doctor.said.clone_from(&hints);
            said.extend(hints);
        } else {
            self.doctor.said.clear();
        }
        if !said.is_empty() {
            let said = said.join("; ");
            if health.level < Level::Warn {
                *health = Health::warn(said);
            } else {
                health.message = format!("{}; {said}", health.message);
            }
        }
        values
    }

    /// What a subscription's stream gave on `topic`: the sample, or None at the stream's end
    /// and for a sample that did not deserialize (counted per topic, and said in the next report
    /// as a refused publish is: WARN, the topic, how many, the error).
    pub fn sample<T, E: std::fmt::Display>(
        &mut self,
        topic: &str,
        received: Option<Result<T, E>>,
    ) -> Option<T> {
        match received? {
            Ok(sample) => Some(sample),
            Err(e) => {
                self.unreadable.count(topic, e.to_string());
                None
            }
        }
    }

    /// False once SIGINT or SIGTERM arrived, or the DDS threads are gone (then
    /// [`Self::shutdown`] returns the error).
    pub fn running(&self) -> bool {
        self.dds.beat();
        self.running.load(Ordering::SeqCst) && self.dds.lost.lock().is_ok_and(|l| l.is_none())
    }

    /// Whether the node follows `/clock`.
    pub fn use_sim_time(&self) -> bool {
        self.clock.enabled.load(Ordering::SeqCst)
    }

    /// Reads what arrived on `/clock`; call it in the node's loop.
    pub fn poll_clock(&mut self) {
        if let Some(sub) = &self.clock_sub {
            while let Ok(Some((c, _))) = sub.take() {
                self.clock.nanos.store(c.clock.to_nanos(), Ordering::SeqCst);
            }
        }
    }

    /// ROS time now [s]: the newest `/clock` with `use_sim_time`, else the system clock.
    pub fn now(&self) -> f64 {
        self.stamp().to_nanos() as f64 * 1e-9
    }

    /// ROS time now as a message stamp.
    pub fn stamp(&self) -> Time {
        if self.use_sim_time() {
            Time::from_nanos(self.clock.nanos.load(Ordering::SeqCst))
        } else {
            Time::now()
        }
    }

    /// The current parameters.
    pub fn config(&self) -> C {
        self.params.lock().expect("parameter state").config.clone()
    }

    /// The parameters, when they changed since the last call.
    pub fn poll_config(&mut self) -> Option<C> {
        let st = self.params.lock().expect("parameter state");
        (st.version != self.seen_version).then(|| {
            self.seen_version = st.version;
            st.config.clone()
        })
    }

    /// Hands the parameters, when they changed since the last call, to `apply`, which takes them
    /// (`Ok`: what changed, logged at info) or refuses them (`Err`: why, logged at warn; the
    /// node goes on with what it had).
    pub fn apply_config(&mut self, apply: impl FnOnce(&C) -> std::result::Result<String, String>) {
        if let Some(c) = self.poll_config() {
            match apply(&c) {
                Ok(changed) => self.info(&changed),
                Err(why) => self.warn(&why),
            }
        }
    }

    /// The node's housekeeping, every 100 ms or so: what came on `/clock`, and the parameters
    /// set since the last call handed to `state` (logged as [`Self::apply_config`] does).
    pub fn housekeeping(&mut self, state: &mut impl Reconfigure<C>) {
        self.poll_clock();
        self.apply_config(|c| state.reconfigure(c));
    }

    /// Logs to stderr and `/rosout` at `level`, if the log level lets it through.
    pub fn log(&self, level: LogLevel, msg: &str) {
        if level < self.args.log_level {
            return;
        }
        if self.args.stdout_logs {
            let t = Time::now().to_nanos() as f64 * 1e-9;
            let name = self.fqn.trim_start_matches('/');
            eprintln!(
                "[{}] [{t:.6}] [{name}]: {msg}",
                format!("{level:?}").to_uppercase()
            );
        }
        if self.args.rosout_logs {
            self.logger.rosout_raw(
                self.stamp(),
                ros_level(level),
                self.logger.base_name(),
                msg,
                file!(),
                "edge_servo",
                line!(),
            );
        }
    }

    /// Logs `msg` at level debug (see [`Self::log`]).
    pub fn debug(&self, msg: &str) {
        self.log(LogLevel::Debug, msg);
    }

    /// Logs `msg` at level info (see [`Self::log`]).
    pub fn info(&self, msg: &str) {
        self.log(LogLevel::Info, msg);
    }

    /// Logs `msg` at level warn (see [`Self::log`]).
    pub fn warn(&self, msg: &str) {
        self.log(LogLevel::Warn, msg);
    }

    /// Logs `msg` at level error (see [`Self::log`]).
    pub fn error(&self, msg: &str) {
        self.log(LogLevel::Error, msg);
    }

    /// Publishes one status on `/diagnostics`: the node's name, a level, a message, values.
    fn publish_status(&self, level: u8, message: &str, values: Vec<KeyValue>) {
        let Some(publisher) = &self.diagnostics else {
            return;
        };
        let status = DiagnosticStatus {
            level,
            name: self.fqn.trim_start_matches('/').to_string(),
            message: message.into(),
            hardware_id: "edge_servo".into(),
            values,
        };
        publisher.publish(DiagnosticArray {
            header: Header {
                stamp: self.stamp(),
                frame_id: String::new(),
            },
            status: vec![status],
        });
    }

    /// Whether a report on `/diagnostics` is due: once a second, and at once after
    /// [`Self::report_soon`].
    pub fn report_due(&self) -> bool {
        std::time::Instant::now() >= self.next_report
    }

    /// The next [`Self::report_due`] is now (something changed that must not wait).
    pub fn report_soon(&mut self) {
        self.next_report = std::time::Instant::now();
    }

    /// Publishes the node's status: its health and its typed values (one serde struct per
    /// node, `crate::nodes::*Diagnostics`, as key/value pairs). The next report is then due a
    /// second later.
    pub fn report<T: serde::Serialize>(&mut self, health: &Health, values: &T) {
        self.next_report = std::time::Instant::now() + std::time::Duration::from_secs(1);
        let (refused, total) = self.refusals.since_last();
        let (unread, unread_total) = self.unreadable.since_last();
        let mut health = health.clone();
        let hinted = self.diagnose(&mut health);
        if !refused.is_empty() || !unread.is_empty() {
            let said = refused
                .iter()
                .map(|(topic, n, why)| format!("{n} messages on {topic} not published ({why})"))
                .chain(unread.iter().map(|(topic, n, why)| {
                    format!("{n} messages on {topic} could not be read ({why})")
                }))
                .collect::<Vec<_>>()
                .join("; ");
            self.warn(&said);
            if health.level < Level::Warn {
                health = Health::warn(said);
            } else {
                health.message = format!("{}; {said}", health.message);
            }
        }
        let mut values = DiagnosticStatus::key_values(values);
        values.push(KeyValue {
            key: "messages_unpublished".into(),
            value: total.to_string(),
        });
        values.push(KeyValue {
            key: "messages_unreadable".into(),
            value: unread_total.to_string(),
        });
        values.extend(hinted);
        self.publish_status(health.level.byte(), &health.message, values);
    }

    /// Publishes the report `make` gives when one is due (see [`Self::report_due`] and
    /// [`Self::report`]); `make` runs only then.
    pub fn report_when_due<T: serde::Serialize>(&mut self, make: impl FnOnce() -> (Health, T)) {
        if self.report_due() {
            let (health, values) = make();
            self.report(&health, &values);
        }
    }

    /// Leaves the ROS graph cleanly: endpoints, node, spinner, then the participant, with a short
    /// grace so the last samples and the goodbye reach the peers. An error when the node's loop
    /// ended because its DDS threads were gone (the binary then exits with code 1).
    pub fn shutdown(mut self) -> Result<()> {
        if let Some(why) = self.dds.lost() {
            // Nothing reaches the graph any more: stderr is what is left.
            self.error(&why);
            return Err(anyhow!("{why}"));
        }
        self.dds.stop();
        self.info("shutting down");
        self.clock_sub = None;
        self.diagnostics = None;
        drop(self.node.take());
        if let Some(spinner) = self.spinner.take() {
            let _ = spinner.join();
        }
        std::thread::sleep(Duration::from_millis(100));
        drop(self.ctx.take());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unreadable_samples_are_counted_per_topic_and_said_once() {
        let mut u = Unreadable::default();
        assert_eq!(u.since_last(), (vec![], 0));
        u.count("/joint_states", "bad sequence length".into());
        u.count("/joint_states", "too short".into());
        u.count("/edge_servo/edge", "bad bool".into());
        let (new, total) = u.since_last();
        assert_eq!(total, 3);
        assert_eq!(
            new,
            [
                ("/edge_servo/edge".to_string(), 1, "bad bool".to_string()),
                ("/joint_states".to_string(), 2, "too short".to_string()),
            ]
        );
        // Said once; the total stays.
        assert_eq!(u.since_last(), (vec![], 3));
    }

    #[test]
    fn a_file_given_again_is_read_only_where_it_comes_last() {
        let dir = tempfile::tempdir().unwrap();
        let [a, b, user] = ["a.yaml", "b.yaml", "user.yaml"].map(|f| {
            let p = dir.path().join(f);
            std::fs::write(&p, "{}").unwrap();
            p
        });
        let node = |p: &PathBuf| (p.clone(), "/n".to_string());
        // As launch passes them: the package's files again, then the user's.
        let given = [&a, &b, &a, &b, &user].map(node).to_vec();
        assert_eq!(without_earlier_copies(given), [&a, &b, &user].map(node));
        // The same file by another path is the same file.
        let other = dir.path().join(".").join("a.yaml");
        assert_eq!(
            without_earlier_copies([&a, &user, &other].map(node).to_vec()),
            [&user, &other].map(node)
        );
        // Files that do not exist are compared as given (their load reports them).
        let gone = dir.path().join("gone.yaml");
        assert_eq!(
            without_earlier_copies([&gone, &a].map(node).to_vec()),
            [&gone, &a].map(node)
        );
        // A node renamed by launch: the package's file as its defaults (its built name) and
        // again for its new name; both stay.
        let both = vec![
            (a.clone(), "/n".to_string()),
            (a.clone(), "/renamed".to_string()),
        ];
        assert_eq!(without_earlier_copies(both.clone()), both);
    }

    #[test]
    fn domains_whose_ports_are_ephemeral_are_named() {
        // 101: ports from 32650, below the range; 102: 32900; 214: 60900; 215: 61150.
        for d in [0, 7, 101, 215, 232] {
            assert_eq!(ephemeral_port_overlap(d), None, "{d}");
        }
        for d in [102, 150, 214] {
            let why = ephemeral_port_overlap(d).unwrap();
            assert!(why.contains(&format!("ROS_DOMAIN_ID {d} ")), "{why}");
        }
    }

    #[test]
    fn the_dds_watch_sees_a_watched_thread_end() {
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("RustDDS watch test".into())
            .spawn(move || {
                let _ = rx.recv();
            })
            .unwrap();
        // /proc shows the first 15 bytes of a thread's name, once the thread has set it.
        let mut mine = Vec::new();
        for _ in 0..200 {
            mine = threads_named("RustDDS watch t");
            if !mine.is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(mine.len(), 1, "{mine:?}");
        let watch = DdsWatch::of(mine);
        assert_eq!(watch.check(), None);
        drop(tx);
        thread.join().unwrap();
        let why = watch.check().expect("the thread ended");
        assert!(
            why.contains("'RustDDS watch t'") && why.contains("can no longer send"),
            "{why}"
        );
    }

    #[test]
    fn a_loop_that_does_not_come_round_is_stuck_but_a_stopped_process_is_not() {
        let watch = DdsWatch::of(Vec::new());
        let s = Duration::from_secs;
        // Before the loop's first time (the node still starting): nothing to judge.
        assert_eq!(watch.stalled(s(100), s(0)), None);
        watch.beat();
        let beat = watch.epoch.elapsed();
        assert_eq!(watch.stalled(beat + s(2), s(0)), None);
        let stalled = watch.stalled(beat + s(4), s(0)).expect("stuck for 4 s");
        assert!(stalled >= s(4) && stalled < s(5), "{stalled:?}");
        // The watch itself resumed 1 s ago (the process was stopped for minutes): the loop has
        // its 3 s from then.
        assert_eq!(watch.stalled(beat + s(300), beat + s(299)), None);
        assert!(watch.stalled(beat + s(304), beat + s(299)).is_some());
        // Coming round again clears it.
        watch.beat();
        assert_eq!(watch.stalled(watch.epoch.elapsed(), s(0)), None);
    }

    #[test]
    fn a_participant_runs_an_event_loop_and_discovery_thread() {
        let before = threads_named("RustDDS");
        let participant = DomainParticipantBuilder::new(231)
            .with_only_networks([Ipv4Addr::LOCALHOST])
            .build()
            .unwrap();
        let new: Vec<String> = threads_named("RustDDS")
            .into_iter()
            .filter(|t| !before.contains(t))
            .map(|t| t.1)
            .collect();
        assert!(new.iter().any(|n| n == "RustDDS Partici"), "{new:?}");
        assert!(new.iter().any(|n| n == "RustDDS discove"), "{new:?}");
        drop(participant);
    }
}
