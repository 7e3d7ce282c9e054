"""BagWriter: one MCAP file in the rosbag2 layout (what ``ros2 bag record -s mcap`` writes)."""

from __future__ import annotations

import io
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Union

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as _McapWriter

from .errors import (LIBRARY, METADATA_VERSION, ROS_DISTRO, DEFAULT_CHUNK_SIZE, BagError,
                     PathLike, _err, _exc_text)
from .qos import _dump_yaml, _qos_profile
from .types import _known_type, msgdef, type_hash, typestore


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

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._raw.seek(offset, whence)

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
    in the file even if the writer never closes.  ``engine``: ``"python"`` (mcap-python, the
    default) or ``"rust"`` (foxglove-sdk's writer, 3-5x cheaper a message, for recorders; a
    message's publish time must equal its log time, see :mod:`.rust_writer`).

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
        engine: str = "python",
    ):
        self.path = Path(path)
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise _err(self.path, f"chunk_size must be a positive int, not {chunk_size!r}")
        key = compression.lower() if isinstance(compression, str) else compression
        if key not in _COMPRESSION:
            raise _err(self.path, f"compression {compression!r} is not 'zstd', 'lz4' or 'none'")
        if metadata is not None and not isinstance(metadata, Mapping):
            raise _err(self.path, "metadata must be a dict {name: {str: str}}")
        if engine not in ("python", "rust"):
            raise _err(self.path, f"engine {engine!r} is not 'python' or 'rust'")
        self._one_time = engine == "rust"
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
            if engine == "rust":
                from .rust_writer import RustMcapWriter
                self._writer = RustMcapWriter(_UnbufferedSink(self._file), chunk_size=chunk_size,
                                              compression=key or "none")
            else:
                self._writer = _McapWriter(
                    _UnbufferedSink(self._file),
                    chunk_size=chunk_size,
                    compression=_COMPRESSION[key],
                    # Everything rosbag2's defaults write: message indexes (ros2 bag play
                    # reads in log-time order only when they exist), chunk/metadata/attachment
                    # indexes, statistics (ros2 bag info's counts), repeated schemas/channels,
                    # summary offsets and CRCs.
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
        """Return the writer (a context manager that closes the bag)."""
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Close even after an exception: what was written stays a complete, indexed file.
        """Close the bag (also after an exception: what was written is kept)."""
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
        """Declare a topic, its type and its QoS.

        Adding the same topic again with the same type and QoS does nothing.

        :param topic: the topic, absolute (e.g. ``/uam/odom``).
        :param msgtype: its type (``pkg/msg/Type``).
        :param qos: the publisher's QoS (``None``: :data:`DEFAULT_QOS`).
        :raises BagError: for a bad name, type or QoS, or the topic declared before with another
            type or QoS.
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
        """Append one serialized message.

        :param topic: a declared topic.
        :param cdr_bytes: the message, serialized (CDR).
        :param log_time_ns: when it was received [ns] (rosbag2's recv_timestamp, the time
            ``ros2 bag play`` replays by).
        :param publish_time_ns: when it was sent [ns] (default: the log time).
        :raises BagError: for an undeclared topic, a bad time, data that is not CDR or a
            closed writer.
        """
        with self._lock:
            entry = self._topics.get(topic)
            # The checks of every message, in their cheapest form (a recorder writes about
            # 12 000 messages a second); :meth:`_refuse` says what is wrong.
            if (self._closed or entry is None
                    or type(log_time_ns) is not int or not 0 <= log_time_ns < _U64
                    or not (publish_time_ns is None
                            or (type(publish_time_ns) is int and 0 <= publish_time_ns < _U64))
                    or not isinstance(cdr_bytes, (bytes, bytearray, memoryview))
                    or (self._one_time and publish_time_ns is not None
                        and publish_time_ns != log_time_ns)):
                self._refuse(topic, entry, cdr_bytes, log_time_ns, publish_time_ns)
            data = bytes(cdr_bytes)
            if len(data) < 4 or data[0] != 0 or data[1] > 3:
                raise _err(self.path, f"{topic}: data is not CDR (no encapsulation header)")
            log_time = log_time_ns
            count = entry.count + 1
            try:
                self._writer.add_message(
                    channel_id=entry.channel_id,
                    log_time=log_time,
                    data=data,
                    publish_time=log_time if publish_time_ns is None else publish_time_ns,
                    # Per-topic counter, like a publisher's sequence number; 0 means unset in
                    # MCAP, so the first message is 1.
                    sequence=count % (1 << 32),
                )
            except Exception as exc:
                raise _err(self.path, f"cannot write to {topic}: {_exc_text(exc)}") from None
            entry.count = count
            if self._start is None:
                self._start = self._end = log_time
            elif log_time < self._start:
                self._start = log_time
            elif log_time > self._end:
                self._end = log_time

    def _refuse(self, topic, entry, cdr_bytes, log_time_ns, publish_time_ns) -> None:
        """Raise the BagError that says why :meth:`write` cannot take this message."""
        self._check_open()
        if entry is None:
            raise _err(self.path, f"topic {topic!r} was not added (call add_topic first)")
        if not isinstance(cdr_bytes, (bytes, bytearray, memoryview)):
            raise _err(self.path, f"{topic}: data must be bytes, not "
                                  f"{type(cdr_bytes).__name__}")
        try:
            _check_time("log_time_ns", log_time_ns)
            if publish_time_ns is not None:
                _check_time("publish_time_ns", publish_time_ns)
        except BagError as exc:
            raise _err(self.path, f"{topic}: {exc}") from None
        raise _err(self.path, f"{topic}: publish_time_ns {publish_time_ns} != log_time_ns "
                              f"{log_time_ns}: engine 'rust' files a message under one time")

    def write_msg(self, topic: str, msg: Any, log_time_ns: int,
                  publish_time_ns: Optional[int] = None) -> None:
        """Serialize a rosbags message object and write it (:meth:`write`).

        :param topic: a declared topic.
        :param msg: the message (``typestore().types[msgtype](...)``).
        :param log_time_ns: when it was received [ns]; ``publish_time_ns`` when it was sent.
        :raises BagError: as :meth:`write`, or for a message that cannot be serialized.
        """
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
        """Write an MCAP Metadata record ``name`` now.

        :param name: the record's name (not ``rosbag2``, which :meth:`close` writes).
        :param data: its {str: str}.
        :raises BagError: for a bad name or data.
        """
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
        """Write an MCAP Attachment (e.g. the scenario YAML, ``media_type="text/yaml"``).

        :param name: its name.
        :param data: its bytes.
        :param media_type: its media type.
        :param log_time_ns: its time [ns] (default: now).
        :raises BagError: for a bad name or time.
        """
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
        """End the chunk being filled and hand it to the OS.

        A kill after this loses nothing written before it. Each call costs a (small)
        chunk: call it at most about once a second.
        """
        with self._lock:
            self._check_open()
            try:
                self._writer.flush()
            except Exception as exc:
                raise _err(self.path, f"cannot flush: {_exc_text(exc)}") from None

    def rosbag2_metadata(self) -> Dict[str, Any]:
        """Return rosbag2's BagMetadata for what was written so far.

        rosbag2's BagMetadata for what was written so far, as the dict that :meth:`close`
        serializes into the ``rosbag2`` Metadata record.
        """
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

        Idempotent.
        """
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
