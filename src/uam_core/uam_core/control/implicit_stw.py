"""Implicit adaptive super-twisting: our third controller law (``implicit_stw``).

The paper's loops (``super_twisting.AdaptiveSuperTwisting``) integrate the super-twisting
law by forward Euler and adapt K1, K2 by eqs. 38-39; at 1 kHz the explicit step chatters
(issue 11: U2's variation about 80 times PID's) and the adaptation drives the gains up
without a bound while sigma stays outside a narrow band. This law keeps the structure of
eqs. 25-37 (sigma = e_dot + lambda e, the model compensation) and changes three things:

1. **Implicit (backward Euler) discretisation** of

       u = -K1 |sigma|^(1/2) sign(sigma) + v,     v_dot = -K2 sign(sigma),

   after Brogliato, Polyakov and Efimov, "The implicit discretization of the
   super-twisting sliding-mode control algorithm", IEEE TAC 65(8), 2020: each period
   solves s + H K1 |s|^(1/2) sign(s) + H^2 K2 sign(s) = sigma_k for the predicted s
   (``super_twisting.implicit_step``), the set-valued sign resolved exactly (inside the
   band |sigma_k| <= H^2 K2, s = 0 and sign(s) = sigma_k / (H^2 K2)), and applies
   u_k = v_k + (s - sigma_k) / H, then v_k+1 = v_k - h K2 sign(s). Two departures from
   their scheme, both ours:

   * v_k is taken as the known estimate of the perturbation (it is not in the right-hand
     side above, and is added to u afterwards). In their form, sigma_k + h v_k on the
     right, a constant perturbation d leaves sigma at h d in the steady state; here v
     converges to -d and sigma to 0 (tests/test_implicit_stw.py).
   * the step H (``horizon``) may be longer than the control period h: inside the band
     the law is then the linear u = v - sigma / H, v_dot = -sigma / H^2, whose gain 1/H
     is bounded. With H = h (the deadbeat 1/h = 1000 s^-1 at 1 kHz) the attitude loops
     and the arm's computed torque, each deadbeat on its own nominal model, excite each
     other through the arm's reaction (in our first trial, U2 varied 260 times PID's on
     10 s of the helix at 1 kHz).

2. **Gain adaptation of Shtessel, Taleb and Plestan**, "A novel adaptive-gain
   supertwisting sliding mode controller: methodology and application", Automatica 48(5),
   2012: K1 grows at ``rate`` while |sigma| is above the band ``mu``
   and decreases at the same rate inside it,

       K1_dot = rate sign(|sigma| - mu)          (K1 > K1_min),
       K2     = 2 epsilon K1 + beta_0 + 4 epsilon^2,

   so that K1 settles near the least gain that holds sigma in the band, instead of
   growing without bound (eqs. 38-39 of the paper grow K1 as 1/(|sigma_dot| + epsilon),
   which is large exactly when the loop is near its surface).

3. **A gain floor K1_min** (``k1_min`` > 0): STP's law raises K1 back above a small
   alpha_m at a constant rate; in discrete time we keep K1 >= K1_min after each update,
   the same bound without the limit cycle at alpha_m.

Our choices beside the literature, each a parameter: the rate of decrease inside the band
equals the rate of growth (STP's omega_1 sqrt(gamma_1 / 2), one number ``rate`` here),
the K1 update uses sigma_k (forward in time, as everything else of a period), and K1 is
also kept <= ``k1_max`` (the yaw loop, whose rotors have little authority, winds up
without it). A horizon under two periods is taken as two: with v_k out of the equation,
the band's linear law on the nominal sigma_dot = u + d, sampled at h, has its poles at
|z|^2 = 1 - h/H + (h/H)^2, on the unit circle at H = h (a lasting oscillation of period
6 h) and inside it for H > h. Written for this
project; no code was taken from the papers' authors or elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels import loops_fast
from .slots import param_slot, state_slot
from .super_twisting import implicit_step


@dataclass(frozen=True)
class ImplicitStwGains:
    """One loop's gains (units those of its sigma: [m/s] or [rad/s]).

    lam: sliding surface slope lambda (eq. 25) [1/s]; horizon: the step H [s] of the
    implicit discretisation (at least two periods; module docstring); k1_0: initial
    K1; k1_min, k1_max: the bounds on K1; rate: K1's change per second; band: the band mu
    on |sigma|; epsilon, beta_0: K2 = 2 epsilon K1 + beta_0 + 4 epsilon^2 (STP 2012).
    """

    lam: float
    horizon: float
    k1_0: float
    k1_min: float
    k1_max: float
    rate: float
    band: float
    epsilon: float
    beta_0: float

    def k2(self, k1: float) -> float:
        """Return K2 of K1 by the relation of Shtessel, Taleb and Plestan (2012).

        :param k1: K1.
        :return: K2 = 2 epsilon K1 + beta_0 + 4 epsilon^2.
        """
        return 2.0 * self.epsilon * k1 + self.beta_0 + 4.0 * self.epsilon ** 2


class ImplicitAdaptiveSuperTwisting:
    """One loop's implicit adaptive super-twisting term u(sigma) (module docstring).

    Has the attributes the inner loops read of the paper's law: ``gains`` (``.lam``),
    ``k1``, ``k2``, ``v``.

    :param gains: the loop's gains.
    :param period: the control period h [s] (> 0).
    :param state: the loop's state array (LOOP_STATE floats of
        uam_core.kernels.loops_fast) that holds K1, K2 and v (default: its own).
    :param params: the loop's parameter array (LOOP_PARAMS) for the gains (default: its own).
    """

    k1 = state_slot(loops_fast.K1, 'the adapted gain K1')
    k2 = state_slot(loops_fast.K2, 'K2 of K1 (ImplicitStwGains.k2)')
    v = state_slot(loops_fast.V, 'the estimate v of the perturbation [sigma\'s units/s]')
    period = param_slot(loops_fast.PERIOD, 'the control period h [s]')

    def __init__(self, gains: ImplicitStwGains, period: float, state=None, params=None):
        self._s = np.zeros(loops_fast.LOOP_STATE) if state is None else state
        self._p = np.zeros(loops_fast.LOOP_PARAMS) if params is None else params
        self._p[loops_fast.LAW] = loops_fast.LAW_IMPLICIT_STW
        self.period = period
        self.gains = gains
        self.reset()

    @property
    def gains(self) -> ImplicitStwGains:
        """Return the ImplicitStwGains (held in the parameter array too).

        :return: the gains.
        """
        return self._gains

    @gains.setter
    def gains(self, g: ImplicitStwGains) -> None:
        self._gains = g
        p = self._p
        p[loops_fast.LAM], p[loops_fast.HORIZON] = g.lam, g.horizon
        p[loops_fast.RATE], p[loops_fast.BAND] = g.rate, g.band
        p[loops_fast.K1_MIN], p[loops_fast.K1_MAX] = g.k1_min, g.k1_max
        p[loops_fast.IMPL_EPSILON], p[loops_fast.BETA_0] = g.epsilon, g.beta_0

    def set_gains(self, gains: ImplicitStwGains) -> None:
        """Take these gains from the next period on; the adapted K1 and v are kept.

        :param gains: the new gains.
        """
        self.gains = gains
        self.k1 = min(max(self.k1, gains.k1_min), gains.k1_max)
        self.k2 = gains.k2(self.k1)

    def reset(self) -> None:
        """Restart from K1 = k1_0 (within the bounds) and v = 0."""
        g = self.gains
        self.k1 = min(max(g.k1_0, g.k1_min), g.k1_max)
        self.k2 = g.k2(self.k1)
        self.v = 0.0

    def __call__(self, sigma: float) -> float:
        """Return u_k for this period's sliding variable and advance v and K1.

        :param sigma: the sliding variable sigma_k (eq. 25; [m/s] or [rad/s]).
        :return: u_k [sigma's units/s].
        """
        h, g = self.period, self.gains
        # v_k is the estimate of the perturbation: the implicit step is solved for the
        # rest, over the horizon H (module docstring, item 1).
        du, sgn = implicit_step(sigma, 0.0, self.k1, self.k2, max(g.horizon, 2.0 * h))
        u = self.v + du
        self.v -= h * self.k2 * sgn
        grow = 1.0 if abs(sigma) > g.band else -1.0
        self.k1 = min(max(self.k1 + h * g.rate * grow, g.k1_min), g.k1_max)
        self.k2 = g.k2(self.k1)
        return u
