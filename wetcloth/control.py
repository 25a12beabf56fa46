"""The control: what the user drives while a simulation runs (the pull; the app's height slider)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Control:
    pull_height_m: float  # target height of every pinch above the object's surface
    pull_speed_m_s: float  # the pinches approach their target no faster than this
    # A uniform acceleration of the cloth besides gravity (m/s^2): the object accelerating under it, or a
    # sideways push (the friction tests ramp it).
    body_acceleration_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def from_model(cls, model) -> "Control":
        pull = model.scene["pull"]
        return cls(pull_height_m=pull["height_m"], pull_speed_m_s=pull["speed_m_s"])
