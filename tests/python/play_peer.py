"""rclpy (ROS 2 Jazzy, Fast DDS) receiving what `edge_servo play` publishes, for tests/bag_cli.rs.

    play_peer.py TOPIC:TYPE [TOPIC:TYPE ...] --seconds S [--idle S]

Subscribes to each topic as serialized bytes (`raw=True`, so nothing is decoded or re-encoded on
the way), best effort (it matches reliable and best-effort writers), keep last 1000. Prints
"READY" on stderr once subscribed, then, after S seconds or after IDLE seconds without a message
once one came, one JSON object: {topic: [{"hex": serialized message, "t": receive time [s]}]}.
"""

import argparse
import importlib
import json
import sys
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy


def get_message(type_name):
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('topics', nargs='+', help='TOPIC:TYPE (pkg/msg/Type)')
    parser.add_argument('--seconds', type=float, required=True)
    parser.add_argument('--idle', type=float, default=1.5)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('play_peer')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                     history=HistoryPolicy.KEEP_LAST)
    seen = {}
    last = [None]

    def keep(topic):
        def callback(data):
            now = time.monotonic()
            seen[topic].append({'hex': bytes(data).hex(), 't': now})
            last[0] = now
        return callback

    subscriptions = []
    for spec in args.topics:
        topic, type_name = spec.split(':', 1)
        seen[topic] = []
        subscriptions.append(node.create_subscription(
            get_message(type_name), topic, keep(topic), qos, raw=True))
    print('READY', file=sys.stderr, flush=True)
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
        if last[0] is not None and time.monotonic() - last[0] > args.idle:
            break
    print(json.dumps(seen))
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
