//! `record`, `play`, `info` and `repair`: rosbag2 bags (MCAP), as `ros2 bag` does them.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use edge_servo::bag::ChunkCompression;

use crate::common::count;

#[derive(Args)]
pub(crate) struct RecordArgs {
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
    #[arg(long, value_enum, default_value_t = ChunkCompression::None)]
    compression: ChunkCompression,
    /// Log times from /clock (the bag of nodes on simulated time in that time).
    #[arg(long)]
    use_sim_time: bool,
    /// Print only the summary at the end.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
pub(crate) struct PlayArgs {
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
pub(crate) struct RepairArgs {
    /// The bag directory (its .mcap files and metadata.yaml are rewritten there).
    #[arg(value_name = "DIR")]
    bag: PathBuf,
}

#[derive(Args)]
pub(crate) struct InfoArgs {
    /// The bag: a rosbag2 directory or an .mcap file.
    #[arg(value_name = "DIR")]
    bag: PathBuf,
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

pub(crate) fn record(args: RecordArgs) -> Result<()> {
    use edge_servo::tools::record::{self, RecordEvent, RecordOptions};
    // Before any thread starts: the signals go to one thread, never to DDS's.
    let running = edge_servo::ros::node::stop_on_signals()?;
    let options = RecordOptions {
        topics: args.topics.clone(),
        include_hidden: args.include_hidden,
        compression: args.compression,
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

pub(crate) fn play(args: PlayArgs) -> Result<()> {
    use edge_servo::tools::play::{self, PlayEvent, PlayOptions};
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

pub(crate) fn repair(args: RepairArgs) -> Result<()> {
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

/// `info`: what `ros2 bag info` prints.
pub(crate) fn info(args: InfoArgs) -> Result<()> {
    print!("{}", edge_servo::bag::info(&args.bag)?);
    Ok(())
}
