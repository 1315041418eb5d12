//! The QoS profiles a bag records for each topic (`offered_qos_profiles`): the policies of
//! rmw (`rmw_qos_profile_t`), written in the YAML form of rosbag2 Jazzy (metadata version 9,
//! policy names such as `reliable`), read in that form and in the integer form of Humble and
//! Iron (version 4 to 8, `reliability: 1`). Durations are `{sec, nsec}` as rmw's
//! `rmw_time_t`.

use std::fmt::Write as _;

use serde::Deserialize;

/// `history` policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum History {
    /// The middleware's default.
    SystemDefault,
    /// Keep the last `depth` samples.
    KeepLast,
    /// Keep all samples, up to the middleware's resource limits.
    KeepAll,
    /// Not known: not reported by DDS discovery, or an unrecognized name or value.
    Unknown,
}

/// `reliability` policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reliability {
    /// The middleware's default.
    SystemDefault,
    /// Lost samples are retransmitted until delivered.
    Reliable,
    /// Samples may be lost; none is retransmitted.
    BestEffort,
    /// Not known: an unrecognized name or value.
    Unknown,
    /// Reliable when every matched endpoint offers it, else best effort (Iron and later).
    BestAvailable,
}

/// `durability` policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Durability {
    /// The middleware's default.
    SystemDefault,
    /// The publisher keeps its last samples for subscriptions that join late.
    TransientLocal,
    /// Late-joining subscriptions get no earlier samples.
    Volatile,
    /// Not known: an unrecognized name or value.
    Unknown,
    /// Transient local when every matched endpoint offers it, else volatile (Iron and later).
    BestAvailable,
}

/// `liveliness` policy. rmw's deprecated `MANUAL_BY_NODE` (2) has no name in Jazzy and reads
/// as [`Liveliness::Unknown`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Liveliness {
    /// The middleware's default.
    SystemDefault,
    /// The middleware asserts the publisher alive while its node runs.
    Automatic,
    /// The publisher asserts itself alive, by publishing or by an explicit call.
    ManualByTopic,
    /// Not known: an unrecognized name or value, or `MANUAL_BY_NODE`.
    Unknown,
    /// Manual by topic when a matched endpoint requires it, else automatic (Iron and later).
    BestAvailable,
}

/// Names and rmw enum values of each policy, in Jazzy's `rmw_qos_*_policy_to_str` spelling.
macro_rules! policy {
    ($ty:ident { $($variant:ident = $int:literal : $name:literal),* $(,)? }) => {
        impl $ty {
            /// The Jazzy name (`rmw_qos_*_policy_to_str`).
            pub fn as_str(self) -> &'static str {
                match self { $($ty::$variant => $name),* }
            }
            /// The rmw enum value, as Humble and Iron write it.
            pub fn as_int(self) -> i64 {
                match self { $($ty::$variant => $int),* }
            }
            /// From a Jazzy name; any other string is `Unknown`, as in rmw.
            pub fn from_name(name: &str) -> Self {
                match name { $($name => $ty::$variant,)* _ => $ty::Unknown }
            }
            /// From an rmw enum value; out of range is `Unknown`.
            pub fn from_int(value: i64) -> Self {
                match value { $($int => $ty::$variant,)* _ => $ty::Unknown }
            }
        }
    };
}

policy!(History {
    SystemDefault = 0: "system_default",
    KeepLast = 1: "keep_last",
    KeepAll = 2: "keep_all",
    Unknown = 3: "unknown",
});
policy!(Reliability {
    SystemDefault = 0: "system_default",
    Reliable = 1: "reliable",
    BestEffort = 2: "best_effort",
    Unknown = 3: "unknown",
    BestAvailable = 4: "best_available",
});
policy!(Durability {
    SystemDefault = 0: "system_default",
    TransientLocal = 1: "transient_local",
    Volatile = 2: "volatile",
    Unknown = 3: "unknown",
    BestAvailable = 4: "best_available",
});
policy!(Liveliness {
    SystemDefault = 0: "system_default",
    Automatic = 1: "automatic",
    ManualByTopic = 3: "manual_by_topic",
    Unknown = 4: "unknown",
    BestAvailable = 5: "best_available",
});

/// A QoS duration as rmw's `rmw_time_t`: `sec` [s] plus `nsec` [ns].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct RmwDuration {
    /// Whole seconds [s].
    pub sec: u64,
    /// Nanoseconds added to `sec` [ns].
    pub nsec: u64,
}

impl RmwDuration {
    /// `RMW_DURATION_INFINITE`: what DDS discovery reports for "no deadline/lifespan/lease".
    pub const INFINITE: RmwDuration = RmwDuration {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
    /// `RMW_DURATION_UNSPECIFIED`: the rmw default.
    pub const UNSPECIFIED: RmwDuration = RmwDuration { sec: 0, nsec: 0 };

    /// Total nanoseconds, saturating at `i64::MAX` as `rmw_time_equal` compares them.
    pub fn total_nanos(self) -> u64 {
        let total = u128::from(self.sec) * 1_000_000_000 + u128::from(self.nsec);
        total.min(i64::MAX as u128) as u64
    }

    /// Rosbag2's reading of a recorded duration: the "infinity" values older rmw
    /// implementations reported (Cyclone, Fast-RTPS, Connext) become [`Self::INFINITE`].
    fn normalized(self) -> Self {
        const FASTRTPS: RmwDuration = RmwDuration {
            sec: 0x7FFF_FFFF,
            nsec: 0xFFFF_FFFF,
        };
        const CONNEXT: RmwDuration = RmwDuration {
            sec: 0x7FFF_FFFF,
            nsec: 0x7FFF_FFFF,
        };
        let n = self.total_nanos();
        if n == Self::INFINITE.total_nanos()
            || n == FASTRTPS.total_nanos()
            || n == CONNEXT.total_nanos()
        {
            Self::INFINITE
        } else {
            self
        }
    }
}

/// One offered QoS profile of a topic, the policies rosbag2 records per publisher.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct QosProfile {
    /// History policy: which samples are kept for delivery.
    pub history: History,
    /// Queue depth for `KeepLast`; 0 when unknown (DDS discovery does not report it).
    pub depth: u64,
    /// Reliability policy: whether lost samples are retransmitted.
    pub reliability: Reliability,
    /// Durability policy: whether late-joining subscriptions get earlier samples.
    pub durability: Durability,
    /// Deadline policy: the longest expected period between two messages.
    pub deadline: RmwDuration,
    /// Lifespan policy: the age after which a published message is no longer delivered.
    pub lifespan: RmwDuration,
    /// Liveliness policy: how the publisher is asserted alive.
    pub liveliness: Liveliness,
    /// Lease duration of the liveliness policy: the longest time between two assertions
    /// before the publisher counts as not alive.
    pub liveliness_lease_duration: RmwDuration,
    /// Whether the topic name is used as is in DDS, without ROS's `rt/` prefix.
    pub avoid_ros_namespace_conventions: bool,
}

impl Default for QosProfile {
    /// rclcpp's default: keep last 10, reliable, volatile, automatic liveliness, rmw default
    /// durations.
    fn default() -> Self {
        QosProfile {
            history: History::KeepLast,
            depth: 10,
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            deadline: RmwDuration::UNSPECIFIED,
            lifespan: RmwDuration::UNSPECIFIED,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: RmwDuration::UNSPECIFIED,
            avoid_ros_namespace_conventions: false,
        }
    }
}

impl QosProfile {
    /// What rosbag2 Jazzy records for a publisher found by DDS discovery, which reports
    /// reliability and durability but neither history nor depth, and infinite durations.
    pub fn discovered(reliability: Reliability, durability: Durability) -> Self {
        QosProfile {
            history: History::Unknown,
            depth: 0,
            reliability,
            durability,
            deadline: RmwDuration::INFINITE,
            lifespan: RmwDuration::INFINITE,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: RmwDuration::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    /// This profile as a YAML block-sequence item whose `- ` starts at column `indent`,
    /// each line ended by a newline, exactly as yaml-cpp emits rosbag2's node.
    pub(crate) fn write_yaml_item(&self, out: &mut String, indent: usize) {
        let i = indent + 2;
        let j = indent + 4;
        let duration = |out: &mut String, key: &str, d: RmwDuration| {
            let _ = writeln!(out, "{:i$}{key}:", "");
            let _ = writeln!(out, "{:j$}sec: {}", "", d.sec);
            let _ = writeln!(out, "{:j$}nsec: {}", "", d.nsec);
        };
        let _ = writeln!(out, "{:indent$}- history: {}", "", self.history.as_str());
        let _ = writeln!(out, "{:i$}depth: {}", "", self.depth);
        let _ = writeln!(out, "{:i$}reliability: {}", "", self.reliability.as_str());
        let _ = writeln!(out, "{:i$}durability: {}", "", self.durability.as_str());
        duration(out, "deadline", self.deadline);
        duration(out, "lifespan", self.lifespan);
        let _ = writeln!(out, "{:i$}liveliness: {}", "", self.liveliness.as_str());
        duration(
            out,
            "liveliness_lease_duration",
            self.liveliness_lease_duration,
        );
        let _ = writeln!(
            out,
            "{:i$}avoid_ros_namespace_conventions: {}",
            "", self.avoid_ros_namespace_conventions
        );
    }
}

/// The profiles as the string of the MCAP channel metadata key `offered_qos_profiles`
/// (rosbag2's `serialize_rclcpp_qos_vector`, Jazzy form): a YAML sequence, no final newline,
/// `[]` when empty.
pub fn profiles_to_yaml(profiles: &[QosProfile]) -> String {
    if profiles.is_empty() {
        return "[]".to_owned();
    }
    let mut out = String::new();
    for p in profiles {
        p.write_yaml_item(&mut out, 0);
    }
    out.pop();
    out
}

/// A policy as written: an rmw integer (Humble, Iron) or a name (Jazzy).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum RawPolicy {
    Int(i64),
    Name(String),
}

#[derive(Debug, Clone, Copy, Default, Deserialize)]
struct RawDuration {
    #[serde(default)]
    sec: u64,
    #[serde(default)]
    nsec: u64,
}

#[derive(Debug, Clone, Deserialize)]
pub(crate) struct RawQos {
    history: RawPolicy,
    #[serde(default)]
    depth: u64,
    reliability: RawPolicy,
    durability: RawPolicy,
    #[serde(default)]
    deadline: RawDuration,
    #[serde(default)]
    lifespan: RawDuration,
    #[serde(default = "raw_system_default")]
    liveliness: RawPolicy,
    #[serde(default)]
    liveliness_lease_duration: RawDuration,
    #[serde(default)]
    avoid_ros_namespace_conventions: bool,
}

fn raw_system_default() -> RawPolicy {
    RawPolicy::Int(0)
}

impl RawQos {
    /// As rosbag2's `convert<rclcpp::QoS>::decode`: integers (Humble/Iron) or names (Jazzy).
    pub(crate) fn profile(&self) -> QosProfile {
        fn pick<T>(p: &RawPolicy, from_int: fn(i64) -> T, from_name: fn(&str) -> T) -> T {
            match p {
                RawPolicy::Int(i) => from_int(*i),
                RawPolicy::Name(s) => from_name(s),
            }
        }
        let duration = |d: RawDuration| {
            RmwDuration {
                sec: d.sec,
                nsec: d.nsec,
            }
            .normalized()
        };
        QosProfile {
            history: pick(&self.history, History::from_int, History::from_name),
            depth: self.depth,
            reliability: pick(
                &self.reliability,
                Reliability::from_int,
                Reliability::from_name,
            ),
            durability: pick(
                &self.durability,
                Durability::from_int,
                Durability::from_name,
            ),
            deadline: duration(self.deadline),
            lifespan: duration(self.lifespan),
            liveliness: pick(
                &self.liveliness,
                |i| {
                    if i == 2 {
                        Liveliness::Unknown // MANUAL_BY_NODE, deprecated
                    } else {
                        Liveliness::from_int(i)
                    }
                },
                Liveliness::from_name,
            ),
            liveliness_lease_duration: duration(self.liveliness_lease_duration),
            avoid_ros_namespace_conventions: self.avoid_ros_namespace_conventions,
        }
    }
}

/// Reads `offered_qos_profiles` from its string form (MCAP channel metadata, or metadata.yaml
/// before version 9): a YAML sequence of profiles with names or integers; empty is none.
pub fn profiles_from_yaml(text: &str) -> Result<Vec<QosProfile>, String> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let raw: Option<Vec<RawQos>> = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
    Ok(raw
        .unwrap_or_default()
        .iter()
        .map(RawQos::profile)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn golden(name: &str) -> &'static str {
        match name {
            "0" => include_str!("../../tests/data/bags_golden/channel_offered_qos_profiles_0.txt"),
            "1" => include_str!("../../tests/data/bags_golden/channel_offered_qos_profiles_1.txt"),
            _ => include_str!("../../tests/data/bags_golden/channel_offered_qos_profiles_2.txt"),
        }
    }

    fn two_profiles() -> Vec<QosProfile> {
        vec![
            QosProfile::discovered(Reliability::Reliable, Durability::TransientLocal),
            QosProfile::default(),
        ]
    }

    #[test]
    fn jazzy_strings_are_yaml_cpps_bytes() {
        assert_eq!(profiles_to_yaml(&[]), golden("0"));
        assert_eq!(
            profiles_to_yaml(&[QosProfile::discovered(
                Reliability::Reliable,
                Durability::Volatile
            )]),
            golden("1")
        );
        assert_eq!(profiles_to_yaml(&two_profiles()), golden("2"));
    }

    #[test]
    fn both_forms_read() {
        assert_eq!(profiles_from_yaml(golden("2")).unwrap(), two_profiles());
        assert_eq!(profiles_from_yaml(golden("0")).unwrap(), vec![]);
        assert_eq!(profiles_from_yaml("").unwrap(), vec![]);
        // Humble / Iron (rosbag2 jazzy's own v8 test bag), integers.
        let v8 = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";
        assert_eq!(
            profiles_from_yaml(v8).unwrap(),
            vec![QosProfile::discovered(
                Reliability::Reliable,
                Durability::Volatile
            )]
        );
        // Foxy-era "infinity" of Fast-RTPS, and unknown names.
        let old = "- history: 1\n  depth: 5\n  reliability: 2\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 2\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 2147483647\n  avoid_ros_namespace_conventions: true";
        let p = profiles_from_yaml(old).unwrap()[0];
        assert_eq!(p.history, History::KeepLast);
        assert_eq!(p.depth, 5);
        assert_eq!(p.reliability, Reliability::BestEffort);
        assert_eq!(p.durability, Durability::TransientLocal);
        assert_eq!(p.deadline, RmwDuration::INFINITE);
        assert_eq!(p.lifespan, RmwDuration::UNSPECIFIED);
        assert_eq!(p.liveliness, Liveliness::Unknown);
        assert_eq!(p.liveliness_lease_duration, RmwDuration::INFINITE);
        assert!(p.avoid_ros_namespace_conventions);
        let odd = "- history: sometimes\n  reliability: best_available\n  durability: 9";
        let p = profiles_from_yaml(odd).unwrap()[0];
        assert_eq!(
            (p.history, p.reliability, p.durability),
            (
                History::Unknown,
                Reliability::BestAvailable,
                Durability::Unknown
            )
        );
        assert!(profiles_from_yaml("- history: [1").is_err());
        assert!(profiles_from_yaml("just a string").is_err());
    }

    #[test]
    fn every_policy_name_and_int_round_trips() {
        for h in [
            History::SystemDefault,
            History::KeepLast,
            History::KeepAll,
            History::Unknown,
        ] {
            assert_eq!(History::from_name(h.as_str()), h);
            assert_eq!(History::from_int(h.as_int()), h);
        }
        for l in [
            Liveliness::SystemDefault,
            Liveliness::Automatic,
            Liveliness::ManualByTopic,
            Liveliness::Unknown,
            Liveliness::BestAvailable,
        ] {
            assert_eq!(Liveliness::from_name(l.as_str()), l);
            assert_eq!(Liveliness::from_int(l.as_int()), l);
        }
    }
}
