"""Super-twisting control with the adaptive gain law of the paper (eqs. 30, 37, 38-40).

For a sliding variable with sigma_dot = u + d (eq. 29), the super-twisting law is

    u = -K1 |sigma|^(1/2) sign(sigma) + v,    v_dot = -K2 sign(sigma)        (30), (37)

and the gains adapt as (eqs. 38-39, written in the paper with * in {z, phi, theta, psi,
q1, q2}):

    K1_dot = alpha / (psi + epsilon)        if |sigma| > epsilon,  else  -K1
    K2_dot = alpha / (2 |sigma|^(1/2))      if |sigma| > epsilon,  else  -K2

Our reading of the ambiguous symbols (the scanned text is garbled there):
  * ``psi`` in eq. 38 is not the yaw angle: eq. 40 defines it as psi = |sigma_dot|;
  * "sigma_* is got from sigma_*" means sigma_dot is obtained from sigma by a first-order
    filtered differentiator s/(tau s + 1) with time constant tau (not given in Table II;
    a parameter here);
  * all derivatives are integrated by forward Euler over the control period, with u_k
    computed from the gains and v held at t_k, then v, K1, K2 advanced.

Options, off by default:
  * ``gain_floor`` / ``gain_ceiling`` (> 0 to enable) clamp K1 and K2 after each update:
    the decay branch otherwise lets the gains fall towards zero while sigma stays inside
    the band, and the growth branch is unbounded while sigma stays outside it.
  * ``discretisation='implicit'``: the implicit (backward Euler) super-twisting of
    Brogliato, Polyakov and Efimov (IEEE TAC 2020). It solves
        s + h K1 |s|^(1/2) sign(s) + h^2 K2 sign(s) = sigma_k + h v_k
    for the predicted s = sigma_k+1 of the nominal sigma_dot = u; when
    |sigma_k + h v_k| <= h^2 K2 the solution is s = 0 with sign(s) the set-valued
    (sigma_k + h v_k)/(h^2 K2). Then u_k = (s - sigma_k)/h and v_k+1 = v_k - h K2 sign(s).
    It removes the numerical chattering of the explicit form at large gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kernels import loops_fast
from .filters import HeldFilteredDerivative
from .slots import param_slot, state_slot


@dataclass
class StwGains:
    """One loop's super-twisting gains (Table II; units those of its sigma)."""

    lam: float  # sliding surface slope lambda (eq. 25)
    k1_0: float
    k2_0: float
    alpha: float
    epsilon: float
    tau: float


def _sign(x: float) -> float:
    """Return the sign of ``x`` (0 at 0)."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class AdaptiveSuperTwisting:
    """One loop's super-twisting term u(sigma) with adaptive K1, K2.

    :param gains: the loop's gains (K1, K2 start at k1_0, k2_0).
    :param period: the control period h [s].
    :param gain_floor: K1, K2 kept >= it when > 0.
    :param gain_ceiling: K1, K2 kept <= it when > 0.
    :param discretisation: ``explicit`` (forward Euler) or ``implicit``.
    :param state: the loop's state array (LOOP_STATE floats of
        uam_core.kernels.loops_fast) that holds K1, K2, v and the differentiator
        (default: its own).
    :param params: the loop's parameter array (LOOP_PARAMS) for the gains (default: its own).
    :raises ValueError: for another discretisation.
    """

    k1 = state_slot(loops_fast.K1, 'the adapted gain K1')
    k2 = state_slot(loops_fast.K2, 'the adapted gain K2')
    v = state_slot(loops_fast.V, 'the integral term v [sigma\'s units/s]')
    sigma_dot = state_slot(loops_fast.SIGMA_DOT, 'the filtered rate of sigma of the last period')
    period = param_slot(loops_fast.PERIOD, 'the control period h [s]')
    floor = param_slot(loops_fast.FLOOR, 'K1, K2 kept >= it when > 0')
    ceiling = param_slot(loops_fast.CEILING, 'K1, K2 kept <= it when > 0')
    implicit = param_slot(loops_fast.IMPLICIT, 'the implicit discretisation', bool)

    def __init__(self, gains: StwGains, period: float, gain_floor: float = 0.0,
                 gain_ceiling: float = 0.0, discretisation: str = 'explicit', state=None,
                 params=None):
        if discretisation not in ('explicit', 'implicit'):
            raise ValueError(f'discretisation: {discretisation!r} is not explicit or implicit')
        self._s = np.zeros(loops_fast.LOOP_STATE) if state is None else state
        self._p = np.zeros(loops_fast.LOOP_PARAMS) if params is None else params
        self._p[loops_fast.LAW] = loops_fast.LAW_STWCA
        self.period = period
        self.gains = gains
        self.floor = gain_floor
        self.ceiling = gain_ceiling
        self.implicit = discretisation == 'implicit'
        self._diff = HeldFilteredDerivative(gains.tau, period, self._s, loops_fast.DIFF_STARTED,
                                            self._p, loops_fast.DIFF_A)
        self.reset()

    @property
    def gains(self) -> StwGains:
        """Return the StwGains (lambda, alpha and epsilon held in the parameter array too).

        :return: the gains.
        """
        return self._gains

    @gains.setter
    def gains(self, gains: StwGains) -> None:
        self._gains = gains
        p = self._p
        p[loops_fast.LAM], p[loops_fast.ALPHA] = gains.lam, gains.alpha
        p[loops_fast.EPSILON] = gains.epsilon

    def set_gains(self, gains: StwGains) -> None:
        """Change alpha, epsilon, lambda, tau live; the adapted K1, K2 are kept.

        :param gains: the new gains.
        """
        self.gains = gains
        self._diff.set_tau(gains.tau)

    def reset(self) -> None:
        """Restart from the initial gains, v = 0 and a fresh differentiator."""
        self.k1 = self.gains.k1_0
        self.k2 = self.gains.k2_0
        self.v = 0.0
        self.sigma_dot = 0.0
        self._diff.reset()

    def __call__(self, sigma: float) -> float:
        """Return u_STW for this period's sliding variable and advance v, K1, K2.

        :param sigma: the sliding variable sigma_k (eq. 25; [m/s] or [rad/s]).
        :return: u_k [sigma's units/s] (eq. 30, or the implicit form).
        """
        h, g = self.period, self.gains
        self.sigma_dot = self._diff(sigma)
        s = _sign(sigma)
        if self.implicit:
            u, s = self._implicit(sigma)
        else:
            u = -self.k1 * math.sqrt(abs(sigma)) * s + self.v  # eq. 30
        self.v -= h * self.k2 * s
        # Gain adaptation, eqs. 38-40.
        if abs(sigma) > g.epsilon:
            self.k1 += h * g.alpha / (abs(self.sigma_dot) + g.epsilon)
            self.k2 += h * g.alpha / (2.0 * math.sqrt(abs(sigma)))
        else:
            self.k1 -= h * self.k1
            self.k2 -= h * self.k2
        if self.floor > 0.0:
            self.k1 = max(self.k1, self.floor)
            self.k2 = max(self.k2, self.floor)
        if self.ceiling > 0.0:
            self.k1 = min(self.k1, self.ceiling)
            self.k2 = min(self.k2, self.ceiling)
        return u

    def _implicit(self, sigma: float) -> tuple[float, float]:
        """Return (u_k, sign of s) of the implicit super-twisting step."""
        return implicit_step(sigma, self.v, self.k1, self.k2, self.period)


def implicit_step(sigma: float, v: float, k1: float, k2: float,
                  h: float) -> tuple[float, float]:
    """One implicit (backward Euler) super-twisting step (module docstring).

    :param sigma: the sliding variable sigma_k.
    :param v: the integral term v_k [sigma's units/s].
    :param k1: K1 (>= 0).
    :param k2: K2 (>= 0).
    :param h: the period [s] (> 0).
    :return: (u_k, the sign of s in [-1, 1]: set-valued inside the band); the caller
        advances v_k+1 = v_k - h K2 sign.
    """
    target = sigma + h * v
    band = h * h * k2
    if abs(target) <= band:
        s_next = 0.0
        sgn = target / band if band > 0.0 else 0.0
    else:
        # r = |s_next|^(1/2) solves r^2 + h K1 r + h^2 K2 - |target| = 0, r >= 0.
        b = h * k1
        r = 0.5 * (-b + math.sqrt(b * b + 4.0 * (abs(target) - band)))
        sgn = _sign(target)
        s_next = sgn * r * r
    return (s_next - sigma) / h, sgn
