//! `edge_servo record`: records topics of any type from DDS into a rosbag2 bag, as
//! `ros2 bag record` does. Every 200 ms it looks at the publishers DDS discovery found, and
//! subscribes to each new ROS topic (all of them, or the ones named) with the QoS its
//! publishers offer (reliable if all of them are, transient local if all of them are). The
//! messages are kept as the bytes that came over the wire and written as they arrive: log
//! time = when DDS received the message, publish time = the publisher's source timestamp.
//!
//! A topic of a type edge_servo knows gets the full `ros2msg` schema and its RIHS01 hash; any
//! other gets its type name with an empty schema, as rosbag2 writes a type it has no
//! definition of, and the type hash the publisher announces (Jazzy's rmw puts
//! `typehash=RIHS01_...;` in the endpoint's user data).
//!
//! The bag closes complete when `running` goes false (SIGINT, SIGTERM). Killed, it is
//! readable up to its last chunk: chunks close at 768 KiB, after 1 s of messages, and when no
//! message came for 100 ms, and each closed chunk goes to the operating system at once
//! (`edge_servo repair` completes such a bag).
//!
//! [`Recorder`] records the cell's own topics, known in advance, on a thread of its own, as
//! `edge_servo launch` needs it: typed subscriptions made before the nodes start, so the bag has
//! every message from the first.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _, Result};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::dds::rustdds::no_key::SimpleDataReader;
use ros2_client::dds::rustdds::{QosPolicyBuilder, RTPSEntity, Subscriber, TopicKind};
use ros2_client::dds::{Context, Node, Subscription};
use ros2_client::{Name, NodeName, NodeOptions};

use crate::bag::{
    BagError, BagMetadata, BagWriter, BagWriterOptions, ChunkCompression, QosProfile, TopicId,
    TopicSpec,
};
use crate::ros::interfaces::{schema_text_of, type_hash_of};
use crate::ros::msg::{
    CameraInfo, Clock, DiagnosticArray, EdgeObservation, Float64MultiArray, Image, JointState,
    JointTrajectory, Log, Path as PathMsg,
};
use crate::ros::node::DdsDomain;
use crate::ros::raw::{self, RawCdr, RawDeserializer};
use crate::ros::topics::CellTopic;
use crate::ros::RosMessage;

/// What went wrong while recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The bag could not be created, written or completed.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The DDS participant, the recorder node, the subscriber, `/clock` or the polling of the
    /// readers failed.
    #[error("DDS: {0}")]
    Dds(String),
    /// The DDS topic or the reader of a discovered topic could not be created.
    #[error("topic {topic}: {reason}")]
    Topic {
        /// ROS topic name.
        topic: String,
        /// What could not be created, and why.
        reason: String,
    },
}

/// How to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The bag directory to create (it must not exist).
    pub out: PathBuf,
    /// ROS topics to record (`/a/b`); empty: every topic.
    pub topics: Vec<String>,
    /// With no topics named, also record hidden topics (a part of the name starts with `_`).
    pub include_hidden: bool,
    /// Compression of the MCAP chunks.
    pub compression: ChunkCompression,
    /// How often discovery is looked at for new topics.
    pub discovery_period: Duration,
    /// Log times from the newest `/clock` (rosgraph_msgs/msg/Clock), as `ros2 bag record
    /// --use-sim-time`: a bag of nodes run on simulated time, in that time. Messages before the
    /// first clock are logged at 0.
    pub use_sim_time: bool,
}

impl RecordOptions {
    /// Every topic into `out`, uncompressed, looking for topics every 200 ms.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        RecordOptions {
            out: out.into(),
            topics: Vec::new(),
            include_hidden: false,
            compression: ChunkCompression::None,
            discovery_period: Duration::from_millis(200),
            use_sim_time: false,
        }
    }
}

/// Something the user may want to know while recording.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordEvent {
    /// Recording of a topic started.
    Subscribed {
        /// ROS topic name.
        topic: String,
        /// Type name as recorded, e.g. `sensor_msgs/msg/JointState`.
        type_name: String,
        /// QoS profiles its publishers offer.
        offered: Vec<QosProfile>,
        /// Whether edge_servo knows the type, so the bag has its `ros2msg` schema.
        known_type: bool,
    },
    /// Something was skipped.
    Warning(String),
}

/// What was recorded on one topic.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicReport {
    /// ROS topic name.
    pub name: String,
    /// Type name as recorded, e.g. `sensor_msgs/msg/JointState`.
    pub type_name: String,
    /// Messages written.
    pub messages: u64,
    /// Serialized message bytes written (CDR with its encapsulation header).
    pub bytes: u64,
    /// Messages a publisher sent after its first recorded one that never reached the bag
    /// (gaps in its sequence numbers: lost on the network or dropped from a full reader
    /// cache).
    pub lost: u64,
}

/// What a recording wrote.
#[derive(Debug, Clone)]
pub struct RecordReport {
    /// The `metadata.yaml` written when the bag closed.
    pub metadata: BagMetadata,
    /// What was recorded on each topic, in the order they were subscribed.
    pub topics: Vec<TopicReport>,
    /// From the start of recording to the stop [s].
    pub wall_s: f64,
}

impl RecordReport {
    /// Messages written.
    pub fn messages(&self) -> u64 {
        self.topics.iter().map(|t| t.messages).sum()
    }

    /// Message bytes written.
    pub fn bytes(&self) -> u64 {
        self.topics.iter().map(|t| t.bytes).sum()
    }

    /// Messages lost between publishers and the bag.
    pub fn lost(&self) -> u64 {
        self.topics.iter().map(|t| t.lost).sum()
    }
}

/// One recorded topic.
struct Recorded {
    report: TopicReport,
    id: TopicId,
    reader: SimpleDataReader<RawCdr, RawDeserializer>,
    /// The newest sequence number seen of each publisher.
    newest: HashMap<ros2_client::dds::rustdds::GUID, i64>,
}

/// A topic seen in discovery: its type and the profiles its publishers offer.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscoveredTopic {
    /// ROS topic name (`/a/b`).
    pub name: String,
    /// DDS type name most of its publishers announce, e.g.
    /// `sensor_msgs::msg::dds_::JointState_`.
    pub dds_type: String,
    /// QoS profiles its publishers of that type offer.
    pub offered: Vec<QosProfile>,
    /// `RIHS01_...` announced by a publisher, or empty.
    pub type_hash: String,
    /// Publishers announcing another type (skipped).
    pub other_types: Vec<String>,
}

/// `typehash=RIHS01_...;` in an endpoint's user data (what Jazzy's rmw announces).
pub fn type_hash_from_user_data(user_data: &[u8]) -> Option<String> {
    let text = std::str::from_utf8(user_data).ok()?;
    text.split(';')
        .filter_map(|kv| kv.trim().strip_prefix("typehash="))
        .find(|h| h.starts_with("RIHS01_") && h.len() == 71)
        .map(str::to_owned)
}

/// Groups discovered publishers `(dds topic, dds type, offered profile, user data)` by ROS
/// topic. The type of a topic is the one most of its publishers announce.
pub fn group_publishers<'a>(
    writers: impl IntoIterator<Item = (&'a str, &'a str, QosProfile, &'a [u8])>,
) -> Vec<DiscoveredTopic> {
    let mut by_topic: BTreeMap<String, Vec<(String, QosProfile, Option<String>)>> = BTreeMap::new();
    for (dds_topic, dds_type, qos, user_data) in writers {
        if let Some(name) = raw::ros_topic_name(dds_topic) {
            by_topic.entry(name).or_default().push((
                dds_type.to_owned(),
                qos,
                type_hash_from_user_data(user_data),
            ));
        }
    }
    by_topic
        .into_iter()
        .map(|(name, pubs)| {
            let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
            for (t, _, _) in &pubs {
                *counts.entry(t.as_str()).or_default() += 1;
            }
            let dds_type = counts
                .iter()
                .max_by_key(|(t, n)| (**n, std::cmp::Reverse(**t)))
                .map(|(t, _)| (*t).to_owned())
                .unwrap_or_default();
            let mut offered = Vec::new();
            let mut type_hash = String::new();
            let mut other_types = Vec::new();
            for (t, qos, hash) in pubs {
                if t == dds_type {
                    offered.push(qos);
                    if let (true, Some(h)) = (type_hash.is_empty(), hash) {
                        type_hash = h;
                    }
                } else if !other_types.contains(&t) {
                    other_types.push(t);
                }
            }
            DiscoveredTopic {
                name,
                dds_type,
                offered,
                type_hash,
                other_types,
            }
        })
        .collect()
}

/// The bag topic of a discovered topic: the schema and hash of a type edge_servo knows, else
/// the type name with an empty schema and the announced hash.
pub fn topic_spec(d: &DiscoveredTopic) -> TopicSpec {
    let type_name = raw::ros_type_name(&d.dds_type).unwrap_or_else(|| d.dds_type.clone());
    let (schema_encoding, schema_text, type_hash) =
        match (schema_text_of(&type_name), type_hash_of(&type_name)) {
            // Unless a publisher announces another hash: another version of the type, whose
            // definition we do not have.
            (Ok(text), Ok(hash)) if d.type_hash.is_empty() || d.type_hash == hash => {
                ("ros2msg".to_owned(), text, hash)
            }
            _ => (String::new(), String::new(), d.type_hash.clone()),
        };
    TopicSpec {
        name: d.name.clone(),
        type_name,
        serialization_format: "cdr".to_owned(),
        schema_encoding,
        schema_text,
        type_hash,
        offered_qos_profiles: d.offered.clone(),
    }
}

/// `name` as an absolute ROS topic name (`joint_states` -> `/joint_states`).
pub fn absolute_topic(name: &str) -> String {
    if name.starts_with('/') {
        name.to_owned()
    } else {
        format!("/{name}")
    }
}

/// The recorder's view of the participant's discovery.
fn discovered(ctx: &Context) -> Vec<DiscoveredTopic> {
    let writers = ctx.domain_participant().discovered_writers();
    group_publishers(writers.iter().map(|w| {
        let p = &w.publication_topic_data;
        (
            p.topic_name.as_str(),
            p.type_name.as_str(),
            raw::offered_profile(
                p.reliability,
                p.durability,
                p.liveliness,
                p.deadline,
                p.lifespan,
            ),
            w.user_data.as_slice(),
        )
    }))
}

fn ros_distro() -> String {
    std::env::var("ROS_DISTRO")
        .ok()
        .filter(|d| !d.is_empty())
        .unwrap_or_else(|| "jazzy".to_owned())
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Records until `running` goes false. Call [`crate::ros::node::stop_on_signals`] before, so
/// SIGINT and SIGTERM end the recording with a complete bag.
pub fn record(
    options: &RecordOptions,
    running: &AtomicBool,
    events: &mut dyn FnMut(RecordEvent),
) -> Result<RecordReport, RecordError> {
    let wanted: Vec<String> = options.topics.iter().map(|t| absolute_topic(t)).collect();
    // DDS first: a recorder that cannot join the domain leaves no empty bag behind.
    let ctx = crate::ros::node::make_context().map_err(|e| RecordError::Dds(format!("{e:#}")))?;
    // A node, so that the recorder shows in the ROS graph (`ros2 node list`).
    let node = ctx
        .new_node(
            NodeName::new("/", "edge_servo_record").map_err(|e| RecordError::Dds(e.to_string()))?,
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| RecordError::Dds(format!("the recorder node: {e:?}")))?;
    let mut writer = BagWriter::create(
        &options.out,
        BagWriterOptions {
            compression: options.compression,
            ros_distro: ros_distro(),
            ..BagWriterOptions::default()
        },
    )?;
    let participant = ctx.domain_participant();
    let subscriber: Subscriber = participant
        .create_subscriber(&QosPolicyBuilder::new().build())
        .map_err(|e| RecordError::Dds(format!("a subscriber: {e}")))?;
    let mut poll = Poll::new().map_err(|e| RecordError::Dds(format!("a poll: {e}")))?;
    // With sim time, a reader of /clock of its own (woken like the others, read first).
    let mut clock = if options.use_sim_time {
        let qos = raw::reader_qos(&[]);
        let topic = participant
            .create_topic(
                "rt/clock".to_owned(),
                "rosgraph_msgs::msg::dds_::Clock_".to_owned(),
                &qos,
                TopicKind::NoKey,
            )
            .map_err(|e| RecordError::Dds(format!("/clock: {e}")))?;
        let mut reader = subscriber
            .create_simple_datareader_no_key::<RawCdr, RawDeserializer>(&topic, Some(qos))
            .map_err(|e| RecordError::Dds(format!("/clock: {e}")))?;
        poll.registry()
            .register(&mut reader, Token(1 << 30), Interest::READABLE)
            .map_err(|e| RecordError::Dds(format!("polling /clock: {e}")))?;
        Some(SimClock { reader, now_ns: 0 })
    } else {
        None
    };
    let mut mio_events = Events::with_capacity(64);
    let mut recorded: Vec<Recorded> = Vec::new();
    let mut refused: HashMap<String, String> = HashMap::new();
    let started = Instant::now();
    let mut next_discovery = started;
    let mut unflushed = false;
    let mut last_message = Instant::now();

    let result = (|| -> Result<(), RecordError> {
        while running.load(Ordering::SeqCst) {
            let now = Instant::now();
            if now >= next_discovery {
                next_discovery = now + options.discovery_period;
                for d in discovered(&ctx) {
                    if recorded.iter().any(|r| r.report.name == d.name)
                        || refused.contains_key(&d.name)
                    {
                        continue;
                    }
                    let selected = if wanted.is_empty() {
                        options.include_hidden || !raw::is_hidden(&d.name)
                    } else {
                        wanted.contains(&d.name)
                    };
                    if !selected || d.offered.is_empty() {
                        continue;
                    }
                    if !d.other_types.is_empty() {
                        events(RecordEvent::Warning(format!(
                            "{}: publishers of other types ({}) are not recorded",
                            d.name,
                            d.other_types.join(", ")
                        )));
                    }
                    let spec = topic_spec(&d);
                    if spec.schema_text.is_empty() && schema_text_of(&spec.type_name).is_ok() {
                        events(RecordEvent::Warning(format!(
                            "{}: publishers announce {} for {}, which is not the Jazzy type's \
                             hash: recorded without a schema",
                            d.name, d.type_hash, spec.type_name
                        )));
                    }
                    let qos = raw::reader_qos(&d.offered);
                    let dds_name = match raw::dds_topic_name(&d.name) {
                        Ok(n) => n,
                        Err(e) => {
                            refused.insert(d.name.clone(), e.to_string());
                            events(RecordEvent::Warning(e.to_string()));
                            continue;
                        }
                    };
                    let topic = participant
                        .create_topic(dds_name, d.dds_type.clone(), &qos, TopicKind::NoKey)
                        .map_err(|e| RecordError::Topic {
                            topic: d.name.clone(),
                            reason: format!("cannot create the DDS topic: {e}"),
                        })?;
                    let mut reader = subscriber
                        .create_simple_datareader_no_key::<RawCdr, RawDeserializer>(
                            &topic,
                            Some(qos),
                        )
                        .map_err(|e| RecordError::Topic {
                            topic: d.name.clone(),
                            reason: format!("cannot subscribe: {e}"),
                        })?;
                    poll.registry()
                        .register(&mut reader, Token(recorded.len()), Interest::READABLE)
                        .map_err(|e| RecordError::Dds(format!("polling {}: {e}", d.name)))?;
                    let known_type = !spec.schema_text.is_empty();
                    let id = writer.add_topic(spec.clone())?;
                    events(RecordEvent::Subscribed {
                        topic: d.name.clone(),
                        type_name: spec.type_name.clone(),
                        offered: d.offered.clone(),
                        known_type,
                    });
                    recorded.push(Recorded {
                        report: TopicReport {
                            name: d.name,
                            type_name: spec.type_name,
                            messages: 0,
                            bytes: 0,
                            lost: 0,
                        },
                        id,
                        reader,
                        newest: HashMap::new(),
                    });
                }
            }
            let wait = next_discovery
                .saturating_duration_since(Instant::now())
                .min(Duration::from_millis(20));
            match poll.poll(&mut mio_events, Some(wait)) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(RecordError::Dds(format!("poll: {e}"))),
            }
            // Drain every reader: a notification may cover several samples or be missed.
            let got = drain(&mut recorded, &mut writer, clock.as_mut())?;
            if got > 0 {
                unflushed = true;
                last_message = Instant::now();
            } else if unflushed && last_message.elapsed() >= Duration::from_millis(100) {
                writer.flush()?;
                unflushed = false;
            }
        }
        drain(&mut recorded, &mut writer, clock.as_mut())?;
        Ok(())
    })();

    // Leave the graph cleanly (readers, node, then the participant), then close the bag.
    let topics: Vec<TopicReport> = recorded.iter().map(|r| r.report.clone()).collect();
    drop(recorded);
    drop(subscriber);
    drop(node);
    drop(participant);
    std::thread::sleep(Duration::from_millis(100));
    drop(ctx);
    let wall_s = started.elapsed().as_secs_f64();
    let metadata = writer.finish()?;
    result?;
    Ok(RecordReport {
        metadata,
        topics,
        wall_s,
    })
}

/// The newest `/clock` a recorder with sim time has seen.
struct SimClock {
    reader: SimpleDataReader<RawCdr, RawDeserializer>,
    now_ns: u64,
}

/// The time a serialized `rosgraph_msgs/msg/Clock` carries [ns]: CDR of builtin_interfaces/Time
/// (int32 sec, uint32 nanosec) after the 4-byte encapsulation header, either byte order.
pub fn clock_nanos(data: &[u8]) -> Option<u64> {
    let body = data.get(4..12)?;
    let (sec, nsec) = match data[..2] {
        [0, 1] | [0, 0x11] | [0, 7] | [0, 9] => (
            i32::from_le_bytes(body[..4].try_into().ok()?),
            u32::from_le_bytes(body[4..].try_into().ok()?),
        ),
        [0, 0] | [0, 0x10] | [0, 6] | [0, 8] => (
            i32::from_be_bytes(body[..4].try_into().ok()?),
            u32::from_be_bytes(body[4..].try_into().ok()?),
        ),
        _ => return None,
    };
    (sec >= 0 && nsec < 1_000_000_000).then(|| sec as u64 * 1_000_000_000 + u64::from(nsec))
}

/// Writes what the readers have; the number of messages.
fn drain(
    recorded: &mut [Recorded],
    writer: &mut BagWriter,
    mut clock: Option<&mut SimClock>,
) -> Result<u64, RecordError> {
    if let Some(c) = clock.as_deref_mut() {
        c.reader.drain_read_notifications();
        while let Ok(Some(sample)) = c.reader.try_take_one() {
            if let Some(t) = clock_nanos(&sample.into_value().data) {
                c.now_ns = t;
            }
        }
    }
    let sim_now = clock.map(|c| c.now_ns);
    let mut n = 0;
    for r in recorded.iter_mut() {
        r.reader.drain_read_notifications();
        loop {
            match r.reader.try_take_one() {
                Ok(Some(sample)) => {
                    let log = raw::timestamp_nanos(sample.receive_instant);
                    let log = match sim_now {
                        Some(t) => t,
                        None if log == 0 => now_ns(),
                        None => log,
                    };
                    let publish = sample.source_timestamp().map_or(log, raw::timestamp_nanos);
                    let sn = i64::from(sample.sequence_number);
                    if let Some(newest) = r.newest.insert(sample.writer_guid, sn) {
                        r.report.lost += (sn - newest - 1).max(0) as u64;
                    }
                    let message = sample.into_value();
                    writer.write(r.id, log, publish, &message.data)?;
                    r.report.messages += 1;
                    r.report.bytes += message.data.len() as u64;
                    n += 1;
                }
                Ok(None) => break,
                // Nothing of a raw reader fails to decode; skip what DDS refuses.
                Err(_) => continue,
            }
        }
    }
    Ok(n)
}

// ---------------------------------------------------------------------------------------------
// A recorder of the cell's own topics, known in advance, on a thread of its own: `edge_servo
// launch` records the cell with it. Subscribed before the nodes start (typed, with the cell's QoS),
// so it has every message from the first; log time = receive time, publish time = the
// publisher's source timestamp, the CDR bytes as on the wire.

/// One subscribed topic draining into the bag.
trait Sink: Send {
    /// Writes what arrived; the number of messages.
    fn drain(&mut self, writer: &mut BagWriter) -> Result<usize>;
}

struct TypedSink<M: RosMessage> {
    sub: Subscription<M>,
    id: TopicId,
}

impl<M: RosMessage + Send + 'static> Sink for TypedSink<M> {
    fn drain(&mut self, writer: &mut BagWriter) -> Result<usize> {
        let mut n = 0;
        while let Ok(Some((msg, info))) = self.sub.take() {
            let log = now_ns();
            let publish = info
                .source_timestamp()
                .map_or(log, |t| t.to_nanos().max(0) as u64);
            writer.write_message(self.id, log, publish, &msg)?;
            n += 1;
        }
        Ok(n)
    }
}

fn sink_for(node: &mut Node, writer: &mut BagWriter, topic: &CellTopic) -> Result<Box<dyn Sink>> {
    fn make<M: RosMessage + Send + 'static>(
        node: &mut Node,
        writer: &mut BagWriter,
        topic: &CellTopic,
    ) -> Result<Box<dyn Sink>> {
        let (ns, base) = topic.name.rsplit_once('/').unwrap_or(("", topic.name));
        let name = Name::new(if ns.is_empty() { "/" } else { ns }, base)
            .map_err(|e| anyhow!("topic {}: {e:?}", topic.name))?;
        let t = node
            .create_topic(&name, M::message_type_name(), &topic.qos.ros_profile())
            .map_err(|e| anyhow!("topic {}: {e:?}", topic.name))?;
        let sub = node
            .create_subscription::<M>(&t, None)
            .map_err(|e| anyhow!("subscription to {}: {e:?}", topic.name))?;
        let id = writer.add_topic(topic.spec())?;
        Ok(Box::new(TypedSink { sub, id }))
    }
    match topic.type_name {
        JointState::TYPE_NAME => make::<JointState>(node, writer, topic),
        Image::TYPE_NAME => make::<Image>(node, writer, topic),
        CameraInfo::TYPE_NAME => make::<CameraInfo>(node, writer, topic),
        EdgeObservation::TYPE_NAME => make::<EdgeObservation>(node, writer, topic),
        JointTrajectory::TYPE_NAME => make::<JointTrajectory>(node, writer, topic),
        PathMsg::TYPE_NAME => make::<PathMsg>(node, writer, topic),
        Float64MultiArray::TYPE_NAME => make::<Float64MultiArray>(node, writer, topic),
        DiagnosticArray::TYPE_NAME => make::<DiagnosticArray>(node, writer, topic),
        Log::TYPE_NAME => make::<Log>(node, writer, topic),
        Clock::TYPE_NAME => make::<Clock>(node, writer, topic),
        other => Err(anyhow!("no message struct for {other}")),
    }
}

/// A recorder running on its own thread.
pub struct Recorder {
    stop: Arc<AtomicBool>,
    messages: Arc<AtomicU64>,
    /// Messages per topic, in the order of the topics given.
    per_topic: Arc<Vec<(&'static str, AtomicU64)>>,
    first: Arc<AtomicU64>,
    /// The GUID of the recorder's DDS participant.
    participant: [u8; 16],
    thread: Option<std::thread::JoinHandle<Result<BagMetadata>>>,
}

impl Recorder {
    /// Starts recording `topics` of `domain` into a new bag directory `dir`. The domain is
    /// explicit, not the environment's: a process with several recorders (a test harness) must
    /// not change its environment while other threads may read it.
    pub fn start(domain: DdsDomain, dir: &Path, topics: &[CellTopic]) -> Result<Self> {
        let options = BagWriterOptions {
            compression: ChunkCompression::None,
            ..Default::default()
        };
        let mut writer = BagWriter::create(dir, options)
            .with_context(|| format!("creating the bag {}", dir.display()))?;
        let ctx = domain.context()?;
        let participant = ctx.domain_participant().guid().to_bytes();
        let mut node = ctx
            .new_node(
                NodeName::new("/", "edge_servo_recorder").map_err(|e| anyhow!("{e:?}"))?,
                NodeOptions::new().start_parameter_services(false),
            )
            .map_err(|e| anyhow!("recorder node: {e:?}"))?;
        let mut sinks = topics
            .iter()
            .map(|t| sink_for(&mut node, &mut writer, t))
            .collect::<Result<Vec<_>>>()?;
        let stop = Arc::new(AtomicBool::new(false));
        let messages = Arc::new(AtomicU64::new(0));
        let per_topic: Arc<Vec<(&'static str, AtomicU64)>> =
            Arc::new(topics.iter().map(|t| (t.name, AtomicU64::new(0))).collect());
        let first = Arc::new(AtomicU64::new(0));
        let thread = {
            let (stop, messages, first) = (stop.clone(), messages.clone(), first.clone());
            let counts = per_topic.clone();
            std::thread::Builder::new()
                .name("recorder".into())
                .spawn(move || -> Result<BagMetadata> {
                    while !stop.load(Ordering::SeqCst) {
                        let mut got = 0;
                        for (sink, (_, count)) in sinks.iter_mut().zip(counts.iter()) {
                            let n = sink.drain(&mut writer)?;
                            count.fetch_add(n as u64, Ordering::SeqCst);
                            got += n;
                        }
                        if got > 0 {
                            messages.fetch_add(got as u64, Ordering::SeqCst);
                            let _ = first.compare_exchange(
                                0,
                                now_ns(),
                                Ordering::SeqCst,
                                Ordering::SeqCst,
                            );
                        } else {
                            std::thread::sleep(Duration::from_millis(1));
                        }
                    }
                    for sink in sinks.iter_mut() {
                        sink.drain(&mut writer)?;
                    }
                    drop(sinks);
                    drop(node);
                    std::thread::sleep(Duration::from_millis(100));
                    drop(ctx);
                    Ok(writer.finish()?)
                })
                .context("starting the recorder thread")?
        };
        Ok(Recorder {
            stop,
            messages,
            per_topic,
            first,
            participant,
            thread: Some(thread),
        })
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages.load(Ordering::SeqCst)
    }

    /// Messages written so far on `topic` (0 for a topic not recorded).
    pub fn messages_on(&self, topic: &str) -> u64 {
        self.per_topic
            .iter()
            .find(|(name, _)| *name == topic)
            .map_or(0, |(_, n)| n.load(Ordering::SeqCst))
    }

    /// Wall time of the first message [ns since the epoch], 0 before it.
    pub fn first_message_ns(&self) -> u64 {
        self.first.load(Ordering::SeqCst)
    }

    /// The GUID of the recorder's DDS participant (its first 12 bytes are the prefix of every
    /// GUID of its readers), so that a test can tell the recorder's endpoints from the cell's.
    pub fn participant_guid(&self) -> [u8; 16] {
        self.participant
    }

    /// Stops, writes what is left and closes the bag.
    pub fn finish(mut self) -> Result<BagMetadata> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread
            .take()
            .expect("finished once")
            .join()
            .map_err(|_| anyhow!("the recorder thread panicked"))?
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::{Durability, Reliability};

    #[test]
    fn publishers_grouped_by_topic() {
        let be = QosProfile::discovered(Reliability::BestEffort, Durability::Volatile);
        let rel = QosProfile::discovered(Reliability::Reliable, Durability::Volatile);
        let hash = format!("typehash=RIHS01_{};", "ab".repeat(32));
        let writers = [
            (
                "rt/camera/image_raw",
                "sensor_msgs::msg::dds_::Image_",
                be,
                &b""[..],
            ),
            (
                "rt/clock",
                "rosgraph_msgs::msg::dds_::Clock_",
                rel,
                &b""[..],
            ),
            (
                "rt/clock",
                "rosgraph_msgs::msg::dds_::Clock_",
                be,
                hash.as_bytes(),
            ),
            (
                "rt/clock",
                "builtin_interfaces::msg::dds_::Time_",
                rel,
                &b""[..],
            ),
            (
                "rq/node/get_parametersRequest",
                "x::srv::dds_::A_",
                rel,
                &b""[..],
            ),
            (
                "ros_discovery_info",
                "rmw_dds_common::msg::dds_::X_",
                rel,
                &b""[..],
            ),
        ];
        let topics = group_publishers(writers.iter().map(|(a, b, q, u)| (*a, *b, *q, *u)));
        assert_eq!(topics.len(), 2);
        assert_eq!(topics[0].name, "/camera/image_raw");
        assert_eq!(topics[0].offered, vec![be]);
        let clock = &topics[1];
        assert_eq!(clock.name, "/clock");
        assert_eq!(clock.dds_type, "rosgraph_msgs::msg::dds_::Clock_");
        assert_eq!(clock.offered, vec![rel, be]);
        assert_eq!(clock.type_hash, format!("RIHS01_{}", "ab".repeat(32)));
        assert_eq!(
            clock.other_types,
            vec!["builtin_interfaces::msg::dds_::Time_"]
        );

        // A publisher announcing another hash than the Jazzy type's: no schema, its hash.
        let spec = topic_spec(clock);
        assert_eq!(spec.type_name, "rosgraph_msgs/msg/Clock");
        assert_eq!(
            (spec.schema_encoding.as_str(), spec.schema_text.as_str()),
            ("", "")
        );
        assert_eq!(spec.type_hash, clock.type_hash);
        // Announcing none or the same: the full schema and the computed hash.
        let jazzy = "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564";
        for announced in ["", jazzy] {
            let spec = topic_spec(&DiscoveredTopic {
                type_hash: announced.into(),
                ..clock.clone()
            });
            assert_eq!(spec.schema_encoding, "ros2msg");
            assert_eq!(spec.type_hash, jazzy);
        }
        let unknown = DiscoveredTopic {
            name: "/counter".into(),
            dds_type: "my_msgs::msg::dds_::Counter_".into(),
            offered: vec![rel],
            type_hash: String::new(),
            other_types: vec![],
        };
        let spec = topic_spec(&unknown);
        assert_eq!(spec.type_name, "my_msgs/msg/Counter");
        assert_eq!(
            (spec.schema_encoding.as_str(), spec.schema_text.as_str()),
            ("", "")
        );
        assert_eq!(spec.type_hash, "");
    }

    #[test]
    fn clock_messages() {
        let le = [0, 1, 0, 0, 7, 0, 0, 0, 0x15, 0xcd, 0x5b, 0x07];
        assert_eq!(clock_nanos(&le), Some(7_123_456_789));
        let be = [0, 0, 0, 0, 0, 0, 0, 7, 0x07, 0x5b, 0xcd, 0x15];
        assert_eq!(clock_nanos(&be), Some(7_123_456_789));
        assert_eq!(clock_nanos(&le[..11]), None);
        assert_eq!(clock_nanos(&[0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]), None);
        // Negative seconds, nanoseconds out of range.
        assert_eq!(
            clock_nanos(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff, 0, 0, 0, 0]),
            None
        );
        assert_eq!(
            clock_nanos(&[0, 1, 0, 0, 0, 0, 0, 0, 0, 0xca, 0x9a, 0x3b]),
            None
        );
    }

    #[test]
    fn type_hash_in_user_data() {
        let h = format!("RIHS01_{}", "0f".repeat(32));
        assert_eq!(
            type_hash_from_user_data(format!("typehash={h};").as_bytes()),
            Some(h.clone())
        );
        assert_eq!(
            type_hash_from_user_data(format!("a=b; typehash={h}").as_bytes()),
            Some(h)
        );
        assert_eq!(type_hash_from_user_data(b"typehash=RIHS01_short;"), None);
        assert_eq!(type_hash_from_user_data(&[0xff, 0xfe]), None);
        assert_eq!(absolute_topic("a/b"), "/a/b");
        assert_eq!(absolute_topic("/a"), "/a");
    }
}
