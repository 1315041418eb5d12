"""rclpy (ROS 2 Jazzy, Fast DDS) as the other side of the edge_servo nodes, for tests/nodes_rclpy.rs.

Each subcommand does what a user would do with `ros2 topic pub/echo`, `ros2 param` or
`ros2 node list`, and prints one JSON object with what it saw. Run it with scripts/venv-python;
ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE come from the environment.
"""

import argparse
import json
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter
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


def feed(args):
    """Publish joint states (12 ms), camera info and edge images (20 ms) as a robot and a camera
    would (`ros2 topic pub`), and echo what the nodes publish (`ros2 topic echo`)."""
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

    def on_trajectory(msg):
        seen["trajectories"] += 1
        seen["trajectory_points"] = len(msg.points)
        seen["trajectory_joint_names"] = list(msg.joint_names)
        if msg.points:
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            latest[0] = (stamp, [(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
                                  list(p.positions)) for p in msg.points])

    def on_command(msg):
        seen["commands"] += 1
        seen["command"] = list(msg.data)

    node.create_subscription(JointTrajectory, "/edge_servo/desired_trajectory", on_trajectory, RELIABLE)
    node.create_subscription(Float64MultiArray, "/forward_position_controller/commands", on_command, RELIABLE)
    node.create_subscription(DiagnosticArray, "/diagnostics", collect_diagnostics(seen), RELIABLE)
    start = time.time()
    next_js = next_img = start
    commands_at_stop = None
    while time.time() - start < args.seconds:
        now = time.time()
        elapsed = now - start
        if now >= next_js and elapsed < args.stop_joints_after:
            next_js += 0.012
            js = JointState()
            js.header.stamp = stamp_now(node)
            js.name = names
            if args.follow and latest[0] is not None:
                # An ideal robot: where the newest trajectory puts the joints at this stamp.
                q = sample(latest[0], js.header.stamp.sec + js.header.stamp.nanosec * 1e-9)
            js.position = [float(v) for v in q]
            js_pub.publish(js)
            seen["joint_states_sent"] += 1
        # Counted from 0.5 s after the stop: joint_feedforward's 0.1 s joint state timeout, the
        # commands still on the wire, and room for a stall of a node or of this loop.
        if elapsed >= args.stop_joints_after + 0.5 and commands_at_stop is None:
            commands_at_stop = seen["commands"]
        if now >= next_img and elapsed < args.stop_images_after:
            next_img += 0.020
            # The exposure a little in the past, so the joint state after it is already out.
            stamp = node.get_clock().now() - rclpy.duration.Duration(seconds=0.015)
            info_pub.publish(camera_info(node, stamp.to_msg()))
            img_pub.publish(edge_image(stamp.to_msg(), args.images))
            seen["images_sent"] += 1
        rclpy.spin_once(node, timeout_sec=0.002)
    if commands_at_stop is not None:
        # Commands that still came more than 0.5 s after the joint states stopped.
        seen["commands_after_joint_states_stopped"] = seen["commands"] - commands_at_stop
    node.destroy_node()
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
    echo the stamps of /joint_states."""
    from rosgraph_msgs.msg import Clock
    node = rclpy.create_node("cell_clock")
    pub = node.create_publisher(Clock, "/clock", qos_profile_sensor_data)
    stamps = []
    node.create_subscription(JointState, "/joint_states",
                             lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), RELIABLE)
    start = time.time()
    while time.time() - start < args.seconds:
        t = args.start + (time.time() - start)
        msg = Clock()
        msg.clock.sec = int(t)
        msg.clock.nanosec = int((t - int(t)) * 1e9)
        pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.005)
    node.destroy_node()
    return {"stamps": stamps[-20:], "count": len(stamps)}


def call(node, client, request, timeout=10.0):
    if not client.wait_for_service(timeout_sec=timeout):
        raise RuntimeError(f"service {client.srv_name} not available")
    future = client.call_async(request)
    end = time.time() + timeout
    while not future.done() and time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    if not future.done():
        raise RuntimeError(f"no answer from {client.srv_name}")
    return future.result()


def params(args):
    """`ros2 param list/get/set` against one node: the names, values, and each set's outcome."""
    node = rclpy.create_node("cell_params")
    target = args.node
    lister = node.create_client(ListParameters, f"{target}/list_parameters")
    getter = node.create_client(GetParameters, f"{target}/get_parameters")
    setter = node.create_client(SetParameters, f"{target}/set_parameters")
    names = list(call(node, lister, ListParameters.Request()).result.names)
    req = GetParameters.Request()
    req.names = [n for n in names if n in ("D", "method", "n_i", "edge.min_contrast", "gains.joint_a1")]
    values = {}
    for n, v in zip(req.names, call(node, getter, req).values, strict=True):
        values[n] = Parameter.from_parameter_msg(type("P", (), {"name": n, "value": v})()).value \
            if False else _value(v)
    sets = []
    for item in args.set:
        name, raw = item.split("=", 1)
        value = json.loads(raw)
        p = Parameter(name, value=value)
        req = SetParameters.Request()
        req.parameters = [p.to_parameter_msg()]
        result = call(node, setter, req).results[0]
        sets.append({"name": name, "successful": result.successful, "reason": result.reason})
    after = {}
    req = GetParameters.Request()
    req.names = [s["name"] for s in sets]
    if req.names:
        for n, v in zip(req.names, call(node, getter, req).values, strict=True):
            after[n] = _value(v)
    node.destroy_node()
    return {"names": names, "values": values, "sets": sets, "after": after}


def _value(v):
    from rcl_interfaces.msg import ParameterType as T
    return {
        T.PARAMETER_BOOL: lambda: v.bool_value,
        T.PARAMETER_INTEGER: lambda: v.integer_value,
        T.PARAMETER_DOUBLE: lambda: v.double_value,
        T.PARAMETER_STRING: lambda: v.string_value,
        T.PARAMETER_DOUBLE_ARRAY: lambda: list(v.double_array_value),
        T.PARAMETER_INTEGER_ARRAY: lambda: list(v.integer_array_value),
        T.PARAMETER_STRING_ARRAY: lambda: list(v.string_array_value),
        T.PARAMETER_BOOL_ARRAY: lambda: list(v.bool_array_value),
    }.get(v.type, lambda: None)()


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
    p = sub.add_parser("params")
    p.add_argument("--node", required=True)
    p.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    rclpy.init()
    try:
        out = {"feed": feed, "watch": watch, "params": params, "clock": clock}[args.cmd](args)
    finally:
        rclpy.try_shutdown()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
