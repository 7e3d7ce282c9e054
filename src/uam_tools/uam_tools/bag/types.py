"""Message types: the rosbags Jazzy typestore, rosbag2's definition text, type hashes, CDR."""

from __future__ import annotations

import functools
import re
from typing import Any, List, Union

from .errors import BagError, _exc_text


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
    """Return the full ``ros2msg`` definition text of ``msgtype`` as rosbag2 stores it.

    The type's own definition, then for every dependency (sorted, depth first, each once) a
    blank line, a line of 80 ``=``, ``MSG: pkg/Type`` and its definition. rosbag2 copies the
    installed .msg files verbatim (comments, default values); rosbags keeps only the fields
    and constants, so the text is shorter but parses to the same types and the same type
    hash.

    :param msgtype: ``pkg/msg/Type``.
    :return: the text of the Schema record.
    :raises BagError: for an unknown type.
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
    """Return the REP-2011 type hash (``RIHS01_<sha256>``) as the rmw layer reports it.

    :param msgtype: ``pkg/msg/Type``.
    :return: the hash.
    :raises BagError: for an unknown type.
    """
    _known_type(msgtype)
    return typestore().hash_rihs01(msgtype)


def deserialize(msgtype: str, cdr_bytes: Union[bytes, bytearray, memoryview]) -> Any:
    """Decode CDR bytes into a rosbags message object of type ``msgtype``.

    Trailing bytes after the message are ignored, as DDS deserializers do: the bytes from
    ``rclpy.serialization.serialize_message`` (rmw_fastrtps' ``rmw_serialize``) carry the
    serializer's size *estimate*, which can exceed the message by several bytes (e.g. a
    JointState whose last arrays are empty), and rosbags alone rejects more than 3.

    :param msgtype: ``pkg/msg/Type``.
    :param cdr_bytes: the serialized message.
    :return: the message object.
    :raises BagError: for an unknown type or bytes that do not decode.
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
