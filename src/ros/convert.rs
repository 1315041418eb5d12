//! Between the wire structs of [`crate::ros::msg`] and the core types: joint states by joint
//! name into URDF order, images into [`ImageView`], calibrations, poses, trajectories, paths and
//! times. Messages from outside the process are checked here; every refusal says what was wrong.

use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion, Vector3};
use ros2_client::builtin_interfaces::Time;

use crate::camera::CameraIntrinsics;
use crate::edge::EdgePoint;
use crate::image::{ImageView, OwnedImage};
use crate::kinematics::{JointVector, N_JOINTS};
use crate::ros::msg::{
    CameraInfo, Duration, EdgeObservation, Float64MultiArray, Header, Image, JointState,
    JointTrajectory, JointTrajectoryPoint, MultiArrayDimension, MultiArrayLayout, Path, Point,
    Pose, PoseStamped, Quaternion,
};

/// A message that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConvertError {
    /// The message does not name every joint of the robot.
    #[error("joint names {got:?} do not match the robot's {expected:?}")]
    JointNames {
        /// The robot's joint names, in URDF order.
        expected: Vec<String>,
        /// The names in the message.
        got: Vec<String>,
    },
    /// A value array whose length differs from the number of joint names.
    #[error("{what} has {got} values for {names} joint names")]
    Length {
        /// Which array: `position`, `velocity` or `positions`.
        what: &'static str,
        /// Number of values in it.
        got: usize,
        /// Number of joint names in the message.
        names: usize,
    },
    /// A value of one of the robot's joints is NaN or infinite.
    #[error("{what} of {joint} is not finite ({value})")]
    NotFinite {
        /// Which array: `position`, `velocity` or `positions`.
        what: &'static str,
        /// Name of the joint it belongs to.
        joint: String,
        /// The offending value (NaN or infinite).
        value: f64,
    },
    /// A trajectory without points.
    #[error("the trajectory has no points")]
    Empty,
    /// A trajectory point that cannot be used.
    #[error("point {index} of the trajectory: {reason}")]
    Point {
        /// Index of the point in the trajectory.
        index: usize,
        /// Why it is refused: a wrong number of positions or one not finite.
        reason: String,
    },
    /// A calibration that is not supported (binning, a region of interest).
    #[error("camera_info {field}: {reason}")]
    CameraInfo {
        /// The offending field: `binning` or `roi`.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A joint command with a number of values other than the robot's joints.
    #[error("command has {got} values, {expected} expected (joint order {names:?})")]
    CommandLength {
        /// Number of values in the command.
        got: usize,
        /// Number of joints of the robot.
        expected: usize,
        /// The robot's joint names, the order the values are taken in.
        names: Vec<String>,
    },
    /// A joint command value that is NaN or infinite.
    #[error("command value {index} is not finite ({value})")]
    CommandNotFinite {
        /// Index of the value, i.e. of the joint in URDF order.
        index: usize,
        /// The offending value (NaN or infinite).
        value: f64,
    },
}

/// Seconds since the epoch (or since the start of simulated time).
pub fn seconds(t: &Time) -> f64 {
    t.to_nanos() as f64 * 1e-9
}

/// A stamp from seconds.
pub fn time(seconds: f64) -> Time {
    Time::from_nanos((seconds * 1e9).round() as i64)
}

/// Where each of the robot's joints is in a message's name list.
#[derive(Debug, Clone, PartialEq)]
pub struct JointOrder {
    names: Vec<String>,
}

impl JointOrder {
    /// For the joints of the robot, in URDF order.
    pub fn new(names: Vec<String>) -> Self {
        JointOrder { names }
    }

    /// The robot's joint names, in URDF order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Indices into `got` of each of our joints, when `got` names every one of them.
    fn indices(&self, got: &[String]) -> Result<[usize; N_JOINTS], ConvertError> {
        let mut out = [0; N_JOINTS];
        for (slot, name) in out.iter_mut().zip(&self.names) {
            *slot = got
                .iter()
                .position(|g| g == name)
                .ok_or_else(|| ConvertError::JointNames {
                    expected: self.names.clone(),
                    got: got.to_vec(),
                })?;
        }
        Ok(out)
    }

    fn pick(
        &self,
        what: &'static str,
        values: &[f64],
        indices: &[usize; N_JOINTS],
        names: usize,
    ) -> Result<JointVector, ConvertError> {
        if values.len() != names {
            return Err(ConvertError::Length {
                what,
                got: values.len(),
                names,
            });
        }
        let mut q = JointVector::zeros();
        for (j, &i) in indices.iter().enumerate() {
            let v = values[i];
            if !v.is_finite() {
                return Err(ConvertError::NotFinite {
                    what,
                    joint: self.names[j].clone(),
                    value: v,
                });
            }
            q[j] = v;
        }
        Ok(q)
    }

    /// Positions (and velocities, if given) of a joint state, in our order.
    pub fn joint_state(
        &self,
        msg: &JointState,
    ) -> Result<(JointVector, Option<JointVector>), ConvertError> {
        let idx = self.indices(&msg.name)?;
        let q = self.pick("position", &msg.position, &idx, msg.name.len())?;
        let v = if msg.velocity.is_empty() {
            None
        } else {
            Some(self.pick("velocity", &msg.velocity, &idx, msg.name.len())?)
        };
        Ok((q, v))
    }

    /// A joint state message of our joints.
    pub fn to_joint_state(
        &self,
        stamp: Time,
        position: &JointVector,
        velocity: &JointVector,
    ) -> JointState {
        JointState {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            name: self.names.clone(),
            position: position.iter().copied().collect(),
            velocity: velocity.iter().copied().collect(),
            effort: Vec::new(),
        }
    }

    /// The points of a trajectory, in our joint order.
    pub fn trajectory(&self, msg: &JointTrajectory) -> Result<Vec<JointVector>, ConvertError> {
        if msg.points.is_empty() {
            return Err(ConvertError::Empty);
        }
        let idx = self.indices(&msg.joint_names)?;
        msg.points
            .iter()
            .enumerate()
            .map(|(index, p)| {
                self.pick("positions", &p.positions, &idx, msg.joint_names.len())
                    .map_err(|e| ConvertError::Point {
                        index,
                        reason: e.to_string(),
                    })
            })
            .collect()
    }

    /// A trajectory of our joints with points every `dt` seconds from `stamp`; velocities by
    /// central differences.
    pub fn to_trajectory(&self, stamp: Time, points: &[JointVector], dt: f64) -> JointTrajectory {
        let n = points.len();
        JointTrajectory {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            joint_names: self.names.clone(),
            points: points
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    let (a, b) = (points[i.saturating_sub(1)], points[(i + 1).min(n - 1)]);
                    let span = ((i + 1).min(n - 1) - i.saturating_sub(1)).max(1) as f64 * dt;
                    JointTrajectoryPoint {
                        positions: q.iter().copied().collect(),
                        velocities: ((b - a) / span).iter().copied().collect(),
                        accelerations: Vec::new(),
                        effort: Vec::new(),
                        time_from_start: Duration::from_secs_f64(i as f64 * dt),
                    }
                })
                .collect(),
        }
    }

    /// A joint position command (`std_msgs/Float64MultiArray` of the forward command
    /// controller), checked.
    pub fn command(&self, data: &[f64]) -> Result<JointVector, ConvertError> {
        if data.len() != N_JOINTS {
            return Err(ConvertError::CommandLength {
                got: data.len(),
                expected: N_JOINTS,
                names: self.names.clone(),
            });
        }
        if let Some((index, &value)) = data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ConvertError::CommandNotFinite { index, value });
        }
        Ok(JointVector::from_row_slice(data))
    }
}

/// A joint position command for a ros2_control forward_command_controller: the joint angles in
/// URDF order [rad], one dimension labelled `joints`.
pub fn command_message(q: &JointVector) -> Float64MultiArray {
    let n = q.len() as u32;
    Float64MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension {
                label: "joints".into(),
                size: n,
                stride: n,
            }],
            data_offset: 0,
        },
        data: q.iter().copied().collect(),
    }
}

/// An image message as the extractor reads it.
pub fn image_view(msg: &Image) -> ImageView<'_> {
    ImageView {
        width: msg.width,
        height: msg.height,
        encoding: &msg.encoding,
        is_bigendian: msg.is_bigendian,
        step: msg.step,
        data: &msg.data,
    }
}

/// A calibration from `sensor_msgs/CameraInfo`. Binning and regions of interest are not
/// supported, and refused.
pub fn intrinsics(msg: &CameraInfo) -> Result<CameraIntrinsics, ConvertError> {
    if msg.binning_x > 1 || msg.binning_y > 1 {
        return Err(ConvertError::CameraInfo {
            field: "binning",
            reason: format!("{} x {} is not supported", msg.binning_x, msg.binning_y),
        });
    }
    let roi = &msg.roi;
    if roi.width != 0 && (roi.width != msg.width || roi.height != msg.height) {
        return Err(ConvertError::CameraInfo {
            field: "roi",
            reason: "a region of interest is not supported".into(),
        });
    }
    Ok(CameraIntrinsics {
        width: msg.width,
        height: msg.height,
        distortion_model: msg.distortion_model.clone(),
        d: msg.d.clone(),
        k: msg.k,
        r: msg.r,
        p: msg.p,
    })
}

/// `sensor_msgs/CameraInfo` of a calibration.
pub fn camera_info(header: Header, c: &CameraIntrinsics) -> CameraInfo {
    CameraInfo {
        header,
        height: c.height,
        width: c.width,
        distortion_model: c.distortion_model.clone(),
        d: c.d.clone(),
        k: c.k,
        r: c.r,
        p: c.p,
        binning_x: 0,
        binning_y: 0,
        roi: Default::default(),
    }
}

/// A pose message.
pub fn pose(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    Pose {
        position: Point {
            x: t.x,
            y: t.y,
            z: t.z,
        },
        orientation: Quaternion {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        },
    }
}

/// The `EdgeObservation` of one image: exposure `stamp`, the camera's frame, the camera pose at
/// the exposure (the message's default pose when it was not known), the points, and `error`,
/// why there is no usable edge (then `valid` is false).
pub fn edge_observation(
    stamp: Time,
    frame_id: &str,
    camera_pose: Option<&Isometry3<f64>>,
    points: &[EdgePoint],
    error: Option<&str>,
) -> EdgeObservation {
    EdgeObservation {
        header: Header {
            stamp,
            frame_id: frame_id.to_string(),
        },
        camera_pose: camera_pose.map(pose).unwrap_or_default(),
        points: points
            .iter()
            .map(|p| Point {
                x: p.point.x,
                y: p.point.y,
                z: p.point.z,
            })
            .collect(),
        pixel_u: points.iter().map(|p| p.u as f32).collect(),
        pixel_v: points.iter().map(|p| p.v as f32).collect(),
        valid: error.is_none(),
        reason: error.unwrap_or_default().to_string(),
    }
}

/// The edge points of an observation (base frame; pixels where the message has one per point),
/// or its `reason` when it is not valid.
pub fn edge_points(obs: &EdgeObservation) -> Result<Vec<EdgePoint>, String> {
    if !obs.valid {
        return Err(obs.reason.clone());
    }
    if let Some((i, p)) = obs
        .points
        .iter()
        .enumerate()
        .find(|(_, p)| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    {
        return Err(format!(
            "point {i} of {} is not finite ({}, {}, {})",
            obs.points.len(),
            p.x,
            p.y,
            p.z
        ));
    }
    let pixels = obs.pixel_u.len() == obs.points.len() && obs.pixel_v.len() == obs.points.len();
    Ok(obs
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| EdgePoint {
            u: if pixels {
                f64::from(obs.pixel_u[i])
            } else {
                0.0
            },
            v: if pixels {
                f64::from(obs.pixel_v[i])
            } else {
                0.0
            },
            point: nalgebra::Point3::new(p.x, p.y, p.z),
        })
        .collect())
}

/// The image of a message, owned (its data moved, not copied).
pub fn owned_image(msg: Image) -> OwnedImage {
    OwnedImage {
        width: msg.width,
        height: msg.height,
        encoding: msg.encoding,
        is_bigendian: msg.is_bigendian,
        step: msg.step,
        data: msg.data,
    }
}

/// A pose from a message; `None` if it is not finite or the quaternion has no length.
pub fn isometry(p: &Pose) -> Option<Isometry3<f64>> {
    let o = &p.orientation;
    let q = NQuaternion::new(o.w, o.x, o.y, o.z);
    let t = Vector3::new(p.position.x, p.position.y, p.position.z);
    if !(q.coords.iter().all(|v| v.is_finite()) && t.iter().all(|v| v.is_finite()))
        || q.norm() < 1e-6
    {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// A path of positions with one orientation.
pub fn path(
    header: Header,
    positions: impl Iterator<Item = Vector3<f64>>,
    orientation: &UnitQuaternion<f64>,
) -> Path {
    let poses = positions
        .map(|p| PoseStamped {
            header: header.clone(),
            pose: pose(&Isometry3::from_parts(Translation3::from(p), *orientation)),
        })
        .collect();
    Path { header, poses }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn order() -> JointOrder {
        JointOrder::new((1..=6).map(|i| format!("joint_a{i}")).collect())
    }

    #[test]
    fn an_observation_with_a_point_that_is_not_finite_is_refused_with_the_point() {
        let point = |x: f64| crate::ros::msg::Point { x, y: 0.1, z: 0.0 };
        let mut obs = EdgeObservation {
            valid: true,
            points: vec![point(0.6), point(f64::NAN)],
            ..Default::default()
        };
        let why = edge_points(&obs).unwrap_err();
        assert!(why.contains("point 1 of 2 is not finite (NaN"), "{why}");
        obs.points[1] = point(0.61);
        assert_eq!(edge_points(&obs).unwrap().len(), 2);
        obs.points[0].z = f64::INFINITY;
        assert!(edge_points(&obs).is_err());
    }

    #[test]
    fn joint_states_are_reordered_by_name_and_checked() {
        let mut msg = JointState {
            name: (1..=6).rev().map(|i| format!("joint_a{i}")).collect(),
            position: vec![6.0, 5.0, 4.0, 3.0, 2.0, 1.0],
            ..Default::default()
        };
        let (q, v) = order().joint_state(&msg).unwrap();
        assert_eq!(q, JointVector::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
        assert!(v.is_none());
        msg.position[2] = f64::NAN;
        let e = order().joint_state(&msg).unwrap_err().to_string();
        assert!(e.contains("joint_a4") && e.contains("not finite"), "{e}");
        msg.position.pop();
        assert!(order()
            .joint_state(&msg)
            .unwrap_err()
            .to_string()
            .contains("5 values"));
        msg.name[0] = "elbow".into();
        assert!(matches!(
            order().joint_state(&msg),
            Err(ConvertError::JointNames { .. })
        ));
    }

    #[test]
    fn trajectories_round_trip_and_commands_are_checked() {
        let o = order();
        let pts: Vec<JointVector> = (0..4)
            .map(|i| JointVector::repeat(i as f64 * 0.01))
            .collect();
        let msg = o.to_trajectory(time(12.5), &pts, 0.012);
        assert_eq!(o.trajectory(&msg).unwrap(), pts);
        assert!((msg.points[1].velocities[0] - 0.01 / 0.012).abs() < 1e-9);
        assert_eq!(msg.points[3].time_from_start.to_nanos(), 36_000_000);
        assert!(o.trajectory(&JointTrajectory::default()).is_err());
        assert!(o
            .command(&[0.0; 5])
            .unwrap_err()
            .to_string()
            .contains("5 values"));
        assert!(o
            .command(&[0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0])
            .is_err());
        assert_eq!(o.command(&[0.1; 6]).unwrap(), JointVector::repeat(0.1));
    }

    #[test]
    fn poses_round_trip() {
        let p = Isometry3::from_parts(
            Translation3::new(0.1, 0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let back = isometry(&pose(&p)).unwrap();
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-15);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-12);
        let mut bad = pose(&p);
        bad.position.x = f64::NAN;
        assert!(isometry(&bad).is_none());
    }
}
