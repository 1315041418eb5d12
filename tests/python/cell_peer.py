"""rclpy (ROS 2 Jazzy, Fast DDS) as the other side of the edge_servo nodes, for tests/nodes_rclpy.rs.

Each subcommand does what a user would do with `ros2 topic pub/echo` or
`ros2 node list`, and prints one JSON object with what it saw. Run it with scripts/venv-python;
ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE come from the environment.
"""

import argparse
import json
import os
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
JOINTS = [f"joint_a{i}" for i in range(1, 7)]


def stamp_now(node):
    return node.get_clock().now().to_msg()


def camera_info(node, stamp):
    info = CameraInfo()
    info.header.stamp = stamp
    info.header.frame_id = "camera_optical_frame"
    info.width, info.height = 640, 480
    info.distortion_model = "plumb_bob"
    info.d = [0.0] * 5
    info.k = [760.0, 0.0, 319.5, 0.0, 760.0, 239.5, 0.0, 0.0, 1.0]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.p = [760.0, 0.0, 319.5, 0.0, 0.0, 760.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    return info


def edge_image(stamp, encoding="mono8", rows_dark=200):
    """Dark (sheet) above row `rows_dark`, light (table) below: an edge across every column."""
    img = Image()
    img.header.stamp = stamp
    img.header.frame_id = "camera_optical_frame"
    img.width, img.height = 640, 480
    img.encoding = encoding
    channels = {"mono8": 1, "rgb8": 3}[encoding] if encoding in ("mono8", "rgb8") else 1
    img.step = 640 * channels
    row_dark = bytes([40]) * img.step
    row_light = bytes([200]) * img.step
    img.data = row_dark * rows_dark + row_light * (480 - rows_dark)
    return img


def spin_for(node, seconds, until=None):
    end = time.time() + seconds
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
        if until is not None and until():
            return True
    return until() if until is not None else True


def collect_diagnostics(seen):
    def cb(msg):
        for st in msg.status:
            seen["diagnostics"][st.name] = {
                "level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                "message": st.message,
                "values": {kv.key: kv.value for kv in st.values},
            }
    return cb


def sample(trajectory, t):
    """The positions of `trajectory` (stamp, [(time_from_start, positions)]) at time `t` [s],
    linear between points, held before the first and after the last."""
    stamp, points = trajectory
    dt = t - stamp
    if dt <= points[0][0]:
        return points[0][1]
    for (ta, qa), (tb, qb) in zip(points, points[1:], strict=False):
        if dt <= tb:
            w = (dt - ta) / (tb - ta) if tb > ta else 1.0
            return [a + w * (b - a) for a, b in zip(qa, qb, strict=True)]
    return points[-1][1]


def time_of(ns):
    """builtin_interfaces/Time of `ns` [ns]."""
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_of(t):
    return t.sec * 1_000_000_000 + t.nanosec


def feed(args):
    """Publish joint states (12 ms), camera info and edge images (20 ms) as a robot and a camera
    would (`ros2 topic pub`), and echo what the nodes publish (`ros2 topic echo`).

    With --check-eq1 the joint states are stamped on an exact 12 ms grid and sent in lockstep
    with the commands, and every command is checked against eq. (1) (feedforward_check.py)."""
    node = rclpy.create_node("cell_peer")
    q = json.loads(args.joints)
    names = json.loads(args.names) if args.names else JOINTS
    js_pub = node.create_publisher(JointState, "/joint_states", RELIABLE)
    img_pub = node.create_publisher(Image, "/camera/image_raw", qos_profile_sensor_data)
    info_pub = node.create_publisher(CameraInfo, "/camera/camera_info", qos_profile_sensor_data)
    seen = {"trajectories": 0, "trajectory_points": 0, "trajectory_joint_names": [],
            "commands": 0, "command": None, "diagnostics": {}, "joint_states_sent": 0,
            "images_sent": 0}

    latest = [None]  # (stamp [s], [(time_from_start [s], positions)]) of the newest trajectory
    lockstep = args.check_eq1
    # Lockstep: the stamps of the joint states sent [ns], the commands that came after each (its
    # window, until the next joint state was sent) and every trajectory received.
    ticks, windows, trajectories = [], [], []

    def on_trajectory(msg):
        seen["trajectories"] += 1
        seen["trajectory_points"] = len(msg.points)
        seen["trajectory_joint_names"] = list(msg.joint_names)
        if msg.points:
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            latest[0] = (stamp, [(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
                                  list(p.positions)) for p in msg.points])
            if lockstep and list(msg.joint_names) == JOINTS:
                trajectories.append((ns_of(msg.header.stamp),
                                     [ns_of(p.time_from_start) for p in msg.points],
                                     [list(p.positions) for p in msg.points]))

    def on_command(msg):
        seen["commands"] += 1
        seen["command"] = list(msg.data)
        if lockstep and windows:
            windows[-1].append(list(msg.data))

    node.create_subscription(JointTrajectory, "/edge_servo/desired_trajectory", on_trajectory, RELIABLE)
    node.create_subscription(Float64MultiArray, "/forward_position_controller/commands", on_command, RELIABLE)
    node.create_subscription(DiagnosticArray, "/diagnostics", collect_diagnostics(seen), RELIABLE)
    start = time.time()
    # The lockstep grid starts at 1000 s, a robot's own clock: the nodes take the stamps as the
    # cell's time and compute with them in f64 seconds, which near the epoch's 1.8e9 s resolve
    # only 0.24 us; a sample of the preview then lands up to 2e-5 of a cycle off (2e-7 rad at
    # 1 rad/s, up to 2e-6 rad summed over eq. (1)). At 1000 s that is 1e-13 s: the check measures
    # eq. (1), not the resolution of epoch seconds.
    start_ns = 1_000_000_000_000 if lockstep else node.get_clock().now().nanoseconds
    # The robot's cycle: joint_feedforward's cycle_time in lockstep (the one its preview uses).
    period = args.cycle_time if lockstep else 0.012
    cycle_ns = round(period * 1e9)
    next_js = next_img = start
    sent_at = start
    last_image_ns = None
    commands_at_stop = None
    while time.time() - start < args.seconds:
        now = time.time()
        elapsed = now - start
        if lockstep:
            # A command is paired with its tick on the wire by sending the next joint state only
            # once the command of the last one came (or after a timeout): the stage answers each
            # tick at most once, in order, and only after its joint state, so the one command in
            # a window is that tick's. The grid keeps the ticks consecutive (no missed cycles)
            # and never ahead of the wall clock.
            due = now >= start + len(ticks) * period
            ready = not windows or windows[-1] or now - sent_at >= args.lockstep_timeout
            send = due and ready
        else:
            send = now >= next_js
        if send and elapsed < args.stop_joints_after:
            next_js += 0.012
            js = JointState()
            if lockstep:
                js.header.stamp = time_of(start_ns + len(ticks) * cycle_ns)
            else:
                js.header.stamp = stamp_now(node)
            js.name = names
            if args.follow and latest[0] is not None:
                # An ideal robot: where the newest trajectory puts the joints at this stamp.
                q = sample(latest[0], js.header.stamp.sec + js.header.stamp.nanosec * 1e-9)
            js.position = [float(v) for v in q]
            if lockstep:
                ticks.append(ns_of(js.header.stamp))
                windows.append([])
                sent_at = now
            js_pub.publish(js)
            seen["joint_states_sent"] += 1
        # Counted from 0.5 s after the stop: joint_feedforward's 0.1 s joint state timeout, the
        # commands still on the wire, and room for a stall of a node or of this loop.
        if elapsed >= args.stop_joints_after + 0.5 and commands_at_stop is None:
            commands_at_stop = seen["commands"]
        if now >= next_img and elapsed < args.stop_images_after:
            next_img += 0.020
            # The exposure a little in the past, so the joint state after it is already out (in
            # lockstep, before the newest joint state: the ticks' grid is the cell's time).
            if lockstep:
                stamp_ns = ticks[-1] - 15_000_000 if ticks else None
            else:
                stamp_ns = (node.get_clock().now() - rclpy.duration.Duration(seconds=0.015)).nanoseconds
            if stamp_ns is not None and (last_image_ns is None or stamp_ns > last_image_ns):
                last_image_ns = stamp_ns
                info_pub.publish(camera_info(node, time_of(stamp_ns)))
                img_pub.publish(edge_image(time_of(stamp_ns), args.images))
                seen["images_sent"] += 1
        rclpy.spin_once(node, timeout_sec=0.002)
    if commands_at_stop is not None:
        # Commands that still came more than 0.5 s after the joint states stopped.
        seen["commands_after_joint_states_stopped"] = seen["commands"] - commands_at_stop
    # The nodes report once a second: a report still on its way when the feed ends (a slow
    # discovery of a node's /diagnostics) is waited for, up to 3 s, without feeding.
    wanted = [n for n in args.diagnostics_from.split(",") if n]
    spin_for(node, 3.0, until=lambda: all(n in seen["diagnostics"] for n in wanted))
    node.destroy_node()
    if lockstep:
        from feedforward_check import Feedforward, check
        ff = Feedforward(args.params, args.cycle_time, args.stop_fraction)
        paired = [(k, w[0]) for k, w in enumerate(windows) if len(w) == 1]
        # The joint states sent never move: what the stage takes as held before its first command.
        seen["eq1"] = check(ff, ticks, paired, trajectories, measured=q)
        seen["eq1"]["ticks"] = len(ticks)
        seen["eq1"]["ticks_unanswered"] = sum(1 for w in windows if not w)
        seen["eq1"]["windows_with_several_commands"] = sum(1 for w in windows if len(w) > 1)
        if args.dump:
            with open(args.dump, "w") as f:
                json.dump({"ticks": ticks, "windows": windows, "trajectories": trajectories}, f)
    return seen


def watch(args):
    """Echo /joint_states and /diagnostics, and list the nodes in the graph (`ros2 node list`)."""
    node = rclpy.create_node("cell_watch")
    seen = {"joint_states": 0, "joint_names": [], "stamps_increase": True, "diagnostics": {}}
    last = [None]
    arrivals = []

    def on_js(msg):
        seen["joint_states"] += 1
        seen["joint_names"] = list(msg.name)
        arrivals.append(time.time())
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if last[0] is not None and t <= last[0]:
            seen["stamps_increase"] = False
        last[0] = t

    node.create_subscription(JointState, args.joint_states, on_js, RELIABLE)
    node.create_subscription(DiagnosticArray, "/diagnostics", collect_diagnostics(seen), RELIABLE)
    from rcl_interfaces.msg import Log
    seen["rosout"] = {}
    def on_log(msg):
        seen["rosout"].setdefault(msg.name, msg.msg)
    node.create_subscription(Log, "/rosout", on_log, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=rclpy.qos.DurabilityPolicy.TRANSIENT_LOCAL))
    wanted = [n for n in args.nodes.split(",") if n]
    def all_there():
        names = {n for n, _ in node.get_node_names_and_namespaces()}
        return all(w in names for w in wanted) and all(
            any(d == w or d.endswith("/" + w) for d in seen["diagnostics"]) for w in wanted)
    spin_for(node, args.seconds, until=lambda: all_there() and seen["joint_states"] > args.min_joint_states)
    # Messages per second between the first and the last arrival (a slow start of the echo or
    # its discovery does not count).
    seen["rate_hz"] = ((len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
                       if len(arrivals) > 1 and arrivals[-1] > arrivals[0] else 0.0)
    seen["nodes"] = sorted({n for n, _ in node.get_node_names_and_namespaces()})
    seen["nodes_with_namespaces"] = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces())
    node.destroy_node()
    return seen


def clock(args):
    """Publish /clock (rosgraph_msgs/Clock) from `start` s, as `ros2 bag play --clock` does, and
    echo the stamps of /joint_states, each against the /clock this peer had sent: how far each
    stamp lags the newest /clock sent when the joint state was published (its DDS source
    timestamp, on this host's clock), and when this peer took it."""
    import bisect

    from rosgraph_msgs.msg import Clock
    node = rclpy.create_node("cell_clock")
    pub = node.create_publisher(Clock, "/clock", qos_profile_sensor_data)
    published = []  # every /clock value sent [ns], increasing
    sent_at = []  # when each was sent [ns, system clock]
    received = []  # (stamp, newest /clock sent at its publication, when taken here) [ns]

    def newest_at(t_ns):
        i = bisect.bisect_right(sent_at, t_ns)
        return published[i - 1] if i else None

    def on_js(m, info):
        received.append((ns_of(m.header.stamp), newest_at(info["source_timestamp"]),
                         published[-1] if published else None))

    node.create_subscription(JointState, "/joint_states", on_js, RELIABLE)
    start = time.time()
    start_ns = round(args.start * 1e9)
    while time.time() - start < args.seconds:
        now_ns = time.time_ns()
        t_ns = start_ns + round((now_ns * 1e-9 - start) * 1e9)
        msg = Clock()
        msg.clock = time_of(t_ns)
        sent_at.append(now_ns)
        published.append(t_ns)
        pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.005)
    node.destroy_node()
    sent = set(published)
    # Before its first /clock a node's ROS time is 0 (as in rclcpp and rclpy): joint states
    # stamped so (sim_joint_state publishes none) would come first; they are counted apart.
    first = next((i for i, (s, _, _) in enumerate(received) if s != 0), len(received))
    timed = received[first:]

    def lags(column):
        values = sorted((r[column] - r[0]) * 1e-9 for r in timed if r[column] is not None)
        if not values:
            return {}
        name = {1: "lag", 2: "lag_taken"}[column]
        return {f"{name}_min_s": values[0], f"{name}_p50_s": values[len(values) // 2],
                f"{name}_p99_s": values[int(0.99 * (len(values) - 1))], f"{name}_max_s": values[-1],
                f"{name}_count": len(values)}

    return {
        "stamps": [r[0] * 1e-9 for r in timed[-20:]],
        "count": len(received),
        "stamped_zero_before_clock": first,
        "timed": len(timed),
        "clock_published": len(published),
        # Stamps that are not a /clock value this peer sent (nor 0 before the first).
        "not_a_clock_sent": sum(1 for r in timed if r[0] not in sent),
        "stamps_decrease": sum(1 for a, b in zip(timed, timed[1:], strict=False) if b[0] < a[0]),
        "span_s": (timed[-1][0] - timed[0][0]) * 1e-9 if timed else 0.0,
        "clock_span_s": (published[-1] - published[0]) * 1e-9 if published else 0.0,
        **lags(1),
        **lags(2),
    }


def main():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("feed")
    p.add_argument("--joints", required=True)
    p.add_argument("--names", default="")
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--images", default="mono8")
    p.add_argument("--stop-images-after", type=float, default=1e9)
    p.add_argument("--stop-joints-after", type=float, default=1e9)
    p.add_argument("--check-eq1", action="store_true",
                   help="joint states in lockstep with the commands; check each against eq. (1)")
    p.add_argument("--lockstep-timeout", type=float, default=0.3,
                   help="send the next joint state after this long without a command [s]")
    p.add_argument("--params", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "params"),
                   help="the parameter files joint_feedforward reads (for --check-eq1)")
    p.add_argument("--cycle-time", type=float, default=0.012, help="joint_feedforward's cycle_time [s]")
    p.add_argument("--stop-fraction", type=float, default=0.5,
                   help="joint_feedforward's stop_acceleration_fraction")
    p.add_argument("--diagnostics-from", default="",
                   help="nodes (comma-separated) whose /diagnostics to wait for at the end")
    p.add_argument("--dump", default="", help="write the ticks, commands and trajectories here")
    p.add_argument("--follow", action="store_true",
                   help="joint states follow the desired trajectory (an ideal robot)")
    p = sub.add_parser("watch")
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--nodes", default="")
    p.add_argument("--joint-states", default="/joint_states")
    p.add_argument("--min-joint-states", type=int, default=50)
    p = sub.add_parser("clock")
    p.add_argument("--start", type=float, default=1000.0)
    p.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    rclpy.init()
    try:
        out = {"feed": feed, "watch": watch, "clock": clock}[args.cmd](args)
    finally:
        rclpy.try_shutdown()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
