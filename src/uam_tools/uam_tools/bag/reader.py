"""BagReader and read_messages: the messages of a bag as (topic, msgtype, log time, CDR)."""

from __future__ import annotations

import heapq
from typing import Iterable, Iterator, Optional, Tuple, Union

from mcap.opcode import Opcode

from .errors import BagError, PathLike, _err
from .layout import (_HEAD, _MSG_HEAD, check_chunk_bytes, file_bytes, open_checked, read_summary,
                     zstd_decompressor)
from .scan import Scan, scan_file

Item = Tuple[str, str, int, bytes]


def _wanted(topics) -> Optional[set]:
    return {topics} if isinstance(topics, str) else (set(topics) if topics is not None
                                                     else None)


class BagReader:
    """Read messages from a bag as ``(topic, msgtype, log_time_ns, cdr_bytes)``.

    ``recover=False`` (default): the file must be complete. Its summary's chunk indexes say
    where each chunk is (a damaged length field of a chunk record does not matter); a
    missing or corrupt summary (a writer that never closed) or a corrupt chunk raises
    :class:`BagError`. ``recover=True``: the file is read record by record
    (uam_tools.bag.scan: every whole record, those after a damaged one too), and the
    messages are returned sorted by log time (so they are held in memory); :func:`check`
    says what was damaged.
    """

    def __init__(self, path: PathLike, *, recover: bool = False):
        self.path, self._file, self._size = open_checked(path)
        self._scan: Optional[Scan] = None
        self._summary = None
        self._data = None
        try:
            if recover:
                self._scan = scan_file(self._file, self._size, collect=True)
                self._summary_present = self._scan.summary_present
                self._channels, self._schemas = self._scan.channels, self._scan.schemas
            else:
                self._data = file_bytes(self._file)
                self._summary, problem = read_summary(self._data, self._size)
                if self._summary is None:
                    raise _err(self.path, f"corrupt summary: {problem}" if problem else
                               "no summary: the file is incomplete (writer killed or still "
                               "writing?); use recover=True or check()")
                self._summary_present = True
                self._channels = self._summary.channels
                self._schemas = self._summary.schemas
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> "BagReader":
        """Return the reader (a context manager that closes the file)."""
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Close the file."""
        self.close()

    def close(self) -> None:
        """Release the file (idempotent)."""
        if self._data is not None:
            self._data.close()
            self._data = None
        self._file.close()

    @property
    def summary_present(self) -> bool:
        """Whether the file has a usable summary (footer, CRC)."""
        return self._summary_present

    @property
    def topics(self) -> dict:
        """``{topic: msgtype}``."""
        out = {}
        for channel in sorted(self._channels.values(), key=lambda c: c.id):
            schema = self._schemas.get(channel.schema_id)
            out[channel.topic] = schema.name if schema is not None else ""
        return out

    def _types(self) -> dict:
        return {cid: (self._schemas[c.schema_id].name if c.schema_id in self._schemas else "")
                for cid, c in self._channels.items()}

    def _chunk(self, ci, keep: dict, types: dict, unzstd) -> Iterator[Item]:
        """The wanted messages of one indexed chunk, in file order (BagError if corrupt)."""
        if self._data is None:
            raise _err(self.path, "bag is closed")
        start = ci.chunk_start_offset
        records = check_chunk_bytes(self.path, start,
                                    self._data[start + 9:start + ci.chunk_length], unzstd)
        # The records inline (this is the loop analysis spends its time in): opcode(1)
        # length(8), a message's channel id(2) sequence(4) log time(8) publish time(8).
        pos, end = 0, len(records)
        head, msg_head = _HEAD, _MSG_HEAD
        while pos < end:
            if end - pos < 9:
                raise _err(self.path, f"corrupt chunk at byte {start}: a record is cut")
            op, length = head.unpack_from(records, pos)
            first = pos + 9
            pos = first + length
            if pos > end:
                raise _err(self.path, f"corrupt chunk at byte {start}: a record runs past "
                                      "its end")
            if op == Opcode.MESSAGE:
                cid, _, log_time, _ = msg_head.unpack_from(records, first)
                topic = keep.get(cid)
                if topic is not None:
                    yield topic, types[cid], log_time, records[first + 22:pos]

    def _plan(self, topics):
        wanted = _wanted(topics)
        keep = {cid: c.topic for cid, c in self._channels.items()
                if wanted is None or c.topic in wanted}
        return keep, self._types(), zstd_decompressor()

    def chunk_messages(self, topics: Union[str, Iterable[str], None] = None
                       ) -> Iterator[Item]:
        """Yield the messages chunk by chunk in file order: the fast path.

        Not sorted by log time: for a complete file (each chunk's CRC checked, only the wanted
        channels' messages sliced out). With recover=True, the same as :meth:`messages`.

        :param topics: a topic or topics to read (None: all).
        :raises BagError: for a damaged chunk (without recover).
        """
        if self._summary is None:
            yield from self.messages(topics)
            return
        keep, types, unzstd = self._plan(topics)
        for ci in sorted(self._summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            yield from self._chunk(ci, keep, types, unzstd)

    def messages(self, topics: Union[str, Iterable[str], None] = None) -> Iterator[Item]:
        """Yield the messages in log-time order (ties in file order).

        :param topics: a topic or topics to read (None: all).
        :raises BagError: for a damaged file (without recover).
        """
        if self._scan is not None:
            wanted = _wanted(topics)
            types = self._types()
            for log_time, _, channel_id, data in sorted(self._scan.messages or []):
                channel = self._channels.get(channel_id)
                if channel is None or (wanted is not None and channel.topic not in wanted):
                    continue
                yield channel.topic, types[channel_id], log_time, data
            return
        # A chunk is read once every message before its earliest one has gone out: memory
        # holds the chunks whose time ranges overlap, not the file.
        keep, types, unzstd = self._plan(topics)
        chunks = sorted(self._summary.chunk_indexes,
                        key=lambda c: (c.message_start_time, c.chunk_start_offset))
        heap: list = []
        order = 0
        i = 0
        while i < len(chunks) or heap:
            while i < len(chunks) and (not heap or chunks[i].message_start_time <= heap[0][0]):
                for item in self._chunk(chunks[i], keep, types, unzstd):
                    heapq.heappush(heap, (item[2], order, item))
                    order += 1
                i += 1
            if heap:
                yield heapq.heappop(heap)[2]


def read_messages(path: PathLike, topics: Union[str, Iterable[str], None] = None, *,
                  recover: bool = False) -> Iterator[Item]:
    """Yield ``(topic, msgtype, log_time_ns, cdr_bytes)`` in log-time order.

    :param path: the bag.
    :param topics: a topic or topics to read (None: all).
    :param recover: False: an incomplete or damaged file raises :class:`BagError` (an
        incomplete one before the first message); True: yields every message of every whole
        record, those after a damaged one too (all of them for an intact file); see
        :class:`BagReader`.
    :raises BagError: one line naming the file.
    """
    with BagReader(path, recover=recover) as reader:
        yield from reader.messages(topics)


__all__ = ["BagReader", "read_messages", "BagError"]
