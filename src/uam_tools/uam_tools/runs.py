"""A run's time series in one shape, whichever way it was made (batch, graph, bag).

Analysis, plots and comparisons take a :class:`RunData`; batch mode builds one from the
simulation trace, the bag reader from recorded topics.
"""

from __future__ import annotations

import errno
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uam_core.kinematics import euler_zyx
from uam_core.metrics import summary, tracking_errors


@dataclass
class RunData:
    """One run as the analysis reads it: time [s], end-effector pose, desired pose, commands."""

    scenario: str
    controller: str
    t: np.ndarray  # s
    ee_pos: np.ndarray  # N x 3 actual end-effector position
    ee_rot: np.ndarray  # N x 3 x 3 actual end-effector rotation
    kappa_d: np.ndarray  # N x 6 desired [x y z phi theta psi]
    wrench: np.ndarray  # N x 4 commanded U1..U4 (/uam/cmd/wrench)
    effort: np.ndarray  # N x 2 joint torques
    extra: dict = field(default_factory=dict)  # further columns (q, v, gains, ...)

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (e_pos [m], e_rot [rad]) at each sample (computed once)."""
        if 'e_pos' not in self.extra:
            e_pos, e_rot = tracking_errors(self.kappa_d[:, :3], self.kappa_d[:, 3:6],
                                           self.ee_pos, self.ee_rot)
            self.extra['e_pos'], self.extra['e_rot'] = e_pos, e_rot
        return self.extra['e_pos'], self.extra['e_rot']

    def metrics(self) -> dict:
        """Return the metrics of the run (RMSE, maxima, input variation, samples, sim time)."""
        e_pos, e_rot = self.errors()
        out = summary(e_pos, e_rot, np.hstack((self.wrench, self.effort)))
        out.update({'scenario': self.scenario, 'controller': self.controller,
                    'samples': int(len(self.t)),
                    'sim_time': float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0})
        return out


def from_simulation(sim) -> RunData:
    """Return the RunData of a batch run, its trace in full.

    :param sim: the run (uam_core.schedule.Simulation), run.
    :return: the run, with the extra columns of the trace (q, v, zeta_r, the applied wrench,
        rotor speeds, gains) and its parameters.
    """
    a = sim.trace.arrays()
    run = RunData(sim.p['scenario.name'], sim.p['control.law'], a['t'], a['ee_pos'],
                  a['ee_rot'], a['kappa_d'], a['wrench_cmd'], a['effort'],
                  {'q': a['q'], 'v': a['v'], 'zeta_r': a['zeta_r'], 'wrench_applied': a['wrench'],
                   'rotor_speeds': a['rotor_speeds'], 'gains': a['gains'],
                   'parameters': sim.p})
    return run


CSV_COLUMNS = (['t'] + [f'q_{n}' for n in ('x', 'y', 'z', 'psi', 'theta', 'phi', 'q1', 'q2')]
               + [f'v_{n}' for n in ('x', 'y', 'z', 'psi', 'theta', 'phi', 'q1', 'q2')]
               + ['ee_x', 'ee_y', 'ee_z', 'ee_phi', 'ee_theta', 'ee_psi']
               + [f'des_{n}' for n in ('x', 'y', 'z', 'phi', 'theta', 'psi')]
               + [f'ref_{n}' for n in ('x', 'y', 'z', 'psi', 'q1', 'q2')]
               + ['U1_cmd', 'U2_cmd', 'U3_cmd', 'U4_cmd', 'U1', 'U2', 'U3', 'U4', 'tau1', 'tau2']
               + [f'rotor{i}' for i in range(1, 5)]
               + [f'{k}_{loop}' for loop in ('z', 'roll', 'pitch', 'yaw', 'q1', 'q2')
                  for k in ('K1', 'K2')]
               + ['e_pos', 'e_rot'])


def refuse_to_replace_a_bag(path: Path) -> None:
    """Refuse to replace a recorded run with a time series.

    A time series is rewritten at every run, a recorded run never.

    :param path: the time series to write.
    :raises FileExistsError: if ``path`` is an MCAP file.
    """
    try:
        with open(path, 'rb') as f:
            head = f.read(8)
    except OSError:
        return  # not there (or not readable): writing will say what is wrong
    if head.startswith(b'\x89MCAP'):
        raise FileExistsError(errno.EEXIST, 'an MCAP file; refusing to overwrite it with a '
                              'time series', str(path))


def check_output_paths(outputs: dict, record=None) -> None:
    """Check before a run that every output path can be written.

    So that a bad path does not cost the run: every path can be written, is not an MCAP
    file, and is not the ``record`` bag itself.

    :param outputs: {option: path} (None: not given).
    :param record: the run's bag (None: not recorded).
    :raises ValueError: one line naming the option.
    """
    for option, path in outputs.items():
        if path is None:
            continue
        path = Path(path)
        if record is not None and path.resolve() == Path(record).resolve():
            raise ValueError(f'{option} and --record are the same file ({path})')
        try:
            refuse_to_replace_a_bag(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            existed = path.exists()
            with open(path, 'ab'):
                pass
            if not existed:
                path.unlink()
        except OSError as exc:
            raise ValueError(f'{option} {path}: {exc.strerror or exc}') from None


def write_csv(run: RunData, path: str | Path) -> Path:
    """Write all time series of a batch run as one CSV (one row per control tick).

    :param run: the run (with the extra columns of :func:`from_simulation`).
    :param path: the CSV.
    :return: the path.
    :raises FileExistsError: if ``path`` is an MCAP file.
    :raises OSError: if it cannot be written.
    """
    e_pos, e_rot = run.errors()
    eul = np.array([euler_zyx(R) for R in run.ee_rot]).reshape(-1, 3)
    x = run.extra
    cols = np.column_stack((run.t, x['q'], x['v'], run.ee_pos, eul, run.kappa_d, x['zeta_r'],
                            run.wrench, x['wrench_applied'], run.effort, x['rotor_speeds'],
                            x['gains'], e_pos, e_rot))
    path = Path(path)
    refuse_to_replace_a_bag(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, cols, delimiter=',', header=','.join(CSV_COLUMNS), comments='',
               fmt='%.10g')
    return path
