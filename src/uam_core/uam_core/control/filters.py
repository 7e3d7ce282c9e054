"""Filtered first-order differentiator, s / (tau s + 1), discretised exactly per period."""

import math


class FilteredDerivative:
    """y = d/dt of a signal through a first-order low-pass of time constant tau.

    tau = 0 gives the backward difference. The first sample initialises the filter so the
    output starts at zero instead of kicking.
    """

    def __init__(self, tau: float, period: float):
        self.period = period
        self.set_tau(tau)
        self._z = None

    def set_tau(self, tau: float) -> None:
        self.tau = tau
        self._a = 1.0 if tau <= 0.0 else 1.0 - math.exp(-self.period / tau)

    def reset(self) -> None:
        self._z = None

    def __call__(self, x: float) -> float:
        if self._z is None:
            self._z = x * 1.0  # a copy, for numpy arrays too
            return 0.0 * x
        if self.tau <= 0.0:
            y = (x - self._z) / self.period
            self._z = x * 1.0
            return y
        # State z tracks x with lag tau; (x - z)/tau is the filtered derivative.
        y = (x - self._z) / self.tau
        self._z = self._z + self._a * (x - self._z)
        return y
