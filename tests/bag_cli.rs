//! `edge_servo record`, `play`, `info` and `repair` as a user runs them: recording the simulated
//! robot and camera over DDS without losing a message, a recorder killed with SIGKILL and its
//! bag repaired, bags written by `rosbags` (another tool) played into rclpy, and the camera's
//! 640 x 480 images (with camera info and joint states, `simulate`'s bag) played into rclpy
//! complete, in order and on time (the README's `play` timing figure); what rclpy receives is
//! compared, byte for byte, with what rosbags serialises (`tests/python/bag_check.py`), not
//! with our reader. Also a real rosbag2 (v8) metadata record read by our parser, and (ignored
//! until `play` is fixed) bursts on a reliable topic played to a best-effort subscriber.
//!
//! ROS_DOMAIN_IDs `common::domains::BAG_CLI` and one of `common::cell::fresh_domain` on the
//! loopback interface; the sample bag replay through the nodes (`--clock`) is in
//! tests/sample_bag.rs.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use edge_servo::bag::{
    BagMetadata, BagReader, BagWriter, BagWriterOptions, FileInformation, QosProfile, TopicSpec,
    METADATA_FILE, METADATA_VERSION, NO_START,
};
use edge_servo::nodes::sim_camera::SimCameraDiagnostics;
use edge_servo::ros::msg::{DiagnosticArray, Header, Image, JointState, Time};
use serde_json::Value;

mod common;

use common::domains::BAG_CLI;
use common::process::Running;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// The tests on DDS run one at a time: two cameras and two recorders at 14 MiB/s each on a
/// two-core machine measure the machine, not the recorder.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn bin(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_edge_servo"))
        .parent()
        .unwrap()
        .join(name)
}

fn on_domain(mut c: Command, domain: u16) -> Command {
    c.env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("EDGE_SERVO_SHARE", ROOT)
        .stdin(Stdio::null());
    c
}

fn command(name: &str, domain: u16) -> Command {
    on_domain(Command::new(bin(name)), domain)
}

fn python(domain: u16, script: &str) -> Command {
    let mut c = on_domain(Command::new(format!("{ROOT}/scripts/venv-python")), domain);
    c.arg(format!("{ROOT}/tests/python/{script}"));
    c
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn run(c: &mut Command) -> String {
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{c:?}:\n{}\n{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// Header stamps [ns] of a topic's messages in the bag, in log-time order.
fn stamps(reader: &BagReader, topic: &str) -> Vec<i64> {
    reader
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic.name == topic)
        .map(|m| match m.topic.type_name.as_str() {
            "sensor_msgs/msg/Image" => m.decode::<Image>().unwrap().header.stamp.to_nanos(),
            "sensor_msgs/msg/JointState" => {
                m.decode::<JointState>().unwrap().header.stamp.to_nanos()
            }
            other => panic!("{topic}: {other}"),
        })
        .collect()
}

/// Stamps that follow each other by more than 1.5 periods: (stamp before, gap [ns]).
fn gaps(stamps: &[i64], period_ns: i64) -> Vec<(i64, i64)> {
    stamps
        .windows(2)
        .filter(|w| w[1] - w[0] > period_ns * 3 / 2)
        .map(|w| (w[0], w[1] - w[0]))
        .collect()
}

/// Fields the camera skipped (no joint state for 100 ms: a starved machine) from its first joint
/// state to its last `/diagnostics` in the bag: (stamp of that diagnostic [ns], count).
fn fields_skipped(reader: &BagReader) -> (i64, u64) {
    let counts: Vec<(i64, u64)> = reader
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic.name == "/diagnostics")
        .flat_map(|m| {
            let array = m.decode::<DiagnosticArray>().unwrap();
            let stamp = array.header.stamp.to_nanos();
            array.status.into_iter().map(move |s| (stamp, s))
        })
        .filter(|(_, s)| s.name == "sim_camera")
        .map(|(stamp, s)| {
            let d: SimCameraDiagnostics = s
                .decode()
                .unwrap_or_else(|| panic!("not sim_camera's report: {s:?}"));
            (stamp, d.fields_skipped)
        })
        .collect();
    assert!(!counts.is_empty(), "no sim_camera diagnostics in the bag");
    counts[counts.len() - 1]
}

/// The simulated robot and camera, publishing for a second already.
fn robot_and_camera(domain: u16) -> [Running; 2] {
    let cell = [
        Running::captured(&mut command("sim_joint_state", domain)),
        Running::captured(&mut command("sim_camera", domain)),
    ];
    std::thread::sleep(Duration::from_secs(1));
    cell
}

#[test]
fn record_keeps_up_with_images_and_joint_states_and_closes_the_bag_on_sigint() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = BAG_CLI[0];
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("recorded");
    let _cell = robot_and_camera(domain);
    let mut record = Running::captured(
        command("edge_servo", domain)
            .arg("record")
            .arg("--out")
            .arg(&bag),
    );
    std::thread::sleep(Duration::from_secs(8));
    let out = record.stop_with(libc::SIGINT);
    let report = text(&out.stdout);
    assert!(out.status.success(), "{report}\n{}", text(&out.stderr));
    eprintln!("{report}");

    // No gap in any publisher's sequence numbers.
    assert!(report.contains("; 0 lost"), "{report}");
    let reader = BagReader::open(&bag).unwrap();
    assert!(reader.is_complete(), "{:?}", reader.damage());
    assert!(bag.join(METADATA_FILE).is_file());
    // Every image and every joint state from the first recorded to the last.
    for (topic, period_ns, at_least) in [
        ("/camera/image_raw", 20_000_000, 250),
        ("/joint_states", 12_000_000, 400),
    ] {
        let s = stamps(&reader, topic);
        assert!(s.len() >= at_least, "{topic}: {} messages", s.len());
        assert!(s.windows(2).all(|w| w[1] > w[0]), "{topic}: out of order");
        let gaps = gaps(&s, period_ns);
        let missing: i64 = gaps.iter().map(|(_, g)| g / period_ns - 1).sum();
        if topic == "/camera/image_raw" && missing > 0 {
            // Only fields the camera itself skipped may be missing: up to its last diagnostics
            // in the bag, no more than it counted; after them (under a second) it cannot say.
            let (last_diagnostics, skipped) = fields_skipped(&reader);
            let missing_before: i64 = gaps
                .iter()
                .filter(|(before, _)| *before < last_diagnostics)
                .map(|(_, g)| g / period_ns - 1)
                .sum();
            assert!(
                missing_before as u64 <= skipped,
                "{topic}: {missing_before} lost ({gaps:?}); the camera skipped {skipped}"
            );
            eprintln!(
                "the camera skipped {skipped} fields to its last diagnostics, \
                 {} after ({gaps:?})",
                missing - missing_before
            );
        } else {
            assert_eq!(gaps, [], "{topic}: messages lost");
        }
        assert!(
            report.contains(&format!("{topic}: {} messages", s.len())),
            "{report}"
        );
    }
    let info = run(command("edge_servo", domain).arg("info").arg(&bag));
    assert!(
        info.contains("Topic: /camera/image_raw | Type: sensor_msgs/msg/Image"),
        "{info}"
    );
    common::python_readers_agree(&bag);
}

#[test]
fn a_killed_recorder_leaves_a_bag_that_reads_to_its_last_chunk_and_repairs() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = BAG_CLI[1];
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("killed");
    let _cell = robot_and_camera(domain);
    let mut record = Running::captured(
        command("edge_servo", domain)
            .args(["record", "/joint_states", "/camera/image_raw", "--out"])
            .arg(&bag),
    );
    std::thread::sleep(Duration::from_secs(4));
    let out = record.stop_with(libc::SIGKILL);
    assert!(!out.status.success());
    assert!(!bag.join(METADATA_FILE).exists());

    // Readable as it is, up to the last chunk the recorder closed.
    let reader = BagReader::open(&bag).unwrap();
    assert!(!reader.is_complete());
    let images = stamps(&reader, "/camera/image_raw");
    let joints = stamps(&reader, "/joint_states");
    assert!(
        images.len() > 50 && joints.len() > 100,
        "{} {}",
        images.len(),
        joints.len()
    );
    // What was read is what was recorded: in order, nothing twice.
    assert!(images.windows(2).all(|w| w[1] > w[0]));
    assert!(joints.windows(2).all(|w| w[1] > w[0]));
    drop(reader);

    let repaired = run(command("edge_servo", domain).arg("repair").arg(&bag));
    eprintln!("{repaired}");
    let reader = BagReader::open(&bag).unwrap();
    assert!(reader.is_complete(), "{:?}", reader.damage());
    assert!(bag.join(METADATA_FILE).is_file());
    assert_eq!(stamps(&reader, "/camera/image_raw"), images);
    assert_eq!(stamps(&reader, "/joint_states"), joints);
    let info = run(command("edge_servo", domain).arg("info").arg(&bag));
    assert!(
        info.contains(&format!(
            "Messages:          {}",
            images.len() + joints.len()
        )),
        "{info}"
    );
    common::python_readers_agree(&bag);
}

/// `tests/python/play_peer.py` subscribed to `subscribe` (`TOPIC:TYPE`) with `args`, once it
/// says it is ready; its stderr drained from then on.
fn start_peer(domain: u16, subscribe: &[&str], args: &[&str]) -> std::process::Child {
    let mut peer = python(domain, "play_peer.py")
        .args(subscribe)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(peer.stderr.take().unwrap());
    let mut line = String::new();
    while !line.contains("READY") {
        line.clear();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "play_peer ended");
    }
    eprintln!("play_peer: {}", line.trim_end());
    std::thread::spawn(move || std::io::copy(&mut stderr, &mut std::io::sink()));
    peer
}

/// What the peer received: {topic: [message, ...]}, in the order received.
fn peer_received(peer: std::process::Child) -> BTreeMap<String, Vec<Value>> {
    let out = peer.wait_with_output().unwrap();
    assert!(out.status.success(), "play_peer: {:?}", out.status);
    serde_json::from_str(text(&out.stdout).lines().last().unwrap()).unwrap()
}

fn from_hex(hex: &str) -> Vec<u8> {
    (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect()
}

/// Serialized messages per topic, in order.
type Serialized = BTreeMap<String, Vec<Vec<u8>>>;

/// A bag written by rosbags (version, compression, with metadata.yaml or not) played with
/// `args`: what rclpy received per topic, what rosbags serialised per topic of the bag, and
/// `play`'s report.
fn play_into_rclpy(
    domain: u16,
    version: &str,
    compression: &str,
    keep_metadata: bool,
    args: &[&str],
    subscribe: &[&str],
) -> (Serialized, Serialized, String) {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("from_rosbags");
    let expected = tmp.path().join("expected.json");
    run(python(domain, "bag_check.py")
        .arg("write")
        .arg(&bag)
        .arg(&expected)
        .args([version, compression]));
    if !keep_metadata {
        std::fs::remove_file(bag.join(METADATA_FILE)).unwrap();
    }
    let peer = start_peer(domain, subscribe, &["--seconds", "30", "--idle", "2"]);
    let report = run(command("edge_servo", domain)
        .arg("play")
        .arg(&bag)
        .arg("--wait-for-subscribers=10")
        .args(args));
    let bytes = |messages: &[Value], key: Option<&str>| -> Vec<Vec<u8>> {
        messages
            .iter()
            .map(|m| from_hex(key.map_or(m, |k| &m[k]).as_str().unwrap()))
            .collect()
    };
    let received = peer_received(peer)
        .into_iter()
        .map(|(topic, messages)| (topic, bytes(&messages, Some("hex"))))
        .collect();
    let expected: Value =
        serde_json::from_str(&std::fs::read_to_string(&expected).unwrap()).unwrap();
    let serialized = expected["serialized"]
        .as_object()
        .expect("bag_check.py write: no serialized")
        .iter()
        .map(|(topic, m)| (topic.clone(), bytes(m.as_array().unwrap(), None)))
        .collect();
    (received, serialized, report)
}

/// `received` is `expected` (rosbags' serialisation), message for message, byte for byte, but
/// for the zero bytes RustDDS appends to align a payload to 4 bytes (RTPS submessages are 4-byte
/// aligned; RustDDS does not flag the padding in the encapsulation options, so readers get it;
/// CDR decoders ignore it).
fn same_messages(received: &[Vec<u8>], expected: &[Vec<u8>], topic: &str) {
    same_sequence(received, expected, topic, |got, want| {
        let padding = (4 - want.len() % 4) % 4;
        got.len() == want.len() + padding
            && got[..want.len()] == want[..]
            && got[want.len()..].iter().all(|b| *b == 0)
    });
}

/// `received` is `expected` message for message by `same`: when counts differ, the panic lists
/// the expected messages that never arrived; otherwise the first pair that differs.
fn same_sequence<G: std::fmt::Debug, W: std::fmt::Debug>(
    received: &[G],
    expected: &[W],
    topic: &str,
    same: impl Fn(&G, &W) -> bool,
) {
    if received.len() != expected.len() {
        let missing: Vec<usize> = (0..expected.len())
            .filter(|&i| !received.iter().any(|got| same(got, &expected[i])))
            .collect();
        panic!(
            "{topic}: {} messages received, {} in the bag; missing: {missing:?}",
            received.len(),
            expected.len()
        );
    }
    for (i, (got, want)) in received.iter().zip(expected).enumerate() {
        assert!(
            same(got, want),
            "{topic}: message {i} received is not the bag's message {i}:\n{got:?}\n{want:?}"
        );
    }
}

#[test]
fn bags_written_by_rosbags_play_into_rclpy_unchanged() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = BAG_CLI[2];
    let all = [
        "/joint_states:sensor_msgs/msg/JointState",
        "/camera/image_raw:sensor_msgs/msg/Image",
        "/talk:std_msgs/msg/String",
    ];
    // Version 9 with zstd chunks, twice as fast, /chatter published as /talk.
    let (got, rosbags, report) = play_into_rclpy(
        domain,
        "9",
        "zstd",
        true,
        &["--rate", "2", "--remap", "/chatter:=/talk"],
        &all,
    );
    eprintln!("{report}");
    same_messages(
        &got["/joint_states"],
        &rosbags["/joint_states"],
        "/joint_states",
    );
    assert_eq!(got["/camera/image_raw"], rosbags["/camera/image_raw"]);
    same_messages(&got["/talk"], &rosbags["/chatter"], "/talk");
    assert!(report.contains("rate 2"), "{report}");
    assert!(report.contains("timing error"), "{report}");

    // All 40 best-effort joint states at once (the bag's history depth is unknown, so the
    // writer keeps 10): a burst larger than the depth, as after a stall, loses nothing.
    let (got, rosbags, report) = play_into_rclpy(
        domain,
        "9",
        "none",
        true,
        &["--rate", "1000", "--topics", "/joint_states"],
        &["/joint_states:sensor_msgs/msg/JointState"],
    );
    eprintln!("{report}");
    same_messages(
        &got["/joint_states"],
        &rosbags["/joint_states"],
        "/joint_states",
    );

    // Version 8, no compression, no metadata.yaml (the MCAP alone), two topics of three.
    let (got, rosbags, report) = play_into_rclpy(
        domain,
        "8",
        "none",
        false,
        &["--topics", "/joint_states", "/chatter"],
        &[
            "/joint_states:sensor_msgs/msg/JointState",
            "/camera/image_raw:sensor_msgs/msg/Image",
            "/chatter:std_msgs/msg/String",
        ],
    );
    eprintln!("{report}");
    same_messages(
        &got["/joint_states"],
        &rosbags["/joint_states"],
        "/joint_states",
    );
    same_messages(&got["/chatter"], &rosbags["/chatter"], "/chatter");
    assert_eq!(got["/camera/image_raw"], Vec::<Vec<u8>>::new());
}

#[test]
fn bad_bags_and_options_get_errors_that_say_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing");
    let foreign = tmp.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(
        foreign.join("foreign_0.mcap"),
        b"this is not an MCAP file at all",
    )
    .unwrap();
    let sample = Path::new(ROOT).join("bags/sample");
    let cases: Vec<(Vec<&std::ffi::OsStr>, &str)> = vec![
        (vec!["info".as_ref(), missing.as_os_str()], "missing"),
        (vec!["play".as_ref(), foreign.as_os_str()], "foreign_0.mcap"),
        (vec!["info".as_ref(), foreign.as_os_str()], "foreign_0.mcap"),
        (
            vec![
                "play".as_ref(),
                sample.as_os_str(),
                "--rate".as_ref(),
                "0".as_ref(),
            ],
            "--rate 0",
        ),
        (
            vec![
                "play".as_ref(),
                sample.as_os_str(),
                "--remap".as_ref(),
                "/a=/b".as_ref(),
            ],
            "FROM:=TO",
        ),
        (
            vec!["record".as_ref(), "--out".as_ref(), sample.as_os_str()],
            "sample",
        ),
    ];
    for (args, what) in cases {
        let out = command("edge_servo", 0).args(&args).output().unwrap();
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(what), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// Nearest-rank percentile `p` of `values` (sorted here).
fn percentile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let rank = ((p / 100.0 * values.len() as f64).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

/// Timing error [s] of each message: its arrival offset minus its recorded log-time offset,
/// both relative to the bag's first message; `arrivals[i]` [s] belongs to `log_ns[i]`.
fn timing_errors(log_ns: &[i64], arrivals: &[f64]) -> Vec<f64> {
    let first = (0..log_ns.len()).min_by_key(|&i| log_ns[i]).unwrap();
    (0..log_ns.len())
        .map(|i| (arrivals[i] - arrivals[first]) - (log_ns[i] - log_ns[first]) as f64 * 1e-9)
        .collect()
}

/// p50, p99 and max of the magnitudes of `errors` [s], in ms.
fn magnitudes_ms(errors: &[f64]) -> [f64; 3] {
    let mut m: Vec<f64> = errors.iter().map(|e| e.abs() * 1e3).collect();
    [
        percentile(&mut m, 50.0),
        percentile(&mut m, 99.0),
        percentile(&mut m, 100.0),
    ]
}

/// rosbags' serialisation of every message of `bag` (`bag_check.py expect`): {topic: [{"log_time",
/// "size", "padded_sha256"}]}, in log-time order.
fn rosbags_expect(domain: u16, bag: &Path) -> Value {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("expected.json");
    eprintln!(
        "{}",
        run(python(domain, "bag_check.py")
            .arg("expect")
            .arg(bag)
            .arg(&path))
    );
    let expected: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    expected["topics"].clone()
}

/// When each message of the compared topics was logged and arrived.
#[derive(Default)]
struct Arrivals {
    /// Recorded log time [ns].
    log_ns: Vec<i64>,
    /// The peer's callback ran [s, monotonic].
    callback_s: Vec<f64>,
    /// Fast DDS received it [s, system clock].
    received_s: Vec<f64>,
    /// The writer's source timestamp [s, system clock].
    source_s: Vec<f64>,
}

/// What the peer received (`--digest`) on each of `topics` is what rosbags serialises for the
/// bag (`expected`, from [`rosbags_expect`]): every message, in order, byte for byte but for
/// RustDDS's padding to 4 bytes (see [`same_messages`]).
fn same_as_rosbags(
    received: &BTreeMap<String, Vec<Value>>,
    expected: &Value,
    topics: &[&str],
) -> Arrivals {
    let mut a = Arrivals::default();
    for &topic in topics {
        let want = expected[topic]
            .as_array()
            .unwrap_or_else(|| panic!("{topic} is not in the bag"));
        let got = &received[topic];
        same_sequence(got, want, topic, |g: &Value, w: &Value| {
            let size = w["size"].as_u64().unwrap();
            g["size"].as_u64() == Some(size + (4 - size % 4) % 4)
                && g["sha256"] == w["padded_sha256"]
        });
        for (g, w) in got.iter().zip(want) {
            a.log_ns.push(w["log_time"].as_i64().unwrap());
            a.callback_s.push(g["t"].as_f64().unwrap());
            a.received_s
                .push(g["received_ns"].as_i64().unwrap() as f64 * 1e-9);
            a.source_s
                .push(g["source_ns"].as_i64().unwrap() as f64 * 1e-9);
        }
    }
    a
}

/// The options of a `play_peer.py --digest` with the package's Fast DDS profile (4 MiB socket
/// buffers: without it most 640 x 480 images from RustDDS are lost; README, "rclpy peers").
fn digest_peer_args(profile: &str) -> [&str; 7] {
    [
        "--digest",
        "--fastdds-profile",
        profile,
        "--seconds",
        "180",
        "--idle",
        "3",
    ]
}

/// The camera's 640 x 480 mono8 stream, its camera info and the joint states of the cell
/// (`simulate`'s bag: 5 s, 254 images, 83 MiB, written by our writer with the topics and QoS
/// `record` gives them; a recording over DDS has bunched log times wherever the recorder fell
/// behind, see `bursts_on_a_reliable_topic_reach_a_best_effort_subscriber`), played (`play`,
/// rate 1) into rclpy (Fast DDS with the package's profile, `params/fastdds_rclpy.xml`: with
/// Fast DDS's defaults 21 of the 254 images arrived), subscribed as nodes do (images best
/// effort, joint states reliable, as offered): every message arrives, in the bag's order, byte
/// for byte what rosbags
/// serialises for it (rosbags reads the bag, decodes each message and encodes it again:
/// `bag_check.py expect`), and on time: the arrival at the subscriber's callback relative to
/// the first message's, against the log time relative to the first message's. This is the test
/// behind the README's `play` timing figure.
#[test]
fn a_camera_stream_plays_into_rclpy_complete_in_order_and_on_time() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let started = Instant::now();
    let domain = common::cell::fresh_domain();
    let tmp = tempfile::tempdir().unwrap();
    run(command("edge_servo", domain)
        .args(["simulate", "--passes", "4", "--out"])
        .arg(tmp.path()));
    let bag = tmp.path().join("bag");
    let topics = [
        ("/camera/image_raw", "sensor_msgs/msg/Image"),
        ("/camera/camera_info", "sensor_msgs/msg/CameraInfo"),
        ("/joint_states", "sensor_msgs/msg/JointState:reliable"),
    ];
    // The camera's images.
    let image = BagReader::open(&bag)
        .unwrap()
        .messages()
        .map(|m| m.unwrap())
        .find(|m| m.topic.name == "/camera/image_raw")
        .expect("no image in the bag")
        .decode::<Image>()
        .unwrap();
    assert_eq!(
        (image.width, image.height, image.encoding.as_str()),
        (640, 480, "mono8")
    );
    let expected = rosbags_expect(domain, &bag);
    let images = expected["/camera/image_raw"].as_array().unwrap().len();
    assert!(images >= 250, "{images} images in the bag");

    let profile = format!("{ROOT}/params/fastdds_rclpy.xml");
    let subscribe: Vec<String> = topics.iter().map(|(t, ty)| format!("{t}:{ty}")).collect();
    let subscribe: Vec<&str> = subscribe.iter().map(String::as_str).collect();
    let peer = start_peer(domain, &subscribe, &digest_peer_args(&profile));
    let report = run(command("edge_servo", domain)
        .arg("play")
        .arg(&bag)
        .arg("--wait-for-subscribers=30")
        .arg("--topics")
        .args(topics.map(|(t, _)| t)));
    eprintln!("{report}");
    let received = peer_received(peer);
    let a = same_as_rosbags(&received, &expected, &topics.map(|(t, _)| t));
    let total = a.log_ns.len();
    assert!(
        report.contains(&format!("played {total} messages on 3 topics")),
        "{report}"
    );

    // On time. Measured on the shared 2-core VM (2026-12-17, 14 runs): p99 at the callback 3.1
    // to 10 ms in 12 runs, 19 and 45 ms in two (load from elsewhere; Fast DDS's reception was as
    // late), median 7.7 ms; play's own lateness p99 0.3 to 11 ms. About 3 ms of every figure is
    // the first message leaving late (by its source timestamp; those after it leave on time),
    // which shifts all the others relative to it. The bound is twice the worst p99 and 14 times
    // the median: a player that drifts, bursts or ignores the rate fails it by seconds.
    let [p50, p99, max] = magnitudes_ms(&timing_errors(&a.log_ns, &a.callback_s));
    let [dds_p50, dds_p99, dds_max] = magnitudes_ms(&timing_errors(&a.log_ns, &a.received_s));
    let [sent_p50, sent_p99, sent_max] = magnitudes_ms(&timing_errors(&a.log_ns, &a.source_s));
    eprintln!(
        "{total} messages ({images} 640 x 480 images) played into rclpy, all received in order; \
         timing error against the bag, at the callback: p50 {p50:.2} ms, p99 {p99:.2} ms, \
         max {max:.2} ms; at Fast DDS's reception: p50 {dds_p50:.2} ms, p99 {dds_p99:.2} ms, \
         max {dds_max:.2} ms; at the writer (source timestamps): p50 {sent_p50:.2} ms, \
         p99 {sent_p99:.2} ms, max {sent_max:.2} ms; the test took {:.1} s",
        started.elapsed().as_secs_f64()
    );
    assert!(p99 < 100.0, "timing error p99 {p99:.2} ms");
}

/// Messages a bag logged at once on a reliable topic (a recorder that took a backlog after a
/// stall logs them so; `play` catching up after a stall would send them so), more of them than
/// the topic's history depth, reach a best-effort subscriber as they reach a reliable one.
/// Fails now: 10 of each burst of 20 arrive, the first 10 are lost (a reliable subscriber gets
/// all 60). It seems RustDDS's reliable writer keeps only its depth of unsent samples for
/// best-effort readers; `edge_servo::ros::raw::RawWriter::write` makes small writes wait for
/// the DDS event loop only on best-effort writers. Seen as 1 to 9 of 479 joint states lost in 2
/// of 14 plays of a 6 s recording of the cell into a best-effort rclpy subscriber.
#[test]
#[ignore = "play loses a reliable topic's bursts beyond its depth for best-effort subscribers"]
fn bursts_on_a_reliable_topic_reach_a_best_effort_subscriber() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = common::cell::fresh_domain();
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("bursts");
    let mut writer = BagWriter::create(&bag, BagWriterOptions::default()).unwrap();
    let id = writer
        .add_topic(TopicSpec::of::<JointState>(
            "/joint_states",
            vec![QosProfile::default()],
        ))
        .unwrap();
    // Three bursts of 20 (twice the depth of 10), 100 ms apart.
    for k in 0..60u64 {
        let t = 1_717_000_000_000_000_000 + k / 20 * 100_000_000 + k % 20 * 1_000;
        let message = JointState {
            header: Header {
                stamp: Time::new((t / 1_000_000_000) as i32, (t % 1_000_000_000) as u32),
                frame_id: String::new(),
            },
            name: vec!["joint_a1".into()],
            position: vec![k as f64],
            velocity: vec![],
            effort: vec![],
        };
        writer.write_message(id, t, t, &message).unwrap();
    }
    writer.finish().unwrap();
    let expected = rosbags_expect(domain, &bag);
    let profile = format!("{ROOT}/params/fastdds_rclpy.xml");
    let peer = start_peer(
        domain,
        &["/joint_states:sensor_msgs/msg/JointState"],
        &digest_peer_args(&profile),
    );
    let report = run(command("edge_servo", domain)
        .arg("play")
        .arg(&bag)
        .arg("--wait-for-subscribers=30"));
    eprintln!("{report}");
    same_as_rosbags(&peer_received(peer), &expected, &["/joint_states"]);
}

/// `tests/data/bags_golden/real_rosbag2_v8_open_record_from_only_topics.mcap.yaml`, the opening
/// `rosbag2` record of a bag rosbag2 itself wrote (`rosbag2_cpp`'s `only_topics.mcap`, metadata
/// version 8, before any message): our parser reads what it says (no topics, no messages, one
/// empty file), and our writer's record of that bag is its bytes but for the version we write.
#[test]
fn a_rosbag2_v8_record_reads_and_is_what_we_write_but_the_version() {
    let golden =
        include_str!("data/bags_golden/real_rosbag2_v8_open_record_from_only_topics.mcap.yaml");
    let m = BagMetadata::from_record_yaml(golden).unwrap();
    assert_eq!(m.version, 8);
    assert_eq!(m.storage_identifier, "mcap");
    assert_eq!((m.message_count, m.duration_ns), (0, 0));
    assert_eq!(m.starting_time_ns, NO_START);
    assert_eq!(m.topics_with_message_count, []);
    assert_eq!(m.relative_file_paths, ["abc_0.mcap"]);
    assert_eq!(
        m.files,
        [FileInformation {
            path: "abc_0.mcap".into(),
            starting_time_ns: NO_START,
            duration_ns: 0,
            message_count: 0,
        }]
    );
    assert!(m.custom_data.is_empty());
    assert_eq!(m.ros_distro, "rolling");
    assert_eq!(
        m.to_record_yaml(),
        golden.replacen("version: 8\n", &format!("version: {METADATA_VERSION}\n"), 1)
    );
}
