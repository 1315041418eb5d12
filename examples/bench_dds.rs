//! The Rust side of the DDS round trips of `scripts/bench-peers.sh` (comparison 4): one process
//! sends a message and waits for it to come back, the other sends back what it receives.
//! `scripts/bench_dds.py` is the same two roles in rclpy, so the four pairings are the four
//! combinations of the two programs.
//!
//! ```text
//! bench_dds ping KIND COUNT    # prints one JSON line: the round trips [ms] and the losses
//! bench_dds echo KIND SECONDS  # echoes for SECONDS
//! bench_dds stream RATE SECONDS  # images on /edge_servo_bench/image_stream at RATE Hz
//! ```
//!
//! `stream` is the source of comparison 5b (`edge_servo record` against a recorder on rosbags'
//! writer, both on this one stream): the image, numbered, at a steady rate (each at its due
//! time, none skipped), then one JSON line with the count sent.
//!
//! KIND is `image` (sensor_msgs/msg/Image, 640 x 480 mono8, the camera topic's QoS: best
//! effort) or `trajectory` (trajectory_msgs/msg/JointTrajectory, 16 points of 6 joints with
//! positions, velocities and accelerations, the desired trajectory's QoS: reliable, keep last
//! 10). Ping topic `/edge_servo_bench/KIND_ping`, pong `/edge_servo_bench/KIND_pong`. The pinger
//! sends one message at a time, numbered in `header.frame_id`, and waits up to 1 s for its
//! return (a timeout counts as lost); first it sends until one comes back (discovery, at most
//! 20 s), and the first 10 round trips after that are a warm-up, not counted.
//!
//! Both use the crate's own node set-up (`ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`) and
//! message types, with ros2-client's async take: the receiving task wakes when RustDDS has the
//! sample, there is no polling interval in the figures.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _, Result};
use edge_servo::ros::msg::{
    Duration as RosDuration, Header, Image, JointTrajectory, JointTrajectoryPoint,
};
use edge_servo::ros::node::make_context;
use edge_servo::ros::topics;
use edge_servo::ros::RosMessage;
use futures::FutureExt;
use ros2_client::dds::rustdds::Topic;
use ros2_client::dds::{Context, Node, Publisher, Subscription};
use ros2_client::{Name, NodeName, NodeOptions};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// A message that carries its number in `header.frame_id`.
trait Numbered: RosMessage + Serialize + DeserializeOwned + Clone + std::fmt::Debug + 'static {
    fn make() -> Self;
    fn header(&mut self) -> &mut Header;
    fn id(&self) -> &str;
    fn qos() -> ros2_client::QosProfile;
}

impl Numbered for Image {
    fn make() -> Self {
        let (width, height) = (640u32, 480u32);
        Image {
            header: Header::default(),
            height,
            width,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: width,
            data: (0..width * height).map(|i| (i % 251) as u8).collect(),
        }
    }
    fn header(&mut self) -> &mut Header {
        &mut self.header
    }
    fn id(&self) -> &str {
        &self.header.frame_id
    }
    fn qos() -> ros2_client::QosProfile {
        topics::qos(topics::IMAGE)
    }
}

impl Numbered for JointTrajectory {
    fn make() -> Self {
        let point = |i: usize| JointTrajectoryPoint {
            positions: (0..6).map(|j| 0.01 * (i + j) as f64).collect(),
            velocities: vec![0.1; 6],
            accelerations: vec![0.5; 6],
            effort: Vec::new(),
            time_from_start: RosDuration {
                sec: 0,
                nanosec: 12_000_000 * i as u32,
            },
        };
        JointTrajectory {
            header: Header::default(),
            joint_names: (1..=6).map(|j| format!("joint_a{j}")).collect(),
            points: (0..16).map(point).collect(),
        }
    }
    fn header(&mut self) -> &mut Header {
        &mut self.header
    }
    fn id(&self) -> &str {
        &self.header.frame_id
    }
    fn qos() -> ros2_client::QosProfile {
        topics::qos(topics::DESIRED_TRAJECTORY)
    }
}

struct Ends<M: Numbered> {
    // Kept alive for the publisher and subscription.
    _ctx: Context,
    _node: Node,
    publisher: Publisher<M>,
    subscription: Subscription<M>,
}

fn ends<M: Numbered>(kind: &str, role: &str, send: &str, receive: &str) -> Result<Ends<M>> {
    let ctx = make_context()?;
    let mut node = ctx
        .new_node(
            NodeName::new("/", &format!("bench_dds_{role}_{kind}")).map_err(|e| anyhow!("{e}"))?,
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| anyhow!("node: {e:?}"))?;
    let qos = M::qos();
    let topic = |suffix: &str| -> Result<Topic> {
        let name = Name::new("/edge_servo_bench", &format!("{kind}_{suffix}"))
            .map_err(|e| anyhow!("{e}"))?;
        node.create_topic(&name, M::message_type_name(), &qos)
            .map_err(|e| anyhow!("topic {kind}_{suffix}: {e:?}"))
    };
    let (out, inp) = (topic(send)?, topic(receive)?);
    let publisher = node
        .create_publisher::<M>(&out, None)
        .map_err(|e| anyhow!("publisher: {e:?}"))?;
    let subscription = node
        .create_subscription::<M>(&inp, None)
        .map_err(|e| anyhow!("subscription: {e:?}"))?;
    Ok(Ends {
        _ctx: ctx,
        _node: node,
        publisher,
        subscription,
    })
}

/// The next message within `timeout`, or None.
fn receive<M: Numbered>(e: &Ends<M>, timeout: Duration) -> Result<Option<M>> {
    futures::executor::block_on(async {
        futures::select! {
            r = e.subscription.async_take().fuse() => {
                r.map(|(m, _)| Some(m)).map_err(|e| anyhow!("take: {e:?}"))
            }
            _ = async_io::Timer::after(timeout).fuse() => Ok(None),
        }
    })
}

fn ping<M: Numbered>(kind: &str, count: usize) -> Result<()> {
    let e = ends::<M>(kind, "ping", "ping", "pong")?;
    let mut message = M::make();
    let mut number = 0u64;
    // Discovery: send until one comes back.
    let started = Instant::now();
    loop {
        number += 1;
        message.header().frame_id = number.to_string();
        e.publisher
            .publish(message.clone())
            .map_err(|e| anyhow!("publish: {e:?}"))?;
        if receive(&e, Duration::from_millis(200))?.is_some() {
            break;
        }
        if started.elapsed() > Duration::from_secs(20) {
            bail!("no echo of /edge_servo_bench/{kind}_ping within 20 s");
        }
    }
    // Whatever else of the discovery phase comes back late.
    while receive(&e, Duration::from_millis(300))?.is_some() {}
    let (mut rtt_ms, mut lost) = (Vec::with_capacity(count), 0usize);
    for i in 0..count + 10 {
        number += 1;
        message.header().frame_id = number.to_string();
        let sent = Instant::now();
        e.publisher
            .publish(message.clone())
            .map_err(|e| anyhow!("publish: {e:?}"))?;
        let back = loop {
            let left = Duration::from_secs(1).saturating_sub(sent.elapsed());
            match receive(&e, left)? {
                None => break None,
                Some(m) if m.id() == number.to_string() => break Some(()),
                Some(_) => continue, // an earlier one, late
            }
        };
        let rtt = sent.elapsed().as_secs_f64() * 1e3;
        if i >= 10 {
            match back {
                Some(()) => rtt_ms.push(rtt),
                None => lost += 1,
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = serde_json::json!({
        "pinger": "rust", "type": kind, "count": count, "lost": lost, "rtt_ms": rtt_ms,
    });
    println!("{out}");
    Ok(())
}

fn echo<M: Numbered>(kind: &str, seconds: f64) -> Result<()> {
    let e = ends::<M>(kind, "echo", "pong", "ping")?;
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        if let Some(m) = receive(&e, left.min(Duration::from_millis(200)))? {
            e.publisher
                .publish(m)
                .map_err(|e| anyhow!("publish: {e:?}"))?;
        }
    }
    Ok(())
}

fn stream(rate: f64, seconds: f64) -> Result<()> {
    if !(rate.is_finite() && rate > 0.0 && rate <= 10_000.0) {
        bail!("stream: RATE {rate} must be in (0, 10000] Hz");
    }
    let e = ends::<Image>("image", "stream", "stream", "stream_unused")?;
    // Let the recorders match first.
    std::thread::sleep(Duration::from_secs(2));
    let mut message = Image::make();
    let period = Duration::from_secs_f64(1.0 / rate);
    let started = Instant::now();
    let mut sent = 0u64;
    while started.elapsed().as_secs_f64() < seconds {
        let due = started + period * sent as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        sent += 1;
        message.header.frame_id = sent.to_string();
        e.publisher
            .publish(message.clone())
            .map_err(|e| anyhow!("publish: {e:?}"))?;
    }
    let wall = started.elapsed().as_secs_f64();
    let bytes = sent as f64 * message.data.len() as f64;
    let out = serde_json::json!({
        "sent": sent, "rate_hz": rate, "seconds": wall, "image_bytes": message.data.len(),
        "mb_per_s": bytes / wall / 1e6,
    });
    println!("{out}");
    // A moment for the last samples to leave.
    std::thread::sleep(Duration::from_millis(500));
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: bench_dds ping image|trajectory COUNT | echo image|trajectory SECONDS \
                 | stream RATE SECONDS";
    if let [role, rate, seconds] = args.as_slice() {
        if role == "stream" {
            let (rate, seconds): (f64, f64) = (
                rate.parse().with_context(|| format!("{usage}: '{rate}'"))?,
                seconds
                    .parse()
                    .with_context(|| format!("{usage}: '{seconds}'"))?,
            );
            return stream(rate, seconds);
        }
    }
    let [role, kind, n] = args.as_slice() else {
        bail!("{usage}");
    };
    let n: f64 = n.parse().with_context(|| format!("{usage}: '{n}'"))?;
    match (role.as_str(), kind.as_str()) {
        ("ping", "image") => ping::<Image>(kind, n as usize),
        ("ping", "trajectory") => ping::<JointTrajectory>(kind, n as usize),
        ("echo", "image") => echo::<Image>(kind, n),
        ("echo", "trajectory") => echo::<JointTrajectory>(kind, n),
        _ => bail!("{usage}"),
    }
}
