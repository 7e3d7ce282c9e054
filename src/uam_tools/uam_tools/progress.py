"""The progress line of a graph run, from the sim node's ``@progress`` lines on stdout."""

from __future__ import annotations

import sys
import threading
import time


class GraphProgress:
    """Reads the sim node's stdout; renders sim time and real-time factor on stderr."""

    def __init__(self, stream, show: bool):
        self.t = 0.0
        self.duration = 0.0
        self.wall = 0.0
        self.show = show
        self.tty = sys.stderr.isatty()
        self._last_print = 0.0
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for raw in iter(stream.readline, b''):
            parts = raw.decode(errors='replace').split()
            if len(parts) == 4 and parts[0] == '@progress':
                try:
                    self.t, self.duration, self.wall = map(float, parts[1:])
                except ValueError:
                    continue
                self._render()

    def _render(self, final: bool = False) -> None:
        if not self.show or self.t <= 0.0:
            return
        rtf = self.t / self.wall if self.wall > 0 else 0.0
        line = (f'uam run: t = {self.t:7.2f} / {self.duration:.2f} s   '
                f'real-time factor {rtf:5.2f}')
        now = time.monotonic()
        if self.tty:
            sys.stderr.write('\r' + line + ('\n' if final else ''))
            sys.stderr.flush()
        elif final or now - self._last_print > 5.0:
            self._last_print = now
            print(line, file=sys.stderr, flush=True)

    def finish(self) -> None:
        """End the progress bar."""
        self._thread.join(timeout=1.0)
        if self.show and self.t > 0:
            self._render(final=True)
