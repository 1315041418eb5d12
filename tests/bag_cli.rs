//! `edge_servo record`, `play`, `info` and `repair` as a user runs them: recording the simulated
//! robot and camera over DDS without losing a message, a recorder killed with SIGKILL and its
//! bag repaired, and bags written by `rosbags` (another tool) played into rclpy, byte for byte.
//!
//! ROS_DOMAIN_IDs `common::domains::BAG_CLI` on the loopback interface; the sample bag replay through the nodes
//! (`--clock`) is in tests/sample_bag.rs.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use edge_servo::bag::{BagReader, METADATA_FILE};
use edge_servo::nodes::sim_camera::SimCameraDiagnostics;
use edge_servo::ros::msg::{DiagnosticArray, Image, JointState};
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

/// A bag written by rosbags (version, compression, with metadata.yaml or not) played with
/// `args`; what rclpy received per topic, as serialized bytes.
fn play_into_rclpy(
    domain: u16,
    version: &str,
    compression: &str,
    keep_metadata: bool,
    args: &[&str],
    subscribe: &[&str],
) -> (
    BTreeMap<String, Vec<Vec<u8>>>,
    PathBuf,
    String,
    tempfile::TempDir,
) {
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
    let mut peer = python(domain, "play_peer.py");
    peer.args(subscribe)
        .args(["--seconds", "30", "--idle", "2"]);
    let mut peer = peer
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
    std::thread::spawn(move || std::io::copy(&mut stderr, &mut std::io::sink()));
    let report = run(command("edge_servo", domain)
        .arg("play")
        .arg(&bag)
        .arg("--wait-for-subscribers=10")
        .args(args));
    let out = peer.wait_with_output().unwrap();
    assert!(out.status.success());
    let seen: BTreeMap<String, Vec<Value>> =
        serde_json::from_str(text(&out.stdout).lines().last().unwrap()).unwrap();
    let received = seen
        .into_iter()
        .map(|(topic, messages)| {
            let bytes = messages
                .iter()
                .map(|m| {
                    let hex = m["hex"].as_str().unwrap();
                    (0..hex.len())
                        .step_by(2)
                        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                        .collect()
                })
                .collect();
            (topic, bytes)
        })
        .collect();
    (received, bag, report, tmp)
}

/// The serialized messages of a bag's topic, in order.
fn recorded(bag: &Path, topic: &str) -> Vec<Vec<u8>> {
    BagReader::open(bag)
        .unwrap()
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic.name == topic)
        .map(|m| m.data.to_vec())
        .collect()
}

/// `received` is `recorded`, message for message, byte for byte, but for the zero bytes RustDDS
/// appends to align a payload to 4 bytes (RTPS submessages are 4-byte aligned; RustDDS does not
/// flag the padding in the encapsulation options, so readers get it; CDR decoders ignore it).
fn same_messages(received: &[Vec<u8>], recorded: &[Vec<u8>], topic: &str) {
    let same = |got: &[u8], want: &[u8]| {
        let padding = (4 - want.len() % 4) % 4;
        got.len() == want.len() + padding
            && got[..want.len()] == want[..]
            && got[want.len()..].iter().all(|b| *b == 0)
    };
    if received.len() != recorded.len() {
        let missing: Vec<usize> = (0..recorded.len())
            .filter(|&i| !received.iter().any(|got| same(got, &recorded[i])))
            .collect();
        panic!(
            "{topic}: {} messages received, {} recorded; missing: {missing:?}",
            received.len(),
            recorded.len()
        );
    }
    for (i, (got, want)) in received.iter().zip(recorded).enumerate() {
        assert!(
            same(got, want),
            "{topic}: message {i} differs:\n{got:?}\n{want:?}"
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
    let (got, bag, report, _tmp) = play_into_rclpy(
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
        &recorded(&bag, "/joint_states"),
        "/joint_states",
    );
    assert_eq!(
        got["/camera/image_raw"],
        recorded(&bag, "/camera/image_raw")
    );
    same_messages(&got["/talk"], &recorded(&bag, "/chatter"), "/talk");
    assert!(report.contains("rate 2"), "{report}");
    assert!(report.contains("timing error"), "{report}");

    // All 40 best-effort joint states at once (the bag's history depth is unknown, so the
    // writer keeps 10): a burst larger than the depth, as after a stall, loses nothing.
    let (got, bag, report, _tmp) = play_into_rclpy(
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
        &recorded(&bag, "/joint_states"),
        "/joint_states",
    );

    // Version 8, no compression, no metadata.yaml (the MCAP alone), two topics of three.
    let (got, bag, report, _tmp) = play_into_rclpy(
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
        &recorded(&bag, "/joint_states"),
        "/joint_states",
    );
    same_messages(&got["/chatter"], &recorded(&bag, "/chatter"), "/chatter");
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
