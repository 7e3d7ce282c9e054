"""The controllers' parameters, typed, built once from the schema's ``control.*`` keys.

The schema (uam_core.params) checks every value and names the file and key of a bad one;
these objects only gather the checked values so that the control blocks read fields, not
keys built from strings. Only the selected law's gain group is read (the other one need
not be in the files).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import ARM_LOOPS, QUAD_LOOPS, ParamError
from .implicit_stw import ImplicitStwGains
from .super_twisting import StwGains

#: The laws whose inner loops are super-twisting with the model terms of eqs. 28, 31-37.
STW_LAWS = ('stwca', 'implicit_stw')


def model_mass(p: dict) -> float:
    """Return the mass [kg] that eqs. 22 and 28 use (``control.mass_model``).

    UAV plus both links (default, the nominal vehicle without payload) or the UAV alone.

    :param p: the parameters (``control.mass_model``, ``uav.mass``, ``arm.link_mass``).
    :return: the mass [kg].
    :raises ValueError: for another choice.
    """
    choice = p['control.mass_model']
    if choice == 'uav_and_links':
        return p['uav.mass'] + 2.0 * p['arm.link_mass']
    if choice == 'uav':
        return p['uav.mass']
    raise ValueError(f'control.mass_model: {choice!r} is not uav_and_links or uav')


def model_based(p: dict) -> bool:
    """Return whether the inner loops carry the model terms (eqs. 31-33, a_ref).

    The super-twisting laws (STW_LAWS) always, the PID baseline with
    ``control.pid.feedforward: full``, any other law not.

    :param p: the parameters (``control.law``; ``control.pid.feedforward`` for PID).
    :return: True if they do.
    """
    law = p['control.law']
    return law in STW_LAWS or (law == 'pid' and p['control.pid.feedforward'] == 'full')


@dataclass(frozen=True)
class PidGains:
    """One PID's gains: kp, ki [1/s], kd [s] (over the units of its error)."""

    kp: float
    ki: float
    kd: float

    @classmethod
    def from_params(cls, p: dict, prefix: str) -> 'PidGains':
        """Build them from ``<prefix>.kp``, ``.ki``, ``.kd`` of the parameters ``p``.

        :param p: the checked parameters.
        :param prefix: the gains' key prefix (``control.pid.z``, ...).
        :return: the gains.
        """
        return cls(p[prefix + '.kp'], p[prefix + '.ki'], p[prefix + '.kd'])


@dataclass(frozen=True)
class LoopParams:
    """One inner loop's law and that law's gains.

    law: ``stwca``, ``implicit_stw`` or ``pid``; stw: the super-twisting gains (StwGains
    for stwca, ImplicitStwGains for implicit_stw); pid: the PID gains (pid only);
    gain_floor, gain_ceiling: the bounds on K1, K2 (0 = off; stwca only);
    discretisation: ``explicit`` or ``implicit`` (stwca only).
    """

    law: str
    stw: StwGains | None = None
    pid: PidGains | None = None
    gain_floor: float = 0.0
    gain_ceiling: float = 0.0
    discretisation: str = 'explicit'

    @classmethod
    def from_params(cls, p: dict, law: str, loop: str) -> 'LoopParams':
        """Build them for ``loop`` (z, roll, pitch, yaw, q1, q2) under ``law``.

        :param p: the checked parameters.
        :param law: ``stwca``, ``pid`` or ``implicit_stw``.
        :param loop: the loop's name.
        :return: the loop's parameters.
        :raises ParamError: for a law without gains here (one line).
        """
        if law == 'stwca':
            k = f'control.stwca.{loop}.'
            gains = StwGains(p[k + 'lambda'], p[k + 'k1_0'], p[k + 'k2_0'], p[k + 'alpha'],
                             p[k + 'epsilon'], p[k + 'tau'])
            return cls(law, stw=gains, gain_floor=p['control.stwca.gain_floor'],
                       gain_ceiling=p['control.stwca.gain_ceiling'],
                       discretisation=p['control.stwca.discretisation'])
        if law == 'implicit_stw':
            k = f'control.implicit_stw.{loop}.'
            names = ('lambda', 'horizon', 'k1_0', 'k1_min', 'k1_max', 'rate', 'band',
                     'epsilon', 'beta_0')
            return cls(law, stw=ImplicitStwGains(*(p[k + n] for n in names)))
        if law == 'pid':
            return cls(law, pid=PidGains.from_params(p, f'control.pid.{loop}'))
        raise ParamError(f'control.law: {law}: no gains for it in uam_core.control.gains.'
                         f'LoopParams.from_params: docs/contributing.md, adding a controller')


@dataclass(frozen=True)
class QuadParams:
    """The quadrotor controller's parameters (eqs. 22-33).

    law: the inner loops' law; mass [kg] (``control.mass_model``); gravity [m/s^2];
    inertia (Ixx, Iyy, Izz) [kg m^2]; model_based: the inner loops carry the model terms;
    thrust_filter, attitude_reference_filter: time constants [s]; outer: the x and y PIDs
    (eqs. 23-24); loops: the inner loops' parameters in the order of QUAD_LOOPS.
    """

    law: str
    mass: float
    gravity: float
    inertia: tuple[float, float, float]
    model_based: bool
    thrust_filter: float
    attitude_reference_filter: float
    outer: tuple[PidGains, PidGains]
    loops: tuple[LoopParams, ...]

    @classmethod
    def from_params(cls, p: dict, law: str | None = None) -> 'QuadParams':
        """Build them from ``p``; ``law`` (default ``control.law``) selects the gains read.

        :param p: the checked parameters.
        :param law: the law whose gains are read (None: ``control.law``).
        :return: the quadrotor controller's parameters.
        :raises ValueError: for an unknown ``control.mass_model``.
        """
        law = p['control.law'] if law is None else law
        ix, iy, iz = p['uav.inertia']
        return cls(law, model_mass(p), p['gravity'], (ix, iy, iz), model_based(p),
                   p['control.thrust_filter'], p['control.attitude_reference_filter'],
                   tuple(PidGains.from_params(p, f'control.outer.{ax}') for ax in 'xy'),
                   tuple(LoopParams.from_params(p, law, loop) for loop in QUAD_LOOPS))


def arm_loops(p: dict, law: str | None = None) -> tuple[LoopParams, ...]:
    """Return the arm's joint loops' parameters (q1, q2) under ``law`` (default the file's).

    :param p: the checked parameters.
    :param law: the law whose gains are read (None: ``control.law``).
    :return: the q1 and q2 loops' parameters.
    """
    law = p['control.law'] if law is None else law
    return tuple(LoopParams.from_params(p, law, loop) for loop in ARM_LOOPS)
