"""wetcloth's web app: a viser server around a running :class:`wetcloth.Simulation`.

Installed as ``wetcloth_app`` (the folder ``app/`` of the repository). Start it
with ``wetcloth app [SCENE] [--set KEY=VALUE ...] [--host 127.0.0.1] [--port 8080]``
or ``python -m wetcloth_app``. The library itself never imports viser; this
package holds no physics, only the GUI, a control channel and the thread that
steps the simulation.
"""

from .control import ControlChannel, ControlError, Setting
from .runner import Frame, SimulationRunner

__all__ = ["ControlChannel", "ControlError", "Setting", "Frame", "SimulationRunner", "App", "serve"]


def __getattr__(name):
    # viser is imported only when the server is wanted.
    if name in ("App", "serve"):
        from . import server

        return getattr(server, name)
    raise AttributeError(name)
