"""The mission's parameters, typed, built once from the schema's mission keys.

config/mission.yaml (and config/trajectories/<name>.yaml): the rates, the initial hover
and the desired trajectory. ``uam_core.params`` checks every value and names the file and
key of a bad one; these objects only gather the checked values, so that the blocks read
fields, not keys. CLIK's own gains are ``uam_core.clik.ClikParams``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .trajectory import HelixParams, LemniscateParams, PickAndPlaceParams, trajectory_params


@dataclass(frozen=True)
class Rates:
    """The rates of a run: ``physics`` (RK4 steps per second) and ``control`` [Hz].

    The blocks take periods in seconds (``physics_period``, ``control_period``), each the
    inverse of its rate computed here once, so every block gets the same float.
    """

    physics: float
    control: float

    @property
    def physics_period(self) -> float:
        """The RK4 step h = 1 / ``physics`` [s].

        :return: h [s].
        """
        return 1.0 / self.physics

    @property
    def control_period(self) -> float:
        """The control period Tc = 1 / ``control`` [s].

        :return: Tc [s].
        """
        return 1.0 / self.control

    @classmethod
    def from_params(cls, p: dict) -> 'Rates':
        """Build them from ``rates.physics`` and ``rates.control`` [Hz] of ``p``.

        :param p: the checked parameters.
        :return: the rates.
        :raises KeyError: for a key missing from ``p``.
        """
        return cls(p['rates.physics'], p['rates.control'])


@dataclass(frozen=True)
class InitialPose:
    """The initial hover: the UAV's ``position`` [m] and ``yaw`` [rad]."""

    position: tuple[float, float, float]
    yaw: float

    def q(self) -> np.ndarray:
        """Return the generalized coordinates at hover, [x y z psi 0 0 0 0] [m, rad].

        :return: the coordinates (8,) [m, rad].
        """
        q = np.zeros(8)
        q[0:3] = self.position
        q[3] = self.yaw
        return q

    @classmethod
    def from_params(cls, p: dict) -> 'InitialPose':
        """Build it from ``initial.position`` [m] and ``initial.yaw`` [rad] of ``p``.

        :param p: the checked parameters.
        :return: the initial hover.
        :raises KeyError: for a key missing from ``p``.
        """
        return cls(tuple(p['initial.position']), p['initial.yaw'])


@dataclass(frozen=True)
class MissionParams:
    """The mission: the rates, the initial hover and the desired trajectory.

    rates; initial; trajectory: the trajectory's name; path: its parameters (a HelixParams,
    LemniscateParams or PickAndPlaceParams).
    """

    rates: Rates
    initial: InitialPose
    trajectory: str
    path: HelixParams | LemniscateParams | PickAndPlaceParams

    @classmethod
    def from_params(cls, p: dict) -> 'MissionParams':
        """Build them from the checked flat parameters ``p``.

        :param p: the parameters (``rates.*``, ``initial.*``, ``trajectory`` and its
            group).
        :return: the mission's parameters.
        :raises KeyError: for a key missing from ``p``.
        :raises ValueError: for an unknown ``trajectory``.
        """
        return cls(Rates.from_params(p), InitialPose.from_params(p),
                   p['trajectory'], trajectory_params(p))
