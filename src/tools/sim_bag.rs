//! Records a simulation into a rosbag2 bag: every message the nodes would publish, on the same
//! topics with the same types, stamped in simulated time (0 at the start of the run), with the
//! log time of each message the time it would have been published. The bag replays through the
//! nodes with `use_sim_time` (`edge_servo play --clock`).
//!
//! The simulation hands each message to a thread of its own that owns the [`BagWriter`]
//! (serialization, chunks, CRCs, the file), so on a machine with two cores the bag is written
//! while the simulation goes on; the images' buffers come back to be filled again. The
//! messages reach the writer in the order they were made: the bag is the same byte for byte as
//! one written in line.

use std::path::Path;
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::thread::JoinHandle;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use crate::bag::{BagError, BagMetadata, BagWriter, BagWriterOptions, ChunkCompression, TopicId};
use crate::camera::CameraIntrinsics;
use crate::edge::EdgePoint;
use crate::kinematics::JointVector;
use crate::ros::convert::{camera_info, command_message, edge_observation, path, time, JointOrder};
use crate::ros::msg::{Header, Image};
use crate::ros::topics::{self, CELL_TOPICS};
use crate::ros::RosMessage;
use crate::sim::SimObserver;

/// What the bag needs to know about the cell.
pub struct SimBagSetup {
    /// The arm's joint names, in the order of the joint vectors.
    pub joint_names: Vec<String>,
    /// Camera calibration, for `/camera/camera_info`.
    pub camera: CameraIntrinsics,
    /// `frame_id` of the images, camera infos and edge observations.
    pub camera_frame: String,
    /// `frame_id` of the sensed and desired paths.
    pub base_frame: String,
    /// Tool orientation given to every pose of the sensed and desired paths.
    pub orientation: UnitQuaternion<f64>,
    /// Time between the points of a desired trajectory [s].
    pub cycle_time: f64,
    /// Chunk compression (none by default: the camera noise makes images incompressible
    /// enough that compressing costs more time than writing).
    pub compression: ChunkCompression,
}

/// One message for the writer's thread: it writes it into the bag.
type Job = Box<dyn FnOnce(&mut BagWriter) -> Result<(), BagError> + Send>;

/// Messages in flight to the writer's thread: enough to ride over a chunk's write, few enough
/// (16 images are 5 MB) to bound the memory.
const IN_FLIGHT: usize = 16;

/// A [`SimObserver`] that writes a bag (and forwards progress to another observer).
pub struct SimBag<'a> {
    /// The topics, by name, and their ids.
    topics: Vec<(&'static str, TopicId)>,
    jobs: Option<SyncSender<Job>>,
    /// Images the writer's thread is done with, to be filled again, and where it sends them.
    free: Receiver<Image>,
    done: SyncSender<Image>,
    writer: Option<JoinHandle<Result<BagMetadata, BagError>>>,
    setup: SimBagSetup,
    order: JointOrder,
    inner: &'a mut dyn SimObserver,
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

impl<'a> SimBag<'a> {
    /// A bag in `dir` (which must not exist yet), chunks compressed as `setup` says.
    pub fn create(
        dir: &Path,
        setup: SimBagSetup,
        inner: &'a mut dyn SimObserver,
    ) -> Result<Self, BagError> {
        let options = BagWriterOptions {
            compression: setup.compression,
            // simulate's output is made again by running it again: no crash safety needed.
            sync: false,
            ..Default::default()
        };
        let mut writer = BagWriter::create(dir, options)?;
        let mut topics = Vec::new();
        for topic in CELL_TOPICS.iter().filter(|t| t.name != topics::DIAGNOSTICS) {
            topics.push((topic.name, writer.add_topic(topic.spec())?));
        }
        let (jobs, inbox) = mpsc::sync_channel::<Job>(IN_FLIGHT);
        let (done, free) = mpsc::sync_channel::<Image>(IN_FLIGHT + 1);
        let writer = std::thread::Builder::new()
            .name("sim-bag-writer".into())
            .spawn(move || {
                // The first error is kept and the rest drained, so the simulation never blocks
                // on a writer that has stopped writing.
                let mut error = None;
                for job in inbox {
                    if error.is_none() {
                        error = job(&mut writer).err();
                    }
                }
                match error {
                    Some(e) => Err(e),
                    None => writer.finish(),
                }
            })
            .map_err(|e| BagError::Io {
                path: dir.to_path_buf(),
                action: "start the thread that writes the bag",
                source: e,
            })?;
        Ok(SimBag {
            topics,
            jobs: Some(jobs),
            free,
            done,
            writer: Some(writer),
            order: JointOrder::new(setup.joint_names.clone()),
            setup,
            inner,
        })
    }

    /// Hands `msg` to the writer's thread; `then` gets it back once written.
    fn write_then<M: RosMessage + Send + 'static>(
        &mut self,
        topic: &str,
        log: f64,
        publish: f64,
        msg: M,
        then: impl FnOnce(M) + Send + 'static,
    ) {
        let Some(&(_, id)) = self.topics.iter().find(|t| t.0 == topic) else {
            return;
        };
        let (log, publish) = (ns(log), ns(publish));
        let job: Job = Box::new(move |w| {
            let written = w.write_message(id, log, publish, &msg);
            then(msg);
            written
        });
        // A send fails only when the writer's thread has ended: `finish` says why.
        if let Some(jobs) = &self.jobs {
            if jobs.send(job).is_err() {
                self.jobs = None;
            }
        }
    }

    fn write<M: RosMessage + Send + 'static>(
        &mut self,
        topic: &str,
        log: f64,
        publish: f64,
        msg: M,
    ) {
        self.write_then(topic, log, publish, msg, drop);
    }

    /// Closes the bag (metadata.yaml and the summary); the first write error, if any.
    pub fn finish(mut self) -> Result<BagMetadata, BagError> {
        drop(self.jobs.take());
        let writer = self.writer.take().expect("finished once");
        writer.join().unwrap_or_else(|_| {
            Err(BagError::Topic {
                topic: "(all)".into(),
                reason: "the bag's writer thread panicked".into(),
            })
        })
    }
}

impl SimObserver for SimBag<'_> {
    fn joint_state(&mut self, t: f64, position: &JointVector, velocity: &JointVector) {
        let msg = self.order.to_joint_state(time(t), position, velocity);
        self.write(topics::JOINT_STATES, t, t, msg);
        self.inner.joint_state(t, position, velocity);
    }

    fn image(&mut self, exposure: f64, published: f64, width: u32, height: u32, mono8: &[u8]) {
        let header = Header {
            stamp: time(exposure),
            frame_id: self.setup.camera_frame.clone(),
        };
        let info = camera_info(header.clone(), &self.setup.camera);
        self.write(topics::CAMERA_INFO, published, published, info);
        // An image the writer is done with is filled again: its pixels are copied, not
        // allocated.
        let mut image = self.free.try_recv().unwrap_or_default();
        image.header = header;
        image.height = height;
        image.width = width;
        image.encoding.clear();
        image.encoding.push_str("mono8");
        image.step = width;
        image.data.clear();
        image.data.extend_from_slice(mono8);
        let done = self.done.clone();
        self.write_then(topics::IMAGE, published, published, image, move |image| {
            let _ = done.try_send(image);
        });
        self.inner.image(exposure, published, width, height, mono8);
    }

    fn edge(
        &mut self,
        exposure: f64,
        published: f64,
        camera_pose: &Isometry3<f64>,
        points: &[EdgePoint],
        error: Option<&str>,
    ) {
        let msg = edge_observation(
            time(exposure),
            &self.setup.camera_frame,
            Some(camera_pose),
            points,
            error,
        );
        self.write(topics::EDGE, published, published, msg);
        self.inner
            .edge(exposure, published, camera_pose, points, error);
    }

    fn trajectory(
        &mut self,
        t: f64,
        joints: &[JointVector],
        sensed: &[(Vector3<f64>, bool)],
        desired: &[Vector3<f64>],
    ) {
        if !joints.is_empty() {
            let msg = self
                .order
                .to_trajectory(time(t), joints, self.setup.cycle_time);
            self.write(topics::DESIRED_TRAJECTORY, t, t, msg);
            let header = Header {
                stamp: time(t),
                frame_id: self.setup.base_frame.clone(),
            };
            let o = self.setup.orientation;
            let sensed_path = path(header.clone(), sensed.iter().map(|s| s.0), &o);
            self.write(topics::SENSED_PATH, t, t, sensed_path);
            let desired_path = path(header, desired.iter().copied(), &o);
            self.write(topics::DESIRED_PATH, t, t, desired_path);
        }
        self.inner.trajectory(t, joints, sensed, desired);
    }

    fn command(&mut self, t: f64, q: &JointVector) {
        self.write(topics::COMMANDS, t, t, command_message(q));
        self.inner.command(t, q);
    }

    fn progress(&mut self, fraction: f64) {
        self.inner.progress(fraction);
    }
}
