"""What a worker executes for one run of a sweep.

Batch mode's Simulation (the same as `uam batch`), uam_core only, no ROS. Importable on any
machine with the project's Python packages (a Dask worker, a process of the local pool).
"""

from __future__ import annotations

import math
import time

import numpy as np

# The metrics of `uam batch --json` a row holds (variation flattened), in column order.
METRICS = ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max', 'variation.U1', 'variation.U2',
           'variation.U3', 'variation.U4', 'variation.tau1', 'variation.tau2', 'plant',
           'sim_time', 'steps', 'steps_per_second', 'real_time_factor', 'wall_time')
#: The METRICS a figure can draw: every one but the plant's name.
NUMERIC_METRICS = tuple(m for m in METRICS if m != 'plant')
CHECK_EVERY = 10  # ticks between two looks at the tracking error


class DivergenceGuard:
    """A Simulation listener that stops a run whose position error is above a bound.

    A Simulation listener: stops the run once the end-effector position error is above
    `bound` [m] (looked at every CHECK_EVERY ticks, so it costs little).
    """

    def __init__(self, bound: float):
        self.bound = bound
        self.reason = None

    def __call__(self, sim, t, *_):
        """Stop the run once the position error at tick time ``t`` [s] is above the bound."""
        if sim.k % CHECK_EVERY:
            return
        trace = sim.trace
        err = float(np.linalg.norm(trace.last('kappa_d')[:3] - trace.last('ee_pos')))
        if not err <= self.bound:  # also NaN
            self.reason = (f'end-effector position error {err:.3g} m above the bound '
                           f'{self.bound:g} m at t={t:.3f} s')
            sim.stop_requested = True


def flatten_metrics(result: dict) -> dict:
    """Return the METRICS of a Simulation result as one flat {column: value}.

    :param result: the result (``variation`` a dict of the inputs' variations).
    :return: {metric: value}, ``variation.<input>`` for each input.
    """
    flat = dict(result)
    for name, v in (flat.pop('variation', None) or {}).items():
        flat[f'variation.{name}'] = v
    return {k: flat.get(k) for k in METRICS}


def run_one(job: dict) -> dict:
    """Run one job of a sweep and return its row.

    Never raises for a failure of the run itself: that is its status.

    :param job: {'run_id', 'params' (validated parameter dict), 'duration' [s] or None,
        'bound' [m]}.
    :return: {'run_id', 'status' ('ok', 'diverged' or 'failed'), 'reason', 'run_wall_time'
        [s], and the METRICS (of what ran, for a diverged run)}.
    """
    from uam_core.schedule import Simulation
    start = time.perf_counter()
    out = {'run_id': job['run_id'], 'status': 'ok', 'reason': ''}
    try:
        sim = Simulation(job['params'])
    except Exception as exc:  # the model cannot be built from these values
        out.update(status='failed', reason=f'setup: {type(exc).__name__}: {exc}',
                   run_wall_time=time.perf_counter() - start)
        return out
    guard = DivergenceGuard(job['bound'])
    sim.listeners.append(guard)
    t0 = time.perf_counter()
    try:
        result = sim.run(job['duration'])
        if guard.reason:
            out.update(status='diverged', reason=guard.reason)
    except Exception as exc:  # PlantDiverged, BadCommand, or any crash of the run
        result = sim.result(time.perf_counter() - t0)
        out.update(status='diverged', reason=f'{type(exc).__name__}: {exc}')
    out.update(flatten_metrics(result))
    if out['status'] == 'ok' and not all(math.isfinite(out[k]) for k in METRICS[:10]):
        out.update(status='diverged', reason='non-finite metrics')
    out['run_wall_time'] = time.perf_counter() - start
    out['reason'] = ' '.join(str(out['reason']).split())  # one line in the CSV
    return out
