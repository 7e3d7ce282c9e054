"""Closed-loop inverse kinematics, eq. 21: zeta_r and its derivatives from kappa_d.

    zeta_r_dot = J_zeta^+(zeta_r, theta, phi) T(eta_T,r) (kappa_d_dot + K e)
                 - J_zeta^+ J_beta(zeta_r, theta, phi) [theta_dot phi_dot]^T          (21)

with e = kappa_d - kappa_r, kappa_r the forward kinematics (eq. 19) of zeta_r and the
measured theta, phi, and J^+ = J^T (J J^T + mu^2 I)^-1 the damped least-squares inverse.
T(eta_T,r) is block diag(I, T of eq. 20): it turns the Euler-rate part into an angular
velocity. zeta_r is integrated by forward Euler over the control period; zeta_r_ddot is
the filtered derivative of zeta_r_dot.

``clik.rate_filter`` [s] (0 = off, the default) low-passes the measured [theta_dot
phi_dot] of the J_beta term before use (issue 11, cause b: the measured rates carry the
attitude loops' chattering into zeta_r_dot and, differentiated, into zeta_r_ddot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv

from . import kernels
from .control.filters import FilteredDerivative, LowPass
from .kinematics import Kinematics, euler_rate_matrix, wrap_angle
from .model import UamModel
from .physical import PhysicalParams
from .signals import Measurement, References
from .trajectory import make_trajectory


@dataclass(frozen=True)
class ClikParams:
    """The CLIK gains, typed, built once from the schema's ``clik.*`` keys.

    gain: K of eq. 21, diagonal (six) [1/s]; damping: mu of the damped least-squares
    inverse; acceleration_filter: time constant of the filter on zeta_r_ddot [s];
    rate_filter: low-pass time constant on the measured theta_dot, phi_dot [s] (0 = off).
    """

    gain: tuple[float, ...]
    damping: float
    acceleration_filter: float
    rate_filter: float

    @classmethod
    def from_params(cls, p: dict) -> 'ClikParams':
        """Build them from the flat parameters ``p`` (checked by uam_core.params).

        :param p: the checked flat parameters (``clik.*``).
        :return: CLIK's gains and filter constants.
        """
        return cls(tuple(p['clik.gain']), p['clik.damping'], p['clik.acceleration_filter'],
                   p['clik.rate_filter'])


class Clik:
    """Closed-loop inverse kinematics (``uam_core.contracts.ReferenceGenerator``).

    :param p: the parameters (the physical keys, ``trajectory`` and its group (``helix.*``,
        ...; uam_core.trajectory.make_trajectory), ``clik.gain`` [1/s],
        ``clik.damping``, ``clik.acceleration_filter`` [s], ``clik.rate_filter`` [s]).
    :param period: the control period Tc [s] (> 0).
    :param model: the nominal model, immutable, shared with the run's other blocks
        (default: built from ``p``); CLIK makes its own workspace of it.
    :param trajectory_params: the trajectory's typed parameters, built once
        (``uam_core.mission.MissionParams.path``; default: built from ``p``).
    :raises ValueError: for an unknown ``trajectory``.
    """

    def __init__(self, p: dict, period: float, model: UamModel | None = None,
                 trajectory_params=None):
        self.period = period
        model = UamModel(PhysicalParams.from_params(p)) if model is None else model
        self.kin = Kinematics(model)
        self.trajectory = make_trajectory(p, trajectory_params)  # kappa_d(t)
        self.params = ClikParams.from_params(p)
        self._dd = FilteredDerivative(self.params.acceleration_filter, period)
        self._rates = LowPass(self.params.rate_filter, period)  # [theta_dot, phi_dot]
        self.configure(self.params)
        self.zeta_r = None
        self.error = np.zeros(6)
        self._fast = None  # the compiled rate (uam_core.kernels.clik_fast), when enabled
        if kernels.ENABLED:
            from .kernels.clik_fast import ClikRate
            self._fast = ClikRate(self.kin)

    @property
    def helix(self):
        """The trajectory (its name from when the helix was the only one).

        :return: the trajectory this CLIK follows (a ``uam_core.contracts.Trajectory``).
        """
        return self.trajectory

    def set_params(self, p: dict) -> None:
        """Take ``clik.*`` from ``p`` from the next step on; zeta_r and filters are kept.

        :param p: the parameters (``clik.*``).
        """
        self.configure(ClikParams.from_params(p))

    def configure(self, params: ClikParams) -> None:
        """Take these gains from the next step on; zeta_r and the filters' states are kept.

        :param params: the new gains and filter constants (:class:`ClikParams`).
        """
        self.params = params
        self.K = np.array(params.gain)
        self.mu2 = params.damping ** 2
        self._damp = self.mu2 * np.eye(6)
        self._dd.set_tau(params.acceleration_filter)
        self._rates.set_tau(params.rate_filter)

    def reset(self, meas: Measurement) -> None:
        """Start from the measured configuration; the trajectory starts at its end effector.

        :param meas: the measured state whose zeta starts zeta_r.
        """
        q8 = meas.q8()
        self.zeta_r = q8[[0, 1, 2, 3, 6, 7]].copy()
        self.trajectory.start(self.kin.kappa(q8))
        self._dd.reset()
        self._rates.reset()

    def step(self, meas: Measurement) -> References:
        """Compute the references of t_k = ``meas.t`` and advance zeta_r by one period.

        The first call starts from ``meas`` (:meth:`reset`).

        :param meas: the measured state at t_k [s].
        :return: References(t, zeta_r [m, rad], zeta_r_dot, zeta_r_ddot, kappa_d) at t_k.
        :raises numpy.linalg.LinAlgError: if the damped least-squares system cannot be
            solved (not positive definite: a damping of zero at a singularity).
        """
        if self.zeta_r is None:
            self.reset(meas)
        phi, theta, _ = meas.euler
        dphi, dtheta, _ = meas.euler_rate
        kappa_d, kappa_d_dot = self.trajectory.sample(meas.t)
        zr = self.zeta_r
        q8 = np.array((zr[0], zr[1], zr[2], zr[3], theta, phi, zr[4], zr[5]))
        rates = self._rates(np.array((dtheta, dphi)))
        rate = self._rate if self._fast is None else self._fast  # the same numbers
        e, zeta_dot = rate(q8, kappa_d, kappa_d_dot, self.K, self.mu2, rates)
        self.error = e
        zeta_ddot = self._dd(zeta_dot)
        ref = References(meas.t, zr, zeta_dot, zeta_ddot, kappa_d)
        self.zeta_r = zr + self.period * zeta_dot
        return ref

    def _rate(self, q8, kappa_d, kappa_d_dot, K, mu2, rates):
        """Return (e, zeta_r_dot) of eq. 21 at q8 = [zeta_r, theta, phi] (the reference).

        :param q8: the coordinates [m, rad] of the forward kinematics, kappa_r.
        :param kappa_d: the desired pose (6,) [m, rad]; ``kappa_d_dot`` its rate.
        :param K: the gain (6,) [1/s]; ``mu2`` the damping squared (in ``self._damp``).
        :param rates: the measured [theta_dot, phi_dot] [rad/s], filtered.
        :raises numpy.linalg.LinAlgError: when the damped system is not positive definite.
        """
        kappa_r, _, Jz, Jb = self.kin.pose_and_jacobians(q8)
        e = kappa_d - kappa_r
        e[3:] = [wrap_angle(a) for a in e[3:].tolist()]
        w = kappa_d_dot + K * e
        # T multiplies the rates in the order psi, theta, phi; kappa holds phi, theta, psi.
        T = euler_rate_matrix(kappa_r[3], kappa_r[4], kappa_r[5])
        twist = np.concatenate((w[:3], T @ w[5:2:-1]))
        b = twist - Jb @ rates
        # J^+ b = J^T (J J^T + mu^2 I)^-1 b; the matrix is symmetric positive definite.
        _, y, info = dposv(Jz @ Jz.T + self._damp, b)
        if info != 0:
            raise np.linalg.LinAlgError(f'CLIK: damped least squares failed (info {info})')
        return e, Jz.T @ y
