//! The nodes as separate processes on DDS, with real ROS 2 Jazzy (rclpy on Fast DDS, from the
//! venv of `scripts/setup-python.sh`) on the other side, doing what a user does with
//! `ros2 topic pub/echo`, `ros2 param` and `ros2 node list` (`tests/python/cell_peer.py`).
//! Every test has its own ROS_DOMAIN_ID and stays on the loopback interface; they run one at a
//! time so that timing on a 2-core machine stays sane.

use std::sync::Mutex;
use std::time::Duration;

mod common;

use common::cell::Cell;
use common::domains::NODES_RCLPY;
use common::typed;
use edge_servo::cell::{source_share_dir, CellConfig};
use edge_servo::nodes::edge_extractor::EdgeExtractorDiagnostics;
use edge_servo::nodes::impedance_trajectory::ImpedanceTrajectoryDiagnostics;
use edge_servo::nodes::sim_joint_state::SimJointStateDiagnostics;
use edge_servo::trajectory::Mode;
use serde_json::Value;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Runs the rclpy peer; its JSON answer.
fn peer(domain: u16, args: &[&str]) -> Value {
    common::python::venv_python("cell_peer.py", args, Some(domain))
}

fn start_joints() -> String {
    let cell = CellConfig::from_share_dir(source_share_dir()).unwrap();
    serde_json::to_string(&cell.start.as_slice()).unwrap()
}

fn diag<'a>(seen: &'a Value, node: &str) -> &'a Value {
    &seen["diagnostics"][node]
}

#[test]
fn rclpy_sees_every_node_its_joint_states_and_diagnostics() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[0];
    let mut cell = Cell::new(domain);
    for node in [
        "sim_joint_state",
        "sim_camera",
        "edge_extractor",
        "impedance_trajectory",
        "joint_feedforward",
    ] {
        cell.start(node, &[]);
    }
    let names = "sim_joint_state,sim_camera,edge_extractor,impedance_trajectory,joint_feedforward";
    let seen = peer(domain, &["watch", "--seconds", "15", "--nodes", names]);
    for node in names.split(',') {
        assert!(
            seen["nodes"].as_array().unwrap().iter().any(|n| n == node),
            "{node} not in the graph: {seen}"
        );
        assert!(
            diag(&seen, node).is_object(),
            "no diagnostics from {node}: {seen}"
        );
    }
    assert!(seen["joint_states"].as_u64().unwrap() > 50, "{seen}");
    // Each node logs to /rosout (at least its start, or a later message).
    let rosout = seen["rosout"].as_object().unwrap();
    assert!(!rosout.is_empty(), "nothing on /rosout: {seen}");
    assert!(
        rosout
            .keys()
            .all(|k| names.split(',').any(|n| k.ends_with(n))),
        "{rosout:?}"
    );
    assert_eq!(
        seen["joint_names"],
        serde_json::json!(["joint_a1", "joint_a2", "joint_a3", "joint_a4", "joint_a5", "joint_a6"])
    );
    assert_eq!(seen["stamps_increase"], true);
    // Every node leaves cleanly on SIGINT.
    for (node, code) in cell.stop() {
        assert_eq!(code, Some(0), "{node} did not exit cleanly");
    }
}

#[test]
fn rclpy_feeds_images_and_joint_states_and_echoes_trajectories_and_commands() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[1];
    let mut cell = Cell::new(domain);
    cell.start("edge_extractor", &[])
        .start("impedance_trajectory", &[])
        .start("joint_feedforward", &[]);
    let joints = start_joints();
    let seen = peer(domain, &["feed", "--joints", &joints, "--seconds", "6"]);
    assert!(seen["trajectories"].as_u64().unwrap() > 100, "{seen}");
    assert!(
        seen["trajectory_points"].as_u64().unwrap() >= 16,
        "at least n_d + 1 points: {seen}"
    );
    assert_eq!(seen["trajectory_joint_names"][0], "joint_a1");
    assert!(seen["commands"].as_u64().unwrap() > 100, "{seen}");
    let command = seen["command"].as_array().unwrap();
    assert_eq!(command.len(), 6);
    assert!(command
        .iter()
        .all(|v| v.as_f64().is_some_and(f64::is_finite)));
    let extractor = diag(&seen, "edge_extractor");
    let ex: EdgeExtractorDiagnostics = typed(extractor);
    assert!(ex.counters.observations_valid > 20, "{extractor}");
    let trajectory = diag(&seen, "impedance_trajectory");
    let it: ImpedanceTrajectoryDiagnostics = typed(trajectory);
    assert!(it.node.observations > 20, "{trajectory}");
}

#[test]
fn rclpy_lists_gets_and_sets_parameters_and_gets_refusals_with_reasons() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[2];
    let mut cell = Cell::new(domain);
    cell.start("impedance_trajectory", &["-p", "method:=impedance"]);
    let seen = peer(
        domain,
        &[
            "params",
            "--node",
            "/impedance_trajectory",
            "--set",
            "D=[0.2, 0.0, 0.0]",
            "--set",
            "M=[0.01, 0.0, 0.0]",
            "--set",
            "D=[-1.0, 0.0, 0.0]",
            "--set",
            "method=\"fast\"",
            "--set",
            "n_i=40",
        ],
    );
    let names: Vec<&str> = seen["names"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for want in [
        "method",
        "E",
        "D",
        "M",
        "s_r",
        "n_i",
        "n_d",
        "cycle_time",
        "use_sim_time",
    ] {
        assert!(names.contains(&want), "{want} not listed: {names:?}");
    }
    // -p reached the node, the file's values the rest.
    assert_eq!(seen["values"]["method"], "impedance");
    assert_eq!(seen["values"]["D"], serde_json::json!([0.06, 0.0, 0.0]));
    let sets = seen["sets"].as_array().unwrap();
    assert_eq!(sets[0]["successful"], true, "{seen}");
    assert_eq!(sets[1]["successful"], true, "{seen}");
    assert_eq!(sets[2]["successful"], false);
    assert!(
        sets[2]["reason"].as_str().unwrap().contains("D[0]"),
        "{seen}"
    );
    assert_eq!(sets[3]["successful"], false);
    assert!(
        sets[3]["reason"].as_str().unwrap().contains("fast"),
        "{seen}"
    );
    assert_eq!(sets[4]["successful"], false);
    assert!(
        sets[4]["reason"].as_str().unwrap().contains("start-up"),
        "{seen}"
    );
    // The refused values changed nothing.
    assert_eq!(seen["after"]["D"], serde_json::json!([0.2, 0.0, 0.0]));
    assert_eq!(seen["after"]["n_i"], 25);
}

#[test]
fn faults_show_in_diagnostics_and_stop_the_motion_or_the_commands() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let joints = start_joints();
    // Joint states stop: joint_feedforward stops commanding.
    {
        let domain = NODES_RCLPY[3];
        let mut cell = Cell::new(domain);
        cell.start("edge_extractor", &[])
            .start("impedance_trajectory", &[])
            .start("joint_feedforward", &[]);
        let seen = peer(
            domain,
            &[
                "feed",
                "--joints",
                &joints,
                "--seconds",
                "7",
                "--stop-joints-after",
                "4",
            ],
        );
        assert!(seen["commands"].as_u64().unwrap() > 50, "{seen}");
        assert!(
            seen["commands_after_joint_states_stopped"]
                .as_u64()
                .unwrap()
                <= 3,
            "{seen}"
        );
        let ff = diag(&seen, "joint_feedforward");
        assert_eq!(ff["level"], 2, "{ff}");
        assert!(
            ff["message"]
                .as_str()
                .unwrap()
                .contains("joint states stopped"),
            "{ff}"
        );
    }
    // Images stop: the trajectory goes on to the end of the horizon, then stops.
    {
        let domain = NODES_RCLPY[4];
        let mut cell = Cell::new(domain);
        cell.start("edge_extractor", &[])
            .start("impedance_trajectory", &["-p", "start_delay:=0.0"]);
        let seen = peer(
            domain,
            &[
                "feed",
                "--joints",
                &joints,
                "--seconds",
                "8",
                "--stop-images-after",
                "4",
                // The joint states follow the trajectory (no command stage here): the robot
                // follows until the images stop, so the supervision does not re-synchronise.
                "--follow",
            ],
        );
        let it = diag(&seen, "impedance_trajectory");
        let report: ImpedanceTrajectoryDiagnostics = typed(it);
        assert!(
            matches!(report.mode, Mode::Stopping | Mode::Stopped),
            "{it}"
        );
        assert_eq!(it["level"], 2, "{it}");
        assert!(report.generator.stops >= 1, "{it}");
    }
    // Malformed messages are dropped and counted.
    {
        let domain = NODES_RCLPY[5];
        let mut cell = Cell::new(domain);
        cell.start("edge_extractor", &[])
            .start("impedance_trajectory", &[]);
        let names = r#"["a1", "a2", "a3", "a4", "a5", "a6"]"#;
        let seen = peer(
            domain,
            &[
                "feed",
                "--joints",
                &joints,
                "--names",
                names,
                "--seconds",
                "5",
                "--images",
                "yuv422",
            ],
        );
        let ex = diag(&seen, "edge_extractor");
        let e: EdgeExtractorDiagnostics = typed(ex);
        assert!(e.counters.joint_states_dropped > 50, "{ex}");
        assert!(e.counters.observations_invalid > 10, "{ex}");
        assert_eq!(e.counters.observations_valid, 0, "{ex}");
        let it = diag(&seen, "impedance_trajectory");
        let t: ImpedanceTrajectoryDiagnostics = typed(it);
        assert!(t.joint_states_dropped > 50, "{it}");
        assert!(t.node.observations_invalid > 10, "{it}");
    }
}

#[test]
fn nodes_start_in_any_order_and_keep_working_when_a_peer_leaves_and_comes_back() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[6];
    let joints = start_joints();
    let mut cell = Cell::new(domain);
    // Downstream first, upstream last.
    cell.start("joint_feedforward", &[]);
    std::thread::sleep(Duration::from_millis(500));
    cell.start("impedance_trajectory", &[]);
    std::thread::sleep(Duration::from_millis(500));
    cell.start("edge_extractor", &[]);
    for round in 0..2 {
        let seen = peer(domain, &["feed", "--joints", &joints, "--seconds", "4"]);
        assert!(
            seen["commands"].as_u64().unwrap() > 50,
            "round {round}: {seen}"
        );
    }
}

#[test]
fn use_sim_time_follows_clock() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[7];
    let mut cell = Cell::new(domain);
    cell.start("sim_joint_state", &["-p", "use_sim_time:=true"]);
    let seen = peer(domain, &["clock", "--start", "1000", "--seconds", "5"]);
    let stamps: Vec<f64> = seen["stamps"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert!(stamps.len() >= 10, "{seen}");
    for t in stamps {
        assert!(
            (1000.0..1010.0).contains(&t),
            "joint state stamped {t}, not in /clock time"
        );
    }
}

#[test]
fn remaps_namespaces_node_names_and_a_4_ms_cycle() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[8];
    let mut cell = Cell::new(domain);
    cell.start(
        "sim_joint_state",
        &[
            "-r",
            "__ns:=/cell1",
            "-r",
            "__node:=robot",
            "-r",
            "/joint_states:=/cell1/robot/joint_states",
            "-p",
            "cycle_time:=0.004",
        ],
    );
    let seen = peer(
        domain,
        &[
            "watch",
            "--seconds",
            "12",
            "--nodes",
            "robot",
            "--joint-states",
            "/cell1/robot/joint_states",
            "--min-joint-states",
            "1000",
        ],
    );
    let nodes = seen["nodes_with_namespaces"].as_array().unwrap();
    assert!(nodes.iter().any(|n| n == "/cell1/robot"), "{seen}");
    assert!(seen["joint_states"].as_u64().unwrap() > 1000, "{seen}");
    // 4 ms cycles: 250 joint states a second, first to last arrival at the echo.
    let rate = seen["rate_hz"].as_f64().unwrap();
    assert!((200.0..=260.0).contains(&rate), "{rate} Hz");
    let robot: SimJointStateDiagnostics = typed(diag(&seen, "cell1/robot"));
    assert_eq!(robot.cycle_time_s, 0.004);
}
