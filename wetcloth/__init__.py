"""wetcloth: a mass-spring cloth sealed onto objects by its water film, with Boyle's-law air pockets.

The library never imports viser. Typical use::

    from wetcloth import Simulation
    sim = Simulation.from_scene("one_pinch", {"pull.height_m": 0.05})
    rows = sim.advance(1.5)          # one summary row per 1/60 s
    print(sim.summary()["pull_force_n"])
    vertices, faces = sim.mesh()
"""

from .control import Control
from .model import Model, build_model
from .scene import SceneError, list_scenes, load_scene
from .simulation import Simulation
from .solvers import ImplicitEuler, SymplecticEuler, make_solver
from .state import State

__all__ = ["Control", "Model", "build_model", "SceneError", "list_scenes", "load_scene", "Simulation",
           "ImplicitEuler", "SymplecticEuler", "make_solver", "State"]
