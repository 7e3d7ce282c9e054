"""The argparse types of the `uam` options.

argparse types for the `uam` options: a bad number is a one-line usage error that names
the option (argparse adds its name), never a traceback later in the run.
"""

from __future__ import annotations

import argparse
import math


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text} is not a finite number')
    return value


def positive(text: str) -> float:
    """Return a finite number > 0 of an option (argparse type: durations, rates, factors).

    :param text: the option's text.
    :return: the number.
    :raises argparse.ArgumentTypeError: for anything else (a usage error, exit 2).
    """
    value = _number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f'{text}: must be > 0')
    return value


def non_negative(text: str) -> float:
    """Return a finite number >= 0 of an option (argparse type: waits).

    :param text: the option's text.
    :return: the number.
    :raises argparse.ArgumentTypeError: for anything else (a usage error, exit 2).
    """
    value = _number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f'{text}: must be >= 0')
    return value


def _whole(text: str, low: int, high: int | None, not_whole: str, out_of_range: str) -> int:
    """Return `text` as an int in [low, high] (high None: no bound), else the given error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(not_whole) from None
    if value < low or (high is not None and value > high):
        raise argparse.ArgumentTypeError(out_of_range)
    return value


def count(text: str) -> int:
    """Return a whole number >= 1 of an option (argparse type: runs or workers at once).

    :param text: the option's text.
    :return: the number.
    :raises argparse.ArgumentTypeError: for anything else (a usage error, exit 2).
    """
    return _whole(text, 1, None, f'{text!r} is not a whole number', f'{text}: must be >= 1')


def tcp_port(text: str) -> int:
    """Return the TCP port number of an option (argparse type): 0 (any free one) to 65535.

    :param text: the option's text.
    :return: the port.
    :raises argparse.ArgumentTypeError: for anything else (a usage error, exit 2).
    """
    return _whole(text, 0, 65535, f'{text}: not a port number', f'{text}: a port is 0 to 65535')
