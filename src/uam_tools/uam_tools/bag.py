"""Write and read MCAP files in the rosbag2 layout, without ROS.

The files this module writes are what ``ros2 bag record -s mcap`` (rosbag2_storage_mcap,
ROS 2 Jazzy) writes, so ``ros2 bag info FILE.mcap`` and ``ros2 bag play FILE.mcap`` accept
them, and so do Foxglove, ``mcap``, rosbags and mcap-ros2-support.  Pure Python: mcap for
the container, rosbags for message definitions and CDR; rclpy is never imported.

What a file holds, as rosbag2_storage_mcap does it:

* Header: profile ``ros2``.
* One Schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, the definition
  text of the type and all its dependencies in rosbag2's layout (:func:`msgdef`).
* One Channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles`` (YAML
  text, metadata version 9 style) and ``topic_type_hash`` (``RIHS01_...``).
* Messages with log time (receive time) and publish time in nanoseconds, in zstd-compressed
  chunks, each followed by its message indexes.
* At close: a Metadata record ``rosbag2`` whose ``serialized_metadata`` is rosbag2's
  BagMetadata YAML (version 9), then the summary: schemas, channels, statistics, chunk,
  metadata and attachment indexes, summary offsets, footer.

A file cut short (the writer killed with SIGKILL, a full disk) has no summary: :func:`check`
and ``read_messages(..., recover=True)`` read it record by record and keep every message up
to the first damaged record.  Only whole chunks are kept, which is why the default chunk is
small (256 KiB of uncompressed messages): a kill loses at most the chunk being filled.

Public API::

    BagWriter(path, *, chunk_size=DEFAULT_CHUNK_SIZE, compression="zstd",
              metadata=None, overwrite=False)
        .add_topic(topic, msgtype, qos=None)
        .write(topic, cdr_bytes, log_time_ns, publish_time_ns=None)
        .write_msg(topic, msg, log_time_ns, publish_time_ns=None)
        .add_metadata(name, {str: str}) / .add_attachment(name, data, media_type=...)
        .counts() -> {topic: n} / .flush() / .close()      (also a context manager)
    BagReader(path, *, recover=False)
        .topics -> {topic: msgtype} / .summary_present
        .messages(topics=None) -> iter of (topic, msgtype, log_time_ns, cdr_bytes)
        .chunk_messages(topics=None)   the same in file order, fast (complete files)
    read_messages(path, topics=None, *, recover=False)   same tuples, log-time order
    deserialize(msgtype, cdr_bytes) -> rosbags message object
    info(path) -> dict          check(path) -> CheckReport
    typestore() -> rosbags Jazzy typestore    msgdef(msgtype) -> str    type_hash(msgtype) -> str
    BagError                    the only exception the public functions raise

Every public function raises :class:`BagError` (one line naming the file and what is wrong)
instead of letting an mcap, zstd or rosbags exception escape.
"""

from __future__ import annotations

import functools
import io
import os
import re
import struct
import threading
import time
import zlib
from dataclasses import asdict, dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Dict, Iterable, Iterator, List, Mapping, Optional, Tuple, Union

import yaml
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.data_stream import ReadDataStream
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as _McapWriter

__all__ = [
    "BagError",
    "BagReader",
    "BagWriter",
    "CheckReport",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_QOS",
    "check",
    "deserialize",
    "info",
    "msgdef",
    "read_messages",
    "type_hash",
    "typestore",
]

PathLike = Union[str, "os.PathLike[str]"]

#: Uncompressed bytes of messages per chunk.  rosbag2 uses mcap's 768 KiB default; smaller
#: chunks compress a little worse but a writer killed mid-chunk loses less.
DEFAULT_CHUNK_SIZE = 256 * 1024

ROS_DISTRO = "jazzy"
#: rosbag2 BagMetadata version written by Jazzy (QoS policies as names, QoS as YAML lists).
METADATA_VERSION = 9

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc

try:
    _MCAP_VERSION = version("mcap")
except PackageNotFoundError:  # pragma: no cover - mcap always has metadata when installed
    _MCAP_VERSION = "unknown"
#: Header "library" field: free-form, only for debugging who wrote a file.
LIBRARY = f"uam_tools.bag (mcap-python {_MCAP_VERSION})"


class BagError(Exception):
    """A bag could not be written or read. The message is one line naming the file."""

    def __init__(self, message: str):
        # One line, always: these messages end up in CLI output and run reports.
        super().__init__(" ".join(str(message).split()))


def _err(path: Any, what: str) -> BagError:
    return BagError(f"{path}: {what}")


def _exc_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# --------------------------------------------------------------------------------------------
# Types: typestore, definitions, hashes, CDR
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def typestore():
    """The rosbags typestore of ROS 2 Jazzy's standard messages (cached, shared).

    Project-specific types can be added with ``typestore().register(...)``
    (``rosbags.typesys.get_types_from_msg``) before they are written.
    """
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _known_type(msgtype: str) -> None:
    if not isinstance(msgtype, str) or msgtype.count("/") != 2:
        raise BagError(f"message type {msgtype!r} is not of the form 'pkg/msg/Type'")
    if msgtype not in typestore().fielddefs:
        raise BagError(
            f"message type {msgtype!r} is not in the rosbags Jazzy typestore "
            "(register it with typestore().register(...))"
        )


# rosbag2 (rosbag2_cpp LocalMessageDefinitionSource) finds a .msg file's dependencies with
# this regex over its text, keeps them in a std::set (sorted, unique) and appends each one the
# first time it is seen, depth first.  The same rules over rosbags' text give the same order.
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string"
    .split()
)
_DELIMITER = "=" * 80 + "\n"


def _dependencies(text: str, package: str) -> List[str]:
    deps = set()
    for match in _MSG_FIELD_TYPE_RE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        deps.add(name if "/" in name else f"{package}/{name}")
    return sorted(deps)


def _full_name(name: str) -> str:
    """'geometry_msgs/Pose' (as written in .msg text) -> 'geometry_msgs/msg/Pose'."""
    return name if name.count("/") == 2 else name.replace("/", "/msg/", 1)


@functools.lru_cache(maxsize=None)
def msgdef(msgtype: str) -> str:
    """Full ``ros2msg`` definition text of ``msgtype`` as rosbag2 stores it in a Schema.

    The type's own definition, then for every dependency (sorted, depth first, each once) a
    blank line, a line of 80 ``=``, ``MSG: pkg/Type`` and its definition.  rosbag2 copies the
    installed .msg files verbatim (comments, default values); rosbags keeps only the fields and
    constants, so the text is shorter but parses to the same types and the same type hash.
    """
    _known_type(msgtype)
    ts = typestore()
    seen = set()

    def own_text(fullname: str) -> str:
        # gendefhash gives one type's text, with fully qualified 'pkg/Type' field types.
        text, _ = ts.gendefhash(fullname, {}, ros_version=2)
        return text

    def append(fullname: str, depth: int) -> str:
        if depth <= 0:  # rosbag2's guard against definitions that refer to themselves
            raise BagError(f"message type {msgtype!r}: definition nests too deep")
        text = own_text(fullname)
        parts = [text]
        for dep in _dependencies(text, fullname.split("/", 1)[0]):
            if dep in seen:
                continue
            seen.add(dep)
            parts.append("\n" + _DELIMITER + f"MSG: {dep}\n")
            parts.append(append(_full_name(dep), depth - 1))
        return "".join(parts)

    return append(msgtype, 50)


@functools.lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """REP-2011 type description hash (``RIHS01_<sha256>``), as the rmw layer reports it."""
    _known_type(msgtype)
    return typestore().hash_rihs01(msgtype)


def deserialize(msgtype: str, cdr_bytes: Union[bytes, bytearray, memoryview]) -> Any:
    """Decode CDR bytes into a rosbags message object of type ``msgtype``.

    Trailing bytes after the message are ignored, as DDS deserializers do: the bytes from
    ``rclpy.serialization.serialize_message`` (rmw_fastrtps' ``rmw_serialize``) carry the
    serializer's size *estimate*, which can exceed the message by several bytes (e.g. a
    JointState whose last arrays are empty), and rosbags alone rejects more than 3.
    """
    from rosbags.serde import SerdeError

    _known_type(msgtype)
    if not isinstance(cdr_bytes, (bytes, bytearray, memoryview)):
        raise BagError(f"cannot decode {msgtype}: expected bytes, not {type(cdr_bytes).__name__}")
    ts = typestore()
    try:
        return ts.deserialize_cdr(cdr_bytes, msgtype)
    except SerdeError as exc:
        if "size mismatch" not in str(exc):
            raise BagError(f"cannot decode {msgtype}: {_exc_text(exc)}") from None
    except Exception as exc:  # struct.error etc. from rosbags' generated code
        raise BagError(f"cannot decode {msgtype}: {_exc_text(exc)}") from None
    # The message itself decoded; only unread bytes remained.  Decode again, ignoring them
    # (rosbags' own entry points have no such option).
    data = memoryview(cdr_bytes)
    entry = ts.get_msgdef(msgtype)
    func = entry.deserialize_cdr_le if data[1] else entry.deserialize_cdr_be
    try:
        message, _ = func(data[4:], 0, entry.cls, ts)
    except Exception as exc:
        raise BagError(f"cannot decode {msgtype}: {_exc_text(exc)}") from None
    return message


# --------------------------------------------------------------------------------------------
# QoS and rosbag2 metadata, in the YAML rosbag2 writes
# --------------------------------------------------------------------------------------------

# rmw_time_t of RMW_DURATION_INFINITE.  `ros2 bag record` stores the QoS that the publishers
# offer as DDS reports it, and DDS reports an unset deadline/lifespan/lease as infinite; a
# default-QoS publisher's recording therefore carries exactly these numbers.
_INFINITE = {"sec": 9223372036, "nsec": 854775807}

_POLICY_VALUES = {
    # The names rmw_qos_*_policy_from_str() accepts; metadata version 9 stores these names
    # (versions <= 8 stored the enum integers).
    "history": ("keep_last", "keep_all", "system_default"),
    "reliability": ("reliable", "best_effort", "system_default", "best_available"),
    "durability": ("volatile", "transient_local", "system_default", "best_available"),
    "liveliness": ("automatic", "manual_by_topic", "system_default", "best_available"),
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")

#: QoS of a topic added without one: rclcpp/rclpy's default publisher profile (reliable,
#: volatile, keep last 10).  Keys of ``qos`` dicts; durations are ns ints or None (infinite).
DEFAULT_QOS: Dict[str, Any] = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": None,
    "lifespan": None,
    "liveliness": "automatic",
    "liveliness_lease_duration": None,
    "avoid_ros_namespace_conventions": False,
}


def _qos_profile(qos: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """A QoS dict (any subset of DEFAULT_QOS's keys) -> rosbag2's v9 profile mapping."""
    merged = dict(DEFAULT_QOS)
    if qos is not None:
        if not isinstance(qos, Mapping):
            raise BagError(f"qos must be a dict or None, not {type(qos).__name__}")
        unknown = set(qos) - set(DEFAULT_QOS)
        if unknown:
            raise BagError(f"unknown QoS key(s) {sorted(unknown)}; known: {list(DEFAULT_QOS)}")
        merged.update(qos)
    for key, allowed in _POLICY_VALUES.items():
        value = merged[key]
        if isinstance(value, str):
            value = value.lower()
        if value not in allowed:
            raise BagError(f"QoS {key} {merged[key]!r} is not one of {list(allowed)}")
        merged[key] = value
    depth = merged["depth"]
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise BagError(f"QoS depth must be an int >= 0, not {depth!r}")
    if not isinstance(merged["avoid_ros_namespace_conventions"], bool):
        raise BagError("QoS avoid_ros_namespace_conventions must be a bool")
    durations = {}
    for key in _DURATIONS:
        value = merged[key]
        if value is None:
            durations[key] = dict(_INFINITE)
        elif isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            durations[key] = {"sec": value // 1_000_000_000, "nsec": value % 1_000_000_000}
        else:
            raise BagError(f"QoS {key} must be nanoseconds (int >= 0) or None, not {value!r}")
    # Key order as rosbag2's YAML::convert<Rosbag2QoS>::encode writes it.
    return {
        "history": merged["history"],
        "depth": depth,
        "reliability": merged["reliability"],
        "durability": merged["durability"],
        "deadline": durations["deadline"],
        "lifespan": durations["lifespan"],
        "liveliness": merged["liveliness"],
        "liveliness_lease_duration": durations["liveliness_lease_duration"],
        "avoid_ros_namespace_conventions": merged["avoid_ros_namespace_conventions"],
    }


class _Rosbag2Dumper(yaml.SafeDumper):
    """PyYAML dumper that writes block YAML shaped like yaml-cpp's ``YAML::Dump``.

    Only cosmetic: sequences inside mappings are indented and null is ``~``, as in the
    metadata rosbag2 writes; yaml-cpp would read PyYAML's defaults just as well.
    """

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


_Rosbag2Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar("tag:yaml.org,2002:null", "~")
)


def _dump_yaml(data: Any) -> str:
    text = yaml.dump(data, Dumper=_Rosbag2Dumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True, width=1 << 30)
    # YAML::Dump ends without a newline.
    return text.rstrip("\n")


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


class _UnbufferedSink:
    """Hands every write straight to the OS.

    mcap's Writer wraps raw files in a BufferedWriter; then up to 8 KiB of a finished chunk
    could still sit in this process when it is killed.  The Writer itself collects messages in
    memory and writes each finished chunk (plus its indexes) in one call, so unbuffered writes
    cost a few system calls per chunk and a SIGKILL loses only the chunk being filled.
    """

    def __init__(self, raw: io.FileIO):
        self._raw = raw

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            done += self._raw.write(view[done:])
        return done

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        pass


_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
    None: CompressionType.NONE,
}

_U64 = 1 << 64


def _check_time(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < _U64:
        raise BagError(f"{name} must be an int of nanoseconds in [0, 2**64), not {value!r}")
    return value


def _check_str_dict(what: str, data: Any) -> Dict[str, str]:
    if not isinstance(data, Mapping):
        raise BagError(f"{what} must be a dict of str to str, not {type(data).__name__}")
    for key, value in data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise BagError(f"{what}: keys and values must be str ({key!r}: {value!r})")
    return dict(data)


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    qos: Dict[str, Any]
    count: int = 0


class BagWriter:
    """Write one MCAP file in the rosbag2 layout.

    ``path``: the file to create, conventionally ``*.mcap``; parent directories are created.
    An existing file is an error unless ``overwrite=True``.  ``chunk_size``: uncompressed bytes
    per chunk.  ``compression``: ``"zstd"`` (default, as rosbag2's ``zstd_*`` presets),
    ``"lz4"`` or ``"none"``.  ``metadata``: ``{name: {str: str}}``, each written at once as an
    MCAP Metadata record (e.g. ``{"uam_run": {"scenario": ..., "git_rev": ...}}``), so it is
    in the file even if the writer never closes.

    Thread-safe; use as a context manager or call :meth:`close` (idempotent).  Closing writes
    the rosbag2 metadata record and the summary; a file that was never closed has neither
    (see :func:`check`).
    """

    def __init__(
        self,
        path: PathLike,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: Optional[str] = "zstd",
        metadata: Optional[Mapping[str, Mapping[str, str]]] = None,
        overwrite: bool = False,
    ):
        self.path = Path(path)
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise _err(self.path, f"chunk_size must be a positive int, not {chunk_size!r}")
        key = compression.lower() if isinstance(compression, str) else compression
        if key not in _COMPRESSION:
            raise _err(self.path, f"compression {compression!r} is not 'zstd', 'lz4' or 'none'")
        if metadata is not None and not isinstance(metadata, Mapping):
            raise _err(self.path, "metadata must be a dict {name: {str: str}}")
        extra = {}
        for name, data in (metadata or {}).items():
            extra[name] = self._metadata_args(name, data)

        self._lock = threading.RLock()
        self._topics: Dict[str, _Topic] = {}
        self._schemas: Dict[str, int] = {}
        self._start: Optional[int] = None
        self._end: Optional[int] = None
        self._closed = False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb" if overwrite else "xb", buffering=0)
        except FileExistsError:
            what = "a folder" if self.path.is_dir() else "file exists"
            raise _err(self.path, f"{what}; refusing to overwrite it") from None
        except OSError as exc:
            raise _err(self.path, f"cannot create: {_exc_text(exc)}") from None
        try:
            self._writer = _McapWriter(
                _UnbufferedSink(self._file),
                chunk_size=chunk_size,
                compression=_COMPRESSION[key],
                # Everything rosbag2's defaults write: message indexes (ros2 bag play reads in
                # log-time order only when they exist), chunk/metadata/attachment indexes,
                # statistics (ros2 bag info's counts), repeated schemas/channels, summary
                # offsets and CRCs.
                index_types=IndexType.ALL,
                repeat_channels=True,
                repeat_schemas=True,
                use_chunking=True,
                use_statistics=True,
                use_summary_offsets=True,
                enable_crcs=True,
            )
            self._writer.start(profile="ros2", library=LIBRARY)
            for name, data in extra.items():
                self._writer.add_metadata(name, data)
        except Exception as exc:
            self._file.close()
            raise _err(self.path, f"cannot start writing: {_exc_text(exc)}") from None

    # -- context manager ----------------------------------------------------------------------

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Close even after an exception: what was written stays a complete, indexed file.
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise _err(self.path, "bag is closed")

    def _metadata_args(self, name: Any, data: Any) -> Dict[str, str]:
        if not isinstance(name, str) or not name:
            raise _err(self.path, f"metadata name must be a non-empty str, not {name!r}")
        if name == "rosbag2":
            raise _err(self.path, "metadata name 'rosbag2' is reserved (written at close)")
        try:
            return _check_str_dict(f"metadata {name!r}", data)
        except BagError as exc:
            raise _err(self.path, str(exc)) from None

    # -- topics and messages ------------------------------------------------------------------

    def add_topic(self, topic: str, msgtype: str,
                  qos: Optional[Mapping[str, Any]] = None) -> None:
        """Declare ``topic`` (absolute, e.g. ``/uam/odom``) of type ``msgtype``
        (``pkg/msg/Type``) with the publisher's QoS (``None``: :data:`DEFAULT_QOS`).

        Adding the same topic again with the same type and QoS does nothing.
        """
        with self._lock:
            self._check_open()
            if not isinstance(topic, str) or not topic.startswith("/") or topic == "/":
                # ros2 bag play publishes on the recorded name; a relative name would be
                # resolved against the player's namespace.
                raise _err(self.path, f"topic {topic!r} must be an absolute name like '/x'")
            try:
                _known_type(msgtype)
                profile = _qos_profile(qos)
                text = msgdef(msgtype)
                digest = type_hash(msgtype)
            except BagError as exc:
                raise _err(self.path, f"topic {topic}: {exc}") from None
            old = self._topics.get(topic)
            if old is not None:
                if old.msgtype != msgtype:
                    raise _err(self.path, f"topic {topic} was already added as {old.msgtype}")
                if old.qos != profile:
                    raise _err(self.path, f"topic {topic} was already added with another QoS")
                return
            try:
                schema_id = self._schemas.get(msgtype)
                if schema_id is None:
                    schema_id = self._writer.register_schema(
                        name=msgtype, encoding="ros2msg", data=text.encode("utf-8"))
                    self._schemas[msgtype] = schema_id
                channel_id = self._writer.register_channel(
                    topic=topic,
                    message_encoding="cdr",
                    schema_id=schema_id,
                    metadata={
                        # rosbag2 stores the vector of offered profiles as YAML text here, in
                        # the style of the bag's metadata version (9: policy names).
                        "offered_qos_profiles": _dump_yaml([profile]),
                        "topic_type_hash": digest,
                    },
                )
            except Exception as exc:
                raise _err(self.path, f"cannot add topic {topic}: {_exc_text(exc)}") from None
            self._topics[topic] = _Topic(topic, msgtype, channel_id, profile)

    def write(self, topic: str, cdr_bytes: Union[bytes, bytearray, memoryview],
              log_time_ns: int, publish_time_ns: Optional[int] = None) -> None:
        """Append one serialized message.  ``log_time_ns``: when it was received (rosbag2's
        recv_timestamp, the time ``ros2 bag play`` replays by); ``publish_time_ns``: when it was
        sent (default: the log time)."""
        with self._lock:
            self._check_open()
            entry = self._topics.get(topic)
            if entry is None:
                raise _err(self.path, f"topic {topic!r} was not added (call add_topic first)")
            if not isinstance(cdr_bytes, (bytes, bytearray, memoryview)):
                raise _err(self.path, f"{topic}: data must be bytes, not "
                                      f"{type(cdr_bytes).__name__}")
            try:
                log_time = _check_time("log_time_ns", log_time_ns)
                publish_time = log_time if publish_time_ns is None else _check_time(
                    "publish_time_ns", publish_time_ns)
            except BagError as exc:
                raise _err(self.path, f"{topic}: {exc}") from None
            data = bytes(cdr_bytes)
            if len(data) < 4 or data[0] != 0 or data[1] > 3:
                raise _err(self.path, f"{topic}: data is not CDR (no encapsulation header)")
            try:
                self._writer.add_message(
                    channel_id=entry.channel_id,
                    log_time=log_time,
                    data=data,
                    publish_time=publish_time,
                    # Per-topic counter, like a publisher's sequence number; 0 means unset in
                    # MCAP, so the first message is 1.
                    sequence=(entry.count + 1) % (1 << 32),
                )
            except Exception as exc:
                raise _err(self.path, f"cannot write to {topic}: {_exc_text(exc)}") from None
            entry.count += 1
            self._start = log_time if self._start is None else min(self._start, log_time)
            self._end = log_time if self._end is None else max(self._end, log_time)

    def write_msg(self, topic: str, msg: Any, log_time_ns: int,
                  publish_time_ns: Optional[int] = None) -> None:
        """Serialize a rosbags message object (``typestore().types[msgtype](...)``) and
        :meth:`write` it."""
        entry = self._topics.get(topic)
        if entry is None:
            raise _err(self.path, f"topic {topic!r} was not added (call add_topic first)")
        got = getattr(msg, "__msgtype__", None)
        if got != entry.msgtype:
            raise _err(self.path, f"{topic} is {entry.msgtype}, the message is "
                                  f"{got or type(msg).__name__}")
        try:
            data = typestore().serialize_cdr(msg, entry.msgtype)
        except Exception as exc:  # SerdeError, struct.error, AttributeError on bad fields
            raise _err(self.path, f"{topic}: cannot serialize: {_exc_text(exc)}") from None
        self.write(topic, data, log_time_ns, publish_time_ns)

    # -- metadata and attachments -------------------------------------------------------------

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record ``name`` with ``{str: str}`` now (name != rosbag2)."""
        with self._lock:
            self._check_open()
            values = self._metadata_args(name, data)
            try:
                self._writer.add_metadata(name, values)
            except Exception as exc:
                raise _err(self.path, f"cannot add metadata {name!r}: {_exc_text(exc)}") from None

    def add_attachment(self, name: str, data: Union[bytes, bytearray, memoryview],
                       media_type: str = "application/octet-stream", *,
                       log_time_ns: Optional[int] = None) -> None:
        """Write an MCAP Attachment (e.g. the scenario YAML, ``media_type="text/yaml"``)."""
        with self._lock:
            self._check_open()
            if not isinstance(name, str) or not name:
                raise _err(self.path, f"attachment name must be a non-empty str, not {name!r}")
            if not isinstance(media_type, str):
                raise _err(self.path, f"attachment media_type must be a str, not {media_type!r}")
            if not isinstance(data, (bytes, bytearray, memoryview)):
                raise _err(self.path, f"attachment {name!r}: data must be bytes")
            now = time.time_ns()
            try:
                log_time = now if log_time_ns is None else _check_time("log_time_ns",
                                                                       log_time_ns)
                payload = bytes(data)
                self._writer.add_attachment(create_time=now, log_time=log_time, name=name,
                                            media_type=media_type, data=payload)
            except BagError as exc:
                raise _err(self.path, f"attachment {name!r}: {exc}") from None
            except Exception as exc:
                raise _err(self.path, f"cannot add attachment {name!r}: "
                                      f"{_exc_text(exc)}") from None

    # -- state --------------------------------------------------------------------------------

    def counts(self) -> Dict[str, int]:
        """Messages written so far per topic (topics without messages included)."""
        with self._lock:
            return {name: entry.count for name, entry in self._topics.items()}

    def flush(self) -> None:
        """End the chunk being filled and hand it to the OS, so that a kill after this loses
        nothing written before it.  Each call costs a (small) chunk: call it at most about
        once a second."""
        with self._lock:
            self._check_open()
            try:
                self._writer.flush()
            except Exception as exc:
                raise _err(self.path, f"cannot flush: {_exc_text(exc)}") from None

    def rosbag2_metadata(self) -> Dict[str, Any]:
        """rosbag2's BagMetadata for what was written so far, as the dict that :meth:`close`
        serializes into the ``rosbag2`` Metadata record."""
        with self._lock:
            start = self._start or 0
            duration = (self._end - self._start) if self._start is not None else 0
            total = sum(entry.count for entry in self._topics.values())
            name = self.path.name
            # Field order and shapes as YAML::convert<rosbag2_storage::BagMetadata>::encode.
            return {
                "version": METADATA_VERSION,
                "storage_identifier": "mcap",
                "duration": {"nanoseconds": duration},
                "starting_time": {"nanoseconds_since_epoch": start},
                "message_count": total,
                "topics_with_message_count": [
                    {
                        "topic_metadata": {
                            "name": entry.name,
                            "type": entry.msgtype,
                            "serialization_format": "cdr",
                            # Version 9: a YAML list of profiles, not a string.
                            "offered_qos_profiles": [entry.qos],
                            "type_description_hash": type_hash(entry.msgtype),
                        },
                        "message_count": entry.count,
                    }
                    for entry in self._topics.values()
                ],
                # rosbag2_compression's file/message modes; MCAP chunk compression is a storage
                # option and leaves these empty, as rosbag2 does.
                "compression_format": "",
                "compression_mode": "",
                "relative_file_paths": [name],
                "files": [
                    {
                        "path": name,
                        "starting_time": {"nanoseconds_since_epoch": start},
                        "duration": {"nanoseconds": duration},
                        "message_count": total,
                    }
                ],
                "custom_data": None,
                "ros_distro": ROS_DISTRO,
            }

    def close(self) -> None:
        """Write the rosbag2 metadata record and the summary, and close the file.
        Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                # rosbag2's update_metadata() at close: the BagMetadata YAML, serialized
                # without the 'rosbag2_bagfile_information' key that metadata.yaml has.
                text = _dump_yaml(self.rosbag2_metadata())
                self._writer.add_metadata("rosbag2", {"serialized_metadata": text})
                self._writer.finish()
            except Exception as exc:
                raise _err(self.path, f"cannot finish the file: {_exc_text(exc)}") from None
            finally:
                try:
                    self._file.close()
                except OSError:  # pragma: no cover - close of a raw file rarely fails
                    pass


# --------------------------------------------------------------------------------------------
# Record-by-record scan (works on files cut anywhere)
# --------------------------------------------------------------------------------------------

_OPCODE_NAMES = {op.value: op.name.lower() for op in Opcode}


def _open_checked(path: PathLike) -> Tuple[Path, io.BufferedReader, int]:
    """Open ``path`` for reading after checking it is a non-empty MCAP file (else BagError)."""
    p = Path(path)
    if not p.exists():
        raise _err(p, "no such file")
    if p.is_dir():
        raise _err(p, "is a directory, not an MCAP file")
    try:
        f = open(p, "rb")
    except OSError as exc:
        raise _err(p, f"cannot open: {_exc_text(exc)}") from None
    try:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise _err(p, "empty file (0 bytes)")
        magic = f.read(len(MAGIC))
        if magic != MAGIC[: len(magic)]:
            raise _err(p, f"not an MCAP file (starts with {magic[:8]!r})")
        if len(magic) < len(MAGIC):
            raise _err(p, f"not an MCAP file: only {size} bytes, cut inside the magic")
        head = f.read(9)
        if len(head) < 9 or head[0] != Opcode.HEADER:
            raise _err(p, "corrupt MCAP: no header record after the magic")
        (length,) = struct.unpack_from("<Q", head, 1)
        if length > size - 17:
            raise _err(p, "corrupt MCAP: the header record is cut short")
        try:
            Header.read(ReadDataStream(io.BytesIO(f.read(length))))
        except Exception as exc:
            raise _err(p, f"corrupt MCAP header record: {_exc_text(exc)}") from None
        f.seek(0)
    except BaseException:
        f.close()
        raise
    return p, f, size


class _Damage(Exception):
    pass


@dataclass
class _Scan:
    header: Optional[Header] = None
    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    counts: Dict[int, int] = field(default_factory=dict)  # channel id -> messages
    messages: Optional[List[Tuple[int, int, int, bytes]]] = None  # log, order, channel, data
    metadata: List[Tuple[str, Dict[str, str]]] = field(default_factory=list)
    attachments: List[str] = field(default_factory=list)
    statistics: Optional[Statistics] = None
    footer: Optional[Footer] = None
    chunk_count: int = 0
    first_time: Optional[int] = None
    last_time: Optional[int] = None
    good_bytes: int = 0
    error: str = ""
    skipped: List[str] = field(default_factory=list)  # corrupt chunks read past


def _parse_body(opcode: int, body: bytes):
    stream = ReadDataStream(io.BytesIO(body))
    readers = {
        Opcode.HEADER: Header.read, Opcode.FOOTER: Footer.read, Opcode.SCHEMA: Schema.read,
        Opcode.CHANNEL: Channel.read, Opcode.CHUNK: Chunk.read,
        Opcode.MESSAGE_INDEX: MessageIndex.read, Opcode.CHUNK_INDEX: ChunkIndex.read,
        Opcode.ATTACHMENT: Attachment.read, Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
        Opcode.STATISTICS: Statistics.read, Opcode.METADATA: Metadata.read,
        Opcode.METADATA_INDEX: MetadataIndex.read, Opcode.SUMMARY_OFFSET: SummaryOffset.read,
        Opcode.DATA_END: DataEnd.read,
    }
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    return readers[opcode](stream)


def _scan(f: io.BufferedReader, size: int, collect: bool = False) -> _Scan:
    """Read every record from the start; stop at the first damaged one (noted in .error).

    A chunk whose own length is intact but whose content is corrupt (CRC, compression) is
    skipped and reading goes on with the next record: one bad chunk costs its messages
    only. The skipped chunks are named first in .error."""
    scan = _Scan(messages=[] if collect else None)
    order = 0
    pos = len(MAGIC)
    f.seek(pos)
    try:
        while True:
            remaining = size - pos
            if remaining == 0:
                raise _Damage(f"ends at byte {pos} without a footer "
                              "(the writer did not close it: killed, or still writing?)")
            if remaining < 9:
                raise _Damage(f"cut inside a record header at byte {pos}")
            head = f.read(9)
            opcode, length = struct.unpack("<BQ", head)
            known = opcode in _OPCODE_NAMES
            if not known and opcode < 0x80:
                # 0x00 is what a crash leaves where the filesystem had not written data yet.
                raise _Damage(f"invalid record opcode 0x{opcode:02x} at byte {pos}"
                              + (" (zero-filled tail)" if opcode == 0 and length == 0 else ""))
            name = _OPCODE_NAMES.get(opcode, f"0x{opcode:02x}")
            if length > remaining - 9:
                raise _Damage(f"{name} record at byte {pos} is cut: it needs {length} bytes, "
                              f"{remaining - 9} are left")
            body = f.read(length)
            if not known:  # user-defined record (0x80-0xFF): skip, as MCAP readers must
                pos += 9 + length
                scan.good_bytes = pos
                continue
            try:
                record = _parse_body(opcode, body)
            except Exception as exc:
                raise _Damage(f"{name} record at byte {pos} is corrupt: {_exc_text(exc)}")

            pending: List[Message] = []
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as exc:
                    scan.skipped.append(f"chunk at byte {pos} is corrupt ({_exc_text(exc)}) "
                                        f"and was skipped")
                    pos += 9 + length  # good_bytes stays at the first damaged record
                    continue
                for item in inner:
                    if isinstance(item, Schema):
                        scan.schemas[item.id] = item
                    elif isinstance(item, Channel):
                        scan.channels[item.id] = item
                    elif isinstance(item, Message):
                        pending.append(item)
                scan.chunk_count += 1
            elif isinstance(record, Message):
                pending.append(record)
            elif isinstance(record, Schema):
                scan.schemas[record.id] = record
            elif isinstance(record, Channel):
                scan.channels[record.id] = record
            elif isinstance(record, Metadata):
                scan.metadata.append((record.name, dict(record.metadata)))
            elif isinstance(record, Attachment):
                (crc,) = struct.unpack_from("<I", body, len(body) - 4)
                if crc and zlib.crc32(body[:-4]) != crc:
                    raise _Damage(f"attachment at byte {pos} is corrupt: CRC mismatch")
                scan.attachments.append(record.name)
            elif isinstance(record, Statistics):
                scan.statistics = record
            elif isinstance(record, Header) and pos != len(MAGIC):
                raise _Damage(f"second header record at byte {pos}")
            elif isinstance(record, Header):
                scan.header = record
            # A record counts only once it is entirely good: a chunk's messages all or none.
            for msg in pending:
                scan.counts[msg.channel_id] = scan.counts.get(msg.channel_id, 0) + 1
                t = msg.log_time
                scan.first_time = t if scan.first_time is None else min(scan.first_time, t)
                scan.last_time = t if scan.last_time is None else max(scan.last_time, t)
                if scan.messages is not None:
                    scan.messages.append((t, order, msg.channel_id, msg.data))
                order += 1
            pos += 9 + length
            scan.good_bytes = pos

            if isinstance(record, Footer):
                tail = f.read(len(MAGIC) + 1)
                if tail[: len(MAGIC)] != MAGIC:
                    raise _Damage(f"closing magic after the footer (byte {pos}) is "
                                  + ("cut" if len(tail) < len(MAGIC) else "wrong"))
                if len(tail) > len(MAGIC):
                    raise _Damage(f"{size - pos - len(MAGIC)} stray bytes after the closing "
                                  "magic")
                scan.footer = record
                try:
                    _check_summary_crc(f, record, pos - _FOOTER_LEN)
                except _Damage:
                    scan.good_bytes = record.summary_start
                    raise
                scan.good_bytes = size
                break
    except _Damage as exc:
        scan.error = str(exc)
    scan.error = "; ".join(scan.skipped + ([scan.error] if scan.error else []))
    return scan


def _check_summary_crc(f: io.BufferedReader, footer: Footer, footer_pos: int) -> None:
    if not footer.summary_start or not footer.summary_crc:
        return
    if not len(MAGIC) <= footer.summary_start <= footer_pos:
        raise _Damage(f"footer points to a summary at byte {footer.summary_start}, outside "
                      "the file")
    f.seek(footer.summary_start)
    # The CRC covers the summary section and the footer up to its summary_crc field.
    covered = f.read(footer_pos - footer.summary_start + 1 + 8 + 8 + 8)
    if zlib.crc32(covered) != footer.summary_crc:
        raise _Damage("summary section is corrupt: CRC mismatch")


# --------------------------------------------------------------------------------------------
# check / info
# --------------------------------------------------------------------------------------------


@dataclass
class CheckReport:
    """What :func:`check` found.  ``readable``: the file is complete and intact (footer,
    summary consistent with the data, every record and CRC good), as ``ros2 bag`` needs it.
    Otherwise ``error`` says what is wrong (one line) and the counts are what can be
    recovered: every message before the first damaged record."""

    path: str
    size_bytes: int
    readable: bool
    summary_present: bool
    rosbag2_metadata_present: bool
    topics: Dict[str, str]  # topic -> msgtype
    messages: Dict[str, int]  # topic -> messages recovered
    message_count: int
    first_log_time_ns: Optional[int]
    last_log_time_ns: Optional[int]  # the latest log time among the recovered messages
    good_bytes: int  # bytes before the first damaged record (== size_bytes when intact)
    chunk_count: int
    metadata: Dict[str, Dict[str, str]]  # MCAP metadata records (the last of a name wins)
    attachments: List[str]
    error: str  # "" when readable

    def to_dict(self) -> Dict[str, Any]:
        return asdict(self)


def _topic_names(scan: _Scan) -> Tuple[Dict[str, str], Dict[str, int]]:
    topics: Dict[str, str] = {}
    for channel in scan.channels.values():
        schema = scan.schemas.get(channel.schema_id)
        topics[channel.topic] = schema.name if schema is not None else ""
    counts = {topic: 0 for topic in topics}
    for channel_id, n in scan.counts.items():
        channel = scan.channels.get(channel_id)
        name = channel.topic if channel is not None else f"<channel {channel_id}>"
        counts[name] = counts.get(name, 0) + n
    return topics, counts


def check(path: PathLike) -> CheckReport:
    """Check a bag record by record, also one cut at any byte; see :class:`CheckReport`.

    Raises :class:`BagError` only when there is nothing to check: missing path, directory,
    empty file, not MCAP (bad magic), or no readable header record.
    """
    p, f, size = _open_checked(path)
    try:
        scan = _scan(f, size)
    except BagError:
        raise
    except Exception as exc:  # pragma: no cover - _scan converts damage itself
        raise _err(p, f"cannot check: {_exc_text(exc)}") from None
    finally:
        f.close()
    topics, counts = _topic_names(scan)
    error = scan.error
    summary_present = bool(scan.footer is not None and scan.footer.summary_start)
    if not error and not summary_present:
        error = "no summary section (statistics and indexes missing)"
    if not error and scan.statistics is not None:
        stats = {cid: n for cid, n in scan.statistics.channel_message_counts.items() if n}
        found = {cid: n for cid, n in scan.counts.items() if n}
        if stats != found:
            error = (f"summary counts {scan.statistics.message_count} messages but the data "
                     f"section holds {sum(found.values())}")
    elif not error:
        error = "summary has no statistics record"
    metadata = dict(scan.metadata)
    return CheckReport(
        path=str(p),
        size_bytes=size,
        readable=not error,
        summary_present=summary_present,
        rosbag2_metadata_present="rosbag2" in metadata,
        topics=topics,
        messages=counts,
        message_count=sum(counts.values()),
        first_log_time_ns=scan.first_time,
        last_log_time_ns=scan.last_time,
        good_bytes=scan.good_bytes,
        chunk_count=scan.chunk_count,
        metadata=metadata,
        attachments=scan.attachments,
        error=error,
    )


def _indexed_reader(p: Path, f: io.BufferedReader, size: int):
    """(reader, header, summary) of a complete file, or None when the file has no footer or no
    summary (cut short, or written without one).  BagError when the summary is corrupt."""
    if size < len(MAGIC) + _FOOTER_LEN + len(MAGIC):
        return None
    f.seek(size - len(MAGIC) - _FOOTER_LEN)
    raw = f.read(_FOOTER_LEN + len(MAGIC))
    # Check the footer's shape first: mcap's reader would parse whatever the last bytes are.
    if raw[-len(MAGIC):] != MAGIC or raw[0] != Opcode.FOOTER or \
            struct.unpack_from("<Q", raw, 1)[0] != 20:
        return None
    f.seek(0)
    reader = SeekingReader(f, validate_crcs=True)
    try:
        header = reader.get_header()
        summary = reader.get_summary()  # cached by the reader for later iter_* calls
    except Exception as exc:
        raise _err(p, f"corrupt summary: {_exc_text(exc)}") from None
    if summary is None:
        return None
    return reader, header, summary


def info(path: PathLike) -> Dict[str, Any]:
    """What a bag holds, like ``ros2 bag info``: a dict with ``path``, ``size_bytes``,
    ``profile``, ``library``, ``summary_present``, ``topics`` (``{topic: {"type", "count",
    "qos", "type_hash"}}``), ``types``, ``message_count``, ``start_ns``, ``end_ns``,
    ``duration_ns``, ``chunk_count``, ``metadata`` (``{name: {k: v}}``, ``rosbag2``
    included; the last record of a name wins), ``rosbag2`` (its serialized_metadata, parsed),
    ``attachments`` (names) and ``error``.

    Uses the summary; a file without a usable one (cut short) is scanned record by record and
    the numbers are those of the recoverable messages (``summary_present`` False, ``error``
    says why).
    """
    p, f, size = _open_checked(path)
    try:
        try:
            indexed = _indexed_reader(p, f, size)
            error = ""
        except BagError as exc:
            indexed, error = None, str(exc)
        if indexed is not None and indexed[2].statistics is not None:
            reader, header, summary = indexed
            try:
                metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            except Exception as exc:
                raise _err(p, f"corrupt metadata record: {_exc_text(exc)}") from None
            stats = summary.statistics
            channels, schemas = summary.channels, summary.schemas
            counts = {channels[cid].topic: n for cid, n in stats.channel_message_counts.items()
                      if cid in channels}
            total = stats.message_count
            start, end = ((stats.message_start_time, stats.message_end_time) if total
                          else (None, None))
            chunk_count = len(summary.chunk_indexes)
            attachments = [a.name for a in summary.attachment_indexes]
            present = True
        else:
            scan = _scan(f, size)
            header = scan.header
            metadata = dict(scan.metadata)
            channels, schemas = scan.channels, scan.schemas
            _, counts = _topic_names(scan)
            total = sum(counts.values())
            start, end = scan.first_time, scan.last_time
            chunk_count = scan.chunk_count
            attachments = scan.attachments
            present = False
            error = error or scan.error or "no summary section"
    except BagError:
        raise
    except Exception as exc:
        raise _err(p, f"cannot read: {_exc_text(exc)}") from None
    finally:
        f.close()

    topics: Dict[str, Dict[str, Any]] = {}
    for channel in sorted(channels.values(), key=lambda c: c.id):
        schema = schemas.get(channel.schema_id)
        try:
            qos = yaml.safe_load(channel.metadata.get("offered_qos_profiles", "") or "[]")
        except yaml.YAMLError:
            qos = None
        topics[channel.topic] = {
            "type": schema.name if schema is not None else "",
            "count": counts.get(channel.topic, 0),
            "qos": qos,
            "type_hash": channel.metadata.get("topic_type_hash", ""),
        }
    rosbag2 = None
    text = metadata.get("rosbag2", {}).get("serialized_metadata")
    if text:
        try:
            rosbag2 = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise _err(p, f"rosbag2 metadata is not YAML: {_exc_text(exc)}") from None
    return {
        "path": str(p),
        "size_bytes": size,
        "profile": header.profile if header is not None else "",
        "library": header.library if header is not None else "",
        "summary_present": present,
        "topics": topics,
        "types": sorted({t["type"] for t in topics.values() if t["type"]}),
        "message_count": total,
        "start_ns": start,
        "end_ns": end,
        "duration_ns": (end - start) if start is not None else 0,
        "chunk_count": chunk_count,
        "metadata": metadata,
        "rosbag2": rosbag2,
        "attachments": attachments,
        "error": error,
    }


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------


class BagReader:
    """Read messages from a bag as ``(topic, msgtype, log_time_ns, cdr_bytes)``.

    ``recover=False`` (default): the file must be complete.  Its summary's indexes give
    log-time order; a missing summary (a writer that never closed) or a damaged chunk raises
    :class:`BagError`.  ``recover=True``: the file is read record by record, and the messages
    of every record before the first damaged one are returned, sorted by log time (so they are
    held in memory); :func:`check` says where reading stopped.
    """

    def __init__(self, path: PathLike, *, recover: bool = False):
        self.path, self._file, self._size = _open_checked(path)
        self._scan: Optional[_Scan] = None
        self._reader = None
        try:
            try:
                indexed = _indexed_reader(self.path, self._file, self._size)
            except BagError:
                if not recover:
                    raise
                indexed = None
            self._summary_present = indexed is not None
            if recover:
                self._scan = _scan(self._file, self._size, collect=True)
                self._channels, self._schemas = self._scan.channels, self._scan.schemas
            elif indexed is None:
                raise _err(self.path, "no summary: the file is incomplete (writer killed or "
                                      "still writing?); use recover=True or check()")
            else:
                self._reader, _, summary = indexed
                self._channels, self._schemas = summary.channels, summary.schemas
        except BaseException:
            self._file.close()
            raise

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    @property
    def summary_present(self) -> bool:
        return self._summary_present

    @property
    def topics(self) -> Dict[str, str]:
        """``{topic: msgtype}``."""
        out = {}
        for channel in sorted(self._channels.values(), key=lambda c: c.id):
            schema = self._schemas.get(channel.schema_id)
            out[channel.topic] = schema.name if schema is not None else ""
        return out

    def chunk_messages(self, topics: Union[str, Iterable[str], None] = None
                       ) -> Iterator[Tuple[str, str, int, bytes]]:
        """Messages chunk by chunk in file order (not sorted by log time): a fast path for
        a complete file. mcap's reader parses every record of a chunk into objects and
        orders messages through a heap; this walks the decompressed chunk bytes and slices
        out only the wanted channels' messages, about ten times faster on our bags. Each
        chunk's CRC is checked, as messages() checks it."""
        if self._reader is None:
            yield from self.messages(topics)
            return
        wanted = {topics} if isinstance(topics, str) else (
            set(topics) if topics is not None else None)
        types = {cid: (self._schemas[c.schema_id].name if c.schema_id in self._schemas else "")
                 for cid, c in self._channels.items()}
        keep = {cid: c.topic for cid, c in self._channels.items()
                if wanted is None or c.topic in wanted}
        summary = self._reader.get_summary()
        f = self._file
        u64, u32 = struct.Struct("<Q"), struct.Struct("<I")
        msg_head = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
        unzstd = None
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(ci.chunk_start_offset)
            raw = f.read(ci.chunk_length)
            try:
                # opcode(1) length(8) start(8) end(8) uncompressed size(8) crc(4)
                size = u64.unpack_from(raw, 25)[0]
                crc = u32.unpack_from(raw, 33)[0]
                n = u32.unpack_from(raw, 37)[0]
                compression = raw[41:41 + n].decode()
                off = 41 + n
                rec_len = u64.unpack_from(raw, off)[0]
                body = raw[off + 8:off + 8 + rec_len]
                if compression == "zstd":
                    if unzstd is None:
                        import zstandard
                        unzstd = zstandard.ZstdDecompressor()
                    body = unzstd.decompress(body, max_output_size=size)
                elif compression == "lz4":
                    import lz4.frame
                    body = lz4.frame.decompress(body)
                elif compression:
                    raise ValueError(f"unknown compression {compression!r}")
                if crc and zlib.crc32(body) != crc:  # 0: the writer did not compute one
                    raise ValueError("CRC mismatch")
            except Exception as exc:
                raise _err(self.path, f"corrupt chunk at byte {ci.chunk_start_offset}: "
                                      f"{_exc_text(exc)}") from None
            pos, end = 0, len(body)
            while pos < end:
                op = body[pos]
                length = u64.unpack_from(body, pos + 1)[0]
                start = pos + 9
                pos = start + length
                if op == Opcode.MESSAGE:
                    cid, _, log_time, _ = msg_head.unpack_from(body, start)
                    topic = keep.get(cid)
                    if topic is not None:
                        yield topic, types[cid], log_time, body[start + 22:pos]

    def messages(self, topics: Union[str, Iterable[str], None] = None
                 ) -> Iterator[Tuple[str, str, int, bytes]]:
        """Messages in log-time order (ties in file order), optionally only of ``topics``."""
        wanted = {topics} if isinstance(topics, str) else (
            set(topics) if topics is not None else None)
        types = {cid: (self._schemas[c.schema_id].name if c.schema_id in self._schemas else "")
                 for cid, c in self._channels.items()}
        if self._scan is not None:
            for log_time, _, channel_id, data in sorted(self._scan.messages or []):
                channel = self._channels.get(channel_id)
                if channel is None or (wanted is not None and channel.topic not in wanted):
                    continue
                yield channel.topic, types[channel_id], log_time, data
            return
        iterator = self._reader.iter_messages(topics=wanted, log_time_order=True)
        while True:
            try:
                schema, channel, message = next(iterator)
            except StopIteration:
                return
            except Exception as exc:
                raise _err(self.path, f"corrupt data: {_exc_text(exc)}") from None
            yield (channel.topic, schema.name if schema is not None else "",
                   message.log_time, message.data)


def read_messages(path: PathLike, topics: Union[str, Iterable[str], None] = None, *,
                  recover: bool = False) -> Iterator[Tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, log_time_ns, cdr_bytes)`` in log-time order.

    ``recover=False``: an incomplete or damaged file raises :class:`BagError` (an incomplete
    one before the first message).  ``recover=True``: yields every message that precedes the
    file's first damaged record (all of them for an intact file); see :class:`BagReader`.
    """
    with BagReader(path, recover=recover) as reader:
        yield from reader.messages(topics)
