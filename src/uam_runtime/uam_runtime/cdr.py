"""The graph's per-tick messages as CDR bytes, written from templates and read by a small
parser, without rclpy message objects.

Why: rclpy turns every message into a tree of Python objects on each side of the wire, and
for these types that costs more than the transfer. A round trip of a nav_msgs/Odometry
between two processes here takes about 210 us with message objects and 105 us as bytes
(benchmarks/bench_wire.py). So the nodes publish serialized messages (rclpy's
``Publisher.publish`` takes ``bytes``) and subscribe with ``raw=True``; any other ROS 2 node
still sees ordinary messages of the standard types.

Format: XCDR1 little endian (encapsulation 00 01 00 00), what rmw_fastrtps and rosbag2
use; alignment is counted from the end of the 4-byte encapsulation header. A
:class:`Template` is one message with fixed strings and sequence lengths (our own frame ids
and joint names) whose float64 fields are overwritten in place each tick. The readers
accept any valid message of the type (other frame ids, names, lengths), as a foreign
publisher may send it, and raise ValueError on a malformed one.
tests/test_cdr.py checks both against rclpy's and rosbags' serializers.
"""

from __future__ import annotations

import struct
from typing import Sequence

_ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little endian
_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_U32 = struct.Struct('<I')
_F64 = [struct.Struct(f'<{n}d') for n in range(10)]


# ---------------------------------------------------------------------------------------
# Writing

class _Out:
    """Appends CDR primitives to a buffer, remembering where float64 blocks start."""

    def __init__(self):
        self.buf = bytearray(_ENCAPSULATION)
        self.slots: list[tuple[int, int]] = []  # (offset, count) of each float block

    def align(self, k: int) -> None:
        self.buf += bytes(-(len(self.buf) - 4) % k)

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += _U32.pack(v)

    def stamp(self) -> None:
        self.align(4)
        self.buf += _STAMP.pack(0, 0)

    def string(self, s: str) -> None:
        b = s.encode() + b'\0'
        self.u32(len(b))
        self.buf += b

    def strings(self, names: Sequence[str]) -> None:
        self.u32(len(names))
        for s in names:
            self.string(s)

    def doubles(self, n: int, slot: bool = True) -> None:
        """n float64 fields in a row (a struct's or a fixed array's); a slot if asked."""
        if n == 0:
            return
        self.align(8)
        if slot:
            self.slots.append((len(self.buf), n))
        self.buf += bytes(8 * n)

    def seq_doubles(self, n: int) -> None:
        self.u32(n)
        self.doubles(n, slot=n > 0)

    def header(self, frame: str) -> None:
        self.stamp()  # at offset 4: every template's stamp is there
        self.string(frame)


class Template:
    """A message whose stamp and float64 blocks change from tick to tick.

    ``encode(ns, block, ...)`` writes the stamp and one sequence of floats per slot, in the
    order the message declares them, and returns the serialized bytes.
    """

    def __init__(self, out: _Out):
        self._buf = out.buf
        self._slots = [(_F64[n] if n < len(_F64) else struct.Struct(f'<{n}d'), off)
                       for off, n in out.slots]
        # What never changes: every byte but the stamp's (4-12) and the slots'
        cuts = sorted([(4, 12)] + [(off, off + 8 * n) for off, n in out.slots])
        self._fixed, start = [], 0
        for a, b in cuts:
            if a > start:
                self._fixed.append((start, a, bytes(out.buf[start:a])))
            start = b
        if start < len(out.buf):
            self._fixed.append((start, len(out.buf), bytes(out.buf[start:])))
        self._size = len(out.buf)

    def match(self, data) -> tuple[int, list[tuple[float, ...]]] | None:
        """(stamp ns, the value block of each slot) if `data` is this template's message
        (every byte but the stamp's and the slots' equal, the same length), else None.

        The readers' fast path: a message of the graph's own layout is read with one struct
        per slot, with the same values the general reader gives; any other layout (other
        frame names, a covariance, more points) goes to the general reader.
        """
        if len(data) != self._size:
            return None
        for a, b, fixed in self._fixed:
            if data[a:b] != fixed:
                return None
        sec, nsec = _STAMP.unpack_from(data, 4)
        return (sec * 1_000_000_000 + nsec,
                [st.unpack_from(data, off) for st, off in self._slots])

    def encode(self, ns: int, *blocks) -> bytes:
        if len(blocks) != len(self._slots):  # a missing block would resend old values
            raise ValueError(f'{len(blocks)} value blocks for {len(self._slots)} slots')
        b = self._buf
        _STAMP.pack_into(b, 4, *divmod(int(ns), 1_000_000_000))
        for (st, off), values in zip(self._slots, blocks):
            st.pack_into(b, off, *values)
        return bytes(b)


def clock() -> Template:
    """rosgraph_msgs/Clock."""
    o = _Out()
    o.stamp()
    return Template(o)


def odometry(frame: str, child_frame: str) -> Template:
    """nav_msgs/Odometry; slots: pose (position xyz, orientation xyzw), twist (linear,
    angular); covariances zero."""
    o = _Out()
    o.header(frame)
    o.string(child_frame)
    o.doubles(7)
    o.doubles(36, slot=False)
    o.doubles(6)
    o.doubles(36, slot=False)
    return Template(o)


def joint_state(names: Sequence[str], frame: str = '', position: int = 0, velocity: int = 0,
                effort: int = 0) -> Template:
    """sensor_msgs/JointState; one slot per non-empty field of position, velocity, effort."""
    o = _Out()
    o.header(frame)
    o.strings(names)
    for n in (position, velocity, effort):
        o.seq_doubles(n)
    return Template(o)


def pose_stamped(frame: str) -> Template:
    """geometry_msgs/PoseStamped; slot: position xyz, orientation xyzw."""
    o = _Out()
    o.header(frame)
    o.doubles(7)
    return Template(o)


def wrench_stamped(frame: str) -> Template:
    """geometry_msgs/WrenchStamped; slot: force xyz, torque xyz."""
    o = _Out()
    o.header(frame)
    o.doubles(6)
    return Template(o)


def multi_dof_trajectory(frame: str, joint: str) -> Template:
    """trajectory_msgs/MultiDOFJointTrajectory with one joint and one point; slots:
    transform (translation, rotation xyzw), velocity twist, acceleration twist."""
    o = _Out()
    o.header(frame)
    o.strings([joint])
    o.u32(1)  # points
    for n in (7, 6, 6):  # transforms, velocities, accelerations: one each
        o.u32(1)
        o.doubles(n)
    o.stamp()  # time_from_start (builtin_interfaces/Duration, same layout), zero
    return Template(o)


def diagnostic_array(ns: int, frame: str, statuses) -> bytes:
    """diagnostic_msgs/DiagnosticArray, written whole (its strings change every time):
    statuses are (level, name, message, hardware_id, [(key, value), ...])."""
    o = _Out()
    o.header(frame)
    _STAMP.pack_into(o.buf, 4, *divmod(int(ns), 1_000_000_000))
    o.u32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        o.buf.append(level)  # byte: no alignment
        for s in (name, message, hardware_id):
            o.string(s)
        o.u32(len(values))
        for key, value in values:
            o.string(key)
            o.string(value)
    return bytes(o.buf)


def joint_trajectory(frame: str, names: Sequence[str]) -> Template:
    """trajectory_msgs/JointTrajectory with one point; slots: positions, velocities,
    accelerations (len(names) each); effort empty."""
    o = _Out()
    o.header(frame)
    o.strings(names)
    o.u32(1)  # points
    for n in (len(names), len(names), len(names), 0):
        o.seq_doubles(n)
    o.stamp()  # time_from_start
    return Template(o)


# ---------------------------------------------------------------------------------------
# Reading

def stamp_ns(data: bytes) -> int:
    """Header stamp (or Clock time) of a serialized message, in nanoseconds; ValueError if
    it is not a little-endian CDR message that long."""
    if len(data) < 12 or data[0] != 0 or data[1] != 1:
        raise ValueError('not a little-endian CDR message')
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


class _In:
    """A cursor over a little-endian CDR payload."""

    __slots__ = ('b', 'o')

    def __init__(self, data: bytes):
        if len(data) < 12 or data[0] != 0 or data[1] != 1:
            raise ValueError('not a little-endian CDR message')
        self.b = data
        self.o = 4

    def _align(self, k: int) -> None:
        self.o += -(self.o - 4) % k

    def u32(self) -> int:
        self._align(4)
        (v,) = _U32.unpack_from(self.b, self.o)
        self.o += 4
        return v

    def count(self, limit: int = 1 << 16) -> int:
        n = self.u32()
        if n > limit or self.o + n > len(self.b):
            raise ValueError(f'sequence length {n} exceeds the message')
        return n

    def string(self) -> str:
        n = self.count()
        if n == 0:
            return ''
        s = bytes(self.b[self.o:self.o + n - 1]).decode('utf-8', 'replace')
        self.o += n
        return s

    def skip_string(self) -> None:
        n = self.count()  # (not `self.o += self.count()`: count() moves self.o)
        self.o += n

    def strings(self) -> tuple[str, ...]:
        return tuple(self.string() for _ in range(self.count()))

    def doubles(self, n: int) -> tuple[float, ...]:
        if n == 0:
            return ()
        self._align(8)
        st = _F64[n] if n < len(_F64) else struct.Struct(f'<{n}d')
        v = st.unpack_from(self.b, self.o)
        self.o += 8 * n
        return v

    def skip_doubles(self, n: int) -> None:
        self._align(8)
        self.o += 8 * n
        if self.o > len(self.b):
            raise ValueError('message too short')

    def seq_doubles(self) -> tuple[float, ...]:
        n = self.count()
        if 8 * n > len(self.b):
            raise ValueError(f'sequence length {n} exceeds the message')
        return self.doubles(n)

    def header(self) -> int:
        sec, nsec = _STAMP.unpack_from(self.b, 4)
        self.o = 12
        self.skip_string()  # frame_id
        return sec * 1_000_000_000 + nsec


def _reader(fn):
    """struct errors (a truncated message) become ValueError, the readers' one error."""
    def read(data):
        try:
            return fn(_In(data))
        except struct.error as exc:
            raise ValueError(f'truncated ({exc})') from None
    read.__name__, read.__doc__ = fn.__name__, fn.__doc__
    return read


@_reader
def read_odometry(r: _In):
    """(stamp ns, pose 7: position xyz + orientation xyzw, twist 6: linear + angular)."""
    ns = r.header()
    r.skip_string()  # child_frame_id
    pose = r.doubles(7)
    r.skip_doubles(36)
    twist = r.doubles(6)
    return ns, pose, twist


@_reader
def read_joint_state(r: _In):
    """(stamp ns, names, position, velocity, effort)."""
    ns = r.header()
    names = r.strings()
    return ns, names, r.seq_doubles(), r.seq_doubles(), r.seq_doubles()


@_reader
def read_pose_stamped(r: _In):
    """(stamp ns, position xyz + orientation xyzw)."""
    ns = r.header()
    return ns, r.doubles(7)


@_reader
def read_wrench_stamped(r: _In):
    """(stamp ns, force xyz + torque xyz)."""
    ns = r.header()
    return ns, r.doubles(6)


@_reader
def read_multi_dof_trajectory(r: _In):
    """(stamp ns, first point's first transform 7, velocity 6, acceleration 6).

    Raises ValueError unless there is a point with a transform, a velocity and an
    acceleration (the shape the reference has)."""
    ns = r.header()
    r.strings()  # joint_names
    if r.count() < 1:
        raise ValueError('base reference has no point')
    blocks = []
    for n, what in ((7, 'transform'), (6, 'velocity'), (6, 'acceleration')):
        k = r.count()
        if k < 1:
            raise ValueError(f'base reference point has no {what}')
        blocks.append(r.doubles(n))
        for _ in range(k - 1):
            r.skip_doubles(n)
    return ns, blocks[0], blocks[1], blocks[2]


@_reader
def read_joint_trajectory(r: _In):
    """(stamp ns, joint names, first point's positions, velocities, accelerations)."""
    ns = r.header()
    names = r.strings()
    if r.count() < 1:
        raise ValueError('arm reference has no point')
    return ns, names, r.seq_doubles(), r.seq_doubles(), r.seq_doubles()
