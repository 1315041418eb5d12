//! Kinematics of a six-axis arm read from URDF: forward kinematics to any frame of the chain, the
//! geometric Jacobian, and the closed-form inverse kinematics of an ortho-parallel arm with a
//! spherical wrist (OPW), refined by damped least squares.
//!
//! Units: metres and radians. Poses are `Isometry3` of a frame in `base_link` (or whichever base
//! the model was built from). Joint vectors are in the chain order of the URDF.
//!
//! The `k` crate would do the chain, but it is built on an old nalgebra and fails at the wrist
//! singularity, so the chain is written here on current nalgebra; `urdf-rs` parses the XML.
//!
//! ```
//! use edge_servo::kinematics::{ArmModel, IkSolver, JointVector, OpwParameters};
//! let model = ArmModel::from_urdf_file("urdf/kr6r900sixx.urdf", "base_link", "tool0").unwrap();
//! let tool0 = model.fk(&JointVector::zeros());
//! assert!((tool0.translation.vector.x - 0.980).abs() < 1e-9);
//! let ik = IkSolver::new(model, OpwParameters::kr6r900sixx(), "tool0").unwrap();
//! let pose = ik.fk(&JointVector::repeat(0.2));
//! let q = ik.solve_nearest(&pose, &JointVector::repeat(0.25)).unwrap();
//! assert!((q - JointVector::repeat(0.2)).norm() < 1e-9);
//! ```

use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Rotation3, Translation3, Unit, UnitQuaternion, Vector3, Vector6,
};

/// Number of actuated joints of the arms this module handles.
pub const N_JOINTS: usize = 6;

/// Joint angles in chain order [rad].
pub type JointVector = Vector6<f64>;

/// Errors from reading and validating a URDF, and from frame look-ups.
#[derive(Debug, thiserror::Error)]
pub enum KinematicsError {
    /// The URDF file cannot be read, or its XML cannot be parsed.
    #[error("{file}: cannot read the URDF: {reason}")]
    Read {
        /// File path or description name of the URDF.
        file: String,
        /// What the file system or the URDF parser reported.
        reason: String,
    },
    /// A joint names a parent or child link that the URDF does not define.
    #[error("{file}: joint '{joint}' names {field} link '{link}', which the URDF does not define")]
    UnknownLink {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the joint.
        joint: String,
        /// Which end of the joint names the link: `parent` or `child`.
        field: &'static str,
        /// Name of the undefined link.
        link: String,
    },
    /// A link is the child of more than one joint.
    #[error(
        "{file}: link '{link}' is the child of several joints ({joints}); a URDF must be a tree"
    )]
    SeveralParents {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the link.
        link: String,
        /// Names of two of its parent joints, comma-separated.
        joints: String,
    },
    /// The links do not form exactly one tree: several links have no parent joint, or the URDF
    /// has no link at all.
    #[error("{file}: the links form {roots} trees (roots: {names}); a URDF must be one tree")]
    NotOneTree {
        /// File path or description name of the URDF.
        file: String,
        /// Number of links without a parent joint.
        roots: usize,
        /// Names of those links, comma-separated.
        names: String,
    },
    /// The joints form a cycle, so the links are not a tree.
    #[error("{file}: joints form a cycle through link '{link}'")]
    Cycle {
        /// File path or description name of the URDF.
        file: String,
        /// A link whose chain of parent joints never reaches a root.
        link: String,
    },
    /// `base` is not a link of the URDF, or `frame` does not descend from it.
    #[error("{file}: there is no chain from '{base}' to '{frame}'")]
    NoChain {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the base link the chain should start at.
        base: String,
        /// Name of the link the chain should end at (the tip).
        frame: String,
    },
    /// A joint on the chain is neither revolute nor fixed.
    #[error("{file}: joint '{joint}' on the chain is {kind}; only revolute and fixed joints are supported")]
    UnsupportedJoint {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the joint.
        joint: String,
        /// The joint's URDF type, e.g. `continuous` or `prismatic`.
        kind: String,
    },
    /// A revolute joint on the chain mimics another joint.
    #[error("{file}: joint '{joint}' on the chain mimics joint '{mimics}'; mimic joints are not supported")]
    MimicJoint {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the mimic joint.
        joint: String,
        /// Name of the joint it mimics.
        mimics: String,
    },
    /// A number of a joint on the chain (origin, axis, position or velocity limit) is not finite
    /// or out of range.
    #[error("{file}: joint '{joint}': {field} = {value} is invalid: {reason}")]
    InvalidField {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the joint.
        joint: String,
        /// The URDF field, e.g. `origin.xyz[0]` or `limit.velocity`.
        field: &'static str,
        /// The offending value; for `axis.xyz`, the length of the axis.
        value: f64,
        /// What the value should be.
        reason: &'static str,
    },
    /// A revolute joint's lower position limit is not below its upper one.
    #[error("{file}: joint '{joint}': limit lower = {lower} must be below upper = {upper}")]
    LimitOrder {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the joint.
        joint: String,
        /// Lower position limit [rad].
        lower: f64,
        /// Upper position limit [rad].
        upper: f64,
    },
    /// The chain from `base` to `frame` does not have [`N_JOINTS`] revolute joints.
    #[error("{file}: the chain from '{base}' to '{frame}' has {got} revolute joints, {expected} expected")]
    JointCount {
        /// File path or description name of the URDF.
        file: String,
        /// Name of the base link of the chain.
        base: String,
        /// Name of the tip link of the chain.
        frame: String,
        /// Number of revolute joints required ([`N_JOINTS`]).
        expected: usize,
        /// Number of revolute joints on the chain.
        got: usize,
    },
    /// A frame looked up by name is not a frame of the chain.
    #[error("unknown frame '{frame}'; frames of this chain: {known}")]
    UnknownFrame {
        /// The name looked up.
        frame: String,
        /// Names of the chain's frames, comma-separated.
        known: String,
    },
    /// The IK target frame does not follow the last joint, so it does not move with the flange.
    #[error("frame '{frame}' does not follow the last joint, so it cannot be an IK target")]
    NotAfterWrist {
        /// Name of the target frame.
        frame: String,
    },
    /// The joint limit parameters give no acceleration limit for a joint of the chain.
    #[error("no acceleration limit for joint '{joint}': set joint_limits.{joint}.max_acceleration [rad/s^2]")]
    MissingAcceleration {
        /// Name of the joint.
        joint: String,
    },
    /// A joint's acceleration limit is not a finite number above 0.
    #[error("joint_limits.{joint}.max_acceleration = {value} must be a finite number above 0")]
    InvalidAcceleration {
        /// Name of the joint.
        joint: String,
        /// The configured limit [rad/s^2].
        value: f64,
    },
    /// The joint limit parameters name a joint the chain does not have.
    #[error("joint_limits names joint '{joint}', which the chain does not have (it has {known})")]
    UnknownJoint {
        /// The joint name in the parameters.
        joint: String,
        /// Names of the chain's joints, comma-separated.
        known: String,
    },
    /// The OPW parameters do not reproduce the URDF's forward kinematics at a sample joint vector.
    #[error("the OPW parameters do not match the URDF: at q = {q:?} they place the flange {position_error:.6} m and {angle_error:.6} rad away from the URDF's")]
    OpwMismatch {
        /// The sample joint vector [rad].
        q: [f64; N_JOINTS],
        /// Distance between the OPW and the URDF end-frame positions [m].
        position_error: f64,
        /// Angle between the OPW and the URDF end-frame orientations [rad].
        angle_error: f64,
    },
}

/// Why an inverse kinematics request has no answer. Never a jump: the previous joint vector stays
/// the caller's to keep.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The target pose has a NaN or infinite component.
    #[error("target pose is not finite")]
    NotFinite,
    /// No closed-form branch reaches the target: the wrist centre is beyond the arm's reach, or
    /// no branch gives finite joint angles.
    #[error("target is out of reach: {reason}")]
    Unreachable {
        /// Which of the two, with the wrist centre when it is out of reach.
        reason: String,
    },
    /// Every solution, or the refined one, puts a joint outside its position limits.
    #[error("every solution violates a joint limit; nearest: joint {joint} = {value:.4} rad outside [{min:.4}, {max:.4}]")]
    OutOfLimit {
        /// Name of the joint.
        joint: String,
        /// The joint's angle in the solution closest to the limits, or in the refined one [rad].
        value: f64,
        /// Lower position limit of the joint [rad].
        min: f64,
        /// Upper position limit of the joint [rad].
        max: f64,
    },
    /// The nearest solution moves a joint further in one step than its velocity limit allows.
    #[error("nearest solution moves joint {joint} by {step:.5} rad in {dt} s, more than its velocity limit allows ({max_step:.5} rad)")]
    TooFast {
        /// Name of the joint.
        joint: String,
        /// How far the joint would move [rad].
        step: f64,
        /// Largest move the velocity limit allows in `dt` [rad].
        max_step: f64,
        /// Time step of the request [s].
        dt: f64,
    },
    /// The damped least-squares refinement left more than ten times the accepted pose error.
    #[error("refinement did not converge: {position_error:.2e} m, {angle_error:.2e} rad left")]
    NotConverged {
        /// Remaining position error [m].
        position_error: f64,
        /// Remaining orientation error [rad].
        angle_error: f64,
    },
}

/// Acceleration limit of one joint, as `joint_limits.<joint>.max_acceleration` in the parameter
/// files (the key ros2_control and MoveIt use). URDF has no acceleration limits.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(deny_unknown_fields, default)]
pub struct JointLimitParams {
    /// The joint's acceleration limit (URDF has none; ros2_control and MoveIt use this key)
    /// [rad/s^2].
    pub max_acceleration: f64,
}

/// Position, velocity and acceleration limits of the six joints, in chain order.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimits {
    /// Joint names in chain order.
    pub names: Vec<String>,
    /// [rad]
    pub lower: JointVector,
    /// [rad]
    pub upper: JointVector,
    /// [rad/s]
    pub max_velocity: JointVector,
    /// [rad/s^2]
    pub max_acceleration: JointVector,
}

/// One revolute joint of the chain with the fixed transform that precedes it.
#[derive(Debug, Clone)]
pub struct RevoluteJoint {
    /// Joint name from the URDF.
    pub name: String,
    /// Transform from the previous joint's frame (after its rotation) to this joint's frame,
    /// including every fixed joint in between.
    pub origin: Isometry3<f64>,
    /// Rotation axis in this joint's frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit [rad].
    pub lower: f64,
    /// Upper position limit [rad].
    pub upper: f64,
    /// Velocity limit [rad/s].
    pub max_velocity: f64,
}

/// A named frame of the chain: it hangs off the frame after `after_joints` joint rotations.
#[derive(Debug, Clone)]
struct ChainFrame {
    name: String,
    after_joints: usize,
    offset: Isometry3<f64>,
}

/// Index of a frame of an [`ArmModel`], looked up once by name so the control loop does no string
/// work.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameId(usize);

/// A serial chain of six revolute joints from a base link, with every frame that hangs off it by
/// fixed joints (flange, tool, camera, ...).
#[derive(Debug, Clone)]
pub struct ArmModel {
    source: String,
    base: String,
    joints: Vec<RevoluteJoint>,
    frames: Vec<ChainFrame>,
    tip: FrameId,
}

/// `parse()`, with a panic of it returned as its message, not printed: the caller reports it as
/// the input's error, so the panic hook's "panicked at" line and backtrace would only alarm. A
/// hook is set once for the process that stays quiet for a panic inside this call on this
/// thread (a thread-local flag) and hands every other panic to the hook that was set before
/// (the default one, libtest's or libFuzzer's).
fn caught_quietly<T>(parse: impl FnOnce() -> T + std::panic::UnwindSafe) -> Result<T, String> {
    use std::cell::Cell;
    thread_local!(static QUIET: Cell<bool> = const { Cell::new(false) });
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let before = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(Cell::get) {
                before(info);
            }
        }));
    });
    QUIET.with(|q| q.set(true));
    let result = std::panic::catch_unwind(parse);
    QUIET.with(|q| q.set(false));
    result.map_err(|panic| {
        panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".into())
    })
}

fn pose_to_isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    // URDF rpy: fixed axes X, Y, Z, i.e. R = Rz(yaw) Ry(pitch) Rx(roll), which is nalgebra's.
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn joint_kind(kind: &urdf_rs::JointType) -> &'static str {
    match kind {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

impl ArmModel {
    /// Reads a URDF file and builds the chain from `base` to `tip`.
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        base: &str,
        tip: &str,
    ) -> Result<Self, KinematicsError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let xml = std::fs::read_to_string(path).map_err(|e| KinematicsError::Read {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_str(&xml, &file, base, tip)
    }

    /// Parses URDF XML (`source` names it in errors, e.g. the file or `robot_description`) and
    /// builds the chain from `base` to `tip`.
    pub fn from_urdf_str(
        xml: &str,
        source: &str,
        base: &str,
        tip: &str,
    ) -> Result<Self, KinematicsError> {
        let file = source.to_string();
        // urdf-rs 0.10 parses with RustyXML 0.3 and prints the tree again to sort it; that
        // printing panics ("No namespace prefix bound") on a name with an empty prefix under a
        // default namespace (`<robot xmlns="u" :name="r"/>`, found by the `urdf` fuzz target).
        // A robot description comes from outside (a file, the `robot_description` parameter):
        // a panic of its parser is this document's error, not the end of the node. No crate
        // parses URDF as urdf-rs does (the joint and link types), so it stays, behind this.
        let parsed = caught_quietly(|| urdf_rs::read_from_string(xml)).map_err(|said| {
            KinematicsError::Read {
                file: file.clone(),
                reason: format!("the URDF parser (urdf-rs) failed on it: {said}"),
            }
        })?;
        let robot = parsed.map_err(|e| KinematicsError::Read {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        let links: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();

        // One tree: every joint names known links, every link has at most one parent joint,
        // exactly one link has none, and every link is reachable from it.
        let mut parent_of: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        for joint in &robot.joints {
            for (field, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
                if !links.contains(link.as_str()) {
                    return Err(KinematicsError::UnknownLink {
                        file,
                        joint: joint.name.clone(),
                        field,
                        link: link.clone(),
                    });
                }
            }
            if let Some(other) = parent_of.insert(joint.child.link.as_str(), joint) {
                return Err(KinematicsError::SeveralParents {
                    file,
                    link: joint.child.link.clone(),
                    joints: format!("{}, {}", other.name, joint.name),
                });
            }
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !parent_of.contains_key(l))
            .collect();
        if roots.len() != 1 {
            // No root at all means every link has a parent: the joints form a cycle.
            if let (0, Some(link)) = (roots.len(), robot.links.first()) {
                return Err(KinematicsError::Cycle {
                    file,
                    link: link.name.clone(),
                });
            }
            return Err(KinematicsError::NotOneTree {
                file,
                roots: roots.len(),
                names: roots.join(", "),
            });
        }
        // Path from a link up to `base`: the joints in order from base to link, or None.
        let path_to = |link: &str| -> Result<Option<Vec<&urdf_rs::Joint>>, KinematicsError> {
            let mut path = Vec::new();
            let mut current = link;
            while current != base {
                let Some(joint) = parent_of.get(current) else {
                    return Ok(None);
                };
                path.push(*joint);
                if path.len() > robot.joints.len() {
                    return Err(KinematicsError::Cycle {
                        file: file.clone(),
                        link: current.to_string(),
                    });
                }
                current = joint.parent.link.as_str();
            }
            path.reverse();
            Ok(Some(path))
        };
        for link in &robot.links {
            // Reachability from the root (cycles show up as paths longer than the joint count).
            let mut steps = 0;
            let mut current = link.name.as_str();
            while let Some(joint) = parent_of.get(current) {
                current = joint.parent.link.as_str();
                steps += 1;
                if steps > robot.joints.len() {
                    return Err(KinematicsError::Cycle {
                        file,
                        link: link.name.clone(),
                    });
                }
            }
        }

        if !links.contains(base) {
            return Err(KinematicsError::NoChain {
                file,
                base: base.into(),
                frame: tip.into(),
            });
        }
        let tip_path = path_to(tip)?.ok_or_else(|| KinematicsError::NoChain {
            file: file.clone(),
            base: base.into(),
            frame: tip.into(),
        })?;

        // Validate the chain and fold fixed joints into the origins of the revolute ones.
        let mut joints = Vec::new();
        let mut pending = Isometry3::identity();
        for joint in &tip_path {
            validate_joint(&file, joint)?;
            let origin = pose_to_isometry(&joint.origin);
            match joint.joint_type {
                urdf_rs::JointType::Fixed => pending *= origin,
                _ => {
                    let [ax, ay, az] = joint.axis.xyz.0;
                    let axis = Unit::new_normalize(Vector3::new(ax, ay, az));
                    joints.push(RevoluteJoint {
                        name: joint.name.clone(),
                        origin: pending * origin,
                        axis,
                        lower: joint.limit.lower,
                        upper: joint.limit.upper,
                        max_velocity: joint.limit.velocity,
                    });
                    pending = Isometry3::identity();
                }
            }
        }
        if joints.len() != N_JOINTS {
            return Err(KinematicsError::JointCount {
                file,
                base: base.into(),
                frame: tip.into(),
                expected: N_JOINTS,
                got: joints.len(),
            });
        }

        // Every link whose path from the base uses a prefix of the chain's revolute joints, and
        // otherwise only fixed joints, is a frame of the chain.
        let mut frames = Vec::new();
        for link in &robot.links {
            let Some(path) = path_to(&link.name)? else {
                continue;
            };
            let mut after_joints = 0;
            let mut offset = Isometry3::identity();
            let mut on_chain = true;
            for joint in &path {
                if joint.joint_type == urdf_rs::JointType::Fixed {
                    if validate_joint(&file, joint).is_err() {
                        on_chain = false;
                        break;
                    }
                    offset *= pose_to_isometry(&joint.origin);
                } else if after_joints < N_JOINTS && joints[after_joints].name == joint.name {
                    after_joints += 1;
                    offset = Isometry3::identity();
                } else {
                    on_chain = false;
                    break;
                }
            }
            if on_chain {
                frames.push(ChainFrame {
                    name: link.name.clone(),
                    after_joints,
                    offset,
                });
            }
        }
        let tip_index = frames
            .iter()
            .position(|f| f.name == tip)
            .expect("the tip is on its own chain");
        Ok(ArmModel {
            source: file,
            base: base.into(),
            joints,
            frames,
            tip: FrameId(tip_index),
        })
    }

    /// Where the model came from (file path or description name).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Name of the base frame.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// The revolute joints in chain order.
    pub fn joints(&self) -> &[RevoluteJoint] {
        &self.joints
    }

    /// Joint names in chain order.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// The tip frame the model was built for.
    pub fn tip(&self) -> FrameId {
        self.tip
    }

    /// Names of every frame of the chain.
    pub fn frame_names(&self) -> Vec<&str> {
        self.frames.iter().map(|f| f.name.as_str()).collect()
    }

    /// Looks a frame up by name.
    pub fn frame(&self, name: &str) -> Result<FrameId, KinematicsError> {
        self.frames
            .iter()
            .position(|f| f.name == name)
            .map(FrameId)
            .ok_or_else(|| KinematicsError::UnknownFrame {
                frame: name.into(),
                known: self.frame_names().join(", "),
            })
    }

    /// Name of a frame.
    pub fn frame_name(&self, frame: FrameId) -> &str {
        &self.frames[frame.0].name
    }

    /// Fixed transform from the flange of the last joint to `frame`, if `frame` follows it.
    pub fn wrist_offset(&self, frame: FrameId) -> Option<Isometry3<f64>> {
        let f = &self.frames[frame.0];
        (f.after_joints == N_JOINTS).then_some(f.offset)
    }

    /// Transforms after each joint rotation: `out[i]` is the frame of joint i after its
    /// rotation (`out[0]` the base).
    fn joint_frames(&self, q: &JointVector) -> [Isometry3<f64>; N_JOINTS + 1] {
        let mut out = [Isometry3::identity(); N_JOINTS + 1];
        for (i, joint) in self.joints.iter().enumerate() {
            let rotation = UnitQuaternion::from_axis_angle(&joint.axis, q[i]);
            out[i + 1] = out[i] * joint.origin * rotation;
        }
        out
    }

    /// Pose of the tip frame in the base frame.
    pub fn fk(&self, q: &JointVector) -> Isometry3<f64> {
        self.fk_to(self.tip, q)
    }

    /// Pose of any frame of the chain in the base frame.
    pub fn fk_to(&self, frame: FrameId, q: &JointVector) -> Isometry3<f64> {
        let f = &self.frames[frame.0];
        let mut pose = Isometry3::identity();
        for (i, joint) in self.joints.iter().take(f.after_joints).enumerate() {
            pose = pose * joint.origin * UnitQuaternion::from_axis_angle(&joint.axis, q[i]);
        }
        pose * f.offset
    }

    /// Geometric Jacobian of `frame`'s origin in the base frame: rows are linear velocity
    /// (x, y, z) then angular velocity, columns are joints. Joints after the frame have zero
    /// columns.
    pub fn jacobian(&self, frame: FrameId, q: &JointVector) -> Matrix6<f64> {
        let frames = self.joint_frames(q);
        let f = &self.frames[frame.0];
        let point = (frames[f.after_joints] * f.offset).translation.vector;
        let mut jac = Matrix6::zeros();
        for (i, joint) in self.joints.iter().enumerate().take(f.after_joints) {
            // The axis frame of joint i is the previous joint frame times its origin.
            let axis_frame = frames[i] * joint.origin;
            let z = axis_frame.rotation * joint.axis.into_inner();
            let r = point - axis_frame.translation.vector;
            let v = z.cross(&r);
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        jac
    }

    /// The joint limits: position and velocity from the URDF, acceleration from `accel` (keyed by
    /// joint name, every chain joint required, no other joint allowed).
    pub fn limits(
        &self,
        accel: &std::collections::BTreeMap<String, JointLimitParams>,
    ) -> Result<JointLimits, KinematicsError> {
        if let Some(name) = accel
            .keys()
            .find(|n| !self.joints.iter().any(|j| &j.name == *n))
        {
            return Err(KinematicsError::UnknownJoint {
                joint: name.clone(),
                known: self.joint_names().join(", "),
            });
        }
        let mut max_acceleration = JointVector::zeros();
        for (i, joint) in self.joints.iter().enumerate() {
            let value = accel
                .get(&joint.name)
                .ok_or_else(|| KinematicsError::MissingAcceleration {
                    joint: joint.name.clone(),
                })?
                .max_acceleration;
            if !(value.is_finite() && value > 0.0) {
                return Err(KinematicsError::InvalidAcceleration {
                    joint: joint.name.clone(),
                    value,
                });
            }
            max_acceleration[i] = value;
        }
        Ok(JointLimits {
            names: self.joint_names(),
            lower: JointVector::from_fn(|i, _| self.joints[i].lower),
            upper: JointVector::from_fn(|i, _| self.joints[i].upper),
            max_velocity: JointVector::from_fn(|i, _| self.joints[i].max_velocity),
            max_acceleration,
        })
    }

    /// Whether every joint is inside its position limits.
    pub fn within_limits(&self, q: &JointVector) -> bool {
        self.joints
            .iter()
            .zip(q.iter())
            .all(|(j, &v)| v >= j.lower && v <= j.upper)
    }
}

fn validate_joint(file: &str, joint: &urdf_rs::Joint) -> Result<(), KinematicsError> {
    let invalid = |field: &'static str, value: f64, reason: &'static str| {
        Err(KinematicsError::InvalidField {
            file: file.into(),
            joint: joint.name.clone(),
            field,
            value,
            reason,
        })
    };
    let origin = joint.origin.xyz.0.iter().chain(joint.origin.rpy.0.iter());
    for (value, field) in origin.zip([
        "origin.xyz[0]",
        "origin.xyz[1]",
        "origin.xyz[2]",
        "origin.rpy[0]",
        "origin.rpy[1]",
        "origin.rpy[2]",
    ]) {
        if !value.is_finite() {
            return invalid(field, *value, "not a finite number");
        }
    }
    match joint.joint_type {
        urdf_rs::JointType::Fixed => Ok(()),
        urdf_rs::JointType::Revolute => {
            if let Some(mimic) = &joint.mimic {
                return Err(KinematicsError::MimicJoint {
                    file: file.into(),
                    joint: joint.name.clone(),
                    mimics: mimic.joint.clone(),
                });
            }
            let axis = joint.axis.xyz.0;
            for (value, field) in axis
                .iter()
                .zip(["axis.xyz[0]", "axis.xyz[1]", "axis.xyz[2]"])
            {
                if !value.is_finite() {
                    return invalid(field, *value, "not a finite number");
                }
            }
            let norm = axis.iter().map(|a| a * a).sum::<f64>().sqrt();
            if norm < 1e-9 {
                return invalid("axis.xyz", norm, "the axis has zero length");
            }
            let limit = &joint.limit;
            if !limit.lower.is_finite() {
                return invalid(
                    "limit.lower",
                    limit.lower,
                    "a revolute joint needs a finite lower limit",
                );
            }
            if !limit.upper.is_finite() {
                return invalid(
                    "limit.upper",
                    limit.upper,
                    "a revolute joint needs a finite upper limit",
                );
            }
            if limit.lower >= limit.upper {
                return Err(KinematicsError::LimitOrder {
                    file: file.into(),
                    joint: joint.name.clone(),
                    lower: limit.lower,
                    upper: limit.upper,
                });
            }
            if !(limit.velocity.is_finite() && limit.velocity > 0.0) {
                return invalid(
                    "limit.velocity",
                    limit.velocity,
                    "must be a finite number above 0",
                );
            }
            Ok(())
        }
        ref other => Err(KinematicsError::UnsupportedJoint {
            file: file.into(),
            joint: joint.name.clone(),
            kind: joint_kind(other).into(),
        }),
    }
}

/// Geometry of an ortho-parallel arm with a spherical wrist after Brandstötter, Angerer and
/// Hofbaur, "An analytical solution of the inverse kinematics problem of industrial serial
/// manipulators with an ortho-parallel basis and a spherical wrist" (2014), with the joint offsets
/// and sign corrections that map its joint angles to the robot's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpwParameters {
    /// Offset of axis 2 from axis 1, along the arm [m].
    pub a1: f64,
    /// Offset of the forearm axis (axis 4) from axis 3, across the forearm [m].
    pub a2: f64,
    /// Sideways offset of the arm from axis 1 [m].
    pub b: f64,
    /// Height of axis 2 above the base [m].
    pub c1: f64,
    /// Distance from axis 2 to axis 3 (upper arm) [m].
    pub c2: f64,
    /// Distance from axis 3 to the wrist centre along the forearm [m].
    pub c3: f64,
    /// Distance from the wrist centre to the end frame along the last axis [m].
    pub c4: f64,
    /// Added to the OPW angle before the sign correction: q = (theta + offset) * sign.
    pub offsets: [f64; N_JOINTS],
    /// +1 or -1 per joint.
    pub sign_corrections: [f64; N_JOINTS],
}

impl OpwParameters {
    /// The KUKA KR6 R900 sixx, as published for its R700 sibling with the R900's link lengths.
    pub fn kr6r900sixx() -> Self {
        OpwParameters {
            a1: 0.025,
            a2: -0.035,
            b: 0.0,
            c1: 0.400,
            c2: 0.455,
            c3: 0.420,
            c4: 0.080,
            offsets: [0.0, -PI / 2.0, 0.0, 0.0, 0.0, 0.0],
            sign_corrections: [-1.0, 1.0, 1.0, -1.0, 1.0, -1.0],
        }
    }

    fn opw_angles(&self, q: &JointVector) -> [f64; N_JOINTS] {
        std::array::from_fn(|i| q[i] * self.sign_corrections[i] - self.offsets[i])
    }

    fn joint_angles(&self, theta: &[f64; N_JOINTS]) -> JointVector {
        JointVector::from_fn(|i, _| (theta[i] + self.offsets[i]) * self.sign_corrections[i])
    }

    /// Rotation of the frame after joint 3 (z along the forearm) for OPW angles 1..3.
    fn arm_rotation(t1: f64, t23: f64) -> Matrix3<f64> {
        let (s1, c1) = t1.sin_cos();
        let (s23, c23) = t23.sin_cos();
        Matrix3::new(
            c1 * c23,
            -s1,
            c1 * s23, //
            s1 * c23,
            c1,
            s1 * s23, //
            -s23,
            0.0,
            c23,
        )
    }

    /// Forward kinematics of the OPW model: the pose of the end frame (z along the last axis).
    pub fn forward(&self, q: &JointVector) -> Isometry3<f64> {
        let t = self.opw_angles(q);
        let psi3 = self.a2.atan2(self.c3);
        let k = self.a2.hypot(self.c3);
        let cx1 = self.c2 * t[1].sin() + k * (t[1] + t[2] + psi3).sin() + self.a1;
        let cy1 = self.b;
        let cz1 = self.c2 * t[1].cos() + k * (t[1] + t[2] + psi3).cos();
        let (s1, c1) = t[0].sin_cos();
        let centre = Vector3::new(cx1 * c1 - cy1 * s1, cx1 * s1 + cy1 * c1, cz1 + self.c1);
        let wrist = Matrix3::from(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t[3]))
            * Matrix3::from(UnitQuaternion::from_axis_angle(&Vector3::y_axis(), t[4]))
            * Matrix3::from(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t[5]));
        let rotation = Self::arm_rotation(t[0], t[1] + t[2]) * wrist;
        let position = centre + self.c4 * rotation.column(2);
        Isometry3::from_parts(
            Translation3::from(position),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation)),
        )
    }

    /// The (up to) eight closed-form solutions for the end-frame pose, as OPW angles; `None` for a
    /// branch whose arm part cannot reach the wrist centre. `wrist_hint` (OPW angle 4) is used for
    /// joint 4 where the wrist is singular (joints 4 and 6 aligned), so only their sum is defined.
    fn inverse(
        &self,
        pose: &Isometry3<f64>,
        wrist_hint: f64,
        singular: f64,
    ) -> [Option<[f64; N_JOINTS]>; 8] {
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let c = pose.translation.vector - self.c4 * r.column(2);
        let mut out = [None; 8];

        let radial = (c.x * c.x + c.y * c.y - self.b * self.b).max(0.0).sqrt();
        let nx1 = radial - self.a1;
        let base_angle = c.y.atan2(c.x);
        let offset_angle = self.b.atan2(nx1 + self.a1);
        let dz = c.z - self.c1;
        let kappa2 = self.a2 * self.a2 + self.c3 * self.c3;
        let kappa = kappa2.sqrt();
        let psi3 = self.a2.atan2(self.c3);

        // Shoulder forward (theta1_i) and backward (theta1_ii); per shoulder the two elbows.
        let shoulders = [
            (base_angle - offset_angle, nx1, 1.0),
            (base_angle + offset_angle - PI, nx1 + 2.0 * self.a1, -1.0),
        ];
        for (s, &(t1, reach, side)) in shoulders.iter().enumerate() {
            let s2 = reach * reach + dz * dz;
            let sn = s2.sqrt();
            let cos_alpha = (s2 + self.c2 * self.c2 - kappa2) / (2.0 * sn * self.c2);
            let cos_beta = (s2 - self.c2 * self.c2 - kappa2) / (2.0 * self.c2 * kappa);
            if !(cos_alpha.abs() <= 1.0 && cos_beta.abs() <= 1.0) || sn < 1e-12 {
                continue;
            }
            let alpha = cos_alpha.acos();
            let beta = cos_beta.acos();
            let elevation = side * reach.atan2(dz);
            for (e, sign) in [-1.0, 1.0].into_iter().enumerate() {
                let t2 = sign * alpha + elevation;
                let t3 = -sign * beta - psi3;
                // Wrist: R_arm^T R = Rz(t4) Ry(t5) Rz(t6).
                let w = Self::arm_rotation(t1, t2 + t3).transpose() * r;
                let s5 = w[(0, 2)].hypot(w[(1, 2)]);
                let t5 = s5.atan2(w[(2, 2)]);
                let (t4, t6) = if s5 > singular {
                    (w[(1, 2)].atan2(w[(0, 2)]), w[(2, 1)].atan2(-w[(2, 0)]))
                } else {
                    // Singular: only t4 + t6 is defined; keep t4 where it was.
                    let sum = w[(1, 0)].atan2(w[(0, 0)]);
                    (wrist_hint, sum - wrist_hint)
                };
                let index = 2 * s + e;
                out[index] = Some([t1, t2, t3, t4, t5, t6]);
                out[index + 4] = Some([t1, t2, t3, t4 + PI, -t5, t6 - PI]);
            }
        }
        out
    }
}

/// Tolerances and damping of the IK refinement.
#[derive(Debug, Clone, Copy)]
pub struct IkOptions {
    /// Accepted position error of an exact answer [m].
    pub position_tolerance: f64,
    /// Accepted orientation error of an exact answer [rad].
    pub angle_tolerance: f64,
    /// Damping of the least-squares refinement of the closed-form answer.
    pub damping: f64,
    /// Largest number of refinement iterations.
    pub max_iterations: usize,
    /// Below this |sin(theta5)| the closed form cannot split joints 4 and 6 (only their sum is
    /// defined): joint 4 keeps its previous value.
    pub singular_wrist: f64,
    /// Below this |sin(a5)| of the previous joint vector the wrist is near its singularity: when
    /// the exact answer would move joints 4 or 6 faster than their limits, damped least squares
    /// from the previous joint vector gives a bounded step with a small pose error instead.
    pub singular_zone: f64,
    /// Damping of that least-squares step.
    pub singular_damping: f64,
    /// Position error accepted from the damped step near the singularity [m].
    pub singular_position_tolerance: f64,
    /// Orientation error accepted from the damped step near the singularity [rad].
    pub singular_angle_tolerance: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            position_tolerance: 1e-7,
            angle_tolerance: 1e-7,
            damping: 1e-6,
            max_iterations: 20,
            singular_wrist: 1e-9,
            singular_zone: 0.05,
            singular_damping: 0.02,
            singular_position_tolerance: 1e-4,
            singular_angle_tolerance: 2e-3,
        }
    }
}

/// Inverse kinematics for one target frame of an [`ArmModel`] with OPW geometry.
#[derive(Debug, Clone)]
pub struct IkSolver {
    model: ArmModel,
    opw: OpwParameters,
    target: FrameId,
    /// Transform from the target frame to the OPW end frame.
    target_to_end: Isometry3<f64>,
    /// Transform from the model's flange (after joint 6) to the OPW end frame.
    flange_to_end: Isometry3<f64>,
    options: IkOptions,
}

/// Position and orientation error of `pose` from `target`: (translation, rotation vector).
fn pose_error(target: &Isometry3<f64>, pose: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - pose.translation.vector;
    let dr = (target.rotation * pose.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

impl IkSolver {
    /// Builds a solver for `target_frame` (e.g. `tool0` or the TCP) and checks that the OPW
    /// parameters reproduce the URDF's forward kinematics.
    pub fn new(
        model: ArmModel,
        opw: OpwParameters,
        target_frame: &str,
    ) -> Result<Self, KinematicsError> {
        let target = model.frame(target_frame)?;
        let target_offset =
            model
                .wrist_offset(target)
                .ok_or_else(|| KinematicsError::NotAfterWrist {
                    frame: target_frame.into(),
                })?;
        // The OPW end frame has z along the last axis. Find the fixed transform from the
        // URDF's flange to it at q = 0, then check it holds everywhere.
        let zero = JointVector::zeros();
        let flange_zero = model.fk_to(model.tip, &zero)
            * model
                .wrist_offset(model.tip)
                .expect("tip follows the wrist")
                .inverse();
        let flange_to_end = flange_zero.inverse() * opw.forward(&zero);
        let samples = [
            [0.0; 6],
            [0.2; 6],
            [0.5, -1.2, 1.0, 0.7, -0.9, 2.0],
            [-1.5, -0.3, -0.8, -2.0, 1.4, -3.0],
            [2.5, -2.5, 2.0, 3.0, 0.3, 5.0],
            [-0.7, 0.5, -1.9, -0.4, -1.9, -5.5],
        ];
        for sample in samples {
            let q = JointVector::from_row_slice(&sample);
            let flange = model.fk_to(model.tip, &q)
                * model
                    .wrist_offset(model.tip)
                    .expect("tip follows the wrist")
                    .inverse();
            let urdf = flange * flange_to_end;
            let opw_pose = opw.forward(&q);
            let err = pose_error(&urdf, &opw_pose);
            let (dp, dr) = (err.fixed_rows::<3>(0).norm(), err.fixed_rows::<3>(3).norm());
            if dp > 1e-6 || dr > 1e-6 {
                return Err(KinematicsError::OpwMismatch {
                    q: sample,
                    position_error: dp,
                    angle_error: dr,
                });
            }
        }
        Ok(IkSolver {
            target_to_end: target_offset.inverse() * flange_to_end,
            model,
            opw,
            target,
            flange_to_end,
            options: IkOptions::default(),
        })
    }

    /// Replaces the tolerances and damping.
    pub fn with_options(mut self, options: IkOptions) -> Self {
        self.options = options;
        self
    }

    /// The kinematic model.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// The frame this solver places.
    pub fn target_frame(&self) -> FrameId {
        self.target
    }

    /// Pose of the target frame for joint angles `q`.
    pub fn fk(&self, q: &JointVector) -> Isometry3<f64> {
        self.model.fk_to(self.target, q)
    }

    /// The solution nearest to `previous` that moves no joint faster than its velocity limit over
    /// `dt` seconds. Use this every control cycle. Near the wrist singularity, where the exact
    /// answer can need a fast turn of joints 4 and 6 for a tiny change of the pose, it falls back
    /// to a damped least-squares step from `previous` that stays within the velocity limits and
    /// within `IkOptions::singular_*_tolerance` of the target.
    pub fn solve(
        &self,
        target: &Isometry3<f64>,
        previous: &JointVector,
        dt: f64,
    ) -> Result<JointVector, IkError> {
        let max_step = JointVector::from_fn(|i, _| self.model.joints[i].max_velocity * dt);
        let exact = self.solve_nearest(target, previous).and_then(|q| {
            match (0..N_JOINTS).find(|&i| (q[i] - previous[i]).abs() > max_step[i] * (1.0 + 1e-9)) {
                None => Ok(q),
                Some(i) => Err(IkError::TooFast {
                    joint: self.model.joints[i].name.clone(),
                    step: (q[i] - previous[i]).abs(),
                    max_step: max_step[i],
                    dt,
                }),
            }
        });
        match exact {
            Err(IkError::TooFast { .. }) | Err(IkError::NotConverged { .. })
                if previous[4].sin().abs() < self.options.singular_zone =>
            {
                self.damped_step(target, previous, &max_step)
                    .ok_or_else(|| exact.unwrap_err())
            }
            other => other,
        }
    }

    /// Damped least squares from `previous` with every iterate kept within `max_step` of it.
    fn damped_step(
        &self,
        target: &Isometry3<f64>,
        previous: &JointVector,
        max_step: &JointVector,
    ) -> Option<JointVector> {
        let opt = &self.options;
        let lambda2 = opt.singular_damping * opt.singular_damping;
        // Orientation rows weigh as the motion of a point this far from the frame [m/rad], so
        // the step keeps the position and gives up a little of the orientation.
        let weight = Matrix6::from_diagonal(&Vector6::new(1.0, 1.0, 1.0, 0.05, 0.05, 0.05));
        let mut q = *previous;
        let mut err = pose_error(target, &self.fk(&q));
        for _ in 0..opt.max_iterations {
            let jac = weight * self.model.jacobian(self.target, &q);
            let jjt = jac * jac.transpose() + Matrix6::identity() * lambda2;
            let dq = jac.transpose() * jjt.cholesky()?.solve(&(weight * err));
            q = JointVector::from_fn(|i, _| {
                let j = &self.model.joints[i];
                (q[i] + dq[i])
                    .clamp(previous[i] - max_step[i], previous[i] + max_step[i])
                    .clamp(j.lower, j.upper)
            });
            err = pose_error(target, &self.fk(&q));
        }
        let (dp, dr) = (err.fixed_rows::<3>(0).norm(), err.fixed_rows::<3>(3).norm());
        (dp <= opt.singular_position_tolerance && dr <= opt.singular_angle_tolerance).then_some(q)
    }

    /// The solution inside the joint limits nearest to `seed` (in time to move at the velocity
    /// limits), with no bound on the step. Use this to find a start configuration.
    pub fn solve_nearest(
        &self,
        target: &Isometry3<f64>,
        seed: &JointVector,
    ) -> Result<JointVector, IkError> {
        let finite = target.translation.vector.iter().all(|v| v.is_finite())
            && target.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(IkError::NotFinite);
        }
        let end = target * self.target_to_end;
        let hint = self.opw.opw_angles(seed)[3];
        let mut best: Option<(f64, JointVector)> = None;
        let mut nearest_violation: Option<(f64, IkError)> = None;
        let mut any_branch = false;
        for theta in self
            .opw
            .inverse(&end, hint, self.options.singular_wrist)
            .into_iter()
            .flatten()
        {
            if theta.iter().any(|t| !t.is_finite()) {
                continue;
            }
            any_branch = true;
            let raw = self.opw.joint_angles(&theta);
            match self.place_near(&raw, seed) {
                Ok(q) => {
                    let cost = self.move_time(&q, seed);
                    if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                        best = Some((cost, q));
                    }
                }
                Err((excess, err)) => {
                    if nearest_violation.as_ref().is_none_or(|(e, _)| excess < *e) {
                        nearest_violation = Some((excess, err));
                    }
                }
            }
        }
        let Some((_, q)) = best else {
            return Err(match nearest_violation {
                Some((_, err)) => err,
                None if any_branch => IkError::Unreachable {
                    reason: "no finite solution".into(),
                },
                None => IkError::Unreachable {
                    reason: format!(
                        "the wrist centre {:.4?} is beyond the arm's reach",
                        end.translation.vector.as_slice()
                    ),
                },
            });
        };
        self.refine(target, q)
    }

    /// Shifts revolute joints by whole turns to lie nearest `seed` inside their limits. On
    /// failure returns how far outside the limits the candidate is, and the error.
    fn place_near(
        &self,
        q: &JointVector,
        seed: &JointVector,
    ) -> Result<JointVector, (f64, IkError)> {
        let mut out = *q;
        for (i, joint) in self.model.joints.iter().enumerate() {
            let base = seed[i] + wrap_angle(q[i] - seed[i]);
            let mut chosen: Option<f64> = None;
            for turns in [0.0, -1.0, 1.0, -2.0, 2.0] {
                let v = base + turns * 2.0 * PI;
                if v >= joint.lower && v <= joint.upper {
                    chosen = Some(v);
                    break;
                }
            }
            match chosen {
                Some(v) => out[i] = v,
                None => {
                    let v = wrap_angle(q[i]);
                    let excess = (joint.lower - v).max(v - joint.upper).max(0.0);
                    return Err((
                        excess,
                        IkError::OutOfLimit {
                            joint: joint.name.clone(),
                            value: v,
                            min: joint.lower,
                            max: joint.upper,
                        },
                    ));
                }
            }
        }
        Ok(out)
    }

    /// Time to move from `from` to `to` with every joint at its velocity limit.
    fn move_time(&self, to: &JointVector, from: &JointVector) -> f64 {
        self.model
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| (to[i] - from[i]).abs() / j.max_velocity)
            .fold(0.0, f64::max)
    }

    /// Damped least squares on the URDF chain from the closed-form answer: polishes numerical
    /// error and absorbs small differences between the URDF and the OPW geometry (a calibrated
    /// URDF, say). Rejects answers that leave the joint limits.
    fn refine(&self, target: &Isometry3<f64>, mut q: JointVector) -> Result<JointVector, IkError> {
        let opt = &self.options;
        let mut err = pose_error(target, &self.fk(&q));
        for _ in 0..opt.max_iterations {
            let (dp, dr) = (err.fixed_rows::<3>(0).norm(), err.fixed_rows::<3>(3).norm());
            if dp <= opt.position_tolerance && dr <= opt.angle_tolerance {
                break;
            }
            let jac = self.model.jacobian(self.target, &q);
            let lambda = opt.damping;
            let jjt = jac * jac.transpose() + Matrix6::identity() * (lambda * lambda);
            let Some(chol) = jjt.cholesky() else {
                break;
            };
            q += jac.transpose() * chol.solve(&err);
            err = pose_error(target, &self.fk(&q));
        }
        let (dp, dr) = (err.fixed_rows::<3>(0).norm(), err.fixed_rows::<3>(3).norm());
        if dp > opt.position_tolerance * 10.0 || dr > opt.angle_tolerance * 10.0 {
            return Err(IkError::NotConverged {
                position_error: dp,
                angle_error: dr,
            });
        }
        for (i, joint) in self.model.joints.iter().enumerate() {
            if q[i] < joint.lower || q[i] > joint.upper {
                return Err(IkError::OutOfLimit {
                    joint: joint.name.clone(),
                    value: q[i],
                    min: joint.lower,
                    max: joint.upper,
                });
            }
        }
        Ok(q)
    }

    /// The transform from the URDF flange (after joint 6) to the OPW end frame.
    pub fn flange_to_end(&self) -> Isometry3<f64> {
        self.flange_to_end
    }
}

#[cfg(test)]
mod tests;
