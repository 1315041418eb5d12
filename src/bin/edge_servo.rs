//! `edge_servo`: the command-line tool of the package (see `edge_servo --help`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use edge_servo::cell::{self, CellConfig, CellParams};
use edge_servo::config;
use edge_servo::layout::Layout;
use edge_servo::params::{self, ParamFile};
use edge_servo::plot;
use edge_servo::robot::SimRobotParams;
use edge_servo::ros::sim_bag::{SimBag, SimBagSetup};
use edge_servo::sim::{self, SimObserver, SimulationSetup};
use edge_servo::sweep;
use edge_servo::training::{self, TrackingErrors, TrainingParams};

#[derive(Parser)]
#[command(
    name = "edge_servo",
    version,
    about = "Camera-guided edge following with impedance smoothing"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The whole closed loop in one deterministic process, faster than real time: writes
    /// metrics.json, plots after the paper's figures 7 and 8, and a bag of every topic.
    Simulate(SimulateArgs),
    /// `simulate` over a grid of D and M (figure 9 of the paper, or the paper's comparison of
    /// figures 7 and 8): a table (markdown and CSV) and a plot of edge distance against
    /// acceleration.
    Sweep(SweepArgs),
    /// The cell as separate ROS 2 processes on DDS (robot, camera and the three nodes) for the
    /// reference motion's passes: records a bag of every topic, prints the same metrics as
    /// `simulate` (and `simulate`'s for comparison) and stops every process cleanly, also on
    /// Ctrl-C.
    Launch(LaunchArgs),
    /// Find the D and M (modified method) with the smallest mean distance to the edge that
    /// never hit the acceleration limit, and print the Pareto front of distance and acceleration.
    Tune(TuneArgs),
    /// Learn the joint feedforward of eq. (1) on the simulated robot and report the tracking
    /// error along the reference motion without feedforward, before and after learning.
    Learn(LearnArgs),
    /// Record topics of any type from DDS into a rosbag2 bag (MCAP), as `ros2 bag record`:
    /// every topic, or the ones named, subscribed as their publishers appear, with the QoS
    /// they offer. Ctrl-C (SIGINT) or SIGTERM closes the bag complete.
    Record(RecordArgs),
    /// Publish a rosbag2 bag with its original timing, as `ros2 bag play`, and report how late
    /// the messages left. Reads bags of other tools too (MCAP, with or without metadata.yaml).
    Play(PlayArgs),
    /// What `ros2 bag info` prints for a bag (a directory or an .mcap file).
    Info(InfoArgs),
    /// Complete a bag whose recorder was killed: rebuild each damaged file from its complete
    /// chunks (the original is kept as <file>.damaged) and write metadata.yaml.
    Repair(RepairArgs),
}

#[derive(Args)]
struct RecordArgs {
    /// The bag directory to create (it must not exist).
    #[arg(long, short = 'o', value_name = "DIR")]
    out: PathBuf,
    /// Topics to record (default: every topic).
    #[arg(value_name = "TOPIC")]
    topics: Vec<String>,
    /// With no topic named, also record hidden topics (a part of the name starts with `_`).
    #[arg(long)]
    include_hidden: bool,
    /// Chunk compression: none (rosbag2's default), zstd or lz4.
    #[arg(long, default_value = "none")]
    compression: String,
    /// Log times from /clock (the bag of nodes on simulated time in that time).
    #[arg(long)]
    use_sim_time: bool,
    /// Print only the summary at the end.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct PlayArgs {
    /// The bag: a rosbag2 directory or an .mcap file.
    #[arg(value_name = "DIR")]
    bag: PathBuf,
    /// Speed factor (2: twice as fast).
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Start over at the end, until Ctrl-C.
    #[arg(long = "loop")]
    looped: bool,
    /// Publish /clock (rosgraph_msgs/msg/Clock) in the bag's time at HZ (--clock=HZ, default
    /// 100) and before every message, for nodes run with -p use_sim_time:=true.
    #[arg(long, value_name = "HZ", num_args = 0..=1, default_missing_value = "100", require_equals = true)]
    clock: Option<f64>,
    /// Play only these topics.
    #[arg(long, value_name = "TOPIC", num_args = 1..)]
    topics: Vec<String>,
    /// Publish topic FROM as TO.
    #[arg(long, value_name = "FROM:=TO", num_args = 1..)]
    remap: Vec<String>,
    /// Wait this long before the first message [s].
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    delay: f64,
    /// Before starting, wait until every played topic has a subscriber, at most S seconds
    /// (--wait-for-subscribers=S, default 10), then 0.3 s (1 s if a topic is best effort) for
    /// the subscribers to match the player.
    #[arg(long, value_name = "S", num_args = 0..=1, default_missing_value = "10", require_equals = true)]
    wait_for_subscribers: Option<f64>,
    /// Print only the report at the end.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct RepairArgs {
    /// The bag directory (its .mcap files and metadata.yaml are rewritten there).
    #[arg(value_name = "DIR")]
    bag: PathBuf,
}

#[derive(Args)]
struct InfoArgs {
    /// The bag: a rosbag2 directory or an .mcap file.
    #[arg(value_name = "DIR")]
    bag: PathBuf,
}

/// Where the parameters come from, shared by the subcommands.
#[derive(Args, Clone)]
struct ParamArgs {
    /// Package share directory (default: found from the install layout or the source tree).
    #[arg(long)]
    share: Option<PathBuf>,
    /// Extra ROS parameter files, applied after the package's own, in order.
    #[arg(long = "params", value_name = "FILE")]
    params: Vec<PathBuf>,
    /// Parameter overrides name:=value, applied last.
    #[arg(short = 'p', value_name = "NAME:=VALUE")]
    overrides: Vec<String>,
}

impl ParamArgs {
    fn share(&self) -> PathBuf {
        self.share.clone().unwrap_or_else(cell::find_share_dir)
    }

    /// The package's files for `node_file` (if any) plus the user's, loaded.
    fn files(&self, node_file: Option<&str>) -> Result<Vec<ParamFile>> {
        let share = self.share();
        let mut paths = cell::default_param_files(&share);
        if let Some(f) = node_file {
            paths.push(share.join("params").join(f));
        }
        paths.extend(self.params.iter().cloned());
        paths
            .iter()
            .map(|p| ParamFile::load(p).map_err(anyhow::Error::from))
            .collect()
    }

    fn overrides(&self) -> Result<Vec<(String, serde_yaml_ng::Value)>> {
        self.overrides
            .iter()
            .map(|o| params::parse_override(o).map_err(anyhow::Error::from))
            .collect()
    }

    fn cell(&self) -> Result<CellConfig> {
        let files = self.files(None)?;
        let p: CellParams = params::node_params(&files, "/edge_servo", &[])?;
        CellConfig::from_params(&p, &self.share()).context("building the cell")
    }
}

#[derive(Args)]
struct LearnArgs {
    #[command(flatten)]
    params: ParamArgs,
    /// Passes of the reference motion in the evaluation.
    #[arg(long, default_value_t = 4)]
    passes: usize,
    /// Training runs (each refits on all logs so far).
    #[arg(long, default_value_t = 2)]
    iterations: usize,
    /// Length of one training run [s].
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// Preview horizon n_d [cycles].
    #[arg(long, default_value_t = 15)]
    n_d: usize,
    /// Gains before learning: preview by this many cycles.
    #[arg(long, default_value_t = 5)]
    initial_delay_cycles: usize,
    /// Where to write the learned gains (a joint_feedforward parameter file).
    #[arg(long, default_value = "out/learn/joint_feedforward.yaml")]
    out: PathBuf,
    /// Print the full outcome as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Clone)]
struct SimulateArgs {
    #[command(flatten)]
    params: ParamArgs,
    /// Layout file (default: sim_camera's `layout` parameter).
    #[arg(long)]
    layout: Option<PathBuf>,
    /// Filter method of the edge-normal axis: explicit, impedance (3.1) or modified (3.2).
    #[arg(long)]
    method: Option<String>,
    /// D of the edge-normal axis (base x) [s].
    #[arg(long = "D", value_name = "S")]
    d: Option<f64>,
    /// M of the edge-normal axis (base x) [s^2].
    #[arg(long = "M", value_name = "S2")]
    m: Option<f64>,
    /// Passes of the reference motion (a pass is one way).
    #[arg(long, default_value_t = 4)]
    passes: usize,
    /// Time edge extraction and messaging take after an image is published [s].
    #[arg(long, default_value_t = 0.003)]
    processing_latency: f64,
    /// Output directory.
    #[arg(long, default_value = "out/simulate")]
    out: PathBuf,
    /// Print metrics.json to stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Do not write the bag (DIR/bag).
    #[arg(long)]
    no_bag: bool,
    /// Chunk compression of the bag `simulate` writes: none, zstd or lz4.
    #[arg(long, default_value = "none", value_name = "C")]
    bag_compression: String,
    /// Faults to inject, a comma-separated list (times after the cell's first joint state):
    /// `stall:NODE@T+D` (NODE handles nothing from T to T + D, what arrives queues up to its DDS
    /// history depth; sim_joint_state stalled pauses the world), `loss:TOPIC=P%` (each message
    /// lost with probability P), `late:TOPIC=D[/P%]` (delivered D later), `seed=N`. TOPIC:
    /// joint_states, image_raw, camera_info, edge, desired_trajectory, commands. Example:
    /// stall:impedance_trajectory@2s+150ms,loss:image_raw=10%. `launch` injects the stalls live
    /// (SIGSTOP, then SIGCONT).
    #[arg(long, value_name = "SPEC")]
    faults: Option<edge_servo::faults::FaultPlan>,
}

#[derive(Args)]
struct SweepArgs {
    #[command(flatten)]
    sim: SimulateArgs,
    /// `figure9`: the modified method over D in {0.02, 0.06, 0.2} s and M in {0.0001, 0.001,
    /// 0.01} s^2; `paper`: explicit and both methods at the paper's three settings.
    #[arg(long, default_value = "figure9")]
    grid: String,
    /// Parallel runs (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
}

#[derive(Args)]
struct LaunchArgs {
    #[command(flatten)]
    sim: SimulateArgs,
    /// Do not run `simulate` for comparison.
    #[arg(long)]
    no_compare: bool,
    /// Trace the nodes' timing and report the latency from an image's arrival to the command
    /// that used it, the jitter of the command period and each node's CPU use.
    #[arg(long)]
    trace: bool,
    /// Run the nodes under SCHED_FIFO at this priority (1..=99; needs CAP_SYS_NICE), as a
    /// production cell would.
    #[arg(long, value_name = "PRIORITY")]
    realtime: Option<i32>,
    /// Run the nodes on the system clock, the simulated robot running the cycles it missed at
    /// once after it stalls (the old way). By default the robot is the cell's clock (/clock,
    /// its world pauses when it stalls) and the nodes run with use_sim_time.
    #[arg(long)]
    wall_clock: bool,
    /// Start NODE with COMMAND before its executable, as launch_ros's `prefix` (split on
    /// whitespace; it must exec the node in its own process), for example `--prefix
    /// 'sim_camera=ip netns exec cam'` to run it on another (network namespace) host, or
    /// `taskset -c 1`. Repeatable.
    #[arg(long, value_name = "NODE=COMMAND", value_parser = parse_prefix)]
    prefix: Vec<(String, Vec<String>)>,
    /// Do not record TOPIC in the bag (repeatable), as `ros2 bag record --exclude-topics`.
    /// With the camera on another host, `--exclude-topic /camera/image_raw` keeps the images
    /// off the network: RustDDS sends each 640 x 480 image as about a thousand small datagrams,
    /// which doubles the cell's CPU use (see the README).
    #[arg(long, value_name = "TOPIC")]
    exclude_topic: Vec<String>,
}

/// `NODE=COMMAND` of `launch --prefix`.
fn parse_prefix(s: &str) -> std::result::Result<(String, Vec<String>), String> {
    let (node, command) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}': expected NODE=COMMAND"))?;
    let node = node.trim();
    if !edge_servo::ros::launch::NODES.contains(&node) {
        return Err(format!(
            "'{node}' is not a node of the cell ({})",
            edge_servo::ros::launch::NODES.join(", ")
        ));
    }
    let words: Vec<String> = command.split_whitespace().map(str::to_owned).collect();
    if words.is_empty() {
        return Err(format!("'{s}': the command for {node} is empty"));
    }
    Ok((node.to_owned(), words))
}

#[derive(Args)]
struct TuneArgs {
    #[command(flatten)]
    sim: SimulateArgs,
    /// Tune on the edge seen in a recorded bag (its /edge_servo/edge) instead of the layout.
    #[arg(long, value_name = "DIR")]
    bag: Option<PathBuf>,
    /// Parallel verification runs (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Learn(args) => learn(args),
        Command::Simulate(args) => simulate(args),
        Command::Sweep(args) => sweep_cmd(args),
        Command::Tune(args) => tune(args),
        Command::Launch(args) => launch(args),
        Command::Record(args) => record(args),
        Command::Play(args) => play(args),
        Command::Info(args) => {
            print!("{}", edge_servo::bag::info(&args.bag)?);
            Ok(())
        }
        Command::Repair(args) => repair(args),
    }
}

fn compression(name: &str) -> Result<edge_servo::bag::ChunkCompression> {
    use edge_servo::bag::ChunkCompression;
    match name {
        "none" | "" => Ok(ChunkCompression::None),
        "zstd" => Ok(ChunkCompression::Zstd),
        "lz4" => Ok(ChunkCompression::Lz4),
        other => anyhow::bail!("compression `{other}`: expected none, zstd or lz4"),
    }
}

fn qos_summary(offered: &[edge_servo::bag::QosProfile]) -> String {
    let mut kinds: Vec<String> = offered
        .iter()
        .map(|q| format!("{}, {}", q.reliability.as_str(), q.durability.as_str()))
        .collect();
    kinds.dedup();
    kinds.join("; ")
}

fn dds_setting() -> String {
    format!(
        "ROS_DOMAIN_ID {}, {}",
        edge_servo::ros::node::domain_id().unwrap_or(0),
        if edge_servo::ros::node::localhost_only() {
            "localhost only"
        } else {
            "all interfaces"
        }
    )
}

fn record(args: RecordArgs) -> Result<()> {
    use edge_servo::ros::record::{self, RecordEvent, RecordOptions};
    // Before any thread starts: the signals go to one thread, never to DDS's.
    let running = edge_servo::ros::node::stop_on_signals()?;
    let options = RecordOptions {
        topics: args.topics.clone(),
        include_hidden: args.include_hidden,
        compression: compression(&args.compression)?,
        use_sim_time: args.use_sim_time,
        ..RecordOptions::new(&args.out)
    };
    if !args.quiet {
        eprintln!(
            "recording {} into {} ({}); Ctrl-C stops",
            if args.topics.is_empty() {
                "every topic".to_string()
            } else {
                args.topics.join(" ")
            },
            args.out.display(),
            dds_setting()
        );
    }
    let quiet = args.quiet;
    let report = record::record(&options, &running, &mut |e| match e {
        RecordEvent::Subscribed {
            topic,
            type_name,
            offered,
            known_type,
        } if !quiet => eprintln!(
            "  subscribed to {topic} ({type_name}{}; {})",
            if known_type {
                ""
            } else {
                ", definition unknown"
            },
            qos_summary(&offered)
        ),
        RecordEvent::Warning(w) => eprintln!("warning: {w}"),
        _ => {}
    })
    .with_context(|| format!("recording into {}", args.out.display()))?;
    let mib = report.bytes() as f64 / (1024.0 * 1024.0);
    println!(
        "recorded {} ({mib:.1} MiB) on {} in {:.1} s ({:.1} MiB/s) into {}; {} lost",
        count(report.messages(), "message"),
        count(report.topics.len() as u64, "topic"),
        report.wall_s,
        mib / report.wall_s.max(1e-9),
        args.out.display(),
        report.lost()
    );
    for t in &report.topics {
        let lost = if t.lost > 0 {
            format!(", {} lost", t.lost)
        } else {
            String::new()
        };
        println!(
            "  {}: {} messages ({}{lost})",
            t.name, t.messages, t.type_name
        );
    }
    Ok(())
}

fn play(args: PlayArgs) -> Result<()> {
    use edge_servo::ros::play::{self, PlayEvent, PlayOptions};
    let running = edge_servo::ros::node::stop_on_signals()?;
    let remaps = args
        .remap
        .iter()
        .map(|r| play::parse_remap(r))
        .collect::<Result<Vec<_>, _>>()?;
    if !(args.delay.is_finite() && (0.0..=1e6).contains(&args.delay)) {
        anyhow::bail!("--delay {}: expected seconds from 0 to 1e6", args.delay);
    }
    let wait = match args.wait_for_subscribers {
        Some(s) if s.is_finite() && (0.0..=1e6).contains(&s) => {
            Some(std::time::Duration::from_secs_f64(s))
        }
        Some(s) => anyhow::bail!("--wait-for-subscribers {s}: expected seconds from 0 to 1e6"),
        None => None,
    };
    let options = PlayOptions {
        rate: args.rate,
        looped: args.looped,
        clock_hz: args.clock,
        topics: args.topics.clone(),
        remaps,
        delay: std::time::Duration::from_secs_f64(args.delay),
        wait_for_subscribers: wait,
        ..PlayOptions::new(&args.bag)
    };
    let quiet = args.quiet;
    if !quiet {
        eprintln!(
            "playing {} ({}); Ctrl-C stops",
            args.bag.display(),
            dds_setting()
        );
    }
    let report = play::play(&options, &running, &mut |e| match e {
        PlayEvent::Topic {
            bag_topic,
            published_as,
            type_name,
            reliable,
            transient_local,
        } if !quiet => eprintln!(
            "  {bag_topic}{} ({type_name}; {}, {})",
            if published_as != bag_topic {
                format!(" as {published_as}")
            } else {
                String::new()
            },
            if reliable { "reliable" } else { "best effort" },
            if transient_local {
                "transient local"
            } else {
                "volatile"
            }
        ),
        PlayEvent::Subscribers { missing } if !missing.is_empty() => {
            eprintln!("warning: no subscriber on {}", missing.join(", "))
        }
        PlayEvent::Loop(n) if n > 0 && !quiet => eprintln!("  loop {}", n + 1),
        PlayEvent::Warning(w) => eprintln!("warning: {w}"),
        _ => {}
    })
    .with_context(|| format!("playing {}", args.bag.display()))?;
    println!(
        "played {} on {} in {:.2} s (bag {:.2} s, rate {}, {}){}",
        count(report.messages(), "message"),
        count(report.published.len() as u64, "topic"),
        report.wall_s,
        report.bag_s,
        args.rate,
        count(report.loops, "loop"),
        if report.interrupted {
            ", interrupted"
        } else {
            ""
        }
    );
    if let Some(t) = report.timing {
        println!(
            "  timing error (lateness against the bag's timing, {} messages): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            t.count,
            t.p50_s * 1e3,
            t.p99_s * 1e3,
            t.max_s * 1e3
        );
    }
    if report.clock_messages > 0 {
        println!("  /clock: {} messages", report.clock_messages);
    }
    if report.failed > 0 || report.skipped > 0 {
        println!(
            "  {} messages not delivered (a reliable subscriber stopped acknowledging), {} skipped",
            report.failed, report.skipped
        );
    }
    for (topic, n) in &report.published {
        println!("  {topic}: {n}");
    }
    Ok(())
}

fn repair(args: RepairArgs) -> Result<()> {
    let report = edge_servo::bag::repair(&args.bag)
        .with_context(|| format!("repairing {}", args.bag.display()))?;
    for f in &report.files {
        match &f.backup {
            Some(backup) => println!(
                "{}: rebuilt with {} messages (the damaged original is {})",
                f.path.display(),
                f.message_count,
                backup.display()
            ),
            None => println!(
                "{}: complete, {} messages, left as it was",
                f.path.display(),
                f.message_count
            ),
        }
        for d in &f.damage {
            println!("  lost: {d}");
        }
    }
    println!(
        "wrote {} ({} on {})",
        args.bag.join(edge_servo::bag::METADATA_FILE).display(),
        count(report.metadata.message_count, "message"),
        count(
            report.metadata.topics_with_message_count.len() as u64,
            "topic"
        )
    );
    Ok(())
}

/// The summary of a run's metrics, as `simulate` and `launch` print it.
fn print_metrics(m: &edge_servo::metrics::Metrics) {
    println!(
        "  mean distance to the edge: desired {:.2} mm, actual {:.2} mm (max {:.2} mm)",
        m.mean_edge_distance_desired_m * 1e3,
        m.mean_edge_distance_actual_m * 1e3,
        m.max_edge_distance_actual_m * 1e3
    );
    println!(
        "  tracking error (actual - desired): mean {:.3} mm, max {:.3} mm",
        m.mean_tracking_error_m * 1e3,
        m.max_tracking_error_m * 1e3
    );
    println!(
        "  peak desired acceleration {:.2} m/s^2 (x {:.2}), acceleration-limit hits {}, lag {:.3} s",
        m.peak_cartesian_accel_desired_mps2,
        m.peak_cartesian_accel_desired_x_mps2,
        m.accel_limit_hits,
        m.lag_s
    );
    let fmt = |a: [f64; 6]| a.map(|a| format!("{a:.1}")).join(", ");
    println!(
        "  peak joint command acceleration [rad/s^2]: {}",
        fmt(m.peak_joint_accel_command_radps2)
    );
    if m.peak_joint_accel_taken_radps2 != m.peak_joint_accel_command_radps2 {
        println!(
            "  ... as the robot took them (a late answer repeats the last command): {}",
            fmt(m.peak_joint_accel_taken_radps2)
        );
    }
}

fn launch(args: LaunchArgs) -> Result<()> {
    // Before any thread starts: the signals go to one thread, never to DDS's.
    let running = edge_servo::ros::node::stop_on_signals()?;
    let mut sim_args = args.sim.clone();
    sim_args.out = out_dir(&args.sim, "launch");
    let setup = simulation_setup(&sim_args)?;
    let share = sim_args.params.share();
    let out = &sim_args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // What differs from the package's files, for every node.
    let (mut overrides_text, _) = override_file(&sim_args.params)?;
    let f = &setup.trajectory.trajectory.filter;
    overrides_text = format!(
        "{overrides_text}\n# edge_servo launch: layout, method, D and M of this run\n\
         sim_camera:\n  ros__parameters:\n    layout: {}\n\
         impedance_trajectory:\n  ros__parameters:\n    method: {}\n    D: {:?}\n    M: {:?}\n",
        setup.camera.layout, f.method, f.d, f.m
    );
    let override_path = out.join("launch_parameters.yaml");
    std::fs::write(&override_path, &overrides_text)?;
    let mut param_files = sim_args.params.params.clone();
    param_files.push(override_path.clone());
    let cell = CellConfig::from_params(&setup.trajectory.cell, &share)?;
    let t = &setup.trajectory.trajectory;
    let run_time = t.start_delay + setup.passes as f64 * cell.reference.pass_duration() + 0.3;
    let opts = edge_servo::ros::launch::LaunchOptions {
        bin_dir: std::env::current_exe()?
            .parent()
            .context("the directory of edge_servo")?
            .to_path_buf(),
        out: out.clone(),
        param_files,
        overrides: Default::default(),
        run_time,
        startup_timeout: 20.0,
        trace: args.trace,
        realtime: args.realtime,
        prefix: args.prefix.iter().cloned().collect(),
        wall_clock: args.wall_clock,
        faults: setup.faults.clone(),
        exclude_topics: args.exclude_topic.clone(),
    };
    if args.trace {
        let _ = std::fs::remove_dir_all(out.join("trace"));
    }
    let domain = std::env::var("ROS_DOMAIN_ID").unwrap_or_else(|_| "0".into());
    println!(
        "launching the cell on ROS_DOMAIN_ID {domain}: {} ({} passes, {:.1} s); logs in {}",
        edge_servo::ros::launch::NODES.join(", "),
        setup.passes,
        run_time,
        out.join("logs").display()
    );
    let bar = progress_bar("running", sim_args.quiet || sim_args.json);
    let started = std::time::Instant::now();
    let run = edge_servo::ros::launch::run(&opts, &running, &mut |f| {
        if let Some(b) = &bar {
            b.set_position((f * 1000.0) as u64);
        }
    })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let wall = started.elapsed().as_secs_f64();
    let (mut metrics, report) = edge_servo::ros::launch::metrics_from_bag(
        &run.bag,
        &cell,
        &setup.layout,
        &setup.trajectory.trajectory,
        setup.passes,
    )?;
    metrics.wall_s = wall;
    let metrics_file = out.join("metrics.json");
    std::fs::write(
        &metrics_file,
        serde_json::to_string_pretty(&metrics)? + "\n",
    )?;
    // What the nodes reported and how they ended, for scripts and tests.
    let launch_file = out.join("launch.json");
    let exits: std::collections::BTreeMap<&str, Option<i32>> =
        run.exits.iter().map(|(n, c)| (n.as_str(), *c)).collect();
    std::fs::write(
        &launch_file,
        serde_json::to_string_pretty(&serde_json::json!({
            "report": report,
            "exits": exits,
            "interrupted": run.interrupted,
            "faults": setup.faults,
        }))? + "\n",
    )?;
    if sim_args.json {
        println!("{}", serde_json::to_string_pretty(&metrics)?);
    } else {
        println!(
            "{} D = {} s, M = {} s^2, {}: {} passes over DDS in real time ({:.1} s){}",
            metrics.method,
            metrics.d,
            metrics.m,
            metrics.layout,
            setup.passes,
            wall,
            if run.interrupted { ", interrupted" } else { "" }
        );
        print_metrics(&metrics);
        if let Some(c) = report.command {
            println!(
                "  command stage: {} cycles answered from a fresh trajectory, {} bridged from the \
                 preview, {} controlled stops ({} cycles stopping or stopped), {} holds after \
                 missed answers ({} cycles held); the guard acted in {}",
                c.fresh,
                c.bridged,
                c.stops,
                c.stopping + c.stopped,
                c.holds,
                c.holding,
                c.guard_acted
            );
        }
        if let Some(t) = report.trajectory {
            if t.stops + t.resyncs > 0 {
                println!(
                    "  trajectory: {} stops along the reference (edge lost), {} resumptions, {} \
                     re-synchronisations to the robot at rest",
                    t.stops, t.resumes, t.resyncs
                );
            }
        }
        if let Some(r) = report.robot {
            println!(
                "  the robot missed an answer (held its last command) in {} of {} cycles \
                 ({:.1} %; {} of them while it caught up after stalling itself); it woke for its \
                 own cycles up to {:.0} ms late (p99 {:.0} ms){}{}",
                r.cycles_without_command,
                r.cycles_commanded,
                100.0 * r.held_fraction(),
                r.cycles_without_command_catching_up,
                r.wake_late_max_s * 1e3,
                r.wake_late_p99_s * 1e3,
                if r.world_pauses > 0 {
                    format!(
                        "; its world paused {} times ({:.0} ms in all)",
                        r.world_pauses,
                        r.world_paused_s * 1e3
                    )
                } else {
                    String::new()
                },
                r.verdict(setup.trajectory.trajectory.filter.cycle_time)
                    .map_or(String::new(), |v| format!(". {v}"))
            );
        }
        let exits: Vec<String> = run
            .exits
            .iter()
            .map(|(n, c)| {
                format!(
                    "{n} {}",
                    c.map_or("killed".to_string(), |c| format!("exit {c}"))
                )
            })
            .collect();
        println!("  nodes stopped: {}", exits.join(", "));
        println!(
            "  {} messages in {} (edge_servo info {}), metrics in {}",
            run.messages,
            run.bag.display(),
            run.bag.display(),
            metrics_file.display()
        );
    }
    if args.trace {
        let report = edge_servo::ros::trace::analyse(
            &out.join("trace"),
            setup.trajectory.trajectory.filter.cycle_time,
        )?;
        let ms = |w: &edge_servo::ros::timing::Window, p: f64| {
            w.percentile(p)
                .map_or("-".into(), |v| format!("{:.2} ms", v * 1e3))
        };
        println!(
            "  latency, image arrival at edge_extractor to its first command leaving joint_feedforward ({} images): median {}, p99 {}",
            report.latency.count(),
            ms(&report.latency, 50.0),
            ms(&report.latency, 99.0)
        );
        println!(
            "  command period deviation from {:.0} ms ({} periods): median {}, p99 {}",
            setup.trajectory.trajectory.filter.cycle_time * 1e3,
            report.period_deviation.count(),
            ms(&report.period_deviation, 50.0),
            ms(&report.period_deviation, 99.0)
        );
        let cpu: Vec<String> = run
            .cpu
            .iter()
            .map(|(n, c)| format!("{n} {c:.1} %"))
            .collect();
        println!("  CPU use (% of one core): {}", cpu.join(", "));
    }
    if !args.no_compare {
        let sim = sim::run(&setup, &share, &mut sim::NoObserver)?;
        let (a, b) = (
            metrics.mean_edge_distance_actual_m,
            sim.metrics.mean_edge_distance_actual_m,
        );
        println!(
            "  simulate, same layout, parameters{}: mean distance actual {:.2} mm; launch / simulate = {:.2}",
            if setup.faults.is_empty() { "" } else { " and faults" },
            b * 1e3,
            a / b
        );
    }
    // Every node must have left cleanly.
    let failed: Vec<String> = run
        .exits
        .iter()
        .filter(|(_, c)| *c != Some(0))
        .map(|(n, c)| {
            format!(
                "{n} ({})",
                c.map_or("killed".into(), |c| format!("exit {c}"))
            )
        })
        .collect();
    if !failed.is_empty() {
        anyhow::bail!(
            "not every node exited cleanly: {}; logs in {}",
            failed.join(", "),
            out.join("logs").display()
        );
    }
    Ok(())
}

fn jobs(requested: Option<usize>) -> usize {
    requested.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

fn sweep_cmd(mut args: SweepArgs) -> Result<()> {
    args.sim.out = out_dir(&args.sim, "sweep");
    let setup = simulation_setup(&args.sim)?;
    let share = args.sim.params.share();
    let variants = match args.grid.as_str() {
        "figure9" => sweep::figure9_variants(),
        "paper" => sweep::paper_variants(),
        other => anyhow::bail!("--grid {other}: expected figure9 or paper"),
    };
    std::fs::create_dir_all(&args.sim.out)
        .with_context(|| format!("creating {}", args.sim.out.display()))?;
    let started = std::time::Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = variants.len();
    let results = sweep::run_all(&setup, &share, &variants, jobs(args.jobs), &|_, v| {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        if !args.sim.quiet {
            eprintln!("[{n}/{total}] {}", v.label());
        }
    });
    let mut rows = Vec::new();
    for (v, r) in variants.iter().zip(results) {
        rows.push(r.with_context(|| format!("run {}", v.label()))?);
    }
    let md = sweep::markdown(&rows);
    std::fs::write(args.sim.out.join("sweep.md"), &md)?;
    std::fs::write(args.sim.out.join("sweep.csv"), sweep::csv(&rows))?;
    let png = args.sim.out.join("sweep.png");
    let title = format!(
        "{} grid, layout {} (x limit from the joint limits)",
        args.grid, rows[0].layout
    );
    if let Err(e) = plot::tradeoff(&png, &rows, None, &title) {
        eprintln!("warning: {e}");
    }
    print!("{md}");
    println!(
        "{} runs in {:.1} s; wrote {}/sweep.md, sweep.csv, sweep.png",
        rows.len(),
        started.elapsed().as_secs_f64(),
        args.sim.out.display()
    );
    Ok(())
}

/// The output directory of a subcommand: `--out`, or `out/<name>` when it was left at the
/// default.
fn out_dir(args: &SimulateArgs, name: &str) -> PathBuf {
    if args.out == std::path::Path::new("out/simulate") {
        PathBuf::from("out").join(name)
    } else {
        args.out.clone()
    }
}

fn tune(mut args: TuneArgs) -> Result<()> {
    args.sim.out = out_dir(&args.sim, "tune");
    let setup = simulation_setup(&args.sim)?;
    let share = args.sim.params.share();
    let limit = setup.trajectory.trajectory.max_acceleration[0];
    let observed = match &args.bag {
        Some(dir) => {
            let e = sweep::ObservedEdge::from_bag(dir)?;
            if e.len() < 100 {
                anyhow::bail!(
                    "{}: only {} mm of edge seen in /edge_servo/edge; record a run first",
                    dir.display(),
                    e.len()
                );
            }
            Some(e)
        }
        None => None,
    };
    let layout_edge = setup.layout.edge().clone();
    let edge = |y: f64| match &observed {
        Some(e) => e.x_at(y),
        None => layout_edge.x_at(y),
    };
    let source = match &args.bag {
        Some(d) => format!("edge observed in {}", d.display()),
        None => format!("layout {}", sim::layout_label(&setup.layout)),
    };
    let log_grid = |lo: f64, hi: f64, n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
            .collect()
    };
    // Coarse grid on the desired path with an ideal camera, then a finer one around the best.
    let mut candidates = Vec::new();
    for d in log_grid(0.005, 0.5, 13) {
        for m in log_grid(1e-5, 0.05, 13) {
            candidates.push(sweep::evaluate_desired_path(&setup, &share, &edge, d, m)?);
        }
    }
    let feasible = |c: &&sweep::Candidate| c.limit_hits == 0;
    let best = candidates
        .iter()
        .filter(feasible)
        .min_by(|a, b| a.mean_distance_m.total_cmp(&b.mean_distance_m))
        .copied()
        .context("no D, M in the grid keeps the desired path within the acceleration limit")?;
    for d in log_grid(best.d / 1.5, best.d * 1.5, 7) {
        for m in log_grid(best.m / 1.8, best.m * 1.8, 7) {
            candidates.push(sweep::evaluate_desired_path(&setup, &share, &edge, d, m)?);
        }
    }
    let best = candidates
        .iter()
        .filter(feasible)
        .min_by(|a, b| a.mean_distance_m.total_cmp(&b.mean_distance_m))
        .copied()
        .expect("the coarse best is still there");
    let front = sweep::pareto_front(&candidates);
    std::fs::create_dir_all(&args.sim.out)
        .with_context(|| format!("creating {}", args.sim.out.display()))?;
    let mut csv =
        String::from("D_s,M_s2,mean_edge_distance_m,peak_filter_accel_x_mps2,limit_hits,pareto\n");
    for c in &candidates {
        csv += &format!(
            "{},{},{:.6},{:.4},{},{}\n",
            c.d,
            c.m,
            c.mean_distance_m,
            c.peak_accel_x_mps2,
            c.limit_hits,
            front.contains(c)
        );
    }
    let csv_file = args.sim.out.join("tune.csv");
    std::fs::write(&csv_file, csv).with_context(|| format!("writing {}", csv_file.display()))?;
    println!(
        "Pareto front of the modified method (desired path, ideal camera, {source}, x limit {limit} m/s^2):"
    );
    println!(
        "| D [s] | M [s^2] | mean edge distance [mm] | peak filter accel. x [m/s^2] | limit hits |"
    );
    println!("|---|---|---|---|---|");
    for c in &front {
        println!(
            "| {:.4} | {:.2e} | {:.2} | {:.2} | {} |",
            c.d,
            c.m,
            c.mean_distance_m * 1e3,
            c.peak_accel_x_mps2,
            c.limit_hits
        );
    }
    // Verify the choice in the full closed loop (camera, extraction, feedforward, robot).
    let variant = sweep::Variant {
        method: edge_servo::impedance::Method::Modified,
        d: (best.d * 1e4).round() / 1e4,
        m: (best.m * 1e7).round() / 1e7,
    };
    let results = sweep::run_all(
        &setup,
        &share,
        std::slice::from_ref(&variant),
        jobs(args.jobs),
        &|_, _| {},
    );
    let verified = results.into_iter().next().expect("one run")?;
    println!();
    println!(
        "Best without a limit hit: D = {} s, M = {} s^2: mean edge distance {:.2} mm on the desired path; \
         closed loop: desired {:.2} mm, actual {:.2} mm, peak x acceleration {:.2} m/s^2, {} limit hits.",
        variant.d,
        variant.m,
        best.mean_distance_m * 1e3,
        verified.mean_edge_distance_desired_m * 1e3,
        verified.mean_edge_distance_actual_m * 1e3,
        verified.peak_cartesian_accel_desired_x_mps2,
        verified.accel_limit_hits
    );
    println!(
        "All {} candidates: {}",
        candidates.len(),
        csv_file.display()
    );
    println!(
        "Use it: edge_servo simulate --method modified --D {} --M {}   (or ros2 param set /impedance_trajectory D \"[{}, 0.0, 0.0]\")",
        variant.d, variant.m, variant.d
    );
    Ok(())
}

/// The command line's `-p` overrides as a parameter file for every node, refusing names no node
/// has.
fn override_file(params: &ParamArgs) -> Result<(String, ParamFile)> {
    let overrides = params.overrides()?;
    for (name, _) in &overrides {
        if config::node_with_parameter(name).is_none() {
            anyhow::bail!("-p {name}: no node of the cell has a parameter '{name}'");
        }
    }
    Ok(config::wildcard_file(&overrides)?)
}

/// Loads the five nodes' parameters and the layout the way the nodes do, then applies the
/// command line's layout, method, D and M.
fn simulation_setup(args: &SimulateArgs) -> Result<SimulationSetup> {
    let share = args.params.share();
    let (_, overrides) = override_file(&args.params)?;
    let mut setup = SimulationSetup::load(
        &share,
        &args.params.params,
        std::slice::from_ref(&overrides),
        args.passes,
        args.processing_latency,
    )?;
    let filter = &mut setup.trajectory.trajectory.filter;
    if let Some(m) = &args.method {
        filter.method = m.parse()?;
    }
    if let Some(d) = args.d {
        filter.d[0] = d;
    }
    if let Some(m) = args.m {
        filter.m[0] = m;
    }
    setup.trajectory.trajectory.validate()?;
    if let Some(f) = &args.faults {
        setup.faults = f.clone();
    }
    if let Some(f) = &args.layout {
        setup.camera.layout = std::fs::canonicalize(f)
            .with_context(|| format!("layout {}", f.display()))?
            .display()
            .to_string();
        setup.layout = Layout::load(&setup.camera.layout)?;
    }
    Ok(setup)
}

/// A progress bar of 1000 steps with `what` in front, unless `hidden`.
fn progress_bar(what: &str, hidden: bool) -> Option<indicatif::ProgressBar> {
    (!hidden).then(|| {
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{what} [{{bar:40}}] {{percent:>3}}% {{elapsed}}"
            ))
            .expect("template")
            .progress_chars("=> "),
        );
        bar
    })
}

/// A progress bar for runs that take more than a moment.
struct Progress(Option<indicatif::ProgressBar>);

impl SimObserver for Progress {
    fn progress(&mut self, fraction: f64) {
        if let Some(bar) = &self.0 {
            bar.set_position((fraction * 1000.0) as u64);
            if fraction >= 1.0 {
                bar.finish_and_clear();
            }
        }
    }
}

fn simulate(args: SimulateArgs) -> Result<()> {
    let setup = simulation_setup(&args)?;
    let share = args.params.share();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = progress_bar("simulating", args.quiet || args.json);
    let mut progress = Progress(bar);
    let started = std::time::Instant::now();
    let bag_dir = args.out.join("bag");
    let mut result = if args.no_bag {
        sim::run(&setup, &share, &mut progress)?
    } else {
        if bag_dir.exists() {
            std::fs::remove_dir_all(&bag_dir)
                .with_context(|| format!("removing the old bag {}", bag_dir.display()))?;
        }
        let cell = CellConfig::from_params(&setup.trajectory.cell, &share)?;
        let bag_setup = SimBagSetup {
            joint_names: cell.model.joint_names(),
            camera: setup.camera.camera.clone(),
            camera_frame: cell.params.camera_frame.clone(),
            base_frame: cell.params.base_frame.clone(),
            orientation: cell.reference.orientation(),
            cycle_time: setup.trajectory.trajectory.filter.cycle_time,
            compression: compression(&args.bag_compression)?,
        };
        let mut bag = SimBag::create(&bag_dir, bag_setup, &mut progress)?;
        let result = sim::run(&setup, &share, &mut bag)?;
        bag.finish()
            .with_context(|| format!("closing the bag {}", bag_dir.display()))?;
        result
    };
    result.metrics.wall_s = started.elapsed().as_secs_f64();
    let metrics_file = args.out.join("metrics.json");
    std::fs::write(
        &metrics_file,
        serde_json::to_string_pretty(&result.metrics)? + "\n",
    )
    .with_context(|| format!("writing {}", metrics_file.display()))?;
    let m = &result.metrics;
    let label = format!("{} D = {} s, M = {} s^2, {}", m.method, m.d, m.m, m.layout);
    let mut plots = Vec::new();
    for (name, draw) in [
        (
            "fig7_path.png",
            plot::figure7 as fn(&std::path::Path, &[_], &str) -> _,
        ),
        ("fig8_edge_distance.png", plot::figure8),
    ] {
        let file = args.out.join(name);
        match draw(&file, &result.trace, &label) {
            Ok(()) => plots.push(file),
            Err(e) => eprintln!("warning: {e}"),
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result.metrics)?);
        return Ok(());
    }
    println!(
        "{label}: {} passes, {:.2} s simulated in {:.2} s ({:.0} x real time)",
        setup.passes,
        m.sim_duration_s,
        m.wall_s,
        m.sim_duration_s / m.wall_s
    );
    print_metrics(m);
    println!(
        "  images {} ({} without an edge{}), unseen steps {}, stops {}",
        result.images,
        result.failed_images,
        result
            .first_failure
            .as_ref()
            .map(|r| format!(": {r}"))
            .unwrap_or_default(),
        result.counters.unseen_steps,
        result.counters.stops
    );
    let c = &result.command;
    println!(
        "  command stage: {} cycles fresh, {} bridged from the preview, {} controlled stops ({} \
         cycles stopping or stopped), {} holds ({} cycles); the guard acted in {}; the robot \
         missed {} answers",
        c.fresh,
        c.bridged,
        c.stops,
        c.stopping + c.stopped,
        c.holds,
        c.holding,
        c.guard_acted,
        result.missed_answers
    );
    if !setup.faults.is_empty() {
        let n = &result.node;
        println!(
            "  faults: {} cycles without a joint state at impedance_trajectory, {} times the robot \
             left the plan, {} stops and {} resumptions along the reference, {} camera fields \
             skipped, {} ticks answered too late to matter, the world paused {:.0} ms",
            n.cycles_without_joint_state,
            n.divergences,
            result.counters.stops,
            result.counters.resumes,
            result.fields_skipped,
            result.answers_too_late,
            result.world_paused_s * 1e3
        );
    }
    println!(
        "  wrote {} and {}",
        metrics_file.display(),
        plots
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if !args.no_bag {
        println!(
            "  bag of every topic: {} (edge_servo info {0})",
            bag_dir.display()
        );
    }
    Ok(())
}

fn mm(v: f64) -> String {
    format!("{:.3}", v * 1e3)
}

fn worst(v: &[f64; 6]) -> (usize, f64) {
    v.iter()
        .copied()
        .enumerate()
        .fold((0, 0.0), |a, (i, x)| if x > a.1 { (i, x) } else { a })
}

fn learn(args: LearnArgs) -> Result<()> {
    let cell = args.params.cell()?;
    let files = args.params.files(Some("sim_joint_state.yaml"))?;
    let robot: SimRobotParams =
        params::node_params(&files, "/sim_joint_state", &args.params.overrides()?)
            .context("sim_joint_state parameters")?;
    let training = TrainingParams {
        iterations: args.iterations,
        duration: args.duration,
        n_d: args.n_d,
        initial_delay_cycles: args.initial_delay_cycles,
        ..Default::default()
    };
    let started = std::time::Instant::now();
    let out = training::learn_on_simulator(&cell, &robot, &training, args.passes)?;
    let wall = started.elapsed().as_secs_f64();

    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let header = format!(
        "# Joint feedforward gains K_1..K_n_d of eq. (1), learned by `edge_servo learn` from {} \
         training run(s)\n# of {} s on the simulated robot ({} s cycle).\n",
        training.iterations, training.duration, robot.cycle_time
    );
    let yaml = params::to_ros_yaml("joint_feedforward", &out.gains)?;
    std::fs::write(&args.out, header + &yaml)
        .with_context(|| format!("writing {}", args.out.display()))?;

    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let names = cell.model.joint_names();
    println!(
        "Joint feedforward (eq. 1, n_d = {}) on the simulated robot, {} s cycle.",
        training.n_d, robot.cycle_time
    );
    println!(
        "Training: {} run(s) of a {} s multi-sine ({}-{} Hz, {:.0} % of the velocity and \
         acceleration limits).",
        training.iterations,
        training.duration,
        training.min_frequency,
        training.max_frequency,
        training.limit_fraction * 100.0
    );
    for (i, it) in out.iterations.iter().enumerate() {
        println!(
            "  run {}: TCP error RMS {} mm, max {} mm; fit residual RMS {:.2e} rad (worst joint)",
            i + 1,
            mm(it.training.cartesian_rms_m),
            mm(it.training.cartesian_max_m),
            worst(&it.fit.residual_rms_rad).1
        );
    }
    println!(
        "Evaluation: reference line {:.2} m at {} m/s, back and forth, {} passes ({} cycles).",
        cell.reference.length(),
        cell.params.reference.speed,
        args.passes,
        out.reference_cycles
    );
    println!();
    println!(
        "| feedforward | TCP RMS [mm] | TCP max [mm] | joint RMS, worst [mrad] | joint max, worst [mrad] |"
    );
    println!("|---|---|---|---|---|");
    let row = |label: &str, e: &TrackingErrors| {
        let (jr, r) = worst(&e.joint_rms_rad);
        let (jm, m) = worst(&e.joint_max_rad);
        println!(
            "| {label} | {} | {} | {:.3} ({}) | {:.3} ({}) |",
            mm(e.cartesian_rms_m),
            mm(e.cartesian_max_m),
            r * 1e3,
            names[jr],
            m * 1e3,
            names[jm]
        );
    };
    row("none (q_c = q_d)", &out.without_feedforward);
    row(
        &format!("before learning (K_{} = 1)", training.initial_delay_cycles),
        &out.before_learning,
    );
    row("after learning", &out.after_learning);
    println!();
    println!(
        "TCP RMS error after learning is {:.0} times smaller than without feedforward.",
        out.without_feedforward.cartesian_rms_m / out.after_learning.cartesian_rms_m
    );
    println!("Gains written to {} ({wall:.2} s).", args.out.display());
    Ok(())
}

/// "1 topic", "3 topics".
fn count(n: u64, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}
