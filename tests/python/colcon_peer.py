"""rclpy with the message types the colcon build generated (edge_servo.msg), for tests/colcon.rs.

Run it with scripts/venv-python after sourcing <install>/setup.bash (which puts the generated
Python package on PYTHONPATH and its typesupport libraries on LD_LIBRARY_PATH). Each subcommand
prints one JSON object. ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE come from the
environment.

  cdr SAMPLE_JSON RUST_HEX    serialize_message() of the sample, the offsets of its alignment
                              padding, and the sample decoded from the Rust bytes
  echo --joints Q             feed edge_extractor (as cell_peer.py feed) and echo /edge_servo/edge,
                              each valid one's points back-projected from their pixels here
  publish --joints Q --x X    publish joint states and EdgeObservations of an edge at x = X, echo
                              /diagnostics and /edge_servo/sensed_path
"""

import argparse
import importlib
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np
import rclpy
from cell_peer import JOINTS, RELIABLE, camera_info, collect_diagnostics, edge_image

# The generated type: this import is what the colcon build must make possible.
from edge_servo.msg import EdgeObservation
from feedforward_check import node_parameters
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition as idl


def message_class(t):
    """The Python class of a rosidl NamespacedType."""
    return getattr(importlib.import_module('.'.join(t.namespaces)), t.name)


def from_plain(cls, value):
    """A message of `cls` from nested dicts and lists (the Rust struct as JSON)."""
    msg = cls()
    for (name, _), t in zip(cls.get_fields_and_field_types().items(), cls.SLOT_TYPES, strict=True):
        v = value[name]
        if isinstance(t, idl.NamespacedType):
            v = from_plain(message_class(t), v)
        elif isinstance(t, idl.AbstractNestedType) and isinstance(t.value_type, idl.NamespacedType):
            v = [from_plain(message_class(t.value_type), e) for e in v]
        setattr(msg, name, v)
    return msg


def to_plain(msg):
    out = {}
    for (name, _), t in zip(type(msg).get_fields_and_field_types().items(), type(msg).SLOT_TYPES, strict=True):
        v = getattr(msg, name)
        if isinstance(t, idl.NamespacedType):
            v = to_plain(v)
        elif isinstance(t, idl.AbstractNestedType):
            v = [to_plain(e) if isinstance(t.value_type, idl.NamespacedType) else e for e in v]
        out[name] = v
    return out


# Sizes of the primitive types in CDR (XCDR version 1, as Fast DDS writes for ROS 2).
SIZES = {
    'boolean': 1, 'octet': 1, 'char': 1, 'uint8': 1, 'int8': 1, 'int16': 2, 'uint16': 2,
    'int32': 4, 'uint32': 4, 'int64': 8, 'uint64': 8, 'float': 4, 'double': 8,
}


def padding(msg):
    """Offsets (from the start of the payload, after the 4-byte encapsulation header) of the
    bytes CDR inserts to align each primitive to its size: Fast CDR skips them without writing,
    so serialize_message() leaves whatever the buffer held there."""
    pad = []

    def align(pos, n):
        new = (pos + n - 1) // n * n
        pad.extend(range(pos, new))
        return new

    def value(v, t, pos):
        if isinstance(t, idl.BasicType):
            pos = align(pos, SIZES[t.typename])
            return pos + SIZES[t.typename]
        if isinstance(t, idl.AbstractString):
            pos = align(pos, 4)
            return pos + 4 + len(v.encode()) + 1
        if isinstance(t, idl.NamespacedType):
            return message(v, pos)
        if isinstance(t, idl.Array):
            for e in v:
                pos = value(e, t.value_type, pos)
            return pos
        if isinstance(t, idl.AbstractSequence):
            pos = align(pos, 4) + 4
            for e in v:
                pos = value(e, t.value_type, pos)
            return pos
        raise TypeError(f'no CDR layout for {t}')

    def message(m, pos):
        for (name, _), t in zip(type(m).get_fields_and_field_types().items(), type(m).SLOT_TYPES, strict=True):
            pos = value(getattr(m, name), t, pos)
        return pos

    end = message(msg, 0)
    return pad, end


def cdr(args):
    sample = from_plain(EdgeObservation, json.loads(args.sample))
    ours = serialize_message(sample)
    pad, end = padding(sample)
    rust = bytes.fromhex(args.rust_hex)
    decoded = deserialize_message(rust, EdgeObservation)
    return {
        'rclpy_hex': ours.hex(),
        'padding': pad,
        'payload_length': end,
        'decoded_equal': decoded == sample,
        'decoded': to_plain(decoded),
        'module': type(sample).__module__,
    }


def joint_state(node, q):
    from sensor_msgs.msg import JointState
    js = JointState()
    js.header.stamp = node.get_clock().now().to_msg()
    js.name = JOINTS
    js.position = [float(v) for v in q]
    return js


def back_project(k, pose, us, vs, plane_z):
    """Where the viewing rays of the pixels (us, vs) meet the plane z = plane_z of base_link,
    for a pinhole camera with the camera matrix k (row-major 3 x 3, no distortion) at `pose`
    (geometry_msgs/Pose of camera_optical_frame in base_link): numpy, from the message's fields
    and K only."""
    K = np.array(k, dtype=float).reshape(3, 3)
    pix = np.stack([np.asarray(us, dtype=float), np.asarray(vs, dtype=float), np.ones(len(us))])
    rays = np.linalg.solve(K, pix)  # optical frame, z = 1
    x, y, z, w = (pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    o = np.array([pose.position.x, pose.position.y, pose.position.z])
    d = R @ rays
    t = (plane_z - o[2]) / d[2]
    return (o[:, None] + d * t).T


def echo(args):
    """What `ros2 topic echo /edge_servo/edge` prints, from a running edge_extractor fed with
    joint states, camera info and edge images."""
    from sensor_msgs.msg import CameraInfo, Image, JointState
    node = rclpy.create_node('colcon_echo')
    q = json.loads(args.joints)
    js_pub = node.create_publisher(JointState, '/joint_states', RELIABLE)
    img_pub = node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    info_pub = node.create_publisher(CameraInfo, '/camera/camera_info', qos_profile_sensor_data)
    seen = {'count': 0, 'valid': 0, 'first_valid': None, 'reasons': [], 'types': [],
            'points': 0, 'back_projected': 0, 'back_projection_max_error_m': None}
    # The calibration this peer publishes and the work plane the node puts the edge on.
    k = camera_info(node, node.get_clock().now().to_msg()).k
    plane_z = float(node_parameters(args.params, 'edge_extractor')['plane_z']) if args.params else 0.0
    seen['plane_z'] = plane_z

    def on_edge(msg):
        seen['count'] += 1
        if msg.valid:
            seen['valid'] += 1
            if seen['first_valid'] is None:
                seen['first_valid'] = to_plain(msg)
            points = np.array([[p.x, p.y, p.z] for p in msg.points])
            ours = back_project(k, msg.camera_pose, msg.pixel_u, msg.pixel_v, plane_z)
            seen['points'] += len(points)
            if len(ours) == len(points) and len(points):
                err = float(np.abs(ours - points).max())
                seen['back_projected'] += len(points)
                prev = seen['back_projection_max_error_m']
                seen['back_projection_max_error_m'] = err if prev is None else max(prev, err)
        elif len(seen['reasons']) < 5:
            seen['reasons'].append(msg.reason)

    node.create_subscription(EdgeObservation, '/edge_servo/edge', on_edge, RELIABLE)
    start = time.time()
    next_js = next_img = start
    while time.time() - start < args.seconds:
        now = time.time()
        if now >= next_js:
            next_js += 0.012
            js_pub.publish(joint_state(node, q))
        if now >= next_img:
            next_img += 0.020
            stamp = (node.get_clock().now() - rclpy.duration.Duration(seconds=0.015)).to_msg()
            info_pub.publish(camera_info(node, stamp))
            img_pub.publish(edge_image(stamp))
        rclpy.spin_once(node, timeout_sec=0.002)
        if seen['valid'] >= args.enough:
            break
    # The graph's view of the publisher (what `ros2 topic info -v` shows).
    seen['types'] = sorted({i.topic_type for i in node.get_publishers_info_by_topic('/edge_servo/edge')})
    node.destroy_node()
    return seen


def publish(args):
    """`ros2 topic pub /edge_servo/edge edge_servo/msg/EdgeObservation ...` with an edge at
    x = args.x along the whole reference line, plus the joint states impedance_trajectory needs."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Point
    from nav_msgs.msg import Path
    from sensor_msgs.msg import JointState
    node = rclpy.create_node('colcon_publish')
    q = json.loads(args.joints)
    js_pub = node.create_publisher(JointState, '/joint_states', RELIABLE)
    edge_pub = node.create_publisher(EdgeObservation, '/edge_servo/edge', RELIABLE)
    seen = {'sent': 0, 'diagnostics': {}, 'sensed_paths': 0, 'sensed_x': []}
    node.create_subscription(DiagnosticArray, '/diagnostics', collect_diagnostics(seen), RELIABLE)

    def on_sensed(msg):
        seen['sensed_paths'] += 1
        seen['sensed_x'] = [p.pose.position.x for p in msg.poses]

    node.create_subscription(Path, '/edge_servo/sensed_path', on_sensed, RELIABLE)
    ys = [-0.5 + 0.002 * i for i in range(501)]
    start = time.time()
    next_js = next_edge = start
    while time.time() - start < args.seconds:
        now = time.time()
        if now >= next_js:
            next_js += 0.012
            js_pub.publish(joint_state(node, q))
        if now >= next_edge:
            next_edge += 0.020
            obs = EdgeObservation()
            obs.header.stamp = (node.get_clock().now() - rclpy.duration.Duration(seconds=0.015)).to_msg()
            obs.header.frame_id = 'camera_optical_frame'
            obs.camera_pose.position = Point(x=args.x - 0.1, y=-0.35, z=0.6)
            obs.points = [Point(x=args.x, y=y, z=0.0) for y in ys]
            obs.pixel_u = [float(i) for i in range(len(ys))]
            obs.pixel_v = [240.0] * len(ys)
            obs.valid = True
            edge_pub.publish(obs)
            seen['sent'] += 1
        rclpy.spin_once(node, timeout_sec=0.002)
    node.destroy_node()
    return seen


def main():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest='cmd', required=True)
    p = sub.add_parser('cdr')
    p.add_argument('sample')
    p.add_argument('rust_hex')
    p = sub.add_parser('echo')
    p.add_argument('--joints', required=True)
    p.add_argument('--seconds', type=float, default=10.0)
    p.add_argument('--enough', type=int, default=20, help='stop after this many valid ones')
    p.add_argument('--params', default='', help="the package's params/ (edge_extractor's plane_z)")
    p = sub.add_parser('publish')
    p.add_argument('--joints', required=True)
    p.add_argument('--x', type=float, default=0.66)
    p.add_argument('--seconds', type=float, default=4.0)
    args = parser.parse_args()
    if args.cmd == 'cdr':
        print(json.dumps(cdr(args)))
        return
    rclpy.init()
    try:
        out = {'echo': echo, 'publish': publish}[args.cmd](args)
    finally:
        rclpy.try_shutdown()
    print(json.dumps(out, default=list))


if __name__ == '__main__':
    main()
