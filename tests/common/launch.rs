//! `edge_servo launch` runs for the integration tests, and what they check in them: the
//! commands by the tick they answered, the diagnostics, the guard's bound, the exits.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use super::cell::fresh_domain;
use edge_servo::bag::BagReader;
use edge_servo::cell::{source_share_dir, CellConfig};
use edge_servo::config::JointFeedforwardConfig;
use edge_servo::kinematics::JointVector;
use edge_servo::metrics::Metrics;
use edge_servo::nodes::joint_feedforward::CommandStage;
use edge_servo::ros::convert::JointOrder;
use edge_servo::ros::msg::{DiagnosticArray, Float64MultiArray};
use edge_servo::ros::topics;
use edge_servo::sim::{self, NoObserver, SimulationSetup};
use serde_json::Value;

pub const T0: f64 = 0.012;

/// One `edge_servo launch` run: its output directory, metrics, launch.json and stdout.
pub struct Run {
    pub dir: PathBuf,
    pub metrics: Metrics,
    pub launch: Value,
    pub stdout: String,
}

/// `edge_servo launch --trace` of `passes` passes into `dir`, on a fresh domain on the loopback.
pub fn launch(dir: &Path, passes: usize, faults: Option<&str>) -> Run {
    launch_with(dir, passes, faults, &[], |cmd| {
        cmd.env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    })
}

/// As [`launch`], started through `wrapper` (a program and its arguments before
/// `edge_servo`, such as `ip netns exec NS`; none if empty), the command given to `adjust`
/// before it runs (more arguments, the environment).
pub fn launch_with(
    dir: &Path,
    passes: usize,
    faults: Option<&str>,
    wrapper: &[String],
    adjust: impl FnOnce(&mut Command),
) -> Run {
    let exe = env!("CARGO_BIN_EXE_edge_servo");
    let mut cmd = match wrapper {
        [program, args @ ..] => {
            let mut c = Command::new(program);
            c.args(args).arg(exe);
            c
        }
        [] => Command::new(exe),
    };
    cmd.arg("launch")
        .env("ROS_DOMAIN_ID", fresh_domain().to_string());
    adjust(&mut cmd);
    cmd.args(["--quiet", "--no-compare", "--trace", "--passes"])
        .arg(passes.to_string())
        .arg("--out")
        .arg(dir);
    if let Some(f) = faults {
        cmd.args(["--faults", f]);
    }
    let out = cmd.output().expect("edge_servo launch runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "launch {faults:?} failed:\n{stdout}\n{}\nthe nodes' last diagnostics:\n{}",
        String::from_utf8_lossy(&out.stderr),
        last_diagnostics(&dir.join("bag"))
    );
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
    Run {
        dir: dir.to_path_buf(),
        metrics: serde_json::from_str(&read("metrics.json")).unwrap(),
        launch: serde_json::from_str(&read("launch.json")).unwrap(),
        stdout,
    }
}

/// The last status of each node in a bag, and each status's first ERROR or WARN, for a failure
/// message.
pub fn last_diagnostics(bag: &Path) -> String {
    let Ok(reader) = BagReader::open(bag) else {
        return format!("(no bag at {})", bag.display());
    };
    let mut last = std::collections::BTreeMap::new();
    let mut problems = std::collections::BTreeMap::new();
    for m in reader.messages().flatten() {
        if m.topic.name == topics::DIAGNOSTICS {
            if let Ok(d) = m.decode::<DiagnosticArray>() {
                for s in d.status {
                    let line = format!("[{}] {} {:?}", s.level, s.message, s.values);
                    if s.level > 0 {
                        problems
                            .entry(s.name.clone())
                            .or_insert_with(|| line.clone());
                    }
                    last.insert(s.name, line);
                }
            }
        }
    }
    format!("last: {last:#?}\nfirst problems: {problems:#?}")
}

/// A directory of its own for a run, kept after the test (for its logs and bag).
pub fn run_dir(group: &str, name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(group)
        .join(name.replace([':', '@', '+', ','], "_"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn simulate(passes: usize, faults: &str) -> Metrics {
    let mut setup = SimulationSetup::load(&source_share_dir(), &[], &[], passes, 0.003).unwrap();
    setup.faults = faults.parse().unwrap();
    sim::run(&setup, &source_share_dir(), &mut NoObserver)
        .unwrap()
        .metrics
}

/// The guard's bound per joint [rad/s^2], from the shipped parameters.
pub fn guard_bound() -> JointVector {
    let share = source_share_dir();
    let config: JointFeedforwardConfig =
        edge_servo::config::load(&share, "joint_feedforward", &[], &[]).unwrap();
    let cell = CellConfig::from_share_dir(&share).unwrap();
    CommandStage::new(
        &config.command,
        &config.gains,
        &cell.model.joint_names(),
        &cell.limits.max_acceleration,
    )
    .unwrap()
    .guard_bound_acceleration()
}

/// One status of `/diagnostics`: node, level, message.
pub type Status = (String, u8, String);

/// The commands `joint_feedforward` sent, each with the stamp of the tick it answered [ns]
/// (from its timing trace: a `command` event right after each publish, matched on the publish
/// time), and every status of `/diagnostics` (node, level, message).
pub fn bag_contents(run: &Run) -> (Vec<(i64, JointVector)>, Vec<Status>) {
    let order = JointOrder::new(
        CellConfig::from_share_dir(source_share_dir())
            .unwrap()
            .model
            .joint_names(),
    );
    // (wall time of the publish [ns], tick stamp [ns])
    let trace = std::fs::read_to_string(run.dir.join("trace").join("joint_feedforward.csv"))
        .expect("the command stage's trace");
    let mut ticks: Vec<(i64, i64)> = trace
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f.first() == Some(&"command")).then(|| (f[1].parse().unwrap(), f[2].parse().unwrap()))
        })
        .collect();
    ticks.sort();
    let reader = BagReader::open(run.dir.join("bag")).unwrap();
    let (mut commands, mut statuses) = (Vec::new(), Vec::new());
    for m in reader.messages() {
        let m = m.unwrap();
        if m.topic.name == topics::COMMANDS {
            let msg: Float64MultiArray = m.decode().unwrap();
            let sent = m.publish_time_ns as i64;
            let i = ticks.partition_point(|t| t.0 < sent);
            let nearest = [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|j| ticks.get(j))
                .min_by_key(|t| (t.0 - sent).abs())
                .filter(|t| (t.0 - sent).abs() < 2_000_000);
            if let Some(&(_, tick)) = nearest {
                commands.push((tick, order.command(&msg.data).unwrap()));
            }
        } else if m.topic.name == topics::DIAGNOSTICS {
            let msg: DiagnosticArray = m.decode().unwrap();
            for s in msg.status {
                statuses.push((s.name.clone(), s.level, s.message.clone()));
            }
        }
    }
    commands.sort_by_key(|c| c.0);
    (commands, statuses)
}

/// Every second difference over the commands of three consecutive ticks stays within the bound.
pub fn assert_within_guard(commands: &[(i64, JointVector)], bound: &JointVector, what: &str) {
    let cycle = (T0 * 1e9).round() as i64;
    let next = |a: i64, b: i64| (b - a - cycle).abs() < 1000;
    let mut checked = 0;
    for w in commands.windows(3) {
        if next(w[0].0, w[1].0) && next(w[1].0, w[2].0) {
            let a = (w[2].1 - 2.0 * w[1].1 + w[0].1).abs() / (T0 * T0);
            for j in 0..6 {
                assert!(
                    a[j] <= bound[j] * (1.0 + 1e-9),
                    "{what}: joint {j} stepped {} rad/s^2 at the tick {} ns, the guard's bound is {}",
                    a[j],
                    w[2].0,
                    bound[j]
                );
            }
            checked += 1;
        }
    }
    assert!(
        checked > 100,
        "{what}: only {checked} triples of consecutive ticks"
    );
}

pub fn exits_clean(run: &Run, what: &str) {
    for (node, code) in run.launch["exits"].as_object().unwrap() {
        assert_eq!(
            code,
            &Value::from(0),
            "{what}: {node} did not exit 0\n{}",
            run.stdout
        );
    }
}

/// A counter of the launch's report (`launch.json`); a part or key it lacks fails the test, so
/// a renamed counter cannot pass as zero.
pub fn counter(run: &Run, part: &str, key: &str) -> u64 {
    run.launch["report"][part][key]
        .as_u64()
        .unwrap_or_else(|| panic!("launch.json has no report.{part}.{key}:\n{}", run.launch))
}
