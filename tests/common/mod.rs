//! What several integration tests share (each test binary uses a part of it).
#![allow(dead_code)]

pub mod cell;
pub mod domains;
pub mod launch;
pub mod process;
pub mod python;

use std::path::{Path, PathBuf};

use edge_servo::bag::BagReader;
use edge_servo::ros::msg::{Image, JointState};
use serde_json::Value;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The colcon install space of `scripts/colcon-build.sh`: `$EDGE_SERVO_COLCON_INSTALL`, else
/// `<repo>/target/colcon_ws/install`; `None` when the tests that need it are skipped on purpose
/// (`EDGE_SERVO_SKIP_COLCON=1`, each skip counted by [`skip`]). Without one it fails and says
/// how to make it.
pub fn colcon_install() -> Option<PathBuf> {
    if std::env::var_os("EDGE_SERVO_SKIP_COLCON").is_some_and(|v| v == "1") {
        // libtest names the thread of a test after it.
        let test = std::thread::current().name().unwrap_or("colcon").to_owned();
        skip(&test, "EDGE_SERVO_SKIP_COLCON=1");
        return None;
    }
    let dir = std::env::var_os("EDGE_SERVO_COLCON_INSTALL")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(ROOT).join("target/colcon_ws/install"));
    let marker = dir.join("edge_servo/lib/edge_servo/edge_extractor");
    assert!(
        dir.join("setup.bash").is_file() && marker.is_file(),
        "no colcon install of edge_servo at {}: run scripts/colcon-build.sh [WORKSPACE] \
         (scripts/test.sh does), or point EDGE_SERVO_COLCON_INSTALL at WORKSPACE/install; \
         EDGE_SERVO_SKIP_COLCON=1 skips these tests",
        dir.display()
    );
    Some(dir)
}

/// Records that `test` did not run because this machine lacks what it needs (`why`: a tool, a
/// permission, an install skipped on purpose). It writes `SKIPPED <test>: <why>` to the
/// process's stderr directly, past the harness's capture, so that it shows in a passing run,
/// and appends the line to the file `$EDGE_SERVO_SKIP_LOG` when set: `scripts/test.sh` counts
/// and lists the skips at its end. With `EDGE_SERVO_NO_SKIPS=1` (set by `.ci/run`: CI runs
/// everything) it panics instead, so a skip fails the run.
pub fn skip(test: &str, why: &str) {
    use std::io::Write;
    let line = format!("SKIPPED {test}: {why}");
    if std::env::var("EDGE_SERVO_NO_SKIPS").is_ok_and(|v| v == "1") {
        panic!("{line} (EDGE_SERVO_NO_SKIPS=1: every test must run here)");
    }
    let _ = writeln!(std::io::stderr(), "{line}");
    if let Some(log) = std::env::var_os("EDGE_SERVO_SKIP_LOG") {
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .unwrap_or_else(|e| panic!("EDGE_SERVO_SKIP_LOG {log:?}: {e}"));
        writeln!(file, "{line}").unwrap_or_else(|e| panic!("EDGE_SERVO_SKIP_LOG {log:?}: {e}"));
    }
}

/// The bag as mcap-ros2-support and rosbags decode it agrees with ours: each message's topic,
/// log time and header stamp.
pub fn python_readers_agree(bag: &Path) {
    let reader = BagReader::open(bag).unwrap();
    let ours: Vec<Value> = reader
        .messages()
        .map(|m| m.unwrap())
        .map(|m| {
            let stamp = match m.topic.type_name.as_str() {
                "sensor_msgs/msg/Image" => {
                    Value::from(m.decode::<Image>().unwrap().header.stamp.to_nanos())
                }
                "sensor_msgs/msg/JointState" => {
                    Value::from(m.decode::<JointState>().unwrap().header.stamp.to_nanos())
                }
                _ => Value::Null,
            };
            serde_json::json!([m.topic.name, m.log_time_ns, stamp])
        })
        .collect();
    let out = python::venv_command(None)
        .arg(format!("{ROOT}/tests/python/bag_check.py"))
        .arg("summary")
        .arg(bag)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "bag_check.py summary {}:\n{stdout}\n{}",
        bag.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let theirs: Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    for reader in ["mcap_ros2", "rosbags"] {
        let got = theirs[reader].as_array().unwrap();
        assert_eq!(got.len(), ours.len(), "{reader}: message count");
        let mut sorted_ours = ours.clone();
        let mut sorted_got = got.clone();
        // Same log time on two topics: the readers may order them differently.
        let key = |v: &Value| (v[1].as_u64().unwrap(), v[0].as_str().unwrap().to_owned());
        sorted_ours.sort_by_key(key);
        sorted_got.sort_by_key(key);
        for (o, g) in sorted_ours.iter().zip(&sorted_got) {
            assert_eq!(o[0], g[0], "{reader}");
            assert_eq!(o[1], g[1], "{reader}");
            if !o[2].is_null() {
                assert_eq!(o[2], g[2], "{reader}: stamp of {o}");
            }
        }
    }
}

/// A node's `/diagnostics` status as a peer printed it (`{"level", "message", "values": {key:
/// text}}`), decoded into the node's typed report (`edge_servo::nodes::*Diagnostics`), the
/// struct the node itself serialised: a renamed or missing value fails here, not as a zero.
pub fn typed<T: serde::de::DeserializeOwned>(status: &Value) -> T {
    use edge_servo::ros::msg::{DiagnosticStatus, KeyValue};
    let values = status["values"]
        .as_object()
        .unwrap_or_else(|| panic!("no values in the status {status}"))
        .iter()
        .map(|(key, v)| KeyValue {
            key: key.clone(),
            value: v.as_str().map_or_else(|| v.to_string(), str::to_owned),
        })
        .collect();
    let s = DiagnosticStatus {
        values,
        ..Default::default()
    };
    s.decode()
        .unwrap_or_else(|| panic!("{status} is not a {}", std::any::type_name::<T>()))
}
