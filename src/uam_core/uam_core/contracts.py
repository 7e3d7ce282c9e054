"""The contracts between the blocks of a run, one ``typing.Protocol`` per kind of block.

A run is five kinds of block wired in the order of docs/design.md section 6 (batch mode in
``uam_core.schedule.Simulation.tick``, the node graph in the node packages); each kind has
one verb with one signature, and every time is in seconds:

* ``Plant.advance(wrench_cmd, effort_cmd, force_world, duration, on_hold=None)``: hold
  the commands for ``duration`` seconds and integrate over them
  (``uam_core.plant.MultibodyPlant``, ``uam_core.plant.PaperPlant``);
* ``Controller.step(meas, ref) -> command``: one control period
  (``uam_core.control.quad.QuadController``: the wrench U1..U4;
  ``uam_core.control.computed_torque.ComputedTorque``: the joint torques);
* ``ReferenceGenerator.step(meas) -> References``: one control period of the closed-loop
  inverse kinematics (``uam_core.clik.Clik``);
* ``Trajectory.sample(t) -> (kappa_d, kappa_d_dot)``: the desired end-effector pose and
  its rate at time t, a function of t alone (``uam_core.trajectory.Helix``);
* ``Disturbance.sample(t) -> force``: the external force on the UAV at tick time t, a
  function of t alone (``uam_core.disturbance.Disturbance``).

Blocks that step carry their period ``period`` [s] (the plant its RK4 step ``h`` [s]) and
take it in their constructor as a period, never a rate. :func:`conforms` checks a block
against its protocol (the methods and attributes exist, the verb's parameters are named
and ordered as here); tests/test_contracts.py runs it over every implementation.
"""

from __future__ import annotations

import inspect
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from .signals import Measurement, References


@runtime_checkable
class Plant(Protocol):
    """The vehicle's dynamics: commands in, state out, integrated by fixed steps.

    Attributes: ``h`` the integration step [s]; ``kind`` the plant's name; ``x`` the
    state [q, v] (SI units, radians); ``wrench`` the body wrench U1..U4 [N, N m] applied
    (after the rotor limits and the motor lag), ``effort`` the joint torques [N m] held,
    ``speeds`` the rotor speeds [rad/s].
    """

    h: float
    kind: str

    def advance(self, wrench_cmd: np.ndarray, effort_cmd: np.ndarray,
                force_world: np.ndarray, duration: float,
                on_hold: Callable[[], None] | None = None) -> None:
        """Hold the commands (zero-order hold) and integrate over ``duration``.

        :param wrench_cmd: the commanded body wrench U1..U4 [N, N m, N m, N m].
        :param effort_cmd: the commanded joint torques [N m] (q1, q2).
        :param force_world: the external force on the UAV [N], world frame.
        :param duration: the hold [s], a whole number of steps ``h``.
        :param on_hold: called once the commands are held, before integrating (what an
            observer records as applied over the period).
        :raises ValueError: if ``duration`` is not a whole number of steps.
        :raises uam_core.plant.PlantDiverged: if the state stops being finite.
        """

    def q_full(self) -> np.ndarray:
        """Return the generalized coordinates, padded to 8 [m, rad]."""

    def v_full(self) -> np.ndarray:
        """Return their rates, padded to 8 [m/s, rad/s]."""


@runtime_checkable
class Controller(Protocol):
    """A feedback law run once a control period: measurement and references in.

    Attribute ``period``: the control period [s].
    """

    period: float

    def step(self, meas: Measurement, ref: References) -> np.ndarray:
        """Compute the command of this control period.

        :param meas: the measured state at t_k.
        :param ref: the references of t_k (as they travel: ``References.wire()``).
        :return: the command, a new array (the wrench U1..U4 [N, N m] or the joint
            torques [N m]).
        """

    def set_params(self, p: dict) -> None:
        """Take new gains from the parameters ``p`` from the next period on.

        :param p: the parameters, the block's gain keys among them.
        """

    def diagnostics(self) -> dict:
        """Return the loops' internal signals of the last period, by loop name."""


@runtime_checkable
class ReferenceGenerator(Protocol):
    """The references of the controllers, from the measurement and the trajectory.

    Attribute ``period``: the control period [s].
    """

    period: float

    def step(self, meas: Measurement) -> References:
        """Compute the references of this control period.

        :param meas: the measured state at t_k.
        :return: the references at t_k.
        :raises numpy.linalg.LinAlgError: if the kinematics cannot be inverted.
        """

    def set_params(self, p: dict) -> None:
        """Take new gains from the parameters ``p`` from the next period on.

        :param p: the parameters, the block's gain keys among them.
        """


@runtime_checkable
class Trajectory(Protocol):
    """The desired end-effector pose kappa_d(t) = [x y z phi theta psi] [m, rad]."""

    def start(self, kappa0: np.ndarray) -> None:
        """Anchor the trajectory at the pose ``kappa0`` [m, rad] of t = 0.

        :param kappa0: the end effector's pose at t = 0, [x y z phi theta psi] [m, rad].
        """

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (kappa_d, kappa_d_dot) at time ``t`` [s] ([m, rad], [m/s, rad/s]).

        :param t: the time since the start [s].
        """


@runtime_checkable
class Disturbance(Protocol):
    """The scenario's external force on the UAV and the payload at the tip.

    Attribute ``payload_mass``: the payload [kg] (the plant's model only).
    """

    payload_mass: float

    def sample(self, t: float) -> np.ndarray:
        """Return the force on the UAV [N], world frame, at tick time ``t`` [s].

        :param t: the tick time [s].
        """


PROTOCOLS = (Plant, Controller, ReferenceGenerator, Trajectory, Disturbance)


def _members(protocol: type) -> tuple[list[str], list[str]]:
    """(methods, attributes) a protocol declares."""
    methods = [n for n, v in vars(protocol).items()
               if callable(v) and not n.startswith('_')]
    attributes = list(getattr(protocol, '__annotations__', {}))
    return methods, attributes


def _parameters(function: Callable) -> list[tuple[str, Any]]:
    """(name, kind) of a function's parameters after ``self``."""
    params = list(inspect.signature(function).parameters.values())
    if params and params[0].name == 'self':
        params = params[1:]
    return [(q.name, q.kind) for q in params]


def violations(block: Any, protocol: type) -> list[str]:
    """What in ``block`` breaks ``protocol``, one line each (empty: it conforms).

    Checked: every method and attribute the protocol declares exists on the block, every
    method is callable, and each method's parameters have the protocol's names, order and
    kinds (extra trailing parameters must have defaults).

    :param block: an instance of a block.
    :param protocol: one of :data:`PROTOCOLS`.
    :return: the violations, each naming the member.
    """
    name = type(block).__name__
    out = []
    methods, attributes = _members(protocol)
    for attr in attributes:
        if not hasattr(block, attr):
            out.append(f'{name}: no attribute {attr!r}')
    for meth in methods:
        impl = getattr(block, meth, None)
        if impl is None or not callable(impl):
            out.append(f'{name}: no method {meth}()')
            continue
        want = _parameters(getattr(protocol, meth))
        have = list(inspect.signature(impl).parameters.values())
        got = [(q.name, q.kind) for q in have[:len(want)]]
        if got != want:
            out.append(f'{name}.{meth}: parameters {[n for n, _ in got]}, '
                       f'not {[n for n, _ in want]}')
        extra = [q.name for q in have[len(want):] if q.default is inspect.Parameter.empty
                 and q.kind not in (q.VAR_POSITIONAL, q.VAR_KEYWORD)]
        if extra:
            out.append(f'{name}.{meth}: extra required parameters {extra}')
    return out


def conforms(block: Any, protocol: type) -> bool:
    """Whether ``block`` meets ``protocol`` (:func:`violations` is empty).

    :param block: an instance of a block.
    :param protocol: one of :data:`PROTOCOLS`.
    :return: True if nothing breaks the protocol.
    """
    return not violations(block, protocol)
