"""Time each physical effect inside real solver steps.

While active, :class:`EffectTimer` wraps the force terms (the functions and
methods :class:`wetcloth.forces.Forces` and the solvers call) with a timer,
wherever a ``wetcloth`` module holds them, so whichever integrator runs, its
calls are counted. A wrapped call made inside another wrapped call is
counted with the outer one (friction inside contact), so the pieces add up
to no more than the step. What is left of a step is the integrator's own
work (its linear algebra, bookkeeping, and any effect it computes in its own
kernels, such as xpbd's spring and contact projections).
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager

# effect name -> the functions ("module:function") and methods ("module:Class.method") that compute it
PIECES = {
    "gravity": ["wetcloth.forces.gravity:add_gravity"],
    "springs (+damping)": ["wetcloth.forces.springs:Springs.add_forces"],
    "bending": ["wetcloth.forces.bending:add_bending"],
    "drag": ["wetcloth.forces.drag:add_drag"],
    "adhesion": ["wetcloth.forces.adhesion:add_adhesion"],
    "grip (the fingertip's springs)": ["wetcloth.forces.grip:Grip.add_forces", "wetcloth.forces.grip:Grip.group_forces",
                                       "wetcloth.forces.grip:Grip.per_pinch_n"],
    "air pockets: update": ["wetcloth.forces.pressure:AirPockets.update"],
    "air pockets: forces": ["wetcloth.forces.pressure:AirPockets.add_forces"],
    "contact + friction": ["wetcloth.forces.contact:resolve_contact", "wetcloth.forces.contact:apply_friction",
                           "wetcloth.forces.contact:project_out", "wetcloth.forces.contact:update_touching"],
}
COLLIDER_QUERY = "contact query (collider)"
# the effect each piece needs to be active in the model (Model.effects)
NEEDS = {"gravity": "gravity", "springs (+damping)": "springs", "bending": "bending", "drag": "drag",
         "adhesion": "adhesion", "grip (the fingertip's springs)": "grip", "air pockets: update": "air", "air pockets: forces": "air",
         "contact + friction": "contact", COLLIDER_QUERY: "contact"}


def _resolve(spec: str):
    mod_name, _, attr = spec.partition(":")
    mod = sys.modules.get(mod_name) or __import__(mod_name, fromlist=["_"])
    if "." in attr:
        cls_name, meth = attr.split(".")
        cls = getattr(mod, cls_name, None)
        return ("method", cls, meth, getattr(cls, meth, None) if cls is not None else None)
    return ("function", mod, attr, getattr(mod, attr, None))


class EffectTimer:
    def __init__(self, collider_cls=None):
        self.seconds = {name: 0.0 for name in list(PIECES) + [COLLIDER_QUERY]}
        self.calls = {name: 0 for name in self.seconds}
        self._depth = 0
        self._undo: list = []
        self.collider_cls = collider_cls

    def _wrap(self, name: str, fn):
        timer = self

        def wrapped(*args, **kwargs):
            if timer._depth:
                return fn(*args, **kwargs)
            timer._depth += 1
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                timer.seconds[name] += time.perf_counter() - t0
                timer.calls[name] += 1
                timer._depth -= 1

        wrapped.__wrapped__ = fn
        return wrapped

    def _patch_method(self, name, cls, meth, orig):
        setattr(cls, meth, self._wrap(name, orig))
        self._undo.append(lambda: setattr(cls, meth, orig))

    def _patch_function(self, name, orig):
        wrapped = self._wrap(name, orig)
        for mod_name, mod in list(sys.modules.items()):
            if not mod_name.startswith("wetcloth") or mod is None:
                continue
            for attr, value in list(vars(mod).items()):
                if value is orig:
                    setattr(mod, attr, wrapped)
                    self._undo.append(lambda m=mod, a=attr: setattr(m, a, orig))

    @contextmanager
    def active(self):
        try:
            for name, specs in PIECES.items():
                for spec in specs:
                    kind, owner, attr, orig = _resolve(spec)
                    if orig is None:
                        continue  # renamed by a later change: that piece is simply not timed
                    if kind == "method":
                        self._patch_method(name, owner, attr, orig)
                    else:
                        self._patch_function(name, orig)
            if self.collider_cls is not None and "query" in vars(self.collider_cls):
                self._patch_method(COLLIDER_QUERY, self.collider_cls, "query", vars(self.collider_cls)["query"])
            yield self
        finally:
            for undo in reversed(self._undo):
                undo()
            self._undo.clear()


def effect_costs(sim, steps: int, max_wall_s: float) -> dict:
    """Run up to ``steps`` steps of ``sim`` (stopping after ``max_wall_s``) with every effect timed.

    Returns the step count, wall seconds per step and, per effect, seconds per step and calls per step.
    """
    timer = EffectTimer(type(sim.model.collider))
    done = 0
    t0 = time.perf_counter()
    with timer.active():
        while done < steps and (done == 0 or time.perf_counter() - t0 < max_wall_s):
            sim.step()
            done += 1
    wall = time.perf_counter() - t0
    return {
        "steps": done,
        "s_per_step": wall / done,
        "effects": {name: {"s_per_step": timer.seconds[name] / done, "calls_per_step": timer.calls[name] / done,
                           "active": NEEDS[name] in sim.model.effects}
                    for name in timer.seconds},
    }
