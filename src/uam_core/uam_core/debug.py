"""Tracebacks on request: ``UAM_DEBUG=1`` turns every one-line error into the full story.

Every error a user can cause ends in one line (the command line, the node processes): right
for users, a trap for whoever debugs the code. With ``UAM_DEBUG`` set to anything but
empty or ``0`` (``UAM_TRACEBACK``, the older name, is a synonym; ``uam --debug`` sets
``UAM_DEBUG=1`` for itself and the processes it starts) the places that print that line
re-raise the exception instead, with its traceback and the exception it was raised from
(the ``from None`` of the one-line path is undone).
"""

from __future__ import annotations

import os

ENV = 'UAM_DEBUG'
SYNONYMS = (ENV, 'UAM_TRACEBACK')


def requested() -> bool:
    """Return whether tracebacks were asked for (``UAM_DEBUG`` or ``UAM_TRACEBACK``).

    :return: True if ``UAM_DEBUG`` or ``UAM_TRACEBACK`` is set to anything but empty or 0.
    """
    return any(os.environ.get(name, '').strip() not in ('', '0') for name in SYNONYMS)


def request() -> None:
    """Ask for tracebacks in this process and every process it starts from now on."""
    os.environ[ENV] = '1'


def reraise(exc: BaseException) -> None:
    """Re-raise ``exc`` with its whole chain if tracebacks were asked for, else return.

    Call it in the ``except`` clause that is about to print the one line.

    :param exc: the exception being handled.
    :raises BaseException: ``exc`` itself, when :func:`requested`.
    """
    if not requested():
        return
    link = exc
    while link is not None:  # show what `raise ... from None` hid
        link.__suppress_context__ = False
        link = link.__cause__ or link.__context__
    raise exc
