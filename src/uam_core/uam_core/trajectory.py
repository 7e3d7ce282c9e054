"""Desired end-effector trajectories kappa_d(t) (``uam_core.contracts.Trajectory``).

Three kinds, chosen by the parameter ``trajectory`` (config/mission.yaml selects the helix;
config/trajectories/<name>.yaml the others; :func:`make_trajectory`): the helix below, the
lemniscate and the pick-and-place further down. Each is anchored at the
end effector's hover pose and starts from rest with continuous velocity and acceleration.

The helix, with all three angles moving:

The phase angle s(t) = w g(t), w = 2 pi / period, where g is the integral of a quintic
ramp r(t) = 10 u^3 - 15 u^4 + 6 u^5 (u = t / ramp_time) from 0 to 1: the end effector
starts at rest from the hover pose with continuous velocity and acceleration.

    x = x0 - R + R cos s,   y = y0 + R sin s,   z = z0 + climb_rate g(t)
    phi_T = a_phi sin s,    theta_T = a_theta (1 - cos s),   psi_T = psi0 + a_psi sin s

Every motion is at the helix frequency (pitch a quarter turn behind roll and yaw), so the
UAV's reference has no higher harmonics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HelixParams:
    """The helix's parameters, typed (the ``helix.*`` keys of config/mission.yaml).

    radius [m]; period: time per turn once ramped up [s]; climb_rate [m/s]; ramp_time
    [s]; roll_amplitude, pitch_amplitude, yaw_amplitude [rad].
    """

    radius: float
    period: float
    climb_rate: float
    ramp_time: float
    roll_amplitude: float
    pitch_amplitude: float
    yaw_amplitude: float

    @classmethod
    def from_params(cls, p: dict) -> 'HelixParams':
        """Build them from the checked flat parameters ``p`` (``helix.*``).

        :param p: the parameters (``uam_core.params.load``).
        :return: the helix's parameters.
        :raises KeyError: for a ``helix.*`` key missing from ``p``.
        """
        return cls(*(p[f'helix.{f}'] for f in cls.__dataclass_fields__))


@dataclass(frozen=True)
class LemniscateParams:
    """The lemniscate's parameters, typed (config/trajectories/lemniscate.yaml).

    length A and width B [m]; period [s]; ramp_time [s]; yaw_amplitude a_psi [rad];
    height_amplitude a_z [m].
    """

    length: float
    width: float
    period: float
    ramp_time: float
    yaw_amplitude: float
    height_amplitude: float

    @classmethod
    def from_params(cls, p: dict) -> 'LemniscateParams':
        """Build them from the checked flat parameters ``p`` (``lemniscate.*``).

        :param p: the parameters (``uam_core.params.load``).
        :return: the lemniscate's parameters.
        :raises KeyError: for a ``lemniscate.*`` key missing from ``p``.
        """
        return cls(*(p[f'lemniscate.{f}'] for f in cls.__dataclass_fields__))


@dataclass(frozen=True)
class PickAndPlaceParams:
    """The pick-and-place's parameters, typed (config/trajectories/pick_and_place.yaml).

    waypoints: four numbers per waypoint, offsets [m, m, m, rad] from the start pose;
    move_time [s] (> 0); hold_time [s].
    """

    waypoints: tuple[float, ...]
    move_time: float
    hold_time: float

    @classmethod
    def from_params(cls, p: dict) -> 'PickAndPlaceParams':
        """Build them from the checked flat parameters ``p`` (``pick_and_place.*``).

        :param p: the parameters (``uam_core.params.load``).
        :return: the pick-and-place's parameters.
        :raises KeyError: for a ``pick_and_place.*`` key missing from ``p``.
        """
        return cls(tuple(p['pick_and_place.waypoints']), p['pick_and_place.move_time'],
                   p['pick_and_place.hold_time'])


def ramped_phase(t: float, ramp_time: float) -> tuple[float, float]:
    """Return (g(t), r(t)): a quintic ramp r from 0 to 1 and its integral g.

    r = 10 u^3 - 15 u^4 + 6 u^5 with u = t / ramp_time (r = 1 after it): a phase
    s = w g(t) starts at rest with zero acceleration and reaches the speed w smoothly.

    :param t: the time [s] (0 before 0).
    :param ramp_time: the ramp's duration [s] (0: none, r = 1 from t = 0).
    :return: (g [s], r [1]).
    """
    T = ramp_time
    if t < 0.0:  # (at t = 0 a ramp starts from r = 0 below, and no ramp is r = 1)
        return 0.0, 0.0
    if T <= 0.0 or t >= T:
        return t - 0.5 * T, 1.0
    u = t / T
    r, _ = minimum_jerk(u)
    g = T * u ** 4 * (2.5 - 3.0 * u + u * u)
    return g, r


def minimum_jerk(u: float) -> tuple[float, float]:
    """Return (m(u), m'(u)) of the minimum-jerk profile m = 10 u^3 - 15 u^4 + 6 u^5.

    From 0 at u = 0 to 1 at u = 1 with zero first and second derivatives at both ends
    (Flash and Hogan 1985); u is clamped to [0, 1].

    :param u: the normalised time [1].
    :return: (m [1], dm/du [1]).
    """
    u = min(max(u, 0.0), 1.0)
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2


class Helix:
    """The helix of the module docstring (``uam_core.contracts.Trajectory``).

    :param p: the parameters ``helix.radius`` [m], ``helix.period`` [s],
        ``helix.climb_rate`` [m/s], ``helix.ramp_time`` [s], ``helix.roll_amplitude``,
        ``helix.pitch_amplitude``, ``helix.yaw_amplitude`` [rad] (None with ``params``).
    :param params: the same as a typed object built once (default: built from ``p``).
    """

    def __init__(self, p: dict | None = None, params: HelixParams | None = None):
        self.params = params = HelixParams.from_params(p) if params is None else params
        self.radius = params.radius
        self.omega = 2.0 * math.pi / params.period
        self.climb = params.climb_rate
        self.ramp = params.ramp_time
        self.a_phi = params.roll_amplitude
        self.a_theta = params.pitch_amplitude
        self.a_psi = params.yaw_amplitude
        self.origin = np.zeros(6)  # kappa at t = 0, set by start()

    def start(self, kappa0: np.ndarray) -> None:
        """Anchor the helix at the end effector's hover pose.

        :param kappa0: the hover pose [x y z phi theta psi] [m, rad].
        """
        self.origin = np.asarray(kappa0, dtype=float).copy()

    def _ramp(self, t: float) -> tuple[float, float]:
        """Return (g(t), r(t)): the integral of the ramp and the ramp itself."""
        return ramped_phase(t, self.ramp)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (kappa_d, kappa_d_dot) at time ``t`` [s] (the contract's verb).

        kappa_d = [x y z phi theta psi] [m, rad], kappa_d_dot its rate [m/s, rad/s];
        both new arrays.

        :param t: the time since the start [s].
        :return: (kappa_d, kappa_d_dot).
        """
        g, r = self._ramp(t)
        s, ds = self.omega * g, self.omega * r
        cs, ss = math.cos(s), math.sin(s)
        R, o = self.radius, self.origin
        kappa = np.array([o[0] - R + R * cs, o[1] + R * ss, o[2] + self.climb * g,
                          o[3] + self.a_phi * ss, o[4] + self.a_theta * (1.0 - cs),
                          o[5] + self.a_psi * ss])
        kdot = np.array([-R * ss * ds, R * cs * ds, self.climb * r,
                         self.a_phi * cs * ds, self.a_theta * ss * ds,
                         self.a_psi * cs * ds])
        return kappa, kdot

    __call__ = sample  # helix(t), the call before the contracts (uam_core.contracts)


class Anchored:
    """The anchoring of a trajectory at the end effector's pose of t = 0 (``start``)."""

    origin = np.zeros(6)  # kappa at t = 0 [m, rad], set by start()

    def start(self, kappa0: np.ndarray) -> None:
        """Anchor the trajectory at the end effector's hover pose ``kappa0`` [m, rad].

        :param kappa0: the hover pose [x y z phi theta psi] [m, rad].
        """
        self.origin = np.asarray(kappa0, dtype=float).copy()


class Lemniscate(Anchored):
    """A figure eight (lemniscate of Gerono) with varying yaw (a ``Trajectory``).

    With the phase s(t) = w g(t) of the helix (quintic ramp of the speed, w = 2 pi /
    period):

        x = x0 + A sin s,   y = y0 + B sin 2s,   z = z0 + a_z (1 - cos s)
        phi_T = phi0,       theta_T = theta0,    psi_T = psi0 + a_psi sin s

    :param p: ``lemniscate.length`` A [m], ``.width`` B [m], ``.period`` [s],
        ``.ramp_time`` [s], ``.yaw_amplitude`` a_psi [rad], ``.height_amplitude`` a_z [m]
        (None with ``params``).
    :param params: the same as a typed object built once (default: built from ``p``).
    """

    def __init__(self, p: dict | None = None, params: LemniscateParams | None = None):
        self.params = params = LemniscateParams.from_params(p) if params is None else params
        self.a_x = params.length
        self.a_y = params.width
        self.omega = 2.0 * math.pi / params.period
        self.ramp = params.ramp_time
        self.a_psi = params.yaw_amplitude
        self.a_z = params.height_amplitude

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (kappa_d, kappa_d_dot) at time ``t`` [s] ([m, rad], [m/s, rad/s]).

        :param t: the time since the start [s].
        :return: (kappa_d (6,), kappa_d_dot (6,)), new arrays.
        """
        g, r = ramped_phase(t, self.ramp)
        s, ds = self.omega * g, self.omega * r
        ss, cs, s2, c2 = math.sin(s), math.cos(s), math.sin(2.0 * s), math.cos(2.0 * s)
        o = self.origin
        kappa = np.array([o[0] + self.a_x * ss, o[1] + self.a_y * s2,
                          o[2] + self.a_z * (1.0 - cs), o[3], o[4], o[5] + self.a_psi * ss])
        kdot = np.array([self.a_x * cs, 2.0 * self.a_y * c2, self.a_z * ss, 0.0, 0.0,
                         self.a_psi * cs]) * ds
        return kappa, kdot


class PickAndPlace(Anchored):
    """Minimum-jerk moves between waypoints with holds (a ``Trajectory``).

    The end effector holds its start pose for ``hold_time``, then moves to each waypoint
    in turn in ``move_time`` along the minimum-jerk profile (:func:`minimum_jerk`: rest to
    rest, zero acceleration at both ends) and holds there ``hold_time``; it stays at the
    last one. Waypoints are offsets [dx dy dz dyaw] from the start pose; roll and pitch
    stay those of the start.

    :param p: ``pick_and_place.waypoints`` (4 numbers per waypoint: [m, m, m, rad]),
        ``.move_time`` [s] (> 0), ``.hold_time`` [s] (None with ``params``).
    :param params: the same as a typed object built once (default: built from ``p``).
    :raises ValueError: if the waypoints are not a positive multiple of four numbers.
    """

    def __init__(self, p: dict | None = None, params: PickAndPlaceParams | None = None):
        self.params = params = PickAndPlaceParams.from_params(p) if params is None else params
        flat = params.waypoints
        if not flat or len(flat) % 4:
            raise ValueError(f'pick_and_place.waypoints: {len(flat)} numbers, not a positive '
                             f'multiple of 4 (dx dy dz dyaw per waypoint)')
        points = np.zeros((len(flat) // 4 + 1, 6))
        points[1:, [0, 1, 2, 5]] = np.reshape(flat, (-1, 4))
        self.offsets = points  # row 0: the start pose (no offset)
        self.move = params.move_time
        self.hold = params.hold_time

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (kappa_d, kappa_d_dot) at time ``t`` [s] ([m, rad], [m/s, rad/s]).

        :param t: the time since the start [s].
        :return: (kappa_d (6,), kappa_d_dot (6,)), new arrays.
        """
        leg = self.move + self.hold
        i = int(max(t - self.hold, 0.0) // leg) if leg > 0.0 else 0
        last = len(self.offsets) - 1
        if i >= last:
            return self.origin + self.offsets[last], np.zeros(6)
        a, b = self.offsets[i], self.offsets[i + 1]
        m, dm = minimum_jerk((t - self.hold - i * leg) / self.move)
        return self.origin + a + m * (b - a), (dm / self.move) * (b - a)


#: The trajectories by the name the parameter ``trajectory`` gives: (class, parameters).
KINDS = {'helix': (Helix, HelixParams), 'lemniscate': (Lemniscate, LemniscateParams),
         'pick_and_place': (PickAndPlace, PickAndPlaceParams)}


def trajectory_params(p: dict):
    """Return the typed parameters of the trajectory the parameter ``trajectory`` names.

    :param p: the parameters (``trajectory`` and that trajectory's group).
    :return: a HelixParams, LemniscateParams or PickAndPlaceParams.
    :raises ValueError: for an unknown ``trajectory``.
    """
    name = p['trajectory']
    if name not in KINDS:
        raise ValueError(f'trajectory: {name!r} is not one of {", ".join(KINDS)}')
    return KINDS[name][1].from_params(p)


def make_trajectory(p: dict | None = None, params=None):
    """Return the trajectory the parameter ``trajectory`` names, built from ``p``.

    :param p: the parameters (``trajectory`` and that trajectory's group); None with
        ``params``.
    :param params: the trajectory's typed parameters, built once (:func:`trajectory_params`,
        ``uam_core.mission.MissionParams.path``); they select the trajectory.
    :return: a ``uam_core.contracts.Trajectory`` (not yet anchored: call ``start``).
    :raises ValueError: for an unknown ``trajectory``.
    """
    params = trajectory_params(p) if params is None else params
    for cls, kind in KINDS.values():
        if isinstance(params, kind):
            return cls(params=params)
    raise ValueError(f'trajectory parameters {type(params).__name__}: not those of '
                     f'{", ".join(KINDS)}')
