"""Write and read MCAP files in the rosbag2 layout, without ROS.

The files this module writes are what ``ros2 bag record -s mcap`` (rosbag2_storage_mcap,
ROS 2 Jazzy) writes, so ``ros2 bag info FILE.mcap`` and ``ros2 bag play FILE.mcap`` accept
them, and so do Foxglove, ``mcap``, rosbags and mcap-ros2-support.  Pure Python: mcap for
the container, rosbags for message definitions and CDR; rclpy is never imported.

What a file holds, as rosbag2_storage_mcap does it:

* Header: profile ``ros2``.
* One Schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, the definition
  text of the type and all its dependencies in rosbag2's layout (:func:`msgdef`).
* One Channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles`` (YAML
  text, metadata version 9 style) and ``topic_type_hash`` (``RIHS01_...``).
* Messages with log time (receive time) and publish time in nanoseconds, in zstd-compressed
  chunks, each followed by its message indexes.
* At close: a Metadata record ``rosbag2`` whose ``serialized_metadata`` is rosbag2's
  BagMetadata YAML (version 9), then the summary: schemas, channels, statistics, chunk,
  metadata and attachment indexes, summary offsets, footer.

A file cut short (the writer killed with SIGKILL, a full disk) has no summary: :func:`check`
and ``read_messages(..., recover=True)`` read it record by record and keep every whole
record.  Only whole chunks are kept, which is why the default chunk is small (256 KiB of
uncompressed messages): a kill loses at most the chunk being filled.  A damaged record
costs only itself: reading goes on where the summary's indexes place the next record, or
at the next whole chunk (uam_tools.bag.scan).

Modules: errors (BagError, layout constants), types (typestore, definitions, hashes, CDR),
qos (QoS and rosbag2's metadata YAML), writer (BagWriter), layout (records, summary,
chunks), scan (the record-by-record read), report (check, info), reader (BagReader).

Public API::

    BagWriter(path, *, chunk_size=DEFAULT_CHUNK_SIZE, compression="zstd",
              metadata=None, overwrite=False)
        .add_topic(topic, msgtype, qos=None)
        .write(topic, cdr_bytes, log_time_ns, publish_time_ns=None)
        .write_msg(topic, msg, log_time_ns, publish_time_ns=None)
        .add_metadata(name, {str: str}) / .add_attachment(name, data, media_type=...)
        .counts() -> {topic: n} / .flush() / .close()      (also a context manager)
    BagReader(path, *, recover=False)
        .topics -> {topic: msgtype} / .summary_present / .close()
        .messages(topics=None) -> iter of (topic, msgtype, log_time_ns, cdr_bytes)
        .chunk_messages(topics=None)   the same in file order, fast (complete files)
    read_messages(path, topics=None, *, recover=False)   same tuples, log-time order
    deserialize(msgtype, cdr_bytes) -> rosbags message object
    info(path) -> dict          check(path) -> CheckReport
    typestore() -> rosbags Jazzy typestore    msgdef(msgtype) -> str    type_hash(msgtype) -> str
    BagError                    the only exception the public functions raise
    DamagedBag                  the BagError of an MCAP file damaged before its first record

Every public function raises :class:`BagError` (one line naming the file and what is wrong)
instead of letting an mcap, zstd or rosbags exception escape.
"""

from .errors import (DEFAULT_CHUNK_SIZE, LIBRARY, MAGIC, METADATA_VERSION, ROS_DISTRO, BagError,
                     DamagedBag)
from .qos import DEFAULT_QOS
from .reader import BagReader, read_messages
from .report import CheckReport, check, info
from .types import deserialize, msgdef, type_hash, typestore
from .writer import BagWriter

__all__ = [
    "BagError",
    "BagReader",
    "BagWriter",
    "CheckReport",
    "DamagedBag",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_QOS",
    "LIBRARY",
    "MAGIC",
    "METADATA_VERSION",
    "ROS_DISTRO",
    "check",
    "deserialize",
    "info",
    "msgdef",
    "read_messages",
    "type_hash",
    "typestore",
]
