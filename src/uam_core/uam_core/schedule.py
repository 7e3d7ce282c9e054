"""Batch mode: the discrete-time schedule of DESIGN.md section 6, run in-process.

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
from .control.quad import QuadController
from .disturbance import Disturbance
from .kinematics import Kinematics
from .metrics import summary, tracking_errors
from .model import PhysicalParams, UamModel
from .plant import Plant, make_plant
from .signals import Measurement, decode_state, encode_state


def initial_state(p: dict) -> np.ndarray:
    """Generalized coordinates at hover: [x y z psi 0 0 0 0]."""
    q = np.zeros(8)
    q[0:3] = p['initial.position']
    q[3] = p['initial.yaw']
    return q


def build_plant(p: dict) -> Plant:
    dist = Disturbance(p)
    plant = make_plant(p['scenario.plant'], PhysicalParams.from_params(p), p['rates.physics'],
                       payload_mass=dist.payload_mass)
    plant.reset(initial_state(p))
    # Start from hover thrust so t = 0 is a rest state rather than a free fall.
    plant.set_commands(plant.hover_wrench(), np.zeros(2), np.zeros(3))
    plant.spin_up()
    return plant


def measure(plant: Plant, t: float) -> Measurement:
    """What the sim node publishes at t, decoded as a subscriber decodes it."""
    odom, joints = encode_state(plant.q_full(), plant.v_full(), plant.effort)
    return decode_state(t, odom, joints)


class BadCommand(ValueError):
    """A controller produced a non-finite command."""


class Trace:
    """Time series sampled at every control tick (state at t_k, commands computed at t_k).

    Rows are preallocated and grown by doubling: appending is a row copy per column.
    """

    COLUMNS = {'t': (), 'q': (8,), 'v': (8,), 'ee_pos': (3,), 'ee_rot': (3, 3),
               'kappa_d': (6,), 'zeta_r': (6,), 'wrench_cmd': (4,), 'wrench': (4,),
               'effort': (2,), 'rotor_speeds': (4,),
               'gains': (12,)}  # K1, K2 per STWCA loop (z roll pitch yaw q1 q2)

    def __init__(self, capacity: int = 1024):
        self.n = 0
        self._cols = {k: np.zeros((capacity, *shape)) for k, shape in self.COLUMNS.items()}

    def reserve(self, rows: int) -> None:
        cap = len(self._cols['t'])
        if rows > cap:
            for k, a in self._cols.items():
                b = np.zeros((rows, *a.shape[1:]))
                b[:cap] = a
                self._cols[k] = b

    def append(self, **row) -> None:
        if self.n == len(self._cols['t']):
            self.reserve(2 * self.n)
        i = self.n
        for k, value in row.items():
            self._cols[k][i] = value
        self.n += 1

    def last(self, name: str) -> np.ndarray:
        """The newest sample of a column (a view)."""
        return self._cols[name][self.n - 1]

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: a[:self.n].copy() for k, a in self._cols.items()}


class Simulation:
    """One run of the whole system in-process (the same blocks the nodes wrap)."""

    def __init__(self, p: dict):
        self.p = p
        self.tc = 1.0 / p['rates.control']
        self.substeps = params_mod.substeps(p['rates.physics'], p['rates.control'])
        if self.substeps is None:
            raise params_mod.ParamError('rates.control: does not divide rates.physics')
        self.plant = build_plant(p)
        self.clik = Clik(p, self.tc)
        self.quad = QuadController(p, self.tc)
        self.arm = ComputedTorque(p, self.tc)
        self.disturbance = Disturbance(p)
        self.kin = Kinematics(UamModel(PhysicalParams.from_params(p)))
        self.k = 0
        self.trace = Trace()
        self._loops = (*self.quad.inner.values(), *self.arm.loops)
        self._no_gains = [0.0] * 12
        self.listeners = []  # callables (sim, t, odom, joints, ref, wrench, effort)
        self.stop_requested = False

    def tick(self) -> None:
        """One control period: steps 1-4 of the schedule."""
        t = self.k * self.tc  # from the tick index, never accumulated
        pl = self.plant
        odom, joints = encode_state(pl.q_full(), pl.v_full(), pl.effort)
        meas = decode_state(t, odom, joints)
        ref = self.clik.step(meas).wire()
        wrench = self.quad.step(meas, ref)
        effort = self.arm.step(meas, ref)
        if not math.isfinite(float(wrench.sum()) + float(effort.sum())):  # inf - inf is nan
            raise BadCommand(f't={t:.4f}s: non-finite command (wrench {wrench}, effort {effort})')
        self.plant.set_commands(wrench, effort, self.disturbance.force_world(t))
        self._record(t, meas, ref, wrench)
        for listener in self.listeners:  # e.g. a bag writer: sees what the topics carry
            listener(self, t, odom, joints, ref, wrench, effort)
        for _ in range(self.substeps):
            self.plant.step()
        self.k += 1

    def _record(self, t, meas, ref, wrench_cmd) -> None:
        pl = self.plant
        q8 = meas.q8()
        p_ee, R_ee = self.kin.ee_pose(q8)
        self.trace.append(t=t, q=q8, v=meas.v8(), ee_pos=p_ee, ee_rot=R_ee, kappa_d=ref.kappa_d,
                          zeta_r=ref.zeta, wrench_cmd=wrench_cmd, wrench=pl.wrench,
                          effort=pl.effort, rotor_speeds=pl.speeds, gains=self._gains())

    def _gains(self) -> list[float]:
        if self.p['control.law'] != 'stwca':
            return self._no_gains
        return [k for loop in self._loops for k in (loop.stw.k1, loop.stw.k2)]

    def run(self, duration: float | None = None, progress=None) -> dict:
        """Run to `duration` (default scenario.duration); returns metrics and timing.
        Setting ``stop_requested`` (a signal handler may) ends the run after the tick."""
        duration = self.p['scenario.duration'] if duration is None else duration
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
        a = self.trace.arrays()
        out, _, _ = run_result(
            self.p, a['kappa_d'], a['ee_pos'], a['ee_rot'], a['wrench_cmd'], a['effort'],
            self.k * self.tc, self.k * self.substeps, wall)
        return out


def run_result(p: dict, kappa_d, ee_pos, ee_rot, wrench_cmd, effort, sim_time: float,
               steps: int, wall: float):
    """(metrics and timing of a run, e_pos, e_rot): one definition for batch mode and the
    node graph. Fig. 11 judges the controllers' action: the commanded wrench and torques."""
    e_pos, e_rot = tracking_errors(kappa_d[:, :3], kappa_d[:, 3:6], ee_pos, ee_rot)
    inputs = np.hstack((wrench_cmd, effort)) if len(wrench_cmd) else np.zeros((0, 6))
    out = summary(e_pos, e_rot, inputs)
    out.update({'scenario': p['scenario.name'], 'controller': p['control.law'],
                'plant': p['scenario.plant'], 'sim_time': sim_time, 'wall_time': wall,
                'steps': steps, 'steps_per_second': steps / wall if wall > 0 else 0.0,
                'real_time_factor': sim_time / wall if wall > 0 else 0.0})
    return out, e_pos, e_rot
