"""Plants: the rotor mixer and two dynamics models, integrated with fixed-step RK4.

State x = [q, v] with q = [x y z psi theta phi q1 q2] (see model.py) and v = dq/dt.

* ``multibody``: exact floating-base dynamics by Pinocchio's ABA; the arm's reaction on the
  UAV is in the equations of motion.
* ``paper``: the UAV of eqs. 13-18 with the arm's base wrench (eqs. 8-12) from recursive
  Newton-Euler. The loop "UAV acceleration -> arm base wrench -> UAV acceleration" that
  Fig. 2 draws is algebraic; it is solved exactly each evaluation (it is linear in the
  accelerations) instead of being broken by a delay.

Commands are held (zero-order hold) over a control period: the body wrench U1..U4 after
the mixer's rotor speed limits, and the joint torques.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from . import kernels
from .model import NQ, UamModel
from .physical import PhysicalParams, UavParams


class PlantDiverged(RuntimeError):
    """The integrated state is no longer finite."""


class Mixer:
    """The rotor mixer of a '+' quadrotor: body wrench <-> rotor speeds.

    Rotor 1 on +x_B, 2 on +y_B, 3 on -x_B, 4 on -y_B; 1 and 3 spin so that their drag
    torque is -z_B, 2 and 4 +z_B::

        U1 = b sum(W_i^2)          U2 = b l (W2^2 - W4^2)
        U3 = b l (W3^2 - W1^2)     U4 = d (W2^2 + W4^2 - W1^2 - W3^2)

    :param uav: the UAV's parameters (b, d, l, the rotor speed limits [rad/s]).
    """

    def __init__(self, uav: UavParams):
        b, d, arm = uav.thrust_coefficient, uav.drag_coefficient, uav.rotor_arm_length
        self.A = np.array([[b, b, b, b],
                           [0.0, b * arm, 0.0, -b * arm],
                           [-b * arm, 0.0, b * arm, 0.0],
                           [-d, d, -d, d]])
        self.A_inv = np.linalg.inv(self.A)
        self._A_inv_rows = self.A_inv.tolist()
        self.w_min, self.w_max = uav.rotor_speed_min, uav.rotor_speed_max
        self._fast = None  # the compiled rotor_speeds (uam_core.kernels), when enabled
        if kernels.ENABLED:
            from .kernels import mixer_fast
            self._fast = mixer_fast.rotor_speeds
            # compiled (or loaded from the cache) now, not at a tick
            self._fast.compile('(f8[:, ::1], f8, f8, f8, f8, f8, f8, f8[::1])')

    def rotor_speeds(self, wrench) -> np.ndarray:
        """Return the rotor speeds [rad/s] for a wrench within the speed limits.

        When the rotors cannot give the whole wrench, it is given up in the order flight
        controller mixers use: yaw first, then roll and pitch, thrust last. With a drag
        coefficient this small the yaw torque available is a fraction of a newton metre,
        and clipping single rotors for it would throw away roll and pitch authority;
        clipping single rotors for a roll or pitch demand beyond reach would change the
        collective thrust (a demand of no thrust at all with a large roll torque would
        come out as half the maximum thrust). So: U1 is clamped to what four rotors give;
        at full or at zero thrust no torque is left, a trade-off a thrust-first mixer makes;
        (U2, U3) are scaled by one factor, keeping the torque's direction, until every
        rotor is in range; U4 is scaled into what is left. U1 is then exact (the torque
        columns of A^-1 sum to zero over the rotors).

        :param wrench: U1..U4 [N, N m, N m, N m] (a sequence or an array).
        :return: the four rotor speeds [rad/s], a new array.
        """
        U1, U2, U3, U4 = wrench.tolist() if isinstance(wrench, np.ndarray) else map(float, wrench)
        lo, hi = self.w_min * self.w_min, self.w_max * self.w_max
        if self._fast is not None:  # the same arithmetic compiled (kernels.mixer_fast)
            speeds = np.empty(4)
            self._fast(self.A_inv, lo, hi, U1, U2, U3, U4, speeds)
            return speeds
        rows = self._A_inv_rows
        # Scalar math: this runs at every control tick.
        exact = [r[0] * U1 + r[1] * U2 + r[2] * U3 + r[3] * U4 for r in rows]
        if all(lo <= w2 <= hi for w2 in exact):  # within reach: the wrench as asked
            return np.array([math.sqrt(w2) for w2 in exact])
        base = min(max(rows[0][0] * U1, lo), hi)  # the collective: U1 / 4b on every rotor
        base = [base] * 4
        tilt = [r[1] * U2 + r[2] * U3 for r in rows]
        s_tilt = _fit(base, tilt, lo, hi)
        base = [b + s_tilt * c for b, c in zip(base, tilt)]
        s_yaw = _fit(base, [r[3] * U4 for r in rows], lo, hi)
        # min/max only against rounding at the limits
        return np.array([math.sqrt(min(max(b + s_yaw * r[3] * U4, lo), hi))
                         for b, r in zip(base, rows)])

    def wrench(self, speeds) -> np.ndarray:
        """Return the body wrench U1..U4 [N, N m] that rotor ``speeds`` [rad/s] produce.

        :param speeds: the four rotor speeds [rad/s].
        :return: U1..U4 (4,) [N, N m].
        """
        s = np.asarray(speeds, dtype=float)
        return self.A @ (s * s)


def _mass_matrix(model: UamModel, q: np.ndarray) -> np.ndarray:
    """Return the joint-space mass matrix M(q) of ``model``, both triangles filled."""
    M = pin.crba(model.pin, model.data(), q)
    return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle


def _fit(base: list, part: list, lo: float, hi: float) -> float:
    """Largest s in [0, 1] with lo <= base_i + s part_i <= hi for every rotor (base in range)."""
    s = 1.0
    for b, c in zip(base, part):
        if c > 0.0 and b + c > hi:
            s = min(s, (hi - b) / c)
        elif c < 0.0 and b + c < lo:
            s = min(s, (lo - b) / c)
    return max(s, 0.0)


class Plant:
    """The common part of the plants: commands, mixer, motor lag, disturbance, RK4.

    The block of ``uam_core.contracts.Plant``: :meth:`advance` holds the commands over a
    control period and integrates; :meth:`set_commands` and :meth:`step` are its two
    halves (one RK4 step each call).

    :param phys: the vehicle's physical parameters.
    :param step_size: the RK4 step h [s] (> 0).
    :param payload_mass: a point mass at the tip [kg] the plant carries.
    :param lock_arm: the arm's joints held at zero (a plant with six coordinates).
    """

    kind = ''

    def __init__(self, phys: PhysicalParams, step_size: float, payload_mass: float = 0.0,
                 lock_arm: bool = False):
        self.phys = phys
        self.h = step_size
        self.model = UamModel(phys, payload_mass, lock_arm)
        self.lock_arm = lock_arm
        self.n = self.model.nq
        self.mixer = Mixer(phys.uav)
        self.x = np.zeros(2 * self.n)
        self.speeds = np.zeros(4)  # actual rotor speeds
        self.speeds_cmd = np.zeros(4)
        self.wrench = np.zeros(4)  # U1..U4 actually applied (after limits and lag)
        self.effort = np.zeros(2)  # joint torques applied
        self.force_world = np.zeros(3)  # external force on the UAV, world frame
        self._tau = np.zeros(self.n)
        self._lag = phys.uav.motor_time_constant
        self._hold = (None, 0)  # (duration [s], RK4 steps in it) of the last advance()

    def spin_up(self) -> None:
        """Put the rotors at their commanded speeds now (a start from hover, lag or not)."""
        self.speeds = self.speeds_cmd.copy()
        self.wrench = self.mixer.wrench(self.speeds)
        self._on_commands()

    def reset(self, q0, v0=None) -> None:
        """Set the state to ``q0`` [m, rad] and ``v0`` [m/s, rad/s] (default at rest).

        Rotor speeds go to zero; the held commands are kept.

        :param q0: the generalized coordinates [m, rad].
        :param v0: the generalized velocities [m/s, rad/s] (None: at rest).
        """
        self.x = np.zeros(2 * self.n)
        self.x[:self.n] = np.asarray(q0, dtype=float)[:self.n]
        if v0 is not None:
            self.x[self.n:] = np.asarray(v0, dtype=float)[:self.n]
        self.speeds = np.zeros(4)

    def hover_wrench(self) -> np.ndarray:
        """Return the wrench [N] that holds this plant (payload included) at rest.

        :return: U1..U4 (4,) [N, N m] (U1 the total weight, the torques zero).
        """
        return np.array([self.model.total_mass * self.phys.gravity, 0.0, 0.0, 0.0])

    def nominal_hover_wrench(self) -> np.ndarray:
        """Return the hover wrench [N] of the vehicle as built (UAV and links).

        Without the payload the controllers do not know of: what a failsafe on board can
        command.

        :return: U1..U4 (4,) [N, N m].
        """
        m = self.model.total_mass - self.model.payload_mass
        return np.array([m * self.phys.gravity, 0.0, 0.0, 0.0])

    def carry(self, payload_mass: float) -> None:
        """Carry a point mass of ``payload_mass`` [kg] at the tip from now on (0: none).

        A payload picked up at rest: the tip grabs it in an instant (a perfectly inelastic
        impact), so the generalized momentum is kept, M_new(q) v+ = M_old(q) v- (the
        payload's own momentum is zero before), and the position does not jump. So the
        vehicle's linear momentum is shared with the payload (the system slows, its centre
        of mass velocity scaled by m_old / m_new), and kinetic energy is lost to the impact.
        A smaller mass (a payload dropped) keeps the velocity: the mass released leaves with
        it. The same mass as carried does nothing (this is asked at every tick).

        :param payload_mass: the tip mass [kg] >= 0.
        """
        mass = float(payload_mass)
        old = self.model
        if mass == old.payload_mass:
            return
        new = UamModel(self.phys, mass, self.lock_arm)
        if mass > old.payload_mass:
            n = self.n
            q, v = self.x[:n], self.x[n:]
            M_old, M_new = _mass_matrix(old, q), _mass_matrix(new, q)
            self.x = np.concatenate((q, np.linalg.solve(M_new, M_old @ v)))
        self.model = new
        self._on_model()

    def _on_model(self) -> None:
        """The model changed (:meth:`carry`): rebuild what depends on it."""

    def set_commands(self, wrench_cmd, effort_cmd, force_world=None) -> None:
        """Hold these commands until the next call (zero-order hold).

        :param wrench_cmd: the commanded wrench U1..U4 [N, N m] (the mixer limits it).
        :param effort_cmd: the joint torques [N m] (q1, q2).
        :param force_world: the external force on the UAV [N], world frame; None keeps
            the one held.
        """
        self.speeds_cmd = self.mixer.rotor_speeds(wrench_cmd)
        if self._lag <= 0.0:
            self.speeds = self.speeds_cmd
            self.wrench = self.mixer.wrench(self.speeds)
        self.effort = np.asarray(effort_cmd, dtype=float)
        if force_world is not None:
            self.force_world = np.asarray(force_world, dtype=float)
        self._on_commands()

    def _on_commands(self) -> None:
        # Generalized forces held over the step: the world force on the three translations
        # (their axes are the world axes), the joint torques on the arm joints.
        # (written in place: the rotational entries stay 0)
        self._tau[:3] = self.force_world
        if not self.lock_arm:
            self._tau[6:8] = self.effort

    def advance(self, wrench_cmd, effort_cmd, force_world, duration: float,
                on_hold=None) -> None:
        """Hold the commands and integrate over ``duration`` (the contract's verb).

        :meth:`set_commands`, then ``on_hold()`` if given, then ``duration / h`` calls
        of :meth:`step`.

        :param wrench_cmd: the commanded wrench U1..U4 [N, N m].
        :param effort_cmd: the joint torques [N m] (q1, q2).
        :param force_world: the external force on the UAV [N], world frame.
        :param duration: the hold [s], a whole number of steps h.
        :param on_hold: a callable run once the commands are held, before integrating.
        :raises ValueError: if ``duration`` is not a positive whole number of steps.
        :raises PlantDiverged: if the state stops being finite.
        """
        last, n = self._hold
        if duration != last:
            ratio = duration / self.h
            n = round(ratio)
            if n < 1 or abs(ratio - n) > 1e-9 * ratio:
                raise ValueError(f'plant: a hold of {duration} s is not a whole number of '
                                 f'{self.h} s steps')
            self._hold = (duration, n)
        self.set_commands(wrench_cmd, effort_cmd, force_world)
        if on_hold is not None:
            on_hold()
        for _ in range(n):
            self.step()

    def step(self) -> None:
        """Advance the state by one RK4 step of length h [s] with the held commands.

        :raises PlantDiverged: if the state stops being finite.
        """
        if self._lag > 0.0:
            self._motor_lag()
        f, h, x = self.f, self.h, self.x
        k1 = f(x)
        k2 = f(x + (0.5 * h) * k1)
        k3 = f(x + (0.5 * h) * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        if not np.isfinite(x).all():
            raise PlantDiverged(f'{self.kind} plant state is no longer finite')
        self.x = x

    def _motor_lag(self) -> None:
        # First-order lag: the wrench of the mid-step speed is held over the step (a
        # second-order accurate hold), then the speed advances exactly by h.
        gap = self.speeds - self.speeds_cmd
        mid = self.speeds_cmd + gap * math.exp(-0.5 * self.h / self._lag)
        self.wrench = self.mixer.wrench(mid)
        self._on_commands()
        self.speeds = self.speeds_cmd + gap * math.exp(-self.h / self._lag)

    def q_full(self) -> np.ndarray:
        """Return the generalized coordinates padded to 8 (a locked arm reads q = 0).

        :return: [x y z psi theta phi q1 q2] (8,) [m, rad].
        """
        if self.n == NQ:
            return self.x[:NQ]
        return np.concatenate((self.x[:self.n], np.zeros(NQ - self.n)))

    def v_full(self) -> np.ndarray:
        """Return the generalized velocities padded to 8 (a locked arm reads 0).

        :return: the velocities (8,) [m/s, rad/s], in the order of :meth:`q_full`.
        """
        if self.n == NQ:
            return self.x[NQ:]
        return np.concatenate((self.x[self.n:], np.zeros(NQ - self.n)))

    def f(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        """Return the state derivative dx/dt of state ``x`` with the held commands.

        :param x: the state (coordinates then velocities).
        :return: dx/dt.
        :raises NotImplementedError: always (each plant has its own).
        """
        raise NotImplementedError


class MultibodyPlant(Plant):
    """Exact coupled dynamics: Pinocchio ABA on the whole tree (parameters: Plant's)."""

    kind = 'multibody'

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._data = self.model.data()
        self._fext = pin.StdVec_Force()
        self._f6 = np.zeros(6)  # the rotor wrench as a spatial force [0, 0, U1, U2, U3, U4]
        for _ in range(self.model.pin.njoints):
            self._fext.append(pin.Force.Zero())
        self._rk4 = None  # the compiled RK4 bookkeeping (uam_core.kernels), when enabled
        if kernels.ENABLED:
            from .kernels import rk4_fast
            self._rk4 = (rk4_fast.stage, rk4_fast.finish)
            self._K = np.zeros((4, 2 * self.n))
            self._qs, self._vs = np.zeros(self.n), np.zeros(self.n)
            # Compiled (or loaded from the cache) now, not at the first step: a node's first
            # tick in real-time mode must not wait for it.
            rk4_fast.stage(self.x, self._K, 0, np.zeros(self.n), 0.0, self._qs, self._vs)
            rk4_fast.finish(self.x, self._K, 0.0, np.empty(2 * self.n))

    def _on_model(self) -> None:
        self._data = self.model.data()

    def _on_commands(self) -> None:
        super()._on_commands()
        # The rotor wrench is constant in the body frame during a step, and ABA takes
        # external forces in each joint's local frame: the RX joint's frame is the body.
        # [f; m] = [0, 0, U1, U2, U3, U4]
        f6 = self._f6
        f6[2:] = self.wrench
        self._fext[self.model.body_joint] = pin.Force(f6)  # (a copy of f6)

    def step(self) -> None:
        """One RK4 step as :meth:`Plant.step`, its bookkeeping compiled when enabled.

        The same arithmetic in the same order (uam_core.kernels.rk4_fast): the same state
        bit for bit.

        :return: None (what :meth:`Plant.step` returns, when not compiled).
        :raises PlantDiverged: if the state stops being finite.
        """
        if self._rk4 is None:
            return super().step()
        if self._lag > 0.0:
            self._motor_lag()
        stage, finish = self._rk4
        m, d, tau, fext, n, h = self.model.pin, self._data, self._tau, self._fext, self.n, self.h
        x, K, qs, vs = self.x, self._K, self._qs, self._vs
        half = 0.5 * h
        stage(x, K, 0, pin.aba(m, d, x[:n], x[n:], tau, fext), half, qs, vs)
        stage(x, K, 1, pin.aba(m, d, qs, vs, tau, fext), half, qs, vs)
        stage(x, K, 2, pin.aba(m, d, qs, vs, tau, fext), h, qs, vs)
        stage(x, K, 3, pin.aba(m, d, qs, vs, tau, fext), 0.0, qs, vs)
        new = np.empty(2 * n)
        if not finish(x, K, h / 6.0, new):
            raise PlantDiverged(f'{self.kind} plant state is no longer finite')
        self.x = new

    def f(self, x: np.ndarray) -> np.ndarray:
        """Return dx/dt: ABA with the rotor wrench and the held generalized forces.

        :param x: the state (coordinates then velocities).
        :return: dx/dt.
        """
        n = self.n
        a = pin.aba(self.model.pin, self._data, x[:n], x[n:], self._tau, self._fext)
        return np.concatenate((x[n:], a))


class PaperPlant(Plant):
    """Eqs. 13-18 for the UAV, the arm by RNE on the moving base (eqs. 7-12).

    :param phys: the vehicle's physical parameters.
    :param step_size: the RK4 step h [s].
    :param payload_mass: a point mass at the tip [kg].
    :param lock_arm: the arm's joints held at zero.
    """

    kind = 'paper'

    def __init__(self, phys: PhysicalParams, step_size: float, payload_mass: float = 0.0,
                 lock_arm: bool = False):
        super().__init__(phys, step_size, payload_mass, lock_arm)
        # The arm alone (massless UAV body) on the six base coordinates.
        self._on_model()
        self._I = tuple(float(i) for i in phys.uav.inertia)
        self._upper = np.triu(np.ones((self.n, self.n), dtype=bool))
        self._eye6 = np.eye(6)

    def _on_model(self) -> None:
        # The arm alone (massless UAV body) on the six base coordinates, the payload with it.
        self.arm_model = UamModel(self.phys, self.model.payload_mass, self.lock_arm,
                                  uav_body=False)
        self._data = self.arm_model.data()

    def f(self, x: np.ndarray) -> np.ndarray:
        """Return dx/dt: eqs. 13-18 with the arm's base wrench solved in one system.

        :param x: the state (coordinates then velocities).
        :return: dx/dt.
        """
        n, uav = self.n, self.phys.uav
        q, v = x[:n], x[n:]
        _, _, _, psi, theta, phi = q[:6].tolist()
        _, _, _, dpsi, dtheta, dphi = v[:6].tolist()
        m_arm, d = self.arm_model.pin, self._data
        M = pin.crba(m_arm, d, q)
        M = np.where(self._upper, M, M.T)  # crba fills the upper triangle
        hq = pin.nonLinearEffects(m_arm, d, q, v)
        U1, U2, U3, U4 = self.wrench.tolist()
        Ixx, Iyy, Izz = self._I
        m = uav.mass
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        tt = st / ct
        # c0: UAV accelerations of eqs. 13-18 without the arm, order [x y z psi theta phi];
        # U1 acts along the body z axis, the third column of R = Rz(psi) Ry(theta) Rx(phi).
        fw = self.force_world
        c0 = np.array([(U1 * (cp * st * cf + sp * sf) + fw[0]) / m,
                       (U1 * (sp * st * cf - cp * sf) + fw[1]) / m,
                       (U1 * ct * cf + fw[2]) / m - self.phys.gravity,
                       U4 / Izz + (Ixx - Iyy) / Izz * dphi * dtheta,  # eq. 18
                       U3 / Iyy + (Izz - Ixx) / Iyy * dphi * dpsi,  # eq. 17
                       U2 / Ixx + (Iyy - Izz) / Ixx * dtheta * dpsi])  # eq. 16
        # The base must supply tau_b = M_bb a_b + M_bq qdd + h_b to the arm; the arm pushes
        # back with f_W = -tau_b[0:3] (eq. 11) and a world moment m_W with T^T m_W =
        # -tau_b[3:6], i.e. tau_B = R^T m_W = -E^-T tau_b[3:6] in the body frame (eq. 12),
        # E = R^T T the body-frame Euler rate matrix. G = blockdiag(I / m, Gr) maps tau_b
        # to the UAV's acceleration change: a_b = c0 - G tau_b. Gr's rows are those of
        # E^-T for tau_B,z, tau_B,y and tau_B,x over Izz, Iyy, Ixx (eqs. 18, 17, 16).
        Gr = np.array([[cf / ct / Izz, -sf / Izz, cf * tt / Izz],
                       [sf / ct / Iyy, cf / Iyy, sf * tt / Iyy],
                       [0.0, 0.0, 1.0 / Ixx]])
        A = np.empty((n, n))
        rhs = np.empty(n)
        A[:3] = M[:3] / m
        A[3:6] = Gr @ M[3:6]
        A[:6, :6] += self._eye6
        rhs[:3] = c0[:3] - hq[:3] / m
        rhs[3:6] = c0[3:6] - Gr @ hq[3:6]
        if n == NQ:
            A[6:] = M[6:]
            rhs[6:] = self.effort - hq[6:]
        a = np.linalg.solve(A, rhs)
        return np.concatenate((v, a))


def make_plant(kind: str, phys: PhysicalParams, period: float,
               payload_mass: float = 0.0, lock_arm: bool = False) -> Plant:
    """Build the plant ``scenario.plant`` names, stepping ``period`` seconds per RK4 step.

    :param kind: ``multibody`` or ``paper``.
    :param phys: the vehicle's physical parameters.
    :param period: the RK4 step h [s] (``uam_core.mission.Rates.physics_period``).
    :param payload_mass: a point mass at the tip [kg].
    :param lock_arm: the arm's joints held at zero.
    :return: the plant, at rest at the origin.
    :raises ValueError: for another ``kind``.
    """
    cls = {'multibody': MultibodyPlant, 'paper': PaperPlant}.get(kind)
    if cls is None:
        raise ValueError(f'unknown plant {kind!r} (multibody or paper)')
    return cls(phys, period, payload_mass, lock_arm)
