"""The one exception of uam_tools.bag, and the constants of the file layout."""

from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version
from typing import Any, Union

PathLike = Union[str, "os.PathLike[str]"]

#: Uncompressed bytes of messages per chunk.  rosbag2 uses mcap's 768 KiB default; smaller
#: chunks compress a little worse but a writer killed mid-chunk loses less.
DEFAULT_CHUNK_SIZE = 256 * 1024

ROS_DISTRO = "jazzy"
#: rosbag2 BagMetadata version written by Jazzy (QoS policies as names, QoS as YAML lists).
METADATA_VERSION = 9

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc

try:
    _MCAP_VERSION = version("mcap")
except PackageNotFoundError:  # pragma: no cover - mcap always has metadata when installed
    _MCAP_VERSION = "unknown"
#: Header "library" field: free-form, only for debugging who wrote a file.
LIBRARY = f"uam_tools.bag (mcap-python {_MCAP_VERSION})"


class BagError(Exception):
    """A bag could not be written or read. The message is one line naming the file."""

    def __init__(self, message: str):
        # One line, always: these messages end up in CLI output and run reports.
        super().__init__(" ".join(str(message).split()))


class DamagedBag(BagError):
    """An MCAP file damaged before its first record: nothing in it can be recovered.

    Its first bytes are MCAP's magic (or the start of it) but the file is cut inside the
    magic or the header record, or that record is corrupt: a damaged bag, which
    ``uam bag check`` reports as such (exit 1), not a file that is not a bag (exit 2).

    :param path: the file.
    :param size: its size [bytes].
    :param reason: what is wrong (one line, without the path).
    """

    def __init__(self, path: Any, size: int, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.size, self.reason = str(path), int(size), " ".join(reason.split())


def _err(path: Any, what: str) -> BagError:
    return BagError(f"{path}: {what}")


def _exc_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
