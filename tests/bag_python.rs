//! Bags against the Python readers and writers of the venv (`scripts/setup-python.sh`; set
//! `EDGE_SERVO_VENV` to use another venv): a bag written here opens and decodes in
//! `mcap-ros2-support` (from the schema text) and `rosbags` (from the rosbag2 folder), a bag
//! written by `rosbags` reads here, and the `.msg` texts and type hashes agree with the
//! installed Jazzy packages and the Jazzy type hash generator. The Python side is
//! `tests/python/bag_check.py`.

mod common;

use std::collections::BTreeMap;
use std::path::Path as FsPath;

use edge_servo::bag::{
    BagReader, BagWriter, BagWriterOptions, ChunkCompression, Durability, History, QosProfile,
    Reliability, TopicId, TopicSpec,
};
use edge_servo::ros::msg::*;
use edge_servo::ros::{cdr, msg_text, msgdef, RosMessage};
use serde_json::{json, Value};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Runs `scripts/venv-python` with `args`; its stdout, or a panic with all of its output.
fn python(args: &[&str]) -> String {
    common::python::venv_output(None, args)
}

fn check_script() -> String {
    format!("{ROOT}/tests/python/bag_check.py")
}

struct Recorder {
    bag: BagWriter,
    messages: Vec<Value>,
    topics: BTreeMap<String, Value>,
    ids: BTreeMap<String, TopicId>,
    counts: BTreeMap<String, u64>,
    t: u64,
}

impl Recorder {
    fn put<M: RosMessage>(&mut self, topic: &str, qos: &[QosProfile], value: &M) {
        let id = match self.ids.get(topic) {
            Some(id) => *id,
            None => {
                let id = self
                    .bag
                    .add_topic(TopicSpec::of::<M>(topic, qos.to_vec()))
                    .unwrap();
                self.ids.insert(topic.into(), id);
                let qos: Vec<Value> = qos
                    .iter()
                    .map(|q| {
                        json!({
                            "history": q.history.as_str(), "depth": q.depth,
                            "reliability": q.reliability.as_str(),
                            "durability": q.durability.as_str(),
                            "liveliness": q.liveliness.as_str(),
                            "deadline": [q.deadline.sec, q.deadline.nsec],
                        })
                    })
                    .collect();
                self.topics.insert(
                    topic.into(),
                    json!({"type": M::TYPE_NAME, "hash": M::type_hash(), "qos": qos}),
                );
                id
            }
        };
        self.t += 1_000_000;
        let (log, publish) = (self.t, self.t - 12_345);
        self.bag.write_message(id, log, publish, value).unwrap();
        *self.counts.entry(topic.into()).or_default() += 1;
        self.messages.push(json!({
            "topic": topic, "type": M::TYPE_NAME, "log_time": log, "publish_time": publish,
            "value": serde_json::to_value(value).unwrap(),
        }));
    }
}

fn stamp(k: u64) -> Header {
    Header {
        stamp: Time::new(1_717_000_000 + k as i32, 250_000_000 * (k as u32 % 4)),
        frame_id: "base_link".into(),
    }
}

/// Writes three messages of every message type edge_servo defines.
fn write_every_type(dir: &FsPath, compression: ChunkCompression) -> Value {
    let options = BagWriterOptions {
        compression,
        chunk_size: 2048,
        ..BagWriterOptions::default()
    };
    let mut r = Recorder {
        bag: BagWriter::create(dir, options).unwrap(),
        messages: Vec::new(),
        topics: BTreeMap::new(),
        ids: BTreeMap::new(),
        counts: BTreeMap::new(),
        t: 1_717_000_000_000_000_000,
    };
    let reliable = [QosProfile::default()];
    let sensor = [QosProfile {
        history: History::KeepLast,
        depth: 5,
        reliability: Reliability::BestEffort,
        ..QosProfile::default()
    }];
    let latched = [
        QosProfile::discovered(Reliability::Reliable, Durability::TransientLocal),
        QosProfile::default(),
    ];
    for k in 0..3u64 {
        let f = k as f64;
        let point = Point {
            x: 0.5 + f,
            y: -0.25,
            z: 1e-3 * f,
        };
        let q = Quaternion {
            x: 0.0,
            y: 0.5f64.sqrt(),
            z: 0.0,
            w: 0.5f64.sqrt(),
        };
        let pose = Pose {
            position: point,
            orientation: q,
        };
        let tp = JointTrajectoryPoint {
            positions: vec![f, -f, 0.5],
            velocities: vec![0.25; 3],
            accelerations: vec![],
            effort: vec![],
            time_from_start: Duration::from_nanos(12_000_000 * k as i64),
        };
        let kv = KeyValue {
            key: "points".into(),
            value: format!("{k}"),
        };
        let status = DiagnosticStatus {
            level: (k % 4) as u8,
            name: "edge_extractor: edge".into(),
            message: if k == 0 {
                "ok".into()
            } else {
                "no edge".into()
            },
            hardware_id: "cam0".into(),
            values: vec![kv.clone(); k as usize],
        };
        let dim = MultiArrayDimension {
            label: "joints".into(),
            size: 6,
            stride: 6,
        };
        let layout = MultiArrayLayout {
            dim: vec![dim.clone()],
            data_offset: k as u32,
        };
        let roi = RegionOfInterest {
            x_offset: 1,
            y_offset: 2,
            height: 3,
            width: 4,
            do_rectify: k == 1,
        };
        r.put("/time", &reliable, &stamp(k).stamp);
        r.put("/duration", &reliable, &Duration::from_secs_f64(-1.5 + f));
        r.put("/header", &reliable, &stamp(k));
        r.put(
            "/joint_states",
            &sensor,
            &JointState {
                header: stamp(k),
                name: (1..=6).map(|i| format!("joint_a{i}")).collect(),
                position: (0..6).map(|i| i as f64 * 0.125 + f).collect(),
                velocity: vec![0.0; 6],
                effort: vec![],
            },
        );
        r.put(
            "/camera/image_raw",
            &sensor,
            &Image {
                header: Header {
                    frame_id: "camera_optical_frame".into(),
                    ..stamp(k)
                },
                height: 6,
                width: 8,
                encoding: "mono8".into(),
                is_bigendian: 0,
                step: 8,
                data: (0..48).map(|i| (i * 5 + k as usize) as u8).collect(),
            },
        );
        r.put(
            "/camera/camera_info",
            &sensor,
            &CameraInfo {
                header: stamp(k),
                height: 480,
                width: 640,
                distortion_model: "plumb_bob".into(),
                d: vec![0.125, -0.0625, 0.0, 0.0, f],
                k: [500.0, 0.0, 319.5, 0.0, 500.0, 239.5, 0.0, 0.0, 1.0],
                r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: [
                    500.0, 0.0, 319.5, 0.0, 0.0, 500.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0,
                ],
                binning_x: 0,
                binning_y: 0,
                roi: roi.clone(),
            },
        );
        r.put("/roi", &reliable, &roi);
        r.put("/dim", &reliable, &dim);
        r.put("/layout", &reliable, &layout);
        r.put(
            "/forward_position_controller/commands",
            &reliable,
            &Float64MultiArray {
                layout: layout.clone(),
                data: vec![0.1 * f, 0.2, 0.3, 0.4, 0.5, 0.6],
            },
        );
        r.put("/trajectory_point", &reliable, &tp);
        r.put(
            "/edge_servo/desired_trajectory",
            &reliable,
            &JointTrajectory {
                header: stamp(k),
                joint_names: vec!["joint_a1".into(), "joint_a2".into(), "joint_a3".into()],
                points: vec![tp.clone(); 2],
            },
        );
        r.put("/point", &reliable, &point);
        r.put("/quaternion", &reliable, &q);
        r.put("/pose", &reliable, &pose);
        r.put(
            "/pose_stamped",
            &reliable,
            &PoseStamped {
                header: stamp(k),
                pose,
            },
        );
        r.put(
            "/edge_servo/sensed_path",
            &latched,
            &Path {
                header: stamp(k),
                poses: vec![
                    PoseStamped {
                        header: stamp(k),
                        pose
                    };
                    k as usize + 1
                ],
            },
        );
        r.put("/key_value", &reliable, &kv);
        r.put("/status", &reliable, &status);
        r.put(
            "/diagnostics",
            &reliable,
            &DiagnosticArray {
                header: stamp(k),
                status: vec![status.clone(); 2],
            },
        );
        r.put(
            "/clock",
            &reliable,
            &Clock {
                clock: stamp(k).stamp,
            },
        );
        r.put(
            "/rosout",
            &latched,
            &Log {
                stamp: stamp(k).stamp,
                level: Log::INFO,
                name: "edge_extractor".into(),
                msg: format!("edge {k}"),
                file: "edge.rs".into(),
                function: "update".into(),
                line: 10 + k as u32,
            },
        );
        r.put(
            "/edge_servo/edge",
            &reliable,
            &EdgeObservation {
                header: Header {
                    frame_id: "camera_optical_frame".into(),
                    ..stamp(k)
                },
                camera_pose: pose,
                points: vec![point; 3],
                pixel_u: vec![320.5, 321.25, 322.0],
                pixel_v: vec![240.0, 230.75, 221.5],
                valid: k != 2,
                reason: if k == 2 {
                    "no edge".into()
                } else {
                    String::new()
                },
            },
        );
    }
    let messages = r.messages.clone();
    let (start, end) = (
        messages[0]["log_time"].as_u64().unwrap(),
        messages.last().unwrap()["log_time"].as_u64().unwrap(),
    );
    let mut topics = r.topics.clone();
    for (name, t) in topics.iter_mut() {
        t["count"] = json!(r.counts[name]);
    }
    r.bag.finish().unwrap();
    json!({"messages": messages, "topics": topics, "start": start, "end": end})
}

#[test]
fn a_rust_bag_opens_and_decodes_in_mcap_ros2_and_rosbags() {
    for compression in [
        ChunkCompression::None,
        ChunkCompression::Zstd,
        ChunkCompression::Lz4,
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("every_type");
        let expected = write_every_type(&dir, compression);
        let expected_path = tmp.path().join("expected.json");
        std::fs::write(&expected_path, expected.to_string()).unwrap();
        let out = python(&[
            &check_script(),
            "read",
            dir.to_str().unwrap(),
            expected_path.to_str().unwrap(),
        ]);
        let n = expected["messages"].as_array().unwrap().len();
        assert!(
            out.contains(&format!("mcap-ros2-support: {n} messages checked")),
            "{out}"
        );
        assert!(
            out.contains(&format!("rosbags: {n} messages checked")),
            "{out}"
        );
    }
}

#[test]
fn rosbags_bags_read_here() {
    for (version, compression) in [("9", "none"), ("9", "zstd"), ("8", "none")] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("from_rosbags");
        let expected_path = tmp.path().join("expected.json");
        python(&[
            &check_script(),
            "write",
            dir.to_str().unwrap(),
            expected_path.to_str().unwrap(),
            version,
            compression,
        ]);
        let expected: Value =
            serde_json::from_str(&std::fs::read_to_string(&expected_path).unwrap()).unwrap();
        let reader = BagReader::open(&dir).unwrap();
        let what = format!("rosbags v{version} {compression}");
        assert!(reader.is_complete(), "{what}: {:?}", reader.damage());
        let want_messages = expected["messages"].as_array().unwrap();
        assert_eq!(reader.message_count(), want_messages.len() as u64, "{what}");
        for (name, t) in expected["topics"].as_object().unwrap() {
            let topic = reader
                .topic(name)
                .unwrap_or_else(|| panic!("{what}: no {name}"));
            assert_eq!(topic.type_name, t["type"].as_str().unwrap(), "{what}");
            assert_eq!(
                topic.type_hash,
                t["hash"].as_str().unwrap(),
                "{what} {name}"
            );
            assert_eq!(topic.message_count, t["count"].as_u64().unwrap(), "{what}");
            let qos: Vec<(String, String, String, u64)> = topic
                .offered_qos_profiles
                .iter()
                .map(|q| {
                    (
                        q.history.as_str().to_owned(),
                        q.reliability.as_str().to_owned(),
                        q.durability.as_str().to_owned(),
                        q.depth,
                    )
                })
                .collect();
            let want: Vec<(String, String, String, u64)> = t["qos"]
                .as_array()
                .unwrap()
                .iter()
                .map(|q| {
                    (
                        q["history"].as_str().unwrap().to_owned(),
                        q["reliability"].as_str().unwrap().to_owned(),
                        q["durability"].as_str().unwrap().to_owned(),
                        q["depth"].as_u64().unwrap(),
                    )
                })
                .collect();
            assert_eq!(qos, want, "{what} {name}");
        }
        // rosbags and edge_servo agree on the type hash of a standard type.
        assert_eq!(
            reader.topic("/joint_states").unwrap().type_hash,
            JointState::type_hash()
        );
        let mut got = Vec::new();
        for m in reader.messages() {
            let m = m.unwrap();
            let value = match m.topic.type_name.as_str() {
                "sensor_msgs/msg/JointState" => {
                    serde_json::to_value(m.decode::<JointState>().unwrap()).unwrap()
                }
                "sensor_msgs/msg/Image" => {
                    serde_json::to_value(m.decode::<Image>().unwrap()).unwrap()
                }
                "std_msgs/msg/String" => {
                    #[derive(serde::Serialize, serde::Deserialize)]
                    struct StringMsg {
                        data: String,
                    }
                    serde_json::to_value(cdr::decode::<StringMsg>(&m.data).unwrap()).unwrap()
                }
                other => panic!("{what}: unexpected type {other}"),
            };
            got.push(json!({"topic": m.topic.name, "type": m.topic.type_name,
                            "log_time": m.log_time_ns, "value": value}));
        }
        assert_eq!(got.len(), want_messages.len(), "{what}");
        for (i, (g, w)) in got.iter().zip(want_messages).enumerate() {
            assert!(same(g, w), "{what}: message {i}:\n{g}\n{w}");
        }
    }
}

/// Equal JSON values, numbers within 1e-15 relative (serde_json's default float parsing is
/// not exact to the last bit).
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => x == y || (x - y).abs() <= 1e-15 * x.abs().max(y.abs()),
            _ => x == y,
        },
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

#[test]
fn edge_observation_hash_is_the_jazzy_generators() {
    let tmp = tempfile::tempdir().unwrap();
    let out = python(&[
        &check_script(),
        "typehash",
        &format!("{ROOT}/msg/EdgeObservation.msg"),
        tmp.path().to_str().unwrap(),
    ]);
    let hash = out
        .lines()
        .find_map(|l| l.strip_prefix("HASH "))
        .unwrap_or_else(|| panic!("no hash in:\n{out}"));
    assert_eq!(hash, EdgeObservation::type_hash());
}

#[test]
fn embedded_msg_texts_and_hashes_are_the_installed_jazzy_ones() {
    let prefix = python(&["-c", "import sys; print(sys.prefix)"]);
    let share = FsPath::new(prefix.trim()).join("share");
    let golden = include_str!("data/rihs01_hashes_jazzy.txt");
    let mut checked = 0;
    for line in golden.lines() {
        let (type_name, _) = line.split_once(' ').unwrap();
        let (pkg, ty) = msgdef::split_type_name(type_name).unwrap();
        let installed = std::fs::read_to_string(share.join(format!("{pkg}/msg/{ty}.msg")))
            .unwrap_or_else(|e| panic!("{type_name}: {e}"));
        assert_eq!(msg_text(pkg, ty).unwrap(), installed, "{type_name}");
        let json: Value = serde_json::from_str(
            &std::fs::read_to_string(share.join(format!("{pkg}/msg/{ty}.json"))).unwrap(),
        )
        .unwrap();
        let lookup = |p: &str, t: &str| msg_text(p, t).map(str::to_owned);
        assert_eq!(
            msgdef::type_description(type_name, &lookup)
                .unwrap()
                .rihs01(),
            json["type_hashes"][0]["hash_string"].as_str().unwrap(),
            "{type_name}"
        );
        checked += 1;
    }
    assert_eq!(checked, 25);
}
