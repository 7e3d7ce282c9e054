"""Batch mode: the discrete-time schedule of docs/design.md section 6, run in-process.

At each tick t_k = k Tc:
  1. the plant's state at t_k is published (encoded as the messages carry it);
  2. CLIK computes the references from that state and kappa_d(t_k);
  3. each controller computes its command from the state and the references of t_k;
  4. the plant holds the commands and integrates n = Tc / h RK4 steps to t_k+1.
The node graph in lockstep executes the same order with the same uam_core calls and the
same encode/decode of every signal, so both give the same trajectory.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import params as params_mod
from .clik import Clik
from .control.computed_torque import ComputedTorque
from .control.gains import STW_LAWS
from .control.quad import QuadController
from .disturbance import Disturbance
from .kinematics import Kinematics
from .metrics import summary, tracking_errors
from .mission import InitialPose, MissionParams, Rates
from .model import UamModel
from .physical import PhysicalParams
from .plant import Plant, make_plant
from .scenario import ScenarioParams
from .signals import Measurement, decode_state, encode_state


def initial_state(p: dict) -> np.ndarray:
    """Return the generalized coordinates at hover, [x y z psi 0 0 0 0] [m, rad].

    :param p: the parameters (``initial.position`` [m], ``initial.yaw`` [rad]).
    :return: the coordinates (8,).
    """
    return InitialPose.from_params(p).q()


def build_plant(p: dict, disturbance: Disturbance | None = None,
                mission: MissionParams | None = None) -> Plant:
    """Build the scenario's plant at its initial state, rotors at hover speed.

    :param p: the parameters (the physical keys; without ``disturbance`` and ``mission``
        also ``scenario.*``, ``rates.*`` and ``initial.*``).
    :param disturbance: the run's disturbance, whose scenario gives the plant's kind and
        payload (default: built from ``p``).
    :param mission: the run's mission, whose rates and initial hover are used (default:
        read from ``p``).
    :return: the plant, holding the hover wrench, no torque and no external force.
    :raises ValueError: for an unknown ``scenario.plant``.
    :raises uam_core.params.ParamError: for a disturbance that cannot be built.
    """
    dist = Disturbance(p) if disturbance is None else disturbance
    if mission is None:
        rates, initial = Rates.from_params(p), InitialPose.from_params(p)
    else:
        rates, initial = mission.rates, mission.initial
    plant = make_plant(dist.scenario.plant, PhysicalParams.from_params(p), rates.physics_period,
                       payload_mass=dist.payload_at(0.0))
    plant.reset(initial.q())
    # Start from hover thrust so t = 0 is a rest state rather than a free fall.
    plant.set_commands(plant.hover_wrench(), np.zeros(2), np.zeros(3))
    plant.spin_up()
    return plant


def measure(plant: Plant, t: float) -> Measurement:
    """Return what the sim node publishes at ``t`` [s], decoded as a subscriber does.

    :param plant: the plant whose state is measured.
    :param t: the time stamp [s].
    :return: the measurement, as decoded from the messages.
    """
    odom, joints = encode_state(plant.q_full(), plant.v_full(), plant.effort)
    return decode_state(t, odom, joints)


class BadCommand(ValueError):
    """A controller produced a non-finite command."""


class Trace:
    """Time series sampled at every control tick (state at t_k, commands computed at t_k).

    Rows are preallocated and grown by doubling: appending is a row copy per column.

    :param capacity: the rows allocated at first (more as needed).
    """

    COLUMNS = {'t': (), 'q': (8,), 'v': (8,), 'ee_pos': (3,), 'ee_rot': (3, 3),
               'kappa_d': (6,), 'zeta_r': (6,), 'wrench_cmd': (4,), 'wrench': (4,),
               'effort': (2,), 'rotor_speeds': (4,),
               'gains': (12,)}  # K1, K2 per super-twisting loop (z roll pitch yaw q1 q2)

    def __init__(self, capacity: int = 1024):
        self.n = 0
        self._cols = {k: np.zeros((capacity, *shape)) for k, shape in self.COLUMNS.items()}
        self._in_order = list(self._cols.values())  # the columns in COLUMNS' order

    def reserve(self, rows: int) -> None:
        """Make room for ``rows`` rows in all (the rows kept are kept).

        :param rows: the rows wanted in all.
        """
        cap = len(self._cols['t'])
        if rows > cap:
            for k, a in self._cols.items():
                b = np.zeros((rows, *a.shape[1:]))
                b[:cap] = a
                self._cols[k] = b
            self._in_order = list(self._cols.values())

    def append(self, **row) -> None:
        """Append one row: a value for some or all of :attr:`COLUMNS` (others stay 0)."""
        if self.n == len(self._cols['t']):
            self.reserve(2 * self.n)
        i = self.n
        for k, value in row.items():
            self._cols[k][i] = value
        self.n += 1

    def append_all(self, t, q, v, ee_pos, ee_rot, kappa_d, zeta_r, wrench_cmd, wrench, effort,
                   rotor_speeds, gains) -> None:
        """Append one row of every column, given in the order of :attr:`COLUMNS`.

        What :meth:`append` does with all the columns named, without walking keywords: the
        batch loop records a row at every tick, and the walk cost it about 1.5 us a row.

        :param t: the tick's time [s].
        :param q: the generalized coordinates (8,) [m, rad].
        :param v: the generalized velocities (8,) [m/s, rad/s].
        :param ee_pos: the end effector's position (3,) [m], world frame.
        :param ee_rot: its rotation matrix (3, 3).
        :param kappa_d: the desired end-effector pose (6,) [m, rad].
        :param zeta_r: CLIK's reference [x y z psi q1 q2] (6,) [m, rad].
        :param wrench_cmd: the commanded wrench U1..U4 (4,) [N, N m].
        :param wrench: the wrench applied (4,) [N, N m].
        :param effort: the joint torques applied (2,) [N m].
        :param rotor_speeds: the rotor speeds (4,) [rad/s].
        :param gains: K1, K2 of each super-twisting loop (12,).
        """
        if self.n == len(self._in_order[0]):
            self.reserve(2 * self.n)
        i = self.n
        c = self._in_order
        # (one line a column, not a loop over zip(c, row): the loop cost 0.6 us more a row)
        c[0][i] = t
        c[1][i] = q
        c[2][i] = v
        c[3][i] = ee_pos
        c[4][i] = ee_rot
        c[5][i] = kappa_d
        c[6][i] = zeta_r
        c[7][i] = wrench_cmd
        c[8][i] = wrench
        c[9][i] = effort
        c[10][i] = rotor_speeds
        c[11][i] = gains
        self.n = i + 1

    def last(self, name: str) -> np.ndarray:
        """The newest sample of a column (a view).

        :param name: the column's name.
        :return: its newest row (a view of the buffer).
        """
        return self._cols[name][self.n - 1]

    def arrays(self) -> dict[str, np.ndarray]:
        """Return a copy of every column's rows so far, by column name.

        :return: {column name: its rows (a copy)}.
        """
        return {k: a[:self.n].copy() for k, a in self._cols.items()}


class Simulation:
    """One run of the whole system in-process (the same blocks the nodes wrap).

    The parameters are gathered once into typed objects (``mission``, ``scenario``; the
    controllers' and CLIK's are built by the blocks), and the controllers' nominal model
    ``model`` is built once and shared: CLIK, the arm's controller and the recorded
    kinematics each make their own workspace of it (``UamModel.data``), as Pinocchio's
    model and ``createData()``. The plant has a model of its own, with the payload.

    :param p: the run's parameters (uam_core.params).
    :raises uam_core.params.ParamError: if ``rates.control`` does not divide
        ``rates.physics``, or the disturbance cannot be built.
    """

    def __init__(self, p: dict):
        self.p = p
        self.mission = MissionParams.from_params(p)
        self.scenario = ScenarioParams.from_params(p)
        rates = self.mission.rates
        self.tc = rates.control_period
        self.substeps = params_mod.substeps(rates.physics, rates.control)
        if self.substeps is None:
            raise params_mod.ParamError('rates.control: does not divide rates.physics')
        self.model = UamModel(PhysicalParams.from_params(p))  # immutable, shared
        self.disturbance = Disturbance(p, self.scenario, rates)
        self.plant = build_plant(p, self.disturbance, self.mission)
        self.clik = Clik(p, self.tc, model=self.model, trajectory_params=self.mission.path)
        self.quad = QuadController(p, self.tc)
        self.arm = ComputedTorque(p, self.tc, model=self.model)
        self.kin = Kinematics(self.model)
        self.k = 0
        self.trace = Trace()
        self._no_gains = [0.0] * 12
        self._gain_rows = np.zeros((6, 2))  # K1, K2 of z roll pitch yaw q1 q2, reused
        self._quad_gains, self._arm_gains = self._gain_rows[:4], self._gain_rows[4:]
        self.listeners = []  # callables (sim, t, odom, joints, ref, wrench, effort)
        self.stop_requested = False

    def tick(self) -> None:
        """Run one control period: steps 1-4 of the schedule.

        :raises BadCommand: if a controller's command is not finite.
        :raises uam_core.plant.PlantDiverged: if the plant's state stops being finite.
        :raises numpy.linalg.LinAlgError: if CLIK cannot invert the kinematics.
        """
        t = self.k * self.tc  # from the tick index, never accumulated
        pl = self.plant
        odom, joints = encode_state(pl.q_full(), pl.v_full(), pl.effort)
        meas = decode_state(t, odom, joints)
        ref = self.clik.step(meas).wire()
        wrench = self.quad.step(meas, ref)
        effort = self.arm.step(meas, ref)
        if not math.isfinite(sum(wrench.tolist()) + sum(effort.tolist())):  # inf - inf is nan
            raise BadCommand(f't={t:.4f}s: non-finite command (wrench {wrench}, effort {effort})')

        def held() -> None:  # the commands are held: what the period applies
            self._record(t, meas, ref, wrench)
            for listener in self.listeners:  # e.g. a bag writer: sees what the topics carry
                listener(self, t, odom, joints, ref, wrench, effort)

        self.plant.carry(self.disturbance.payload_at(t))  # a payload picked up at t
        self.plant.advance(wrench, effort, self.disturbance.sample(t), self.tc, held)
        self.k += 1

    def _record(self, t, meas, ref, wrench_cmd) -> None:
        pl = self.plant
        q8 = meas.q8()
        p_ee, R_ee = self.kin.ee_pose(q8)
        self.trace.append_all(t, q8, meas.v8(), p_ee, R_ee, ref.kappa_d, ref.zeta, wrench_cmd,
                              pl.wrench, pl.effort, pl.speeds, self._gains())

    def _gains(self):
        if self.p['control.law'] not in STW_LAWS:  # stwca and implicit_stw adapt K1, K2
            return self._no_gains
        # K1, K2 of each loop, z roll pitch yaw q1 q2: read from the blocks' state arrays
        # (those of loop.stw.k1, .k2) at once, into rows the trace copies
        self.quad.adapted_gains(self._quad_gains)
        self.arm.adapted_gains(self._arm_gains)
        return self._gain_rows.ravel()

    def run(self, duration: float | None = None, progress=None) -> dict:
        """Run to ``duration`` and return the metrics and timing (:func:`run_result`).

        Setting ``stop_requested`` (a signal handler may) ends the run after the tick.

        :param duration: the simulated time [s] (default ``scenario.duration``).
        :param progress: called as ``progress(t, duration, wall)`` [s] about 50 times.
        :return: the metrics and timing (:func:`run_result`).
        :raises uam_core.params.ParamError: for a duration under one control period or
            over 1e10 of them.
        :raises: what :meth:`tick` raises.
        """
        duration = self.scenario.duration if duration is None else duration
        if not duration >= self.tc:  # (also NaN)
            raise params_mod.ParamError(f'duration {duration} s: shorter than one control '
                                        f'period ({self.tc} s)')
        if duration / self.tc > 1e10:
            raise params_mod.ParamError(f'duration {duration} s: more than 1e10 control '
                                        f'periods')
        ticks = int(round(duration / self.tc))
        self.trace.reserve(self.trace.n + ticks)
        start = time.perf_counter()
        every = max(1, ticks // 50)
        for _ in range(ticks):
            if self.stop_requested:
                break
            self.tick()
            if progress is not None and self.k % every == 0:
                progress(self.k * self.tc, duration, time.perf_counter() - start)
        wall = time.perf_counter() - start
        return self.result(wall)

    def result(self, wall: float) -> dict:
        """Return the metrics and timing of the ticks so far (``wall`` [s] they took).

        :param wall: the wall time the ticks took [s].
        :return: the metrics and timing (:func:`run_result`).
        """
        a = self.trace.arrays()
        out, _, _ = run_result(
            self.p, a['kappa_d'], a['ee_pos'], a['ee_rot'], a['wrench_cmd'], a['effort'],
            self.k * self.tc, self.k * self.substeps, wall)
        return out


def run_result(p: dict, kappa_d, ee_pos, ee_rot, wrench_cmd, effort, sim_time: float,
               steps: int, wall: float):
    """Return (metrics and timing of a run, e_pos, e_rot), for batch mode and the graph.

    Fig. 11 judges the controllers' action: the commanded wrench and torques.

    :param p: the run's parameters.
    :param kappa_d: the desired poses (n, 6) [m, rad]; ``ee_pos`` (n, 3) [m] and
        ``ee_rot`` (n, 3, 3) the end effector's; ``wrench_cmd`` (n, 4) [N, N m] and
        ``effort`` (n, 2) [N m] the commands.
    :param sim_time: the simulated time [s]; ``steps`` the RK4 steps; ``wall`` [s].
    :param ee_pos: the end effector's positions (n, 3) [m].
    :param ee_rot: its rotation matrices (n, 3, 3).
    :param wrench_cmd: the commanded wrenches (n, 4) [N, N m].
    :param effort: the commanded joint torques (n, 2) [N m].
    :param steps: the RK4 steps taken.
    :param wall: the wall time [s].
    :return: (the metrics dict, e_pos (n,) [m], e_rot (n,) [rad]).
    """
    e_pos, e_rot = tracking_errors(kappa_d[:, :3], kappa_d[:, 3:6], ee_pos, ee_rot)
    inputs = np.hstack((wrench_cmd, effort)) if len(wrench_cmd) else np.zeros((0, 6))
    out = summary(e_pos, e_rot, inputs)
    out.update({'scenario': p['scenario.name'], 'controller': p['control.law'],
                'plant': p['scenario.plant'], 'sim_time': sim_time, 'wall_time': wall,
                'steps': steps, 'steps_per_second': steps / wall if wall > 0 else 0.0,
                'real_time_factor': sim_time / wall if wall > 0 else 0.0})
    return out, e_pos, e_rot
