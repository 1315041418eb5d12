//! The whole cell in one deterministic process, in simulated time: the reference motion, the
//! simulated camera at its field rate (rendered from the true camera pose at each exposure,
//! stamped with the exposure time, delivered after its latency), and the state machines of the
//! nodes (`crate::nodes`: edge extraction with the camera pose from the measured joint states,
//! the trajectory node, the command stage, and the simulated robot's cycles of
//! `sim_joint_state`), the very code the node binaries run. The camera alone is the sim's own:
//! it renders from the true pose, which only the simulation knows (`sim_camera` has the
//! measured joint states). The messages between them are events in time order (a priority queue on an
//! integer nanosecond clock), delivered at once, or through the faults of
//! [`SimulationSetup::faults`]: a node that stalls queues what arrives up to its topic's DDS
//! history depth and handles it when it continues; a lost message never arrives; a late one
//! arrives later; the robot stalling pauses its world. A [`SimObserver`] sees every message the
//! nodes publish (the `simulate` command records them into a bag).

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

use nalgebra::{Isometry3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::{camera_pose_at, CameraError, CameraModel};
use crate::cell::{CellConfig, CellError};
use crate::config::{
    EdgeExtractorConfig, ImpedanceTrajectoryConfig, JointFeedforwardConfig, SimCameraConfig,
    SimJointStateConfig,
};
use crate::edge::{EdgeError, EdgePoint};
use crate::faults::{FaultPlan, Topic};
use crate::feedforward::FeedforwardError;
use crate::image::OwnedImage;
use crate::joint_history::{JointHistoryError, JointStateHistory};
use crate::kinematics::{FrameId, JointVector, N_JOINTS};
use crate::layout::Layout;
use crate::metrics::{self, CycleSample, Metrics, MetricsOptions};
use crate::nodes::edge_extractor::{ExtractorError, ExtractorNode, Observation};
use crate::nodes::impedance_trajectory::{TrajectoryNode, TrajectoryNodeCounters};
use crate::nodes::joint_feedforward::{CommandCounters, CommandError, CommandStage};
use crate::nodes::sim_joint_state::SimJointState;
use crate::render::{RenderError, Renderer};
use crate::robot::RobotError;
use crate::trajectory::{Mode, TrajectoryCounters, TrajectoryError};

/// Why a simulation could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The cell could not be assembled from its parameters.
    #[error(transparent)]
    Cell(#[from] CellError),
    /// A frame look-up in the arm model failed, e.g. an unknown camera frame.
    #[error(transparent)]
    Kinematics(#[from] crate::kinematics::KinematicsError),
    /// The camera calibration is invalid.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// The renderer's parameters are invalid.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The edge extraction is set up wrongly.
    #[error(transparent)]
    Edge(#[from] EdgeError),
    /// The trajectory parameters of `impedance_trajectory` are invalid.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// The feedforward gains are invalid.
    #[error(transparent)]
    Feedforward(#[from] FeedforwardError),
    /// The command stage's parameters are invalid, or it cannot take a desired trajectory.
    #[error(transparent)]
    Command(#[from] CommandError),
    /// The simulated robot's parameters are invalid.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// The true joint-state history could not be built, filled or queried.
    #[error(transparent)]
    History(#[from] JointHistoryError),
    /// `edge_extractor` could not be set up.
    #[error(transparent)]
    Extractor(#[from] ExtractorError),
    /// A parameter or layout file does not load, or the nodes' cycle times and the camera
    /// period do not agree.
    #[error("{0}")]
    Setup(String),
}

/// Everything a run is built from: the five nodes' parameters, the layout and the run length.
#[derive(Debug, Clone)]
pub struct SimulationSetup {
    /// Parameters of `sim_joint_state`, the simulated robot.
    pub robot: SimJointStateConfig,
    /// Parameters of `sim_camera`, the simulated camera.
    pub camera: SimCameraConfig,
    /// Parameters of `edge_extractor`.
    pub extractor: EdgeExtractorConfig,
    /// Parameters of `impedance_trajectory`, with the cell's.
    pub trajectory: ImpedanceTrajectoryConfig,
    /// Parameters of `joint_feedforward`, the command stage.
    pub feedforward: JointFeedforwardConfig,
    /// The sheets on the table that the camera sees, and their true edge.
    pub layout: Layout,
    /// Passes of the reference motion.
    pub passes: usize,
    /// Time edge extraction and messaging take after an image is available [s].
    pub processing_latency: f64,
    /// Faults to inject (none by default).
    pub faults: FaultPlan,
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
            faults: FaultPlan::default(),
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
    /// Every control cycle: the plan of its tick, the true tool position and the command.
    pub trace: Vec<CycleSample>,
    /// The metrics of the run, computed from `trace`.
    pub metrics: Metrics,
    /// What the trajectory generator of `impedance_trajectory` counted.
    pub counters: TrajectoryCounters,
    /// Images the camera published.
    pub images: u64,
    /// Images whose extraction failed.
    pub failed_images: u64,
    /// Why the first failed image failed; `None` when none did.
    pub first_failure: Option<String>,
    /// Joint limits the simulated robot had to enforce (integration steps, per joint).
    pub robot_accel_saturation: [u64; N_JOINTS],
    /// What `impedance_trajectory`'s state machine did.
    pub node: TrajectoryNodeCounters,
    /// What the command stage did.
    pub command: CommandCounters,
    /// Cycles the robot went without a new command (it held the last one).
    pub missed_answers: u64,
    /// Ticks the command stage did not answer because the robot had left them behind.
    pub answers_too_late: u64,
    /// Camera fields skipped because the camera fell behind.
    pub fields_skipped: u64,
    /// How long the robot's world paused (its own stalls) [s].
    pub world_paused_s: f64,
    /// The command stage's guard on the command's second difference, per joint [rad/s^2].
    pub guard_bound_radps2: JointVector,
}

/// A short name for a layout: its file name without the extension.
pub fn layout_label(layout: &Layout) -> String {
    std::path::Path::new(layout.name())
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| layout.name().to_string())
}

/// A time on the simulation's clock [ns] (integers: equal times are equal).
type Ns = i64;

fn ns(seconds: f64) -> Ns {
    (seconds * 1e9).round() as Ns
}

fn secs(t: Ns) -> f64 {
    t as f64 * 1e-9
}

/// The parts of the cell a message goes to (and that can stall).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Camera,
    Extractor,
    Trajectory,
    Stage,
    Robot,
}

impl Part {
    fn node(self) -> &'static str {
        match self {
            Part::Camera => "sim_camera",
            Part::Extractor => "edge_extractor",
            Part::Trajectory => "impedance_trajectory",
            Part::Stage => "joint_feedforward",
            Part::Robot => "sim_joint_state",
        }
    }

    const STALLABLE: [Part; 4] = [Part::Camera, Part::Extractor, Part::Trajectory, Part::Stage];

    fn index(self) -> usize {
        self as usize
    }
}

/// A message between the parts.
#[derive(Debug, Clone)]
enum Msg {
    /// A joint state: its stamp, the measured angles and when the robot published it.
    JointState {
        stamp: Ns,
        q: JointVector,
        published: Ns,
    },
    CameraInfo,
    Image {
        exposure: Ns,
        image: OwnedImage,
    },
    Edge(Box<Observation>),
    Trajectory {
        stamp: Ns,
        points: Vec<JointVector>,
    },
    Command(JointVector),
    /// The command stage's deadline for the tick with this stamp.
    Deadline(Ns),
}

impl Msg {
    fn topic(&self) -> Option<Topic> {
        Some(match self {
            Msg::JointState { .. } => Topic::JointStates,
            Msg::CameraInfo => Topic::CameraInfo,
            Msg::Image { .. } => Topic::Image,
            Msg::Edge(_) => Topic::Edge,
            Msg::Trajectory { .. } => Topic::Trajectory,
            Msg::Command(_) => Topic::Commands,
            Msg::Deadline(_) => return None,
        })
    }
}

#[derive(Debug)]
enum Event {
    /// The robot's next cycle.
    Tick,
    Deliver(Part, Msg),
    /// A stall of the part ends: it handles what queued up.
    StallEnd(Part),
}

/// An event due at `at`; `seq` orders the events due at one time as they were scheduled.
#[derive(Debug)]
struct Entry {
    at: Ns,
    seq: u64,
    event: Event,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        (self.at, self.seq) == (other.at, other.seq)
    }
}

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.at, self.seq).cmp(&(other.at, other.seq))
    }
}

/// The event queue: earliest first, in order of scheduling at equal times.
#[derive(Default)]
struct Queue {
    heap: BinaryHeap<Reverse<Entry>>,
    seq: u64,
}

impl Queue {
    fn push(&mut self, at: Ns, event: Event) {
        self.seq += 1;
        self.heap.push(Reverse(Entry {
            at,
            seq: self.seq,
            event,
        }));
    }

    fn pop(&mut self) -> Option<(Ns, Event)> {
        self.heap.pop().map(|Reverse(e)| (e.at, e.event))
    }
}

/// The plan of one cycle, as the metrics need it.
#[derive(Debug, Clone, Copy)]
struct PlanSample {
    desired: Option<Vector3<f64>>,
    reference: Vector3<f64>,
    moving: bool,
    limited: bool,
}

/// Everything the run tracks.
struct Cell<'a> {
    setup: &'a SimulationSetup,
    cell: CellConfig,
    t0: Ns,
    period: Ns,
    latency: Ns,
    processing: Ns,
    camera: CameraModel,
    camera_frame: FrameId,
    renderer: Renderer,
    extractor: ExtractorNode,
    trajectory: TrajectoryNode,
    stage: CommandStage,
    /// The robot: `sim_joint_state`'s own cycles.
    robot: SimJointState,
    truth: JointStateHistory,
    queue: Queue,
    rng: ChaCha8Rng,
    /// Stall windows [start, end) per part, on the simulation's clock.
    stalls: [Vec<(Ns, Ns)>; 5],
    /// What queued up during a stall, per part.
    backlog: [Vec<Msg>; 5],
    /// The robot's world pauses not yet taken: (from, duration).
    pauses: Vec<(Ns, Ns)>,
    // The robot's cycle, and how long its world paused.
    k: u64,
    paused: Ns,
    // The camera.
    next_field: u64,
    camera_newest: Option<Ns>,
    fields_skipped: u64,
    image: Vec<u8>,
    // The command stage's tick waiting for its answer: (stamp, measured, published).
    pending: Option<(Ns, JointVector, Ns)>,
    answers_too_late: u64,
    /// Wall-clock time of each planning cycle of the trajectory node [ns].
    planning_ns: Vec<u64>,
    /// The commands the stage sent, in order.
    sent: Vec<JointVector>,
    times: Vec<f64>,
    // Per cycle: truth, command taken; per planned tick: the plan.
    actual: Vec<(Ns, Vector3<f64>, JointVector)>,
    plans: BTreeMap<Ns, PlanSample>,
    images: u64,
    failed: u64,
    first_failure: Option<String>,
}

impl<'a> Cell<'a> {
    fn stalled(&self, part: Part, now: Ns) -> bool {
        self.stalls[part.index()]
            .iter()
            .any(|&(a, b)| now >= a && now < b)
    }

    /// Sends `msg` from now to `to`, through the faults of its topic.
    fn send(&mut self, now: Ns, to: Part, msg: Msg) {
        let mut at = now;
        if let Some(topic) = msg.topic() {
            let faults = &self.setup.faults;
            let loss = faults.loss_of(topic);
            if loss > 0.0 && self.rng.random::<f64>() < loss {
                return;
            }
            for late in faults.late.iter().filter(|l| l.topic == topic) {
                if late.probability >= 1.0 || self.rng.random::<f64>() < late.probability {
                    at += ns(late.delay);
                }
            }
        }
        self.queue.push(at, Event::Deliver(to, msg));
    }

    /// A message arrives at `to`: handled now, or queued while `to` stalls (each topic keeping
    /// its DDS history depth).
    fn deliver(
        &mut self,
        now: Ns,
        to: Part,
        msg: Msg,
        observer: &mut dyn SimObserver,
    ) -> Result<(), SimError> {
        if to != Part::Robot && self.stalled(to, now) {
            let backlog = &mut self.backlog[to.index()];
            if let Some(topic) = msg.topic() {
                let same = backlog.iter().filter(|m| m.topic() == Some(topic)).count();
                if same >= topic.depth() {
                    let oldest = backlog
                        .iter()
                        .position(|m| m.topic() == Some(topic))
                        .expect("counted");
                    backlog.remove(oldest);
                }
            }
            backlog.push(msg);
            return Ok(());
        }
        self.handle(now, to, msg, observer)
    }

    fn handle(
        &mut self,
        now: Ns,
        to: Part,
        msg: Msg,
        observer: &mut dyn SimObserver,
    ) -> Result<(), SimError> {
        match (to, msg) {
            (Part::Camera, Msg::JointState { stamp, .. }) => {
                self.camera_sees(now, stamp, observer)?
            }
            (Part::Extractor, Msg::JointState { stamp, q, .. }) => {
                self.extractor.on_joint_state(Ok((secs(stamp), q)));
                self.extract(now, observer);
            }
            (Part::Extractor, Msg::CameraInfo) => {
                self.extractor
                    .on_camera_info(Ok(self.setup.camera.camera.clone()))
            }
            (Part::Extractor, Msg::Image { exposure, image }) => {
                self.extractor
                    .on_image(exposure, &self.cell.params.camera_frame, image, secs(now));
                self.extract(now, observer);
            }
            (Part::Trajectory, Msg::Edge(obs)) => {
                let points = match &obs.error {
                    None => Ok(obs.points.clone()),
                    Some(e) => Err(e.clone()),
                };
                self.trajectory.on_observation(obs.exposure(), points);
            }
            (Part::Trajectory, Msg::JointState { stamp, q, .. }) => {
                let started = std::time::Instant::now();
                let planned = self.trajectory.on_joint_state(secs(stamp), &q);
                if planned.is_some() {
                    self.planning_ns.push(started.elapsed().as_nanos() as u64);
                }
                if let Some(out) = planned {
                    observer.trajectory(secs(now), &out.joints, &out.sensed, &out.positions);
                    self.plans.insert(
                        stamp,
                        PlanSample {
                            desired: out.positions.first().copied(),
                            reference: out.reference,
                            moving: out.tau >= 0.0 && out.mode != Mode::Stopped,
                            limited: out.limited.iter().any(|l| *l),
                        },
                    );
                    if !out.joints.is_empty() {
                        self.send(
                            now,
                            Part::Stage,
                            Msg::Trajectory {
                                stamp,
                                points: out.joints,
                            },
                        );
                    }
                }
            }
            (
                Part::Stage,
                Msg::JointState {
                    stamp,
                    q,
                    published,
                },
            ) => {
                self.pending = Some((stamp, q, published));
                if self.stage.has_fresh(secs(stamp)) {
                    self.answer(now, observer);
                } else {
                    let deadline = published + ns(self.stage.params().command_deadline);
                    self.queue.push(
                        deadline.max(now),
                        Event::Deliver(Part::Stage, Msg::Deadline(stamp)),
                    );
                }
            }
            (Part::Stage, Msg::Trajectory { stamp, points }) => {
                let n = points.len();
                self.times.resize(n, 0.0);
                for (i, t) in self.times.iter_mut().enumerate() {
                    *t = i as f64 * secs(self.t0);
                }
                self.stage
                    .on_trajectory(secs(stamp), &self.times, &points)?;
                if self
                    .pending
                    .is_some_and(|(s, _, _)| self.stage.has_fresh(secs(s)))
                {
                    self.answer(now, observer);
                }
            }
            (Part::Stage, Msg::Deadline(stamp)) => {
                if self.pending.is_some_and(|(s, _, _)| s == stamp) {
                    self.answer(now, observer);
                }
            }
            (Part::Robot, Msg::Command(q)) => self.robot.on_command(Ok(q), false),
            (part, msg) => unreachable!("{part:?} does not take {msg:?}"),
        }
        Ok(())
    }

    /// The command stage answers its pending tick, unless the robot has moved past it.
    fn answer(&mut self, now: Ns, observer: &mut dyn SimObserver) {
        let Some((stamp, q, published)) = self.pending.take() else {
            return;
        };
        if now >= published + self.t0 {
            self.answers_too_late += 1;
            return;
        }
        if let Some(a) = self.stage.answer(secs(stamp), &q) {
            self.sent.push(a.command);
            observer.command(secs(now), &a.command);
            self.send(now, Part::Robot, Msg::Command(a.command));
        }
    }

    /// The camera takes a joint state: it exposes every field up to its stamp (skipping the
    /// ones it fell behind on, as `sim_camera` does), rendered from the true pose.
    fn camera_sees(
        &mut self,
        now: Ns,
        stamp: Ns,
        observer: &mut dyn SimObserver,
    ) -> Result<(), SimError> {
        self.camera_newest = Some(self.camera_newest.map_or(stamp, |n| n.max(stamp)));
        let newest = self.camera_newest.expect("set");
        loop {
            let exposure = self.next_field as Ns * self.period;
            if exposure > newest {
                return Ok(());
            }
            let behind = (newest - exposure) / self.period - 1;
            if behind >= 1 {
                self.fields_skipped += behind as u64;
                self.next_field += behind as u64;
                continue;
            }
            let pose = camera_pose_at(
                &self.cell.model,
                self.camera_frame,
                &self.truth,
                secs(exposure),
            )?;
            self.renderer
                .render(&self.setup.layout, &pose, self.next_field, &mut self.image)?;
            // Published after the readout, on the clock of this delivery (the world may have
            // paused since the exposure).
            let exposed_at = now - (stamp - exposure);
            let published = now.max(exposed_at + self.latency);
            let (w, h) = (self.camera.width(), self.camera.height());
            observer.image(secs(exposure), secs(published), w, h, &self.image);
            self.images += 1;
            self.send(published, Part::Extractor, Msg::CameraInfo);
            self.send(
                published,
                Part::Extractor,
                Msg::Image {
                    exposure,
                    image: OwnedImage::mono8(w, h, self.image.clone()),
                },
            );
            self.next_field += 1;
        }
    }

    /// The extractor answers every image whose pose it has; each observation leaves after the
    /// extraction time.
    fn extract(&mut self, now: Ns, observer: &mut dyn SimObserver) {
        for obs in self.extractor.poll(secs(now)) {
            let ready = now + self.processing;
            let pose = obs.camera_pose.unwrap_or_else(Isometry3::identity);
            observer.edge(
                obs.exposure(),
                secs(ready),
                &pose,
                &obs.points,
                obs.error.as_deref(),
            );
            if let Some(e) = &obs.error {
                self.failed += 1;
                self.first_failure.get_or_insert_with(|| e.clone());
            }
            self.send(ready, Part::Trajectory, Msg::Edge(Box::new(obs)));
        }
    }

    /// The robot's cycle: it takes the newest command that came (or holds the last one), moves
    /// one cycle, and publishes its joint state.
    fn tick(&mut self, now: Ns, observer: &mut dyn SimObserver) -> Result<(), SimError> {
        let stamp = self.k as Ns * self.t0;
        if self.k > 0 {
            // The command of the cycle that ends now.
            if let Some(last) = self.actual.last_mut() {
                last.2 = *self.robot.command();
            }
            self.robot.end_cycle(false);
        }
        let state = *self.robot.state();
        let q_true = self.robot.robot().true_position();
        self.truth.push(secs(stamp), q_true.into())?;
        self.actual.push((
            stamp,
            self.cell.ik.fk(&q_true).translation.vector,
            *self.robot.command(),
        ));
        observer.joint_state(secs(stamp), &state.position, &state.velocity);
        let js = Msg::JointState {
            stamp,
            q: state.position,
            published: now,
        };
        for to in [Part::Camera, Part::Extractor, Part::Trajectory, Part::Stage] {
            self.send(now, to, js.clone());
        }
        Ok(())
    }
}

/// Runs the closed loop for `setup.passes` passes of the reference motion, with
/// `setup.faults`.
pub fn run(
    setup: &SimulationSetup,
    share: &std::path::Path,
    observer: &mut dyn SimObserver,
) -> Result<SimulationResult, SimError> {
    let cell = CellConfig::from_params(&setup.trajectory.cell, share)?;
    let rest = cell.start;
    let t0 = setup.trajectory.trajectory.filter.cycle_time;
    if (setup.robot.robot.cycle_time - t0).abs() > 1e-12
        || (setup.feedforward.command.cycle_time - t0).abs() > 1e-12
    {
        return Err(SimError::Setup(format!(
            "the cycle_time of sim_joint_state ({} s), impedance_trajectory ({t0} s) and \
             joint_feedforward ({} s) must agree",
            setup.robot.robot.cycle_time, setup.feedforward.command.cycle_time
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
    let renderer = Renderer::new(camera.clone(), setup.camera.render.clone())?;
    let extractor = ExtractorNode::new(&setup.extractor, &cell)?;
    let trajectory = TrajectoryNode::new(
        &setup.trajectory.trajectory,
        &setup.trajectory.prediction,
        &setup.trajectory.supervision,
        &cell,
        setup.camera.period,
    )?;
    let stage = CommandStage::new(
        &setup.feedforward.command,
        &setup.feedforward.gains,
        &names,
        &cell.limits.max_acceleration,
    )?;
    let robot = SimJointState::new(&setup.robot, &cell)?;
    let history_len = ((setup.extractor.joint_history / t0).ceil() as usize).max(16);
    let truth = JointStateHistory::new(history_len, 0.0)?;
    let (w, h) = (camera.width(), camera.height());

    let duration = setup.trajectory.trajectory.start_delay
        + setup.passes as f64 * cell.reference.pass_duration();
    let cycles = (duration / t0).ceil() as u64 + 1;
    let mut stalls: [Vec<(Ns, Ns)>; 5] = Default::default();
    let mut pauses = Vec::new();
    for s in &setup.faults.stalls {
        let (a, d) = (ns(s.at), ns(s.duration));
        match Part::STALLABLE.iter().find(|p| p.node() == s.node) {
            Some(p) => stalls[p.index()].push((a, a + d)),
            None => pauses.push((a, d)),
        }
    }
    let mut sim = Cell {
        setup,
        t0: ns(t0),
        period: ns(setup.camera.period),
        latency: ns(setup.camera.latency),
        processing: ns(setup.processing_latency),
        camera,
        camera_frame,
        renderer,
        extractor,
        trajectory,
        stage,
        robot,
        truth,
        queue: Queue::default(),
        rng: ChaCha8Rng::seed_from_u64(setup.faults.seed),
        stalls,
        backlog: Default::default(),
        pauses,
        k: 0,
        paused: 0,
        next_field: 0,
        camera_newest: None,
        fields_skipped: 0,
        image: vec![0u8; (w * h) as usize],
        pending: None,
        answers_too_late: 0,
        planning_ns: Vec::with_capacity(cycles as usize),
        sent: Vec::with_capacity(cycles as usize),
        times: Vec::new(),
        actual: Vec::with_capacity(cycles as usize),
        plans: BTreeMap::new(),
        images: 0,
        failed: 0,
        first_failure: None,
        cell,
    };
    for part in Part::STALLABLE {
        for &(_, end) in &sim.stalls[part.index()].clone() {
            sim.queue.push(end, Event::StallEnd(part));
        }
    }
    sim.queue.push(0, Event::Tick);
    // After the last tick, what it set off within its cycle still happens.
    let mut end = Ns::MAX;
    while let Some((now, event)) = sim.queue.pop() {
        if now >= end {
            break;
        }
        match event {
            Event::Tick => {
                sim.tick(now, observer)?;
                sim.k += 1;
                if sim.k >= cycles {
                    end = now + sim.t0;
                    continue;
                }
                let mut next = now + sim.t0;
                // The robot stalled: its world pauses (no cycle is run at once after it).
                while let Some(i) = sim.pauses.iter().position(|&(a, _)| a <= next) {
                    let (_, d) = sim.pauses.swap_remove(i);
                    next += d;
                    sim.paused += d;
                    sim.robot.on_pause(secs(d));
                }
                sim.queue.push(next, Event::Tick);
                if sim.k.is_multiple_of(64) {
                    observer.progress(sim.k as f64 / cycles as f64);
                }
            }
            Event::Deliver(to, msg) => sim.deliver(now, to, msg, observer)?,
            Event::StallEnd(part) => {
                for msg in std::mem::take(&mut sim.backlog[part.index()]) {
                    sim.handle(now, part, msg, observer)?;
                }
            }
        }
    }
    observer.progress(1.0);
    // The last cycle's command came after its tick.
    if let (true, Some(last)) = (sim.robot.has_new_command(), sim.actual.last_mut()) {
        last.2 = *sim.robot.command();
    }

    // Per cycle: the plan of that tick (or the newest before it: what the command stage
    // bridged from), the true tool position and the command the robot took.
    let edge = setup.layout.edge();
    let mut trace = Vec::with_capacity(sim.actual.len());
    for &(stamp, actual, command) in &sim.actual {
        let Some((_, plan)) = sim.plans.range(..=stamp).next_back() else {
            continue;
        };
        let desired = plan.desired.unwrap_or(actual);
        trace.push(CycleSample {
            t: secs(stamp),
            moving: plan.moving,
            reference: plan.reference.into(),
            desired: desired.into(),
            actual: actual.into(),
            edge_at_desired: edge.x_at(desired.y),
            edge_at_actual: edge.x_at(actual.y),
            edge_at_reference: edge.x_at(plan.reference.y),
            command,
            limited: plan.limited,
        });
    }
    let filter = &setup.trajectory.trajectory.filter;
    let options = MetricsOptions {
        cycle_time: t0,
        rest_command: Some(rest),
        ..Default::default()
    };
    let mut metrics = metrics::compute(
        &trace,
        &options,
        (
            filter.method.as_str(),
            filter.d[0],
            filter.m[0],
            &layout_label(&setup.layout),
        ),
    );
    metrics.peak_joint_accel_command_radps2 =
        metrics::peak_second_difference(&sim.sent, Some(rest), t0);
    (metrics.planning_us_median, metrics.planning_us_p99) = percentiles_us(&mut sim.planning_ns);
    Ok(SimulationResult {
        trace,
        metrics,
        counters: *sim.trajectory.trajectory_counters(),
        node: *sim.trajectory.counters(),
        images: sim.images,
        failed_images: sim.failed,
        first_failure: sim.first_failure,
        robot_accel_saturation: sim.robot.robot().counters().acceleration,
        command: *sim.stage.counters(),
        missed_answers: sim.robot.cycles_without_command(),
        answers_too_late: sim.answers_too_late,
        fields_skipped: sim.fields_skipped,
        world_paused_s: secs(sim.paused),
        guard_bound_radps2: sim.stage.guard_bound_acceleration(),
    })
}

/// The median and 99th percentile of `ns` in µs (0 for none).
fn percentiles_us(ns: &mut [u64]) -> (f64, f64) {
    if ns.is_empty() {
        return (0.0, 0.0);
    }
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    (at(0.5), at(0.99))
}
