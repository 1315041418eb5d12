"""rclpy (ROS 2 Jazzy, Fast DDS) receiving what `edge_servo play` publishes, for tests/bag_cli.rs.

    play_peer.py TOPIC:TYPE[:reliable] [TOPIC:TYPE[:reliable] ...] --seconds S [--idle S]
                 [--digest] [--fastdds-profile FILE]

Subscribes to each topic as serialized bytes (`raw=True`, so nothing is decoded or re-encoded on
the way), best effort (it matches reliable and best-effort writers) or, with ":reliable", reliable
(as rclpy's default profile; matches only reliable writers), keep last 1000. Prints
"READY" on stderr once subscribed, then, after S seconds or after IDLE seconds without a message
once one came, one JSON object: {topic: [message, ...]} in the order received, each message
{"hex": serialized message} (with --digest instead {"size": bytes, "sha256": hex digest}: a
640 x 480 image is 300 KB) and its times: "t", the callback's time.monotonic() [s];
"received_ns", when Fast DDS received it, and "source_ns", the writer's source timestamp (both
system clock [ns], from the message info).

--fastdds-profile FILE: the Fast DDS XML profile to use (FASTRTPS_DEFAULT_PROFILES_FILE and
FASTDDS_DEFAULT_PROFILES_FILE, set before rclpy loads). Large images from RustDDS need the
package's params/fastdds_rclpy.xml (4 MiB socket buffers; README, "rclpy peers"): with Fast DDS's
default buffer most of them are lost.
"""

import argparse
import hashlib
import importlib
import json
import os
import pathlib
import sys
import time


def get_message(type_name):
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('topics', nargs='+', help='TOPIC:TYPE[:reliable] (TYPE: pkg/msg/Type)')
    parser.add_argument('--seconds', type=float, required=True)
    parser.add_argument('--idle', type=float, default=1.5)
    parser.add_argument('--digest', action='store_true', help='size and SHA-256 instead of the bytes')
    parser.add_argument('--fastdds-profile', type=pathlib.Path, help='Fast DDS XML profile')
    args = parser.parse_args()
    if args.fastdds_profile is not None:
        profile = args.fastdds_profile.resolve()
        if 'listenSocketBufferSize' not in profile.read_text():
            print(f'{profile}: not a profile with socket buffer sizes', file=sys.stderr)
            return 2
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
        os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(profile)
    # Imported after the environment is set: Fast DDS reads the profile when rclpy creates the
    # participant.
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node('play_peer')
    seen = {}
    last = [None]

    def keep(topic):
        def callback(data, info):
            now = time.monotonic()
            # Only kept here; hashed after the end, so that the callback stays short.
            seen[topic].append((bytes(data), now, info['received_timestamp'], info['source_timestamp']))
            last[0] = now
        return callback

    subscriptions = []
    for spec in args.topics:
        topic, type_name, *reliability = spec.split(':')
        if reliability not in ([], ['reliable']):
            parser.error(f'{spec}: expected TOPIC:TYPE or TOPIC:TYPE:reliable')
        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE if reliability else ReliabilityPolicy.BEST_EFFORT)
        seen[topic] = []
        subscriptions.append(node.create_subscription(
            get_message(type_name), topic, keep(topic), qos, raw=True))
    print('READY', os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '(no Fast DDS profile)'),
          file=sys.stderr, flush=True)
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
        if last[0] is not None and time.monotonic() - last[0] > args.idle:
            break
    node.destroy_node()
    rclpy.shutdown()

    def entry(data, t, received_ns, source_ns):
        if args.digest:
            e = {'size': len(data), 'sha256': hashlib.sha256(data).hexdigest()}
        else:
            e = {'hex': data.hex()}
        e.update(t=t, received_ns=received_ns, source_ns=source_ns)
        return e

    print(json.dumps({topic: [entry(*m) for m in messages] for topic, messages in seen.items()}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
