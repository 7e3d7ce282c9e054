"""check() and info(): what a bag holds, as one scan (check) or from its summary (info)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Dict, List, Optional, Tuple

from mcap.opcode import Opcode

from .errors import BagError, DamagedBag, PathLike, _err, _exc_text
from .layout import file_bytes, open_checked, parse_body, read_summary
from .qos import load_yaml
from .scan import Scan, scan_file


@dataclass
class CheckReport:
    """What :func:`check` found.

    ``readable``: the file is complete and intact (footer, summary consistent with the data, every
    record and CRC good), as ``ros2 bag`` needs it. Otherwise ``error`` says what is wrong (one
    line, every damaged record) and the counts are what can be recovered: every record that is
    whole, those after a damaged one too (see uam_tools.bag.scan).
    """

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
        """The report as a plain dict (for JSON)."""
        return asdict(self)

    @classmethod
    def nothing_recovered(cls, damaged: DamagedBag) -> "CheckReport":
        """Return the report of an MCAP file damaged before its first record.

        :param damaged: what :func:`check` raised for it.
        :return: a report of no message, not readable, with the damage as its error.
        """
        return cls(path=damaged.path, size_bytes=damaged.size, readable=False,
                   summary_present=False, rosbag2_metadata_present=False, topics={},
                   messages={}, message_count=0, first_log_time_ns=None,
                   last_log_time_ns=None, good_bytes=0, chunk_count=0, metadata={},
                   attachments=[], error=damaged.reason)


def topic_names(scan: Scan) -> Tuple[Dict[str, str], Dict[str, int]]:
    """Return the topics and message counts of a scan.

    :param scan: the scan of a file (uam_tools.bag.scan).
    :return: ({topic: msgtype}, {topic: messages}); messages of a channel whose record was
        lost count under ``<channel N>``.
    """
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

    :param path: the bag.
    :return: what it holds and what of it is damaged.
    :raises BagError: only when there is nothing to check: missing path, not a regular file
        (directory, FIFO, device), empty file, not MCAP (bad magic).
    :raises DamagedBag: (a BagError) for an MCAP file cut or corrupt before its first record
        (:meth:`CheckReport.nothing_recovered` reports it).
    """
    p, f, size = open_checked(path)
    try:
        scan = scan_file(f, size)
    except BagError:
        raise
    except Exception as exc:  # pragma: no cover - the scan converts damage itself
        raise _err(p, f"cannot check: {_exc_text(exc)}") from None
    finally:
        f.close()
    topics, counts = topic_names(scan)
    error = scan.error
    if not error and not scan.summary_present:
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
        summary_present=scan.summary_present,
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


def _indexed_metadata(data, summary) -> Tuple[Dict[str, Dict[str, str]], List[str]]:
    """Return the metadata records where the summary's index places them.

    The metadata records where the summary's index places them, read with the index's
    length (a damaged length field of the record itself does not matter).
    """
    out: Dict[str, Dict[str, str]] = {}
    problems = []
    for mi in sorted(summary.metadata_indexes, key=lambda m: m.offset):
        try:
            record = parse_body(Opcode.METADATA, bytes(data[mi.offset + 9:mi.offset + mi.length]))
        except Exception as exc:
            problems.append(f"metadata record {mi.name!r} at byte {mi.offset} is corrupt: "
                            f"{_exc_text(exc)}")
            continue
        out[record.name] = dict(record.metadata)
    return out, problems


def info(path: PathLike) -> Dict[str, Any]:
    """Return what a bag holds, like ``ros2 bag info``.

    Uses the summary (counts are its statistics; metadata records are read where its index
    places them); a file without a usable one (cut short) is scanned record by record and
    the numbers are those of the recoverable messages (``summary_present`` False, ``error``
    says why).

    :param path: the bag.
    :return: a dict with ``path``, ``size_bytes``, ``profile``, ``library``,
        ``summary_present``, ``topics`` (``{topic: {"type", "count", "qos", "type_hash"}}``),
        ``types``, ``message_count``, ``start_ns``, ``end_ns``, ``duration_ns``,
        ``chunk_count``, ``metadata`` (``{name: {k: v}}``, ``rosbag2`` included; the last
        record of a name wins), ``rosbag2`` (its serialized_metadata, parsed), ``attachments``
        (names) and ``error``.
    :raises BagError: as :func:`check` does (DamagedBag for a file cut inside its header).
    """
    p, f, size = open_checked(path)
    try:
        data = file_bytes(f)
        try:
            summary, error = read_summary(data, size)
            if summary is not None and summary.statistics is not None:
                header = parse_body(Opcode.HEADER, bytes(data[17:17 + int.from_bytes(
                    data[9:17], "little")]))
                metadata, problems = _indexed_metadata(data, summary)
                error = "; ".join(problems)
                stats = summary.statistics
                channels, schemas = summary.channels, summary.schemas
                counts = {channels[cid].topic: n
                          for cid, n in stats.channel_message_counts.items() if cid in channels}
                total = stats.message_count
                start, end = ((stats.message_start_time, stats.message_end_time) if total
                              else (None, None))
                chunk_count = len(summary.chunk_indexes)
                attachments = [a.name for a in summary.attachment_indexes]
                present = True
            else:
                scan = scan_file(f, size)
                header = scan.header
                metadata = dict(scan.metadata)
                channels, schemas = scan.channels, scan.schemas
                _, counts = topic_names(scan)
                total = sum(counts.values())
                start, end = scan.first_time, scan.last_time
                chunk_count = scan.chunk_count
                attachments = scan.attachments
                present = False
                error = error or scan.error or "no summary section"
        finally:
            data.close()
    except BagError:
        raise
    except Exception as exc:
        raise _err(p, f"cannot read: {_exc_text(exc)}") from None
    finally:
        f.close()

    topics: Dict[str, Dict[str, Any]] = {}
    for channel in sorted(channels.values(), key=lambda c: c.id):
        schema = schemas.get(channel.schema_id)
        topics[channel.topic] = {
            "type": schema.name if schema is not None else "",
            "count": counts.get(channel.topic, 0),
            "qos": load_yaml(channel.metadata.get("offered_qos_profiles", "") or "[]"),
            "type_hash": channel.metadata.get("topic_type_hash", ""),
        }
    rosbag2 = None
    text = metadata.get("rosbag2", {}).get("serialized_metadata")
    if text:
        rosbag2 = load_yaml(text)
        if rosbag2 is None:
            raise _err(p, "rosbag2 metadata is not YAML (or past the bounds of a YAML "
                          "parameter file)")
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
