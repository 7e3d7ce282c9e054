"""ROS_DOMAIN_IDs for runs: one no other run on this machine holds, by a lock file per id."""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
import time
from pathlib import Path

from .processes import GraphError


class DomainLease:
    """A ROS_DOMAIN_ID held for the lifetime of this object (a lock file per id)."""

    LOCK_DIR = Path(tempfile.gettempdir()) / 'uam-domain-locks'

    def __init__(self, domain_id: int, fd=None):
        self.domain_id = domain_id
        self._fd = fd

    def close(self) -> None:
        """Release the domain id (its lock file is closed)."""
        if self._fd is not None:
            self._fd.close()
            self._fd = None

    def __enter__(self):
        """Return the lease (a context manager that releases it)."""
        return self

    def __exit__(self, *exc):
        """Release the domain id."""
        self.close()


def allocate_domain_id(low: int = 1, high: int = 100) -> DomainLease:
    """Return a domain id no other user of this function on this machine holds.

    Candidates in random order; each is claimed with a non-blocking flock on
    /tmp/uam-domain-locks/<id>.lock, released when the lease is closed or the process ends.
    0 (every stray ROS process's default) is never used.

    :param low: the lowest id tried; ``high`` the highest.
    :return: the lease (``domain_id``; a context manager that releases it).
    :raises GraphError: when every id of the range is held.
    """
    DomainLease.LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(range(low, high + 1))
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    for i in ids:
        fd = open(DomainLease.LOCK_DIR / f'{i}.lock', 'w')
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fd.close()
            continue
        fd.write(f'{os.getpid()}\n')
        fd.flush()
        return DomainLease(i, fd)
    raise GraphError(f'no free ROS_DOMAIN_ID in {low}..{high} (all locked in '
                     f'{DomainLease.LOCK_DIR})')
