"""Quadrotor controller: outer PID on x, y (eqs. 22-24), inner z/roll/pitch/yaw loops.

Inner loops are either the adaptive super-twisting (``stwca``, eqs. 25-33) or PID
(``pid``, Table I). STWCA keeps the model compensation of eqs. 28 and 31-33 (gravity, tilt,
gyroscopic terms, reference acceleration feed-forward) and adds -lambda e_dot + u_STW. The
PID baseline is plain feedback at the acceleration level, kp e + ki int(e) + kd e_dot
scaled by the mass or inertia, with gravity and tilt compensation on z only (a PID
baseline in the usual sense; the paper does not write its PID law out). The controller's
model is the nominal one: UAV plus arm links, no payload.

Switches (issue 11's candidate causes; the defaults are the behaviour above, bit for bit):
  * ``control.mass_model``: the mass of eqs. 22 and 28, ``uav_and_links`` (default) or
    ``uav`` (the UAV alone, as the paper's text says);
  * ``control.thrust_filter`` [s]: eq. 22 divides by a low-passed U1 instead of this
    tick's (0 = off), so that phi_d, theta_d do not carry U1's chattering into the filter
    that differentiates them twice for eqs. 31-32;
  * ``control.pid.feedforward``: ``none`` (default, plain feedback) or ``full``: the PID
    baseline gets the model terms STWCA has, the reference accelerations and the
    gyroscopic terms of eqs. 31-33.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernels
from ..kernels import loops_fast
from ..kinematics import wrap_angle
from ..params import QUAD_LOOPS, ParamError
from ..signals import Measurement, References
from .filters import HeldFilteredDerivative, HeldLowPass
from .gains import STW_LAWS, LoopParams, QuadParams, model_mass  # noqa: F401 - imported from here
from .implicit_stw import ImplicitAdaptiveSuperTwisting
from .pid import Pid
from .slots import param_slot, state_slot
from .super_twisting import AdaptiveSuperTwisting

_LAW_CODE = {'pid': loops_fast.LAW_PID, 'stwca': loops_fast.LAW_STWCA,
             'implicit_stw': loops_fast.LAW_IMPLICIT_STW}


class InnerLoop:
    """One inner loop: returns the commanded acceleration of its coordinate.

    STWCA: a = a_r - lambda e_dot + u with sigma = e_dot + lambda e  (eqs. 25, 28, 31-33)
    PID:   a = a_r - (kp e + ki int(e) + kd e_dot)
    where e = measured - reference.

    :param params: the loop's law and gains (``LoopParams.from_params``).
    :param loop: the loop's name (z, roll, pitch, yaw, q1, q2).
    :param period: the control period [s].
    :param feedforward: the PID adds the reference acceleration a_ref.
    :param state: the array (LOOP_STATE floats of uam_core.kernels.loops_fast) that holds
        the loop's state, its controller's compiled kernel reading it too (default: its own).
    :param param_array: the array (LOOP_PARAMS floats) that holds its gains (default: its own).
    :raises ParamError: for a law with no compiled code (``_LAW_CODE``), one line.
    """

    sigma = state_slot(loops_fast.SIGMA,
                       'sigma (STWCA) or the error rate (PID) of the last period')
    feedforward = param_slot(loops_fast.FEEDFORWARD, 'the PID adds a_ref', bool)

    def __init__(self, params: LoopParams, loop: str, period: float, feedforward: bool = True,
                 state=None, param_array=None):
        self._s = np.zeros(loops_fast.LOOP_STATE) if state is None else state
        self._p = np.zeros(loops_fast.LOOP_PARAMS) if param_array is None else param_array
        self.law, self.loop = params.law, loop
        if self.law not in _LAW_CODE:  # a law registered in the schema, not here
            raise ParamError(f'control.law: {self.law}: no code in uam_core.control.quad.'
                             f'_LAW_CODE (and no branch in uam_core.kernels.loops_fast): '
                             f'docs/contributing.md, adding a controller')
        self._p[loops_fast.LAW], self._p[loops_fast.PERIOD] = _LAW_CODE[self.law], period
        self.feedforward = feedforward
        held = {'state': self._s, 'params': self._p}
        if self.law == 'stwca':
            self.stw = AdaptiveSuperTwisting(params.stw, period, params.gain_floor,
                                             params.gain_ceiling, params.discretisation, **held)
        elif self.law == 'implicit_stw':
            self.stw = ImplicitAdaptiveSuperTwisting(params.stw, period, **held)
        else:
            g = params.pid
            self.pid = Pid(g.kp, g.ki, g.kd, period, **held)
        self.sigma = 0.0

    def set_params(self, p: dict) -> None:
        """Take this loop's gains from ``p``; the adapted gains and integrals are kept.

        :param p: the parameters (this loop's gain keys).
        """
        self.configure(LoopParams.from_params(p, self.law, self.loop))

    def configure(self, params: LoopParams) -> None:
        """Take these gains (of this loop's law); the adapted gains and integrals are kept.

        :param params: the loop's new parameters (:class:`LoopParams`, of this law).
        """
        if self.law == 'stwca':
            self.stw.set_gains(params.stw)
            self.stw.floor = params.gain_floor
            self.stw.ceiling = params.gain_ceiling
        elif self.law == 'implicit_stw':
            self.stw.set_gains(params.stw)
        else:
            g = params.pid
            self.pid.set_gains(g.kp, g.ki, g.kd)

    def __call__(self, e: float, e_dot: float, a_ref: float) -> float:
        """Return the commanded acceleration of this period.

        :param e: the error, measured - reference [m or rad].
        :param e_dot: its rate [m/s or rad/s].
        :param a_ref: the reference acceleration [m/s^2 or rad/s^2].
        :return: the commanded acceleration [m/s^2 or rad/s^2].
        """
        if self.law in STW_LAWS:
            lam = self.stw.gains.lam
            self.sigma = e_dot + lam * e  # eq. 25
            return a_ref - lam * e_dot + self.stw(self.sigma)
        self.sigma = e_dot
        return (a_ref if self.feedforward else 0.0) - self.pid(e, e_dot)

    def diagnostics(self) -> dict:
        """Return sigma, K1, K2 (STWCA) or the error rate and integral (PID).

        :return: {'sigma', 'K1', 'K2'} or {'e_dot', 'integral'}, floats.
        """
        if self.law in STW_LAWS:
            return {'sigma': self.sigma, 'k1': self.stw.k1, 'k2': self.stw.k2}
        return {'error_rate': self.sigma, 'integral': self.pid.integral}


class QuadController:
    """Body wrench U1..U4 from the measured state and the CLIK references.

    A ``uam_core.contracts.Controller``.

    :param p: the parameters (``control.*``, ``uav.inertia`` [kg m^2], the masses [kg],
        ``gravity`` [m/s^2]).
    :param period: the control period Tc [s] (> 0).
    :raises ValueError: for an unknown ``control.mass_model`` or STW discretisation.
    """

    Ixx = param_slot(loops_fast.Q_IXX, 'the UAV inertia about x_B [kg m^2]')
    Iyy = param_slot(loops_fast.Q_IYY, 'about y_B [kg m^2]')
    Izz = param_slot(loops_fast.Q_IZZ, 'about z_B [kg m^2]')
    mass = param_slot(loops_fast.Q_MASS, 'the mass of eqs. 22 and 28 [kg]')
    g = param_slot(loops_fast.Q_GRAVITY, 'gravity [m/s^2]')
    model_based = param_slot(loops_fast.Q_MODEL_BASED, 'the inner loops carry the model terms',
                             bool)
    phi_d = state_slot(loops_fast.Q_PHI_D, 'phi_d of eq. 22 of the last period [rad]')
    theta_d = state_slot(loops_fast.Q_THETA_D, 'theta_d of eq. 22 of the last period [rad]')

    def __init__(self, p: dict, period: float):
        self.period = period
        params = QuadParams.from_params(p)
        self.params = params
        self.law = params.law
        # Every state and gain in four arrays (layout: uam_core.kernels.loops_fast), which
        # the objects below read and write, and the compiled step too when it is enabled.
        self._s, self._p = np.zeros(loops_fast.QUAD_STATE), np.zeros(loops_fast.QUAD_PARAMS)
        # rows: z roll pitch yaw, outer x y
        self._ls = np.zeros((loops_fast.QUAD_ROWS, loops_fast.LOOP_STATE))
        self._lp = np.zeros((loops_fast.QUAD_ROWS, loops_fast.LOOP_PARAMS))
        self._p[loops_fast.Q_PERIOD] = period
        self.Ixx, self.Iyy, self.Izz = params.inertia
        self.mass = params.mass  # nominal: no payload
        self.g = params.gravity
        self.outer = {ax: Pid(g.kp, g.ki, g.kd, period, self._ls[i], self._lp[i])
                      for i, (ax, g) in enumerate(zip('xy', params.outer), 4)}
        # The PID baseline is plain feedback (no reference feed-forward, no gyroscopic
        # compensation; gravity and tilt compensation on z only) unless its feed-forward
        # switch is on; STWCA is eqs. 28, 31-33.
        self.model_based = params.model_based
        self.inner = {loop: InnerLoop(lp, loop, period, self.model_based, self._ls[i],
                                      self._lp[i])
                      for i, (loop, lp) in enumerate(zip(QUAD_LOOPS, params.loops))}
        s, q = self._s, self._p
        # the U1 of eq. 22
        self._u1 = HeldLowPass(params.thrust_filter, period, s, loops_fast.Q_U1, q,
                               loops_fast.Q_U1_A, loops_fast.Q_U1_TAU)
        tau = params.attitude_reference_filter
        # phi_d, theta_d come from eq. 22 each tick; their rates and accelerations, which
        # eqs. 31-32 need, by filtered differentiation.
        self._d1 = {'phi': HeldFilteredDerivative(tau, period, s, loops_fast.Q_D1_PHI, q,
                                                  loops_fast.Q_D1_PHI_A),
                    'theta': HeldFilteredDerivative(tau, period, s, loops_fast.Q_D1_THETA, q,
                                                    loops_fast.Q_D1_THETA_A)}
        self._d2 = {'phi': HeldFilteredDerivative(tau, period, s, loops_fast.Q_D2_PHI, q,
                                                  loops_fast.Q_D2_PHI_A),
                    'theta': HeldFilteredDerivative(tau, period, s, loops_fast.Q_D2_THETA, q,
                                                    loops_fast.Q_D2_THETA_A)}
        self.phi_d = self.theta_d = 0.0
        self._fast = kernels.ENABLED  # the compiled step (read once, at construction)
        if self._fast:  # compiled (or loaded from the cache) now, not at the first tick
            loops_fast.quad_step.compile('(f8[::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[::1], '
                                         'f8[::1])')

    def set_params(self, p: dict) -> None:
        """Live gain change: takes effect at the next tick; integrators are kept.

        :param p: the parameters (the controller's gain keys).
        """
        self.configure(QuadParams.from_params(p, self.law))

    def configure(self, params: QuadParams) -> None:
        """Take these parameters from the next tick on (the law stays); states are kept.

        :param params: the new parameters (:class:`QuadParams`, of this law).
        """
        self.params = params
        for ax, g in zip('xy', params.outer):
            self.outer[ax].set_gains(g.kp, g.ki, g.kd)
        self.mass = params.mass
        self.model_based = params.model_based
        for loop, lp in zip(self.inner.values(), params.loops):
            loop.configure(lp)
            loop.feedforward = self.model_based
        self._u1.set_tau(params.thrust_filter)
        for d in (*self._d1.values(), *self._d2.values()):
            d.set_tau(params.attitude_reference_filter)

    def step(self, meas: Measurement, ref: References) -> np.ndarray:
        """Compute the wrench of this period (eqs. 22-33) and advance the loops' states.

        :param meas: the measured state at t_k.
        :param ref: the references of t_k (zeta_r [m, rad] and its two derivatives).
        :return: U1..U4 [N, N m, N m, N m], a new array (before the mixer's limits).
        """
        if self._fast:  # the same arithmetic compiled (uam_core.kernels.loops_fast)
            out = np.empty(4)
            loops_fast.quad_step(self._p, self._s, self._lp, self._ls,
                                 np.array((*meas.euler, *meas.euler_rate, *meas.position,
                                           *meas.velocity, *ref.zeta, *ref.zeta_dot,
                                           *ref.zeta_ddot),
                                          dtype=float), out)
            return out
        phi, theta, psi = meas.euler
        dphi, dtheta, dpsi = meas.euler_rate
        x, y, z = meas.position
        vx, vy, vz = meas.velocity
        zr, dzr, ddzr = ref.zeta, ref.zeta_dot, ref.zeta_ddot
        m, g = self.mass, self.g
        # Altitude, eq. 28.
        az = self.inner['z'](z - zr[2], vz - dzr[2], ddzr[2])
        U1 = m * (az + g) / (math.cos(theta) * math.cos(phi))
        # Outer x/y PID, eqs. 23-24 (derivative on the measured velocity, as written).
        v_phi = self.outer["x"](zr[0] - x, -vx)
        v_theta = self.outer["y"](zr[1] - y, -vy)
        # Desired roll and pitch, eq. 22 (U1 > 0 in flight; guarded against a zero).
        k = m / max(self._u1(U1), 1e-6 * m * g)
        sp, cp = math.sin(psi), math.cos(psi)
        phi_d = k * (sp * v_phi - cp * v_theta)
        theta_d = k * (cp * v_phi + sp * v_theta)
        self.phi_d, self.theta_d = phi_d, theta_d
        dphi_d = self._d1['phi'](phi_d)
        dtheta_d = self._d1['theta'](theta_d)
        ddphi_d = self._d2['phi'](dphi_d)
        ddtheta_d = self._d2['theta'](dtheta_d)
        Ixx, Iyy, Izz = self.Ixx, self.Iyy, self.Izz
        a_phi = self.inner['roll'](phi - phi_d, dphi - dphi_d, ddphi_d)
        a_theta = self.inner['pitch'](theta - theta_d, dtheta - dtheta_d, ddtheta_d)
        a_psi = self.inner['yaw'](wrap_angle(psi - zr[3]), dpsi - dzr[3], ddzr[3])
        U2, U3, U4 = Ixx * a_phi, Iyy * a_theta, Izz * a_psi
        if self.model_based:
            U2 -= (Iyy - Izz) * dtheta * dpsi  # eq. 31
            U3 -= (Izz - Ixx) * dphi * dpsi  # eq. 32
            U4 -= (Ixx - Iyy) * dtheta * dphi  # eq. 33
        return np.array([U1, U2, U3, U4])

    def adapted_gains(self, out=None) -> np.ndarray:
        """Return K1, K2 of the z, roll, pitch, yaw loops (4, 2) (0 for PID): loop.stw.k1, .k2.

        :param out: an array (4, 2) to write them into (default: a new one).
        :return: ``out``, or the new array.
        """
        if out is None:
            return self._ls[:4, loops_fast.K1:loops_fast.K2 + 1].copy()
        out[...] = self._ls[:4, loops_fast.K1:loops_fast.K2 + 1]
        return out

    def diagnostics(self) -> dict:
        """Return each inner loop's diagnostics and phi_d, theta_d [rad] of the period.

        :return: {loop: its diagnostics} plus 'phi_d' and 'theta_d' [rad].
        """
        d = {loop: blk.diagnostics() for loop, blk in self.inner.items()}
        d['phi_d'], d['theta_d'] = self.phi_d, self.theta_d
        return d
