"""The state: what a step changes (positions, velocities, contact flags, the air in each pocket).

Plain NumPy arrays in a small dataclass. Solvers read a state and write the
next one; observables are pure functions of a model and a state.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np


@dataclass
class State:
    t_s: float
    x: np.ndarray  # (N, 3) positions, m
    v: np.ndarray  # (N, 3) velocities, m/s
    touching: np.ndarray  # (N,) bool: in contact with the object (with hysteresis)
    pinch_height_m: np.ndarray  # (P,) current height of each pinch above the surface
    pinch_force_n: np.ndarray  # (P, 3) force each pinch exerted on the cloth in the last step
    steps: int = 0
    # Air pockets (the wet physics): per-point label into the per-pocket arrays.
    pocket_label: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (N,), -1: no pocket
    pocket_air_pa_m3: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (M,) K = P V per pocket
    pocket_sealed: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (M,)
    pocket_volume_m3: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (M,) gap volume (eq. 3.10)
    pocket_pressure_pa: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (M,) inside pressure
    point_dp_pa: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,) P_in - P_o under each point
    # The ledger of air flows since t = 0 (Pa m^3, K units): the sealed air changes only through these,
    # sum(K sealed) = K(0) + trapped + entered - vented.
    air_trapped_pa_m3: float = 0.0  # atmospheric air sealed in when an open pocket closed its rim
    air_entered_pa_m3: float = 0.0  # net air in through leakage and the entry pressure (negative: out)
    air_vented_pa_m3: float = 0.0  # sealed air lost when its pocket opened to the free edge
    # The energy ledger since t = 0 (J): the work the pressure force did on the cloth, sum F . dx, and
    # the work the air did, sum (P - P_o) dV at its air K within each step; the two agree when the force
    # is the gradient of the air's energy (forces/pressure.py). Each step by the trapezoidal rule.
    pressure_force_work_j: float = 0.0
    air_work_j: float = 0.0
    # Friction in the last step: the largest F_t / (mu_s F_n) over the points that stuck (<= 1 is Coulomb).
    friction_ratio_max: float = 0.0
    # Steps or iterations an integrator could not complete as designed (the newton integrator: a line
    # search that could not lower the potential, or the iteration cap reached), counted since t = 0.
    solver_failures: int = 0

    @classmethod
    def initial(cls, model) -> "State":
        N = model.n_points
        x = np.array(model.x_start)
        d, _ = model.collider.query(x)
        touching = d < model.touch_gap_m
        P = len(model.pinches)
        s = cls(
            t_s=0.0,
            x=x,
            v=np.zeros((N, 3)),
            touching=touching,
            pinch_height_m=np.array([p.start_height_m for p in model.pinches], float),
            pinch_force_n=np.zeros((P, 3)),
            pocket_label=np.full(N, -1, np.int64),
            point_dp_pa=np.zeros(N),
        )
        if model.has("air"):
            from .forces.pressure import AirPockets

            AirPockets(model).initialise(s)
        return s

    def copy(self) -> "State":
        return copy.deepcopy(self)

    def assign(self, other: "State") -> None:
        """Copy ``other`` into this state (arrays copied, no aliasing)."""
        for k, v in other.__dict__.items():
            setattr(self, k, v.copy() if isinstance(v, np.ndarray) else v)
