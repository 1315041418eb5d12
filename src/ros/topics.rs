//! The topics of the cell: names, message types and QoS, the same for the nodes, the bags that
//! `edge_servo simulate` writes, the recorder of `edge_servo launch` and the README's table. The
//! names are there without the `ros` feature too (the faults name topics by them).

/// Measured joint angles of the robot, one message per interpolation cycle.
pub const JOINT_STATES: &str = "/joint_states";
/// Images of the flange camera, stamped with the exposure time.
pub const IMAGE: &str = "/camera/image_raw";
/// Calibration of the flange camera, one per image.
pub const CAMERA_INFO: &str = "/camera/camera_info";
/// The edge seen in each image (`edge_servo/msg/EdgeObservation`).
pub const EDGE: &str = "/edge_servo/edge";
/// Desired joint trajectory: n_d + 1 points at cycle spacing, one message per cycle.
pub const DESIRED_TRAJECTORY: &str = "/edge_servo/desired_trajectory";
/// The sensed tool path the trajectory was planned from, in the base frame.
pub const SENSED_PATH: &str = "/edge_servo/sensed_path";
/// The desired (smoothed) tool path of the trajectory, in the base frame.
pub const DESIRED_PATH: &str = "/edge_servo/desired_path";
/// Joint position commands of the forward position controller [rad], in URDF order.
pub const COMMANDS: &str = "/forward_position_controller/commands";
/// Status and counters of every node.
pub const DIAGNOSTICS: &str = "/diagnostics";
/// Log records of every node.
pub const ROSOUT: &str = "/rosout";
/// Simulated time (from `sim_joint_state` with `publish_clock`, or `play --clock`).
pub const CLOCK: &str = "/clock";

/// Types, QoS and bag specs of the cell's topics (the ROS side).
#[cfg(feature = "ros")]
mod typed {
    use super::*;
    use crate::bag::TopicSpec;
    use crate::bag::{Durability, History, QosProfile, Reliability};
    use crate::ros::msg::{
        CameraInfo, Clock, DiagnosticArray, EdgeObservation, Float64MultiArray, Image, JointState,
        JointTrajectory, Log, Path,
    };
    use crate::ros::RosMessage;

    /// How a topic is published.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum TopicQos {
        /// Best effort, volatile, keep last `depth` (REP 2003 sensor data).
        SensorData(u64),
        /// Reliable, volatile, keep last `depth`.
        Reliable(u64),
    }

    impl TopicQos {
        /// The profile as a bag records it.
        pub fn bag_profile(self) -> QosProfile {
            let (reliability, depth) = match self {
                TopicQos::SensorData(d) => (Reliability::BestEffort, d),
                TopicQos::Reliable(d) => (Reliability::Reliable, d),
            };
            QosProfile {
                history: History::KeepLast,
                depth,
                reliability,
                durability: Durability::Volatile,
                ..QosProfile::default()
            }
        }

        /// The profile for ros2-client.
        pub fn ros_profile(self) -> ros2_client::QosProfile {
            match self {
                TopicQos::SensorData(d) => crate::ros::node::sensor_qos_depth(d as usize),
                TopicQos::Reliable(d) => crate::ros::node::reliable_qos(d as usize),
            }
        }

        /// For the README: `best effort, keep last 5`.
        pub fn describe(self) -> String {
            match self {
                TopicQos::SensorData(d) => format!("best effort, volatile, keep last {d}"),
                TopicQos::Reliable(d) => format!("reliable, volatile, keep last {d}"),
            }
        }
    }

    /// One topic of the cell.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct CellTopic {
        /// Topic name, e.g. `/joint_states`.
        pub name: &'static str,
        /// Message type, `pkg/msg/Type`.
        pub type_name: &'static str,
        /// QoS it is published and recorded with.
        pub qos: TopicQos,
        /// Who publishes it.
        pub publisher: &'static str,
    }

    impl CellTopic {
        /// The topic as a bag records it.
        pub fn spec(&self) -> TopicSpec {
            let (name, qos) = (self.name, vec![self.qos.bag_profile()]);
            match self.type_name {
                JointState::TYPE_NAME => TopicSpec::of::<JointState>(name, qos),
                Image::TYPE_NAME => TopicSpec::of::<Image>(name, qos),
                CameraInfo::TYPE_NAME => TopicSpec::of::<CameraInfo>(name, qos),
                EdgeObservation::TYPE_NAME => TopicSpec::of::<EdgeObservation>(name, qos),
                JointTrajectory::TYPE_NAME => TopicSpec::of::<JointTrajectory>(name, qos),
                Path::TYPE_NAME => TopicSpec::of::<Path>(name, qos),
                Float64MultiArray::TYPE_NAME => TopicSpec::of::<Float64MultiArray>(name, qos),
                DiagnosticArray::TYPE_NAME => TopicSpec::of::<DiagnosticArray>(name, qos),
                Log::TYPE_NAME => TopicSpec::of::<Log>(name, qos),
                Clock::TYPE_NAME => TopicSpec::of::<Clock>(name, qos),
                other => unreachable!("cell topic type {other} without a message struct"),
            }
        }
    }

    /// Every topic of the cell.
    pub const CELL_TOPICS: &[CellTopic] = &[
        CellTopic {
            name: JOINT_STATES,
            type_name: JointState::TYPE_NAME,
            qos: TopicQos::Reliable(10),
            publisher: "sim_joint_state",
        },
        CellTopic {
            name: IMAGE,
            type_name: Image::TYPE_NAME,
            qos: TopicQos::SensorData(5),
            publisher: "sim_camera",
        },
        CellTopic {
            name: CAMERA_INFO,
            type_name: CameraInfo::TYPE_NAME,
            qos: TopicQos::SensorData(5),
            publisher: "sim_camera",
        },
        CellTopic {
            name: EDGE,
            type_name: EdgeObservation::TYPE_NAME,
            qos: TopicQos::Reliable(10),
            publisher: "edge_extractor",
        },
        CellTopic {
            name: DESIRED_TRAJECTORY,
            type_name: JointTrajectory::TYPE_NAME,
            qos: TopicQos::Reliable(10),
            publisher: "impedance_trajectory",
        },
        CellTopic {
            name: SENSED_PATH,
            type_name: Path::TYPE_NAME,
            qos: TopicQos::Reliable(5),
            publisher: "impedance_trajectory",
        },
        CellTopic {
            name: DESIRED_PATH,
            type_name: Path::TYPE_NAME,
            qos: TopicQos::Reliable(5),
            publisher: "impedance_trajectory",
        },
        CellTopic {
            name: COMMANDS,
            type_name: Float64MultiArray::TYPE_NAME,
            qos: TopicQos::Reliable(10),
            publisher: "joint_feedforward",
        },
        CellTopic {
            name: DIAGNOSTICS,
            type_name: DiagnosticArray::TYPE_NAME,
            qos: TopicQos::Reliable(10),
            publisher: "every node",
        },
    ];

    /// The cell topic called `name`.
    pub fn cell_topic(name: &str) -> Option<&'static CellTopic> {
        CELL_TOPICS.iter().find(|t| t.name == name)
    }

    /// The QoS of a cell topic for ros2-client (reliable, keep last 10 for a topic not in the table).
    pub fn qos(name: &str) -> ros2_client::QosProfile {
        cell_topic(name)
            .map_or(TopicQos::Reliable(10), |t| t.qos)
            .ros_profile()
    }
}
#[cfg(feature = "ros")]
pub use typed::*;
