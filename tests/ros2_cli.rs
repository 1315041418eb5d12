//! The package through the real ROS 2 Jazzy command line, as a user's terminal runs it: `ros2
//! launch`, `run`, `node`, `topic`, `param`, `service`, `interface` and `pkg` (ros2cli and
//! launch from `vendor/`, installed into the venv by `scripts/setup-python.sh`), against the
//! colcon install of `scripts/colcon-build.sh` (`$EDGE_SERVO_COLCON_INSTALL`, as tests/colcon.rs).
//! The conventions are those of ros2cli's own tests (ros2topic/test, ros2param/test): each verb's
//! printed output is what is checked.
//!
//! ROS_DOMAIN_IDs `common::domains::ROS2_CLI`, one test at a time; each test stops the ros2
//! daemon of its domain at the end.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;

use common::domains::ROS2_CLI;
use common::process::{Logged, Running};
use serde_yaml_ng::Value;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The `ros2` command line on one domain with the install sourced; stops its daemon when dropped.
struct Ros2 {
    install: PathBuf,
    domain: u16,
}

impl Ros2 {
    fn new(domain: u16) -> Option<Self> {
        let install = common::colcon_install()?;
        Some(Ros2 { install, domain })
    }

    fn command(&self, args: &[&str]) -> Command {
        let mut c = common::python::ros2(&self.install, self.domain);
        c.args(args);
        c
    }

    /// Runs `ros2 args...` to its end (60 s at most).
    fn output(&self, args: &[&str]) -> Output {
        let mut running = Running::captured(&mut self.command(args));
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline && !running.exited() {
            std::thread::sleep(Duration::from_millis(20));
        }
        running.stop_with(libc::SIGINT)
    }

    /// `ros2 args...` must succeed; its stdout.
    fn ok(&self, args: &[&str]) -> String {
        let out = self.output(args);
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "ros2 {}: {:?}\n{stdout}\n{}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        stdout
    }

    /// `ros2 param dump <node>`: its YAML. ros2cli's dump waits a fixed 5 s for the node's
    /// parameter services and, when that wait times out, prints so on stderr and exits 0 with
    /// nothing on stdout; that is taken as a try that found no services (seen once in a
    /// rehearsal of CI with a fuzzer taking one of the two cores), and tried again, three
    /// tries in all, each retry printed.
    fn param_dump(&self, node: &str) -> String {
        let mut said = Vec::new();
        for _ in 0..3 {
            let out = self.output(&["param", "dump", node]);
            let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
            let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
            assert!(
                out.status.success(),
                "ros2 param dump {node}: {:?}\n{stdout}\n{stderr}",
                out.status
            );
            if !stdout.trim().is_empty() {
                return stdout;
            }
            println!("ros2 param dump {node} printed nothing, tried again; it said: {stderr}");
            said.push(stderr);
        }
        panic!("ros2 param dump {node} printed nothing in three tries; it said: {said:?}");
    }

    /// `ros2 topic echo --once --timeout <seconds> <flags> topic [type]`: the message it
    /// printed. The type of a cell topic is given: without it, echo looks the topic up in the
    /// graph once and exits at once ("Could not determine the type for the passed topic") if
    /// the publisher has not been discovered yet.
    fn echo_once(&self, topic: &str, seconds: u32, flags: &[&str]) -> Value {
        let seconds = seconds.to_string();
        let mut args = vec!["topic", "echo", "--once", "--timeout", &seconds];
        args.extend_from_slice(flags);
        args.push(topic);
        if let Some(t) = edge_servo::ros::topics::CELL_TOPICS
            .iter()
            .find(|t| t.name == topic)
        {
            args.push(t.type_name);
        }
        let out = self.ok(&args);
        assert!(
            !out.trim().is_empty(),
            "ros2 {}: printed nothing in {seconds} s",
            args.join(" ")
        );
        documents(&out).remove(0)
    }

    /// `ros2 args...` until `done` holds for its stdout (the graph needs a moment to settle), 30 s
    /// at most; that stdout.
    fn until(&self, args: &[&str], done: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let out = self.output(args);
            let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
            if out.status.success() && done(&stdout) {
                return stdout;
            }
            assert!(
                Instant::now() < deadline,
                "ros2 {}: not as expected after 30 s:\n{stdout}\n{}",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr)
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    /// `ros2 args...` for `seconds`, then Ctrl-C; what it printed.
    fn for_a_while(&self, args: &[&str], seconds: u64) -> String {
        let mut running = Running::captured(&mut self.command(args));
        std::thread::sleep(Duration::from_secs(seconds));
        let out = running.stop_with(libc::SIGINT);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// `ros2 args...` in a process group of its own (as a terminal's foreground job), stdout
    /// and stderr collected.
    fn spawn(&self, name: &str, args: &[&str]) -> Logged {
        use std::os::unix::process::CommandExt;
        let mut c = self.command(args);
        c.process_group(0);
        Logged::spawn_both(name, &mut c)
    }
}

impl Drop for Ros2 {
    fn drop(&mut self) {
        let _ = self.command(&["daemon", "stop"]).output();
    }
}

/// The YAML documents `ros2 topic echo` printed (at least one).
fn documents(text: &str) -> Vec<Value> {
    assert!(
        !text.trim().is_empty(),
        "ros2 topic echo printed nothing (timed out)"
    );
    text.split("\n---")
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| serde_yaml_ng::from_str(d).unwrap_or_else(|e| panic!("{e}: {d}")))
        .collect()
}

/// The `name: type` items under `section` (e.g. "Publishers") of `ros2 node info`.
fn node_info_section(info: &str, section: &str) -> Vec<String> {
    let head = format!("  {section}:");
    info.lines()
        .skip_while(|l| *l != head)
        .skip(1)
        .take_while(|l| l.starts_with("    "))
        .map(|l| l.trim().to_owned())
        .collect()
}

/// What each node subscribes and publishes (the README's table), beside what every node has.
const GRAPH: [(&str, &[&str], &[&str]); 5] = [
    (
        "sim_joint_state",
        &["/forward_position_controller/commands: std_msgs/msg/Float64MultiArray"],
        &["/joint_states: sensor_msgs/msg/JointState"],
    ),
    (
        "sim_camera",
        &["/joint_states: sensor_msgs/msg/JointState"],
        &[
            "/camera/camera_info: sensor_msgs/msg/CameraInfo",
            "/camera/image_raw: sensor_msgs/msg/Image",
        ],
    ),
    (
        "edge_extractor",
        &[
            "/camera/camera_info: sensor_msgs/msg/CameraInfo",
            "/camera/image_raw: sensor_msgs/msg/Image",
            "/joint_states: sensor_msgs/msg/JointState",
        ],
        &["/edge_servo/edge: edge_servo/msg/EdgeObservation"],
    ),
    (
        "impedance_trajectory",
        &[
            "/edge_servo/edge: edge_servo/msg/EdgeObservation",
            "/joint_states: sensor_msgs/msg/JointState",
        ],
        &[
            "/edge_servo/desired_path: nav_msgs/msg/Path",
            "/edge_servo/desired_trajectory: trajectory_msgs/msg/JointTrajectory",
            "/edge_servo/sensed_path: nav_msgs/msg/Path",
        ],
    ),
    (
        "joint_feedforward",
        &[
            "/edge_servo/desired_trajectory: trajectory_msgs/msg/JointTrajectory",
            "/joint_states: sensor_msgs/msg/JointState",
        ],
        &["/forward_position_controller/commands: std_msgs/msg/Float64MultiArray"],
    ),
];

const PARAMETER_SERVICES: [(&str, &str); 6] = [
    ("describe_parameters", "DescribeParameters"),
    ("get_parameter_types", "GetParameterTypes"),
    ("get_parameters", "GetParameters"),
    ("list_parameters", "ListParameters"),
    ("set_parameters", "SetParameters"),
    ("set_parameters_atomically", "SetParametersAtomically"),
];

/// The rate `ros2 topic hz` printed last [Hz].
fn last_rate(hz: &str) -> f64 {
    hz.lines()
        .rev()
        .find_map(|l| l.trim().strip_prefix("average rate: "))
        .unwrap_or_else(|| panic!("no rate in:\n{hz}"))
        .parse()
        .unwrap()
}

/// `ros2 launch edge_servo edge_servo.launch.py` as a user runs it: the five nodes come up,
/// `node`, `topic`, `service` and `param` see them as the README documents, and Ctrl-C stops
/// every node cleanly.
#[test]
fn ros2_launch_starts_the_cell_the_cli_sees_it_and_ctrl_c_stops_it_cleanly() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(ros2) = Ros2::new(ROS2_CLI[0]) else {
        return;
    };
    let mut launch = ros2.spawn(
        "ros2 launch",
        &["launch", "edge_servo", "edge_servo.launch.py"],
    );
    for (node, _, _) in GRAPH {
        launch.wait_for(&format!("[{node}]: started ("));
    }
    // Each node reads the package's files once, though launch passes them too.
    let started = launch.wait_for("[edge_extractor]: started (");
    assert_eq!(started.matches("cell.yaml").count(), 1, "{started}");

    // ros2 node list / info
    ros2.until(&["node", "list"], |out| {
        GRAPH
            .iter()
            .all(|(n, _, _)| out.lines().any(|l| l == format!("/{n}")))
    });
    for (node, subscribes, publishes) in GRAPH {
        let info = ros2.until(&["node", "info", &format!("/{node}")], |out| {
            node_info_section(out, "Publishers").len() >= publishes.len() + 3
        });
        let mut want_subs: Vec<String> = subscribes.iter().map(|s| s.to_string()).collect();
        want_subs.push("/clock: rosgraph_msgs/msg/Clock".into());
        want_subs.sort();
        assert_eq!(node_info_section(&info, "Subscribers"), want_subs, "{info}");
        let mut want_pubs: Vec<String> = publishes.iter().map(|s| s.to_string()).collect();
        want_pubs.extend([
            "/diagnostics: diagnostic_msgs/msg/DiagnosticArray".into(),
            "/parameter_events: rcl_interfaces/msg/ParameterEvent".into(),
            "/rosout: rcl_interfaces/msg/Log".into(),
        ]);
        want_pubs.sort();
        assert_eq!(node_info_section(&info, "Publishers"), want_pubs, "{info}");
        let services: Vec<String> = PARAMETER_SERVICES
            .iter()
            .map(|(s, t)| format!("/{node}/{s}: rcl_interfaces/srv/{t}"))
            .collect();
        assert_eq!(
            node_info_section(&info, "Service Servers"),
            services,
            "{info}"
        );
    }

    // ros2 topic list -t / info -v / hz / echo
    let topics = ros2.ok(&["topic", "list", "-t"]);
    for want in [
        "/camera/camera_info [sensor_msgs/msg/CameraInfo]",
        "/camera/image_raw [sensor_msgs/msg/Image]",
        "/clock [rosgraph_msgs/msg/Clock]",
        "/diagnostics [diagnostic_msgs/msg/DiagnosticArray]",
        "/edge_servo/desired_path [nav_msgs/msg/Path]",
        "/edge_servo/desired_trajectory [trajectory_msgs/msg/JointTrajectory]",
        "/edge_servo/edge [edge_servo/msg/EdgeObservation]",
        "/edge_servo/sensed_path [nav_msgs/msg/Path]",
        "/forward_position_controller/commands [std_msgs/msg/Float64MultiArray]",
        "/joint_states [sensor_msgs/msg/JointState]",
    ] {
        assert!(
            topics.lines().any(|l| l == want),
            "{want} not in:\n{topics}"
        );
    }
    for (topic, reliability) in [
        ("/joint_states", "RELIABLE"),
        ("/camera/image_raw", "BEST_EFFORT"),
        ("/camera/camera_info", "BEST_EFFORT"),
        ("/edge_servo/edge", "RELIABLE"),
        ("/edge_servo/desired_trajectory", "RELIABLE"),
        ("/forward_position_controller/commands", "RELIABLE"),
        ("/diagnostics", "RELIABLE"),
    ] {
        let info = ros2.ok(&["topic", "info", "-v", topic]);
        let publisher = info
            .split("\n\n")
            .find(|endpoint| endpoint.contains("Endpoint type: PUBLISHER"))
            .unwrap_or_else(|| panic!("no publisher of {topic}:\n{info}"));
        assert!(
            publisher.contains(&format!("Reliability: {reliability}"))
                && publisher.contains("Durability: VOLATILE"),
            "{topic}:\n{publisher}"
        );
    }
    let cycle = 1.0 / 0.012;
    for topic in ["/joint_states", "/forward_position_controller/commands"] {
        let rate = last_rate(&ros2.for_a_while(&["topic", "hz", topic], 6));
        eprintln!("ros2 topic hz {topic}: {rate:.1} Hz");
        assert!((rate - cycle).abs() < 0.1 * cycle, "{topic}: {rate} Hz");
    }
    let edge = &ros2.echo_once("/edge_servo/edge", 20, &["--full-length"]);
    assert_eq!(
        edge["header"]["frame_id"], "camera_optical_frame",
        "{edge:?}"
    );
    assert_eq!(edge["valid"], true, "{edge:?}");
    let points = edge["points"].as_sequence().unwrap();
    assert!(points.len() > 100, "{edge:?}");
    assert_eq!(edge["pixel_u"].as_sequence().unwrap().len(), points.len());
    // Images reach rclpy with the README's Fast DDS profile (scripts/ros-env.sh sets it).
    let image = ros2.echo_once("/camera/image_raw", 20, &["--no-arr"]);
    assert_eq!(
        (&image["width"], &image["height"], &image["encoding"]),
        (&Value::from(640), &Value::from(480), &Value::from("mono8")),
        "{image:?}"
    );
    let trajectory = ros2.echo_once("/edge_servo/desired_trajectory", 20, &[]);
    assert_eq!(trajectory["points"].as_sequence().unwrap().len(), 16);
    // The other topics the nodes publish, each as it is documented (/rosout is checked by
    // the log lines launch shows; /clock has no publisher without publish_clock).
    fn len(v: &Value) -> usize {
        v.as_sequence().map_or(0, Vec::len)
    }
    /// Whether a message is as documented.
    type Fits = fn(&Value) -> bool;
    let checks: [(&str, Fits); 6] = [
        ("/joint_states", |m| {
            len(&m["name"]) == 6 && len(&m["position"]) == 6 && len(&m["velocity"]) == 6
        }),
        ("/camera/camera_info", |m| {
            m["width"] == 640 && m["height"] == 480 && len(&m["k"]) == 9
        }),
        ("/edge_servo/sensed_path", |m| {
            m["header"]["frame_id"] == "base_link" && len(&m["poses"]) > 1
        }),
        ("/edge_servo/desired_path", |m| {
            m["header"]["frame_id"] == "base_link" && len(&m["poses"]) > 1
        }),
        ("/forward_position_controller/commands", |m| {
            len(&m["data"]) == 6
        }),
        ("/diagnostics", |m| {
            m["status"][0]["hardware_id"] == "edge_servo" && len(&m["status"][0]["values"]) > 1
        }),
    ];
    for (topic, fits) in checks {
        let message = ros2.echo_once(topic, 20, &["--full-length"]);
        assert!(fits(&message), "{topic}: {message:?}");
    }

    // ros2 service list -t / type / call
    let services = ros2.ok(&["service", "list", "-t"]);
    for (node, _, _) in GRAPH {
        for (s, t) in PARAMETER_SERVICES {
            let want = format!("/{node}/{s} [rcl_interfaces/srv/{t}]");
            assert!(
                services.lines().any(|l| l == want),
                "{want} not in:\n{services}"
            );
        }
    }
    assert_eq!(
        ros2.ok(&["service", "type", "/edge_extractor/get_parameters"])
            .trim(),
        "rcl_interfaces/srv/GetParameters"
    );
    let call = ros2.ok(&[
        "service",
        "call",
        "/edge_extractor/get_parameters",
        "rcl_interfaces/srv/GetParameters",
        "{names: [plane_z, base_frame]}",
    ]);
    assert!(
        call.contains("double_value=0.0") && call.contains("string_value='base_link'"),
        "{call}"
    );

    // ros2 param list / get / set / dump / load
    let list = ros2.ok(&["param", "list", "/edge_extractor"]);
    for name in ["edge.min_contrast", "plane_z", "use_sim_time"] {
        assert!(
            list.lines().any(|l| l.trim() == name),
            "{name} not in:\n{list}"
        );
    }
    assert_eq!(
        ros2.ok(&["param", "get", "/edge_extractor", "plane_z"])
            .trim(),
        "Double value is: 0.0"
    );
    let set = ros2.output(&[
        "param",
        "set",
        "/impedance_trajectory",
        "D",
        "[0.2, 0.0, 0.0]",
    ]);
    assert_eq!(
        String::from_utf8_lossy(&set.stdout).trim(),
        "Set parameter successful"
    );
    assert_eq!(
        ros2.ok(&["param", "get", "/impedance_trajectory", "D"])
            .trim(),
        "Double values are: [0.2, 0.0, 0.0]"
    );
    for (name, value, reason) in [
        ("D", "[-1.0, 0.0, 0.0]", "D[0]"),
        ("method", "fast", "fast"),
        ("n_i", "40", "start-up"),
    ] {
        let refused = ros2.output(&["param", "set", "/impedance_trajectory", name, value]);
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert!(
            stderr.contains("Setting parameter failed") && stderr.contains(reason),
            "{name} := {value}: {stderr}"
        );
    }
    assert_eq!(
        ros2.ok(&["param", "get", "/impedance_trajectory", "D"])
            .trim(),
        "Double values are: [0.2, 0.0, 0.0]",
        "a refused value changed the parameter"
    );
    assert_eq!(
        ros2.ok(&["param", "get", "/impedance_trajectory", "n_i"])
            .trim(),
        "Integer value is: 25",
        "a value refused at run time changed the parameter"
    );
    // Described from the doc comments of the node's parameter struct; read-only unless it can
    // be set while the node runs.
    let described = ros2.ok(&["param", "describe", "/impedance_trajectory", "n_i", "D"]);
    for line in [
        "Parameter name: n_i",
        "Type: integer",
        "Description: Horizon of the sensed path [cycles].",
        "Additional constraints: taken at start-up (parameter files, -p); refused while the node runs",
        "Parameter name: D",
        "Type: double array",
        "Description: Damping D [s].",
        "Additional constraints: can be set while the node runs",
    ] {
        assert!(described.contains(line), "no '{line}' in:\n{described}");
    }
    // describe prints "Read only: true" for read-only parameters, nothing for the others.
    let (n_i, d) = described.split_once("Parameter name: D").unwrap();
    assert!(n_i.contains("Read only: true"), "{described}");
    assert!(!d.contains("Read only"), "{described}");
    // A closed range the node's validation keeps is shown as such.
    let period = ros2.ok(&["param", "describe", "/sim_camera", "period"]);
    for line in ["Type: double", "Min value: 0.001", "Max value: 1.0"] {
        assert!(period.contains(line), "no '{line}' in:\n{period}");
    }
    let tmp = tempfile::tempdir().unwrap();
    for (node, _, _) in GRAPH {
        let dump = ros2.param_dump(&format!("/{node}"));
        let yaml: Value = serde_yaml_ng::from_str(&dump).unwrap();
        let params = &yaml[&format!("/{node}")]["ros__parameters"];
        assert!(params["use_sim_time"] == false, "{node}: {dump}");
        let file = tmp.path().join(format!("{node}.yaml"));
        std::fs::write(&file, &dump).unwrap();
        let load = ros2.ok(&["param", "load", &format!("/{node}"), file.to_str().unwrap()]);
        let lines: Vec<&str> = load.lines().filter(|l| !l.trim().is_empty()).collect();
        assert!(
            !lines.is_empty() && lines.iter().all(|l| l.ends_with(" successful")),
            "{node}: {load}"
        );
        // Taken back unchanged.
        assert_eq!(ros2.param_dump(&format!("/{node}")), dump, "{node}");
    }

    // Ctrl-C: every node stops cleanly, without escalation.
    launch.interrupt();
    let code = launch.wait(Duration::from_secs(20));
    let log = launch.log();
    assert_eq!(code, Some(0), "{log}");
    for (node, _, _) in GRAPH {
        assert!(
            log.lines()
                .any(|l| l.contains(&format!("[{node}-"))
                    && l.contains("process has finished cleanly")),
            "{node} did not finish cleanly:\n{log}"
        );
    }
    for bad in ["process has died", "SIGTERM", "SIGKILL", "Traceback"] {
        assert!(!log.contains(bad), "{bad}:\n{log}");
    }
}

/// Every argument of the launch file: `sim:=false` starts the three servo nodes only,
/// `params_file`, `use_sim_time` and `log_level` reach every node; a wrong value gets launch's
/// own error and starts nothing.
#[test]
fn ros2_launch_takes_every_argument_and_refuses_wrong_values() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(ros2) = Ros2::new(ROS2_CLI[1]) else {
        return;
    };
    let share = ros2.install.join("edge_servo/share/edge_servo");
    for (args, error) in [
        (
            vec!["sim:=maybe"],
            "Argument \"sim\" provided value \"maybe\" is not valid",
        ),
        (
            vec!["log_level:=loud"],
            "Argument \"log_level\" provided value \"loud\" is not valid",
        ),
        (
            vec!["params_file:=/nonexistent/cell.yaml"],
            "params_file '/nonexistent/cell.yaml' is not a file",
        ),
    ] {
        let mut all = vec!["launch", "edge_servo", "edge_servo.launch.py"];
        all.extend(args.iter());
        let out = ros2.output(&all);
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(!out.status.success(), "{args:?}: {text}");
        assert!(text.contains(error), "{args:?}: {text}");
        assert!(!text.contains("process started"), "{args:?}: {text}");
    }

    // A robot and camera of the cell's own (here: none), the RSI 4 ms cycle, sim time.
    let rsi = share.join("params/rsi_4ms.yaml");
    let params_file = format!("params_file:={}", rsi.display());
    let launch = ros2.spawn(
        "ros2 launch",
        &[
            "launch",
            "edge_servo",
            "edge_servo.launch.py",
            "sim:=false",
            &params_file,
            "use_sim_time:=true",
            "log_level:=debug",
        ],
    );
    for node in [
        "edge_extractor",
        "impedance_trajectory",
        "joint_feedforward",
    ] {
        let started = launch.wait_for(&format!("[{node}]: started ("));
        assert!(started.contains(&rsi.display().to_string()), "{started}");
    }
    let nodes = ros2.until(&["node", "list"], |out| out.lines().count() >= 3);
    assert_eq!(
        nodes.lines().collect::<Vec<_>>(),
        [
            "/edge_extractor",
            "/impedance_trajectory",
            "/joint_feedforward"
        ]
    );
    for node in [
        "/edge_extractor",
        "/impedance_trajectory",
        "/joint_feedforward",
    ] {
        assert_eq!(
            ros2.ok(&["param", "get", node, "use_sim_time"]).trim(),
            "Boolean value is: True",
            "{node}"
        );
    }
    assert_eq!(
        ros2.ok(&["param", "get", "/impedance_trajectory", "cycle_time"])
            .trim(),
        "Double value is: 0.004"
    );
    assert!(
        launch.log().contains("[DEBUG]"),
        "log_level:=debug: no debug line\n{}",
        launch.log()
    );
    let mut launch = launch;
    launch.interrupt();
    assert_eq!(
        launch.wait(Duration::from_secs(20)),
        Some(0),
        "{}",
        launch.log()
    );
}

/// The message and the package as `ros2 interface` and `ros2 pkg` show them.
#[test]
fn ros2_interface_and_pkg_show_the_package() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(ros2) = Ros2::new(ROS2_CLI[2]) else {
        return;
    };
    let show = ros2.ok(&["interface", "show", "edge_servo/msg/EdgeObservation"]);
    let msg = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("msg/EdgeObservation.msg"),
    )
    .unwrap();
    // The definition with its comments, each nested type expanded below its field.
    for line in msg.lines().filter(|l| !l.trim().is_empty()) {
        assert!(show.lines().any(|l| l == line), "{line:?} not in:\n{show}");
    }
    for nested in [
        "\tbuiltin_interfaces/Time stamp",
        "\tPoint position",
        "\tfloat64 x",
    ] {
        assert!(show.contains(nested), "{nested:?} not in:\n{show}");
    }
    let listed = ros2.ok(&["interface", "package", "edge_servo"]);
    assert_eq!(listed.trim(), "edge_servo/msg/EdgeObservation");
    let executables = ros2.ok(&["pkg", "executables", "edge_servo"]);
    let mut got: Vec<&str> = executables.lines().collect();
    got.sort();
    assert_eq!(
        got,
        [
            "edge_servo edge_extractor",
            "edge_servo edge_servo",
            "edge_servo impedance_trajectory",
            "edge_servo joint_feedforward",
            "edge_servo sim_camera",
            "edge_servo sim_joint_state"
        ]
    );
    let prefix = ros2.ok(&["pkg", "prefix", "edge_servo"]);
    assert_eq!(Path::new(prefix.trim()), ros2.install.join("edge_servo"));
}

/// A `ros2 run` job: `ros2 run edge_servo <node> args...` in a process group of its own.
fn ros2_run(ros2: &Ros2, node: &str, args: &[&str]) -> Logged {
    let mut all = vec!["run", "edge_servo", node];
    all.extend_from_slice(args);
    ros2.spawn(node, &all)
}

/// `ros2 run edge_servo <node> --ros-args ...` for each node: the node renamed with
/// `-r __node:=`, a topic remapped, a value from `-p` and one from `--params-file`, and
/// `--log-level warn` (no info lines); `ros2 node`/`param` see all of it.
#[test]
fn ros2_run_takes_remaps_parameters_files_and_log_levels() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(ros2) = Ros2::new(ROS2_CLI[3]) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    // (node, -p name:=value, what param get prints, a file's name: value, what get prints)
    let cases = [
        (
            "sim_joint_state",
            "seed:=7",
            "Integer value is: 7",
            "encoder_noise: 2.0e-5",
            "Double value is: 2e-05",
        ),
        (
            "sim_camera",
            "period:=0.04",
            "Double value is: 0.04",
            "latency: 0.005",
            "Double value is: 0.005",
        ),
        (
            "edge_extractor",
            "plane_z:=0.001",
            "Double value is: 0.001",
            "joint_history: 0.6",
            "Double value is: 0.6",
        ),
        (
            "impedance_trajectory",
            "method:=impedance",
            "String value is: impedance",
            "n_i: 30",
            "Integer value is: 30",
        ),
        (
            "joint_feedforward",
            "output:=joint_trajectory",
            "String value is: joint_trajectory",
            "rejoin_tolerance: 0.03",
            "Double value is: 0.03",
        ),
    ];
    let mut jobs = Vec::new();
    for (node, p, _, from_file, _) in cases {
        let file = tmp.path().join(format!("{node}.yaml"));
        std::fs::write(
            &file,
            format!("/**:\n  ros__parameters:\n    {from_file}\n"),
        )
        .unwrap();
        let name = format!("__node:=cli_{node}");
        let remap = format!("/diagnostics:=/cli/{node}/diagnostics");
        jobs.push(ros2_run(
            &ros2,
            node,
            &[
                "--ros-args",
                "-r",
                &name,
                "-r",
                &remap,
                "-p",
                p,
                "--params-file",
                file.to_str().unwrap(),
                "--log-level",
                "warn",
            ],
        ));
    }
    ros2.until(&["node", "list"], |out| {
        cases
            .iter()
            .all(|(n, ..)| out.lines().any(|l| l == format!("/cli_{n}")))
    });
    for (node, p, from_p, from_file, from_file_printed) in cases {
        let fqn = format!("/cli_{node}");
        let name = p.split(":=").next().unwrap();
        assert_eq!(
            ros2.ok(&["param", "get", &fqn, name]).trim(),
            from_p,
            "{node}"
        );
        let name = from_file.split(':').next().unwrap();
        assert_eq!(
            ros2.ok(&["param", "get", &fqn, name]).trim(),
            from_file_printed,
            "{node}"
        );
        let info = ros2.until(&["node", "info", &fqn], |out| {
            node_info_section(out, "Publishers").len() >= 3
        });
        let diagnostics = format!("/cli/{node}/diagnostics: diagnostic_msgs/msg/DiagnosticArray");
        let publishers = node_info_section(&info, "Publishers");
        assert!(
            publishers.contains(&diagnostics),
            "{diagnostics} not in:\n{info}"
        );
        if node == "joint_feedforward" {
            // Only the controller it feeds.
            let trajectory = "/joint_trajectory_controller/joint_trajectory: \
                              trajectory_msgs/msg/JointTrajectory";
            assert!(publishers.iter().any(|p| p == trajectory), "{info}");
            assert!(
                !publishers
                    .iter()
                    .any(|p| p.starts_with("/forward_position_controller")),
                "{info}"
            );
        }
    }
    for mut job in jobs {
        assert!(
            !job.log().contains("[INFO]"),
            "--log-level warn:\n{}",
            job.log()
        );
        assert_eq!(job.stop(), Some(0), "{}:\n{}", job.name, job.log());
    }
}

/// The newest status `node` published on `/diagnostics`, from `ros2 topic echo`: its values.
fn diagnostics_of(ros2: &Ros2, node: &str) -> std::collections::BTreeMap<String, String> {
    let filter = format!("m.status[0].name == '{node}'");
    let doc = ros2.echo_once("/diagnostics", 10, &["--full-length", "--filter", &filter]);
    doc["status"][0]["values"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|kv| {
            (
                kv["key"].as_str().unwrap().to_owned(),
                kv["value"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

fn counted(values: &std::collections::BTreeMap<String, String>, key: &str) -> u64 {
    values
        .get(key)
        .unwrap_or_else(|| panic!("no {key} in {values:?}"))
        .parse()
        .unwrap()
}

/// `ros2 topic pub` as the input of the nodes: joint states into sim_camera, whose images reach
/// edge_extractor, whose edge `ros2 topic echo --once` shows; that edge published back into
/// impedance_trajectory, which plans from it; malformed and NaN input published the same way is
/// counted in `/diagnostics` and no node dies.
#[test]
fn ros2_topic_pub_drives_the_nodes_and_bad_input_is_counted() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(ros2) = Ros2::new(ROS2_CLI[4]) else {
        return;
    };
    let share = ros2.install.join("edge_servo/share/edge_servo");
    let cell = edge_servo::cell::CellConfig::from_share_dir(&share).unwrap();
    let names = cell.model.joint_names();
    let joint_state = format!(
        "{{header: {{stamp: now}}, name: {names:?}, position: {:?}}}",
        cell.start.as_slice()
    );
    let mut camera = ros2_run(&ros2, "sim_camera", &[]);
    let mut extractor = ros2_run(&ros2, "edge_extractor", &[]);
    // Joint states that never move: without a wide divergence threshold the planner would see
    // the robot not follow and stop at once (as tests/nodes_rclpy.rs does too).
    let mut trajectory = ros2_run(
        &ros2,
        "impedance_trajectory",
        &["--ros-args", "-p", "divergence_threshold:=1.0"],
    );
    // Its output discarded: `topic pub` prints every message, and a pipe nobody reads would
    // stop it once full.
    let mut joints = Running::spawn(
        ros2.command(&[
            "topic",
            "pub",
            "-r",
            "50",
            "/joint_states",
            "sensor_msgs/msg/JointState",
            &joint_state,
        ])
        .stdout(std::process::Stdio::null()),
    );
    // The first images come before the camera has a joint state history to stamp them with a
    // pose: the extractor reports those invalid.
    let mut observation = ros2.echo_once(
        "/edge_servo/edge",
        30,
        &["--full-length", "--filter", "m.valid"],
    );
    assert_eq!(observation["valid"], true, "{observation:?}");
    assert!(observation["points"].as_sequence().unwrap().len() > 100);
    assert_eq!(extractor.stop(), Some(0), "{}", extractor.log());

    // The edge back in, stamped now, as another extractor would send it.
    observation["header"]["stamp"] = Value::from("now");
    let yaml = serde_yaml_ng::to_string(&observation).unwrap();
    let file = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(file.path(), &yaml).unwrap();
    let stdin = std::fs::File::open(file.path()).unwrap();
    let mut edges = Running::spawn(
        ros2.command(&[
            "topic",
            "pub",
            "-r",
            "20",
            "--stdin",
            "/edge_servo/edge",
            "edge_servo/msg/EdgeObservation",
        ])
        .stdin(stdin)
        .stdout(std::process::Stdio::null()),
    );
    let planned = ros2.echo_once("/edge_servo/desired_trajectory", 30, &[]);
    assert_eq!(planned["points"].as_sequence().unwrap().len(), 16);
    assert_eq!(planned["joint_names"].as_sequence().unwrap().len(), 6);
    let before = diagnostics_of(&ros2, "impedance_trajectory");
    assert!(counted(&before, "observations") > 0, "{before:?}");

    // Bad input, the same way: published until each reader counts it (15 s at most). A
    // `--times 3` publisher can be gone before a reader has discovered it: its samples are then
    // lost to that reader (sim_camera once counted none), whatever -w and --keep-alive say.
    // (topic, type, message, the (node, counter) that must grow)
    for (topic, kind, values, counters) in [
        (
            "/joint_states",
            "sensor_msgs/msg/JointState",
            "{header: {stamp: now}, name: [joint_a1], position: [.nan]}",
            vec![
                ("impedance_trajectory", "joint_states_dropped"),
                ("sim_camera", "joint_states_dropped"),
            ],
        ),
        (
            "/edge_servo/edge",
            "edge_servo/msg/EdgeObservation",
            "{header: {stamp: now}, valid: true, points: [{x: .nan, y: 0.0, z: 0.0}], \
             pixel_u: [1.0], pixel_v: [1.0]}",
            vec![("impedance_trajectory", "observations_invalid")],
        ),
    ] {
        let start: Vec<u64> = counters
            .iter()
            .map(|(node, key)| counted(&diagnostics_of(&ros2, node), key))
            .collect();
        let mut bad = Running::spawn(
            ros2.command(&["topic", "pub", "-r", "10", topic, kind, values])
                .stdout(std::process::Stdio::null()),
        );
        let deadline = Instant::now() + Duration::from_secs(15);
        for ((node, key), start) in counters.iter().zip(start) {
            loop {
                let now = counted(&diagnostics_of(&ros2, node), key);
                if now > start {
                    break;
                }
                assert!(
                    Instant::now() < deadline,
                    "{node} did not count {key} ({start} -> {now}) for {topic}"
                );
                std::thread::sleep(Duration::from_millis(500));
            }
        }
        bad.stop();
    }
    // Nobody died of it.
    for job in [&mut camera, &mut trajectory] {
        assert!(job.alive(), "{} exited:\n{}", job.name, job.log());
    }
    edges.stop();
    joints.stop();
    assert_eq!(trajectory.stop(), Some(0), "{}", trajectory.log());
    assert_eq!(camera.stop(), Some(0), "{}", camera.log());
}

/// The hints of `ros2 doctor`'s kind, in `/diagnostics` and the log of the node that sees the
/// mistake: an input nothing publishes names the domain; an input published only best effort
/// where the node's subscription is reliable says they do not match (and the hint goes once a
/// reliable publisher comes); a Fast DDS reader of the images hears about the profile.
#[test]
fn the_nodes_name_the_usual_mistakes_of_a_cell_that_sees_nothing() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(ros2) = Ros2::new(ROS2_CLI[5]) else {
        return;
    };
    let share = ros2.install.join("edge_servo/share/edge_servo");
    let cell = edge_servo::cell::CellConfig::from_share_dir(&share).unwrap();
    let joint_state = format!(
        "{{header: {{stamp: now}}, name: {:?}, position: {:?}}}",
        cell.model.joint_names(),
        cell.start.as_slice()
    );
    let publish = |reliability: &str| {
        Running::spawn(
            ros2.command(&[
                "topic",
                "pub",
                "-r",
                "20",
                "--qos-reliability",
                reliability,
                "/joint_states",
                "sensor_msgs/msg/JointState",
                &joint_state,
            ])
            .stdout(std::process::Stdio::null()),
        )
    };
    let mut feedforward = ros2_run(&ros2, "joint_feedforward", &[]);
    let mut best_effort = publish("best_effort");
    let filter = |text: &str| {
        format!("m.status[0].name == 'joint_feedforward' and '{text}' in m.status[0].message")
    };
    let unpublished = format!(
        "nothing publishes /edge_servo/desired_trajectory on ROS_DOMAIN_ID {}",
        ros2.domain
    );
    let mismatched = "/joint_states has only best-effort publishers";
    let status = ros2.echo_once(
        "/diagnostics",
        30,
        &["--full-length", "--filter", &filter(mismatched)],
    );
    let message = status["status"][0]["message"].as_str().unwrap().to_owned();
    assert_eq!(
        status["status"][0]["level"],
        Value::from("\x01"),
        "{message}"
    );
    assert!(message.contains(&unpublished), "{message}");
    assert!(
        message.contains("ros2 topic pub --qos-reliability reliable"),
        "{message}"
    );
    // The same in the node's log, once each.
    for hint in [unpublished.as_str(), mismatched] {
        assert_eq!(
            feedforward.log().matches(hint).count(),
            1,
            "{hint}:\n{}",
            feedforward.log()
        );
    }
    // A reliable publisher matches: its hint goes, the other stays (echo_once fails if no
    // such status comes in 30 s).
    best_effort.stop();
    let mut reliable = publish("reliable");
    let both = format!(
        "{} and '{mismatched}' not in m.status[0].message",
        filter(&unpublished)
    );
    ros2.echo_once("/diagnostics", 30, &["--full-length", "--filter", &both]);
    reliable.stop();
    assert_eq!(feedforward.stop(), Some(0), "{}", feedforward.log());

    // An image reader on Fast DDS (the profile of the environment or not: the node cannot
    // tell) hears of the profile, once.
    let mut camera = ros2_run(&ros2, "sim_camera", &[]);
    let mut images = Running::spawn(
        ros2.command(&[
            "topic",
            "echo",
            "--field",
            "header.stamp",
            "/camera/image_raw",
            // Given, not looked up: sim_camera has only just started.
            "sensor_msgs/msg/Image",
        ])
        .stdout(std::process::Stdio::null()),
    );
    let hint = "a Fast DDS subscriber (rclpy, rclcpp, ros2 topic echo) reads /camera/image_raw";
    let status = ros2.echo_once(
        "/diagnostics",
        30,
        &[
            "--full-length",
            "--filter",
            &format!("m.status[0].name == 'sim_camera' and '{hint}' in m.status[0].message"),
        ],
    );
    let message = status["status"][0]["message"].as_str().unwrap();
    assert!(
        message.contains("FASTRTPS_DEFAULT_PROFILES_FILE="),
        "{message}"
    );
    assert!(message.contains("params/fastdds_rclpy.xml"), "{message}");
    // For a while, not for good (a reader with the profile would be told forever): then the
    // status counts the reader and says no more.
    let counted = format!(
        "m.status[0].name == 'sim_camera' and '{hint}' not in m.status[0].message and \
         any(kv.key == 'fast_dds_image_readers' and kv.value == '1' for kv in m.status[0].values)"
    );
    ros2.echo_once("/diagnostics", 30, &["--full-length", "--filter", &counted]);
    images.stop();
    assert_eq!(camera.log().matches(hint).count(), 1, "{}", camera.log());

    // Samples that do not deserialize (the right type name, a payload that is not one), as a
    // raw DDS writer sends them (`edge_servo play` of a bag that holds them): counted as
    // unreadable and said, and the node goes on.
    use edge_servo::bag::{BagWriter, BagWriterOptions, QosProfile, TopicSpec};
    let bag = tempfile::tempdir().unwrap();
    let dir = bag.path().join("garbage");
    let mut writer = BagWriter::create(&dir, BagWriterOptions::default()).unwrap();
    let id = writer
        .add_topic(TopicSpec::of::<edge_servo::ros::msg::JointState>(
            "/joint_states",
            vec![QosProfile::default()],
        ))
        .unwrap();
    for k in 0..20u64 {
        // A header, then a string length of 2^32 - 1 where the stamp's strings begin.
        let mut data = vec![0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0];
        data.extend_from_slice(&[0xff; 8]);
        writer
            .write(id, 1_000_000_000 + k * 50_000_000, 0, &data)
            .unwrap();
    }
    writer.finish().unwrap();
    let play = Command::new(env!("CARGO_BIN_EXE_edge_servo"))
        .args(["play", "--quiet", "--wait-for-subscribers=10"])
        .arg(&dir)
        .env("ROS_DOMAIN_ID", ros2.domain.to_string())
        .output()
        .unwrap();
    assert!(play.status.success(), "{play:?}");
    // The count stays in every status; the WARN that names it is one report (and the log).
    let unreadable = "m.status[0].name == 'sim_camera' and any(kv.key == 'messages_unreadable' \
         and int(kv.value) > 0 for kv in m.status[0].values)";
    ros2.echo_once(
        "/diagnostics",
        30,
        &["--full-length", "--filter", unreadable],
    );
    assert!(
        camera
            .log()
            .contains("messages on /joint_states could not be read"),
        "{}",
        camera.log()
    );
    assert!(camera.alive(), "{}", camera.log());
    assert_eq!(camera.stop(), Some(0), "{}", camera.log());
}
