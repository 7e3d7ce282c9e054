"""Tests of uam_tools.bag: rosbag2-layout MCAP writing, reading, and recovery.

Files are read back by two readers that share no code with the writer: rosbags'
AnyReader and mcap-ros2-support (which decodes with the definition text in the file).
"""

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
try:
    from uam_tools import bag
except ImportError:  # uam_tools not installed in the venv yet (scripts/setup.sh does it)
    sys.path.insert(0, str(ROOT / "src" / "uam_tools"))
    from uam_tools import bag

from mcap.reader import make_reader  # noqa: E402 (after the import of bag that may need a path)
from mcap.stream_reader import breakup_chunk  # noqa: E402
from mcap.records import Chunk  # noqa: E402
from mcap.data_stream import ReadDataStream  # noqa: E402

TS = bag.typestore()
T = TS.types
SHARE = Path(sys.prefix) / "share"  # the ROS wheels install the real .msg/.json files here

TOPICS = {
    "/uam/odom": "nav_msgs/msg/Odometry",
    "/uam/joint_states": "sensor_msgs/msg/JointState",
    "/uam/wrench": "geometry_msgs/msg/WrenchStamped",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/uam/trajectory": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


# --- messages built with the rosbags typestore ----------------------------------------------

def stamp(t_ns):
    return T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)


def header(t_ns, frame):
    return T["std_msgs/msg/Header"](stamp=stamp(t_ns), frame_id=frame)


def vec(x=0.0, y=0.0, z=0.0):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def quat(x=0.0, y=0.0, z=0.0, w=1.0):
    return T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def twist(i):
    return T["geometry_msgs/msg/Twist"](linear=vec(0.1 * i, -0.2, 0.3), angular=vec(z=0.01 * i))


def make(msgtype, i, t_ns):
    """Message number ``i`` of ``msgtype``, with values that depend on ``i``."""
    if msgtype == "nav_msgs/msg/Odometry":
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1.0 + i, y=-2.5 * i, z=0.125),
            orientation=quat(0.0, 0.0, np.sin(0.01 * i), np.cos(0.01 * i)))
        return T[msgtype](
            header=header(t_ns, "map"), child_frame_id="fcu",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose, covariance=np.arange(36, dtype=np.float64) * (i + 1)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=twist(i), covariance=np.eye(6).ravel()))
    if msgtype == "sensor_msgs/msg/JointState":
        return T[msgtype](
            header=header(t_ns, ""), name=["arm_joint_1", "arm_joint_2"],
            position=np.array([0.01 * i, -0.02 * i]), velocity=np.array([0.5, 0.25]),
            effort=np.array([], dtype=np.float64))
    if msgtype == "geometry_msgs/msg/WrenchStamped":
        return T[msgtype](header=header(t_ns, "fcu"), wrench=T["geometry_msgs/msg/Wrench"](
            force=vec(0.0, 0.0, 9.81 + i), torque=vec(0.001 * i, 0.0, -0.5)))
    if msgtype == "rosgraph_msgs/msg/Clock":
        return T[msgtype](clock=stamp(t_ns))
    if msgtype == "trajectory_msgs/msg/MultiDOFJointTrajectory":
        point = T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
            transforms=[T["geometry_msgs/msg/Transform"](
                translation=vec(1.0, 2.0, 3.0 + i), rotation=quat())],
            velocities=[twist(i)], accelerations=[twist(-i)],
            time_from_start=T["builtin_interfaces/msg/Duration"](sec=i, nanosec=500))
        return T[msgtype](header=header(t_ns, "map"), joint_names=["uav"], points=[point])
    if msgtype == "diagnostic_msgs/msg/DiagnosticArray":
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=i % 3, name="uam/controller", message=f"step {i}", hardware_id="sil",
            values=[T["diagnostic_msgs/msg/KeyValue"](key="rate_hz", value="100"),
                    T["diagnostic_msgs/msg/KeyValue"](key="i", value=str(i))])
        return T[msgtype](header=header(t_ns, ""), status=[status])
    raise AssertionError(msgtype)


def assert_same(orig, other, where="msg"):
    """``orig`` (rosbags object) and ``other`` (any reader's object) hold the same values."""
    if hasattr(orig, "__dataclass_fields__"):
        for name in orig.__dataclass_fields__:
            if name == "__msgtype__" or name.isupper():  # constants are fields in rosbags
                continue
            assert_same(getattr(orig, name), getattr(other, name), f"{where}.{name}")
    elif isinstance(orig, np.ndarray):
        assert orig.tolist() == list(other), where
    elif isinstance(orig, list):
        assert len(orig) == len(other), where
        for k, (a, b) in enumerate(zip(orig, other)):
            assert_same(a, b, f"{where}[{k}]")
    elif isinstance(orig, int) and isinstance(other, (bytes, bytearray)):
        assert bytes([orig]) == bytes(other), where
    else:
        assert orig == other, f"{where}: {orig!r} != {other!r}"


def publish_offset(engine):
    """Return how much earlier than its log time write_sample says a message was published.

    How much earlier than its log time write_sample says a message was published (the
    rust engine files a message under one time).
    """
    return 500 if engine == "python" else 0


def write_sample(path, n=20, engine="python", **kwargs):
    """A bag with ``n`` messages on each of TOPICS, 10 ms apart, topics interleaved.

    Returns ``{topic: [(t_ns, msg), ...]}``.
    """
    written = {topic: [] for topic in TOPICS}
    t0 = 1_700_000_000_000_000_000
    with bag.BagWriter(path, metadata={"uam_run": {"scenario": "nominal", "git_rev": "abc123"}},
                       engine=engine, **kwargs) as writer:
        for topic, msgtype in TOPICS.items():
            writer.add_topic(topic, msgtype,
                             qos={"reliability": "best_effort", "depth": 1}
                             if topic == "/clock" else None)
        for i in range(n):
            for k, (topic, msgtype) in enumerate(TOPICS.items()):
                t = t0 + i * 10_000_000 + k * 1000
                msg = make(msgtype, i, t)
                writer.write_msg(topic, msg, t, publish_time_ns=t - publish_offset(engine))
                written[topic].append((t, msg))
        writer.add_attachment("scenario.yaml", b"name: nominal\n", "text/yaml")
        assert writer.counts() == {topic: n for topic in TOPICS}
    return written


@pytest.fixture(params=["python", "rust"])
def engine(request):
    """Both of BagWriter's engines: mcap-python and foxglove-sdk's Rust writer."""
    return request.param


@pytest.fixture
def sample(tmp_path, engine):
    path = tmp_path / "runs" / "sample.mcap"
    return path, write_sample(path, engine=engine)


# --- independent readers --------------------------------------------------------------------

def test_anyreader_reads_every_message(sample):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import MessageDefinitionFormat, QosReliability

    path, written = sample
    with AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(TOPICS)
        for topic, conn in conns.items():
            assert conn.msgtype == TOPICS[topic]
            assert conn.msgdef.format == MessageDefinitionFormat.MSG
            assert conn.msgdef.data == bag.msgdef(TOPICS[topic])
            assert conn.msgcount == len(written[topic])
            # The definition text parses back to a type with the Jazzy type hash.
            assert reader.typestore.hash_rihs01(conn.msgtype) == bag.type_hash(conn.msgtype)
        clock_qos = conns["/clock"].ext.offered_qos_profiles[0]
        assert clock_qos.reliability == QosReliability.BEST_EFFORT and clock_qos.depth == 1
        seen = {topic: 0 for topic in TOPICS}
        last = 0
        for conn, t, raw in reader.messages():
            assert t >= last
            last = t
            t_written, orig = written[conn.topic][seen[conn.topic]]
            assert t == t_written
            assert_same(orig, reader.deserialize(raw, conn.msgtype), conn.topic)
            seen[conn.topic] += 1
    assert seen == {topic: len(msgs) for topic, msgs in written.items()}


def test_mcap_ros2_decodes_with_the_schema_text(sample, engine):
    # mcap_ros2.reader.read_ros2_messages is deprecated in mcap-ros2-support 0.6 in favour of
    # this, which is what it does: mcap's reader with mcap_ros2's decoder.
    from mcap_ros2.decoder import DecoderFactory

    path, written = sample
    seen = {topic: 0 for topic in TOPICS}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            topic = channel.topic
            assert schema.name == TOPICS[topic] and schema.encoding == "ros2msg"
            t, orig = written[topic][seen[topic]]
            assert message.log_time == t and message.publish_time == t - publish_offset(engine)
            assert_same(orig, decoded, topic)
            seen[topic] += 1
    assert seen == {topic: len(msgs) for topic, msgs in written.items()}


def test_own_reader_and_deserialize(sample):
    path, written = sample
    items = list(bag.read_messages(path))
    assert len(items) == sum(len(v) for v in written.values())
    assert [t for _, _, t, _ in items] == sorted(t for _, _, t, _ in items)
    for topic, msgtype, t, raw in items:
        assert msgtype == TOPICS[topic]
        orig = dict(written[topic])[t]
        assert raw == bytes(TS.serialize_cdr(orig, msgtype))
        assert_same(orig, bag.deserialize(msgtype, raw), topic)
    only = list(bag.read_messages(path, topics="/clock"))
    assert [t for _, _, t, _ in only] == [t for t, _ in written["/clock"]]
    with bag.BagReader(path) as reader:
        assert reader.summary_present and reader.topics == TOPICS


# --- what the file holds, compared with what rosbag2 writes ---------------------------------

def test_header_schemas_channels(sample, engine):
    path, written = sample
    with open(path, "rb") as f:
        reader = make_reader(f)
        hdr = reader.get_header()
        assert hdr.profile == "ros2" and hdr.library.startswith(
            "uam_tools.bag" if engine == "python" else "foxglove-sdk")
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(len(v) for v in written.values())
        assert summary.chunk_indexes and all(ci.compression == "zstd"
                                             for ci in summary.chunk_indexes)
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        assert sorted(s.name for s in summary.schemas.values()) == sorted(TOPICS.values())
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == bag.msgdef(schema.name)
        for channel in summary.channels.values():
            msgtype = summary.schemas[channel.schema_id].name
            assert channel.message_encoding == "cdr" and TOPICS[channel.topic] == msgtype
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert channel.metadata["topic_type_hash"] == bag.type_hash(msgtype)
            (qos,) = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert list(qos) == ["history", "depth", "reliability", "durability", "deadline",
                                 "lifespan", "liveliness", "liveliness_lease_duration",
                                 "avoid_ros_namespace_conventions"]
            expect = ("best_effort", 1) if channel.topic == "/clock" else ("reliable", 10)
            assert (qos["reliability"], qos["depth"]) == expect
            assert qos["history"] == "keep_last" and qos["durability"] == "volatile"
            assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metadata["uam_run"] == {"scenario": "nominal", "git_rev": "abc123"}
        assert [a.name for a in reader.iter_attachments()] == ["scenario.yaml"]
        # Every message has a per-topic sequence number starting at 1.
        seqs = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            seqs.setdefault(channel.topic, []).append(message.sequence)
        assert all(s == list(range(1, len(s) + 1)) for s in seqs.values())


def test_rosbag2_metadata_record(sample):
    path, written = sample
    meta = bag.info(path)
    doc = yaml.safe_load(meta["metadata"]["rosbag2"]["serialized_metadata"])
    assert doc == meta["rosbag2"]
    assert list(doc) == ["version", "storage_identifier", "duration", "starting_time",
                         "message_count", "topics_with_message_count", "compression_format",
                         "compression_mode", "relative_file_paths", "files", "custom_data",
                         "ros_distro"]
    times = [t for msgs in written.values() for t, _ in msgs]
    assert doc["version"] == 9 and doc["storage_identifier"] == "mcap"
    assert doc["ros_distro"] == "jazzy"
    assert doc["message_count"] == len(times)
    assert doc["starting_time"] == {"nanoseconds_since_epoch": min(times)}
    assert doc["duration"] == {"nanoseconds": max(times) - min(times)}
    assert doc["compression_format"] == "" and doc["compression_mode"] == ""
    assert doc["relative_file_paths"] == ["sample.mcap"]
    assert doc["files"] == [{"path": "sample.mcap", "starting_time": doc["starting_time"],
                             "duration": doc["duration"], "message_count": len(times)}]
    assert doc["custom_data"] is None
    by_topic = {e["topic_metadata"]["name"]: e for e in doc["topics_with_message_count"]}
    assert set(by_topic) == set(TOPICS)
    for topic, entry in by_topic.items():
        tm = entry["topic_metadata"]
        assert entry["message_count"] == len(written[topic])
        assert tm["type"] == TOPICS[topic] and tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == bag.type_hash(TOPICS[topic])
        # Version 9: a list of profiles, equal to the channel's YAML text.
        assert tm["offered_qos_profiles"] == meta["topics"][topic]["qos"]
    # The same numbers from info()'s summary path.
    assert meta["summary_present"] and meta["message_count"] == len(times)
    assert meta["start_ns"] == min(times) and meta["duration_ns"] == max(times) - min(times)
    assert meta["types"] == sorted(TOPICS.values()) and meta["attachments"] == ["scenario.yaml"]
    assert {t: v["count"] for t, v in meta["topics"].items()} == {
        t: len(v) for t, v in written.items()}


def rosbag2_full_text(msgtype):
    """Rebuild rosbag2_cpp's full definition text of a type from the installed .msg files.

    rosbag2_cpp's LocalMessageDefinitionSource::get_full_text over the installed .msg files
    (re-implemented here, from rosbag2's source, to compare layouts).
    """
    field_re = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
    primitives = set("bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 "
                     "int64 uint64 string".split())
    seen = set()

    def load(name):
        parts = name.split("/")
        return (SHARE / parts[0] / "msg" / f"{parts[-1]}.msg").read_text(), parts[0]

    def append(name):
        text, package = load(name)
        deps = set()
        for m in field_re.finditer(text):
            if m.group(1) not in primitives:
                deps.add(m.group(1) if "/" in m.group(1) else f"{package}/{m.group(1)}")
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + "=" * 80 + "\n" + f"MSG: {dep}\n" + append(dep)
        return text

    return append(msgtype)


@pytest.mark.skipif(not (SHARE / "nav_msgs" / "msg" / "Odometry.msg").exists(),
                    reason="the ROS message wheels' .msg files are not installed")
@pytest.mark.parametrize("msgtype", sorted(TOPICS.values()))
def test_msgdef_matches_rosbag2_layout(msgtype):
    from rosbags.typesys import get_types_from_msg

    ours, theirs = bag.msgdef(msgtype), rosbag2_full_text(msgtype)
    # Same sections, in the same order, separated the same way.
    sections = re.compile(r"^MSG: (\S+)$", re.M)
    assert sections.findall(ours) == sections.findall(theirs)
    assert ours.count("\n\n" + "=" * 80 + "\n") == theirs.count("\n\n" + "=" * 80 + "\n")
    # Same types (theirs has comments and default values, ours not).
    a, b = get_types_from_msg(ours, msgtype), get_types_from_msg(theirs, msgtype)
    assert a.keys() == b.keys()
    for name in a:
        assert a[name][1] == b[name][1], name  # fields
        assert [c[:2] for c in a[name][0]] == [c[:2] for c in b[name][0]], name  # constants
    # And the hash rosidl generated for the installed type.
    pkg, _, typ = msgtype.split("/")
    hashes = json.loads((SHARE / pkg / "msg" / f"{typ}.json").read_text())["type_hashes"]
    assert {h["type_name"]: h["hash_string"] for h in hashes}[msgtype] == bag.type_hash(msgtype)


def test_qos_and_writer_options(tmp_path):
    path = tmp_path / "q.mcap"
    with bag.BagWriter(path, chunk_size=4096, compression="lz4") as w:
        w.add_topic("/a", "std_msgs/msg/String",
                    qos={"durability": "TRANSIENT_LOCAL", "depth": 1, "deadline": 1_500_000_000})
        w.add_topic("/a", "std_msgs/msg/String",
                    qos={"durability": "transient_local", "depth": 1, "deadline": 1_500_000_000})
        w.write_msg("/a", T["std_msgs/msg/String"](data="latched"), 5)
    (qos,) = bag.info(path)["topics"]["/a"]["qos"]
    assert qos["durability"] == "transient_local" and qos["deadline"] == {"sec": 1,
                                                                          "nsec": 500000000}
    with open(path, "rb") as f:
        assert {ci.compression for ci in make_reader(f).get_summary().chunk_indexes} == {"lz4"}
    assert bag.check(path).readable


def test_chunk_fast_path_checks_crcs(tmp_path):
    """A flipped byte inside a chunk is refused by the fast path as by messages().

    A complete file with one flipped byte inside a chunk: the fast path analysis reads
    by (chunk_messages) refuses it, as messages() does.
    """
    path = tmp_path / "crc.mcap"
    with bag.BagWriter(path, compression="none") as w:
        w.add_topic("/a", "std_msgs/msg/String")
        for i in range(50):
            w.write_msg("/a", T["std_msgs/msg/String"](data=f"message {i:04d}"), i + 1)
    with bag.BagReader(path) as r:
        assert len(list(r.chunk_messages("/a"))) == 50
    data = bytearray(path.read_bytes())
    at = data.index(b"message 0025")
    data[at + 8] ^= 0x01
    path.write_bytes(bytes(data))
    with bag.BagReader(path) as r:  # the summary is intact
        with pytest.raises(bag.BagError, match="CRC mismatch"):
            list(r.chunk_messages("/a"))


# --- CDR from rclpy and from rosbags ---------------------------------------------------------

@pytest.fixture
def ros_env(monkeypatch, domain):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))


def to_rclpy(src, cls):
    """Copy a rosbags message into a new rclpy message of class ``cls``."""
    import importlib

    dst = cls()
    for name, typ in cls.get_fields_and_field_types().items():
        value = getattr(src, name)
        inner = re.fullmatch(r"sequence<([\w/]+)>", typ)
        if "/" in typ and inner is None:
            value = to_rclpy(value, type(getattr(dst, name)))
        elif inner is not None and "/" in inner.group(1):
            pkg, msg = inner.group(1).split("/")
            elem = getattr(importlib.import_module(f"{pkg}.msg"), msg)
            value = [to_rclpy(v, elem) for v in value]
        elif typ == "octet":
            value = bytes([value])
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        setattr(dst, name, value)
    return dst


def test_rclpy_serialize_message_is_byte_identical(ros_env):
    """Without CDR alignment padding, serialize_message and rosbags give the same bytes.

    Types and values whose CDR has no alignment padding: rclpy's serialize_message and
    rosbags give the same bytes.  (With padding, serialize_message's padding bytes are
    uninitialized memory; see the next tests.)
    """
    from rclpy.serialization import serialize_message
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock

    # Frame ids "map"/"fcu" (4 bytes with the NUL) keep every field aligned without padding.
    for cls, msgtype in ((Odometry, "nav_msgs/msg/Odometry"),
                         (WrenchStamped, "geometry_msgs/msg/WrenchStamped"),
                         (Clock, "rosgraph_msgs/msg/Clock")):
        for i in (0, 3, 250):
            ours = make(msgtype, i, 1_700_000_123_456_789_000 + i)
            assert serialize_message(to_rclpy(ours, cls)) == bytes(
                TS.serialize_cdr(ours, msgtype)), (msgtype, i)


def test_rclpy_serialize_message_padding_and_size(ros_env):
    """Bytes from rmw_serialize (uninitialized padding, long size) still deserialize.

    rmw_fastrtps' rmw_serialize (behind serialize_message) leaves padding bytes
    uninitialized and reports its size estimate, which can exceed the message: a JointState
    with empty arrays comes out 8 bytes too long, more than rosbags tolerates.
    bag.deserialize reads such bytes anyway.
    """
    from rclpy.serialization import serialize_message, deserialize_message
    from rosbags.serde import SerdeError
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.frame_id = "abc"
    msg.name = ["j"]
    raw = serialize_message(msg)
    canonical = bytes(TS.serialize_cdr(T["sensor_msgs/msg/JointState"](
        header=header(0, "abc"), name=["j"], position=np.array([], dtype=np.float64),
        velocity=np.array([], dtype=np.float64), effort=np.array([], dtype=np.float64)),
        "sensor_msgs/msg/JointState"))
    assert len(raw) > len(canonical) + 3
    with pytest.raises(SerdeError):
        TS.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
    decoded = bag.deserialize("sensor_msgs/msg/JointState", raw)
    assert decoded.name == ["j"] and decoded.header.frame_id == "abc"
    assert bytes(TS.serialize_cdr(decoded, "sensor_msgs/msg/JointState")) == canonical
    # And rclpy reads rosbags' bytes.
    back = deserialize_message(canonical, JointState)
    assert back.name == ["j"] and list(back.effort) == []


RAW_SUBSCRIPTION_PROBE = textwrap.dedent("""
    import sys, time
    import numpy as np
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    sys.path.insert(0, sys.argv[1])
    from uam_tools import bag

    rclpy.init()
    node = Node("bag_raw_probe")
    got = {}
    node.create_subscription(JointState, "/js", lambda b: got.setdefault("js", b), 10, raw=True)
    node.create_subscription(DiagnosticArray, "/diag", lambda b: got.setdefault("diag", b), 10,
                             raw=True)
    pub_js = node.create_publisher(JointState, "/js", 10)
    pub_diag = node.create_publisher(DiagnosticArray, "/diag", 10)
    js = JointState(); js.header.frame_id = "abc"; js.name = ["j"]
    diag = DiagnosticArray(); diag.header.frame_id = "base"
    diag.status = [DiagnosticStatus(level=b"\\x01", name="a", message="mm", hardware_id="h",
                                    values=[KeyValue(key="k", value="v")])]
    deadline = time.monotonic() + 20
    while len(got) < 2 and time.monotonic() < deadline:
        pub_js.publish(js); pub_diag.publish(diag)
        rclpy.spin_once(node, timeout_sec=0.1)
    assert len(got) == 2, "no message came back over DDS"
    ts = bag.typestore()
    for key, typ in (("js", "sensor_msgs/msg/JointState"),
                     ("diag", "diagnostic_msgs/msg/DiagnosticArray")):
        raw = got[key]
        canonical = bytes(ts.serialize_cdr(ts.deserialize_cdr(raw, typ), typ))
        assert raw == canonical, (key, raw.hex(), canonical.hex())
    node.destroy_node()
    rclpy.shutdown()
    print("identical")
""")


def test_raw_subscription_bytes_are_byte_identical(tmp_path, domain):
    """What a raw subscription receives is exactly rosbags' CDR, padding included.

    What a recorder receives (a raw subscription, as ros2 bag record takes it) is exactly
    rosbags' CDR, padding included, even where serialize_message's output is not.
    """
    script = tmp_path / "probe.py"
    script.write_text(RAW_SUBSCRIPTION_PROBE)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(domain))
    result = subprocess.run([sys.executable, str(script), str(ROOT / "src" / "uam_tools")],
                            env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().endswith("identical")


# --- truncated and broken files --------------------------------------------------------------

@pytest.fixture(scope="module")
def long_bag(tmp_path_factory):
    """A bag of many small chunks, plus what each chunk holds (read with mcap's own reader)."""
    path = tmp_path_factory.mktemp("long") / "long.mcap"
    written = write_sample(path, n=300, chunk_size=16 * 1024)
    chunks = []  # (end offset, {topic: count in this chunk})
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            per = {}
            for rec in breakup_chunk(chunk):
                if hasattr(rec, "log_time"):
                    topic = summary.channels[rec.channel_id].topic
                    per[topic] = per.get(topic, 0) + 1
            chunks.append((ci.chunk_start_offset + ci.chunk_length, per))
        data_end = max(ci.chunk_start_offset + ci.chunk_length + ci.message_index_length
                       for ci in summary.chunk_indexes)
        footer_at = path.stat().st_size - 8 - 29
    assert len(chunks) >= 8
    return path, written, chunks, footer_at, data_end


def expected_counts(chunks, cut):
    out = {topic: 0 for topic in TOPICS}
    for end, per in chunks:
        if end <= cut:
            for topic, n in per.items():
                out[topic] += n
    return out


def recovered(report):
    """Per-topic counts of a report, 0 for topics whose channel was not recovered."""
    assert set(report.messages) <= set(TOPICS)
    return {topic: report.messages.get(topic, 0) for topic in TOPICS}


def cut_copy(src, dst, size):
    with open(src, "rb") as f:
        dst.write_bytes(f.read(size))
    return dst


def test_check_complete_file(long_bag):
    path, written, chunks, _, _ = long_bag
    report = bag.check(path)
    assert report.readable and report.summary_present and report.rosbag2_metadata_present
    assert report.error == "" and report.good_bytes == report.size_bytes
    assert report.messages == {t: len(v) for t, v in written.items()}
    assert report.chunk_count == len(chunks)
    assert report.last_log_time_ns == max(t for v in written.values() for t, _ in v)
    assert report.metadata["uam_run"]["git_rev"] == "abc123"
    assert report.attachments == ["scenario.yaml"]
    assert report.to_dict()["messages"] == report.messages


def test_truncated_at_many_offsets(long_bag, tmp_path):
    path, written, chunks, footer_at, data_end = long_bag
    size = path.stat().st_size
    cuts = {size // 2, size - 1, footer_at, footer_at + 3, data_end, data_end + 5,
            chunks[-1][0] - 100, chunks[-1][0], chunks[0][0] - 1, chunks[0][0], 400}
    cuts |= set(range(1, 120)) | set(range(120, size, max(1, size // 61)))
    header_end = None
    for cut in sorted(cuts):
        copy = cut_copy(path, tmp_path / f"cut_{cut}.mcap", cut)
        try:
            report = bag.check(copy)
        except bag.BagError as exc:  # only a cut inside the magic/header may end up here
            assert str(copy) in str(exc) and "\n" not in str(exc)
            assert header_end is None, f"BagError at {cut} after a readable cut: {exc}"
            continue
        header_end = header_end or cut
        assert not report.readable and report.error and "\n" not in report.error
        expect = expected_counts(chunks, cut)
        if cut < footer_at:  # inside the data section or the summary
            assert recovered(report) == expect, cut
        assert report.good_bytes <= cut
        # The recovering reader returns exactly that prefix of every topic.
        got = {topic: [] for topic in TOPICS}
        for topic, msgtype, t, raw in bag.read_messages(copy, recover=True):
            got[topic].append((t, raw))
        for topic, msgs in got.items():
            assert len(msgs) == recovered(report)[topic]
            prefix = written[topic][:len(msgs)]
            assert [t for t, _ in msgs] == [t for t, _ in prefix]
            assert [r for _, r in msgs] == [bytes(TS.serialize_cdr(m, TOPICS[topic]))
                                            for _, m in prefix]
        if report.message_count:
            assert report.last_log_time_ns == max(t for msgs in got.values() for t, _ in msgs)
        # Without recover=True an incomplete file is an error, never a partial answer.
        with pytest.raises(bag.BagError):
            list(bag.read_messages(copy))
        # info() still describes it.
        meta = bag.info(copy)
        assert not meta["summary_present"] and meta["message_count"] == report.message_count
        copy.unlink()
    assert header_end is not None and header_end < 100


def test_footer_removed_keeps_everything(long_bag, tmp_path):
    path, written, chunks, footer_at, data_end = long_bag
    for cut, name in ((footer_at, "no_footer"), (data_end, "no_summary")):
        copy = cut_copy(path, tmp_path / f"{name}.mcap", cut)
        report = bag.check(copy)
        assert report.messages == {t: len(v) for t, v in written.items()}, name
        assert not report.summary_present and "footer" in report.error
        assert report.rosbag2_metadata_present
        assert report.metadata["uam_run"]["scenario"] == "nominal"
        assert len(list(bag.read_messages(copy, recover=True))) == report.message_count


def test_damaged_files(long_bag, tmp_path):
    path, written, chunks, _, _ = long_bag
    data = bytearray(path.read_bytes())
    # A flipped byte inside the third chunk: its CRC fails; it is skipped, and every other
    # chunk, those after it too, survives.
    flipped = tmp_path / "flipped.mcap"
    mid = (chunks[1][0] + chunks[2][0]) // 2
    data_flipped = bytearray(data)
    data_flipped[mid] ^= 0xFF
    flipped.write_bytes(data_flipped)
    report = bag.check(flipped)
    assert not report.readable and "corrupt" in report.error and "skipped" in report.error
    assert len(chunks) > 4
    assert recovered(report) == {t: len(v) - chunks[2][1].get(t, 0) for t, v in written.items()}
    with pytest.raises(bag.BagError, match="flipped.mcap"):
        list(bag.read_messages(flipped))
    assert len(list(bag.read_messages(flipped, recover=True))) == report.message_count
    # A crash that left the tail zero-filled (size updated, data never written).
    zeros = tmp_path / "zeros.mcap"
    zeros.write_bytes(bytes(data[: chunks[3][0]]) + bytes(5000))
    report = bag.check(zeros)
    assert "zero-filled" in report.error
    assert recovered(report) == expected_counts(chunks, chunks[3][0])
    # Garbage after the closing magic.
    trailing = tmp_path / "trailing.mcap"
    trailing.write_bytes(bytes(data) + b"xyz")
    report = bag.check(trailing)
    assert not report.readable and report.messages == {t: len(v) for t, v in written.items()}


@pytest.mark.parametrize("content,what", [
    (b"", "empty"),
    (b"hello, this is a text file\n", "not an MCAP"),
    (b"\x89PNG\r\n\x1a\n" + bytes(100), "not an MCAP"),
    (b"\x89MCA", "magic"),
    (b"\x89MCAP0\r\n", "header"),
    (b"\x89MCAP0\r\n\x01\xff\x00\x00\x00\x00\x00\x00\x00ros2", "header"),
])
def test_not_a_bag(tmp_path, content, what):
    path = tmp_path / "foreign.mcap"
    path.write_bytes(content)
    for call in (bag.check, bag.info, lambda p: list(bag.read_messages(p)),
                 lambda p: list(bag.read_messages(p, recover=True)), bag.BagReader):
        with pytest.raises(bag.BagError) as err:
            call(path)
        message = str(err.value)
        assert str(path) in message and what in message and "\n" not in message


def test_missing_path_and_directory(tmp_path):
    missing = tmp_path / "nope" / "run.mcap"
    for call in (bag.check, bag.info, lambda p: list(bag.read_messages(p)), bag.BagReader):
        with pytest.raises(bag.BagError, match="no such file") as err:
            call(missing)
        assert str(missing) in str(err.value)
    with pytest.raises(bag.BagError, match="directory"):
        bag.check(tmp_path)


# --- writer behaviour ------------------------------------------------------------------------

def test_writer_refuses_overwrite_and_creates_dirs(tmp_path):
    path = tmp_path / "a" / "b" / "run.mcap"
    with bag.BagWriter(path) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    assert path.exists() and bag.check(path).readable
    with pytest.raises(bag.BagError, match="overwrite"):
        bag.BagWriter(path)
    with bag.BagWriter(path, overwrite=True) as w:
        w.add_topic("/c2", "rosgraph_msgs/msg/Clock")
    assert bag.info(path)["topics"].keys() == {"/c2"}


def test_writer_errors(tmp_path, engine):
    w = bag.BagWriter(tmp_path / "e.mcap", engine=engine)
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    clock = make("rosgraph_msgs/msg/Clock", 0, 5)
    clock_cdr = bytes(TS.serialize_cdr(clock, "rosgraph_msgs/msg/Clock"))
    bad = [  # (call, what the one-line reason must say)
        (lambda: bag.BagWriter(tmp_path / "e.mcap", engine="c++"),
         "engine 'c++' is not 'python' or 'rust'"),
        (lambda: w.write("/clock", clock_cdr, 1, publish_time_ns=True),
         "/clock: publish_time_ns must be an int of nanoseconds in [0, 2**64), not True"),
        (lambda: w.add_topic("relative", "rosgraph_msgs/msg/Clock"),
         "'relative' must be an absolute name"),
        (lambda: w.add_topic("/x", "no_such_msgs/msg/Thing"),
         "'no_such_msgs/msg/Thing' is not in the rosbags Jazzy typestore"),
        (lambda: w.add_topic("/x", "Odometry"), "'Odometry' is not of the form 'pkg/msg/Type'"),
        (lambda: w.add_topic("/clock", "std_msgs/msg/String"),
         "/clock was already added as rosgraph_msgs/msg/Clock"),
        (lambda: w.add_topic("/clock", "rosgraph_msgs/msg/Clock", qos={"depth": 3}),
         "/clock was already added with another QoS"),
        (lambda: w.add_topic("/y", "std_msgs/msg/String", qos={"reliability": "sometimes"}),
         "QoS reliability 'sometimes' is not one of"),
        (lambda: w.add_topic("/y", "std_msgs/msg/String", qos={"colour": "red"}),
         "unknown QoS key(s) ['colour']"),
        (lambda: w.write("/unknown", b"\x00\x01\x00\x00", 1),
         "'/unknown' was not added (call add_topic first)"),
        (lambda: w.write("/clock", b"not cdr", 1), "/clock: data is not CDR"),
        (lambda: w.write("/clock", 12, 1), "/clock: data must be bytes, not int"),
        (lambda: w.write("/clock", bytes(TS.serialize_cdr(clock, "rosgraph_msgs/msg/Clock")), -1),
         "log_time_ns must be an int of nanoseconds in [0, 2**64), not -1"),
        (lambda: w.write_msg("/clock", T["std_msgs/msg/String"](data="x"), 1),
         "/clock is rosgraph_msgs/msg/Clock, the message is std_msgs/msg/String"),
        (lambda: w.add_metadata("rosbag2", {"a": "b"}), "metadata name 'rosbag2' is reserved"),
        (lambda: w.add_metadata("run", {"n": 3}), "metadata 'run': keys and values must be str"),
    ]
    if engine == "rust":  # one time per message
        bad.append((lambda: w.write("/clock", clock_cdr, 7, publish_time_ns=6),
                    "/clock: publish_time_ns 6 != log_time_ns 7: engine 'rust' files a "
                    "message under one time"))
    for call, reason in bad:
        with pytest.raises(bag.BagError) as err:
            call()
        msg = str(err.value)
        assert "\n" not in msg
        assert msg.startswith(f"{tmp_path / 'e.mcap'}: "), msg  # names the file
        assert reason in msg, (reason, msg)
    w.write_msg("/clock", clock, 5)
    w.close()
    w.close()  # idempotent
    with pytest.raises(bag.BagError, match="closed"):
        w.write_msg("/clock", clock, 6)
    assert bag.check(tmp_path / "e.mcap").messages == {"/clock": 1}
    with pytest.raises(bag.BagError):
        bag.deserialize("rosgraph_msgs/msg/Clock", b"\x00\x01\x00\x00\x01")
    with pytest.raises(bag.BagError):
        bag.msgdef("nope/msg/Nope")


def test_context_manager_closes_on_exception(tmp_path):
    path = tmp_path / "x.mcap"
    with pytest.raises(RuntimeError):
        with bag.BagWriter(path) as w:
            w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
            w.write_msg("/clock", make("rosgraph_msgs/msg/Clock", 0, 7), 7)
            raise RuntimeError("boom")
    assert bag.check(path).readable and bag.info(path)["message_count"] == 1


def test_flush_makes_messages_survive_a_kill(tmp_path, engine):
    """What a writer killed with SIGKILL flushed survives; check() and recover=True find it.

    A writer process killed with SIGKILL: what was flushed (and every finished chunk)
    survives; check() and recover=True find it.
    """
    path = tmp_path / "killed.mcap"
    script = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(ROOT / "src" / "uam_tools")!r})
        from uam_tools import bag
        ts = bag.typestore()
        w = bag.BagWriter({str(path)!r}, metadata={{"uam_run": {{"scenario": "k"}}}},
                          engine={engine!r})
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        Clock, Time = ts.types["rosgraph_msgs/msg/Clock"], ts.types["builtin_interfaces/msg/Time"]
        for i in range(1000):
            w.write_msg("/clock", Clock(clock=Time(sec=i, nanosec=0)), i * 10**9)
        w.flush()
        for i in range(1000, 1010):  # in the open chunk: lost
            w.write_msg("/clock", Clock(clock=Time(sec=i, nanosec=0)), i * 10**9)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert result.returncode == -9, result.stderr
    report = bag.check(path)
    assert report.messages == {"/clock": 1000} and not report.summary_present
    assert report.last_log_time_ns == 999 * 10**9
    assert report.metadata == {"uam_run": {"scenario": "k"}}
    times = [t for _, _, t, _ in bag.read_messages(path, recover=True)]
    assert times == [i * 10**9 for i in range(1000)]
