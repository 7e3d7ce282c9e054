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
    """A finite number > 0 (durations, rates, factors)."""
    value = _number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f'{text}: must be > 0')
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0 (waits)."""
    value = _number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f'{text}: must be >= 0')
    return value


def count(text: str) -> int:
    """A whole number >= 1 (how many runs or workers at once)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text}: must be >= 1')
    return value
