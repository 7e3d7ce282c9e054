"""Scenario disturbances: an external force on the UAV and a payload at the tip.

The force (world frame) is a step at ``scenario.uav_force_start``, sampled at each control
tick and held over the period like the commands. The payload (``scenario.tip_weight``
newtons) is a point mass in the plant's model only: the controllers do not know it.
"""

from __future__ import annotations

import numpy as np


class Disturbance:
    def __init__(self, p: dict):
        self.force = np.array(p['scenario.uav_force'])
        self.start = p['scenario.uav_force_start']
        self.payload_mass = p['scenario.tip_weight'] / p['gravity'] if p['gravity'] > 0 else 0.0

    def force_world(self, t: float) -> np.ndarray:
        return self.force if t >= self.start else np.zeros(3)
