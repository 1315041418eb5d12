"""Interoperation checks of edge_servo bags with the Python bag readers and writers.

Run by tests/bag_python.rs through scripts/venv-python:

    bag_check.py read BAG_DIR EXPECTED_JSON
        Opens the bag written by edge_servo with mcap-ros2-support (decoding from the schema
        text in the file) and with rosbags (reading the rosbag2 folder, deserializing CDR
        with types registered from the bag's own definitions), and checks that every message
        decodes to the value in EXPECTED_JSON, in log-time order, and that topics, types,
        counts, QoS and type hashes agree. rosbags' own RIHS01 of each type must equal the
        hash in the bag.
    bag_check.py write BAG_DIR EXPECTED_JSON VERSION COMPRESSION
        Writes a rosbag2 bag (MCAP storage, metadata version 8 or 9, chunk compression
        'none' or 'zstd') with rosbags and the Jazzy types, and the values written to
        EXPECTED_JSON, for edge_servo's BagReader to check; under "serialized", per topic, the
        CDR bytes rosbags serialised (hex, in log-time order), for what `edge_servo play`
        delivers to rclpy (tests/bag_cli.rs).
    bag_check.py expect BAG_DIR EXPECTED_JSON
        Reads a bag (edge_servo's recording) with rosbags, deserialises every message with the
        types of the bag's own definitions and serialises it again with rosbags; the stored
        bytes must be those, but for up to 3 zero bytes of padding. Writes EXPECTED_JSON:
        {"topics": {topic: [{"log_time": ns, "size": bytes, "padded_sha256": SHA-256 of the
        bytes zero-padded to a multiple of 4}]}}, in log-time order, for tests/bag_cli.rs to
        compare with what rclpy received (RustDDS pads each payload to 4 bytes).
    bag_check.py typehash MSG_FILE OUT_DIR
        Runs the Jazzy rosidl generator (rosidl_adapter + rosidl_generator_type_description)
        on an edge_servo .msg and prints the RIHS01 hash of its type description JSON.
    bag_check.py summary BAG_DIR
        Decodes every message with mcap-ros2-support and with rosbags and prints, per reader,
        each message's topic, log time and header stamp as JSON.

Exit status 0 when all checks pass; failures are printed one per line.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pathlib
import sys

FAILURES: list[str] = []


def fail(what: str) -> None:
    FAILURES.append(what)
    print('FAIL', what)


def plain(value):
    """A decoded message (rosbags dataclass, mcap-ros2 object) as JSON-like Python data."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    if hasattr(value, 'tolist'):  # numpy array or scalar
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if dataclasses.is_dataclass(value):  # rosbags
        names = [f.name for f in dataclasses.fields(value)]
    else:  # mcap-ros2-support
        names = list(getattr(value, '__slots__', []))
    # Field names are lower case in ROS 2; upper-case names are constants.
    return {n: plain(getattr(value, n)) for n in names if not n.isupper() and not n.startswith('__')}


def same(got, want, path: str) -> bool:
    """Deep comparison; float32 values compare after rounding to float32."""
    if isinstance(want, dict):
        if not isinstance(got, dict):
            fail(f'{path}: got {got!r}, want a message')
            return False
        ok = True
        for key, w in want.items():
            if key not in got:
                fail(f'{path}.{key}: missing')
                ok = False
            elif not same(got[key], w, f'{path}.{key}'):
                ok = False
        extra = set(got) - set(want)
        if extra:
            fail(f'{path}: unexpected fields {sorted(extra)}')
            ok = False
        return ok
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            fail(f'{path}: got {got!r}, want {want!r}')
            return False
        return all(same(g, w, f'{path}[{i}]') for i, (g, w) in enumerate(zip(got, want, strict=True)))
    if isinstance(want, float) or isinstance(got, float):
        if got == want or math.isclose(got, want, rel_tol=1e-7, abs_tol=0.0):
            return True
        fail(f'{path}: got {got!r}, want {want!r}')
        return False
    if got != want:
        fail(f'{path}: got {got!r}, want {want!r}')
        return False
    return True


def read_with_mcap_ros2(mcap_path: pathlib.Path, expected: dict) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with mcap_path.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != 'ros2':
            fail(f'mcap: profile {header.profile!r}')
        summary = reader.get_summary()
        if summary.statistics.message_count != len(expected['messages']):
            fail(f'mcap: statistics count {summary.statistics.message_count}')
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            want = expected['topics'].get(channel.topic)
            if want is None:
                fail(f'mcap: unexpected channel {channel.topic}')
                continue
            if schema.name != want['type'] or schema.encoding != 'ros2msg':
                fail(f'mcap: {channel.topic} schema {schema.name} {schema.encoding}')
            if channel.message_encoding != 'cdr':
                fail(f'mcap: {channel.topic} encoding {channel.message_encoding}')
            if channel.metadata.get('topic_type_hash') != want['hash']:
                fail(f'mcap: {channel.topic} hash {channel.metadata.get("topic_type_hash")}')
            if 'offered_qos_profiles' not in channel.metadata:
                fail(f'mcap: {channel.topic} has no offered_qos_profiles')
        got = list(reader.iter_decoded_messages(log_time_order=True))
    want_messages = expected['messages']
    if len(got) != len(want_messages):
        fail(f'mcap: {len(got)} messages, want {len(want_messages)}')
    for i, ((schema, channel, message, decoded), want) in enumerate(zip(got, want_messages, strict=False)):
        where = f'mcap message {i} ({want["topic"]})'
        if channel.topic != want['topic'] or schema.name != want['type']:
            fail(f'{where}: topic {channel.topic} type {schema.name}')
            continue
        if message.log_time != want['log_time'] or message.publish_time != want['publish_time']:
            fail(f'{where}: times {message.log_time} {message.publish_time}')
        same(plain(decoded), want['value'], where)
    print(f'mcap-ros2-support: {len(got)} messages checked')


def qos_names(qos) -> dict:
    return {
        'history': qos.history.name.lower(),
        'depth': qos.depth,
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'liveliness': qos.liveliness.name.lower(),
        'deadline': [qos.deadline.sec, qos.deadline.nsec],
    }


def _typestore(reader):
    """A rosbags typestore of the message definitions the bag itself carries."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typestore = get_typestore(Stores.EMPTY)
    types = {}
    for conn in reader.connections:
        types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
    typestore.register(types)
    return typestore


def read_with_rosbags(bag_dir: pathlib.Path, expected: dict) -> None:
    from rosbags.rosbag2 import Reader

    with Reader(bag_dir) as reader:
        if reader.message_count != len(expected['messages']):
            fail(f'rosbags: message_count {reader.message_count}')
        if reader.start_time != expected['start']:
            fail(f'rosbags: start_time {reader.start_time}, want {expected["start"]}')
        if reader.end_time != expected['end'] + 1:  # rosbags: one past the last
            fail(f'rosbags: end_time {reader.end_time}, want {expected["end"] + 1}')
        if reader.ros_distro != 'jazzy':
            fail(f'rosbags: ros_distro {reader.ros_distro!r}')
        typestore = _typestore(reader)
        for conn in reader.connections:
            want = expected['topics'].get(conn.topic)
            if want is None:
                fail(f'rosbags: unexpected connection {conn.topic}')
                continue
            if conn.msgtype != want['type'] or conn.msgcount != want['count']:
                fail(f'rosbags: {conn.topic} {conn.msgtype} count {conn.msgcount}')
            if conn.digest != want['hash']:
                fail(f'rosbags: {conn.topic} digest {conn.digest}')
            own = typestore.hash_rihs01(conn.msgtype)
            if own != want['hash']:
                fail(f'rosbags: its own RIHS01 of {conn.msgtype} is {own}, the bag says {want["hash"]}')
            qos = [qos_names(q) for q in conn.ext.offered_qos_profiles]
            if qos != want['qos']:
                fail(f'rosbags: {conn.topic} QoS {qos}, want {want["qos"]}')
        got = [
            (conn, timestamp, typestore.deserialize_cdr(raw, conn.msgtype))
            for conn, timestamp, raw in reader.messages()
        ]
    want_messages = expected['messages']
    if len(got) != len(want_messages):
        fail(f'rosbags: {len(got)} messages, want {len(want_messages)}')
    # rosbags yields messages in log-time order; ties may come in any order.
    got.sort(key=lambda g: (g[1], g[0].topic))
    want_messages = sorted(want_messages, key=lambda w: (w['log_time'], w['topic']))
    for i, ((conn, timestamp, msg), want) in enumerate(zip(got, want_messages, strict=False)):
        where = f'rosbags message {i} ({want["topic"]})'
        if conn.topic != want['topic'] or timestamp != want['log_time']:
            fail(f'{where}: topic {conn.topic} time {timestamp}')
            continue
        same(plain(msg), want['value'], where)
    print(f'rosbags: {len(got)} messages checked')


def read(bag_dir: str, expected_json: str) -> None:
    bag = pathlib.Path(bag_dir)
    expected = json.loads(pathlib.Path(expected_json).read_text())
    mcaps = sorted(bag.glob('*.mcap'))
    if len(mcaps) != 1:
        fail(f'{bag}: {len(mcaps)} .mcap files')
        return
    read_with_mcap_ros2(mcaps[0], expected)
    read_with_rosbags(bag, expected)


def write(bag_dir: str, expected_json: str, version: str, compression: str) -> None:
    import numpy as np
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    JointState = store.types['sensor_msgs/msg/JointState']
    Image = store.types['sensor_msgs/msg/Image']
    String = store.types['std_msgs/msg/String']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    inf = QosTime(9223372036, 854775807)
    qos = Qos(
        QosHistory.UNKNOWN, 0, QosReliability.BEST_EFFORT, QosDurability.TRANSIENT_LOCAL,
        inf, inf, QosLiveliness.AUTOMATIC, inf, False,
    )
    writer = Writer(bag_dir, version=int(version), storage_plugin=StoragePlugin.MCAP)
    if compression == 'zstd':
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    messages = []
    serialized = {'/joint_states': [], '/camera/image_raw': [], '/chatter': []}
    with writer:
        conns = {
            '/joint_states': writer.add_connection(
                '/joint_states', JointState.__msgtype__, typestore=store,
                offered_qos_profiles=[qos]),
            '/camera/image_raw': writer.add_connection(
                '/camera/image_raw', Image.__msgtype__, typestore=store),
            '/chatter': writer.add_connection('/chatter', String.__msgtype__, typestore=store),
        }
        t0 = 1_717_000_000_000_000_000
        for k in range(40):
            t = t0 + k * 12_000_000
            stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
            js = JointState(
                header=Header(stamp=stamp, frame_id=''),
                name=[f'joint_a{i}' for i in range(1, 7)],
                position=np.array([k * 0.01 + i for i in range(6)], dtype=np.float64),
                velocity=np.array([], dtype=np.float64),
                effort=np.array([], dtype=np.float64),
            )
            items = [('/joint_states', js)]
            if k % 4 == 0:
                items.append(('/camera/image_raw', Image(
                    header=Header(stamp=stamp, frame_id='camera_optical_frame'),
                    height=4, width=5, encoding='mono8', is_bigendian=0, step=5,
                    data=np.array([(k + i) % 256 for i in range(20)], dtype=np.uint8),
                )))
            if k % 10 == 0:
                items.append(('/chatter', String(data=f'hello {k}')))
            for topic, msg in items:
                conn = conns[topic]
                data = store.serialize_cdr(msg, conn.msgtype)
                writer.write(conn, t, data)
                messages.append({'topic': topic, 'type': conn.msgtype, 'log_time': t,
                                 'value': plain(msg)})
                serialized[topic].append(bytes(data).hex())
        topics = {
            topic: {'type': conn.msgtype, 'hash': conn.digest,
                    'count': sum(1 for m in messages if m['topic'] == topic),
                    'qos': [qos_names(q) for q in conn.ext.offered_qos_profiles]}
            for topic, conn in conns.items()
        }
    pathlib.Path(expected_json).write_text(
        json.dumps({'messages': messages, 'topics': topics, 'serialized': serialized}))
    print(f'rosbags wrote {len(messages)} messages (version {version}, {compression})')


def expect(bag_dir: str, expected_json: str) -> None:
    """rosbags' own serialisation of every message of a bag, as digests (see the module doc)."""
    from rosbags.rosbag2 import Reader

    out: dict[str, list] = {}
    with Reader(pathlib.Path(bag_dir)) as reader:
        typestore = _typestore(reader)
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
        for conn, log_time, raw in reader.messages():
            data = bytes(typestore.serialize_cdr(typestore.deserialize_cdr(raw, conn.msgtype), conn.msgtype))
            raw = bytes(raw)
            where = f'{conn.topic} message {len(out[conn.topic])} (log time {log_time})'
            if raw[:len(data)] != data or len(raw) - len(data) > 3 or any(raw[len(data):]):
                fail(f'{where}: stored {len(raw)} bytes, rosbags serialises {len(data)} other bytes')
            padded = data + bytes(-len(data) % 4)
            out[conn.topic].append({'log_time': log_time, 'size': len(data),
                                    'padded_sha256': hashlib.sha256(padded).hexdigest()})
    for messages in out.values():
        messages.sort(key=lambda m: m['log_time'])
    pathlib.Path(expected_json).write_text(json.dumps({'topics': out}))
    print('rosbags serialised ' + ', '.join(f'{t}: {len(m)}' for t, m in sorted(out.items())))


def typehash(msg_file: str, out_dir: str) -> None:
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_generator_type_description import generate_type_hash

    msg = pathlib.Path(msg_file).resolve()
    out = pathlib.Path(out_dir)
    share = pathlib.Path(sys.prefix) / 'share'
    idl_dir = out / 'idl'
    convert_msg_to_idl(msg.parent.parent, 'edge_servo', pathlib.Path('msg') / msg.name,
                       idl_dir / 'msg')
    args = {
        'package_name': 'edge_servo',
        'output_dir': str(out / 'json'),
        'idl_tuples': [f'{idl_dir}:msg/{msg.stem}.idl'],
        'include_paths': [f'{p}:{share / p}'
                          for p in ('builtin_interfaces', 'std_msgs', 'geometry_msgs')],
    }
    (out / 'args.json').write_text(json.dumps(args))
    generate_type_hash(str(out / 'args.json'))
    description = json.loads((out / 'json' / 'msg' / f'{msg.stem}.json').read_text())
    print('HASH', description['type_hashes'][0]['hash_string'])


def summary(bag_dir: str) -> None:
    """Decodes every message of a bag with both readers; prints, per reader, each message's
    topic, log time and header stamp (ns, or null) as one JSON object."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    def stamp(msg):
        header = getattr(msg, 'header', None)
        if header is None:
            return None
        return header.stamp.sec * 10**9 + header.stamp.nanosec

    bag = pathlib.Path(bag_dir)
    out = {'mcap_ros2': [], 'rosbags': []}
    for mcap_path in sorted(bag.glob('*.mcap')):
        with mcap_path.open('rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
                out['mcap_ros2'].append([channel.topic, message.log_time, stamp(decoded)])
    with AnyReader([bag]) as reader:
        for connection, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            out['rosbags'].append([connection.topic, log_time, stamp(msg)])
    print(json.dumps(out))


def main(argv: list[str]) -> int:
    commands = {'read': (read, 2), 'write': (write, 4), 'expect': (expect, 2),
                'typehash': (typehash, 2), 'summary': (summary, 1)}
    if len(argv) < 2 or argv[1] not in commands or len(argv) - 2 != commands[argv[1]][1]:
        print(__doc__, file=sys.stderr)
        return 2
    commands[argv[1]][0](*argv[2:])
    if FAILURES:
        print(f'{len(FAILURES)} failures', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
