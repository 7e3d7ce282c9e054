"""The parameter type of the schema (``Spec``) and the groups of issue 11's additions.

``uam_core.params`` holds the schema and re-exports what is here. This module has the
trajectories beside the helix (config/trajectories/, ``uam_core.trajectory``) and the gains
of the implicit adaptive super-twisting law (``uam_core.control.implicit_stw``); only the
selected trajectory's and law's group is required (``params.active_specs``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Spec:
    """One parameter: its ROS type, bounds, meaning and the file it belongs in."""

    kind: str  # 'double', 'double_array', 'string'
    description: str
    low: float | None = None  # inclusive bounds, like ROS FloatingPointRange
    high: float | None = None
    size: int | None = None  # array length
    choices: tuple[str, ...] = ()
    home: str = ''  # the config file where the key is expected
    positive: bool = False  # strictly > 0 (ROS ranges are inclusive, so checked here)


def double(desc, low=None, high=None, home='', positive=False) -> Spec:
    """Return the Spec of a double: ``desc`` its meaning, inclusive bounds, its file.

    :param desc: what the value means, with its unit.
    :param low: the inclusive lower bound (None: none).
    :param high: the inclusive upper bound (None: none).
    :param home: the config file where the key is expected.
    :param positive: the value must be > 0.
    :return: the spec.
    """
    return Spec('double', desc, low, high, home=home, positive=positive)


def array(desc, size, low=None, high=None, home='') -> Spec:
    """Return the Spec of an array of ``size`` doubles (None: any length), each in bounds.

    :param desc: what the values mean, with their unit.
    :param size: the array's length (None: any).
    :param low: the inclusive lower bound of each element (None: none).
    :param high: the inclusive upper bound of each element (None: none).
    :param home: the config file where the key is expected.
    :return: the spec.
    """
    return Spec('double_array', desc, low, high, size=size, home=home)


TRAJECTORIES = ('helix', 'lemniscate', 'pick_and_place')
LAWS = ('stwca', 'pid', 'implicit_stw')
_TRAJ = 'config/trajectories/<trajectory>.yaml'
_CTRL = 'config/controllers/<law>.yaml'

TRAJECTORY_SPECS: dict[str, Spec] = {
    'trajectory': Spec('string', 'desired end-effector trajectory', choices=TRAJECTORIES,
                       home='config/mission.yaml, config/trajectories/<trajectory>.yaml'),
    'lemniscate.length': double('half extent of the figure eight along world x [m]', 0.0,
                                100.0, _TRAJ),
    'lemniscate.width': double('half extent of the figure eight along world y [m]', 0.0,
                               100.0, _TRAJ),
    'lemniscate.period': double('time per figure eight once ramped up [s]', 0.0, 1e4, _TRAJ,
                                positive=True),
    'lemniscate.ramp_time': double('duration of the smooth start [s]', 0.0, 1e3, _TRAJ),
    'lemniscate.yaw_amplitude': double('end-effector yaw amplitude [rad]', 0.0, math.pi,
                                       _TRAJ),
    'lemniscate.height_amplitude': double('vertical excursion a of z0 + a (1 - cos s) [m]',
                                          -10.0, 10.0, _TRAJ),
    'pick_and_place.waypoints': array('waypoints as offsets from the start pose, four '
                                      'numbers each: dx dy dz [m] dyaw [rad]', None, -100.0,
                                      100.0, _TRAJ),
    'pick_and_place.move_time': double('duration of each minimum-jerk move [s]', 0.0, 1e4,
                                       _TRAJ, positive=True),
    'pick_and_place.hold_time': double('hold at the start and at each waypoint [s]', 0.0,
                                       1e4, _TRAJ),
}


def check_waypoints(values: dict, where) -> str | None:
    """Return the one-line problem of ``pick_and_place.waypoints`` in ``values``, or None.

    :param values: the checked values (a key absent: nothing to say).
    :param where: a function of a key giving its file's prefix (``'file: '`` or '').
    :return: the problem in one line, or None.
    """
    flat = values.get('pick_and_place.waypoints')
    if flat is None or (flat and len(flat) % 4 == 0):
        return None
    return (f'{where("pick_and_place.waypoints")}pick_and_place.waypoints: {len(flat)} '
            'numbers, not a positive multiple of 4 (dx dy dz dyaw per waypoint)')


def implicit_stw_specs(loop: str) -> dict[str, Spec]:
    """Return the specs of one loop's gains of the implicit adaptive super-twisting law.

    :param loop: z, roll, pitch, yaw, q1 or q2.
    :return: {key: spec} of that loop's ``control.implicit_stw.<loop>.*``.
    """
    k = f'control.implicit_stw.{loop}.'
    return {
        k + 'lambda': double(f'sliding surface slope of {loop} (eq. 25) [1/s]', 0.0, 1e5,
                             _CTRL, positive=True),
        k + 'horizon': double(f'step H of the implicit discretisation of {loop} [s] (at '
                              'least the control period)', 0.0, 10.0, _CTRL, positive=True),
        k + 'k1_0': double(f'initial K1 of {loop}', 0.0, 1e6, _CTRL),
        k + 'k1_min': double(f'gain floor of K1 of {loop}', 0.0, 1e6, _CTRL),
        k + 'k1_max': double(f'ceiling of K1 of {loop}', 0.0, 1e7, _CTRL, positive=True),
        k + 'rate': double(f'rate of change of K1 of {loop} (Shtessel et al. 2012)', 0.0,
                           1e7, _CTRL),
        k + 'band': double(f'band mu on |sigma| of {loop}: K1 grows outside, decays inside',
                           0.0, 1e3, _CTRL, positive=True),
        k + 'epsilon': double(f'epsilon of K2 = 2 epsilon K1 + beta_0 + 4 epsilon^2 of {loop}',
                              0.0, 1e3, _CTRL, positive=True),
        k + 'beta_0': double(f'beta_0 of K2 = 2 epsilon K1 + beta_0 + 4 epsilon^2 of {loop}',
                             0.0, 1e6, _CTRL),
    }
