//! Records topics from DDS into a rosbag2 bag as they arrive: log time = receive time, publish
//! time = the publisher's source timestamp, the CDR bytes as on the wire. Runs on its own thread
//! with its own DDS participant (`edge_servo launch` records the cell with it).

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, Context as _, Result};
use ros2_client::dds::{Node, Subscription};
use ros2_client::{Name, NodeName, NodeOptions};

use crate::bag::{BagMetadata, BagWriter, BagWriterOptions, ChunkCompression, TopicId};
use crate::ros::msg::{
    CameraInfo, Clock, DiagnosticArray, EdgeObservation, Float64MultiArray, Image, JointState,
    JointTrajectory, Log, Path as PathMsg,
};
use crate::ros::node::make_context;
use crate::ros::topics::CellTopic;
use crate::ros::RosMessage;

/// One subscribed topic draining into the bag.
trait Sink: Send {
    /// Writes what arrived; the number of messages.
    fn drain(&mut self, writer: &mut BagWriter) -> Result<usize>;
}

struct TypedSink<M: RosMessage> {
    sub: Subscription<M>,
    id: TopicId,
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl<M: RosMessage + Send + 'static> Sink for TypedSink<M> {
    fn drain(&mut self, writer: &mut BagWriter) -> Result<usize> {
        let mut n = 0;
        while let Ok(Some((msg, info))) = self.sub.take() {
            let log = now_ns();
            let publish = info
                .source_timestamp()
                .map_or(log, |t| t.to_nanos().max(0) as u64);
            writer.write_message(self.id, log, publish, &msg)?;
            n += 1;
        }
        Ok(n)
    }
}

fn sink_for(node: &mut Node, writer: &mut BagWriter, topic: &CellTopic) -> Result<Box<dyn Sink>> {
    fn make<M: RosMessage + Send + 'static>(
        node: &mut Node,
        writer: &mut BagWriter,
        topic: &CellTopic,
    ) -> Result<Box<dyn Sink>> {
        let (ns, base) = topic.name.rsplit_once('/').unwrap_or(("", topic.name));
        let name = Name::new(if ns.is_empty() { "/" } else { ns }, base)
            .map_err(|e| anyhow!("topic {}: {e:?}", topic.name))?;
        let t = node
            .create_topic(&name, M::message_type_name(), &topic.qos.ros_profile())
            .map_err(|e| anyhow!("topic {}: {e:?}", topic.name))?;
        let sub = node
            .create_subscription::<M>(&t, None)
            .map_err(|e| anyhow!("subscription to {}: {e:?}", topic.name))?;
        let id = writer.add_topic(topic.spec())?;
        Ok(Box::new(TypedSink { sub, id }))
    }
    match topic.type_name {
        JointState::TYPE_NAME => make::<JointState>(node, writer, topic),
        Image::TYPE_NAME => make::<Image>(node, writer, topic),
        CameraInfo::TYPE_NAME => make::<CameraInfo>(node, writer, topic),
        EdgeObservation::TYPE_NAME => make::<EdgeObservation>(node, writer, topic),
        JointTrajectory::TYPE_NAME => make::<JointTrajectory>(node, writer, topic),
        PathMsg::TYPE_NAME => make::<PathMsg>(node, writer, topic),
        Float64MultiArray::TYPE_NAME => make::<Float64MultiArray>(node, writer, topic),
        DiagnosticArray::TYPE_NAME => make::<DiagnosticArray>(node, writer, topic),
        Log::TYPE_NAME => make::<Log>(node, writer, topic),
        Clock::TYPE_NAME => make::<Clock>(node, writer, topic),
        other => Err(anyhow!("no message struct for {other}")),
    }
}

/// A recorder running on its own thread.
pub struct Recorder {
    stop: Arc<AtomicBool>,
    messages: Arc<AtomicU64>,
    /// Messages per topic, in the order of the topics given.
    per_topic: Arc<Vec<(&'static str, AtomicU64)>>,
    first: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<Result<BagMetadata>>>,
}

impl Recorder {
    /// Starts recording `topics` into a new bag directory `dir`.
    pub fn start(dir: &Path, topics: &[CellTopic]) -> Result<Self> {
        let options = BagWriterOptions {
            compression: ChunkCompression::None,
            ..Default::default()
        };
        let mut writer = BagWriter::create(dir, options)
            .with_context(|| format!("creating the bag {}", dir.display()))?;
        let ctx = make_context()?;
        let mut node = ctx
            .new_node(
                NodeName::new("/", "edge_servo_recorder").map_err(|e| anyhow!("{e:?}"))?,
                NodeOptions::new().start_parameter_services(false),
            )
            .map_err(|e| anyhow!("recorder node: {e:?}"))?;
        let mut sinks = topics
            .iter()
            .map(|t| sink_for(&mut node, &mut writer, t))
            .collect::<Result<Vec<_>>>()?;
        let stop = Arc::new(AtomicBool::new(false));
        let messages = Arc::new(AtomicU64::new(0));
        let per_topic: Arc<Vec<(&'static str, AtomicU64)>> =
            Arc::new(topics.iter().map(|t| (t.name, AtomicU64::new(0))).collect());
        let first = Arc::new(AtomicU64::new(0));
        let thread = {
            let (stop, messages, first) = (stop.clone(), messages.clone(), first.clone());
            let counts = per_topic.clone();
            std::thread::Builder::new()
                .name("recorder".into())
                .spawn(move || -> Result<BagMetadata> {
                    while !stop.load(Ordering::SeqCst) {
                        let mut got = 0;
                        for (sink, (_, count)) in sinks.iter_mut().zip(counts.iter()) {
                            let n = sink.drain(&mut writer)?;
                            count.fetch_add(n as u64, Ordering::SeqCst);
                            got += n;
                        }
                        if got > 0 {
                            messages.fetch_add(got as u64, Ordering::SeqCst);
                            let _ = first.compare_exchange(
                                0,
                                now_ns(),
                                Ordering::SeqCst,
                                Ordering::SeqCst,
                            );
                        } else {
                            std::thread::sleep(Duration::from_millis(1));
                        }
                    }
                    for sink in sinks.iter_mut() {
                        sink.drain(&mut writer)?;
                    }
                    drop(sinks);
                    drop(node);
                    std::thread::sleep(Duration::from_millis(100));
                    drop(ctx);
                    Ok(writer.finish()?)
                })
                .context("starting the recorder thread")?
        };
        Ok(Recorder {
            stop,
            messages,
            per_topic,
            first,
            thread: Some(thread),
        })
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages.load(Ordering::SeqCst)
    }

    /// Messages written so far on `topic` (0 for a topic not recorded).
    pub fn messages_on(&self, topic: &str) -> u64 {
        self.per_topic
            .iter()
            .find(|(name, _)| *name == topic)
            .map_or(0, |(_, n)| n.load(Ordering::SeqCst))
    }

    /// Wall time of the first message [ns since the epoch], 0 before it.
    pub fn first_message_ns(&self) -> u64 {
        self.first.load(Ordering::SeqCst)
    }

    /// Stops, writes what is left and closes the bag.
    pub fn finish(mut self) -> Result<BagMetadata> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread
            .take()
            .expect("finished once")
            .join()
            .map_err(|_| anyhow!("the recorder thread panicked"))?
    }
}
