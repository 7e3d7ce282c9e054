"""What the sim node reports: its trace file, latency statistics, foreign publishers.

Part of the sim node (uam_sim_node.sim_node): the output side, apart from the plant's tick
logic.
"""

from __future__ import annotations

import json

import numpy as np

from uam_core.signals import decode_state, encode_state
from uam_runtime import interfaces
from uam_runtime.interfaces import SIM
from uam_runtime.node import in_process_topics


def latency_stats(latency: list[float]) -> dict:
    """Return the command latency statistics [ms] of the newest 20000 samples.

    :param latency: seconds from a state's publish to its command's arrival, per sample.
    :return: {'latency_samples': n, 'latency_mean_ms', _p50_, _p95_, _p99_, _max_,
        'latency_jitter_ms' (the standard deviation)}; only the count if there is none.
    """
    if not latency:
        return {'latency_samples': 0}
    a = np.array(latency[-20000:]) * 1e3
    return {'latency_samples': len(latency), 'latency_mean_ms': float(a.mean()),
            'latency_p50_ms': float(np.percentile(a, 50)),
            'latency_p95_ms': float(np.percentile(a, 95)),
            'latency_p99_ms': float(np.percentile(a, 99)),
            'latency_max_ms': float(a.max()), 'latency_jitter_ms': float(a.std())}


def foreign(node) -> dict:
    """Return the trace's word on foreign publishers: who, on what, kept out or not.

    Only composed with all four nodes are they kept out of the flight.

    :param node: the SimNode (its PublisherWatch, None before tick 0).
    """
    if node.watch is None:
        return {}
    try:
        node.watch.check()
    except Exception:  # noqa: BLE001 - a context already shut down: what was seen
        pass
    found = node.watch.report()
    # composed with all four nodes, no node takes anything from DDS, and the recorder
    # reads the container's record stream
    kept_out = set(interfaces.NODES) <= set(in_process_topics().values())
    return {'foreign_publishers': found, 'foreign_kept_out': bool(kept_out)}


def write_trace(node, path: str) -> None:
    """Write the plant's trajectory and the run's figures to an .npz.

    :param node: the SimNode whose trace to write.
    :param path: the .npz file.
    """
    tr = node.trace
    n = len(tr['t'])
    nq = node.plant.n
    x = np.array(tr['x'], dtype=float).reshape(n, 2 * nq)
    q_true, v_true = np.zeros((n, 8)), np.zeros((n, 8))
    q_true[:, :nq], v_true[:, :nq] = x[:, :nq], x[:, nq:]
    # What the nodes saw: the state as the messages carried it, decoded (the batch
    # trace holds the same).
    q, v = np.zeros((n, 8)), np.zeros((n, 8))
    for i in range(n):
        m = decode_state(tr['t'][i], *encode_state(q_true[i], v_true[i]))
        q[i], v[i] = m.q8(), m.v8()
    meta = {'node': SIM, 'status': node.status, 'lockstep': node.lockstep,
            'ticks': node.ticks, 'ticks_done': n, 'tc': node.tc, 'substeps': node.substeps,
            'steps': n * node.substeps, 'sim_time': n * node.tc,
            'wall_time': node.wall_time, 'startup_time': node.startup_time,
            'real_time_factor': node.rtf(), 'plant': node.plant.kind,
            'target_real_time_factor': node.cfg.p['real_time_factor'],
            'rejected_wrench': node.wrench.rejected, 'rejected_effort': node.effort.rejected,
            'failsafe_ticks': node.failsafe_ticks,
            'failsafe_ticks_wrench': node.failsafe_by_channel['wrench'],
            'failsafe_ticks_effort': node.failsafe_by_channel['effort'],
            'missed_ticks': node.missed_ticks,
            'received_wrench': node.wrench.received,
            'received_effort': node.effort.received,
            'resends': node.resends,
            **foreign(node),
            **latency_stats(node.latency)}
    arr = lambda key, w: np.array(tr[key], dtype=float).reshape(n, w)  # noqa: E731
    np.savez(path, t=np.array(tr['t'], dtype=float), q=q, v=v, q_true=q_true, v_true=v_true,
             wrench_cmd=arr('wrench_cmd', 4), wrench=arr('wrench', 4),
             effort=arr('effort', 2), rotor_speeds=arr('rotor_speeds', 4),
             force=arr('force', 3), meta=np.array(json.dumps(meta)))
