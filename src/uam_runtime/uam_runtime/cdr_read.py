"""Reading the graph's per-tick messages from CDR bytes (see uam_runtime.cdr).

The readers accept any valid message of the type (other frame ids, names, lengths), as a
foreign publisher may send it, and raise ValueError on a malformed one. uam_runtime.cdr
re-exports them: ``cdr.read_odometry`` and the others.
"""

from __future__ import annotations

import struct

_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_U32 = struct.Struct('<I')
_F64 = [struct.Struct(f'<{n}d') for n in range(10)]


def stamp_ns(data: bytes) -> int:
    """Return the header stamp (or Clock time) of a serialized message [ns].

    :param data: CDR bytes.
    :return: the stamp [ns].
    :raises ValueError: if it is not a little-endian CDR message that long.
    """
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
    """Make struct errors (a truncated message) ValueError, the readers' one error."""
    def read(data):
        try:
            return fn(_In(data))
        except struct.error as exc:
            raise ValueError(f'truncated ({exc})') from None
    read.__name__, read.__doc__ = fn.__name__, fn.__doc__
    return read


@_reader
def read_odometry(r: _In):
    """(stamp ns, pose 7: position xyz + orientation xyzw, twist 6: linear + angular).

    :param r: the reader, after the encapsulation header.
    :return: (stamp [ns], pose (7,), twist (6,)).
    """
    ns = r.header()
    r.skip_string()  # child_frame_id
    pose = r.doubles(7)
    r.skip_doubles(36)
    twist = r.doubles(6)
    return ns, pose, twist


@_reader
def read_joint_state(r: _In):
    """(stamp ns, names, position, velocity, effort).

    :param r: the reader, after the encapsulation header.
    :return: (stamp [ns], names, position, velocity, effort).
    """
    ns = r.header()
    names = r.strings()
    return ns, names, r.seq_doubles(), r.seq_doubles(), r.seq_doubles()


@_reader
def read_pose_stamped(r: _In):
    """(stamp ns, position xyz + orientation xyzw).

    :param r: the reader, after the encapsulation header.
    :return: (stamp [ns], position xyz [m] + orientation xyzw (7,)).
    """
    ns = r.header()
    return ns, r.doubles(7)


@_reader
def read_wrench_stamped(r: _In):
    """(stamp ns, force xyz + torque xyz).

    :param r: the reader, after the encapsulation header.
    :return: (stamp [ns], force xyz [N] + torque xyz [N m] (6,)).
    """
    ns = r.header()
    return ns, r.doubles(6)


@_reader
def read_multi_dof_trajectory(r: _In):
    """(stamp ns, first point's first transform 7, velocity 6, acceleration 6).

    :param r: the reader, after the encapsulation header.
    :return: (stamp [ns], transform (7,), velocity (6,), acceleration (6,)).
    :raises ValueError: unless there is a point with a transform, a velocity and an acceleration
        (the shape the reference has).
    """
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
    """(stamp ns, joint names, first point's positions, velocities, accelerations).

    :param r: the reader, after the encapsulation header.
    :return: (stamp [ns], joint names, positions, velocities, accelerations).
    :raises ValueError: unless there is a point.
    """
    ns = r.header()
    names = r.strings()
    if r.count() < 1:
        raise ValueError('arm reference has no point')
    return ns, names, r.seq_doubles(), r.seq_doubles(), r.seq_doubles()
