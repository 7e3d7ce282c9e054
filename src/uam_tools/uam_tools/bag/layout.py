"""The MCAP records themselves: opening a file, one record, the summary, one chunk.

Everything here works on the bytes of the file (an mmap), so that the scan can read a
record wherever the summary's indexes say it starts, whatever its own length field says.
"""

from __future__ import annotations

import io
import mmap
import os
import stat
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd,
                          Footer, Header, Message, MessageIndex, Metadata, MetadataIndex,
                          Schema, Statistics, SummaryOffset)

from .errors import _FOOTER_LEN, MAGIC, BagError, DamagedBag, PathLike, _err, _exc_text

OPCODE_NAMES = {op.value: op.name.lower() for op in Opcode}

#: The largest uncompressed chunk read (ours are 256 KiB; rosbag2's 768 KiB): a damaged size
#: field must not make the reader allocate gigabytes.
MAX_CHUNK_BYTES = 1 << 30

_U64 = struct.Struct("<Q")
_U32 = struct.Struct("<I")
_HEAD = struct.Struct("<BQ")  # opcode, length of the body
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_READERS = {
    Opcode.HEADER: Header.read, Opcode.FOOTER: Footer.read, Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read, Opcode.CHUNK: Chunk.read,
    Opcode.MESSAGE_INDEX: MessageIndex.read, Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.ATTACHMENT: Attachment.read, Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
    Opcode.STATISTICS: Statistics.read, Opcode.METADATA: Metadata.read,
    Opcode.METADATA_INDEX: MetadataIndex.read, Opcode.SUMMARY_OFFSET: SummaryOffset.read,
    Opcode.DATA_END: DataEnd.read,
}


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "is a directory, not an MCAP file"
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return f"not a regular file ({name})"
    return "not a regular file"


def open_checked(path: PathLike) -> Tuple[Path, io.BufferedReader, int]:
    """Open ``path`` for reading after checking it is a regular, non-empty MCAP file.

    :param path: the bag.
    :return: (path, binary file, size in bytes).
    :raises BagError: missing, not a regular file (a folder, a FIFO, a device: these would
        block or never end), empty, not MCAP.
    :raises DamagedBag: (a BagError) for an MCAP file without a readable header record.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise _err(p, "no such file") from None
    except OSError as exc:
        raise _err(p, f"cannot open: {_exc_text(exc)}") from None
    if not stat.S_ISREG(st.st_mode):
        raise _err(p, _kind(st.st_mode))
    try:
        # O_NONBLOCK: a path swapped for a FIFO after the check does not hang the open
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
        f = os.fdopen(fd, "rb")
    except OSError as exc:
        raise _err(p, f"cannot open: {_exc_text(exc)}") from None
    try:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise _err(p, _kind(st.st_mode))
        size = st.st_size
        if size == 0:
            raise _err(p, "empty file (0 bytes)")
        magic = f.read(len(MAGIC))
        if magic != MAGIC[: len(magic)]:
            raise _err(p, f"not an MCAP file (starts with {magic[:8]!r})")
        # From here on the file is an MCAP file (its magic says so): a damaged bag.
        if len(magic) < len(MAGIC):
            raise DamagedBag(p, size, f"MCAP file cut inside the magic (only {size} bytes)")
        head = f.read(9)
        if len(head) < 9 or head[0] != Opcode.HEADER:
            raise DamagedBag(p, size, "corrupt MCAP: no header record after the magic")
        (length,) = _U64.unpack_from(head, 1)
        if length > size - 17:
            raise DamagedBag(p, size, "corrupt MCAP: the header record is cut short")
        try:
            Header.read(ReadDataStream(io.BytesIO(f.read(length))))
        except Exception as exc:
            raise DamagedBag(p, size, f"corrupt MCAP header record: {_exc_text(exc)}") from None
        f.seek(0)
    except BaseException:
        f.close()
        raise
    return p, f, size


def file_bytes(f: io.BufferedReader) -> mmap.mmap:
    """Return the whole file, mapped read-only (the scan reads it at arbitrary offsets).

    :param f: the open file (:func:`open_checked`).
    :return: the read-only map.
    """
    return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


def parse_body(opcode: int, body: bytes):
    """Return one record's body as an mcap record object.

    :param opcode: the record's opcode.
    :param body: its body.
    :return: the record.
    :raises ValueError: (or struct.error ...) if the body is bad.
    """
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    return _READERS[opcode](stream)


def read_head(data, pos: int) -> Tuple[int, int]:
    """Return (opcode, body length) of the record at ``pos``.

    :param data: the file's bytes.
    :param pos: the record's offset.
    :return: (opcode, body length).
    """
    return _HEAD.unpack_from(data, pos)


# --------------------------------------------------------------------------------------------
# The summary section


@dataclass
class Summary:
    """The summary section of a complete file, its CRC checked."""

    footer: Footer
    start: int  # summary_start: the data section ends here
    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    statistics: Optional[Statistics] = None
    chunk_indexes: List[ChunkIndex] = field(default_factory=list)
    metadata_indexes: List[MetadataIndex] = field(default_factory=list)
    attachment_indexes: List[AttachmentIndex] = field(default_factory=list)

    def index(self) -> Dict[int, Tuple[int, int]]:
        """{offset: (opcode, whole record length)} of every record the indexes place."""
        out = {ci.chunk_start_offset: (Opcode.CHUNK, ci.chunk_length)
               for ci in self.chunk_indexes}
        out.update({mi.offset: (Opcode.METADATA, mi.length) for mi in self.metadata_indexes})
        out.update({ai.offset: (Opcode.ATTACHMENT, ai.length)
                    for ai in self.attachment_indexes})
        return out


def read_summary(data, size: int) -> Tuple[Optional[Summary], str]:
    """Return the file's summary, or None and why there is none.

    :param data: the file's bytes.
    :param size: its size.
    :return: (summary, "") of a complete file; (None, why) when there is none or it is
        unusable: why is "" when the file simply has no footer or no summary (cut short, or
        written without one), else what is wrong with it (CRC, a record, an index outside
        the file).
    """
    footer_pos = size - len(MAGIC) - _FOOTER_LEN
    if footer_pos < len(MAGIC):
        return None, ""
    raw = bytes(data[footer_pos:size])
    if raw[-len(MAGIC):] != MAGIC or raw[0] != Opcode.FOOTER or _U64.unpack_from(raw, 1)[0] != 20:
        return None, ""
    try:
        footer = parse_body(Opcode.FOOTER, raw[9:9 + 20])
    except Exception as exc:  # pragma: no cover - 20 bytes always parse
        return None, f"corrupt footer: {_exc_text(exc)}"
    start = footer.summary_start
    if not start:
        return None, ""
    if not len(MAGIC) < start <= footer_pos:
        return None, f"footer points to a summary at byte {start}, outside the file"
    if footer.summary_crc:
        covered = data[start:footer_pos + 1 + 8 + 8 + 8]
        if zlib.crc32(covered) != footer.summary_crc:
            return None, "summary section is corrupt: CRC mismatch"
    summary = Summary(footer=footer, start=start)
    pos = start
    while pos < footer_pos:
        if footer_pos - pos < 9:
            return None, f"summary record at byte {pos} is cut"
        opcode, length = read_head(data, pos)
        if length > footer_pos - pos - 9:
            return None, f"summary record at byte {pos} runs past the footer"
        if opcode in OPCODE_NAMES:
            try:
                record = parse_body(opcode, bytes(data[pos + 9:pos + 9 + length]))
            except Exception as exc:
                return None, f"summary record at byte {pos} is corrupt: {_exc_text(exc)}"
            _keep(summary, record)
        pos += 9 + length
    for ci in summary.chunk_indexes:
        if not len(MAGIC) < ci.chunk_start_offset < start or \
                ci.chunk_start_offset + ci.chunk_length > start:
            return None, f"chunk index points outside the data section ({ci.chunk_start_offset})"
    return summary, ""


def _keep(summary: Summary, record) -> None:
    if isinstance(record, Schema):
        summary.schemas[record.id] = record
    elif isinstance(record, Channel):
        summary.channels[record.id] = record
    elif isinstance(record, Statistics):
        summary.statistics = record
    elif isinstance(record, ChunkIndex):
        summary.chunk_indexes.append(record)
    elif isinstance(record, MetadataIndex):
        summary.metadata_indexes.append(record)
    elif isinstance(record, AttachmentIndex):
        summary.attachment_indexes.append(record)


# --------------------------------------------------------------------------------------------
# Chunks


def zstd_decompressor():
    """Return one zstd decompressor to reuse over the chunks of a file.

    One zstd decompressor to reuse over the chunks of a file (None without zstandard:
    then each zstd chunk makes its own, and fails with an ImportError noted as damage).
    """
    try:
        import zstandard
    except ImportError:  # pragma: no cover - a dependency of mcap's zstd support
        return None
    return zstandard.ZstdDecompressor()


def chunk_records(body, unzstd=None) -> bytes:
    """Return the records inside a chunk, decompressed and their CRC checked.

    :param body: the chunk record's body (after opcode and length).
    :param unzstd: a zstd decompressor to reuse (:func:`zstd_decompressor`).
    :return: the uncompressed bytes.
    :raises ValueError: (or a zstd/lz4 error) when the chunk is corrupt.
    """
    # start(8) end(8) uncompressed size(8) crc(4) compression(4 + n) records(8 + m)
    if len(body) < 40:
        raise ValueError("chunk record too short")
    size = _U64.unpack_from(body, 16)[0]
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"uncompressed size {size} is past {MAX_CHUNK_BYTES} bytes")
    crc = _U32.unpack_from(body, 24)[0]
    n = _U32.unpack_from(body, 28)[0]
    if n > 16 or 32 + n + 8 > len(body):
        raise ValueError("bad compression field")
    compression = bytes(body[32:32 + n]).decode("ascii", "replace")
    off = 32 + n
    rec_len = _U64.unpack_from(body, off)[0]
    if off + 8 + rec_len != len(body):
        raise ValueError(f"records field of {rec_len} bytes does not fill the chunk")
    records = bytes(body[off + 8:])
    if compression == "zstd":
        import zstandard
        if unzstd is None:
            unzstd = zstandard.ZstdDecompressor()
        # the frame's own content size (-1: not given) decides what zstd allocates
        declared = zstandard.frame_content_size(records)
        if declared not in (-1, size):
            raise ValueError(f"the zstd frame holds {declared} bytes, the chunk says {size}")
        records = unzstd.decompress(records, max_output_size=size)
    elif compression == "lz4":
        import lz4.frame
        records = lz4.frame.decompress(records)
    elif compression:
        raise ValueError(f"unknown compression {compression!r}")
    if len(records) != size:
        raise ValueError(f"{len(records)} bytes uncompressed, the chunk says {size}")
    if crc and zlib.crc32(records) != crc:  # 0: the writer did not compute one
        raise ValueError("CRC mismatch")
    return records


def inner_records(records: bytes) -> Iterator[Tuple[int, int, int]]:
    """Yield (opcode, body start, body end) of each record in a chunk's uncompressed bytes.

    :param records: the bytes (:func:`chunk_records`).
    :raises ValueError: when one runs past the end.
    """
    pos, end = 0, len(records)
    while pos < end:
        if end - pos < 9:
            raise ValueError("a record inside the chunk is cut")
        op, length = _HEAD.unpack_from(records, pos)
        start = pos + 9
        pos = start + length
        if pos > end:
            raise ValueError("a record inside the chunk runs past its end")
        yield op, start, pos


def message_of(records: bytes, start: int, end: int) -> Tuple[int, int, bytes]:
    """Return (channel id, log time, data) of the message record body at [start, end).

    :param records: a chunk's uncompressed bytes; ``start``, ``end`` the body's offsets.
    :return: (channel id, log time [ns], data).
    """
    cid, _, log_time, _ = _MSG_HEAD.unpack_from(records, start)
    return cid, log_time, records[start + 22:end]


def looks_like_chunk(data, pos: int, end: int, unzstd=None) -> bool:
    """Return whether a whole, intact chunk record starts at ``pos``.

    Its CRC, when it has one, is what makes this safe; without one its inner records must
    all fit.

    :param data: the file's bytes; ``pos`` the offset; ``end`` where the data section ends.
    :param unzstd: a zstd decompressor to reuse.
    :return: True for a whole, intact chunk.
    """
    if end - pos < 9 + 40 or data[pos] != Opcode.CHUNK:
        return False
    length = _U64.unpack_from(data, pos + 1)[0]
    if not 40 <= length <= end - pos - 9:
        return False
    # The fixed fields first (cheap, no copy): a random 0x06 byte fails here.
    base = pos + 9
    n = _U32.unpack_from(data, base + 28)[0]
    if n > 16 or 32 + n + 8 > length or _U64.unpack_from(data, base + 16)[0] > MAX_CHUNK_BYTES:
        return False
    if bytes(data[base + 32:base + 32 + n]) not in (b"", b"zstd", b"lz4"):
        return False
    if 32 + n + 8 + _U64.unpack_from(data, base + 32 + n)[0] != length:
        return False
    try:
        records = chunk_records(data[base:base + length], unzstd)
        for _ in inner_records(records):
            pass
    except Exception:
        return False
    return True


def check_chunk_bytes(err_path, offset: int, body, unzstd=None) -> bytes:
    """Return :func:`chunk_records`, with a BagError naming the file and the chunk's offset.

    :param err_path: the file, for the message.
    :param offset: the chunk's offset.
    :param body: the chunk record's body; ``unzstd`` a zstd decompressor to reuse.
    :return: the uncompressed bytes.
    :raises BagError: when the chunk is corrupt.
    """
    try:
        return chunk_records(body, unzstd)
    except Exception as exc:
        raise BagError(f"{err_path}: corrupt chunk at byte {offset}: {_exc_text(exc)}") from None
