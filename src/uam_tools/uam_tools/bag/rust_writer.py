"""The MCAP writer of foxglove-sdk (Rust) behind the methods of mcap's Writer that BagWriter calls.

Why: a recorder writes every message of a run, about 12 a tick at 1 kHz. mcap-python builds
each Message record from Python (a dataclass, a dozen small writes into a BytesIO, the
index bookkeeping): about 7-15 us a message on this machine, the largest part of the
recorder's CPU. foxglove-sdk, from the makers of MCAP and already the live view's library,
writes the same records in Rust, about 3-5x cheaper a message. The file is the same layout:
chunked, zstd or lz4, message and chunk indexes, statistics, summary offsets, CRCs, the
``ros2`` profile, the channels' metadata and schemas that rosbag2 writes.

What differs from mcap-python, and why it does not matter to a bag of ours:

- the Header's library field names foxglove-sdk (free-form, for debugging only);
- a message's publish time is its log time (the SDK has one time per message; the recorder
  files both under the message's sim-time stamp) - :meth:`add_message` refuses anything else;
- its sequence numbers are the SDK's own per channel, 1, 2, 3 ..., which is what BagWriter
  writes (its per-topic count + 1);
- a channel is written with its first message, so a topic that never had a message has no
  Channel record (the rosbag2 metadata record still lists it with 0 messages, as rosbag2's
  metadata.yaml does).
"""

from __future__ import annotations

from typing import Callable, Dict, Mapping

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

_COMPRESSION = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}


class RustMcapWriter:
    """The subset of ``mcap.writer.Writer`` that BagWriter uses, over foxglove-sdk.

    :param sink: a binary file object with ``write``, ``seek`` and ``flush``.
    :param chunk_size: uncompressed bytes per chunk.
    :param compression: ``"zstd"``, ``"lz4"`` or ``"none"``.
    :raises KeyError: an unknown compression (BagWriter checks it first).
    """

    def __init__(self, sink, *, chunk_size: int, compression: str):
        self._context = foxglove.Context()  # this file's channels only, no other sink
        self._schemas: Dict[int, foxglove.Schema] = {}
        self._logs: Dict[int, Callable[..., None]] = {}
        self._channels = []  # keeps the Channel objects alive
        # compression_threads=0: compress in the calling thread; by default zstd would
        # start a thread per core, and the recorder's second core is the graph's.
        options = MCAPWriteOptions(profile="ros2", chunk_size=chunk_size,
                                   compression=_COMPRESSION[compression],
                                   compression_threads=0)
        self._writer = foxglove.open_mcap(sink, context=self._context, writer_options=options)

    def start(self, profile: str = "", library: str = "") -> None:
        """Nothing to do: the SDK writes the Header (profile ``ros2``) when it opens the file."""

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Remember a schema; it is written with the first message of a channel using it.

        :return: the schema's id.
        """
        schema_id = len(self._schemas) + 1
        self._schemas[schema_id] = foxglove.Schema(name=name, encoding=encoding, data=data)
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str]) -> int:
        """Create the channel of `topic`.

        :return: the channel's id (BagWriter's own numbering).
        """
        channel = foxglove.Channel(topic, message_encoding=message_encoding,
                                   schema=self._schemas[schema_id], metadata=dict(metadata),
                                   context=self._context)
        self._channels.append(channel)
        channel_id = len(self._channels)
        self._logs[channel_id] = channel.log
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """Write one message at `log_time` (ns).

        :raises ValueError: `publish_time` differs from `log_time` (the SDK has one time).
        """
        if publish_time != log_time:
            raise ValueError("this writer files a message under one time: publish_time "
                             f"{publish_time} != log_time {log_time}")
        self._logs[channel_id](data, log_time=log_time)

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """Write a Metadata record now."""
        self._writer.write_metadata(name, data)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        """Write an Attachment record now."""
        self._writer.attach(log_time=log_time, create_time=create_time, name=name,
                            media_type=media_type, data=data)

    def flush(self) -> None:
        """End the chunk being filled and hand it to the sink."""
        self._writer.flush()

    def finish(self) -> None:
        """Write the summary and footer; the file is complete."""
        self._writer.close()
        for channel in self._channels:
            channel.close()
