"""A simulation: one model, its state, a control and a solver, with the conveniences scripts want."""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from . import observables
from .control import Control
from .model import Model, build_model
from .scene import load_scene
from .solvers import make_solver
from .start import settled

FRAME_S = 1.0 / 60.0


class Simulation:
    """Run a scene headless.

    >>> sim = Simulation.from_scene("one_pinch", {"cloth.resolution": 12})
    >>> rows = sim.advance(0.1)
    >>> sim.summary()["finite"]
    True
    """

    def __init__(self, model: Model):
        self.model, self.state = settled(model)  # trapped air: the cloth starts settled over it (wetcloth.start)
        model = self.model
        self.control = Control.from_model(model)
        self.solver = make_solver(model)
        self.wall_s = 0.0

    @classmethod
    def from_scene(cls, scene: str | None = None, overrides: dict | list | None = None) -> "Simulation":
        return cls(build_model(load_scene(scene, overrides)))

    @property
    def finite(self) -> bool:
        return observables.is_finite(self.state)

    def step(self, dt_s: float | None = None) -> None:
        """Advance one solver step (the model's dt unless given)."""
        t0 = time.perf_counter()
        self.solver.step(self.state, self.state, self.control, dt_s)
        self.wall_s += time.perf_counter() - t0

    def advance(self, seconds: float, record: bool = True, progress: Callable[[float], None] | None = None,
                stop_on_nonfinite: bool = True) -> list[dict]:
        """Advance by ``seconds`` of simulated time; return one summary row per 1/60 s if ``record``.

        Stops early (and returns) when the state becomes non-finite, so a blow-up is
        reported rather than propagated.
        """
        n = max(0, int(math.floor(seconds / self.model.dt_s + 1e-9)))
        rows = []
        frame = math.floor(self.state.t_s / FRAME_S + 1e-9)
        for k in range(n):
            self.step()
            blown_up = stop_on_nonfinite and not self.finite
            now = math.floor(self.state.t_s / FRAME_S + 1e-9)
            if now > frame or k == n - 1 or blown_up:
                frame = now
                if record:
                    rows.append(self.summary())
                if progress is not None:
                    progress(self.state.t_s)
            if blown_up:
                break
        return rows

    def summary(self) -> dict:
        out = observables.summary(self.model, self.state)
        out["wall_s"] = self.wall_s
        return out

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """Current vertices (N, 3) and triangles (T, 3)."""
        return self.state.x.copy(), np.asarray(self.model.triangles)

    def pressure_difference_pa(self) -> np.ndarray:
        return observables.point_pressure_difference_pa(self.model, self.state)

    def pockets(self) -> list[dict]:
        return observables.pockets(self.model, self.state)

    def default_duration_s(self) -> float:
        """Long enough for the pull to reach its height and settle for half a second."""
        m = self.model
        if not m.pinches:
            return 1.0
        travel = float(np.max(np.abs(self.control.pull_height_m - self.state.pinch_height_m)))
        return m.pull_delay_s + travel / self.control.pull_speed_m_s + 0.5


def warm_up() -> float:
    """Compile the compiled integrators' kernels now, on a 4 x 4 cloth; returns the seconds it took.

    numba compiles a kernel at its first call and caches it on disk, so only the first run after an
    install pays; the compile holds the interpreter, so an app calls this before it listens rather
    than stall its first page and its Ctrl-C.
    """
    t0 = time.perf_counter()
    Simulation.from_scene(None, {"cloth.resolution": 4, "solver.integrator": "xpbd"}).step()
    return time.perf_counter() - t0
