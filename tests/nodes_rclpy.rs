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
use edge_servo::config::{self, JointFeedforwardConfig, SimJointStateConfig};
use edge_servo::nodes::edge_extractor::EdgeExtractorDiagnostics;
use edge_servo::nodes::impedance_trajectory::ImpedanceTrajectoryDiagnostics;
use edge_servo::nodes::joint_feedforward::JointFeedforwardDiagnostics;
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

/// The peer is the robot and the camera: joint states fixed at the start pose and the straight
/// edge of its image. Beyond the counts, every command is checked against a computed answer:
/// eq. (1) of the paper recomputed in numpy (`tests/python/feedforward_check.py`) from the
/// desired trajectory the node used for it, the tick's stamp and the gains K_i of
/// params/joint_feedforward.yaml, to 1e-6 rad.
///
/// Why the pairing is sound: a Float64MultiArray carries no stamp, and the command stage answers
/// a tick from the trajectory stamped at it (fresh) or, when that one misses the deadline, from
/// an earlier one's preview (bridged), sampled at the tick's stamp + i T0. So the peer stamps the
/// joint states on an exact 12 ms grid (from 1000 s: near the epoch, f64 seconds resolve only
/// 0.24 us, see cell_peer.py) and sends the next one only once the command of the last one came,
/// or after 0.3 s without (that tick went unanswered; the node answers within 6 ms or never):
/// the stage answers each tick at most once, in order, and only after its joint state, so the
/// one command in a window is that tick's. Which trajectory it came from is then the only open
/// question, and the peer answers it by computation: among the received trajectories stamped at
/// or before the tick (and not older than the previous command's), the one whose eq. (1) agrees.
/// While the arm is at rest all of them give the same command; where the plan moves, eq. (1) of
/// any other trajectory or time is off by far more than 1e-6 rad (sampling one cycle late, or
/// gains 1 % off, fail). Commands where the stage's last guard acted (the first image's edge
/// makes the plan jump from rest) cannot agree with eq. (1): there the joints within the guard's
/// bound must still be eq. (1)'s, the others keep the command's second difference within it,
/// and the node must have counted at least as many in its diagnostics.
///
/// `divergence_threshold:=1.0`: the joint states never move, so with the default 2 cm the
/// supervision would stop planning (rightly: the robot does not follow) as soon as the plan
/// moves off, the command stage would come to rest on its last plan and the commands would not
/// depend on the gains. With it the plan runs the move onto the edge and the reference motion
/// until the edge leaves the (standing) camera's view, and the gains matter for ~90 commands.
#[test]
fn rclpy_feeds_images_and_joint_states_and_echoes_trajectories_and_commands() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[1];
    let mut cell = Cell::new(domain);
    cell.start("edge_extractor", &[])
        .start("impedance_trajectory", &["-p", "divergence_threshold:=1.0"])
        .start("joint_feedforward", &[]);
    let joints = start_joints();
    let share = source_share_dir();
    let ff: JointFeedforwardConfig = config::load(&share, "joint_feedforward", &[], &[]).unwrap();
    let params = share.join("params");
    let seen = peer(
        domain,
        &[
            "feed",
            "--joints",
            &joints,
            "--seconds",
            "8",
            "--check-eq1",
            "--params",
            params.to_str().unwrap(),
            "--cycle-time",
            &ff.command.cycle_time.to_string(),
            "--stop-fraction",
            &ff.command.stop_acceleration_fraction.to_string(),
            "--diagnostics-from",
            "edge_extractor,impedance_trajectory,joint_feedforward",
        ],
    );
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

    // The computed answer.
    let eq1 = &seen["eq1"];
    let count = |key: &str| {
        eq1[key]
            .as_u64()
            .unwrap_or_else(|| panic!("no {key} in {eq1}"))
    };
    eprintln!("eq. (1) check: {eq1}");
    assert_eq!(
        count("windows_with_several_commands"),
        0,
        "two commands for one joint state: {eq1}"
    );
    assert!(
        eq1["failures"].as_array().unwrap().is_empty(),
        "commands that are not eq. (1) of their trajectory: {eq1}"
    );
    let compared = count("compared");
    assert_eq!(
        compared,
        count("ticks") - count("ticks_unanswered"),
        "{eq1}"
    );
    assert!(compared > 300, "{eq1}");
    assert_eq!(count("matched") + count("guarded"), compared, "{eq1}");
    let max_error = eq1["max_error_rad"].as_f64().unwrap();
    assert!(max_error < 1e-6, "eq. (1) off by {max_error} rad: {eq1}");
    // Commands where a gain off by 1 % would show (the sum of eq. (1) above 1e-4 rad).
    assert!(count("sensitive") >= 40, "{eq1}");
    // The guard acts only while it steers the first image's jump (9 commands measured).
    let ff_diag = diag(&seen, "joint_feedforward");
    let fd: JointFeedforwardDiagnostics = typed(ff_diag);
    assert!(count("guarded") <= 25, "{eq1}");
    assert!(
        count("guarded") <= fd.counters.guard_acted,
        "the node counted fewer guarded commands: {ff_diag}\n{eq1}"
    );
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

/// With `use_sim_time` sim_joint_state stamps each joint state with the newest /clock it has
/// (it reads /clock at the start of each cycle, then publishes). The peer publishes /clock every
/// ~5 ms and notes when it sent each value; for every joint state it looks up the newest /clock
/// it had sent at the joint state's publication (its DDS source timestamp, on this host's
/// clock). Each stamp must be a /clock value the peer sent, and lag that newest one by at most
/// one cycle (a /clock that comes just after a cycle's read waits for the next) plus a margin
/// for the /clock's DDS delivery to the node (loopback, best effort: a lost one costs the
/// peer's 5 ms period) and the scheduling of a shared 2-core machine: 50 ms (measured: 0 ms
/// median, 6 to 10 ms p99, 8 to 18 ms at most). Against when this peer took the joint state,
/// which adds the return hop and the peer's own scheduling, the lag is looser (measured up to
/// 84 ms under load): checked to 0.5 s. Stamps frozen at the first /clock, or taken from the
/// wall clock, fail by seconds; and the stamps must advance with the clock.
#[test]
fn use_sim_time_follows_clock() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let domain = NODES_RCLPY[7];
    let robot: SimJointStateConfig =
        config::load(&source_share_dir(), "sim_joint_state", &[], &[]).unwrap();
    let cycle = robot.robot.cycle_time;
    let margin = 0.05;
    let mut cell = Cell::new(domain);
    cell.start("sim_joint_state", &["-p", "use_sim_time:=true"]);
    let seen = peer(domain, &["clock", "--start", "1000", "--seconds", "5"]);
    eprintln!("clock: {seen}");
    let num = |key: &str| {
        seen[key]
            .as_f64()
            .unwrap_or_else(|| panic!("no {key} in {seen}"))
    };
    // Before its first /clock the node has no time: it publishes no joint state (one stamped
    // 0 would be a jump of 1000 s for every reader).
    assert_eq!(num("stamped_zero_before_clock"), 0.0, "{seen}");
    // 5 s of 12 ms cycles are 416; the peer's subscription matches after a moment.
    let timed = num("timed");
    assert!(timed >= 200.0, "{seen}");
    for t in seen["stamps"].as_array().unwrap() {
        let t = t.as_f64().unwrap();
        assert!(
            (1000.0..1010.0).contains(&t),
            "joint state stamped {t}, not in /clock time"
        );
    }
    assert_eq!(
        num("not_a_clock_sent"),
        0.0,
        "stamps that are no /clock value sent: {seen}"
    );
    assert_eq!(num("stamps_decrease"), 0.0, "{seen}");
    // Every joint state had its source timestamp, and was published after a /clock.
    assert_eq!(num("lag_count"), timed, "{seen}");
    let (lag_min, lag_max) = (num("lag_min_s"), num("lag_max_s"));
    assert!(lag_min >= 0.0, "a stamp ahead of the /clock sent: {seen}");
    assert!(
        lag_max <= cycle + margin,
        "a joint state published {lag_max} s behind the /clock sent (cycle {cycle} s + \
         {margin} s): {seen}"
    );
    assert!(num("lag_taken_min_s") >= 0.0, "{seen}");
    assert!(num("lag_taken_max_s") <= 0.5, "{seen}");
    // The stamps advance with the clock: over 5 s of /clock, at least 3 s.
    assert!(num("clock_span_s") > 4.5, "{seen}");
    assert!(
        num("span_s") >= 3.0,
        "stamps span {} s: {seen}",
        num("span_s")
    );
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
