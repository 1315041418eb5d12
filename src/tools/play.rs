//! `edge_servo play`: publishes a rosbag2 bag on DDS with its original timing, as
//! `ros2 bag play` does. Each message goes out as the bytes stored in the bag, on a writer
//! with the QoS recorded for its topic ([`crate::ros::raw::writer_qos`]), at the wall time
//! `start + (log time - first log time) / rate`: absolute deadlines, so lateness never
//! accumulates. How late each message left is measured and reported (p50, p99, max).
//!
//! With a clock rate, `rosgraph_msgs/msg/Clock` goes out on `/clock` at that rate and just
//! before every message, in the bag's time (never backwards within a loop), so nodes run with
//! `-p use_sim_time:=true` follow the bag. The bag's own `/clock`, if any, is not played then.
//!
//! Any bag [`BagReader`] opens plays: rosbag2's integer and string QoS forms, compressed
//! chunks, with or without `metadata.yaml`. A damaged file plays up to where it can be read.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ros2_client::builtin_interfaces::Time;
use ros2_client::dds::rustdds::{Publisher, QosPolicies, QosPolicyBuilder, TopicKind};
use ros2_client::{Name, NodeName, NodeOptions};

use crate::bag::{BagError, BagReader, TopicInfo};
use crate::ros::msg::Clock;
use crate::ros::raw::{self, RawCdr, RawWriter};
use crate::ros::timing::Window;
use crate::ros::RosMessage;

/// After `--wait-for-subscribers` found every subscriber: time for the subscribers' side to
/// match the writers of reliable topics (which recover what comes earlier) ...
const RELIABLE_SETTLE: Duration = Duration::from_millis(300);
/// ... and of best-effort ones, whose first messages are lost for good if they come too early
/// (matching takes longer under load; RustDDS's own notes see discovery lag up to ~1 s).
const BEST_EFFORT_SETTLE: Duration = Duration::from_secs(1);

/// What went wrong while playing.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    /// The bag could not be opened, or a message of it could not be read.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The DDS participant, the player node, its publisher or `/clock` could not be created.
    #[error("DDS: {0}")]
    Dds(String),
    /// An option is out of range or malformed: the rate, the clock rate, a remap.
    #[error("{0}")]
    Options(String),
    /// The DDS topic or a writer of a topic of the bag could not be created.
    #[error("topic {topic}: {reason}")]
    Topic {
        /// Topic name in the bag.
        topic: String,
        /// What could not be created, and why.
        reason: String,
    },
}

/// How to play.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// The bag: a directory (with or without `metadata.yaml`) or an `.mcap` file.
    pub bag: PathBuf,
    /// Speed factor: 2 plays twice as fast.
    pub rate: f64,
    /// Start over at the end, until stopped.
    pub looped: bool,
    /// Publish `/clock` at this rate [Hz] (and before every message).
    pub clock_hz: Option<f64>,
    /// Topics of the bag to play; empty: all.
    pub topics: Vec<String>,
    /// Topic renames (bag topic, published topic).
    pub remaps: Vec<(String, String)>,
    /// Wait this long before the first message (after the subscribers, if waiting for them).
    pub delay: Duration,
    /// Wait up to this long until every played topic has a subscriber.
    pub wait_for_subscribers: Option<Duration>,
}

impl PlayOptions {
    /// Every topic of `bag` once, at the original speed, without `/clock`.
    pub fn new(bag: impl Into<PathBuf>) -> Self {
        PlayOptions {
            bag: bag.into(),
            rate: 1.0,
            looped: false,
            clock_hz: None,
            topics: Vec::new(),
            remaps: Vec::new(),
            delay: Duration::ZERO,
            wait_for_subscribers: None,
        }
    }
}

/// `from:=to` as a pair of absolute topic names.
pub fn parse_remap(text: &str) -> Result<(String, String), PlayError> {
    let (from, to) = text.split_once(":=").ok_or_else(|| {
        PlayError::Options(format!("--remap {text}: expected FROM:=TO (e.g. /a:=/b)"))
    })?;
    let (from, to) = (
        crate::tools::record::absolute_topic(from.trim()),
        crate::tools::record::absolute_topic(to.trim()),
    );
    for name in [&from, &to] {
        raw::dds_topic_name(name)
            .map_err(|e| PlayError::Options(format!("--remap {text}: {e}")))?;
    }
    Ok((from, to))
}

/// Something the user may want to know while playing.
#[derive(Debug, Clone, PartialEq)]
pub enum PlayEvent {
    /// A topic will be published, under this name, with this QoS.
    Topic {
        /// Topic name in the bag.
        bag_topic: String,
        /// Topic name it is published under (after `--remap`).
        published_as: String,
        /// Type name, e.g. `sensor_msgs/msg/JointState`.
        type_name: String,
        /// Whether the writer is reliable (else best effort).
        reliable: bool,
        /// Whether the writer is transient local (else volatile).
        transient_local: bool,
    },
    /// Waiting for subscribers ended: the topics that have none.
    Subscribers {
        /// Published names of the played topics without a subscriber.
        missing: Vec<String>,
    },
    /// A loop of the bag began (0, 1, ...).
    Loop(u64),
    /// What will not be played, and why: damage, a topic not in the bag or without a type,
    /// messages that are not CDR.
    Warning(String),
}

/// How late messages left against their deadlines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingError {
    /// Messages whose lateness was measured.
    pub count: u64,
    /// Median lateness [s].
    pub p50_s: f64,
    /// 99th-percentile lateness [s].
    pub p99_s: f64,
    /// Largest lateness [s].
    pub max_s: f64,
}

/// What a playback did.
#[derive(Debug, Clone)]
pub struct PlayReport {
    /// Messages published, per published topic.
    pub published: Vec<(String, u64)>,
    /// Messages whose write failed (a reliable subscriber stopped acknowledging).
    pub failed: u64,
    /// Messages not played: encodings ROS does not use, topics without a type.
    pub skipped: u64,
    /// `/clock` messages published.
    pub clock_messages: u64,
    /// Loops begun.
    pub loops: u64,
    /// How late the messages left; `None` when no message was due.
    pub timing: Option<TimingError>,
    /// Wall time from the first message's deadline to the end [s].
    pub wall_s: f64,
    /// Log time the bag spans [s].
    pub bag_s: f64,
    /// Whether a stop request (Ctrl-C) ended the playback early.
    pub interrupted: bool,
}

impl PlayReport {
    /// The report of a playback that published nothing, of a bag spanning `bag_s`.
    fn nothing(bag_s: f64) -> Self {
        PlayReport {
            published: Vec::new(),
            failed: 0,
            skipped: 0,
            clock_messages: 0,
            loops: 0,
            timing: None,
            wall_s: 0.0,
            bag_s,
            interrupted: false,
        }
    }

    /// Messages published, over all topics.
    pub fn messages(&self) -> u64 {
        self.published.iter().map(|(_, n)| n).sum()
    }
}

/// Wall deadlines of log times: `start + (log - first) / rate`, and back.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    /// Wall time at which the first log time is due (moved on at each loop).
    pub start: Instant,
    /// Log time of the bag's first message [ns].
    pub first_log_ns: u64,
    /// Speed factor: 2 plays twice as fast.
    pub rate: f64,
}

impl Schedule {
    /// When the message logged at `log_ns` is due.
    pub fn deadline(&self, log_ns: u64) -> Instant {
        let offset = log_ns.saturating_sub(self.first_log_ns) as f64 * 1e-9 / self.rate;
        self.start + Duration::from_secs_f64(offset)
    }

    /// The bag's time at wall time `at` [ns].
    pub fn bag_time_ns(&self, at: Instant) -> u64 {
        let elapsed = at.saturating_duration_since(self.start).as_secs_f64();
        self.first_log_ns + (elapsed * self.rate * 1e9) as u64
    }
}

/// Sleeps until `deadline` in slices, so a stop request is seen within 50 ms; false if
/// stopped.
fn sleep_until(deadline: Instant, running: &AtomicBool) -> bool {
    loop {
        if !running.load(Ordering::SeqCst) {
            return false;
        }
        let now = Instant::now();
        if now >= deadline {
            return true;
        }
        let left = deadline - now;
        if left > Duration::from_millis(50) {
            std::thread::sleep(Duration::from_millis(50));
        } else {
            crate::ros::timing::sleep_until(deadline);
        }
    }
}

/// A topic being played.
struct Played {
    info: Arc<TopicInfo>,
    published_as: String,
    qos: QosPolicies,
    dds_topic: ros2_client::dds::rustdds::Topic,
    /// By encoding (the two header bytes).
    writers: HashMap<[u8; 2], RawWriter>,
    count: u64,
}

/// The playing side of DDS: a participant, a node in the graph, the writers.
struct Dds {
    ctx: ros2_client::dds::Context,
    node: Option<ros2_client::dds::Node>,
    publisher: Publisher,
    clock: Option<ros2_client::dds::Publisher<Clock>>,
}

impl Dds {
    fn new(clock: bool) -> Result<Self, PlayError> {
        let ctx = crate::ros::node::make_context().map_err(|e| PlayError::Dds(format!("{e:#}")))?;
        let mut node = ctx
            .new_node(
                NodeName::new("/", "edge_servo_play").map_err(|e| PlayError::Dds(e.to_string()))?,
                NodeOptions::new()
                    .enable_rosout(false)
                    .start_parameter_services(false),
            )
            .map_err(|e| PlayError::Dds(format!("the player node: {e:?}")))?;
        let publisher = ctx
            .domain_participant()
            .create_publisher(&QosPolicyBuilder::new().build())
            .map_err(|e| PlayError::Dds(format!("a publisher: {e}")))?;
        let clock = if clock {
            // rclcpp's clock QoS is best effort, keep last 1; a reliable writer serves both
            // kinds of reader.
            let qos = crate::ros::node::reliable_qos(1);
            let name = Name::new("/", "clock").map_err(|e| PlayError::Dds(e.to_string()))?;
            let topic = node
                .create_topic(&name, Clock::message_type_name(), &qos)
                .map_err(|e| PlayError::Dds(format!("/clock: {e:?}")))?;
            Some(
                node.create_publisher::<Clock>(&topic, None)
                    .map_err(|e| PlayError::Dds(format!("/clock: {e:?}")))?,
            )
        } else {
            None
        };
        Ok(Dds {
            ctx,
            node: Some(node),
            publisher,
            clock,
        })
    }

    /// Leaves the graph cleanly: writers, node, a grace for the last samples, participant.
    fn shutdown(mut self, played: Vec<Played>) {
        // The last messages of reliable topics reach their readers (repairs included), up to
        // 2 s in all.
        let give_up = Instant::now() + Duration::from_secs(2);
        for p in played.iter().filter(|p| p.qos.is_reliable()) {
            for w in p.writers.values() {
                w.wait_for_acknowledgments(give_up.saturating_duration_since(Instant::now()));
            }
        }
        // Best-effort messages have no acknowledgement: time for the last ones to leave.
        if played.iter().any(|p| !p.qos.is_reliable()) {
            std::thread::sleep(Duration::from_millis(100));
        }
        drop(played);
        self.clock = None;
        drop(self.node.take());
        std::thread::sleep(Duration::from_millis(200));
        drop(self.publisher);
        drop(self.ctx);
    }
}

/// Plays the bag until its end (or, looping, until `running` goes false). Call
/// [`crate::ros::node::stop_on_signals`] before.
pub fn play(
    options: &PlayOptions,
    running: &AtomicBool,
    events: &mut dyn FnMut(PlayEvent),
) -> Result<PlayReport, PlayError> {
    if !(options.rate.is_finite() && (1e-6..=1e6).contains(&options.rate)) {
        return Err(PlayError::Options(format!(
            "--rate {} must be a positive number from 1e-6 to 1e6",
            options.rate
        )));
    }
    if let Some(hz) = options.clock_hz {
        if !(hz.is_finite() && (0.01..=10_000.0).contains(&hz)) {
            return Err(PlayError::Options(format!(
                "--clock {hz}: the clock rate must be from 0.01 to 10000 Hz"
            )));
        }
    }
    let reader = BagReader::open(&options.bag)?;
    for d in reader.damage() {
        events(PlayEvent::Warning(format!(
            "damaged bag, played as far as it reads: {d}"
        )));
    }
    let wanted: Vec<String> = options
        .topics
        .iter()
        .map(|t| crate::tools::record::absolute_topic(t))
        .collect();
    for w in &wanted {
        if reader.topic(w).is_none() {
            events(PlayEvent::Warning(format!("{w} is not a topic of the bag")));
        }
    }
    let selected = |t: &TopicInfo| -> bool {
        (wanted.is_empty() || wanted.contains(&t.name))
            && !(options.clock_hz.is_some() && t.name == "/clock")
    };
    let (first, last) = match (reader.start_time_ns(), reader.end_time_ns()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Ok(PlayReport::nothing(0.0)),
    };

    let dds = Dds::new(options.clock_hz.is_some())?;
    let participant = dds.ctx.domain_participant();
    let mut played: Vec<Played> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    for info in reader.topics().iter().filter(|t| selected(t)) {
        let published_as = options
            .remaps
            .iter()
            .find(|(from, _)| *from == info.name)
            .map_or_else(|| info.name.clone(), |(_, to)| to.clone());
        if info.type_name.is_empty() {
            events(PlayEvent::Warning(format!(
                "{}: the bag gives no type; not played",
                info.name
            )));
            continue;
        }
        if info.serialization_format != "cdr" {
            events(PlayEvent::Warning(format!(
                "{}: serialization {} is not cdr; not played",
                info.name, info.serialization_format
            )));
            continue;
        }
        let topic_err = |reason: String| PlayError::Topic {
            topic: info.name.clone(),
            reason,
        };
        // A topic or type that is not a ROS name (another tool's bag) is skipped, not fatal.
        let names = raw::dds_topic_name(&published_as)
            .and_then(|topic| Ok((topic, raw::dds_type_name(&info.type_name)?)));
        let (dds_name, dds_type) = match names {
            Ok(n) => n,
            Err(e) => {
                events(PlayEvent::Warning(format!(
                    "{}: {e}; not played",
                    info.name
                )));
                continue;
            }
        };
        let qos = raw::writer_qos(&info.offered_qos_profiles);
        let dds_topic = participant
            .create_topic(dds_name, dds_type, &qos, TopicKind::NoKey)
            .map_err(|e| topic_err(format!("cannot create the DDS topic: {e}")))?;
        // ROS 2 messages are CDR little endian; other encodings get their writer when met.
        let mut writers = HashMap::new();
        let writer = RawWriter::create(&dds.publisher, &dds_topic, &qos, [0, 1])
            .expect("CDR_LE is an encoding of RawWriter")
            .map_err(|e| topic_err(format!("cannot create a writer: {e}")))?;
        writers.insert([0, 1], writer);
        events(PlayEvent::Topic {
            bag_topic: info.name.clone(),
            published_as: published_as.clone(),
            type_name: info.type_name.clone(),
            reliable: qos.is_reliable(),
            transient_local: !qos.is_volatile(),
        });
        index.insert(info.name.clone(), played.len());
        played.push(Played {
            info: info.clone(),
            published_as,
            qos,
            dds_topic,
            writers,
            count: 0,
        });
    }

    if played.is_empty() {
        events(PlayEvent::Warning(
            "no topic of the bag to play (see --topics)".into(),
        ));
        dds.shutdown(played);
        return Ok(PlayReport::nothing((last - first) as f64 * 1e-9));
    }

    if let Some(timeout) = options.wait_for_subscribers {
        let give_up = Instant::now() + timeout;
        let mut missing: Vec<String>;
        loop {
            let readers = participant.discovered_readers();
            // Not the clock: it has no subscriber when no node uses sim time.
            missing = played
                .iter()
                .map(|p| p.published_as.clone())
                .filter(|name| {
                    let dds_name = format!("rt{name}");
                    !readers
                        .iter()
                        .any(|r| r.subscription_topic_data.topic_name == dds_name)
                })
                .collect();
            if missing.is_empty() || Instant::now() >= give_up || !running.load(Ordering::SeqCst) {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        events(PlayEvent::Subscribers {
            missing: missing.clone(),
        });
        // Let the subscribers' side match the writers too: a reader drops what comes from a
        // writer it has not matched yet. A reliable reader gets it again (a heartbeat tells it
        // what it missed); a best-effort one never does, so give those more time.
        let settle = if played.iter().any(|p| !p.qos.is_reliable()) {
            BEST_EFFORT_SETTLE
        } else {
            RELIABLE_SETTLE
        };
        sleep_until(Instant::now() + settle, running);
    }
    sleep_until(Instant::now() + options.delay, running);

    let clock_period = options.clock_hz.map(|hz| Duration::from_secs_f64(1.0 / hz));
    let mut lateness = Window::new(1 << 20);
    let (mut failed, mut skipped, mut clock_messages) = (0u64, 0u64, 0u64);
    let mut warned_encodings: Vec<(String, [u8; 2])> = Vec::new();
    let mut interrupted = false;
    let mut loops = 0u64;
    let mut error: Option<PlayError> = None;
    let wall_start = Instant::now();
    let mut schedule = Schedule {
        start: wall_start,
        first_log_ns: first,
        rate: options.rate,
    };
    let publish_clock = |clock: &Option<ros2_client::dds::Publisher<Clock>>, ns: u64| -> bool {
        clock.as_ref().is_some_and(|c| {
            c.publish(Clock {
                clock: Time::from_nanos(ns.min(i64::MAX as u64) as i64),
            })
            .is_ok()
        })
    };
    'bag: loop {
        events(PlayEvent::Loop(loops));
        loops += 1;
        let mut last_clock = 0u64;
        let mut next_tick = clock_period.map(|_| schedule.start);
        for message in reader.messages() {
            let message = match message {
                Ok(m) => m,
                Err(e) => {
                    error = Some(e.into());
                    break 'bag;
                }
            };
            let Some(&i) = index.get(&message.topic.name) else {
                continue;
            };
            let deadline = schedule.deadline(message.log_time_ns);
            // Clock ticks due before the message.
            while let (Some(tick), Some(period)) = (next_tick, clock_period) {
                if tick > deadline {
                    break;
                }
                if !sleep_until(tick, running) {
                    interrupted = true;
                    break 'bag;
                }
                let t = schedule.bag_time_ns(tick).max(last_clock);
                if publish_clock(&dds.clock, t) {
                    clock_messages += 1;
                }
                last_clock = t;
                next_tick = Some(tick + period);
            }
            if !sleep_until(deadline, running) {
                interrupted = true;
                break 'bag;
            }
            lateness.push(
                Instant::now()
                    .saturating_duration_since(deadline)
                    .as_secs_f64(),
            );
            if dds.clock.is_some() {
                let t = message.log_time_ns.max(last_clock);
                if publish_clock(&dds.clock, t) {
                    clock_messages += 1;
                }
                last_clock = t;
            }
            let p = &mut played[i];
            let Some(representation) =
                (message.data.len() >= 4).then(|| [message.data[0], message.data[1]])
            else {
                skipped += 1;
                continue;
            };
            if !p.writers.contains_key(&representation) {
                match RawWriter::create(&dds.publisher, &p.dds_topic, &p.qos, representation) {
                    Some(Ok(w)) => {
                        p.writers.insert(representation, w);
                    }
                    Some(Err(e)) => {
                        error = Some(PlayError::Topic {
                            topic: p.info.name.clone(),
                            reason: format!("cannot create a writer: {e}"),
                        });
                        break 'bag;
                    }
                    None => {
                        skipped += 1;
                        if !warned_encodings.contains(&(p.info.name.clone(), representation)) {
                            warned_encodings.push((p.info.name.clone(), representation));
                            events(PlayEvent::Warning(format!(
                                "{}: messages with encapsulation {representation:02x?} are not CDR; skipped",
                                p.info.name
                            )));
                        }
                        continue;
                    }
                }
            }
            let raw = RawCdr {
                data: message.data.into(),
            };
            match p.writers[&representation].write(raw) {
                Ok(()) => p.count += 1,
                Err(_) => failed += 1,
            }
        }
        if !options.looped || !running.load(Ordering::SeqCst) {
            break;
        }
        // The next loop starts where this one ended (a bag of one instant: 10 ms later, so a
        // loop never spins).
        schedule.start = schedule
            .deadline(last)
            .max(Instant::now())
            .max(schedule.start + Duration::from_millis(10));
    }
    let wall_s = wall_start.elapsed().as_secs_f64();
    let published = played
        .iter()
        .map(|p| (p.published_as.clone(), p.count))
        .collect();
    dds.shutdown(played);
    if let Some(e) = error {
        return Err(e);
    }
    let timing = match (
        lateness.percentile(50.0),
        lateness.percentile(99.0),
        lateness.max(),
    ) {
        (Some(p50_s), Some(p99_s), Some(max_s)) => Some(TimingError {
            count: lateness.count(),
            p50_s,
            p99_s,
            max_s,
        }),
        _ => None,
    };
    Ok(PlayReport {
        published,
        failed,
        skipped,
        clock_messages,
        loops,
        timing,
        wall_s,
        bag_s: (last - first) as f64 * 1e-9,
        interrupted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_maps_log_time_to_wall_time_and_back() {
        let start = Instant::now();
        let s = Schedule {
            start,
            first_log_ns: 5_000_000_000,
            rate: 2.0,
        };
        assert_eq!(s.deadline(5_000_000_000), start);
        assert_eq!(s.deadline(4_000_000_000), start);
        assert_eq!(
            s.deadline(6_000_000_000),
            start + Duration::from_millis(500)
        );
        assert_eq!(
            s.bag_time_ns(start + Duration::from_millis(500)),
            6_000_000_000
        );
        assert_eq!(s.bag_time_ns(start), 5_000_000_000);
    }

    #[test]
    fn remaps() {
        assert_eq!(
            parse_remap("/a:=/b/c").unwrap(),
            ("/a".to_owned(), "/b/c".to_owned())
        );
        assert_eq!(
            parse_remap("a:=b").unwrap(),
            ("/a".to_owned(), "/b".to_owned())
        );
        assert!(parse_remap("/a=/b").is_err());
        assert!(parse_remap("/a:=/").is_err());
    }
}
