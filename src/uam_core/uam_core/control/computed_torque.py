"""Arm computed-torque control, eqs. 34-37, with super-twisting or PID in the outer loop.

    Gamma = M(q) nu_q + C(q, q_dot) q_dot + Q(q)                      (34)
    nu_q = q_ddot_r - lambda (q_dot - q_dot_r) + u_q                  (36), u_q of (37)

M, C and Q are those of the nominal arm (no payload) on a base held still at the measured
attitude, so Q is gravity as the tilted arm feels it. One inverse-dynamics pass (RNEA)
evaluates the whole right-hand side of eq. 34.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .. import kernels
from ..kernels import loops_fast
from ..model import NQ, UamModel
from ..physical import PhysicalParams
from ..params import ARM_LOOPS
from .gains import arm_loops
from ..signals import Measurement, References
from .quad import InnerLoop


class ComputedTorque:
    """The arm's joint torques of eq. 34 (a ``uam_core.contracts.Controller``).

    :param p: the parameters (the physical keys, ``control.law``, the q1, q2 loops').
    :param period: the control period Tc [s] (> 0).
    :param model: the nominal model (no payload), immutable, shared with the run's other
        blocks (default: built from ``p``); the controller makes its own workspace of it.
    """

    def __init__(self, p: dict, period: float, model: UamModel | None = None):
        self.period = period
        self.model = UamModel(PhysicalParams.from_params(p)) if model is None else model
        self._data = self.model.data()
        self.law = p['control.law']
        # the loops' states and gains, in arrays the compiled step reads too
        self._ls = np.zeros((len(ARM_LOOPS), loops_fast.LOOP_STATE))
        self._lp = np.zeros((len(ARM_LOOPS), loops_fast.LOOP_PARAMS))
        self.loops = [InnerLoop(lp, loop, period, state=self._ls[i], param_array=self._lp[i])
                      for i, (loop, lp) in enumerate(zip(ARM_LOOPS, arm_loops(p)))]
        self._q = np.zeros(NQ)
        self._v = np.zeros(NQ)
        self._a = np.zeros(NQ)
        self.nu = self._a[6:8]  # nu_q of eq. 36, the joints' accelerations RNEA takes
        self._fast = kernels.ENABLED  # the compiled scalar part (read once, here)
        if self._fast:  # compiled (or loaded from the cache) now, not at the first tick
            loops_fast.joint_loops.compile('(f8[:, ::1], f8[:, ::1], f8[::1], f8[::1], f8[::1], '
                                           'f8[::1])')

    def set_params(self, p: dict) -> None:
        """Take the joint loops' gains from ``p`` from the next period on.

        :param p: the parameters (the q1, q2 loops' gain keys).
        """
        for loop, lp in zip(self.loops, arm_loops(p, self.law)):
            loop.configure(lp)

    def step(self, meas: Measurement, ref: References) -> np.ndarray:
        """Compute the joint torques of this period and advance the loops' states.

        :param meas: the measured state at t_k.
        :param ref: the references of t_k (zeta_r [m, rad] and its two derivatives).
        :return: Gamma = (tau_q1, tau_q2) [N m], a new array.
        """
        zr, dzr, ddzr = ref.zeta, ref.zeta_dot, ref.zeta_ddot
        if self._fast:  # the same arithmetic compiled (uam_core.kernels.loops_fast)
            inp = np.array((*meas.q, *meas.dq, zr[4], zr[5], dzr[4], dzr[5], ddzr[4], ddzr[5],
                            *meas.euler), dtype=float)
            loops_fast.joint_loops(self._lp, self._ls, inp, self._q, self._v, self._a)
            tau = pin.rnea(self.model.pin, self._data, self._q, self._v, self._a)
            return tau[6:8].copy()
        for i, loop in enumerate(self.loops):
            # sigma_qi = q_dot_i - q_dot_ri + lambda_i (q_i - q_ri)  (eq. 37)
            self.nu[i] = loop(meas.q[i] - zr[4 + i], meas.dq[i] - dzr[4 + i], ddzr[4 + i])
        phi, theta, psi = meas.euler
        q, v, a = self._q, self._v, self._a
        q[3], q[4], q[5] = psi, theta, phi
        q[6:8] = meas.q
        v[6:8] = meas.dq
        a[6:8] = self.nu
        tau = pin.rnea(self.model.pin, self._data, q, v, a)
        return tau[6:8].copy()

    def adapted_gains(self, out=None) -> np.ndarray:
        """Return K1, K2 of the q1 and q2 loops (2, 2) (0 for PID): loop.stw.k1, .k2.

        :param out: an array (2, 2) to write them into (default: a new one).
        :return: ``out``, or the new array.
        """
        if out is None:
            return self._ls[:, loops_fast.K1:loops_fast.K2 + 1].copy()
        out[...] = self._ls[:, loops_fast.K1:loops_fast.K2 + 1]
        return out

    def diagnostics(self) -> dict:
        """Return the q1, q2 loops' diagnostics by loop name.

        :return: {'q1': ..., 'q2': ...}, each :meth:`InnerLoop.diagnostics`.
        """
        return {loop: blk.diagnostics() for loop, blk in zip(ARM_LOOPS, self.loops)}
