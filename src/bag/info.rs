//! [`info`]: the text `ros2 bag info` (Jazzy) prints for a bag, from
//! `rosbag2_py/src/rosbag2_py/format_bag_metadata.cpp` and `ros2bag/verb/info.py`: the
//! metadata of `metadata.yaml` when the directory has one (its size: the files directly in
//! the directory), else what the storage file says. Times are shown in the local time zone,
//! as there.

use std::fmt::Display;
use std::fmt::Write as _;
use std::path::Path;

use chrono::TimeZone;

use super::metadata::BagMetadata;
use super::reader::{read_metadata_file, BagReader};
use super::{BagError, METADATA_FILE};

/// What `ros2 bag info <path>` prints to standard output (final newline included), for a bag
/// directory or a single `.mcap` file. A directory without `metadata.yaml`, which rosbag2
/// refuses, is described from its storage files.
pub fn info(path: impl AsRef<Path>) -> Result<String, BagError> {
    let path = path.as_ref();
    let (metadata, size) = if path.is_dir() && path.join(METADATA_FILE).is_file() {
        (
            read_metadata_file(&path.join(METADATA_FILE))?,
            directory_size(path)?,
        )
    } else {
        let reader = BagReader::open(path)?;
        let mut metadata = reader.storage_metadata();
        let size = if path.is_dir() {
            directory_size(path)?
        } else {
            // rosbag2 lists a single file by the path it was given.
            metadata.relative_file_paths = vec![path.to_string_lossy().into_owned()];
            std::fs::metadata(path)
                .map_err(|e| BagError::io(path, "read the size of the bag", e))?
                .len()
        };
        (metadata, size)
    };
    Ok(format_info(&metadata, size, &chrono::Local))
}

/// Bytes of the regular files directly in `dir` (rcutils' `calculate_directory_size`).
fn directory_size(dir: &Path) -> Result<u64, BagError> {
    let mut size = 0;
    let entries =
        std::fs::read_dir(dir).map_err(|e| BagError::io(dir, "list the bag directory", e))?;
    for entry in entries {
        let entry = entry.map_err(|e| BagError::io(dir, "list the bag directory", e))?;
        let meta = entry
            .metadata()
            .map_err(|e| BagError::io(&entry.path(), "read the size of", e))?;
        if meta.is_file() {
            size += meta.len();
        }
    }
    Ok(size)
}

/// Jazzy's `format_file_size`: B, KiB, MiB, GiB, TiB with one decimal above bytes.
fn file_size(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut size = bytes as f64;
    let mut unit = 0;
    while size >= 1024.0 && unit < 4 {
        size /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{size:.0} {}", UNITS[unit])
    } else {
        format!("{size:.1} {}", UNITS[unit])
    }
}

/// Whole seconds and the 9-digit fraction of `nanos`.
fn seconds(nanos: u64) -> (i64, String) {
    let secs = (nanos / 1_000_000_000).min(i64::MAX as u64) as i64;
    (secs, format!("{:09}", nanos % 1_000_000_000))
}

/// Jazzy's `format_time_point`: `May 29 2024 18:26:40.123456789 (1717000000.123456789)`.
fn time_point<Tz: TimeZone>(nanos: u64, tz: &Tz) -> String
where
    Tz::Offset: Display,
{
    let (secs, fraction) = seconds(nanos);
    let local = tz
        .timestamp_opt(secs, 0)
        .earliest()
        .map(|t| {
            (
                t.format("%b %e %Y").to_string(),
                t.format("%H:%M:%S").to_string(),
            )
        })
        .unwrap_or_else(|| ("?".into(), "?".into()));
    format!("{} {}.{fraction} ({secs}.{fraction})", local.0, local.1)
}

/// Is this a service event topic (`.../_service_event` of a `pkg/srv/Type_Event`)?
fn is_service_event_topic(name: &str, type_name: &str) -> bool {
    const TOPIC: &str = "/_service_event";
    const SUFFIX: &str = "_Event";
    name.len() > TOPIC.len()
        && name.ends_with(TOPIC)
        && type_name.len() > SUFFIX.len()
        && type_name.contains("/srv/")
        && type_name.ends_with(SUFFIX)
}

/// The text of `ros2 bag info` for `metadata` of a bag of `bag_size` bytes, times in `tz`.
pub fn format_info<Tz: TimeZone>(metadata: &BagMetadata, bag_size: u64, tz: &Tz) -> String
where
    Tz::Offset: Display,
{
    const INDENT: usize = 19; // "Topic information: "
    let m = metadata;
    let mut o = String::from("\n");
    o.push_str("Files:             ");
    if m.relative_file_paths.is_empty() {
        o.push('\n');
    }
    for (i, p) in m.relative_file_paths.iter().enumerate() {
        if i > 0 {
            o.push_str(&" ".repeat(INDENT));
        }
        let _ = writeln!(o, "{p}");
    }
    let (topics, services): (Vec<_>, Vec<_>) = m.topics_with_message_count.iter().partition(|t| {
        !is_service_event_topic(&t.topic_metadata.name, &t.topic_metadata.type_name)
    });
    let service_messages: u64 = services.iter().map(|t| t.message_count).sum();
    let end = m.starting_time_ns.saturating_add(m.duration_ns);
    let distro = if m.ros_distro.is_empty() {
        "unknown"
    } else {
        &m.ros_distro
    };
    let (dur_s, dur_f) = seconds(m.duration_ns);
    let _ = writeln!(o, "Bag size:          {}", file_size(bag_size));
    let _ = writeln!(o, "Storage id:        {}", m.storage_identifier);
    let _ = writeln!(o, "ROS Distro:        {distro}");
    let _ = writeln!(o, "Duration:          {dur_s}.{dur_f}s");
    let _ = writeln!(
        o,
        "Start:             {}",
        time_point(m.starting_time_ns, tz)
    );
    let _ = writeln!(o, "End:               {}", time_point(end, tz));
    let _ = writeln!(
        o,
        "Messages:          {}",
        m.message_count.saturating_sub(service_messages)
    );
    o.push_str("Topic information: ");
    if topics.is_empty() {
        o.push('\n');
    }
    for (i, t) in topics.iter().enumerate() {
        if i > 0 {
            o.push_str(&" ".repeat(INDENT));
        }
        let tm = &t.topic_metadata;
        let _ = writeln!(
            o,
            "Topic: {} | Type: {} | Count: {} | Serialization Format: {}",
            tm.name, tm.type_name, t.message_count, tm.serialization_format
        );
    }
    let _ = writeln!(o, "Service:           {}", services.len());
    o.push_str("Service information: ");
    for (i, t) in services.iter().enumerate() {
        if i > 0 {
            o.push_str(&" ".repeat(INDENT + 2));
        }
        let tm = &t.topic_metadata;
        let _ = writeln!(
            o,
            "Service: {} | Type: {} | Event Count: {} | Serialization Format: {}",
            &tm.name[..tm.name.len() - "/_service_event".len()],
            &tm.type_name[..tm.type_name.len() - "_Event".len()],
            t.message_count,
            tm.serialization_format
        );
    }
    // Python's print() ends the output with a newline.
    o.push('\n');
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::{FileInformation, TopicInformation, TopicMetadata};

    fn topic(name: &str, ty: &str, n: u64) -> TopicInformation {
        TopicInformation {
            topic_metadata: TopicMetadata {
                name: name.into(),
                type_name: ty.into(),
                serialization_format: "cdr".into(),
                offered_qos_profiles: vec![],
                type_description_hash: String::new(),
            },
            message_count: n,
        }
    }

    #[test]
    fn layout_is_rosbag2s() {
        let m = BagMetadata {
            duration_ns: 2_500_000_000,
            starting_time_ns: 1_717_000_000_123_456_789,
            message_count: 254,
            topics_with_message_count: vec![
                topic("/joint_states", "sensor_msgs/msg/JointState", 250),
                topic("/edge_servo/edge", "edge_servo/msg/EdgeObservation", 1),
                topic(
                    "/set_params/_service_event",
                    "rcl_interfaces/srv/SetParameters_Event",
                    3,
                ),
            ],
            relative_file_paths: vec!["run_0.mcap".into(), "run_1.mcap".into()],
            files: vec![FileInformation {
                path: "run_0.mcap".into(),
                starting_time_ns: 0,
                duration_ns: 0,
                message_count: 0,
            }],
            ros_distro: "jazzy".into(),
            ..Default::default()
        };
        let tz = chrono::FixedOffset::east_opt(2 * 3600).unwrap();
        let want = "
Files:             run_0.mcap
                   run_1.mcap
Bag size:          1.5 MiB
Storage id:        mcap
ROS Distro:        jazzy
Duration:          2.500000000s
Start:             May 29 2024 18:26:40.123456789 (1717000000.123456789)
End:               May 29 2024 18:26:42.623456789 (1717000002.623456789)
Messages:          251
Topic information: Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 250 | Serialization Format: cdr
                   Topic: /edge_servo/edge | Type: edge_servo/msg/EdgeObservation | Count: 1 | Serialization Format: cdr
Service:           1
Service information: Service: /set_params | Type: rcl_interfaces/srv/SetParameters | Event Count: 3 | Serialization Format: cdr

";
        assert_eq!(format_info(&m, 1_572_864, &tz), want);
    }

    #[test]
    fn empty_bag_and_sizes() {
        let m = BagMetadata::default();
        let text = format_info(&m, 300, &chrono::Utc);
        assert_eq!(
            text,
            "
Files:             
Bag size:          300 B
Storage id:        mcap
ROS Distro:        unknown
Duration:          0.000000000s
Start:             Apr 11 2262 23:47:16.854775807 (9223372036.854775807)
End:               Apr 11 2262 23:47:16.854775807 (9223372036.854775807)
Messages:          0
Topic information: 
Service:           0
Service information: 
"
        );
        assert_eq!(file_size(1023), "1023 B");
        assert_eq!(file_size(1024), "1.0 KiB");
        assert_eq!(file_size(5 * 1024 * 1024 * 1024 + 1), "5.0 GiB");
        assert_eq!(
            time_point(3_000_000_005, &chrono::Utc),
            "Jan  1 1970 00:00:03.000000005 (3.000000005)"
        );
    }
}
