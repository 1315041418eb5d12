//! The sample bag of `bags/` replayed through the nodes: `edge_servo play bags/sample --clock`
//! feeds the recorded camera and joint states to `edge_extractor` and `impedance_trajectory`
//! (both with `use_sim_time`), `edge_servo record` records what they publish, and that is
//! compared with `bags/sample_expected` (and with what `simulate` computed in `bags/sample`).
//! `scripts/regenerate-sample-bag.sh` regenerates both bags the same way.
//!
//! Edges must be the same for every image (the same core, the same image, the same joint
//! states around the exposure). The trajectories depend on which observation was the newest
//! at each cycle, which over DDS in real time can differ by a cycle from one run to the next,
//! so they must agree at most cycles and stay close at all.
//!
//! ROS_DOMAIN_ID `common::domains::SAMPLE_BAG` on the loopback interface.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use edge_servo::bag::BagReader;
use edge_servo::ros::msg::{EdgeObservation, JointTrajectory};

mod common;

use common::domains::SAMPLE_BAG;
use common::process::Running;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// How far an edge point of the replay may be from the same image's point in the expected
/// replay and in simulate [m] (the README's figure).
const EDGE_TOLERANCE: f64 = 1e-9;

fn bin(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_edge_servo"))
        .parent()
        .unwrap()
        .join(name)
}

fn command(name: &str) -> Command {
    let mut c = Command::new(bin(name));
    c.env("ROS_DOMAIN_ID", SAMPLE_BAG.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("EDGE_SERVO_SHARE", ROOT)
        .stdin(Stdio::null());
    c
}

fn spawn(c: &mut Command) -> Running {
    Running::spawn(c.stdout(Stdio::null()))
}

/// What the nodes publish when `bags/sample` is played into them, recorded into `out`.
fn replay(out: &Path) {
    let _extractor =
        spawn(command("edge_extractor").args(["--ros-args", "-p", "use_sim_time:=true"]));
    let _trajectory =
        spawn(command("impedance_trajectory").args(["--ros-args", "-p", "use_sim_time:=true"]));
    let mut record = spawn(
        command("edge_servo")
            .arg("record")
            .arg("--quiet")
            .arg("--use-sim-time")
            .arg("--out")
            .arg(out)
            .args(["/edge_servo/edge", "/edge_servo/desired_trajectory"]),
    );
    // The recorder must have matched the nodes' (volatile) writers before their first message.
    std::thread::sleep(Duration::from_secs(3));
    let played = command("edge_servo")
        .arg("play")
        .arg(Path::new(ROOT).join("bags/sample"))
        .args([
            "--clock",
            // At half speed a stall of the player (130 ms seen under load) bunches half as many
            // cycles of joint states and images, whose order decides which cycle an image shapes.
            "--rate",
            "0.5",
            "--wait-for-subscribers=10",
            "--quiet",
            "--topics",
        ])
        .args(["/joint_states", "/camera/image_raw", "/camera/camera_info"])
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&played.stdout);
    assert!(
        played.status.success(),
        "play:\n{report}\n{}",
        String::from_utf8_lossy(&played.stderr)
    );
    eprintln!("{report}");
    // The last image's edge and trajectory on their way to the recorder.
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(record.stop(), Some(0), "record failed");
}

fn stamp_ns(h: &edge_servo::ros::msg::Header) -> i64 {
    h.stamp.to_nanos()
}

/// The bag's edge observations by exposure stamp.
fn edges(bag: &Path) -> BTreeMap<i64, EdgeObservation> {
    let reader = BagReader::open(bag).unwrap();
    assert!(
        reader.is_complete(),
        "{}: {:?}",
        bag.display(),
        reader.damage()
    );
    reader
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic.name == "/edge_servo/edge")
        .map(|m| {
            let o: EdgeObservation = m.decode().unwrap();
            (stamp_ns(&o.header), o)
        })
        .collect()
}

/// The bag's desired trajectories by stamp (the last one of a stamp: a replan on a new
/// observation replaces the cycle's trajectory).
fn trajectories(bag: &Path) -> BTreeMap<i64, JointTrajectory> {
    let reader = BagReader::open(bag).unwrap();
    let mut out = BTreeMap::new();
    for m in reader.messages().map(|m| m.unwrap()) {
        if m.topic.name == "/edge_servo/desired_trajectory" {
            let t: JointTrajectory = m.decode().unwrap();
            out.insert(stamp_ns(&t.header), t);
        }
    }
    out
}

fn edge_difference(a: &EdgeObservation, b: &EdgeObservation) -> f64 {
    if a.valid != b.valid || a.points.len() != b.points.len() {
        return f64::INFINITY;
    }
    a.points
        .iter()
        .zip(&b.points)
        .map(|(p, q)| {
            (p.x - q.x)
                .abs()
                .max((p.y - q.y).abs())
                .max((p.z - q.z).abs())
        })
        .fold(0.0, f64::max)
}

/// Largest joint position difference over the trajectories' points [rad]; infinite unless
/// both have the same joints, the same number of points and the same time_from_start at each
/// (a trajectory cut short or retimed is a different trajectory, not a close one).
fn trajectory_difference(a: &JointTrajectory, b: &JointTrajectory) -> f64 {
    if a.joint_names != b.joint_names
        || a.points.is_empty()
        || a.points.len() != b.points.len()
        || a.points.iter().zip(&b.points).any(|(p, q)| {
            p.time_from_start != q.time_from_start || p.positions.len() != q.positions.len()
        })
    {
        return f64::INFINITY;
    }
    a.points
        .iter()
        .zip(&b.points)
        .map(|(p, q)| max_joint_difference(&p.positions, &q.positions))
        .fold(0.0, f64::max)
}

struct Agreement {
    expected: usize,
    matched: usize,
    same: usize,
    max_difference: f64,
    differences: Vec<f64>,
    /// The first messages that differ, described.
    unlike: Vec<String>,
}

impl Agreement {
    /// The `q`-quantile of the differences (0.5: the median).
    fn quantile(&self, q: f64) -> f64 {
        let mut d = self.differences.clone();
        d.sort_by(f64::total_cmp);
        let i = ((d.len() as f64 * q) as usize).min(d.len().saturating_sub(1));
        d.get(i).copied().unwrap_or(f64::NAN)
    }
}

fn agreement<T>(
    expected: &BTreeMap<i64, T>,
    got: &BTreeMap<i64, T>,
    difference: impl Fn(&T, &T) -> f64,
    describe: impl Fn(&T, &T) -> String,
    tolerance: f64,
) -> Agreement {
    let mut a = Agreement {
        expected: expected.len(),
        matched: 0,
        same: 0,
        max_difference: 0.0,
        differences: Vec::new(),
        unlike: Vec::new(),
    };
    for (stamp, e) in expected {
        if let Some(g) = got.get(stamp) {
            a.matched += 1;
            let d = difference(e, g);
            if d <= tolerance {
                a.same += 1;
            } else if a.unlike.len() < 5 {
                a.unlike.push(format!("stamp {stamp}: {}", describe(e, g)));
            }
            a.max_difference = a.max_difference.max(d);
            a.differences.push(d);
        }
    }
    a
}

#[test]
fn the_sample_bag_replays_through_the_nodes_as_expected() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("replayed");
    replay(&out);
    let sample = Path::new(ROOT).join("bags/sample");
    let expected = Path::new(ROOT).join("bags/sample_expected");
    // Recorded with --use-sim-time: log times are the bag's /clock, not the wall clock.
    let end = BagReader::open(&sample).unwrap().end_time_ns().unwrap();
    let replayed = BagReader::open(&out).unwrap();
    for m in replayed.messages().map(|m| m.unwrap()) {
        assert!(
            m.log_time_ns <= end,
            "log time {} after {end}",
            m.log_time_ns
        );
    }
    assert!(replayed.end_time_ns().unwrap() > end / 2);
    // The sample, the expected and the replayed bag decode in the Python readers too.
    for bag in [&sample, &expected, &out] {
        common::python_readers_agree(bag);
    }
    let (got_edges, got_trajectories) = (edges(&out), trajectories(&out));
    let mut results = Vec::new();
    for (what, reference) in [("expected", &expected), ("simulate", &sample)] {
        let e = agreement(
            &edges(reference),
            &got_edges,
            edge_difference,
            |a, b| {
                format!(
                    "valid {} vs {}, {} vs {} points, reason {:?} vs {:?}",
                    a.valid,
                    b.valid,
                    a.points.len(),
                    b.points.len(),
                    a.reason,
                    b.reason
                )
            },
            EDGE_TOLERANCE,
        );
        let t = agreement(
            &trajectories(reference),
            &got_trajectories,
            trajectory_difference,
            |a, b| format!("{:.3e} rad", trajectory_difference(a, b)),
            1e-9,
        );
        eprintln!(
            "against {what}: edges {}/{} matched, {} the same, max difference {:.3e} m; \
             trajectories {}/{} matched, {} the same, difference median {:.3e} p75 {:.3e} \
             p90 {:.3e} p99 {:.3e} max {:.3e} rad",
            e.matched,
            e.expected,
            e.same,
            e.max_difference,
            t.matched,
            t.expected,
            t.same,
            t.quantile(0.5),
            t.quantile(0.75),
            t.quantile(0.9),
            t.quantile(0.99),
            t.max_difference
        );
        results.push((what, e, t));
    }
    for (what, e, t) in &results {
        // Every image gives the same edge as in the expected replay and in simulate, to
        // EDGE_TOLERANCE (the README states it; measured 0 and 4.4e-16 m).
        assert!(e.expected > 50, "{what}: {} edges", e.expected);
        assert_eq!(e.matched, e.expected, "{what}: edges missing");
        assert_eq!(e.same, e.matched, "{what}: edges differ: {:?}", e.unlike);
        // A trajectory for (nearly) every cycle; a lost one is a lost sample over DDS.
        assert!(t.expected > 100, "{what}: {} trajectories", t.expected);
        assert!(
            t.matched * 100 >= t.expected * 95,
            "{what}: trajectories missing"
        );
    }
    // Against another replay and against simulate: the same path at most cycles. Which
    // cycle an observation shapes depends on when it arrives: simulate takes it at the first
    // cycle after it is ready, a node replans the current cycle on arrival, and an image
    // published 2 ms before a joint state may, a little late over DDS, shape the next cycle
    // instead: that trajectory is then about one cycle's motion off. So: 90 % of the cycles to
    // 1 mrad (0.6 mm at the tool), half to 0.1 mrad, and none further off than one cycle's
    // motion (the largest joint step between two points of the expected trajectories) plus
    // 1 mrad. Measured 2026-12-17 (`cargo test --release --test sample_bag -- --nocapture`):
    // against the expected replay median 1.2e-5, p90 6.0e-5, max 1.3e-3 rad; against simulate
    // median 3e-8, p90 5.1e-6, max 5.1e-5 rad; one cycle's motion as printed below.
    let one_cycle = trajectories(&expected)
        .values()
        .flat_map(|t| {
            t.points
                .windows(2)
                .map(|w| max_joint_difference(&w[0].positions, &w[1].positions))
        })
        .fold(0.0, f64::max);
    eprintln!("one cycle's motion: at most {one_cycle:.3e} rad");
    assert!(
        one_cycle > 1e-3,
        "the sample does not move: {one_cycle} rad"
    );
    for (what, _, t) in &results {
        let p90 = t.quantile(0.9);
        assert!(
            p90 < 1e-3,
            "{what}: 90 % of the cycles within {p90:.3e} rad"
        );
        assert!(
            t.quantile(0.5) < 1e-4,
            "{what}: median {:.3e} rad",
            t.quantile(0.5)
        );
        assert!(
            t.max_difference < one_cycle + 1e-3,
            "{what}: {:.3e} rad, more than one cycle's motion ({one_cycle:.3e} rad) and 1 mrad: {:?}",
            t.max_difference,
            t.unlike
        );
    }
}

/// Largest joint difference between two joint vectors [rad].
fn max_joint_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
