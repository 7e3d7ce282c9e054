"""The engines that execute a sweep's runs.

A local pool of processes (default) or a Dask distributed cluster (``--engine
tcp://HOST:PORT``).

Both take jobs (worker.run_one's argument) and yield ``(job, outcome)`` as runs finish, in
any order. A run whose worker is lost (killed, out of memory, node gone) comes back as
``failed`` with the reason, and the sweep goes on; ``close()`` stops what is running.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Iterable, Iterator

from .worker import run_one


class EngineError(RuntimeError):
    """The engine cannot be reached or started: one line."""


def _failed(job: dict, reason: str) -> dict:
    return {'run_id': job['run_id'], 'status': 'failed', 'reason': ' '.join(reason.split())}


def _worker_init() -> None:
    # Ctrl-C reaches the whole process group: the parent decides what stops, so that the
    # workers are ended by it (and a run is either finished and written, or not run).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalPool:
    """`workers` processes of this machine (default: its cores).

    At most one job per worker is in flight, so that a lost worker costs only the runs it had.
    """

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        # forkserver: clean workers (nothing of the parent's state, no ROS), with batch
        # mode imported once in the server, not at each run
        self._ctx = multiprocessing.get_context('forkserver')
        self._ctx.set_forkserver_preload(['uam_tools.sweep.worker', 'uam_core.schedule'])
        self._pool = None

    def describe(self) -> str:
        """Return how the engine is described in the progress and the results."""
        return f'local pool of {self.workers} worker process{"es" if self.workers > 1 else ""}'

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=_worker_init)

    def run(self, jobs: Iterable[dict]) -> Iterator[tuple[dict, dict]]:
        """Yield (job, outcome) as each run finishes.

        :param jobs: the jobs (:func:`uam_tools.sweep.worker.run_one`'s argument).
        """
        pending = list(jobs)[::-1]
        running = {}
        self._pool = self._new_pool()
        while pending or running:
            while pending and len(running) < self.workers:
                job = pending.pop()
                running[self._pool.submit(run_one, job)] = job
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                job = running.pop(fut)
                try:
                    yield job, fut.result()
                except BrokenProcessPool:
                    broken = True
                    yield job, _failed(job, 'its worker process died')
                except Exception as exc:  # the outcome could not come back (pickling)
                    yield job, _failed(job, f'{type(exc).__name__}: {exc}')
            if broken:  # every run in flight went with the pool: report them, go on
                for fut, job in list(running.items()):
                    yield job, _failed(job, 'its worker process died')
                running.clear()
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
        self._pool.shutdown()
        self._pool = None

    def close(self) -> None:
        """Stop the workers now (their runs are lost, not written)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list((getattr(pool, '_processes', None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # the pool's own processes, by their pids
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)


class DaskEngine:
    """The workers of a Dask distributed scheduler (`dask scheduler`, `dask worker ADDRESS`).

    Each worker needs the project's Python packages (uam_core, uam_tools) and nothing else.
    """

    def __init__(self, address: str, timeout: float = 10.0):
        from distributed import Client
        from distributed.comm import registry
        scheme = address.split('://', 1)[0] if '://' in address else 'tcp'
        if scheme not in registry.backends:
            raise EngineError(f'--engine {address}: not a Dask scheduler address (expected '
                              f'tcp://HOST:PORT; schemes: {", ".join(registry.backends)})')
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise EngineError(f'--engine {address}: cannot reach the Dask scheduler '
                              f'({type(exc).__name__}: {exc})') from None
        self.address = address
        self._futures = []

    def describe(self) -> str:
        """Return how the engine is described in the progress and the results."""
        n = len(self.client.scheduler_info(n_workers=-1).get('workers', {}))
        return f'Dask cluster {self.address} ({n} worker{"s" if n != 1 else ""})'

    def run(self, jobs: Iterable[dict]) -> Iterator[tuple[dict, dict]]:
        """Yield (job, outcome) as each run finishes.

        :param jobs: the jobs (:func:`uam_tools.sweep.worker.run_one`'s argument).
        """
        from distributed import as_completed
        from uuid import uuid4
        by_key, tag = {}, uuid4().hex[:8]  # a resumed sweep never meets its old keys
        for job in jobs:
            fut = self.client.submit(run_one, job, pure=False, retries=0,
                                     key=f'uam-sweep-{job["sweep_id"]}-{job["run_id"]}-{tag}')
            by_key[fut.key] = job
            self._futures.append(fut)
        for fut in as_completed(self._futures, loop=self.client.loop):
            job = by_key[fut.key]
            try:
                yield job, fut.result()
            except Exception as exc:  # KilledWorker (a lost worker), a cancelled run, ...
                yield job, _failed(job, f'{type(exc).__name__}: {exc}')
        self._futures = []

    def close(self) -> None:
        """Cancel what has not finished and leave the cluster running."""
        if self._futures:
            self.client.cancel(self._futures, force=True)
            self._futures = []
        self.client.close()


def make_engine(address: str | None, workers: int | None, timeout: float = 10.0):
    """Return the engine of `--engine ADDRESS` or the local pool.

    :param address: a Dask scheduler's address (None: the local pool).
    :param workers: the local pool's processes (None: the cores).
    :param timeout: seconds to reach the scheduler.
    :return: the engine.
    :raises EngineError: for a bad or unreachable address.
    """
    if address:
        return DaskEngine(address, timeout)
    return LocalPool(workers)
