//! The whole cell in one deterministic process, in simulated time: the reference motion, the
//! simulated camera at its field rate (rendered from the true camera pose at each exposure,
//! stamped with the exposure time, delivered after its latency), edge extraction with the
//! camera pose from the measured joint states at the exposure, the sensed path, the impedance
//! filter every cycle, IK, the learned feedforward and the simulated robot. The very cores the
//! nodes run, composed without DDS; a [`SimObserver`] sees every message the nodes would
//! publish (the `simulate` command records them into a bag).

use nalgebra::{Isometry3, Vector3};

use crate::camera::{camera_pose_at, CameraError, CameraModel};
use crate::cell::{CellConfig, CellError};
use crate::config::{
    EdgeExtractorConfig, ImpedanceTrajectoryConfig, JointFeedforwardConfig, SimCameraConfig,
    SimJointStateConfig,
};
use crate::edge::{EdgeError, EdgeExtractor, EdgePoint};
use crate::feedforward::FeedforwardError;
use crate::image::ImageView;
use crate::joint_history::{JointHistoryError, JointStateHistory};
use crate::kinematics::{JointVector, N_JOINTS};
use crate::layout::Layout;
use crate::metrics::{self, CycleSample, Metrics, MetricsOptions};
use crate::nodes::impedance_trajectory::TrajectoryNode;
use crate::nodes::joint_feedforward::{CommandCounters, CommandError, CommandStage};
use crate::render::{RenderError, Renderer};
use crate::robot::{RobotError, SimulatedRobot};
use crate::trajectory::{Mode, TrajectoryCounters, TrajectoryError};

/// Why a simulation could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Cell(#[from] CellError),
    #[error(transparent)]
    Kinematics(#[from] crate::kinematics::KinematicsError),
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Edge(#[from] EdgeError),
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    #[error(transparent)]
    Feedforward(#[from] FeedforwardError),
    #[error(transparent)]
    Command(#[from] CommandError),
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error(transparent)]
    History(#[from] JointHistoryError),
    #[error("{0}")]
    Setup(String),
}

/// Everything a run is built from: the five nodes' parameters, the layout and the run length.
#[derive(Debug, Clone)]
pub struct SimulationSetup {
    pub robot: SimJointStateConfig,
    pub camera: SimCameraConfig,
    pub extractor: EdgeExtractorConfig,
    pub trajectory: ImpedanceTrajectoryConfig,
    pub feedforward: JointFeedforwardConfig,
    pub layout: Layout,
    /// Passes of the reference motion.
    pub passes: usize,
    /// Time edge extraction and messaging take after an image is available [s].
    pub processing_latency: f64,
}

impl SimulationSetup {
    /// The five nodes' parameters as the nodes load them (the package's files in `share`, then
    /// `extra` files, then `more` parsed files such as command-line overrides) and the layout
    /// of `sim_camera`.
    pub fn load(
        share: &std::path::Path,
        extra: &[std::path::PathBuf],
        more: &[crate::params::ParamFile],
        passes: usize,
        processing_latency: f64,
    ) -> Result<Self, SimError> {
        use crate::config::{load_with, resolve};
        let param = |e: crate::params::ParamsError| SimError::Setup(e.to_string());
        let camera: SimCameraConfig = load_with(share, "sim_camera", extra, more).map_err(param)?;
        let layout = Layout::load(resolve(share, &camera.layout))
            .map_err(|e| SimError::Setup(e.to_string()))?;
        Ok(SimulationSetup {
            robot: load_with(share, "sim_joint_state", extra, more).map_err(param)?,
            extractor: load_with(share, "edge_extractor", extra, more).map_err(param)?,
            trajectory: load_with(share, "impedance_trajectory", extra, more).map_err(param)?,
            feedforward: load_with(share, "joint_feedforward", extra, more).map_err(param)?,
            camera,
            layout,
            passes,
            processing_latency,
        })
    }
}

/// Everything the nodes would publish, as it happens in simulated time. All methods default to
/// doing nothing.
#[allow(unused_variables)]
pub trait SimObserver {
    /// `/joint_states` of `sim_joint_state` at a cycle.
    fn joint_state(&mut self, t: f64, position: &JointVector, velocity: &JointVector) {}
    /// `/camera/image_raw` and `/camera/camera_info`: exposure time and publish time.
    fn image(&mut self, exposure: f64, published: f64, width: u32, height: u32, mono8: &[u8]) {}
    /// `/edge_servo/edge`: the observation of one image (points empty when not valid).
    fn edge(
        &mut self,
        exposure: f64,
        published: f64,
        camera_pose: &Isometry3<f64>,
        points: &[EdgePoint],
        error: Option<&str>,
    ) {
    }
    /// `/edge_servo/desired_trajectory`, `/edge_servo/sensed_path`, `/edge_servo/desired_path`.
    fn trajectory(
        &mut self,
        t: f64,
        joints: &[JointVector],
        sensed: &[(Vector3<f64>, bool)],
        desired: &[Vector3<f64>],
    ) {
    }
    /// `/forward_position_controller/commands`.
    fn command(&mut self, t: f64, q: &JointVector) {}
    /// How far the run is, 0 to 1.
    fn progress(&mut self, fraction: f64) {}
}

/// An observer that ignores everything.
pub struct NoObserver;
impl SimObserver for NoObserver {}

/// What a run measured.
#[derive(Debug, Clone)]
pub struct SimulationResult {
    pub trace: Vec<CycleSample>,
    pub metrics: Metrics,
    pub counters: TrajectoryCounters,
    pub images: u64,
    /// Images whose extraction failed, with the first reason.
    pub failed_images: u64,
    pub first_failure: Option<String>,
    /// Joint limits the simulated robot had to enforce (integration steps, per joint).
    pub robot_accel_saturation: [u64; N_JOINTS],
    /// What the command stage did.
    pub command: CommandCounters,
}

/// A short name for a layout: its file name without the extension.
pub fn layout_label(layout: &Layout) -> String {
    std::path::Path::new(layout.name())
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| layout.name().to_string())
}

/// An image waiting to be used.
struct Pending {
    exposure: f64,
    ready: f64,
    points: Vec<EdgePoint>,
}

/// Runs the closed loop for `setup.passes` passes of the reference motion.
pub fn run(
    setup: &SimulationSetup,
    share: &std::path::Path,
    observer: &mut dyn SimObserver,
) -> Result<SimulationResult, SimError> {
    let cell = CellConfig::from_params(&setup.trajectory.cell, share)?;
    let t0 = setup.trajectory.trajectory.filter.cycle_time;
    if (setup.robot.robot.cycle_time - t0).abs() > 1e-12 {
        return Err(SimError::Setup(format!(
            "sim_joint_state cycle_time {} s differs from impedance_trajectory cycle_time {} s",
            setup.robot.robot.cycle_time, t0
        )));
    }
    if !(setup.camera.period.is_finite() && setup.camera.period >= t0) {
        return Err(SimError::Setup(format!(
            "sim_camera period {} s must be at least the cycle time {t0} s",
            setup.camera.period
        )));
    }
    let names = cell.model.joint_names();
    let camera_frame = cell.model.frame(&cell.params.camera_frame)?;
    let camera = CameraModel::new(setup.camera.camera.clone())?;
    let mut renderer = Renderer::new(camera.clone(), setup.camera.render.clone())?;
    let mut extractor = EdgeExtractor::new(setup.extractor.edge.clone())?;
    let mut node = TrajectoryNode::new(
        &setup.trajectory.trajectory,
        &setup.trajectory.prediction,
        &setup.trajectory.supervision,
        &cell,
        setup.camera.period,
    )?;
    let mut stage = CommandStage::new(
        &setup.feedforward.command,
        &setup.feedforward.gains,
        &names,
        &cell.limits.max_acceleration,
    )?;
    let mut robot = SimulatedRobot::new(&setup.robot.robot, cell.limits.clone(), cell.start)?;

    let history_len = ((setup.extractor.joint_history / t0).ceil() as usize).max(4);
    let mut measured = JointStateHistory::new(history_len, t0)?;
    let mut truth = JointStateHistory::new(history_len, 0.0)?;
    let (w, h) = (camera.width(), camera.height());
    let mut image = vec![0u8; (w * h) as usize];
    let mut pending: Vec<Pending> = Vec::new();
    let mut times = Vec::new();
    let mut last_out: Option<crate::trajectory::CycleOutput> = None;

    let start_delay = setup.trajectory.trajectory.start_delay;
    let duration = start_delay + setup.passes as f64 * cell.reference.pass_duration();
    let cycles = (duration / t0).ceil() as u64 + 1;
    let mut trace = Vec::with_capacity(cycles as usize);
    let mut next_exposure = 0u64;
    let (mut images, mut failed, mut first_failure) = (0u64, 0u64, None);
    let mut state = robot.measure();
    let mut last_command = cell.start;

    for k in 0..cycles {
        let t = k as f64 * t0;
        let q_true = robot.true_position();
        measured.push(t, state.position.into())?;
        truth.push(t, q_true.into())?;
        observer.joint_state(t, &state.position, &state.velocity);

        // Camera fields exposed since the last cycle: rendered from the true pose, extracted
        // with the pose from the measured joint states, available after the latencies.
        loop {
            let exposure = next_exposure as f64 * setup.camera.period;
            if exposure > t + 1e-12 {
                break;
            }
            let true_pose = camera_pose_at(&cell.model, camera_frame, &truth, exposure)?;
            renderer.render(&setup.layout, &true_pose, next_exposure, &mut image)?;
            let published = exposure + setup.camera.latency;
            observer.image(exposure, published, w, h, &image);
            images += 1;
            let pose = camera_pose_at(&cell.model, camera_frame, &measured, exposure)?;
            let view = ImageView::mono8(w, h, &image);
            let ready = published.max(t) + setup.processing_latency;
            match extractor.extract(&view, &camera, &pose, setup.extractor.plane_z) {
                Ok(points) => {
                    observer.edge(exposure, ready, &pose, points, None);
                    pending.push(Pending {
                        exposure,
                        ready,
                        points: points.to_vec(),
                    });
                }
                Err(e) => {
                    failed += 1;
                    let reason = e.to_string();
                    observer.edge(exposure, ready, &pose, &[], Some(&reason));
                    first_failure.get_or_insert(reason);
                }
            }
            next_exposure += 1;
        }
        // The newest observation that is ready by now.
        if let Some(i) = pending.iter().rposition(|p| p.ready <= t + 1e-12) {
            let obs = pending.swap_remove(i);
            pending.retain(|p| p.ready > t + 1e-12);
            node.on_observation(obs.exposure, Ok(obs.points));
        }

        let fresh = node.on_joint_state(t, &state.position);
        if let Some(out) = &fresh {
            if !out.joints.is_empty() {
                times.resize(out.joints.len(), 0.0);
                for (i, time) in times.iter_mut().enumerate() {
                    *time = i as f64 * t0;
                }
                stage.on_trajectory(t, &times, &out.joints)?;
            }
            observer.trajectory(t, &out.joints, &out.sensed, &out.positions);
            last_out = Some(out.clone());
        }
        let command = stage
            .answer(t, &state.position)
            .map_or(last_command, |a| a.command);
        last_command = command;
        observer.command(t, &command);
        let Some(out) = &last_out else {
            state = robot.step(&command);
            continue;
        };

        let actual = cell.ik.fk(&q_true).translation.vector;
        let desired = out.positions.first().copied().unwrap_or(actual);
        let edge = setup.layout.edge();
        trace.push(CycleSample {
            t,
            moving: out.tau >= 0.0 && out.mode != Mode::Stopped,
            reference: out.reference.into(),
            desired: desired.into(),
            actual: actual.into(),
            edge_at_desired: edge.x_at(desired.y),
            edge_at_actual: edge.x_at(actual.y),
            edge_at_reference: edge.x_at(out.reference.y),
            command,
            limited: out.limited.iter().any(|l| *l),
        });
        state = robot.step(&command);
        if k % 64 == 0 {
            observer.progress(k as f64 / cycles as f64);
        }
    }
    observer.progress(1.0);

    let filter = &setup.trajectory.trajectory.filter;
    let options = MetricsOptions {
        cycle_time: t0,
        ..Default::default()
    };
    let metrics = metrics::compute(
        &trace,
        &options,
        (
            filter.method.as_str(),
            filter.d[0],
            filter.m[0],
            &layout_label(&setup.layout),
        ),
    );
    Ok(SimulationResult {
        trace,
        metrics,
        counters: *node.trajectory_counters(),
        images,
        failed_images: failed,
        first_failure,
        robot_accel_saturation: robot.counters().acceleration,
        command: *stage.counters(),
    })
}
