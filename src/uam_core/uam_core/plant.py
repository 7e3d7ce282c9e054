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

from .model import NQ, PhysicalParams, UamModel, UavParams


class PlantDiverged(RuntimeError):
    """The integrated state is no longer finite."""


class Mixer:
    """'+' layout: rotor 1 on +x_B, 2 on +y_B, 3 on -x_B, 4 on -y_B; 1 and 3 spin so that
    their drag torque is -z_B, 2 and 4 +z_B.

        U1 = b sum(W_i^2)          U2 = b l (W2^2 - W4^2)
        U3 = b l (W3^2 - W1^2)     U4 = d (W2^2 + W4^2 - W1^2 - W3^2)
    """

    def __init__(self, uav: UavParams):
        b, d, l = uav.thrust_coefficient, uav.drag_coefficient, uav.rotor_arm_length
        self.A = np.array([[b, b, b, b],
                           [0.0, b * l, 0.0, -b * l],
                           [-b * l, 0.0, b * l, 0.0],
                           [-d, d, -d, d]])
        self.A_inv = np.linalg.inv(self.A)
        self._A_inv_rows = self.A_inv.tolist()
        self.w_min, self.w_max = uav.rotor_speed_min, uav.rotor_speed_max

    def rotor_speeds(self, wrench) -> np.ndarray:
        """Rotor speeds [rad/s] for a wrench (U1..U4) within the speed limits.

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
        """
        U1, U2, U3, U4 = wrench.tolist() if isinstance(wrench, np.ndarray) else map(float, wrench)
        lo, hi = self.w_min * self.w_min, self.w_max * self.w_max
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
        """Body wrench (U1..U4) produced by rotor speeds."""
        s = np.asarray(speeds, dtype=float)
        return self.A @ (s * s)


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
    """Common part: commands, mixer, motor lag, disturbances, RK4 stepping."""

    kind = ''

    def __init__(self, phys: PhysicalParams, physics_rate: float, payload_mass: float = 0.0,
                 lock_arm: bool = False):
        self.phys = phys
        self.h = 1.0 / physics_rate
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
        self._zeros3 = np.zeros(3)
        self._lag = phys.uav.motor_time_constant

    def spin_up(self) -> None:
        """Rotors at their commanded speeds now (a start from hover, motor lag or not)."""
        self.speeds = self.speeds_cmd.copy()
        self.wrench = self.mixer.wrench(self.speeds)
        self._on_commands()

    def reset(self, q0, v0=None) -> None:
        self.x = np.zeros(2 * self.n)
        self.x[:self.n] = np.asarray(q0, dtype=float)[:self.n]
        if v0 is not None:
            self.x[self.n:] = np.asarray(v0, dtype=float)[:self.n]
        self.speeds = np.zeros(4)

    def hover_wrench(self) -> np.ndarray:
        """The wrench that holds this plant (payload included) at rest: the initial state."""
        return np.array([self.model.total_mass * self.phys.gravity, 0.0, 0.0, 0.0])

    def nominal_hover_wrench(self) -> np.ndarray:
        """Hover thrust of the vehicle as built (UAV and links), without the payload the
        controllers do not know of: what a failsafe on board can command."""
        m = self.model.total_mass - self.model.payload_mass
        return np.array([m * self.phys.gravity, 0.0, 0.0, 0.0])

    def set_commands(self, wrench_cmd, effort_cmd, force_world=None) -> None:
        """Hold these commands until the next call (zero-order hold)."""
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
        parts = (self.force_world, self._zeros3) if self.lock_arm else (
            self.force_world, self._zeros3, self.effort)
        self._tau = np.concatenate(parts)

    def step(self) -> None:
        """One RK4 step of length h with the held commands."""
        if self._lag > 0.0:
            # First-order lag: the wrench of the mid-step speed is held over the step (a
            # second-order accurate hold), then the speed advances exactly by h.
            gap = self.speeds - self.speeds_cmd
            self.wrench = self.mixer.wrench(self.speeds_cmd + gap * math.exp(-0.5 * self.h / self._lag))
            self._on_commands()
            self.speeds = self.speeds_cmd + gap * math.exp(-self.h / self._lag)
        f, h, x = self.f, self.h, self.x
        k1 = f(x)
        k2 = f(x + (0.5 * h) * k1)
        k3 = f(x + (0.5 * h) * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        if not np.isfinite(x).all():
            raise PlantDiverged(f'{self.kind} plant state is no longer finite')
        self.x = x

    def q_full(self) -> np.ndarray:
        """Generalized coordinates padded to 8 (a locked arm reads q = 0)."""
        if self.n == NQ:
            return self.x[:NQ]
        return np.concatenate((self.x[:self.n], np.zeros(NQ - self.n)))

    def v_full(self) -> np.ndarray:
        if self.n == NQ:
            return self.x[NQ:]
        return np.concatenate((self.x[self.n:], np.zeros(NQ - self.n)))

    def f(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class MultibodyPlant(Plant):
    """Exact coupled dynamics: Pinocchio ABA on the whole tree."""

    kind = 'multibody'

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._data = self.model.data()
        self._fext = pin.StdVec_Force()
        self._zeros2 = np.zeros(2)
        for _ in range(self.model.pin.njoints):
            self._fext.append(pin.Force.Zero())

    def _on_commands(self) -> None:
        super()._on_commands()
        # The rotor wrench is constant in the body frame during a step, and ABA takes
        # external forces in each joint's local frame: the RX joint's frame is the body.
        # [f; m] = [0, 0, U1, U2, U3, U4]
        self._fext[self.model.body_joint] = pin.Force(np.concatenate((self._zeros2, self.wrench)))

    def f(self, x: np.ndarray) -> np.ndarray:
        n = self.n
        a = pin.aba(self.model.pin, self._data, x[:n], x[n:], self._tau, self._fext)
        return np.concatenate((x[n:], a))


class PaperPlant(Plant):
    """Eqs. 13-18 for the UAV, the arm by RNE on the moving base (eqs. 7-12)."""

    kind = 'paper'

    def __init__(self, phys: PhysicalParams, physics_rate: float, payload_mass: float = 0.0,
                 lock_arm: bool = False):
        super().__init__(phys, physics_rate, payload_mass, lock_arm)
        # The arm alone (massless UAV body) on the six base coordinates.
        self.arm_model = UamModel(phys, payload_mass, lock_arm, uav_body=False)
        self._data = self.arm_model.data()
        self._I = tuple(float(i) for i in phys.uav.inertia)
        self._upper = np.triu(np.ones((self.n, self.n), dtype=bool))
        self._eye6 = np.eye(6)

    def f(self, x: np.ndarray) -> np.ndarray:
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


def make_plant(kind: str, phys: PhysicalParams, physics_rate: float,
               payload_mass: float = 0.0, lock_arm: bool = False) -> Plant:
    cls = {'multibody': MultibodyPlant, 'paper': PaperPlant}.get(kind)
    if cls is None:
        raise ValueError(f'unknown plant {kind!r} (multibody or paper)')
    return cls(phys, physics_rate, payload_mass, lock_arm)
