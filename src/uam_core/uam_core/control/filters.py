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
        """New time constant [s]; the filter's state is kept.

        :param tau: the time constant [s] >= 0.
        """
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
    Works on floats and numpy arrays.

    :param tau: the time constant [s] >= 0.
    :param period: the sampling period h [s] > 0.
    """

    def __init__(self, tau: float, period: float):
        self.period = period
        self.set_tau(tau)
        self._y = None

    def set_tau(self, tau: float) -> None:
        """New time constant [s]; the filter's state is kept.

        :param tau: the time constant [s] >= 0.
        """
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


class _HeldIn:
    """A filter on floats whose state [started, value] and gains live in a block's arrays.

    :param state: the block's state array; the filter's is at ``state[at]``,
        ``state[at + 1]``.
    :param params: the block's parameter array; the filter's 1 - exp(-h/tau) at
        ``params[a_at]``, and tau at ``params[tau_at]`` if given.
    """

    def __init__(self, state, at: int, params, a_at: int, tau_at: int | None = None):
        self._s, self._at = state, at
        self._p, self._a_at, self._tau_at = params, a_at, tau_at

    @property
    def _a(self) -> float:
        return float(self._p[self._a_at])

    @_a.setter
    def _a(self, a: float) -> None:
        self._p[self._a_at] = a

    def _get(self):
        return float(self._s[self._at + 1]) if self._s[self._at] else None

    def _put(self, value) -> None:
        if value is None:
            self._s[self._at] = 0.0
        else:
            self._s[self._at], self._s[self._at + 1] = 1.0, value


class HeldFilteredDerivative(_HeldIn, FilteredDerivative):
    """A :class:`FilteredDerivative` on floats, held in a block's arrays (see _HeldIn).

    :param tau: the time constant [s] >= 0.
    :param period: the sampling period h [s] > 0.
    :param state: the block's state array the filter's state is held in
        (:class:`_HeldIn`).
    :param at: the index of that state in ``state``.
    :param params: the block's parameter array.
    :param a_at: the index of the filter's coefficient in ``params``.
    """

    _z = property(_HeldIn._get, _HeldIn._put)

    def __init__(self, tau: float, period: float, state, at: int, params, a_at: int):
        _HeldIn.__init__(self, state, at, params, a_at)
        FilteredDerivative.__init__(self, tau, period)


class HeldLowPass(_HeldIn, LowPass):
    """A :class:`LowPass` on floats, held in a block's arrays (see _HeldIn).

    :param tau: the time constant [s] >= 0.
    :param period: the sampling period h [s] > 0.
    :param state: the block's state array the filter's state is held in.
    :param at: the index of that state in ``state``.
    :param params: the block's parameter array.
    :param a_at: the index of the filter's coefficient in ``params``.
    :param tau_at: the index of its time constant [s] in ``params``.
    """

    _y = property(_HeldIn._get, _HeldIn._put)

    @property
    def tau(self) -> float:
        """The time constant [s] (0: no filter).

        :return: tau [s].
        """
        return float(self._p[self._tau_at])

    @tau.setter
    def tau(self, tau: float) -> None:
        self._p[self._tau_at] = tau

    def __init__(self, tau: float, period: float, state, at: int, params, a_at: int,
                 tau_at: int):
        _HeldIn.__init__(self, state, at, params, a_at, tau_at)
        LowPass.__init__(self, tau, period)
