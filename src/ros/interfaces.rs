//! The ROS 2 interfaces edge_servo knows: the exact Jazzy `.msg` texts it embeds (from
//! `src/ros/msgdefs/<pkg>/msg/<Type>.msg`, copied from an installed Jazzy, and the package's
//! own `msg/EdgeObservation.msg`), and the [`RosMessage`] trait of every wire struct in
//! [`super::msg`]: its ROS and DDS type names, its `ros2msg` schema text for bags and its
//! RIHS01 type hash, both computed from those texts on first use and cached.
//!
//! ```
//! use edge_servo::ros::{msg::JointState, RosMessage};
//! assert_eq!(JointState::TYPE_NAME, "sensor_msgs/msg/JointState");
//! assert_eq!(JointState::message_type_name().dds_msg_type(), "sensor_msgs::msg::dds_::JointState_");
//! assert_eq!(
//!     JointState::type_hash(),
//!     "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
//! );
//! assert!(JointState::schema_text().starts_with("# This is a message that holds data"));
//! ```

use std::sync::OnceLock;

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::cdr::{self, CdrError};
use super::msg::*;
use super::msgdef;

/// The exact `.msg` text of `package/msg/name`, if edge_servo embeds it.
pub fn msg_text(package: &str, name: &str) -> Option<&'static str> {
    macro_rules! texts {
        ($($pkg:literal / $ty:literal => $path:literal,)*) => {
            match (package, name) {
                $(($pkg, $ty) => Some(include_str!($path)),)*
                _ => None,
            }
        };
    }
    texts! {
        "builtin_interfaces" / "Time" => "msgdefs/builtin_interfaces/msg/Time.msg",
        "builtin_interfaces" / "Duration" => "msgdefs/builtin_interfaces/msg/Duration.msg",
        "std_msgs" / "Header" => "msgdefs/std_msgs/msg/Header.msg",
        "std_msgs" / "String" => "msgdefs/std_msgs/msg/String.msg",
        "std_msgs" / "Float64" => "msgdefs/std_msgs/msg/Float64.msg",
        "std_msgs" / "Float64MultiArray" => "msgdefs/std_msgs/msg/Float64MultiArray.msg",
        "std_msgs" / "MultiArrayLayout" => "msgdefs/std_msgs/msg/MultiArrayLayout.msg",
        "std_msgs" / "MultiArrayDimension" => "msgdefs/std_msgs/msg/MultiArrayDimension.msg",
        "sensor_msgs" / "Image" => "msgdefs/sensor_msgs/msg/Image.msg",
        "sensor_msgs" / "CameraInfo" => "msgdefs/sensor_msgs/msg/CameraInfo.msg",
        "sensor_msgs" / "RegionOfInterest" => "msgdefs/sensor_msgs/msg/RegionOfInterest.msg",
        "sensor_msgs" / "JointState" => "msgdefs/sensor_msgs/msg/JointState.msg",
        "trajectory_msgs" / "JointTrajectory" => "msgdefs/trajectory_msgs/msg/JointTrajectory.msg",
        "trajectory_msgs" / "JointTrajectoryPoint" => "msgdefs/trajectory_msgs/msg/JointTrajectoryPoint.msg",
        "nav_msgs" / "Path" => "msgdefs/nav_msgs/msg/Path.msg",
        "geometry_msgs" / "PoseStamped" => "msgdefs/geometry_msgs/msg/PoseStamped.msg",
        "geometry_msgs" / "Pose" => "msgdefs/geometry_msgs/msg/Pose.msg",
        "geometry_msgs" / "Point" => "msgdefs/geometry_msgs/msg/Point.msg",
        "geometry_msgs" / "Quaternion" => "msgdefs/geometry_msgs/msg/Quaternion.msg",
        "diagnostic_msgs" / "DiagnosticArray" => "msgdefs/diagnostic_msgs/msg/DiagnosticArray.msg",
        "diagnostic_msgs" / "DiagnosticStatus" => "msgdefs/diagnostic_msgs/msg/DiagnosticStatus.msg",
        "diagnostic_msgs" / "KeyValue" => "msgdefs/diagnostic_msgs/msg/KeyValue.msg",
        "rosgraph_msgs" / "Clock" => "msgdefs/rosgraph_msgs/msg/Clock.msg",
        "rcl_interfaces" / "Log" => "msgdefs/rcl_interfaces/msg/Log.msg",
        "rcl_interfaces" / "ParameterEvent" => "msgdefs/rcl_interfaces/msg/ParameterEvent.msg",
        "rcl_interfaces" / "Parameter" => "msgdefs/rcl_interfaces/msg/Parameter.msg",
        "rcl_interfaces" / "ParameterValue" => "msgdefs/rcl_interfaces/msg/ParameterValue.msg",
        "edge_servo" / "EdgeObservation" => "../../msg/EdgeObservation.msg",
    }
}

/// [`msg_text`] as a [`msgdef::MsgLookup`].
fn lookup(package: &str, name: &str) -> Option<String> {
    msg_text(package, name).map(str::to_owned)
}

/// The `ros2msg` schema text of an embedded type (`pkg/msg/Type`), as rosbag2 writes it.
pub fn schema_text_of(type_name: &str) -> Result<String, msgdef::MsgDefError> {
    msgdef::ros2msg_schema(type_name, &lookup)
}

/// The RIHS01 type hash of an embedded type (`pkg/msg/Type`).
pub fn type_hash_of(type_name: &str) -> Result<String, msgdef::MsgDefError> {
    Ok(msgdef::type_description(type_name, &lookup)?.rihs01())
}

/// A ROS 2 message type: a wire struct plus what DDS and rosbag2 need to know about it.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// The ROS type name, `pkg/msg/Type` (e.g. `sensor_msgs/msg/Image`), as in bags.
    const TYPE_NAME: &'static str;

    /// The type name as ros2-client takes it (its `dds_msg_type()` is
    /// `pkg::msg::dds_::Type_`).
    fn message_type_name() -> ros2_client::MessageTypeName {
        let (package, name) =
            msgdef::split_type_name(Self::TYPE_NAME).expect("TYPE_NAME is pkg/msg/Type");
        ros2_client::MessageTypeName::new(package, name)
    }

    /// The `ros2msg` schema text rosbag2 stores for this type.
    fn schema_text() -> &'static str;

    /// The RIHS01 type hash (`RIHS01_` and 64 hex digits).
    fn type_hash() -> &'static str;

    /// This message as a ROS 2 CDR buffer (little endian, with the encapsulation header).
    fn to_cdr(&self) -> Result<Vec<u8>, CdrError> {
        cdr::encode(self)
    }

    /// The message in a ROS 2 CDR buffer.
    fn from_cdr(bytes: &[u8]) -> Result<Self, CdrError> {
        cdr::decode(bytes)
    }
}

/// Implements [`RosMessage`] (and ros2-client's `Message` for our own structs) with the
/// schema text and hash computed once from the embedded `.msg` texts.
macro_rules! ros_message {
    ($ty:ty, $name:literal) => {
        impl RosMessage for $ty {
            const TYPE_NAME: &'static str = $name;
            fn schema_text() -> &'static str {
                static TEXT: OnceLock<String> = OnceLock::new();
                TEXT.get_or_init(|| {
                    schema_text_of($name).expect("embedded .msg texts are complete (tested)")
                })
            }
            fn type_hash() -> &'static str {
                static HASH: OnceLock<String> = OnceLock::new();
                HASH.get_or_init(|| {
                    type_hash_of($name).expect("embedded .msg texts are complete (tested)")
                })
            }
        }
    };
    ($ty:ty, $name:literal, ros2_client) => {
        ros_message!($ty, $name);
        impl ros2_client::Message for $ty {}
    };
}

// ros2-client's own types (it implements its `Message` for Time itself).
ros_message!(Time, "builtin_interfaces/msg/Time");
ros_message!(Log, "rcl_interfaces/msg/Log");

ros_message!(Duration, "builtin_interfaces/msg/Duration", ros2_client);
ros_message!(Header, "std_msgs/msg/Header", ros2_client);
ros_message!(
    MultiArrayDimension,
    "std_msgs/msg/MultiArrayDimension",
    ros2_client
);
ros_message!(
    MultiArrayLayout,
    "std_msgs/msg/MultiArrayLayout",
    ros2_client
);
ros_message!(
    Float64MultiArray,
    "std_msgs/msg/Float64MultiArray",
    ros2_client
);
ros_message!(Image, "sensor_msgs/msg/Image", ros2_client);
ros_message!(
    RegionOfInterest,
    "sensor_msgs/msg/RegionOfInterest",
    ros2_client
);
ros_message!(CameraInfo, "sensor_msgs/msg/CameraInfo", ros2_client);
ros_message!(JointState, "sensor_msgs/msg/JointState", ros2_client);
ros_message!(
    JointTrajectoryPoint,
    "trajectory_msgs/msg/JointTrajectoryPoint",
    ros2_client
);
ros_message!(
    JointTrajectory,
    "trajectory_msgs/msg/JointTrajectory",
    ros2_client
);
ros_message!(Point, "geometry_msgs/msg/Point", ros2_client);
ros_message!(Quaternion, "geometry_msgs/msg/Quaternion", ros2_client);
ros_message!(Pose, "geometry_msgs/msg/Pose", ros2_client);
ros_message!(PoseStamped, "geometry_msgs/msg/PoseStamped", ros2_client);
ros_message!(Path, "nav_msgs/msg/Path", ros2_client);
ros_message!(KeyValue, "diagnostic_msgs/msg/KeyValue", ros2_client);
ros_message!(
    DiagnosticStatus,
    "diagnostic_msgs/msg/DiagnosticStatus",
    ros2_client
);
ros_message!(
    DiagnosticArray,
    "diagnostic_msgs/msg/DiagnosticArray",
    ros2_client
);
ros_message!(Clock, "rosgraph_msgs/msg/Clock", ros2_client);
ros_message!(
    EdgeObservation,
    "edge_servo/msg/EdgeObservation",
    ros2_client
);
