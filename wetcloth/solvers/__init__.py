"""Time integrators behind one interface: ``step(state_in, state_out, control, dt)``."""

from .base import Solver
from .implicit import ImplicitEuler
from .projective import ProjectiveDynamics
from .symplectic import SymplecticEuler
from .xpbd import SmallStepsXPBD

SOLVERS = {"symplectic": SymplecticEuler, "implicit": ImplicitEuler, "projective": ProjectiveDynamics, "xpbd": SmallStepsXPBD}


def make_solver(model, integrator: str | None = None) -> Solver:
    return SOLVERS[integrator or model.integrator](model)


def warm_up() -> float:
    """Compile the compiled integrators' kernels now, on a 4 x 4 cloth; returns the seconds it took.

    numba compiles a kernel at its first call and caches it on disk, so only the first run after an
    install pays (about 9 s for xpbd's); the compile holds the interpreter, so an app calls this
    before it listens rather than stall its first page and its Ctrl-C.
    """
    import time

    from ..simulation import Simulation

    t0 = time.perf_counter()
    Simulation.from_scene(None, {"cloth.resolution": 4, "solver.integrator": "xpbd"}).step()
    return time.perf_counter() - t0


__all__ = ["Solver", "ImplicitEuler", "ProjectiveDynamics", "SymplecticEuler", "SmallStepsXPBD", "SOLVERS", "make_solver", "warm_up"]
