"""Filtered first-order differentiator, s / (tau s + 1), discretised exactly per period."""

import math


class FilteredDerivative:
    """y = d/dt of a signal through a first-order low-pass of time constant tau.

    tau = 0 gives the backward difference (a = 1: z is the previous sample). The first
    sample initialises the filter so the output starts at zero instead of kicking.

    :param tau: the time constant [s] >= 0.
    :param period: the sampling period h [s] > 0. Works on floats and numpy arrays.
    """

    def __init__(self, tau: float, period: float):
        self.period = period
        self.set_tau(tau)
        self._z = None

    def set_tau(self, tau: float) -> None:
        """New time constant [s]; the filter's state is kept."""
        self._a = 1.0 if tau <= 0.0 else 1.0 - math.exp(-self.period / tau)

    def reset(self) -> None:
        """Forget the state: the next sample initialises the filter."""
        self._z = None

    def __call__(self, x: float) -> float:
        """Return the filtered derivative [x's units/s] after sample ``x``."""
        if self._z is None:
            self._z = x * 1.0  # a copy, for numpy arrays too
            return 0.0 * x
        # State z tracks x with lag tau (exact update for x held over the period); the
        # output is z's own change over the period, (z_k+1 - z_k)/h. Taking (x - z_k)/tau
        # instead overestimates every derivative by (h/tau)/(1 - exp(-h/tau)).
        step = self._a * (x - self._z)
        self._z = self._z + step
        return step / self.period


class LowPass:
    """First-order low-pass y_dot = (x - y) / tau, exact for x held over the period.

    y_k = y_k-1 + (1 - exp(-h/tau)) (x_k - y_k-1); the first sample sets y.

    tau = 0 is no filter: x is returned as it is (the very same value, bit for bit), which
    is how the switches that use this filter are off.
    Params: tau [s] >= 0, period h [s] > 0. Works on floats and numpy arrays.
    """

    def __init__(self, tau: float, period: float):
        self.period = period
        self.set_tau(tau)
        self._y = None

    def set_tau(self, tau: float) -> None:
        """New time constant [s]; the filter's state is kept."""
        self.tau = tau
        self._a = 1.0 if tau <= 0.0 else 1.0 - math.exp(-self.period / tau)

    def reset(self) -> None:
        """Forget the state: the next sample sets y."""
        self._y = None

    def __call__(self, x):
        """Return the filtered value after sample ``x`` (``x`` itself when tau = 0)."""
        if self.tau <= 0.0:
            return x
        if self._y is None:
            self._y = x * 1.0  # a copy, for numpy arrays too
        else:
            self._y = self._y + self._a * (x - self._y)
        return self._y
