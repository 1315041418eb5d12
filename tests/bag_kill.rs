//! A recorder killed with SIGKILL (kill -9) in the middle of writing: its bag has no
//! metadata.yaml and no summary, yet reads up to its last closed chunk, and `repair` makes it
//! complete.
//!
//! The test binary runs itself as the recorder: `recorder_child` writes only when
//! `EDGE_SERVO_KILL_TEST_DIR` is set.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use anyhow::Context;
use edge_servo::bag::{repair, BagReader, BagWriter, BagWriterOptions, TopicSpec};
use edge_servo::ros::msg::Float64MultiArray;

const ENV: &str = "EDGE_SERVO_KILL_TEST_DIR";
const T0: u64 = 1_700_000_000_000_000_000;

/// The recorder: message k (k = 0, 1, ...) carries k and is logged at T0 + k ms; chunks
/// close every 10 ms of log time. Prints k after writing it. Runs until killed.
#[test]
fn recorder_child() -> anyhow::Result<()> {
    let Ok(dir) = std::env::var(ENV) else {
        return Ok(()); // not the child
    };
    let options = BagWriterOptions {
        chunk_interval_ns: 10_000_000,
        ..BagWriterOptions::default()
    };
    let mut bag = BagWriter::create(&dir, options).context("create")?;
    let topic = bag.add_topic(TopicSpec::of::<Float64MultiArray>("/counter", vec![]))?;
    for k in 0u64.. {
        let m = Float64MultiArray {
            data: vec![k as f64],
            ..Default::default()
        };
        let t = T0 + k * 1_000_000;
        bag.write_message(topic, t, t, &m)?;
        println!("{k}");
        std::thread::sleep(std::time::Duration::from_micros(300));
    }
    unreachable!()
}

#[test]
fn a_bag_of_a_killed_recorder_reads_and_repairs() -> anyhow::Result<()> {
    if std::env::var(ENV).is_ok() {
        return Ok(());
    }
    let tmp = tempfile::tempdir()?;
    let dir = tmp.path().join("killed");
    let mut child = Command::new(std::env::current_exe()?)
        .args([
            "--exact",
            "recorder_child",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(ENV, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("run the recorder")?;
    let stdout = child.stdout.take().context("stdout")?;
    let mut written = 0u64;
    for line in BufReader::new(stdout).lines() {
        if let Ok(k) = line?.trim().parse::<u64>() {
            written = k + 1;
            if written >= 300 {
                break;
            }
        }
    }
    child.kill().context("SIGKILL the recorder")?; // SIGKILL on Unix
    child.wait()?;
    assert!(written >= 300, "the recorder stopped early at {written}");
    assert!(!dir.join("metadata.yaml").exists());

    let reader = BagReader::open(&dir)?;
    assert!(!reader.is_complete());
    let values: Vec<u64> = reader
        .messages()
        .map(|m| -> anyhow::Result<u64> {
            let m = m?;
            let v: Float64MultiArray = m.decode()?;
            Ok(v.data[0] as u64)
        })
        .collect::<Result<_, _>>()?;
    // A prefix of what was written, in order, losing at most the open chunk (10 messages)
    // plus what was written after the last line the test read.
    let n = values.len() as u64;
    assert_eq!(values, (0..n).collect::<Vec<_>>());
    assert!(n + 12 >= written, "read {n} of at least {written}");
    let damage = &reader.damage()[0];
    assert!(damage.file.ends_with("killed_0.mcap"), "{damage}");
    assert!(damage.offset.is_some(), "{damage}");

    let report = repair(&dir)?;
    assert!(report.files[0].rewritten);
    assert_eq!(report.files[0].message_count, n);
    let repaired = BagReader::open(&dir)?;
    assert!(repaired.is_complete(), "{:?}", repaired.damage());
    assert_eq!(repaired.message_count(), report.files[0].message_count);
    let m = repaired.metadata_yaml().context("metadata.yaml")?;
    assert_eq!(
        m.topics_with_message_count[0].topic_metadata.name,
        "/counter"
    );
    assert_eq!(m.ros_distro, "jazzy");
    Ok(())
}
