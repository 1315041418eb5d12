"""The rclpy side of the DDS round trips of scripts/bench-peers.sh (comparison 4), the same two
roles as examples/bench_dds.rs, so the four pairings are the four combinations of the two:

    python scripts/bench_dds.py ping image|trajectory COUNT   # one JSON line
    python scripts/bench_dds.py echo image|trajectory SECONDS

The same topics (/edge_servo_bench/KIND_ping and _pong), messages (a 640 x 480 mono8 Image; a
JointTrajectory of 16 points of 6 joints) and QoS (the image best effort, keep last 5, as
qos_profile_sensor_data; the trajectory reliable, keep last 10) as the Rust side. The pinger
sends one message at a time, numbered in header.frame_id, waits up to 1 s for it to come back
(a timeout counts as lost), sends until the first one comes back (discovery, at most 20 s) and
does not count the 10 round trips after it. Run it with the package's Fast DDS profile
(FASTRTPS_DEFAULT_PROFILES_FILE=params/fastdds_rclpy.xml): without it most images from RustDDS
are lost (README, "rclpy and large messages").

rclpy's single-threaded executor runs the subscription callback; the pinger spins it until its
message is back, so what is timed is rclpy's own path from the wire to the callback and back.
"""

import json
import signal
import sys
import time

import rclpy
from builtin_interfaces.msg import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


def image():
    m = Image()
    m.height, m.width, m.encoding, m.step = 480, 640, "mono8", 640
    m.data = bytes(i % 251 for i in range(640 * 480))
    return m


def trajectory():
    m = JointTrajectory()
    m.joint_names = [f"joint_a{j}" for j in range(1, 7)]
    for i in range(16):
        p = JointTrajectoryPoint()
        p.positions = [0.01 * (i + j) for j in range(6)]
        p.velocities = [0.1] * 6
        p.accelerations = [0.5] * 6
        p.time_from_start = Duration(sec=0, nanosec=12_000_000 * i)
        m.points.append(p)
    return m


KINDS = {
    "image": (Image, image, qos_profile_sensor_data),
    "trajectory": (
        JointTrajectory,
        trajectory,
        QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                   depth=10),
    ),
}


def ends(kind, role, send, receive):
    cls, _, qos = KINDS[kind]
    node = rclpy.create_node(f"bench_dds_py_{role}_{kind}")
    inbox = []
    node.create_subscription(cls, f"/edge_servo_bench/{kind}_{receive}", inbox.append, qos)
    return node, node.create_publisher(cls, f"/edge_servo_bench/{kind}_{send}", qos), inbox


def wait(node, inbox, number, timeout):
    """Spins until message `number` is back (True) or `timeout` s have passed (False)."""
    end = time.monotonic() + timeout
    while True:
        while inbox:
            if inbox.pop(0).header.frame_id == number:
                return True
        left = end - time.monotonic()
        if left <= 0:
            return False
        rclpy.spin_once(node, timeout_sec=left)


def ping(kind, count):
    node, pub, inbox = ends(kind, "ping", "ping", "pong")
    message = KINDS[kind][1]()
    number = 0
    started = time.monotonic()
    while True:
        number += 1
        message.header.frame_id = str(number)
        pub.publish(message)
        if wait(node, inbox, str(number), 0.2) or inbox:
            break
        if time.monotonic() - started > 20:
            raise SystemExit(f"no echo of /edge_servo_bench/{kind}_ping within 20 s")
    wait(node, inbox, "none", 0.3)
    inbox.clear()
    rtt, lost = [], 0
    for i in range(count + 10):
        number += 1
        message.header.frame_id = str(number)
        sent = time.perf_counter()
        pub.publish(message)
        back = wait(node, inbox, str(number), 1.0)
        ms = (time.perf_counter() - sent) * 1e3
        if i >= 10:
            if back:
                rtt.append(ms)
            else:
                lost += 1
        time.sleep(0.005)
    print(json.dumps({"pinger": "rclpy", "type": kind, "count": count, "lost": lost,
                      "rtt_ms": rtt}), flush=True)
    node.destroy_node()


def echo(kind, seconds):
    """Echoes for `seconds`, or until SIGINT or SIGTERM (how bench-peers.sh ends it)."""
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    node, pub, inbox = ends(kind, "echo", "pong", "ping")
    end = time.monotonic() + seconds
    while not stop and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.2)
        while inbox:
            pub.publish(inbox.pop(0))
    node.destroy_node()


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("ping", "echo") or sys.argv[2] not in KINDS:
        raise SystemExit(__doc__)
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        if sys.argv[1] == "ping":
            ping(sys.argv[2], int(sys.argv[3]))
        else:
            echo(sys.argv[2], float(sys.argv[3]))
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
