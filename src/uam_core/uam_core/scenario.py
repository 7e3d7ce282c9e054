"""The scenario's parameters, typed, built once from the schema's ``scenario.*`` keys.

config/scenarios/<name>.yaml: the run's name, duration and plant, and the disturbances
(uam_core.disturbance says what each is). ``uam_core.params`` checks every value and names
the file and key of a bad one; these objects only gather the checked values, so that the
blocks read fields, not keys.
"""

from __future__ import annotations

from dataclasses import dataclass

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class SineForce:
    """A sinusoidal force on the UAV (``scenario.sine_force.*``).

    amplitude [N] (world frame), frequency [Hz], from start [s].
    """

    amplitude: Vector
    frequency: float
    start: float


@dataclass(frozen=True)
class Wind:
    """The wind (``scenario.wind.*``).

    speed: the mean wind along world x [m/s]; drag_coefficient: k [N s^2/m^2] of the
    force F = k |w| w (0 = none); start: when the wind starts [s].
    """

    speed: float
    drag_coefficient: float
    start: float


@dataclass(frozen=True)
class DrydenTurbulence:
    """Dryden turbulence (``scenario.dryden.*``).

    intensity: (sigma_u, sigma_v, sigma_w) [m/s] (0 = off); scale_length: (L_u, L_v, L_w)
    [m]; seed: the random generator's seed, a whole number.
    """

    intensity: Vector
    scale_length: Vector
    seed: float


@dataclass(frozen=True)
class Gust:
    """A 1-cosine gust (``scenario.gust.*``).

    amplitude: the peak wind [m/s] (world frame); start [s]; length: its duration [s].
    """

    amplitude: Vector
    start: float
    length: float


@dataclass(frozen=True)
class ScenarioParams:
    """One scenario: what runs, and the disturbances on the vehicle.

    name; duration: the simulated time [s]; plant: ``multibody`` or ``paper``; uav_force
    [N] (world frame) from uav_force_start [s]; tip_weight [N] carried from
    tip_weight_start [s]; sine, wind, dryden, gust: the further disturbances.
    """

    name: str
    duration: float
    plant: str
    uav_force: Vector
    uav_force_start: float
    tip_weight: float
    tip_weight_start: float
    sine: SineForce
    wind: Wind
    dryden: DrydenTurbulence
    gust: Gust

    @classmethod
    def from_params(cls, p: dict) -> 'ScenarioParams':
        """Build them from the checked flat parameters ``p`` (``scenario.*``).

        :param p: the parameters (``uam_core.params.load``).
        :return: the scenario's parameters.
        :raises KeyError: for a ``scenario.*`` key missing from ``p``.
        """
        def group(kind, name):
            return kind(*(p[f'scenario.{name}.{f}'] for f in kind.__dataclass_fields__))
        return cls(p['scenario.name'], p['scenario.duration'], p['scenario.plant'],
                   p['scenario.uav_force'], p['scenario.uav_force_start'],
                   p['scenario.tip_weight'], p['scenario.tip_weight_start'],
                   group(SineForce, 'sine_force'), group(Wind, 'wind'),
                   group(DrydenTurbulence, 'dryden'), group(Gust, 'gust'))
