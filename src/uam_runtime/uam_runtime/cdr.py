"""The graph's per-tick messages as CDR bytes, without rclpy message objects.

They are written from templates and read by a small parser. Why: rclpy turns every
message into a tree of Python objects on each side of the wire, and for these types that
costs more than the transfer. A round trip of a nav_msgs/Odometry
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
_PADS = (b'', b'\0', b'\0\0', b'\0\0\0')  # alignment padding by its length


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
        """Append `n` float64 fields (a struct's or a fixed array's), a slot if asked."""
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

    :param out: the message's serialized form, with the slots' offsets.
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
        self._encode = self._packer(out)

    def _packer(self, out: _Out):
        """Return ``encode(ns, *blocks)``: one struct for the whole message.

        The fixed bytes are ``s`` fields: a message is one C call (``pack(fixed, sec, nsec,
        fixed, *slot, fixed, ...)``) instead of one per slot plus a copy of the buffer.
        Every message has the layout encapsulation, stamp, fixed, then (slot, fixed) per
        slot, a fixed part possibly empty.
        """
        buf, fmt, fixed, pos = bytes(out.buf), ['<'], [], 12
        for off, n in out.slots:
            fixed.append(buf[pos:off])
            fmt.append(f'{off - pos}s{n}d')
            pos = off + 8 * n
        fixed.append(buf[pos:])
        fmt.append(f'{len(buf) - pos}s')
        pack = struct.Struct('<4siI' + ''.join(fmt[1:])).pack
        head, g = buf[:4], 1_000_000_000
        if len(fixed) == 1:
            f0, = fixed
            return lambda ns: pack(head, *divmod(ns, g), f0)
        if len(fixed) == 2:
            f0, f1 = fixed
            return lambda ns, a: pack(head, *divmod(ns, g), f0, *a, f1)
        if len(fixed) == 3:
            f0, f1, f2 = fixed
            return lambda ns, a, b: pack(head, *divmod(ns, g), f0, *a, f1, *b, f2)
        if len(fixed) == 4:
            f0, f1, f2, f3 = fixed
            return lambda ns, a, b, c: pack(head, *divmod(ns, g), f0, *a, f1, *b, f2, *c, f3)

        def general(ns, *blocks):
            if len(blocks) != len(fixed) - 1:
                raise TypeError(f'{len(blocks)} blocks')
            args = [head, *divmod(ns, g), fixed[0]]
            for block, after in zip(blocks, fixed[1:]):
                args += block
                args.append(after)
            return pack(*args)
        return general

    def match(self, data) -> tuple[int, list[tuple[float, ...]]] | None:
        """Read `data` if it is this template's message, else return None.

        This template's message: the same length, every byte but the stamp's and the
        slots' equal. The readers' fast path: a message of the graph's own layout is read
        with one struct per slot, with the same values the general reader gives; any other
        layout (other frame names, a covariance, more points) goes to the general reader.

        :param data: CDR bytes (bytes or a memoryview).
        :return: (stamp [ns], the value block of each slot: a tuple of floats), or None.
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
        """Write one message.

        :param ns: the header stamp [ns].
        :param blocks: one sequence of floats per slot, in the message's order, each as
            long as its slot.
        :return: the CDR bytes (a copy: the template is reused).
        :raises ValueError: if the number of blocks is not the number of slots.
        """
        try:
            return self._encode(ns, *blocks)
        except (TypeError, struct.error) as exc:  # blocks missing, or of the wrong length
            if len(blocks) != len(self._slots):  # (a missing block would resend old values)
                raise ValueError(f'{len(blocks)} value blocks for {len(self._slots)} '
                                 f'slots') from None
            raise ValueError(f'a value block does not fit its slot: {exc}') from None


def clock() -> Template:
    """Return a rosgraph_msgs/Clock template (no slot: the stamp is the time).

    :return: the template.
    """
    o = _Out()
    o.stamp()
    return Template(o)


def odometry(frame: str, child_frame: str) -> Template:
    """Return a nav_msgs/Odometry template.

    Slots: pose (position xyz [m], orientation xyzw), twist (linear [m/s], angular
    [rad/s]); the covariances are zero.

    :param frame: the header's frame id.
    :param child_frame: the child frame id.
    :return: the template.
    """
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
    """Return a sensor_msgs/JointState template.

    :param names: the joint names.
    :param frame: the header's frame id.
    :param position: the number of positions (0: an empty field, no slot).
    :param velocity: the number of velocities (0: none).
    :param effort: the number of efforts (0: none); one slot per non-empty field, in that
        order.
    :return: the template.
    """
    o = _Out()
    o.header(frame)
    o.strings(names)
    for n in (position, velocity, effort):
        o.seq_doubles(n)
    return Template(o)


def pose_stamped(frame: str) -> Template:
    """Return a geometry_msgs/PoseStamped template; slot: position xyz, orientation xyzw.

    :param frame: the header's frame id.
    :return: the template.
    """
    o = _Out()
    o.header(frame)
    o.doubles(7)
    return Template(o)


def wrench_stamped(frame: str) -> Template:
    """Return a geometry_msgs/WrenchStamped template; slot: force xyz, torque xyz.

    :param frame: the header's frame id.
    :return: the template.
    """
    o = _Out()
    o.header(frame)
    o.doubles(6)
    return Template(o)


def multi_dof_trajectory(frame: str, joint: str) -> Template:
    """Return a trajectory_msgs/MultiDOFJointTrajectory template, one joint, one point.

    Slots: transform (translation, rotation xyzw), velocity twist, acceleration twist.

    :param frame: the header's frame id.
    :param joint: the joint's name.
    :return: the template.
    """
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
    """Return a diagnostic_msgs/DiagnosticArray, written whole (its strings change).

    :param ns: the header stamp [ns].
    :param frame: its frame id.
    :param statuses: (level, name, message, hardware_id, [(key, value), ...]) each.
    :return: the CDR bytes.
    """
    # Parts joined once, each string with its padding computed here: a controller's
    # diagnostics (100 Hz) have about 60 strings, and a call per string and primitive cost
    # more than the rest of its tick's messages together.
    parts = [_ENCAPSULATION, _STAMP.pack(*divmod(int(ns), 1_000_000_000))]
    pos = 8  # bytes after the encapsulation header (alignment is counted from there)
    pack_u32, pads = _U32.pack, _PADS

    def string(s: str) -> None:
        nonlocal pos
        b = s.encode()
        pad = -pos % 4
        parts.append(pads[pad] + pack_u32(len(b) + 1) + b + b'\0')
        pos += pad + len(b) + 5

    string(frame)
    pad = -pos % 4
    parts.append(pads[pad] + pack_u32(len(statuses)))
    pos += pad + 4
    for level, name, message, hardware_id, values in statuses:
        parts.append(bytes((level,)))  # byte: no alignment
        pos += 1
        string(name)
        string(message)
        string(hardware_id)
        pad = -pos % 4
        parts.append(pads[pad] + pack_u32(len(values)))
        pos += pad + 4
        for key, value in values:
            string(key)
            string(value)
    return b''.join(parts)


def joint_trajectory(frame: str, names: Sequence[str]) -> Template:
    """Return a trajectory_msgs/JointTrajectory template with one point.

    Slots: positions, velocities, accelerations (len(names) each); effort empty.

    :param frame: the header's frame id.
    :param names: the joint names.
    :return: the template.
    """
    o = _Out()
    o.header(frame)
    o.strings(names)
    o.u32(1)  # points
    for n in (len(names), len(names), len(names), 0):
        o.seq_doubles(n)
    o.stamp()  # time_from_start
    return Template(o)


# Reading: uam_runtime.cdr_read (the graph's readers, re-exported here)
from .cdr_read import (_In, _reader, read_joint_state, read_joint_trajectory,  # noqa: E402,F401
                       read_multi_dof_trajectory, read_odometry, read_pose_stamped,
                       read_wrench_stamped, stamp_ns)
