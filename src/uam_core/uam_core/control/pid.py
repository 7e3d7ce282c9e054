"""PID on one axis (Table I gains; eqs. 23-24 for the outer x/y loops)."""

import numpy as np

from ..kernels import loops_fast
from .slots import param_slot, state_slot


class Pid:
    """u = kp e + ki int(e) + kd e_rate, the integral advanced by forward Euler after use.

    The caller passes the error rate it wants differentiated: eqs. 23-24 use -x_dot (the
    derivative on the measurement), the inner loops the error rate.

    :param kp: the proportional gain (units over those of the error, as ki and kd).
    :param ki: the integral gain [1/s].
    :param kd: the derivative gain [s].
    :param period: the control period [s].
    :param state: the loop's state array (LOOP_STATE floats of
        uam_core.kernels.loops_fast) to keep the integral in (default: its own).
    :param params: the loop's parameter array (LOOP_PARAMS) for the gains (default: its own).
    """

    kp = param_slot(loops_fast.KP, 'the proportional gain')
    ki = param_slot(loops_fast.KI, 'the integral gain [1/s]')
    kd = param_slot(loops_fast.KD, 'the derivative gain [s]')
    period = param_slot(loops_fast.PERIOD, 'the control period [s]')
    integral = state_slot(loops_fast.INTEGRAL, 'the integral of the error [e s]')

    def __init__(self, kp: float, ki: float, kd: float, period: float, state=None,
                 params=None):
        self._s = np.zeros(loops_fast.LOOP_STATE) if state is None else state
        self._p = np.zeros(loops_fast.LOOP_PARAMS) if params is None else params
        self.kp, self.ki, self.kd = kp, ki, kd
        self.period = period
        self.integral = 0.0

    def set_gains(self, kp: float, ki: float, kd: float) -> None:
        """Change the gains; the integral is kept.

        :param kp: the proportional gain.
        :param ki: the integral gain [1/s].
        :param kd: the derivative gain [s].
        """
        self.kp, self.ki, self.kd = kp, ki, kd

    def __call__(self, e: float, e_rate: float) -> float:
        """Return u for error ``e`` and the rate ``e_rate`` [e's units/s]; integrate e."""
        u = self.kp * e + self.ki * self.integral + self.kd * e_rate
        self.integral += e * self.period
        return u
