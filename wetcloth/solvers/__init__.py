"""Time integrators behind one interface: ``step(state_in, state_out, control, dt)``."""

from .base import Solver
from .implicit import ImplicitEuler
from .newton import NewtonEuler
from .symplectic import SymplecticEuler
from .xpbd import SmallStepsXPBD

SOLVERS = {"symplectic": SymplecticEuler, "implicit": ImplicitEuler, "xpbd": SmallStepsXPBD,
           "newton": NewtonEuler}


def make_solver(model, integrator: str | None = None) -> Solver:
    return SOLVERS[integrator or model.integrator](model)


__all__ = ["Solver", "ImplicitEuler", "SymplecticEuler", "SmallStepsXPBD", "NewtonEuler", "SOLVERS", "make_solver"]
