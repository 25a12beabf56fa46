"""Time integrators behind one interface: ``step(state_in, state_out, control, dt)``."""

from .base import Solver
from .implicit import ImplicitEuler
from .projective import ProjectiveDynamics
from .symplectic import SymplecticEuler
from .xpbd import SmallStepsXPBD

SOLVERS = {"symplectic": SymplecticEuler, "implicit": ImplicitEuler, "projective": ProjectiveDynamics, "xpbd": SmallStepsXPBD}


def make_solver(model, integrator: str | None = None) -> Solver:
    return SOLVERS[integrator or model.integrator](model)


__all__ = ["Solver", "ImplicitEuler", "ProjectiveDynamics", "SymplecticEuler", "SmallStepsXPBD", "SOLVERS", "make_solver"]
