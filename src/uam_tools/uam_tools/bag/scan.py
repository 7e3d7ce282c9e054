"""A bag read record by record, also one cut short or damaged: what it still holds.

A damaged record costs only itself. When the file has a usable summary, its chunk,
metadata and attachment indexes say where those records start and how long they are: a
record the indexes place is read by the index (a damaged length field or opcode is
reported and read past), and after any other damaged record reading goes on at the next
indexed record. Without a summary (a file cut short) reading goes on at the next whole
chunk found in the bytes that follow (a chunk carries a CRC of its content, so a chunk
found this way is the chunk that was written). A chunk whose content is corrupt (CRC,
compression) is skipped. Every damaged record is named in ``error``.
"""

from __future__ import annotations

import bisect
import io
import struct
import zlib
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Tuple

from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema, Statistics

from .errors import _FOOTER_LEN, MAGIC, _exc_text
from .layout import (OPCODE_NAMES, chunk_records, file_bytes, inner_records, looks_like_chunk,
                     message_of, parse_body, read_head, read_summary, zstd_decompressor)


@dataclass
class Scan:
    """What one pass over a file found (see the module's docstring)."""

    header: Optional[Header] = None
    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    counts: Dict[int, int] = field(default_factory=dict)  # channel id -> messages
    messages: Optional[List[Tuple[int, int, int, bytes]]] = None  # log, order, channel, data
    metadata: List[Tuple[str, Dict[str, str]]] = field(default_factory=list)
    attachments: List[str] = field(default_factory=list)
    statistics: Optional[Statistics] = None
    footer: Optional[Footer] = None
    summary_present: bool = False  # a footer and a summary whose CRC holds
    chunk_count: int = 0
    first_time: Optional[int] = None
    last_time: Optional[int] = None
    good_bytes: int = 0  # bytes before the first damaged record
    error: str = ""  # every damaged record, "; "-separated ("" when intact)


class _Bad(Exception):
    """A record that cannot be read where it is."""


class _Walk:
    """One pass over the bytes of a file (an mmap) into a Scan."""

    def __init__(self, data, size: int, collect: bool):
        self.data, self.size = data, size
        self.scan = Scan(messages=[] if collect else None)
        self.summary, _ = read_summary(data, size)
        self.index = self.summary.index() if self.summary else {}
        self.offsets = sorted(self.index)
        self.end = self.summary.start if self.summary else size
        self.problems: List[str] = []
        self.damaged = False
        self.order = 0
        self.unzstd = zstd_decompressor()
        # Records outside chunks carry no CRC: each is held as (start, end, what it adds)
        # until the next record that proves the walk is in step (a chunk whose CRC holds at
        # the very offset where the last held record ends, or a record the index places).
        # Reading past damage then drops the held records the damage ran through.
        self.held: List[Tuple[int, int, Callable[[], None]]] = []
        self.trusted = len(MAGIC)  # the walk is known to be in step up to here
        self.last: Optional[Tuple[int, str, int]] = None  # (start, name, end) of the last record

    def run(self) -> Scan:
        scan, pos, final = self.scan, len(MAGIC), ""
        while True:
            if pos >= self.end:
                if self.summary is None:
                    final = (f"ends at byte {pos} without a footer "
                             "(the writer did not close it: killed, or still writing?)")
                break
            try:
                pos, done = self._record(pos)
            except _Bad as bad:
                self.damaged = True
                if self.last is not None and self.last[2] == pos:
                    # the length field of the record before may be the damaged byte
                    bad = _Bad(f"{bad} (right after the {self.last[1]} record at byte "
                               f"{self.last[0]})")
                nxt, how = self._resync(pos)
                if nxt is None:
                    self._settle(None)
                    final = str(bad)
                    break
                dropped = self._settle(nxt)
                self.problems.append(f"{bad}; read on at byte {nxt} ({how})" + dropped)
                pos = nxt
                continue
            if not self.damaged:
                scan.good_bytes = pos
            if done:
                break
        self._settle(None)
        if self.summary is not None:
            scan.footer, scan.statistics = self.summary.footer, self.summary.statistics
            scan.summary_present = True
            for cid, channel in self.summary.channels.items():  # lost with a chunk, still known
                scan.channels.setdefault(cid, channel)
            for sid, schema in self.summary.schemas.items():
                scan.schemas.setdefault(sid, schema)
            if not self.damaged and not final:
                scan.good_bytes = self.size
        scan.error = "; ".join(self.problems + ([final] if final else []))
        return scan

    # -- one record ---------------------------------------------------------------------------

    def _locate(self, pos: int) -> Tuple[int, str, int]:
        """(opcode, name, body length) of the record at pos; the index's when it has one."""
        remaining = self.end - pos
        if remaining < 9:
            raise _Bad(f"cut inside a record header at byte {pos}")
        opcode, length = read_head(self.data, pos)
        want = self.index.get(pos)
        if want is not None and (opcode, length) != (want[0], want[1] - 9):
            what = "opcode" if opcode != want[0] else "length field"
            self.damaged = True
            self.problems.append(
                f"{OPCODE_NAMES[want[0]]} record at byte {pos}: its {what} is damaged "
                f"(0x{opcode:02x}, {length} bytes; the summary's index says 0x{want[0]:02x}, "
                f"{want[1] - 9} bytes): read by the index")
            opcode, length = want[0], want[1] - 9
        if want is None and opcode == Opcode.CHUNK:
            length = self._chunk_length(pos, length)
        known = opcode in OPCODE_NAMES
        if not known and opcode < 0x80:
            # 0x00 is what a crash leaves where the filesystem had not written data yet.
            raise _Bad(f"invalid record opcode 0x{opcode:02x} at byte {pos}"
                       + (" (zero-filled tail)" if opcode == 0 and length == 0 else ""))
        name = OPCODE_NAMES.get(opcode, f"0x{opcode:02x}")
        if length > remaining - 9:
            if self.summary is None:
                raise _Bad(f"{name} record at byte {pos} is cut: it needs {length} bytes, "
                           f"{remaining - 9} are left")
            raise _Bad(f"{name} record at byte {pos}: its length field is damaged ({length} "
                       f"bytes, {remaining - 9} are left before the summary)")
        i = bisect.bisect_right(self.offsets, pos)
        if i < len(self.offsets) and self.offsets[i] < pos + 9 + length:
            raise _Bad(f"{name} record at byte {pos}: its length field is damaged ({length} "
                       f"bytes would overlap the record the summary indexes at byte "
                       f"{self.offsets[i]})")
        return opcode, name, length

    def _chunk_length(self, pos: int, length: int) -> int:
        """Return a chunk's length as its own fields give it.

        A chunk's length as its own fields give it (fixed fields, compression name, the
        records' length): when the record's length field disagrees and the chunk read by
        its fields is whole (its CRC holds), the length field was the damaged byte.
        """
        data, base, room = self.data, pos + 9, self.end - pos - 9
        if room < 40:
            return length
        n = struct.unpack_from("<I", data, base + 28)[0]
        if n > 16 or 32 + n + 8 > room:
            return length
        implied = 32 + n + 8 + struct.unpack_from("<Q", data, base + 32 + n)[0]
        if implied == length or implied > room:
            return length
        try:
            chunk_records(data[base:base + implied], self.unzstd)
        except Exception:
            return length
        self.damaged = True
        self.problems.append(f"chunk record at byte {pos}: its length field is damaged "
                             f"({length} bytes; its own fields say {implied}, and its CRC "
                             "holds): read by its fields")
        return implied

    def _record(self, pos: int) -> Tuple[int, bool]:
        """Read the record at pos; (where the next one starts, whether this was the last)."""
        scan, data = self.scan, self.data
        opcode, name, length = self._locate(pos)
        body = data[pos + 9:pos + 9 + length]
        nxt = pos + 9 + length
        self.last = (pos, name, nxt)
        if opcode not in OPCODE_NAMES:  # user-defined record (0x80-0xFF): skip, as readers must
            return nxt, False
        pending: List[Tuple[int, int, bytes]] = []
        effect: Optional[Callable[[], None]] = None
        if opcode == Opcode.CHUNK:
            try:
                records = chunk_records(body, self.unzstd)
                items = list(inner_records(records))
                inner = []
                for op, start, stop in items:
                    if op == Opcode.MESSAGE:
                        pending.append(message_of(records, start, stop))
                    elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
                        inner.append(parse_body(op, records[start:stop]))
            except Exception as exc:
                self.damaged = True
                self.problems.append(f"chunk at byte {pos} is corrupt ({_exc_text(exc)}) "
                                     "and was skipped")
                return nxt, False
            self._settle(pos)  # a whole chunk where the held records end: they were in step
            self.trusted = nxt
            for record in inner:
                (scan.schemas if isinstance(record, Schema) else scan.channels)[record.id] = record
            scan.chunk_count += 1
            self._count(pending)
            return nxt, False
        else:
            try:
                record = parse_body(opcode, body)
            except Exception as exc:
                raise _Bad(f"{name} record at byte {pos} is corrupt: {_exc_text(exc)}") from None
            if isinstance(record, Message):
                pending.append((record.channel_id, record.log_time, record.data))
                effect = lambda: self._count(pending)  # noqa: E731
            elif isinstance(record, Schema):
                effect = lambda: scan.schemas.__setitem__(record.id, record)  # noqa: E731
            elif isinstance(record, Channel):
                effect = lambda: scan.channels.__setitem__(record.id, record)  # noqa: E731
            elif isinstance(record, Metadata):
                effect = lambda: scan.metadata.append(  # noqa: E731
                    (record.name, dict(record.metadata)))
            elif isinstance(record, Attachment):
                (crc,) = struct.unpack_from("<I", body, len(body) - 4)
                if crc and zlib.crc32(body[:-4]) != crc:
                    raise _Bad(f"attachment at byte {pos} is corrupt: CRC mismatch")
                effect = lambda: scan.attachments.append(record.name)  # noqa: E731
            elif isinstance(record, Statistics):
                effect = lambda: setattr(scan, "statistics", record)  # noqa: E731
            elif isinstance(record, Header) and pos != len(MAGIC):
                raise _Bad(f"second header record at byte {pos}")
            elif isinstance(record, Header):
                scan.header = record
                self.trusted = nxt
            elif isinstance(record, Footer):
                self._settle(None)
                self._footer(record, nxt)
                return nxt, True
        if effect is not None:
            if pos in self.index:  # placed by the index: in step by construction
                self._settle(pos)
                effect()
                self.trusted = nxt
            else:
                self.held.append((pos, nxt, effect))
        return nxt, False

    def _count(self, pending: List[Tuple[int, int, bytes]]) -> None:
        """Count messages of a record found whole (a chunk's messages all or none)."""
        scan = self.scan
        for channel_id, t, payload in pending:
            scan.counts[channel_id] = scan.counts.get(channel_id, 0) + 1
            scan.first_time = t if scan.first_time is None else min(scan.first_time, t)
            scan.last_time = t if scan.last_time is None else max(scan.last_time, t)
            if scan.messages is not None:
                scan.messages.append((t, self.order, channel_id, bytes(payload)))
            self.order += 1

    def _settle(self, upto: Optional[int]) -> str:
        """Apply the held records that end by `upto` and drop the rest.

        Apply the held records that end by `upto` (all of them for None) and drop the
        rest: reading goes on at `upto`, inside or before them, so their lengths were wrong.
        Returns what was dropped, for the report ("" when nothing was).
        """
        keep = [h for h in self.held if upto is None or h[1] <= upto]
        lost = self.held[len(keep):] if len(keep) < len(self.held) else []
        for _, _, effect in keep:
            effect()
        self.held = []
        if upto is not None:
            self.trusted = max(self.trusted, min(upto, keep[-1][1] if keep else upto))
        if not lost:
            return ""
        return (f" (the {len(lost)} record(s) read from byte {lost[0][0]} on were out of step "
                "and were dropped)")

    def _footer(self, record: Footer, pos: int) -> None:
        """Check a footer met by walking, as the indexed read would.

        A footer met by walking (the file had no usable summary): check what follows and
        the summary's CRC, as the indexed read would.
        """
        tail = bytes(self.data[pos:pos + len(MAGIC) + 1])
        if tail[: len(MAGIC)] != MAGIC:
            raise _Bad(f"closing magic after the footer (byte {pos}) is "
                       + ("cut" if len(tail) < len(MAGIC) else "wrong"))
        if len(tail) > len(MAGIC):
            self.damaged = True
            raise _Bad(f"{self.size - pos - len(MAGIC)} stray bytes after the closing magic")
        self.scan.footer = record
        start, footer_pos = record.summary_start, pos - _FOOTER_LEN
        if start and record.summary_crc and len(MAGIC) <= start <= footer_pos:
            if zlib.crc32(self.data[start:footer_pos + 1 + 8 + 8 + 8]) != record.summary_crc:
                self.scan.good_bytes = min(self.scan.good_bytes, start)
                raise _Bad("summary section is corrupt: CRC mismatch")
        elif start and not len(MAGIC) <= start <= footer_pos:
            raise _Bad(f"footer points to a summary at byte {start}, outside the file")

    def _resync(self, pos: int) -> Tuple[Optional[int], str]:
        """Return where reading can go on after a damaged record at pos, and how.

        Where reading can go on after a damaged record at pos, and how it was found: the
        first whole chunk after the last point known to be in step (a length field read
        before pos may be the damaged one), else the next record the summary indexes.
        """
        i = bisect.bisect_right(self.offsets, pos)
        indexed = self.offsets[i] if i < len(self.offsets) else None
        limit = self.end if indexed is None else indexed
        at = self.trusted + 1
        while True:
            at = self.data.find(b"\x06", at, limit)
            if at < 0:
                break
            if at != pos and looks_like_chunk(self.data, at, self.end, self.unzstd):
                return at, "a whole chunk, found by its CRC"
            at += 1
        if indexed is not None:
            return indexed, "the next record the summary indexes"
        return None, ""


def scan_file(f: io.BufferedReader, size: int, collect: bool = False) -> Scan:
    """Read every record of an open bag file; see the module's docstring.

    Raises nothing for damage: the Scan names it.

    :param f: the file (from layout.open_checked).
    :param size: its size in bytes.
    :param collect: keep the messages (log time, file order, channel id, data) in
        .messages.
    :return: a Scan whose .error names every damaged record ("" for an intact file).
    """
    data = file_bytes(f)
    try:
        return _Walk(data, size, collect).run()
    finally:
        data.close()
