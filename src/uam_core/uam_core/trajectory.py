"""Desired end-effector trajectory kappa_d(t): a helix with all three angles moving.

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

import numpy as np


class Helix:
    """The helix of the module docstring (``uam_core.contracts.Trajectory``).

    :param p: the parameters ``helix.radius`` [m], ``helix.period`` [s],
        ``helix.climb_rate`` [m/s], ``helix.ramp_time`` [s], ``helix.roll_amplitude``,
        ``helix.pitch_amplitude``, ``helix.yaw_amplitude`` [rad].
    """

    def __init__(self, p: dict):
        self.radius = p['helix.radius']
        self.omega = 2.0 * math.pi / p['helix.period']
        self.climb = p['helix.climb_rate']
        self.ramp = p['helix.ramp_time']
        self.a_phi = p['helix.roll_amplitude']
        self.a_theta = p['helix.pitch_amplitude']
        self.a_psi = p['helix.yaw_amplitude']
        self.origin = np.zeros(6)  # kappa at t = 0, set by start()

    def start(self, kappa0: np.ndarray) -> None:
        """Anchor the helix at the end effector's hover pose."""
        self.origin = np.asarray(kappa0, dtype=float).copy()

    def _ramp(self, t: float) -> tuple[float, float]:
        """Return (g(t), r(t)): the integral of the ramp and the ramp itself."""
        T = self.ramp
        if t <= 0.0:
            return 0.0, 0.0
        if T <= 0.0 or t >= T:
            return t - 0.5 * T, 1.0
        u = t / T
        r = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
        g = T * u ** 4 * (2.5 - 3.0 * u + u * u)
        return g, r

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (kappa_d, kappa_d_dot) at time ``t`` [s] (the contract's verb).

        kappa_d = [x y z phi theta psi] [m, rad], kappa_d_dot its rate [m/s, rad/s];
        both new arrays.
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
