"""The peer of `edge_servo record` in scripts/bench-peers.sh (comparison 5b): a recorder a user
would write in Python, rclpy taking the serialized messages (raw=True, no deserialisation) and
rosbags' writer putting them into a rosbag2 bag (version 9, MCAP), as `edge_servo record` does.

    python scripts/bench_record.py OUT_DIR TOPIC SECONDS

Subscribes to TOPIC (sensor_msgs/msg/Image, best effort, keep last 100), writes every message
as it arrives, stops after SECONDS or on SIGINT/SIGTERM, closes the bag and prints one JSON line:
messages written, bytes of their payloads, the process's CPU time (all threads) and its wall
time from the first message to the close.
"""

import json
import signal
import sys
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Image


def main():
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    out, topic, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_record_rosbags")
    typestore = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection(topic, "sensor_msgs/msg/Image", typestore=typestore)
    counts = {"messages": 0, "bytes": 0, "first": None}

    def on_message(raw):
        now = time.time_ns()
        if counts["first"] is None:
            counts["first"] = time.perf_counter()
        writer.write(connection, now, raw)
        counts["messages"] += 1
        counts["bytes"] += len(raw)

    qos = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST,
                     depth=100)
    node.create_subscription(Image, topic, on_message, qos, raw=True)
    end = time.monotonic() + seconds
    while not stop and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    writer.close()
    wall = time.perf_counter() - counts["first"] if counts["first"] is not None else 0.0
    print(json.dumps({"recorder": "rosbags", "messages": counts["messages"],
                      "bytes": counts["bytes"], "cpu_s": time.process_time(), "wall_s": wall}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
