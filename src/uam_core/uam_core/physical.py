"""The vehicle's physical parameters, typed, built once from the schema's model keys.

``gravity``, ``uav.*`` and ``arm.*`` of config/uam.yaml (``uam_core.params.MODEL_SPECS``
checks each value and names the file and key of a bad one). Both the robot description
(``uam_core.urdf``) and the Pinocchio model built from it (``uam_core.model``) read these
objects, so they live apart from both: neither module needs the other to describe the
vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class UavParams:
    """The UAV's parameters (the ``uav.*`` keys of config/uam.yaml).

    Mass [kg], principal inertia [kg m^2], rotor arm [m], thrust and drag coefficients b
    [N s^2] and d [N m s^2], rotor speed limits [rad/s], motor time constant [s].
    """

    mass: float
    inertia: tuple[float, float, float]
    rotor_arm_length: float
    thrust_coefficient: float
    drag_coefficient: float
    rotor_speed_min: float
    rotor_speed_max: float
    motor_time_constant: float


@dataclass(frozen=True)
class ArmParams:
    """The arm's parameters (the ``arm.*`` keys of config/uam.yaml).

    Base offset [m], joint axes and link direction (unit vectors), link mass [kg], length
    [m], inertias [kg m^2].
    """

    base_offset: tuple[float, float, float]
    joint1_axis: tuple[float, float, float]
    joint2_axis: tuple[float, float, float]
    link_direction: tuple[float, float, float]
    link_mass: float
    link_length: float
    link_inertia_joint: float
    link_inertia_axial: float


@dataclass(frozen=True)
class PhysicalParams:
    """The vehicle's physical parameters: gravity [m/s^2], the UAV and the arm."""

    gravity: float
    uav: UavParams
    arm: ArmParams

    @classmethod
    def from_params(cls, p: dict) -> 'PhysicalParams':
        """Build them from the flat parameters ``p`` (``gravity``, ``uav.*``, ``arm.*``).

        :param p: the checked parameters (``uam_core.params.load``).
        :return: the vehicle's parameters.
        :raises KeyError: for a model key missing from ``p``.
        """
        uav = UavParams(**{f: p[f'uav.{f}'] for f in UavParams.__dataclass_fields__})
        arm = ArmParams(**{f: p[f'arm.{f}'] for f in ArmParams.__dataclass_fields__})
        return cls(p['gravity'], uav, arm)
