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
use crate::params::{self, ParamFile, ParamsError};
use crate::render::RenderParams;
use crate::robot::SimRobotParams;
use crate::trajectory::TrajectoryParams;

/// `sim_joint_state`: the simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct SimJointStateConfig {
    #[serde(flatten)]
    pub cell: CellParams,
    #[serde(flatten)]
    pub robot: SimRobotParams,
}

/// `sim_camera`: renders the layout from the camera pose at each exposure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimCameraConfig {
    #[serde(flatten)]
    pub cell: CellParams,
    /// Layout of the sheets, relative to the package share directory unless absolute.
    pub layout: String,
    /// Time between image fields [s].
    pub period: f64,
    /// Time from the exposure to the image being published (readout and transfer) [s].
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EdgeExtractorConfig {
    #[serde(flatten)]
    pub cell: CellParams,
    /// Height of the work plane in the base frame [m].
    pub plane_z: f64,
    /// Joint states kept to interpolate the pose at an exposure [s].
    pub joint_history: f64,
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct ImpedanceTrajectoryConfig {
    #[serde(flatten)]
    pub cell: CellParams,
    /// method, E, D, M, s_r, n_i, n_d, cycle_time, max_acceleration, ...
    #[serde(flatten)]
    pub trajectory: TrajectoryParams,
    /// How the points of an observation become the sensed path.
    pub prediction: PredictionParams,
}

/// `joint_feedforward`: eq. (1), one command per cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct JointFeedforwardConfig {
    #[serde(flatten)]
    pub cell: CellParams,
    /// n_d and gains.<joint>.
    #[serde(flatten)]
    pub gains: FeedforwardGains,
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
