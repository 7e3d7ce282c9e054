"""The progress of a sweep on stderr.

Progress of a sweep on stderr: a bar with the ETA on a terminal, a plain line per
finished run otherwise (logs, CI).
"""

from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    if s >= 3600:
        return f'{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}'
    return f'{s // 60}:{s % 60:02d}'


class SweepProgress:
    """Counts finished runs of `total` (of which `already` were done before this start)."""

    WIDTH = 30

    def __init__(self, total: int, already: int = 0, stream=None, enabled: bool = True):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = self.stream.isatty()
        self.total, self.done, self.already = total, already, already
        self.counts = {'ok': 0, 'diverged': 0, 'failed': 0}
        self.start = time.monotonic()

    def eta(self) -> float | None:
        """Seconds left, from the pace of the runs finished since this start (None: unknown)."""
        ran = self.done - self.already
        if ran <= 0:
            return None
        return (time.monotonic() - self.start) / ran * (self.total - self.done)

    def update(self, row: dict) -> None:
        """Count one more finished run.

        :param row: its results row.
        """
        self.done += 1
        self.counts[row['status']] = self.counts.get(row['status'], 0) + 1
        if not self.enabled:
            return
        eta = self.eta()
        left = f'ETA {_clock(eta)}' if eta is not None else 'ETA --:--'
        tally = ', '.join(f'{n} {k}' for k, n in self.counts.items() if n)
        if self.tty:
            fill = int(self.WIDTH * self.done / max(self.total, 1))
            bar = '#' * fill + '-' * (self.WIDTH - fill)
            self.stream.write(f'\rsweep [{bar}] {self.done}/{self.total} ({tally}) {left} ')
        else:
            metric = row.get('pos_rmse')
            m = f' pos_rmse={metric:.4g}' if isinstance(metric, float) else ''
            why = f' ({row["reason"]})' if row.get('reason') else ''
            self.stream.write(f'sweep: {self.done}/{self.total} {row["run_id"]} '
                              f'{row["scenario"]}/{row["controller"]} {row["status"]}{m}'
                              f'{why}; {left}\n')
        self.stream.flush()

    def finish(self) -> None:
        """End the progress line."""
        if self.enabled and self.tty and self.done > self.already:
            self.stream.write('\n')
            self.stream.flush()
