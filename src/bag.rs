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
    /// A file system operation on a bag file or directory failed.
    #[error("{}: cannot {action}: {source}", .path.display())]
    Io {
        /// File or directory the operation was on.
        path: PathBuf,
        /// What was being done, as a verb phrase ("open the storage file").
        action: &'static str,
        /// Error of the operating system.
        #[source]
        source: std::io::Error,
    },
    /// A storage file does not start with the MCAP magic.
    #[error("{}: not an MCAP file: {reason}", .path.display())]
    NotMcap {
        /// Storage file.
        path: PathBuf,
        /// What the file starts with instead.
        reason: String,
    },
    /// An MCAP record cannot be read: a bad length, a failed CRC, or contents that do not parse.
    #[error("{}: {record} record at byte {offset}: {reason}", .path.display())]
    Record {
        /// Storage file.
        path: PathBuf,
        /// MCAP record type ("Chunk").
        record: &'static str,
        /// Byte offset of the record in the file.
        offset: u64,
        /// What is wrong with the record.
        reason: String,
    },
    /// `metadata.yaml` does not parse or lists a file not in the bag, or a path cannot be a bag
    /// directory (not a directory, or no UTF-8 name).
    #[error("{}: {reason}", .path.display())]
    Metadata {
        /// Metadata file or bag directory.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The bag uses what this reader does not read: a storage other than MCAP (such as
    /// sqlite3), or rosbag2 file compression.
    #[error("{}: {what} is not supported", .path.display())]
    Unsupported {
        /// File that uses the feature.
        path: PathBuf,
        /// The feature.
        what: String,
    },
    /// The directory to write a new bag into already exists.
    #[error("{} already exists; a bag is written into a new directory", .path.display())]
    Exists {
        /// Bag directory.
        path: PathBuf,
    },
    /// A bag directory, or its `metadata.yaml`, holds no `.mcap` storage file.
    #[error("{}: no .mcap storage file found", .path.display())]
    NoStorage {
        /// Bag directory or metadata file.
        path: PathBuf,
    },
    /// The MCAP writer failed.
    #[error("{}: writing the MCAP file: {source}", .path.display())]
    Write {
        /// Storage file being written.
        path: PathBuf,
        /// Error of the MCAP writer.
        #[source]
        source: mcap::McapError,
    },
    /// A topic is misused (no name, added twice with another type or QoS, not of this bag, of
    /// another type than the message), or a message for it does not serialize.
    #[error("topic {topic}: {reason}")]
    Topic {
        /// Topic name, or `#<index>` for a topic id.
        topic: String,
        /// What is wrong.
        reason: String,
    },
    /// A message's CDR data does not decode as its topic's type.
    #[error("message on {topic} at log time {log_time_ns} ns: {source}")]
    Decode {
        /// Topic of the message.
        topic: String,
        /// Log time of the message [ns].
        log_time_ns: u64,
        /// Error of the CDR decoder.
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
