"""A batch run in-process, as `uam batch` and `uam paper --batch` make it.

The run stops at the end of a tick on SIGINT or SIGTERM, so that a bag being recorded is
closed whole (marked as stopped) and what ran is still reported.
"""

from __future__ import annotations

import sys


class Progress:
    """One self-overwriting line on stderr: sim time, real-time factor."""

    def __init__(self, label: str, enabled: bool = True):
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()

    def __call__(self, t_sim, t_end, wall):
        """Show the progress at ``t_sim`` of ``t_end`` [s] after ``wall`` seconds."""
        if self.enabled:
            rtf = t_sim / wall if wall > 0 else 0.0
            sys.stderr.write(f'\r{self.label}: {t_sim:6.2f}/{t_end:.2f} s sim, '
                             f'{rtf:5.1f}x real time')
            sys.stderr.flush()

    def done(self):
        """End the progress line."""
        if self.enabled:
            sys.stderr.write('\n')


class _StopRequest:
    """Signal handler of a batch run: stop at the end of the tick.

    Signal handler for a batch run: SIGINT and SIGTERM ask the simulation to stop at the
    end of its tick, so that a bag being recorded is closed whole and what ran is still
    reported; a second one stops at once.
    """

    def __init__(self):
        self.sim = None  # set once it is built; a signal before that is kept for it
        self.signum = None

    def __call__(self, signum, frame):
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        if self.sim is not None:
            self.sim.stop_requested = True

    def watch(self, sim):
        """Stop ``sim`` at the end of its tick on a signal (also one that came before).

        :param sim: the run (uam_core.schedule.Simulation).
        """
        self.sim = sim
        sim.stop_requested = self.signum is not None


class Interrupted(Exception):
    """A batch run stopped by a signal; holds what ran."""

    def __init__(self, sim, result):
        super().__init__(f'interrupted at t={result["sim_time"]:.3f} s')
        self.sim, self.result = sim, result


def _stop_problems(sim, error, duration: float) -> list[str]:
    """Return why a recorded batch run did not reach its end (empty if it did).

    :param sim: the run (uam_core.schedule.Simulation).
    :param error: the exception that ended it, or None.
    :param duration: the simulated time asked for [s].
    :return: one line per cause.
    """
    t = sim.k * sim.tc
    if error is not None:
        return [f'the run failed at t={t:.3f} s of {duration:g} s: '
                f'{type(error).__name__}: {error}'.rstrip(': ')]
    if sim.stop_requested:
        return [f'the run was stopped by a signal at t={t:.3f} s of {duration:g} s']
    return []


def run_batch(p: dict, duration=None, label='batch', progress=True, record=None,
              visual=False):
    """Run in-process; with ``record``, every topic also goes to that MCAP file.

    :param p: the run's parameters.
    :param duration: the simulated time [s] (default ``scenario.duration``).
    :param label: the progress line's name of the run.
    :param progress: a progress line on a terminal.
    :param record: the bag to write (None: none).
    :param visual: with ``record``, also /tf, /tf_static and /robot_description.
    :return: (the Simulation, its result).
    :raises Interrupted: (with the part that ran) on SIGINT/SIGTERM, after closing the bag.
    :raises uam_tools.bag.BagError: for a bag that cannot be written.
    """
    from .processes import Signals
    rec = None
    prog = Progress(label, progress)
    stopper = _StopRequest()
    with Signals(stopper):  # from before the bag is opened to after it is closed
        from uam_core.schedule import Simulation
        if duration is not None:  # what ran, as the bag's metadata says it
            p = {**p, 'scenario.duration': float(duration)}
        sim = Simulation(p)
        stopper.watch(sim)
        try:
            if record:
                from .batch_bag import record_batch
                rec = record_batch(sim, record, visual=visual)
            result = sim.run(duration, progress=prog)
        finally:
            prog.done()
            if rec is not None:  # a failed or stopped run keeps what was recorded, marked
                rec.close(_stop_problems(sim, sys.exc_info()[1], p['scenario.duration']))
    if sim.stop_requested:
        if sim.k == 0:
            raise KeyboardInterrupt  # nothing ran
        raise Interrupted(sim, result)
    return sim, result
