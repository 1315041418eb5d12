//! rosbag2 bags on MCAP, as ROS 2 Jazzy writes them: a directory with `metadata.yaml`
//! (version 9) beside `<name>_0.mcap` (profile `ros2`, schema encoding `ros2msg`, message
//! encoding `cdr`), readable by `ros2 bag info/play`, Foxglove, `mcap-ros2-support` and
//! `rosbags`.
//!
//! * [`BagWriter`] records messages as they come, in chunks closed by size and by log time,
//!   so that a recorder killed at any moment leaves a file readable up to its last chunk.
//! * [`BagReader`] opens a bag directory (with or without `metadata.yaml`) or a bare `.mcap`
//!   and yields its messages in log-time order; a truncated file still yields the messages
//!   of its complete chunks, and what is damaged is reported with file and byte offset.
//! * [`repair`] rebuilds a complete file and `metadata.yaml` after a killed recorder.
//! * [`info`] prints what `ros2 bag info` prints.
//!
//! Times are nanoseconds since the Unix epoch: the log time is when the recorder received the
//! message, the publish time when it was sent (DDS source timestamp), as in rosbag2.
//!
//! ```
//! use edge_servo::bag::{BagReader, BagWriter, BagWriterOptions, QosProfile, TopicSpec};
//! use edge_servo::ros::msg::JointState;
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("run");
//! let mut bag = BagWriter::create(&path, BagWriterOptions::default()).unwrap();
//! let topic = bag
//!     .add_topic(TopicSpec::of::<JointState>("/joint_states", vec![QosProfile::default()]))
//!     .unwrap();
//! bag.write_message(topic, 1_000, 990, &JointState::default()).unwrap();
//! bag.finish().unwrap();
//!
//! let reader = BagReader::open(&path).unwrap();
//! assert_eq!(reader.message_count(), 1);
//! let m = reader.messages().next().unwrap().unwrap();
//! assert_eq!((m.topic.name.as_str(), m.log_time_ns), ("/joint_states", 1_000));
//! let js: JointState = m.decode().unwrap();
//! assert_eq!(js, JointState::default());
//! ```

use std::path::{Path, PathBuf};

mod info;
mod metadata;
mod qos;
mod reader;
mod repair;
mod scan;
mod writer;

pub use info::{format_info, info};
pub use metadata::{
    BagMetadata, FileInformation, TopicInformation, TopicMetadata, METADATA_VERSION, NO_START,
};
pub use qos::{
    profiles_from_yaml, profiles_to_yaml, Durability, History, Liveliness, QosProfile, Reliability,
    RmwDuration,
};
pub use reader::{BagMessage, BagReader, Messages, TopicInfo};
pub use repair::{repair, RepairReport, RepairedFile};
pub use scan::Damage;
pub use writer::{BagWriter, BagWriterOptions, ChunkCompression, TopicId, TopicSpec};

/// Name of the metadata file of a bag directory.
pub const METADATA_FILE: &str = "metadata.yaml";

/// What went wrong with a bag: which file, which record at which byte, what.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{}: cannot {action}: {source}", .path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not an MCAP file: {reason}", .path.display())]
    NotMcap { path: PathBuf, reason: String },
    #[error("{}: {record} record at byte {offset}: {reason}", .path.display())]
    Record {
        path: PathBuf,
        record: &'static str,
        offset: u64,
        reason: String,
    },
    #[error("{}: {reason}", .path.display())]
    Metadata { path: PathBuf, reason: String },
    #[error("{}: {what} is not supported", .path.display())]
    Unsupported { path: PathBuf, what: String },
    #[error("{} already exists; a bag is written into a new directory", .path.display())]
    Exists { path: PathBuf },
    #[error("{}: no .mcap storage file found", .path.display())]
    NoStorage { path: PathBuf },
    #[error("{}: writing the MCAP file: {source}", .path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("topic {topic}: {reason}")]
    Topic { topic: String, reason: String },
    #[error("message on {topic} at log time {log_time_ns} ns: {source}")]
    Decode {
        topic: String,
        log_time_ns: u64,
        #[source]
        source: crate::ros::CdrError,
    },
}

impl BagError {
    fn io(path: &Path, action: &'static str, source: std::io::Error) -> Self {
        BagError::Io {
            path: path.to_owned(),
            action,
            source,
        }
    }
}

#[cfg(test)]
mod tests;
