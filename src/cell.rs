//! The cell's shared configuration: the robot model from the URDF, its joint limits, inverse
//! kinematics for the tool centre point, and the reference motion. Every node and the `edge_servo`
//! tool build it from the same parameters (`/**` sections of `params/cell.yaml` and
//! `params/kr6r900sixx_limits.yaml`), and find the package's files in the source tree or in a
//! colcon install.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::kinematics::{
    ArmModel, IkError, IkSolver, JointLimitParams, JointLimits, JointVector, KinematicsError,
    OpwParameters,
};
use crate::params::{self, ParamsError};
use crate::reference::{ReferenceError, ReferenceMotion, ReferenceParams};

/// Errors while assembling the cell.
#[derive(Debug, thiserror::Error)]
pub enum CellError {
    /// The parameter files cannot be read or do not give valid cell parameters.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// The URDF is invalid, a configured frame is not on the chain, the joint limits do not
    /// match the chain, or the OPW parameters do not match the URDF.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// The reference motion parameters are invalid.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// Inverse kinematics finds no joint angles for the start pose of the reference motion.
    #[error("the start of the reference motion is not reachable: {0}")]
    Start(IkError),
}

/// Parameters every node shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CellParams {
    /// URDF of the robot, relative to the package share directory unless absolute.
    pub urdf_file: String,
    /// URDF XML; when not empty it is used instead of `urdf_file` (the ROS `robot_description`).
    pub robot_description: String,
    /// Base frame of the chain.
    pub base_frame: String,
    /// The tool centre point: the frame that follows the edge.
    pub tool_frame: String,
    /// The camera's optical frame (z forward, x right, y down).
    pub camera_frame: String,
    /// Acceleration limits keyed by joint name.
    pub joint_limits: BTreeMap<String, JointLimitParams>,
    /// The originally programmed motion.
    pub reference: ReferenceParams,
    /// A joint vector near the wanted start configuration (elbow up, wrist below the forearm);
    /// the start is the IK solution nearest to it.
    pub start_seed: [f64; 6],
}

impl Default for CellParams {
    fn default() -> Self {
        CellParams {
            urdf_file: "urdf/kr6r900sixx.urdf".into(),
            robot_description: String::new(),
            base_frame: "base_link".into(),
            tool_frame: "tcp".into(),
            camera_frame: "camera_optical_frame".into(),
            joint_limits: BTreeMap::new(),
            reference: ReferenceParams::default(),
            start_seed: [-0.5, -1.2, 1.6, 0.0, 1.2, 0.5],
        }
    }
}

/// The assembled cell.
#[derive(Debug, Clone)]
pub struct CellConfig {
    /// The parameters the cell was built from.
    pub params: CellParams,
    /// The chain from `base_frame` to `tool0`, read from the URDF.
    pub model: ArmModel,
    /// Inverse kinematics placing `tool_frame`.
    pub ik: IkSolver,
    /// Position and velocity limits from the URDF, acceleration limits from `joint_limits`.
    pub limits: JointLimits,
    /// The originally programmed motion of the tool centre point.
    pub reference: ReferenceMotion,
    /// Joint angles at the start of the reference motion.
    pub start: JointVector,
}

/// The package's share directory in the source tree (where `Cargo.toml` is).
pub fn source_share_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Where the package's files are: `$EDGE_SERVO_SHARE`, else the colcon install layout around the
/// running binary (`<prefix>/lib/edge_servo/<bin>` next to `<prefix>/share/edge_servo`), else the
/// `edge_servo` entry of `$AMENT_PREFIX_PATH`, else the source tree this binary was built from.
pub fn find_share_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("EDGE_SERVO_SHARE") {
        return PathBuf::from(dir);
    }
    let has_files = |d: &Path| d.join("params").join("cell.yaml").is_file();
    if let Ok(exe) = std::env::current_exe() {
        if let Some(prefix) = exe.parent().and_then(Path::parent).and_then(Path::parent) {
            let share = prefix.join("share").join("edge_servo");
            if has_files(&share) {
                return share;
            }
        }
    }
    if let Some(paths) = std::env::var_os("AMENT_PREFIX_PATH") {
        for prefix in std::env::split_paths(&paths) {
            let share = prefix.join("share").join("edge_servo");
            if has_files(&share) {
                return share;
            }
        }
    }
    source_share_dir()
}

/// The parameter files every node reads before its own, in the share directory.
pub fn default_param_files(share: &Path) -> Vec<PathBuf> {
    vec![
        share.join("params").join("kr6r900sixx_limits.yaml"),
        share.join("params").join("cell.yaml"),
    ]
}

impl CellConfig {
    /// Builds the cell from its parameters; relative files resolve against `share`.
    pub fn from_params(params: &CellParams, share: &Path) -> Result<Self, CellError> {
        let model = if params.robot_description.trim().is_empty() {
            let path = Path::new(&params.urdf_file);
            let path = if path.is_absolute() {
                path.to_path_buf()
            } else {
                share.join(path)
            };
            ArmModel::from_urdf_file(&path, &params.base_frame, "tool0")?
        } else {
            ArmModel::from_urdf_str(
                &params.robot_description,
                "robot_description",
                &params.base_frame,
                "tool0",
            )?
        };
        for frame in [&params.tool_frame, &params.camera_frame] {
            model.frame(frame)?;
        }
        let limits = model.limits(&params.joint_limits)?;
        let ik = IkSolver::new(
            model.clone(),
            OpwParameters::kr6r900sixx(),
            &params.tool_frame,
        )?;
        let reference = ReferenceMotion::new(&params.reference)?;
        let seed = JointVector::from_row_slice(&params.start_seed);
        let start = ik
            .solve_nearest(&reference.pose(0.0), &seed)
            .map_err(CellError::Start)?;
        Ok(CellConfig {
            params: params.clone(),
            model,
            ik,
            limits,
            reference,
            start,
        })
    }

    /// Builds the cell from the default parameter files in `share` (no overrides).
    pub fn from_share_dir(share: impl AsRef<Path>) -> Result<Self, CellError> {
        let share = share.as_ref();
        let params: CellParams =
            params::load_node_params(&default_param_files(share), "/edge_servo", &[])?;
        Self::from_params(&params, share)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_cell_starts_elbow_up_with_the_tool_down() {
        let cell = CellConfig::from_share_dir(source_share_dir()).unwrap();
        let q = cell.start;
        // Upper arm raised, forearm bent down: elbow up.
        assert!(q[1] < 0.0 && q[2] > 0.5, "not elbow up: {q:?}");
        assert!(q[4] > 0.3, "wrist not below the forearm: {q:?}");
        let tcp = cell.ik.fk(&q);
        let down = tcp.rotation * nalgebra::Vector3::z();
        assert!(down.z < -0.999999);
        assert_eq!(cell.limits.max_acceleration[1], 6.889);
    }

    #[test]
    fn missing_acceleration_limits_are_named() {
        let mut p = CellParams::default();
        p.joint_limits.insert(
            "joint_a1".into(),
            JointLimitParams {
                max_acceleration: 1.0,
            },
        );
        let e = CellConfig::from_params(&p, &source_share_dir())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("joint_a2") && e.contains("max_acceleration"),
            "{e}"
        );
    }
}
