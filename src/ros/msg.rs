//! Wire structs of the ROS 2 Jazzy messages edge_servo publishes, subscribes to and records,
//! field for field as in their `.msg` definitions (see [`super::msg_text`]), in the order CDR
//! puts them on the wire. Serde (de)serializes them through `cdr-encoding`, as ros2-client does.
//!
//! Units and frames are those of the ROS definitions: SI units, angles in rad, times in s and
//! ns, poses as REP 103 frames. These are wire types only; computations use their own types
//! and convert at the edge of `src/ros/`.
//!
//! `builtin_interfaces/msg/Time` and `rcl_interfaces/msg/Log` are ros2-client's own types
//! (same wire layout), so values pass to and from its APIs unchanged.
//! `builtin_interfaces/msg/Duration` is defined here because ros2-client's has private fields
//! and no `PartialEq`; `From` converts between the two.
//!
//! ```
//! use edge_servo::ros::msg::{Header, JointState, Time};
//! let js = JointState {
//!     header: Header { stamp: Time::from_nanos(1_500_000_000), frame_id: String::new() },
//!     name: vec!["joint_a1".into()],
//!     position: vec![0.1],
//!     ..Default::default()
//! };
//! let bytes = edge_servo::ros::cdr::encode(&js).unwrap();
//! let back: JointState = edge_servo::ros::cdr::decode(&bytes).unwrap();
//! assert_eq!(back, js);
//! ```

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`: a point in time, `sec` + `nanosec` since the Unix epoch
/// (or since the start of simulated time). ros2-client's type: build it with
/// [`Time::from_nanos`] or [`Time::new`], read it with [`Time::to_nanos`].
pub use ros2_client::builtin_interfaces::Time;

/// `rcl_interfaces/msg/Log`: one log record on `/rosout`. ros2-client's type, with the level
/// constants `Log::DEBUG` ... `Log::FATAL`.
pub use ros2_client::log::Log;

/// `builtin_interfaces/msg/Duration`: a signed time span, `sec` plus `nanosec` in `[0, 1e9)`
/// to be added to it (-1.7 s is `{sec: -2, nanosec: 300_000_000}`).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Duration {
    /// Whole seconds [s], rounded towards minus infinity.
    pub sec: i32,
    /// Nanoseconds to add to `sec` [ns], in `[0, 1e9)`.
    pub nanosec: u32,
}

impl Duration {
    /// The span of `nanos` ns, saturating at the range of `sec`.
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(1_000_000_000);
        let nanosec = nanos.rem_euclid(1_000_000_000) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Duration { sec, nanosec },
            Err(_) if sec > 0 => Duration {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
            Err(_) => Duration {
                sec: i32::MIN,
                nanosec: 0,
            },
        }
    }

    /// The span of `seconds` s, rounded to the nearest ns (saturating, NaN gives zero).
    pub fn from_secs_f64(seconds: f64) -> Self {
        // `as` saturates and maps NaN to 0.
        Self::from_nanos((seconds * 1e9).round() as i64)
    }

    /// The span in ns.
    pub fn to_nanos(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// The span in s.
    pub fn as_secs_f64(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

impl From<ros2_client::builtin_interfaces::Duration> for Duration {
    fn from(d: ros2_client::builtin_interfaces::Duration) -> Self {
        Duration::from_nanos(d.to_nanos())
    }
}

impl From<Duration> for ros2_client::builtin_interfaces::Duration {
    fn from(d: Duration) -> Self {
        ros2_client::builtin_interfaces::Duration::from_nanos(d.to_nanos())
    }
}

/// `std_msgs/msg/Header`: the time and frame of stamped data.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Time of the data (e.g. the exposure of an image).
    pub stamp: Time,
    /// Frame the data is expressed in (e.g. `base_link`, `camera_optical_frame`).
    pub frame_id: String,
}

impl Default for Header {
    fn default() -> Self {
        Header {
            stamp: Time::ZERO,
            frame_id: String::new(),
        }
    }
}

/// `std_msgs/msg/MultiArrayDimension`: one dimension of a multi-array layout.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Name of the dimension.
    pub label: String,
    /// Number of elements along it.
    pub size: u32,
    /// Elements spanned by one step of the previous (outer) dimension.
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`: how the flat `data` of a multi-array is laid out.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// Dimensions, outermost first; empty for a plain vector.
    pub dim: Vec<MultiArrayDimension>,
    /// Padding elements at the front of `data`.
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`: e.g. the joint position command of a
/// `forward_command_controller` [rad], in the joint order of the URDF.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// Dimensions of `data` and its padding.
    pub layout: MultiArrayLayout,
    /// The elements, flat, in the order of `layout`.
    pub data: Vec<f64>,
}

/// `sensor_msgs/msg/Image`: an uncompressed image.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Image {
    /// Acquisition (exposure) time; frame: the camera optical frame.
    pub header: Header,
    /// Rows [px].
    pub height: u32,
    /// Columns [px].
    pub width: u32,
    /// Pixel encoding, e.g. `mono8`, `rgb8` (see `sensor_msgs/image_encodings.hpp`).
    pub encoding: String,
    /// 1 if multi-byte pixel values are big endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// Pixel bytes, `step * height` of them. Serialized in one piece (`serde_bytes`): the
    /// same CDR `sequence<uint8>` bytes as element by element, many times faster.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/RegionOfInterest`: a sub-window of an image [px].
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost column of the region [px].
    pub x_offset: u32,
    /// Topmost row of the region [px].
    pub y_offset: u32,
    /// Rows [px].
    pub height: u32,
    /// Columns [px].
    pub width: u32,
    /// True if the region is to be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`: calibration of a pinhole camera.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Acquisition time of the image it belongs to; frame: the camera optical frame.
    pub header: Header,
    /// Image rows of the calibration [px].
    pub height: u32,
    /// Image columns of the calibration [px].
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, `equidistant`, ...
    pub distortion_model: String,
    /// Distortion parameters of that model (plumb_bob: k1, k2, t1, t2, k3).
    pub d: Vec<f64>,
    /// Intrinsic matrix K, 3x3 row major [px].
    pub k: [f64; 9],
    /// Rectification rotation R, 3x3 row major.
    pub r: [f64; 9],
    /// Projection matrix P, 3x4 row major [px].
    pub p: [f64; 12],
    /// Horizontal binning (0 or 1: none).
    pub binning_x: u32,
    /// Vertical binning (0 or 1: none).
    pub binning_y: u32,
    /// Region of the full image the camera sends.
    pub roi: RegionOfInterest,
}

/// `sensor_msgs/msg/JointState`: measured joint positions [rad], velocities [rad/s] and
/// efforts [N m] of the named joints; the arrays are empty or as long as `name`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Time the state was measured.
    pub header: Header,
    /// Joint names, as in the URDF.
    pub name: Vec<String>,
    /// Joint angles [rad], in the order of `name`.
    pub position: Vec<f64>,
    /// Joint velocities [rad/s], in the order of `name`; may be empty.
    pub velocity: Vec<f64>,
    /// Joint efforts [N m], in the order of `name`; may be empty.
    pub effort: Vec<f64>,
}

/// `trajectory_msgs/msg/JointTrajectoryPoint`: one point of a joint trajectory.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// Joint positions [rad].
    pub positions: Vec<f64>,
    /// Joint velocities [rad/s].
    pub velocities: Vec<f64>,
    /// Joint accelerations [rad/s^2].
    pub accelerations: Vec<f64>,
    /// Joint efforts [N m].
    pub effort: Vec<f64>,
    /// Time of this point after the trajectory's `header.stamp`.
    pub time_from_start: Duration,
}

/// `trajectory_msgs/msg/JointTrajectory`: joint trajectory points for the named joints.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// Start time of the trajectory (zero: now).
    pub header: Header,
    /// Joint names; the order of the values in every point.
    pub joint_names: Vec<String>,
    /// The points, in increasing `time_from_start`.
    pub points: Vec<JointTrajectoryPoint>,
}

/// `geometry_msgs/msg/Point`: a position [m].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// X coordinate [m].
    pub x: f64,
    /// Y coordinate [m].
    pub y: f64,
    /// Z coordinate [m].
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`: an orientation as a unit quaternion (x, y, z, w).
/// The default is the identity, as in the `.msg` (`w` defaults to 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// X component of the vector part.
    pub x: f64,
    /// Y component of the vector part.
    pub y: f64,
    /// Z component of the vector part.
    pub z: f64,
    /// Scalar part.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`: position [m] and orientation of a frame in another.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Origin of the frame [m].
    pub position: Point,
    /// Rotation of the frame.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`: a pose in `header.frame_id` at `header.stamp`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Time of the pose, and the frame it is expressed in.
    pub header: Header,
    /// Position [m] and orientation in `header.frame_id`.
    pub pose: Pose,
}

/// `nav_msgs/msg/Path`: a sequence of poses, e.g. the sensed or desired tool path in
/// `base_link`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Time of the path, and the frame of its poses.
    pub header: Header,
    /// The poses, in order along the path.
    pub poses: Vec<PoseStamped>,
}

/// `diagnostic_msgs/msg/KeyValue`: one named value of a diagnostic status.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValue {
    /// Name of the value, e.g. a counter's name.
    pub key: String,
    /// The value as text.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`: the state of one component.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// One of [`Self::OK`], [`Self::WARN`], [`Self::ERROR`], [`Self::STALE`].
    pub level: u8,
    /// Name of the component, e.g. `edge_extractor: edge`.
    pub name: String,
    /// Its state in words.
    pub message: String,
    /// Hardware identity, if any.
    pub hardware_id: String,
    /// Named values of the component, e.g. its counters.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// `level`: the component works.
    pub const OK: u8 = 0;
    /// `level`: the component works, with a problem worth attention.
    pub const WARN: u8 = 1;
    /// `level`: the component fails.
    pub const ERROR: u8 = 2;
    /// `level`: no recent information on the component.
    pub const STALE: u8 = 3;

    /// The value of `key` among the status's values.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.values
            .iter()
            .find(|kv| kv.key == key)
            .map(|kv| kv.value.as_str())
    }

    /// The fields of a flat serde struct as key/value pairs (numbers and booleans as their
    /// text, strings as they are, anything else as JSON): typed counters into a status.
    pub fn key_values<T: Serialize>(value: &T) -> Vec<KeyValue> {
        let Ok(serde_json::Value::Object(map)) = serde_json::to_value(value) else {
            return Vec::new();
        };
        map.into_iter()
            .map(|(key, v)| KeyValue {
                key,
                value: match v {
                    serde_json::Value::String(s) => s,
                    other => other.to_string(),
                },
            })
            .collect()
    }

    /// The status's values read back into a flat serde struct (what [`Self::key_values`]
    /// wrote); None if a field is missing or of another type.
    pub fn decode<T: serde::de::DeserializeOwned>(&self) -> Option<T> {
        let map = self
            .values
            .iter()
            .map(|kv| {
                let v = serde_json::from_str::<serde_json::Value>(&kv.value)
                    .ok()
                    .filter(|v| v.is_number() || v.is_boolean() || v.is_array())
                    .unwrap_or_else(|| serde_json::Value::String(kv.value.clone()));
                (kv.key.clone(), v)
            })
            .collect();
        serde_json::from_value(serde_json::Value::Object(map)).ok()
    }
}

/// `diagnostic_msgs/msg/DiagnosticArray`: the `/diagnostics` message.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Time of the report.
    pub header: Header,
    /// One status per component reported.
    pub status: Vec<DiagnosticStatus>,
}

/// `rosgraph_msgs/msg/Clock`: the simulated time on `/clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clock {
    /// The current simulated time.
    pub clock: Time,
}

impl Default for Clock {
    fn default() -> Self {
        Clock { clock: Time::ZERO }
    }
}

/// `edge_servo/msg/EdgeObservation` (`msg/EdgeObservation.msg`): the edge seen in one image.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EdgeObservation {
    /// stamp: exposure time; frame_id: the camera optical frame.
    pub header: Header,
    /// Pose of the camera optical frame in `base_link` at the exposure [m].
    pub camera_pose: Pose,
    /// Edge points on the work plane in `base_link` [m], ordered along the path.
    pub points: Vec<Point>,
    /// Column of each point in the image [px], (0, 0) at the centre of the top-left pixel.
    pub pixel_u: Vec<f32>,
    /// Row of each point in the image [px].
    pub pixel_v: Vec<f32>,
    /// False: no usable edge in this image.
    pub valid: bool,
    /// Why not, when `valid` is false.
    pub reason: String,
}
