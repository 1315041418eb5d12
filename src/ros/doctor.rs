//! Hints in the manner of `ros2 doctor`, from what the node's DDS participant has discovered:
//! the common mistakes of a cell that "sees nothing", said by the node that sees it.
//!
//! - An input topic that nothing on the domain publishes: the publisher runs on another
//!   `ROS_DOMAIN_ID`, or the discovery range (`ROS_AUTOMATIC_DISCOVERY_RANGE`,
//!   `ROS_LOCALHOST_ONLY`) keeps them apart, or the topic name differs (a remap).
//! - An input topic published only with another type, or only best effort where the node's
//!   subscription is reliable: discovered, but DDS does not match them.
//! - A Fast DDS subscriber (rclpy, rclcpp, `ros2 topic echo`) of a large message such as an
//!   image: with Fast DDS's default socket buffer it loses most of the fragments RustDDS sends
//!   (the README's Fast DDS profile fixes it). The writer is best effort, so RustDDS gets no
//!   loss feedback; the vendor id of the reader's participant is the one signal there is.
//!
//! The logic is pure (discovered endpoints in, sentences out) so that it is tested without a
//! graph; [`crate::ros::node::RosNode`] feeds it from RustDDS's discovery database.

use crate::ros::node::DdsDomain;

/// The vendor id of eProsima's Fast DDS, the first two bytes of its participants' GUID prefix
/// (RTPS 2.5 section 9.3.1.5 recommends that prefixes start with the vendor id; Fast DDS and
/// RustDDS both do).
pub const FAST_DDS: [u8; 2] = [0x01, 0x0f];

/// DDS type names of messages large enough to be sent in many fragments.
pub const FRAGMENTED_TYPES: &[&str] = &["sensor_msgs::msg::dds_::Image_"];

/// One subscription of the node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Input {
    /// The ROS topic name, resolved (`/joint_states`).
    pub topic: String,
    /// The DDS type name (`sensor_msgs::msg::dds_::JointState_`).
    pub dds_type: String,
    /// Whether the subscription is reliable (a best-effort writer does not match it).
    pub reliable: bool,
}

/// One endpoint another participant announced.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remote {
    /// The ROS topic name (`/joint_states`), from the DDS name (`rt/joint_states`).
    pub topic: String,
    /// The DDS type name.
    pub dds_type: String,
    /// Whether the endpoint is reliable.
    pub reliable: bool,
    /// The endpoint's GUID, as text: what tells one endpoint from another.
    pub guid: String,
    /// The first two bytes of its participant's GUID prefix: the vendor id.
    pub vendor: [u8; 2],
}

impl Remote {
    /// The ROS topic name of a DDS topic name: `rt/joint_states` is `/joint_states`; names
    /// outside the ROS topic prefix (services `rq/`, `rr/`, DDS-only topics) give None.
    pub fn ros_topic(dds_topic: &str) -> Option<String> {
        dds_topic.strip_prefix("rt/").map(|t| format!("/{t}"))
    }

    /// Whether its participant is Fast DDS.
    pub fn is_fast_dds(&self) -> bool {
        self.vendor == FAST_DDS
    }
}

/// Where the node looks for peers, named in the hints.
fn where_(d: &DdsDomain) -> String {
    format!(
        "on ROS_DOMAIN_ID {}{}",
        d.id,
        if d.localhost_only {
            " on this host (discovery range LOCALHOST)"
        } else {
            ""
        }
    )
}

/// `sensor_msgs::msg::dds_::JointState_` as a ROS user writes it: `sensor_msgs/msg/JointState`.
pub fn ros_type(dds_type: &str) -> String {
    dds_type
        .replace("::dds_::", "::")
        .trim_end_matches('_')
        .replace("::", "/")
}

/// Why an input may receive nothing, one sentence per input that has a problem: nothing
/// publishes it on the domain, or its publishers do not match the subscription (type, QoS).
/// Inputs with a matching publisher give nothing.
pub fn input_hints(inputs: &[Input], writers: &[Remote], discovery: &DdsDomain) -> Vec<String> {
    inputs
        .iter()
        .filter_map(|input| {
            let on_topic: Vec<&Remote> =
                writers.iter().filter(|w| w.topic == input.topic).collect();
            if on_topic.is_empty() {
                return Some(format!(
                    "nothing publishes {} {}: is its publisher on another ROS_DOMAIN_ID, kept \
                     apart by ROS_AUTOMATIC_DISCOVERY_RANGE, or on a remapped name?",
                    input.topic,
                    where_(discovery)
                ));
            }
            let typed: Vec<&&Remote> = on_topic
                .iter()
                .filter(|w| w.dds_type == input.dds_type)
                .collect();
            if typed.is_empty() {
                let mut types: Vec<String> =
                    on_topic.iter().map(|w| ros_type(&w.dds_type)).collect();
                types.sort();
                types.dedup();
                return Some(format!(
                    "{} is published as {}, this node takes {}: they do not match",
                    input.topic,
                    types.join(", "),
                    ros_type(&input.dds_type)
                ));
            }
            if input.reliable && typed.iter().all(|w| !w.reliable) {
                return Some(format!(
                    "{} has only best-effort publishers ({}), this node's subscription is \
                     reliable: they do not match; publish it reliable (ros2 topic pub \
                     --qos-reliability reliable)",
                    input.topic,
                    typed.len()
                ));
            }
            None
        })
        .collect()
}

/// The warning for a reader of one of the node's fragmented topics that runs on Fast DDS, or
/// None for any other reader. `profile` is the package's Fast DDS profile
/// (`params/fastdds_rclpy.xml` in its share directory).
pub fn fragment_loss_hint(reader: &Remote, profile: &std::path::Path) -> Option<String> {
    (reader.is_fast_dds() && FRAGMENTED_TYPES.contains(&reader.dds_type.as_str())).then(|| {
        format!(
            "a Fast DDS subscriber (rclpy, rclcpp, ros2 topic echo) reads {}: with Fast DDS's \
             default socket buffer it loses most of these {} messages; unless it runs with \
             FASTRTPS_DEFAULT_PROFILES_FILE={} (or its own larger listenSocketBufferSize), \
             restart it so (see the README)",
            reader.topic,
            ros_type(&reader.dds_type),
            profile.display()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const JS: &str = "sensor_msgs::msg::dds_::JointState_";

    fn input(topic: &str, reliable: bool) -> Input {
        Input {
            topic: topic.into(),
            dds_type: JS.into(),
            reliable,
        }
    }

    fn remote(topic: &str, dds_type: &str, reliable: bool, vendor: [u8; 2]) -> Remote {
        Remote {
            topic: topic.into(),
            dds_type: dds_type.into(),
            reliable,
            guid: format!("{topic} {vendor:?}"),
            vendor,
        }
    }

    const HERE: DdsDomain = DdsDomain {
        id: 5,
        localhost_only: false,
    };

    #[test]
    fn an_input_nobody_publishes_names_the_domain_and_the_discovery_range() {
        let hints = input_hints(&[input("/joint_states", false)], &[], &HERE);
        assert_eq!(hints.len(), 1);
        assert!(hints[0].starts_with("nothing publishes /joint_states on ROS_DOMAIN_ID 5:"));
        assert!(hints[0].contains("ROS_AUTOMATIC_DISCOVERY_RANGE"));
        let local = DdsDomain {
            localhost_only: true,
            ..HERE
        };
        let hints = input_hints(&[input("/joint_states", false)], &[], &local);
        assert!(hints[0].contains("on this host (discovery range LOCALHOST)"));
    }

    #[test]
    fn a_matching_publisher_gives_no_hint_and_others_on_other_topics_do_not_count() {
        let writers = [
            remote("/joint_states", JS, true, FAST_DDS),
            remote("/other", JS, true, FAST_DDS),
        ];
        assert!(input_hints(&[input("/joint_states", true)], &writers, &HERE).is_empty());
        // A best-effort reader matches a reliable writer too.
        assert!(input_hints(&[input("/joint_states", false)], &writers, &HERE).is_empty());
        let hints = input_hints(&[input("/elsewhere", false)], &writers, &HERE);
        assert!(
            hints[0].starts_with("nothing publishes /elsewhere"),
            "{hints:?}"
        );
    }

    #[test]
    fn another_type_or_a_best_effort_writer_for_a_reliable_reader_is_named() {
        let other = [remote(
            "/joint_states",
            "std_msgs::msg::dds_::String_",
            true,
            FAST_DDS,
        )];
        let hints = input_hints(&[input("/joint_states", false)], &other, &HERE);
        assert_eq!(
            hints,
            [
                "/joint_states is published as std_msgs/msg/String, this node takes \
              sensor_msgs/msg/JointState: they do not match"
            ]
        );
        let best_effort = [remote("/joint_states", JS, false, FAST_DDS)];
        let hints = input_hints(&[input("/joint_states", true)], &best_effort, &HERE);
        assert!(
            hints[0].starts_with("/joint_states has only best-effort publishers (1)"),
            "{hints:?}"
        );
        assert!(input_hints(&[input("/joint_states", false)], &best_effort, &HERE).is_empty());
    }

    #[test]
    fn only_a_fast_dds_reader_of_images_is_warned_about() {
        let image = "sensor_msgs::msg::dds_::Image_";
        let profile = std::path::Path::new("/share/edge_servo/params/fastdds_rclpy.xml");
        let hint = fragment_loss_hint(
            &remote("/camera/image_raw", image, false, FAST_DDS),
            profile,
        )
        .expect("a Fast DDS image reader");
        assert!(hint.contains("/camera/image_raw"), "{hint}");
        assert!(
            hint.contains(
                "FASTRTPS_DEFAULT_PROFILES_FILE=/share/edge_servo/params/fastdds_rclpy.xml"
            ),
            "{hint}"
        );
        let rustdds = [0x01, 0x12];
        assert_eq!(
            fragment_loss_hint(&remote("/camera/image_raw", image, false, rustdds), profile),
            None
        );
        assert_eq!(
            fragment_loss_hint(&remote("/joint_states", JS, false, FAST_DDS), profile),
            None
        );
    }

    #[test]
    fn names_convert_between_dds_and_ros() {
        assert_eq!(
            Remote::ros_topic("rt/camera/image_raw").as_deref(),
            Some("/camera/image_raw")
        );
        assert_eq!(
            Remote::ros_topic("rq/sim_camera/get_parametersRequest"),
            None
        );
        assert_eq!(ros_type(JS), "sensor_msgs/msg/JointState");
        assert_eq!(
            ros_type("edge_servo::msg::dds_::EdgeObservation_"),
            "edge_servo/msg/EdgeObservation"
        );
    }
}
