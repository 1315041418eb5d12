//! rosbag2's bag metadata (`rosbag2_storage::BagMetadata`): the `metadata.yaml` beside the
//! storage files and the `rosbag2` metadata record inside an MCAP file. Written as Jazzy
//! writes it (version 9, the bytes of yaml-cpp 0.8), read from versions 4 to 9.
//! Times are nanoseconds since the Unix epoch (log time, i.e. receive time).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Deserialize;

use super::qos::{self, QosProfile, RawQos};

/// The metadata version Jazzy writes.
pub const METADATA_VERSION: u32 = 9;

/// `starting_time` of a bag or file without messages (`std::chrono::nanoseconds::max()`).
pub const NO_START: u64 = i64::MAX as u64;

/// `rosbag2_storage::TopicMetadata`: one topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicMetadata {
    /// Topic name, e.g. `/joint_states`.
    pub name: String,
    /// Type name, e.g. `sensor_msgs/msg/JointState`.
    pub type_name: String,
    /// `cdr`.
    pub serialization_format: String,
    /// QoS of the publishers the recorder saw.
    pub offered_qos_profiles: Vec<QosProfile>,
    /// `RIHS01_...`, or empty when unknown.
    pub type_description_hash: String,
}

/// `rosbag2_storage::TopicInformation`: a topic and its message count.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInformation {
    /// The topic.
    pub topic_metadata: TopicMetadata,
    /// Number of messages recorded on the topic.
    pub message_count: u64,
}

/// `rosbag2_storage::FileInformation`: one storage file of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileInformation {
    /// File name relative to the bag directory.
    pub path: String,
    /// Log time of the first message [ns], [`NO_START`] when empty.
    pub starting_time_ns: u64,
    /// Last minus first log time [ns].
    pub duration_ns: u64,
    /// Number of messages in the file.
    pub message_count: u64,
}

/// `rosbag2_storage::BagMetadata`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMetadata {
    /// Version the metadata was read as (written: always 9).
    pub version: u32,
    /// `mcap`.
    pub storage_identifier: String,
    /// Last minus first log time [ns].
    pub duration_ns: u64,
    /// Log time of the first message [ns], [`NO_START`] when empty.
    pub starting_time_ns: u64,
    /// Number of messages in the bag, over all topics and files.
    pub message_count: u64,
    /// Topics of the bag, each with its message count.
    pub topics_with_message_count: Vec<TopicInformation>,
    /// File compression of rosbag2_compression (`zstd`), empty for none.
    pub compression_format: String,
    /// `FILE` or `MESSAGE` with rosbag2_compression, else empty.
    pub compression_mode: String,
    /// Storage file names, relative to the bag directory.
    pub relative_file_paths: Vec<String>,
    /// Storage files with their start time, duration and message count.
    pub files: Vec<FileInformation>,
    /// Key-value pairs the recorder was given to store with the bag.
    pub custom_data: BTreeMap<String, String>,
    /// `$ROS_DISTRO` of the recorder, e.g. `jazzy`.
    pub ros_distro: String,
}

impl Default for BagMetadata {
    fn default() -> Self {
        BagMetadata {
            version: METADATA_VERSION,
            storage_identifier: "mcap".to_owned(),
            duration_ns: 0,
            starting_time_ns: NO_START,
            message_count: 0,
            topics_with_message_count: Vec::new(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: Vec::new(),
            files: Vec::new(),
            custom_data: BTreeMap::new(),
            ros_distro: String::new(),
        }
    }
}

/// A YAML scalar as yaml-cpp writes a string: plain when it is safe, else double quoted.
fn scalar(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_/.-".contains(c))
        && !s.starts_with('-')
        && !matches!(s, "null" | "Null" | "NULL");
    if plain {
        return s.to_owned();
    }
    // YAML's double-quoted escapes, by hand: JSON's (serde_json) are valid YAML but leave DEL and
    // the C1 controls raw, which YAML forbids in a document, so a topic named with one was
    // written into a metadata.yaml that no reader (ours, rosbag2's yaml-cpp) accepts.
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            // YAML 1.2's printable set (section 5.1), less the byte order mark and the line
            // and paragraph separators, which libyaml (YAML 1.1, serde_yaml_ng's parser) takes
            // as line breaks and folds with the spaces beside them.
            ' '..='~' | '\u{a0}'..='\u{d7ff}' | '\u{e000}'..='\u{fffd}' | '\u{10000}'..
                if !matches!(c, '\u{feff}' | '\u{2028}' | '\u{2029}') =>
            {
                out.push(c)
            }
            // What is left is below U+10000.
            c => {
                let _ = write!(out, "\\u{:04x}", u32::from(c));
            }
        }
    }
    out.push('"');
    out
}

impl BagMetadata {
    /// The text of `metadata.yaml` as Jazzy writes it: the map under
    /// `rosbag2_bagfile_information:`, no final newline.
    pub fn to_metadata_yaml(&self) -> String {
        let mut out = String::from("rosbag2_bagfile_information:\n");
        self.write_yaml(&mut out, 2);
        out
    }

    /// The `serialized_metadata` value of the MCAP `rosbag2` record (`YAML::Dump` of the
    /// same map at column 0, no final newline).
    pub fn to_record_yaml(&self) -> String {
        let mut out = String::new();
        self.write_yaml(&mut out, 0);
        out
    }

    fn write_yaml(&self, o: &mut String, b: usize) {
        let b2 = b + 2;
        let _ = writeln!(o, "{:b$}version: {METADATA_VERSION}", "");
        let _ = writeln!(
            o,
            "{:b$}storage_identifier: {}",
            "",
            scalar(&self.storage_identifier)
        );
        let _ = writeln!(
            o,
            "{:b$}duration:\n{:b2$}nanoseconds: {}",
            "", "", self.duration_ns
        );
        let _ = writeln!(
            o,
            "{:b$}starting_time:\n{:b2$}nanoseconds_since_epoch: {}",
            "", "", self.starting_time_ns
        );
        let _ = writeln!(o, "{:b$}message_count: {}", "", self.message_count);
        let _ = writeln!(o, "{:b$}topics_with_message_count:", "");
        if self.topics_with_message_count.is_empty() {
            let _ = writeln!(o, "{:b2$}[]", "");
        }
        let (t1, t2) = (b2 + 4, b2 + 6);
        for t in &self.topics_with_message_count {
            let m = &t.topic_metadata;
            let _ = writeln!(o, "{:b2$}- topic_metadata:", "");
            let _ = writeln!(o, "{:t1$}name: {}", "", scalar(&m.name));
            let _ = writeln!(o, "{:t1$}type: {}", "", scalar(&m.type_name));
            let _ = writeln!(
                o,
                "{:t1$}serialization_format: {}",
                "",
                scalar(&m.serialization_format)
            );
            let _ = writeln!(o, "{:t1$}offered_qos_profiles:", "");
            if m.offered_qos_profiles.is_empty() {
                let _ = writeln!(o, "{:t2$}[]", "");
            }
            for q in &m.offered_qos_profiles {
                q.write_yaml_item(o, t2);
            }
            let _ = writeln!(
                o,
                "{:t1$}type_description_hash: {}",
                "",
                scalar(&m.type_description_hash)
            );
            let _ = writeln!(o, "{:w$}message_count: {}", "", t.message_count, w = b2 + 2);
        }
        let _ = writeln!(
            o,
            "{:b$}compression_format: {}",
            "",
            scalar(&self.compression_format)
        );
        let _ = writeln!(
            o,
            "{:b$}compression_mode: {}",
            "",
            scalar(&self.compression_mode)
        );
        let _ = writeln!(o, "{:b$}relative_file_paths:", "");
        if self.relative_file_paths.is_empty() {
            let _ = writeln!(o, "{:b2$}[]", "");
        }
        for p in &self.relative_file_paths {
            let _ = writeln!(o, "{:b2$}- {}", "", scalar(p));
        }
        let _ = writeln!(o, "{:b$}files:", "");
        if self.files.is_empty() {
            let _ = writeln!(o, "{:b2$}[]", "");
        }
        let (f1, f2) = (b2 + 2, b2 + 4);
        for f in &self.files {
            let _ = writeln!(o, "{:b2$}- path: {}", "", scalar(&f.path));
            let _ = writeln!(
                o,
                "{:f1$}starting_time:\n{:f2$}nanoseconds_since_epoch: {}",
                "", "", f.starting_time_ns
            );
            let _ = writeln!(
                o,
                "{:f1$}duration:\n{:f2$}nanoseconds: {}",
                "", "", f.duration_ns
            );
            let _ = writeln!(o, "{:f1$}message_count: {}", "", f.message_count);
        }
        if self.custom_data.is_empty() {
            let _ = writeln!(o, "{:b$}custom_data: ~", "");
        } else {
            let _ = writeln!(o, "{:b$}custom_data:", "");
            for (k, v) in &self.custom_data {
                let _ = writeln!(o, "{:b2$}{}: {}", "", scalar(k), scalar(v));
            }
        }
        let _ = write!(o, "{:b$}ros_distro: {}", "", scalar(&self.ros_distro));
    }

    /// Reads the text of a `metadata.yaml` (versions 4 to 9).
    pub fn from_metadata_yaml(text: &str) -> Result<Self, String> {
        #[derive(Deserialize)]
        struct Root {
            rosbag2_bagfile_information: RawMetadata,
        }
        let root: Root = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
        root.rosbag2_bagfile_information.into_metadata()
    }

    /// Reads the `serialized_metadata` of an MCAP `rosbag2` record.
    pub fn from_record_yaml(text: &str) -> Result<Self, String> {
        let raw: RawMetadata = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
        raw.into_metadata()
    }
}

#[derive(Deserialize)]
struct Nanoseconds {
    nanoseconds: u64,
}

#[derive(Deserialize)]
struct NanosecondsSinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Deserialize)]
struct RawMetadata {
    version: u32,
    storage_identifier: String,
    duration: Nanoseconds,
    starting_time: NanosecondsSinceEpoch,
    message_count: u64,
    #[serde(default)]
    topics_with_message_count: Option<Vec<RawTopicInformation>>,
    #[serde(default)]
    compression_format: Option<String>,
    #[serde(default)]
    compression_mode: Option<String>,
    #[serde(default)]
    relative_file_paths: Option<Vec<String>>,
    #[serde(default)]
    files: Option<Vec<RawFileInformation>>,
    #[serde(default)]
    custom_data: Option<BTreeMap<String, String>>,
    #[serde(default)]
    ros_distro: Option<String>,
}

#[derive(Deserialize)]
struct RawTopicInformation {
    topic_metadata: RawTopicMetadata,
    message_count: u64,
}

#[derive(Deserialize)]
struct RawTopicMetadata {
    name: String,
    #[serde(rename = "type")]
    type_name: String,
    serialization_format: String,
    #[serde(default)]
    offered_qos_profiles: Option<RawQosField>,
    #[serde(default)]
    type_description_hash: Option<String>,
}

/// Version 9: a sequence of profiles; versions 4 to 8: a string holding that sequence.
#[derive(Deserialize)]
#[serde(untagged)]
enum RawQosField {
    Sequence(Vec<RawQos>),
    Text(String),
}

#[derive(Deserialize)]
struct RawFileInformation {
    path: String,
    starting_time: NanosecondsSinceEpoch,
    duration: Nanoseconds,
    message_count: u64,
}

impl RawMetadata {
    fn into_metadata(self) -> Result<BagMetadata, String> {
        let mut topics = Vec::new();
        for t in self.topics_with_message_count.unwrap_or_default() {
            let m = t.topic_metadata;
            let offered_qos_profiles = match m.offered_qos_profiles {
                None => Vec::new(),
                Some(RawQosField::Sequence(v)) => v.iter().map(RawQos::profile).collect(),
                Some(RawQosField::Text(s)) => qos::profiles_from_yaml(&s)
                    .map_err(|e| format!("topic {}: offered_qos_profiles: {e}", m.name))?,
            };
            topics.push(TopicInformation {
                topic_metadata: TopicMetadata {
                    name: m.name,
                    type_name: m.type_name,
                    serialization_format: m.serialization_format,
                    offered_qos_profiles,
                    type_description_hash: m.type_description_hash.unwrap_or_default(),
                },
                message_count: t.message_count,
            });
        }
        Ok(BagMetadata {
            version: self.version,
            storage_identifier: self.storage_identifier,
            duration_ns: self.duration.nanoseconds,
            starting_time_ns: self.starting_time.nanoseconds_since_epoch,
            message_count: self.message_count,
            topics_with_message_count: topics,
            compression_format: self.compression_format.unwrap_or_default(),
            compression_mode: self.compression_mode.unwrap_or_default(),
            relative_file_paths: self.relative_file_paths.unwrap_or_default(),
            files: self
                .files
                .unwrap_or_default()
                .into_iter()
                .map(|f| FileInformation {
                    path: f.path,
                    starting_time_ns: f.starting_time.nanoseconds_since_epoch,
                    duration_ns: f.duration.nanoseconds,
                    message_count: f.message_count,
                })
                .collect(),
            custom_data: self.custom_data.unwrap_or_default(),
            ros_distro: self.ros_distro.unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::qos::{Durability, Reliability};

    /// The example of the notes: three topics, two QoS forms, an empty one.
    fn example() -> BagMetadata {
        let topic = |name: &str, ty: &str, qos: Vec<QosProfile>, hash: &str, n| TopicInformation {
            topic_metadata: TopicMetadata {
                name: name.into(),
                type_name: ty.into(),
                serialization_format: "cdr".into(),
                offered_qos_profiles: qos,
                type_description_hash: hash.into(),
            },
            message_count: n,
        };
        BagMetadata {
            duration_ns: 2_500_000_000,
            starting_time_ns: 1_717_000_000_123_456_789,
            message_count: 251,
            topics_with_message_count: vec![
                topic(
                    "/joint_states",
                    "sensor_msgs/msg/JointState",
                    vec![QosProfile::discovered(
                        Reliability::Reliable,
                        Durability::Volatile,
                    )],
                    "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
                    250,
                ),
                topic(
                    "/tf_static_like",
                    "nav_msgs/msg/Path",
                    vec![
                        QosProfile::discovered(Reliability::Reliable, Durability::TransientLocal),
                        QosProfile::default(),
                    ],
                    "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
                    1,
                ),
                topic("/no_pub", "std_msgs/msg/Header", vec![], "", 0),
            ],
            relative_file_paths: vec!["run1_0.mcap".into()],
            files: vec![FileInformation {
                path: "run1_0.mcap".into(),
                starting_time_ns: 1_717_000_000_123_456_789,
                duration_ns: 2_500_000_000,
                message_count: 251,
            }],
            ros_distro: "jazzy".into(),
            ..Default::default()
        }
    }

    #[test]
    fn metadata_yaml_is_jazzys_bytes() {
        let m = example();
        assert_eq!(
            m.to_metadata_yaml(),
            include_str!("../../tests/data/bags_golden/metadata_v9_example.yaml")
        );
        assert_eq!(
            m.to_record_yaml(),
            include_str!(
                "../../tests/data/bags_golden/mcap_rosbag2_serialized_metadata_close.yaml"
            )
        );
        let open = BagMetadata {
            relative_file_paths: vec!["run1_0.mcap".into()],
            files: vec![FileInformation {
                path: "run1_0.mcap".into(),
                starting_time_ns: NO_START,
                duration_ns: 0,
                message_count: 0,
            }],
            ros_distro: "jazzy".into(),
            ..Default::default()
        };
        assert_eq!(
            open.to_record_yaml(),
            include_str!("../../tests/data/bags_golden/mcap_rosbag2_serialized_metadata_open.yaml")
        );
        assert_eq!(
            BagMetadata::default().to_record_yaml(),
            include_str!(
                "../../tests/data/bags_golden/mcap_rosbag2_serialized_metadata_empty.yaml"
            )
        );
        let custom = BagMetadata {
            starting_time_ns: 0,
            relative_file_paths: vec!["run1_0.mcap".into()],
            files: example().files,
            custom_data: BTreeMap::from([("operator".into(), "alice".into())]),
            ros_distro: "jazzy".into(),
            ..Default::default()
        };
        assert_eq!(
            custom.to_metadata_yaml(),
            include_str!("../../tests/data/bags_golden/metadata_v9_custom_data.yaml")
        );
    }

    #[test]
    fn written_metadata_reads_back() {
        let m = example();
        assert_eq!(
            BagMetadata::from_metadata_yaml(&m.to_metadata_yaml()).unwrap(),
            m
        );
        assert_eq!(
            BagMetadata::from_record_yaml(&m.to_record_yaml()).unwrap(),
            m
        );
        let mut odd = example();
        odd.custom_data
            .insert("note: x".into(), "- \"quoted\" #1\n".into());
        odd.ros_distro = String::new();
        odd.topics_with_message_count[0].topic_metadata.name = "true".into();
        // Found by the bag_files fuzzer: a channel's type with DEL in it, written raw.
        odd.topics_with_message_count[0].topic_metadata.type_name =
            "sens\u{7f}r_msgs/msg/JointState\u{85}\u{0}\u{feff} \u{2028} x".into();
        assert_eq!(
            BagMetadata::from_metadata_yaml(&odd.to_metadata_yaml()).unwrap(),
            odd
        );
    }

    proptest::proptest! {
        /// Any text a bag's channels, files or custom data can carry comes back as written.
        #[test]
        fn any_string_reads_back(name in "\\PC*", any in proptest::collection::vec(proptest::char::any(), 0..12)) {
            let mut m = example();
            let any: String = any.into_iter().collect();
            m.topics_with_message_count[0].topic_metadata.name = name.clone();
            m.topics_with_message_count[0].topic_metadata.type_name = any.clone();
            m.custom_data.insert(any.clone(), name);
            m.ros_distro = any;
            proptest::prop_assert_eq!(
                BagMetadata::from_metadata_yaml(&m.to_metadata_yaml()).unwrap(),
                m.clone()
            );
            proptest::prop_assert_eq!(BagMetadata::from_record_yaml(&m.to_record_yaml()).unwrap(), m);
        }
    }

    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(scalar("sens\u{7f}r"), "\"sens\\u007fr\"");
        assert_eq!(scalar("a \u{2028} b\u{2029}"), "\"a \\u2028 b\\u2029\"");
        assert_eq!(
            scalar("a\u{85}\u{9f}\u{feff}\u{ffff}\u{0}"),
            "\"a\\u0085\\u009f\\ufeff\\uffff\\u0000\""
        );
        assert_eq!(
            scalar("tab\there \"q\" \\"),
            "\"tab\\there \\\"q\\\" \\\\\""
        );
    }

    #[test]
    fn older_versions_read() {
        // The v8 form: QoS as a string holding integer policies (Humble/Iron writers).
        let v8 = r#"rosbag2_bagfile_information:
  version: 8
  storage_identifier: mcap
  duration:
    nanoseconds: 1500
  starting_time:
    nanoseconds_since_epoch: 1000
  message_count: 2
  topics_with_message_count:
    - topic_metadata:
        name: /chatter
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
      message_count: 2
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - chatter_0.mcap
  files:
    - path: chatter_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1000
      duration:
        nanoseconds: 1500
      message_count: 2
  custom_data: ~
  ros_distro: rolling"#;
        let m = BagMetadata::from_metadata_yaml(v8).unwrap();
        assert_eq!(m.version, 8);
        let t = &m.topics_with_message_count[0].topic_metadata;
        assert_eq!(
            t.offered_qos_profiles,
            vec![QosProfile::discovered(
                Reliability::Reliable,
                Durability::Volatile
            )]
        );
        // The v4 form (Foxy): no hash, files, custom data or distro.
        let v4 = "rosbag2_bagfile_information:\n  version: 4\n  storage_identifier: sqlite3\n  relative_file_paths:\n    - talker_0.db3\n  duration:\n    nanoseconds: 0\n  starting_time:\n    nanoseconds_since_epoch: 0\n  message_count: 0\n  topics_with_message_count:\n    - topic_metadata:\n        name: /topic\n        type: std_msgs/msg/String\n        serialization_format: cdr\n        offered_qos_profiles: ''\n      message_count: 0\n  compression_format: ''\n  compression_mode: ''\n";
        let m = BagMetadata::from_metadata_yaml(v4).unwrap();
        assert_eq!(m.storage_identifier, "sqlite3");
        assert!(m.topics_with_message_count[0]
            .topic_metadata
            .offered_qos_profiles
            .is_empty());
        for bad in [
            "",
            "rosbag2_bagfile_information: 3",
            "rosbag2_bagfile_information:\n  version: 9\n",
            "other: 1",
        ] {
            assert!(BagMetadata::from_metadata_yaml(bad).is_err(), "{bad:?}");
        }
    }
}
