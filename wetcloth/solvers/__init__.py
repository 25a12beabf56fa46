"""Time integrators behind one interface: ``step(state_in, state_out, control, dt)``."""

from .base import Solver
from .implicit import ImplicitEuler
from .symplectic import SymplecticEuler

SOLVERS = {"symplectic": SymplecticEuler, "implicit": ImplicitEuler}


def make_solver(model, integrator: str | None = None) -> Solver:
    return SOLVERS[integrator or model.integrator](model)


__all__ = ["Solver", "ImplicitEuler", "SymplecticEuler", "SOLVERS", "make_solver"]
