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

from ..model import NQ, PhysicalParams, UamModel
from ..params import ARM_LOOPS
from ..signals import Measurement, References
from .quad import InnerLoop


class ComputedTorque:
    def __init__(self, p: dict, period: float):
        self.model = UamModel(PhysicalParams.from_params(p))
        self._data = self.model.data()
        self.law = p['control.law']
        self.loops = [InnerLoop(self.law, p, loop, period) for loop in ARM_LOOPS]
        self._q = np.zeros(NQ)
        self._v = np.zeros(NQ)
        self._a = np.zeros(NQ)
        self.nu = np.zeros(2)

    def set_params(self, p: dict) -> None:
        for loop in self.loops:
            loop.set_params(p)

    def step(self, meas: Measurement, ref: References) -> np.ndarray:
        zr, dzr, ddzr = ref.zeta, ref.zeta_dot, ref.zeta_ddot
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

    def diagnostics(self) -> dict:
        return {loop: blk.diagnostics() for loop, blk in zip(ARM_LOOPS, self.loops)}
