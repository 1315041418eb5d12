//! The parameters of the five nodes, one struct each, as they appear in the ROS parameter files
//! of `params/` and through the parameter services. `edge_servo simulate` reads the very same
//! files, so the one-process simulation and the cell of separate nodes run with the same values.
//!
//! Each struct has the shared cell parameters (URDF, frames, limits, reference motion) where the
//! node needs them, its own parameters, `Default` values that match the shipped files, and a
//! `validate()` that names the parameter and its allowed range.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::camera::CameraIntrinsics;
use crate::cell::{self, CellParams};
use crate::edge::{EdgeParams, PredictionParams};
use crate::feedforward::FeedforwardGains;
use crate::nodes::impedance_trajectory::SupervisionParams;
use crate::nodes::joint_feedforward::CommandParams;
use crate::params::{self, ParamFile, ParamsError};
use crate::render::RenderParams;
use crate::robot::SimRobotParams;
use crate::trajectory::TrajectoryParams;

/// `sim_joint_state`: the simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(default)]
pub struct SimJointStateConfig {
    /// Shared cell parameters: URDF, frames, joint limits, reference motion, start seed.
    #[serde(flatten)]
    pub cell: CellParams,
    /// Dynamics of the simulated robot: cycle_time, substeps, dead_time, natural_frequency,
    /// damping_ratio, encoder_noise, seed.
    #[serde(flatten)]
    pub robot: SimRobotParams,
    /// Be the cell's clock: publish `/clock` every cycle in the simulated world's time (from
    /// the wall time at start) and stamp the joint states with it, and when this process is
    /// descheduled let the world pause instead of running the missed cycles at once, as Gazebo
    /// and ros2_control's mock hardware do. The other nodes then run with `use_sim_time`.
    pub publish_clock: bool,
}

/// `sim_camera`: renders the layout from the camera pose at each exposure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct SimCameraConfig {
    /// Shared cell parameters: URDF, frames, joint limits, reference motion, start seed.
    #[serde(flatten)]
    pub cell: CellParams,
    /// Layout of the sheets, relative to the package share directory unless absolute.
    pub layout: String,
    /// Time between image fields [s].
    #[schemars(range(min = 0.001, max = 1.0))]
    pub period: f64,
    /// Time from the exposure to the image being published (readout and transfer) [s].
    #[schemars(range(min = 0.0, max = 1.0))]
    pub latency: f64,
    /// Calibration, published as sensor_msgs/CameraInfo.
    pub camera: CameraIntrinsics,
    /// Grey levels, noise, blur, exposure jitter.
    pub render: RenderParams,
}

impl Default for SimCameraConfig {
    fn default() -> Self {
        SimCameraConfig {
            cell: CellParams::default(),
            layout: "params/layouts/figure1.yaml".into(),
            period: 0.020,
            latency: 0.004,
            camera: CameraIntrinsics::default(),
            render: RenderParams::realistic(11),
        }
    }
}

/// `edge_extractor`: finds the edge in each image and puts it on the work plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct EdgeExtractorConfig {
    /// Shared cell parameters: URDF, frames, joint limits, reference motion, start seed.
    #[serde(flatten)]
    pub cell: CellParams,
    /// Height of the work plane in the base frame [m].
    pub plane_z: f64,
    /// Joint states kept to interpolate the pose at an exposure [s].
    #[schemars(range(min = 0.05, max = 10.0))]
    pub joint_history: f64,
    /// How the edge is found in each image (`edge.min_contrast`, `edge.confirm`, ...).
    pub edge: EdgeParams,
}

impl Default for EdgeExtractorConfig {
    fn default() -> Self {
        EdgeExtractorConfig {
            cell: CellParams::default(),
            plane_z: 0.0,
            joint_history: 0.5,
            edge: EdgeParams::default(),
        }
    }
}

/// `impedance_trajectory`: the desired trajectory from the newest edge observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(default)]
pub struct ImpedanceTrajectoryConfig {
    /// Shared cell parameters: URDF, frames, joint limits, reference motion, start seed.
    #[serde(flatten)]
    pub cell: CellParams,
    /// method, E, D, M, s_r, n_i, n_d, cycle_time, max_acceleration, ...
    #[serde(flatten)]
    pub trajectory: TrajectoryParams,
    /// How the points of an observation become the sensed path.
    pub prediction: PredictionParams,
    /// divergence_threshold, rest_velocity, rest_cycles: when the robot no longer follows.
    #[serde(flatten)]
    pub supervision: SupervisionParams,
}

/// `joint_feedforward`'s `output` parameter: which ros2_control controller takes the commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CommandOutput {
    /// `forward_command`: std_msgs/Float64MultiArray on /forward_position_controller/commands
    /// (a forward_command_controller), one per cycle.
    ForwardCommand,
    /// `joint_trajectory`: the compensated trajectory (the cycle's command, then eq. (1) over
    /// the preview) on /joint_trajectory_controller/joint_trajectory (a
    /// joint_trajectory_controller).
    JointTrajectory,
}

/// `joint_feedforward`: eq. (1), one command per cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct JointFeedforwardConfig {
    /// Shared cell parameters: URDF, frames, joint limits, reference motion, start seed.
    #[serde(flatten)]
    pub cell: CellParams,
    /// n_d and gains.<joint>.
    #[serde(flatten)]
    pub gains: FeedforwardGains,
    /// Where the commands go.
    pub output: CommandOutput,
    /// cycle_time, command_deadline, stop_acceleration_fraction, rejoin_tolerance,
    /// max_missed_cycles: the command stage.
    #[serde(flatten)]
    pub command: CommandParams,
    /// With no joint state for this long the node reports that it stopped commanding [s].
    pub joint_state_timeout: f64,
}

impl Default for JointFeedforwardConfig {
    fn default() -> Self {
        JointFeedforwardConfig {
            cell: CellParams::default(),
            gains: FeedforwardGains::default(),
            output: CommandOutput::ForwardCommand,
            command: CommandParams::default(),
            joint_state_timeout: 0.1,
        }
    }
}

/// Where a node's parameter files are: the shared ones, the node's own, then the user's.
pub fn node_param_files(share: &Path, node: &str, extra: &[PathBuf]) -> Vec<PathBuf> {
    let mut files = cell::default_param_files(share);
    let own = share.join("params").join(format!("{node}.yaml"));
    if own.is_file() {
        files.push(own);
    }
    files.extend(extra.iter().cloned());
    files
}

/// Loads a node's parameters from its files in `share`, then `extra` files, then the parsed
/// `more` files (for example [`wildcard_file`] of command-line overrides).
pub fn load_with<T>(
    share: &Path,
    node: &str,
    extra: &[PathBuf],
    more: &[ParamFile],
) -> Result<T, ParamsError>
where
    T: serde::de::DeserializeOwned + Serialize + Default,
{
    let mut files = node_param_files(share, node, extra)
        .iter()
        .map(ParamFile::load)
        .collect::<Result<Vec<_>, _>>()?;
    files.extend(more.iter().cloned());
    params::node_params(&files, &format!("/{node}"), &[])
}

/// Overrides `name:=value` as a parameter file for every node (`/**`): each node takes the
/// names it has. The text of the file and the parsed file.
pub fn wildcard_file(
    overrides: &[(String, serde_yaml_ng::Value)],
) -> Result<(String, ParamFile), ParamsError> {
    let mut values = serde_yaml_ng::Mapping::new();
    for (name, value) in overrides {
        let mut node = &mut values;
        let mut keys = name.split('.').peekable();
        while let Some(key) = keys.next() {
            let k = serde_yaml_ng::Value::String(key.into());
            if keys.peek().is_none() {
                node.insert(k, value.clone());
                break;
            }
            let entry = node
                .entry(k)
                .or_insert_with(|| serde_yaml_ng::Value::Mapping(Default::default()));
            if !entry.is_mapping() {
                *entry = serde_yaml_ng::Value::Mapping(Default::default());
            }
            node = entry.as_mapping_mut().expect("made a mapping");
        }
    }
    let mut section = serde_yaml_ng::Mapping::new();
    section.insert(
        "ros__parameters".into(),
        serde_yaml_ng::Value::Mapping(values),
    );
    let mut root = serde_yaml_ng::Mapping::new();
    root.insert("/**".into(), serde_yaml_ng::Value::Mapping(section));
    let text = serde_yaml_ng::to_string(&root).map_err(|e| ParamsError::Override {
        text: "-p".into(),
        reason: e.to_string(),
    })?;
    let file = ParamFile::parse(&text, "<command-line -p>")?;
    Ok((text, file))
}

/// The node that has parameter `name`, if any of the five does.
pub fn node_with_parameter(name: &str) -> Option<&'static str> {
    let trees: [(&str, serde_yaml_ng::Value); 5] = [
        (
            "sim_joint_state",
            serde_yaml_ng::to_value(SimJointStateConfig::default()).ok()?,
        ),
        (
            "sim_camera",
            serde_yaml_ng::to_value(SimCameraConfig::default()).ok()?,
        ),
        (
            "edge_extractor",
            serde_yaml_ng::to_value(EdgeExtractorConfig::default()).ok()?,
        ),
        (
            "impedance_trajectory",
            serde_yaml_ng::to_value(ImpedanceTrajectoryConfig::default()).ok()?,
        ),
        (
            "joint_feedforward",
            serde_yaml_ng::to_value(JointFeedforwardConfig::default()).ok()?,
        ),
    ];
    trees.into_iter().find_map(|(node, tree)| {
        // Maps keyed by joint name hold any key below them.
        let mut cur = &tree;
        for key in name.split('.') {
            match cur.as_mapping() {
                Some(m) if m.is_empty() => return Some(node),
                Some(m) => cur = m.get(serde_yaml_ng::Value::String(key.into()))?,
                None => return None,
            }
        }
        Some(node)
    })
}

/// Loads a node's parameters from its files in `share` plus `extra` files and overrides.
pub fn load<T>(
    share: &Path,
    node: &str,
    extra: &[PathBuf],
    overrides: &[(String, serde_yaml_ng::Value)],
) -> Result<T, ParamsError>
where
    T: serde::de::DeserializeOwned + Serialize + Default,
{
    let files = node_param_files(share, node, extra)
        .iter()
        .map(ParamFile::load)
        .collect::<Result<Vec<_>, _>>()?;
    params::node_params(&files, &format!("/{node}"), overrides)
}

/// Resolves a file parameter against the share directory.
pub fn resolve(share: &Path, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        share.join(p)
    }
}

/// What every node's parameter struct offers the node runtime (`crate::ros::node`).
pub trait NodeConfig:
    Serialize
    + serde::de::DeserializeOwned
    + schemars::JsonSchema
    + Default
    + Clone
    + Send
    + Sync
    + 'static
{
    /// Checks every value against its range, in the node's context (files resolve against the
    /// share directory). The error names the parameter and what is allowed.
    fn validate(&self, share: &Path) -> Result<(), String>;

    /// Whether the parameter `name` (dotted) may change while the node runs. Others are
    /// refused with a reason: they take effect only at start-up.
    fn live(_name: &str) -> bool {
        false
    }
}

fn cell_ok(cell: &CellParams, share: &Path) -> Result<(), String> {
    crate::cell::CellConfig::from_params(cell, share)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

impl NodeConfig for SimJointStateConfig {
    fn validate(&self, share: &Path) -> Result<(), String> {
        cell_ok(&self.cell, share)?;
        self.robot.validate().map_err(|e| e.to_string())
    }
}

impl NodeConfig for SimCameraConfig {
    fn validate(&self, share: &Path) -> Result<(), String> {
        cell_ok(&self.cell, share)?;
        if !(self.period.is_finite() && (0.001..=1.0).contains(&self.period)) {
            return Err(format!("period = {} s must be in [0.001, 1]", self.period));
        }
        if !(self.latency.is_finite() && (0.0..=1.0).contains(&self.latency)) {
            return Err(format!("latency = {} s must be in [0, 1]", self.latency));
        }
        let camera =
            crate::camera::CameraModel::new(self.camera.clone()).map_err(|e| e.to_string())?;
        crate::render::Renderer::new(camera, self.render.clone()).map_err(|e| e.to_string())?;
        crate::layout::Layout::load(resolve(share, &self.layout))
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

impl NodeConfig for EdgeExtractorConfig {
    fn validate(&self, share: &Path) -> Result<(), String> {
        cell_ok(&self.cell, share)?;
        if !self.plane_z.is_finite() {
            return Err(format!(
                "plane_z = {} must be a finite height [m]",
                self.plane_z
            ));
        }
        if !(self.joint_history.is_finite() && (0.05..=10.0).contains(&self.joint_history)) {
            return Err(format!(
                "joint_history = {} s must be in [0.05, 10]",
                self.joint_history
            ));
        }
        self.edge.validate().map_err(|e| e.to_string())
    }

    fn live(name: &str) -> bool {
        name.starts_with("edge.") || name == "plane_z"
    }
}

impl NodeConfig for ImpedanceTrajectoryConfig {
    fn validate(&self, share: &Path) -> Result<(), String> {
        cell_ok(&self.cell, share)?;
        self.trajectory.validate().map_err(|e| e.to_string())?;
        self.supervision.validate().map_err(|e| e.to_string())?;
        self.prediction.validate().map_err(|e| e.to_string())
    }

    fn live(name: &str) -> bool {
        matches!(
            name,
            "method"
                | "E"
                | "D"
                | "M"
                | "s_r"
                | "max_acceleration"
                | "joint_acceleration_fraction"
                | "stop_deceleration"
                | "resume_on_edge"
                | "divergence_threshold"
                | "rest_velocity"
                | "rest_cycles"
        ) || name.starts_with("prediction.")
    }
}

impl NodeConfig for JointFeedforwardConfig {
    fn validate(&self, share: &Path) -> Result<(), String> {
        let cell =
            crate::cell::CellConfig::from_params(&self.cell, share).map_err(|e| e.to_string())?;
        self.command.validate().map_err(|e| e.to_string())?;
        if !(self.joint_state_timeout.is_finite()
            && self.joint_state_timeout >= self.command.cycle_time
            && self.joint_state_timeout <= 10.0)
        {
            return Err(format!(
                "joint_state_timeout = {} s must be in [cycle_time, 10]",
                self.joint_state_timeout
            ));
        }
        self.gains
            .validate(&cell.model.joint_names())
            .map_err(|e| e.to_string())
    }

    fn live(name: &str) -> bool {
        name.starts_with("gains.")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_output_is_one_of_two_controllers_and_a_wrong_one_is_named() {
        let share = cell::source_share_dir();
        let c: JointFeedforwardConfig = load(&share, "joint_feedforward", &[], &[]).unwrap();
        assert_eq!(c.output, CommandOutput::ForwardCommand);
        let with = |value: &str| {
            let value = serde_yaml_ng::Value::String(value.into());
            let (_, file) = wildcard_file(&[("output".to_string(), value)]).unwrap();
            load_with::<JointFeedforwardConfig>(&share, "joint_feedforward", &[], &[file])
        };
        let c = with("joint_trajectory").unwrap();
        assert_eq!(c.output, CommandOutput::JointTrajectory);
        let e = with("trajectory").unwrap_err().to_string();
        assert!(
            e.contains("`trajectory`") && e.contains("forward_command"),
            "{e}"
        );
    }
}
