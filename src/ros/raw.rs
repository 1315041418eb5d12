//! DDS endpoints for messages of any type, kept as the serialized bytes they are on the wire:
//! what `edge_servo record` subscribes to and `edge_servo play` publishes without knowing the
//! types. A [`RawCdr`] is a whole serialized message as rosbag2 stores it: the 4-byte
//! encapsulation header (representation identifier and options) and the payload.
//!
//! Also the name and QoS rules between ROS and DDS: ROS topic `/a/b` is DDS topic `rt/a/b`,
//! ROS type `pkg/msg/Type` is DDS type `pkg::msg::dds_::Type_`, and the QoS profiles a bag
//! records ([`crate::bag::QosProfile`], rmw's policies) against RustDDS's QoS policies.
//!
//! ```
//! use edge_servo::ros::raw;
//! assert_eq!(raw::dds_topic_name("/camera/image_raw").unwrap(), "rt/camera/image_raw");
//! assert_eq!(raw::ros_topic_name("rt/camera/image_raw").as_deref(), Some("/camera/image_raw"));
//! assert_eq!(raw::dds_type_name("sensor_msgs/msg/Image").unwrap(), "sensor_msgs::msg::dds_::Image_");
//! assert_eq!(raw::ros_type_name("sensor_msgs::msg::dds_::Image_").as_deref(), Some("sensor_msgs/msg/Image"));
//! ```

use std::convert::Infallible;

use ros2_client::dds::rustdds::bytes::Bytes;
use ros2_client::dds::rustdds::no_key::{
    DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter,
};
use ros2_client::dds::rustdds::policy;
use ros2_client::dds::rustdds::{
    Duration as DdsDuration, Publisher, QosPolicies, QosPolicyBuilder, RepresentationIdentifier,
    Timestamp, Topic, WriteOptionsBuilder,
};

use crate::bag::{Durability, History, Liveliness, QosProfile, Reliability, RmwDuration};

/// A ROS or DDS name that does not follow the rules.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// A topic name that is not absolute, is `/` alone, ends with `/` or has an empty part.
    #[error("topic name `{name}` must be absolute (start with `/`) and not end with `/`")]
    Topic {
        /// The topic name.
        name: String,
    },
    /// A type name not of the form `pkg/msg/Type` (three parts of letters, digits, `_`).
    #[error("type name `{name}` is not of the form pkg/msg/Type")]
    Type {
        /// The type name.
        name: String,
    },
}

/// The DDS name of ROS topic `name` (`/a/b` -> `rt/a/b`).
pub fn dds_topic_name(name: &str) -> Result<String, NameError> {
    if !name.starts_with('/') || name.len() < 2 || name.ends_with('/') || name.contains("//") {
        return Err(NameError::Topic { name: name.into() });
    }
    Ok(format!("rt{name}"))
}

/// The ROS topic of DDS topic `name`, if it is a ROS topic (`rt/...`; services, actions and
/// DDS's own topics are not).
pub fn ros_topic_name(name: &str) -> Option<String> {
    name.strip_prefix("rt/")
        .filter(|rest| !rest.is_empty())
        .map(|rest| format!("/{rest}"))
}

/// The DDS type name of ROS type `pkg/msg/Type` (`pkg::msg::dds_::Type_`; the same for
/// `pkg/srv/...` and `pkg/action/...`).
pub fn dds_type_name(type_name: &str) -> Result<String, NameError> {
    let parts: Vec<&str> = type_name.split('/').collect();
    let valid = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if parts.len() != 3 || !parts.iter().all(|p| valid(p)) {
        return Err(NameError::Type {
            name: type_name.into(),
        });
    }
    Ok(format!("{}::{}::dds_::{}_", parts[0], parts[1], parts[2]))
}

/// The ROS type name of DDS type `pkg::msg::dds_::Type_`, if it is one.
pub fn ros_type_name(dds_type: &str) -> Option<String> {
    let parts: Vec<&str> = dds_type.split("::").collect();
    match parts.as_slice() {
        [pkg, kind, "dds_", ty] if !pkg.is_empty() && !kind.is_empty() => {
            let ty = ty.strip_suffix('_').filter(|t| !t.is_empty())?;
            Some(format!("{pkg}/{kind}/{ty}"))
        }
        _ => None,
    }
}

/// A ROS name is hidden when one of its parts starts with `_` (rosbag2 records those only
/// when asked to).
pub fn is_hidden(name: &str) -> bool {
    name.split('/').any(|part| part.starts_with('_'))
}

/// One serialized message: encapsulation header (2 bytes representation identifier, 2 bytes
/// options) followed by the payload, exactly as rosbag2 stores a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawCdr {
    /// The 4-byte encapsulation header, then the payload.
    pub data: Bytes,
}

impl RawCdr {
    /// The representation identifier (`00 01`: CDR little endian, what ROS 2 uses).
    pub fn representation(&self) -> Option<[u8; 2]> {
        (self.data.len() >= 4).then(|| [self.data[0], self.data[1]])
    }
}

/// The encodings a raw reader takes and a raw writer can publish: plain and delimited CDR,
/// XCDR1 and XCDR2, both byte orders (parameter lists are for DDS's own topics, not ROS's).
const ENCODINGS: [RepresentationIdentifier; 8] = [
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
    RepresentationIdentifier::CDR2_LE,
    RepresentationIdentifier::CDR2_BE,
    RepresentationIdentifier::XCDR2_LE,
    RepresentationIdentifier::XCDR2_BE,
    RepresentationIdentifier::D_CDR2_LE,
    RepresentationIdentifier::D_CDR2_BE,
];

/// Deserializer adapter of a raw reader: keeps the bytes, adds the header back.
pub struct RawDeserializer;

/// The decoder of [`RawDeserializer`].
#[derive(Clone, Copy)]
pub struct RawDecoder;

impl Decode<'_, RawCdr> for RawDecoder {
    type Error = Infallible;

    fn decode_bytes(
        self,
        input_bytes: &[u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, Infallible> {
        let mut data = Vec::with_capacity(input_bytes.len() + 4);
        data.extend_from_slice(&encoding.to_bytes());
        // RTPS 2.3 10.5: the options are not used; a receiver ignores them.
        data.extend_from_slice(&[0, 0]);
        data.extend_from_slice(input_bytes);
        Ok(RawCdr { data: data.into() })
    }
}

impl DeserializerAdapter<RawCdr> for RawDeserializer {
    type Error = Infallible;
    type Decoded = RawCdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }

    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl DefaultDecoder<RawCdr> for RawDeserializer {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

/// Serializer adapter of a raw writer publishing representation `REP` (the two header bytes
/// as a big-endian number, e.g. `0x0001` for CDR little endian): the payload as it is.
pub struct RawSerializer<const REP: u16>;

impl<const REP: u16> SerializerAdapter<RawCdr> for RawSerializer<REP> {
    type Error = Infallible;

    fn output_encoding() -> RepresentationIdentifier {
        ENCODINGS
            .iter()
            .copied()
            .find(|e| u16::from_be_bytes(e.to_bytes()) == REP)
            .unwrap_or(RepresentationIdentifier::CDR_LE)
    }

    fn to_bytes(value: &RawCdr) -> Result<Bytes, Infallible> {
        Ok(value.data.slice(4.min(value.data.len())..))
    }
}

/// A DDS writer of raw messages, one per encoding a topic's messages use.
pub enum RawWriter {
    /// Plain CDR, little endian (`CDR_LE`, `00 01`): what ROS 2 writes.
    CdrLe(DataWriter<RawCdr, RawSerializer<0x0001>>),
    /// Plain CDR, big endian (`CDR_BE`, `00 00`).
    CdrBe(DataWriter<RawCdr, RawSerializer<0x0000>>),
    /// CDR2, little endian (`CDR2_LE`, `00 11`).
    Cdr2Le(DataWriter<RawCdr, RawSerializer<0x0011>>),
    /// CDR2, big endian (`CDR2_BE`, `00 10`).
    Cdr2Be(DataWriter<RawCdr, RawSerializer<0x0010>>),
    /// XCDR2, little endian (`XCDR2_LE`, `00 07`).
    Xcdr2Le(DataWriter<RawCdr, RawSerializer<0x0007>>),
    /// XCDR2, big endian (`XCDR2_BE`, `00 06`).
    Xcdr2Be(DataWriter<RawCdr, RawSerializer<0x0006>>),
    /// Delimited CDR2, little endian (`D_CDR2_LE`, `00 09`).
    DCdr2Le(DataWriter<RawCdr, RawSerializer<0x0009>>),
    /// Delimited CDR2, big endian (`D_CDR2_BE`, `00 08`).
    DCdr2Be(DataWriter<RawCdr, RawSerializer<0x0008>>),
}

impl RawWriter {
    /// A writer on `topic` for messages whose header starts with `representation`; `None` for
    /// an encoding ROS does not use.
    pub fn create(
        publisher: &Publisher,
        topic: &Topic,
        qos: &QosPolicies,
        representation: [u8; 2],
    ) -> Option<Result<Self, String>> {
        macro_rules! make {
            ($variant:ident, $rep:literal) => {
                publisher
                    .create_datawriter_no_key::<RawCdr, RawSerializer<$rep>>(
                        topic,
                        Some(qos.clone()),
                    )
                    .map(RawWriter::$variant)
                    .map_err(|e| e.to_string())
            };
        }
        Some(match u16::from_be_bytes(representation) {
            0x0001 => make!(CdrLe, 0x0001),
            0x0000 => make!(CdrBe, 0x0000),
            0x0011 => make!(Cdr2Le, 0x0011),
            0x0010 => make!(Cdr2Be, 0x0010),
            0x0007 => make!(Xcdr2Le, 0x0007),
            0x0006 => make!(Xcdr2Be, 0x0006),
            0x0009 => make!(DCdr2Le, 0x0009),
            0x0008 => make!(DCdr2Be, 0x0008),
            _ => return None,
        })
    }

    /// Waits until every matched reliable reader has acknowledged what was written, at most
    /// `max_wait`; false if some did not in time.
    pub fn wait_for_acknowledgments(&self, max_wait: std::time::Duration) -> bool {
        let acked = match self {
            RawWriter::CdrLe(w) => w.wait_for_acknowledgments(max_wait),
            RawWriter::CdrBe(w) => w.wait_for_acknowledgments(max_wait),
            RawWriter::Cdr2Le(w) => w.wait_for_acknowledgments(max_wait),
            RawWriter::Cdr2Be(w) => w.wait_for_acknowledgments(max_wait),
            RawWriter::Xcdr2Le(w) => w.wait_for_acknowledgments(max_wait),
            RawWriter::Xcdr2Be(w) => w.wait_for_acknowledgments(max_wait),
            RawWriter::DCdr2Le(w) => w.wait_for_acknowledgments(max_wait),
            RawWriter::DCdr2Be(w) => w.wait_for_acknowledgments(max_wait),
        };
        acked.unwrap_or(false)
    }

    /// Publishes one message (its payload, in this writer's encoding), stamped now.
    ///
    /// RustDDS trims a best-effort writer's unsent samples to its history depth on every
    /// write, so a burst (a player catching up after the machine stalled, or `--rate 1000`)
    /// larger than the depth loses its oldest messages before they are sent. A message of up to
    /// [`LOSSLESS_BEST_EFFORT_BYTES`] is written so that it may block while the DDS event loop
    /// sends instead: a player would rather be late, and reports how late, than lose what the
    /// bag holds. Not larger ones (images, point clouds): such writes are not trimmed, and
    /// RustDDS keeps what was sent until its cache cleaning every 6 s, which for a camera would
    /// be hundreds of MB; they keep the recorded depth, the sensor-data behaviour.
    pub fn write(&self, message: RawCdr) -> Result<(), String> {
        let options = WriteOptionsBuilder::new()
            .source_timestamp(Timestamp::now())
            .best_effort_may_block(message.data.len() <= LOSSLESS_BEST_EFFORT_BYTES)
            .build();
        let written = match self {
            RawWriter::CdrLe(w) => w.write_with_options(message, options).map(drop),
            RawWriter::CdrBe(w) => w.write_with_options(message, options).map(drop),
            RawWriter::Cdr2Le(w) => w.write_with_options(message, options).map(drop),
            RawWriter::Cdr2Be(w) => w.write_with_options(message, options).map(drop),
            RawWriter::Xcdr2Le(w) => w.write_with_options(message, options).map(drop),
            RawWriter::Xcdr2Be(w) => w.write_with_options(message, options).map(drop),
            RawWriter::DCdr2Le(w) => w.write_with_options(message, options).map(drop),
            RawWriter::DCdr2Be(w) => w.write_with_options(message, options).map(drop),
        };
        written.map_err(|e| e.to_string())
    }
}

/// Largest message [bytes] that a best-effort [`RawWriter`] never drops in a burst: joint
/// states, TF, IMU, paths, trajectories, diagnostics and laser scans are below it, images are
/// not. Worst case held in memory: 6 s of such messages per topic.
pub const LOSSLESS_BEST_EFFORT_BYTES: usize = 16 * 1024;

/// A DDS timestamp in nanoseconds since the Unix epoch.
pub fn timestamp_nanos(t: Timestamp) -> u64 {
    let ticks = t.to_ticks();
    let (seconds, fraction) = (ticks >> 32, ticks & 0xFFFF_FFFF);
    // Rounded to the nearest nanosecond.
    seconds * 1_000_000_000 + ((fraction * 1_000_000_000 + (1 << 31)) >> 32)
}

fn rmw_duration(d: DdsDuration) -> RmwDuration {
    if d == DdsDuration::INFINITE {
        return RmwDuration::INFINITE;
    }
    // DDS durations are 2^-32 s ticks, truncated both ways (20 ms comes back as 19.999999
    // ms): take the next nanosecond when it is the same duration.
    let mut nanos = d.to_nanoseconds().max(0);
    if DdsDuration::from_nanos(nanos + 1) == d {
        nanos += 1;
    }
    let nanos = nanos as u64;
    RmwDuration {
        sec: nanos / 1_000_000_000,
        nsec: nanos % 1_000_000_000,
    }
}

fn dds_duration(d: RmwDuration) -> DdsDuration {
    let nanos = d.total_nanos();
    // Unspecified, infinite, or beyond what a DDS duration holds (2^31 s).
    if d == RmwDuration::UNSPECIFIED || nanos >= i32::MAX as u64 * 1_000_000_000 {
        DdsDuration::INFINITE
    } else {
        DdsDuration::from_nanos(nanos as i64)
    }
}

/// The profile rosbag2 records for a publisher that DDS discovery reported with these
/// policies (an absent policy has its DDS default for a writer: reliable, volatile).
pub fn offered_profile(
    reliability: Option<policy::Reliability>,
    durability: Option<policy::Durability>,
    liveliness: Option<policy::Liveliness>,
    deadline: Option<policy::Deadline>,
    lifespan: Option<policy::Lifespan>,
) -> QosProfile {
    let mut p = QosProfile::discovered(
        match reliability {
            Some(policy::Reliability::BestEffort) => Reliability::BestEffort,
            // A DDS writer is reliable unless it says otherwise.
            Some(policy::Reliability::Reliable { .. }) | None => Reliability::Reliable,
        },
        match durability {
            Some(policy::Durability::Volatile) | None => Durability::Volatile,
            Some(_) => Durability::TransientLocal,
        },
    );
    if let Some(l) = liveliness {
        let (kind, lease) = match l {
            policy::Liveliness::Automatic { lease_duration } => {
                (Liveliness::Automatic, lease_duration)
            }
            policy::Liveliness::ManualByParticipant { lease_duration } => {
                (Liveliness::Automatic, lease_duration)
            }
            policy::Liveliness::ManualByTopic { lease_duration } => {
                (Liveliness::ManualByTopic, lease_duration)
            }
        };
        p.liveliness = kind;
        p.liveliness_lease_duration = rmw_duration(lease);
    }
    if let Some(policy::Deadline(d)) = deadline {
        p.deadline = rmw_duration(d);
    }
    if let Some(l) = lifespan {
        p.lifespan = rmw_duration(l.duration);
    }
    p
}

/// Samples a raw reader's cache keeps (RustDDS keeps the newest this many whether taken or not,
/// so this bounds the memory: 4 s of 640 x 480 images at 50 Hz, 60 MB). The recorder takes
/// them every 20 ms at most; a disk stalling for longer than 4 s loses the oldest.
pub const READER_DEPTH: i32 = 200;

/// The QoS a recorder subscribes with to publishers offering `offered`, as rosbag2 does:
/// reliable if every publisher is, transient local if every publisher is (so a reliable or
/// latched publisher's every sample is taken, and a best-effort one still matches).
pub fn reader_qos(offered: &[QosProfile]) -> QosPolicies {
    endpoint_qos(
        every(offered, |p| p.reliability == Reliability::Reliable),
        every(offered, |p| p.durability == Durability::TransientLocal),
        READER_DEPTH,
    )
    .build()
}

/// Whether there are profiles and every one has the property.
fn every(profiles: &[QosProfile], property: impl Fn(&QosProfile) -> bool) -> bool {
    !profiles.is_empty() && profiles.iter().all(property)
}

/// Reliable (never blocking: `max_blocking_time` 0) or best effort, transient local or volatile,
/// keep last `depth`: what recorder and player choose between.
fn endpoint_qos(reliable: bool, transient: bool, depth: i32) -> QosPolicyBuilder {
    QosPolicyBuilder::new()
        .reliability(if reliable {
            policy::Reliability::Reliable {
                max_blocking_time: DdsDuration::ZERO,
            }
        } else {
            policy::Reliability::BestEffort
        })
        .durability(if transient {
            policy::Durability::TransientLocal
        } else {
            policy::Durability::Volatile
        })
        .history(policy::History::KeepLast { depth })
}

/// The QoS a player publishes a recorded topic with, as `ros2 bag play` adapts it to the
/// recorded offers: best effort if every recorded publisher was (a best-effort writer never
/// matches a reliable reader, so mixed offers play reliable), transient local if all were, the
/// deepest recorded history (10 when none is known). No recorded profile: reliable, volatile,
/// keep last 10 (rclcpp's default). A reliable writer never blocks the player: when a reader
/// stops acknowledging, writing fails at once.
pub fn writer_qos(recorded: &[QosProfile]) -> QosPolicies {
    let best_effort = every(recorded, |p| p.reliability == Reliability::BestEffort);
    let transient = every(recorded, |p| p.durability == Durability::TransientLocal);
    let depth = recorded
        .iter()
        .filter(|p| p.history == History::KeepLast && p.depth > 0)
        .map(|p| p.depth)
        .max()
        .unwrap_or(10)
        .min(i32::MAX as u64) as i32;
    let mut b = endpoint_qos(!best_effort, transient, depth);
    // Deadline and lifespan as recorded when every profile gives the same finite value.
    if let Some(first) = recorded.first() {
        if recorded.iter().all(|p| p.deadline == first.deadline) {
            let d = dds_duration(first.deadline);
            if d != DdsDuration::INFINITE {
                b = b.deadline(policy::Deadline(d));
            }
        }
        if recorded.iter().all(|p| p.lifespan == first.lifespan) {
            let d = dds_duration(first.lifespan);
            if d != DdsDuration::INFINITE {
                b = b.lifespan(policy::Lifespan { duration: d });
            }
        }
    }
    b.build()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert!(dds_topic_name("joint_states").is_err());
        assert!(dds_topic_name("/").is_err());
        assert!(dds_topic_name("/a/").is_err());
        assert_eq!(dds_topic_name("/a/b").unwrap(), "rt/a/b");
        assert_eq!(ros_topic_name("rq/a/getRequest"), None);
        assert_eq!(ros_topic_name("ros_discovery_info"), None);
        assert_eq!(ros_topic_name("rt/"), None);
        assert_eq!(
            dds_type_name("pkg/srv/Get_Request").unwrap(),
            "pkg::srv::dds_::Get_Request_"
        );
        assert!(dds_type_name("Image").is_err());
        assert!(dds_type_name("a/b/c/d").is_err());
        assert!(dds_type_name("a//c").is_err());
        assert_eq!(ros_type_name("Image"), None);
        assert_eq!(ros_type_name("a::msg::dds_::_"), None);
        for t in ["edge_servo/msg/EdgeObservation", "rcl_interfaces/msg/Log"] {
            assert_eq!(ros_type_name(&dds_type_name(t).unwrap()).unwrap(), t);
        }
        assert!(is_hidden("/_private/x"));
        assert!(is_hidden("/a/_b"));
        assert!(!is_hidden("/a/b_c"));
    }

    #[test]
    fn raw_bytes_pass_through() {
        let payload = [1u8, 2, 3, 4, 5];
        let m = RawDecoder
            .decode_bytes(&payload, RepresentationIdentifier::CDR_LE)
            .unwrap();
        assert_eq!(&m.data[..], &[0, 1, 0, 0, 1, 2, 3, 4, 5]);
        assert_eq!(m.representation(), Some([0, 1]));
        assert_eq!(&RawSerializer::<1>::to_bytes(&m).unwrap()[..], &payload);
        assert_eq!(
            RawSerializer::<0x0001>::output_encoding(),
            RepresentationIdentifier::CDR_LE
        );
        assert_eq!(
            RawSerializer::<0x0000>::output_encoding(),
            RepresentationIdentifier::CDR_BE
        );
        assert_eq!(
            RawSerializer::<0x0007>::output_encoding(),
            RepresentationIdentifier::XCDR2_LE
        );
    }

    #[test]
    fn timestamps_in_nanoseconds() {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64;
        let t = timestamp_nanos(Timestamp::now());
        assert!(t.abs_diff(now) < 1_000_000_000, "{t} vs {now}");
        assert_eq!(
            timestamp_nanos(Timestamp::from_ticks(3 << 32)),
            3_000_000_000
        );
        assert_eq!(
            timestamp_nanos(Timestamp::from_ticks((3 << 32) + (1 << 31))),
            3_500_000_000
        );
    }

    #[test]
    fn qos_as_rosbag2_adapts_it() {
        let be = QosProfile::discovered(Reliability::BestEffort, Durability::Volatile);
        let rel = QosProfile::discovered(Reliability::Reliable, Durability::Volatile);
        let latched = QosProfile::discovered(Reliability::Reliable, Durability::TransientLocal);
        assert!(reader_qos(&[rel]).is_reliable());
        assert!(!reader_qos(&[rel, be]).is_reliable());
        assert!(!reader_qos(&[]).is_reliable());
        assert!(reader_qos(&[latched]).durability() == Some(policy::Durability::TransientLocal));
        assert!(reader_qos(&[latched, rel]).is_volatile());
        assert!(writer_qos(&[]).is_reliable());
        assert!(writer_qos(&[]).is_volatile());
        assert!(!writer_qos(&[be]).is_reliable());
        // Mixed offers play reliable, as rosbag2 falls back to its default.
        assert!(writer_qos(&[be, rel]).is_reliable());
        assert!(writer_qos(&[latched]).durability() == Some(policy::Durability::TransientLocal));
        let deep = QosProfile {
            history: History::KeepLast,
            depth: 25,
            ..QosProfile::default()
        };
        assert_eq!(
            writer_qos(&[deep, rel]).history(),
            Some(policy::History::KeepLast { depth: 25 })
        );
        assert_eq!(
            writer_qos(&[rel]).history(),
            Some(policy::History::KeepLast { depth: 10 })
        );
        // Infinite and unspecified durations give no deadline.
        assert_eq!(writer_qos(&[rel]).deadline(), None);
        let p = offered_profile(
            Some(policy::Reliability::BestEffort),
            Some(policy::Durability::TransientLocal),
            Some(policy::Liveliness::Automatic {
                lease_duration: DdsDuration::INFINITE,
            }),
            Some(policy::Deadline(DdsDuration::from_millis(20))),
            None,
        );
        assert_eq!(p.reliability, Reliability::BestEffort);
        assert_eq!(p.durability, Durability::TransientLocal);
        assert_eq!(p.history, History::Unknown);
        assert_eq!(p.liveliness_lease_duration, RmwDuration::INFINITE);
        assert_eq!(
            p.deadline,
            RmwDuration {
                sec: 0,
                nsec: 20_000_000
            }
        );
        assert_eq!(
            writer_qos(&[p]).deadline(),
            Some(policy::Deadline(DdsDuration::from_millis(20)))
        );
    }
}
