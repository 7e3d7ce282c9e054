"""Scenario disturbances: external forces on the UAV and a payload at the tip.

All forces are in the world frame, sampled at each control tick t_k = k Tc and held over
the period like the commands; ``sample(t)`` (``uam_core.contracts.Disturbance``; also
``force_world(t)``) is a function of t alone (the same value
however often and in whatever order it is asked), so batch mode and the sim node, which
both build a ``Disturbance(p)``, apply the same force bit for bit. The sum of:

* a step ``scenario.uav_force`` [N] from ``scenario.uav_force_start`` [s];
* a sinusoid ``scenario.sine_force.amplitude`` [N] sin(2 pi f (t - start)) from
  ``scenario.sine_force.start`` [s], f = ``scenario.sine_force.frequency`` [Hz];
* the drag of the wind from ``scenario.wind.start`` [s]: F = k |w| w, k =
  ``scenario.wind.drag_coefficient`` [N s^2/m^2], w the wind velocity [m/s]: a mean wind
  ``scenario.wind.speed`` along world x, plus Dryden turbulence, plus a 1-cosine gust.
  The vehicle's own velocity is neglected (a hovering vehicle, slow against the wind).

**Dryden turbulence** (MIL-F-8785C, MIL-HDBK-1797), frozen field carried by the mean wind
V: intensities ``scenario.dryden.intensity`` = (sigma_u, sigma_v, sigma_w) [m/s] and scale
lengths ``scenario.dryden.scale_length`` = (L_u, L_v, L_w) [m], u along the mean wind
(world x), v across it (world y), w vertical (world z)::

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2

(H_w as H_v with L_w, sigma_w). Each is realised in state space and discretised exactly at
Tc (the matrix exponential, and the noise covariance by Van Loan's method), started from
its stationary distribution and scaled so that its variance is sigma^2: the samples are
those of the continuous process at the ticks, with autocorrelation exp(-tau V / L_u) for u
and exp(-tau V / L) (1 - tau V / (2 L)) for v and w. Seeded by ``scenario.dryden.seed``.

**1-cosine gust** (MIL-F-8785C discrete gust): w_g(t) = A / 2 (1 - cos(2 pi (t - t0) / T))
for t0 <= t <= t0 + T, A = ``scenario.gust.amplitude`` [m/s] (world frame), t0 =
``scenario.gust.start``, T = ``scenario.gust.length`` [s].

The payload (``scenario.tip_weight`` newtons) is a point mass in the plant's model only:
the controllers do not know it. It is carried from ``scenario.tip_weight_start`` [s] on (0:
from the start): a payload picked up in flight, at rest, at the first tick at or after that
time (``payload_at``; the plant's ``carry`` keeps the momentum, so the velocity jumps).
"""

from __future__ import annotations

import math

import numpy as np

from .mission import Rates
from .params import ParamError
from .scenario import ScenarioParams

CHUNK = 4096  # turbulence samples drawn at a time (the stream does not depend on it)


def _shape(kind: str, T: float):
    """Return (A, B, C) of the unit-gain Dryden filter of time constant T = L / V [s]."""
    if kind == 'u':  # 1 / (1 + T s)
        return np.array([[-1.0 / T]]), np.array([[1.0]]), np.array([[1.0 / T]])
    # (1 + sqrt(3) T s) / (1 + T s)^2, controllable canonical form
    A = np.array([[0.0, 1.0], [-1.0 / T ** 2, -2.0 / T]])
    return A, np.array([[0.0], [1.0]]), np.array([[1.0 / T ** 2, math.sqrt(3.0) / T]])


class Dryden:
    """Dryden turbulence velocities [m/s] (u, v, w) at the ticks k Tc, k = 0, 1, ...

    The k-th sample depends on the seed alone (drawn in order, on demand, and kept).

    :param sigma: the intensities (3,) [m/s].
    :param lengths: the scale lengths (3,) [m].
    :param airspeed: the mean wind V [m/s] > 0 that carries the field.
    :param tc: the sampling period [s].
    :param seed: the random generator's seed.
    """

    def __init__(self, sigma, lengths, airspeed: float, tc: float, seed: int):
        from scipy.linalg import block_diag, expm, solve_continuous_lyapunov
        blocks = [_shape(kind, L / airspeed) for kind, L in zip('uvw', lengths)]
        A = block_diag(*(b[0] for b in blocks))
        B = block_diag(*(b[1] for b in blocks))
        C = block_diag(*(b[2] for b in blocks))
        n = A.shape[0]
        P = solve_continuous_lyapunov(A, -B @ B.T)  # stationary state covariance
        # scale each output to its intensity: C P C^T = diag(sigma^2)
        C = np.diag(np.asarray(sigma, float) / np.sqrt(np.diag(C @ P @ C.T))) @ C
        # Van Loan: exp([[-A, BB^T], [0, A^T]] tc) gives Ad and Qd
        M = np.zeros((2 * n, 2 * n))
        M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
        E = expm(M * tc)
        self.Ad = E[n:, n:].T
        Qd = self.Ad @ E[:n, n:]
        self.Ld = np.linalg.cholesky(0.5 * (Qd + Qd.T))
        self.C = C
        self.rng = np.random.default_rng(seed)
        self.x = np.linalg.cholesky(P) @ self.rng.standard_normal(n)
        self.samples = np.zeros((0, 3))

    def _draw(self) -> None:
        n = self.Ad.shape[0]
        noise = (self.rng.standard_normal((CHUNK, n)) @ self.Ld.T).tolist()
        # x_k+1 = Ad x_k + noise_k on floats, the non-zero entries of Ad only (block diagonal)
        rows = [[(j, float(a)) for j, a in enumerate(self.Ad[i]) if a != 0.0] for i in range(n)]
        x = self.x.tolist()
        out = []
        for e in noise:
            out.append(x)
            x = [sum(a * x[j] for j, a in row) + e[i] for i, row in enumerate(rows)]
        self.x = np.array(x)
        self.samples = np.vstack((self.samples, np.array(out) @ self.C.T))

    def at(self, k: int) -> np.ndarray:
        """Return the turbulence velocity (u, v, w) [m/s] at tick ``k`` >= 0.

        :param k: the tick index (>= 0).
        :return: the velocity (3,) [m/s], drawn once per tick and kept.
        """
        while k >= len(self.samples):
            self._draw()
        return self.samples[k]


class Disturbance:
    """The scenario's force on the UAV and its payload (``uam_core.contracts.Disturbance``).

    :param p: the parameters (``scenario.*``, ``gravity``; ``rates.*`` without ``rates``).
    :param scenario: the ``scenario.*`` values as a typed object built once (default:
        built from ``p``; uam_core.scenario.ScenarioParams).
    :param rates: the run's typed rates, whose control period Tc [s] the turbulence is
        sampled at (default: built from ``p``; uam_core.mission.Rates).
    :raises uam_core.params.ParamError: for Dryden turbulence without a mean wind to
        carry it, or a seed that is not a whole number.
    """

    def __init__(self, p: dict, scenario: ScenarioParams | None = None,
                 rates: Rates | None = None):
        s = ScenarioParams.from_params(p) if scenario is None else scenario
        self.scenario = s
        self.force = np.array(s.uav_force)
        self.start = s.uav_force_start
        self.payload_mass = s.tip_weight / p['gravity'] if p['gravity'] > 0 else 0.0
        self.payload_start = s.tip_weight_start
        self.tc = (Rates.from_params(p) if rates is None else rates).control_period
        self.sine = np.array(s.sine.amplitude)
        self.sine_f = s.sine.frequency
        self.sine_start = s.sine.start
        self.has_sine = bool(self.sine.any()) and self.sine_f > 0.0
        self.k_drag = s.wind.drag_coefficient
        self.wind_start = s.wind.start
        self.mean_wind = np.array([s.wind.speed, 0.0, 0.0])
        self.gust = np.array(s.gust.amplitude)
        self.gust_start = s.gust.start
        self.gust_length = s.gust.length
        sigma = s.dryden.intensity
        self.dryden = None
        if any(sigma):
            if s.wind.speed <= 0.0:
                raise ParamError('scenario.wind.speed: must be > 0 with Dryden turbulence '
                                 '(scenario.dryden.intensity): the mean wind carries it')
            seed = s.dryden.seed
            if seed != math.floor(seed):
                raise ParamError(f'scenario.dryden.seed: {seed} is not a whole number')
            self.dryden = Dryden(sigma, s.dryden.scale_length, s.wind.speed, self.tc,
                                 int(seed))
        self.has_wind = self.k_drag > 0.0 and (
            self.dryden is not None or bool(self.mean_wind.any()) or bool(self.gust.any()))
        self.extra = self.has_sine or self.has_wind

    def wind(self, t: float) -> np.ndarray:
        """Return the wind velocity [m/s], world frame, at tick time ``t`` [s].

        Zero before ``scenario.wind.start``.

        :param t: the tick time [s].
        :return: the wind velocity (3,) [m/s].
        """
        if t < self.wind_start:
            return np.zeros(3)
        w = self.mean_wind.copy()
        if self.dryden is not None:
            w += self.dryden.at(int(round(t / self.tc)))
        if self.gust.any() and self.gust_start <= t <= self.gust_start + self.gust_length:
            w += 0.5 * self.gust * (1.0 - math.cos(2.0 * math.pi * (t - self.gust_start)
                                                   / self.gust_length))
        return w

    def payload_at(self, t: float) -> float:
        """Return the tip mass [kg] carried over the period from tick time ``t`` [s].

        ``scenario.tip_weight`` / g from ``scenario.tip_weight_start`` on, 0 before it.

        :param t: the tick time [s].
        :return: the tip mass [kg].
        """
        return self.payload_mass if t >= self.payload_start else 0.0

    def step_force(self, t: float) -> np.ndarray:
        """Return the step scenario.uav_force [N] at tick time ``t`` [s] (0 before it).

        :param t: the tick time [s].
        :return: the force (3,) [N], world frame (the held array itself: do not change it).
        """
        return self.force if t >= self.start else np.zeros(3)

    def sample(self, t: float) -> np.ndarray:
        """Return the force on the UAV [N], world frame, at tick time ``t`` [s].

        The contract's verb; the same value however often and in whatever order asked
        (the step alone is returned as the object held: do not change it).

        :param t: the tick time [s].
        :return: the force (3,) [N], world frame.
        """
        step = self.step_force(t)
        if not self.extra:
            return step
        f = step.copy()
        if self.has_sine and t >= self.sine_start:
            f += self.sine * math.sin(2.0 * math.pi * self.sine_f * (t - self.sine_start))
        if self.has_wind:
            w = self.wind(t)
            f += self.k_drag * float(np.linalg.norm(w)) * w
        return f

    force_world = sample  # the name of the force before the contracts (uam_core.contracts)
