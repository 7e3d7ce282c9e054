"""The record stream: a composed process's messages to the recorder, a batch at a time.

A publish to a reader in another process costs its caller 16-40 us in Fast DDS (shared
memory, reliable), about a third of the computation of a whole tick; at 12 messages a tick,
the recorder's per-topic readers made a recorded composed run 50% slower than an unrecorded
one. So a composed process (uam_runtime.composition) hands the recorder every message its
nodes publish, in publish order, packed into one ``std_msgs/msg/UInt8MultiArray`` on
:data:`TOPIC_RECORD_STREAM` every few dozen ticks, published from the process's main thread
between two ticks. The recorder unpacks each batch and writes each
message to its own topic's channel with its original CDR bytes: the bag is the same as with
per-topic readers. The per-topic topics are still published on DDS whenever a reader from
outside the process is matched (``ros2 topic echo``, a second recorder).

Batch layout (the array's data): for each message, ``<H`` topic index in
:data:`STREAM_TOPICS`, ``<I`` length, then the message's CDR bytes.
"""

from __future__ import annotations

import struct
from typing import Iterator

from .topics import TOPICS
from .visual import TOPIC_ROBOT_DESCRIPTION, TOPIC_TF, TOPIC_TF_STATIC

TOPIC_RECORD_STREAM = '/uam/record_stream'
STREAM_TYPE = 'std_msgs/msg/UInt8MultiArray'
# index -> topic: the graph's topics, then what only the record stream carries (TF and the
# robot description: on DDS only while a reader outside the process is matched, and only
# where tf2_msgs imports, uam_runtime.visual.DdsTf)
STREAM_TOPICS = tuple(TOPICS) + (TOPIC_TF, TOPIC_TF_STATIC, TOPIC_ROBOT_DESCRIPTION)
STREAM_INDEX = {topic: i for i, topic in enumerate(STREAM_TOPICS)}

_FRAME = struct.Struct('<HI')
# CDR of UInt8MultiArray: encapsulation, layout.dim (empty), layout.data_offset, data length
_PREFIX = struct.Struct('<4sIII')
_ENCAPSULATION = b'\x00\x01\x00\x00'
# A batch goes out at the end of the tick that filled it to BATCH_BYTES (about 28 ticks of
# the graph at 1 kHz), at once if it reaches MAX_BATCH_BYTES in a process that does not end
# its ticks (a container without the plant), and at the end. A publish of a batch costs its
# caller about 120 us, hardly more for 48 KiB than for 16 KiB: 10 s recorded runs went
# 8-12% faster with 60000-byte batches than with 16384-byte ones (4 alternated triples,
# 2026-12-17), and a publish between ticks keeps it off a real-time tick's command latency.
BATCH_BYTES = 49152
MAX_BATCH_BYTES = 60000  # (under Fast DDS's 64 KiB fragment)


class StreamError(ValueError):
    """A record-stream message that is not a well-formed batch."""


class Batcher:
    """Collects messages and hands a batch to `send` when it is full or on :meth:`flush`.

    :param send: called with the CDR bytes of one UInt8MultiArray batch.
    :param batch_bytes: the size at which :meth:`flush_full` sends the batch.
    :param max_bytes: the size at which :meth:`add` sends it at once (at least
        ``batch_bytes``).
    """

    def __init__(self, send, batch_bytes: int = BATCH_BYTES,
                 max_bytes: int = MAX_BATCH_BYTES):
        self._send = send
        self._limit = batch_bytes
        self._max = max(max_bytes, batch_bytes)
        self._parts: list[bytes] = [b'']  # [0]: the batch's prefix, written at the flush
        self._size = 0

    def add(self, topic_index: int, data: bytes) -> None:
        """Append one message (the CDR bytes of a topic of :data:`STREAM_TOPICS`).

        :param topic_index: the topic's index in :data:`STREAM_TOPICS`.
        :param data: the message's CDR bytes.
        """
        n = len(data)
        parts = self._parts
        parts.append(_FRAME.pack(topic_index, n))
        parts.append(data)
        self._size += 6 + n
        if self._size >= self._max:
            self.flush()

    def flush_full(self) -> None:
        """Send the batch if it holds ``batch_bytes`` or more (called between ticks)."""
        if self._size >= self._limit:
            self.flush()

    def flush(self) -> None:
        """Send what is collected, if anything (one copy of the messages: one join)."""
        parts = self._parts
        if len(parts) == 1:
            return
        parts[0] = _PREFIX.pack(_ENCAPSULATION, 0, 0, self._size)
        self._parts, self._size = [b''], 0
        self._send(b''.join(parts))


def unpack(data: bytes) -> Iterator[tuple[str, memoryview]]:
    """Yield the (topic, CDR bytes) of each message of one batch, in publish order.

    :param data: the CDR bytes of one UInt8MultiArray batch.
    :raises StreamError: the batch is cut short or names an unknown topic.
    """
    view = memoryview(data)
    if len(view) < _PREFIX.size:
        raise StreamError(f'{TOPIC_RECORD_STREAM}: a batch of {len(view)} bytes')
    _, dims, _, length = _PREFIX.unpack_from(view)
    if dims != 0 or _PREFIX.size + length > len(view):
        raise StreamError(f'{TOPIC_RECORD_STREAM}: malformed batch header')
    pos, end = _PREFIX.size, _PREFIX.size + length
    while pos < end:
        if pos + _FRAME.size > end:
            raise StreamError(f'{TOPIC_RECORD_STREAM}: a message header cut short')
        index, size = _FRAME.unpack_from(view, pos)
        pos += _FRAME.size
        if index >= len(STREAM_TOPICS) or pos + size > end:
            raise StreamError(f'{TOPIC_RECORD_STREAM}: a message with topic index {index} '
                              f'and {size} bytes does not fit the batch')
        yield STREAM_TOPICS[index], view[pos:pos + size]
        pos += size
