"""The state at t = 0: a cloth over trapped air starts settled on it, in static equilibrium.

A scene with trapped air (``air.initial_volume_cm3``) lays the cloth as a low dome over
that air inside a flat margin that seals it (wetcloth.model). The dome's shape is a guess,
not an equilibrium: released as it is, it sags or springs up at its rim in the first steps,
and an integrator whose step lifts the rim past ``contact.lift_gap_m`` lets the air out
before the pull begins. So before t = 0 the cloth settles over its air, the air held
(K = P_o V0) and the pinches where they start: backward Euler steps of ``SETTLE_STEP_S``
(the newton integrator, whatever the scene's) until no point moves more than
``SETTLE_MOVE_M`` in a step; the model's start positions are then the settled ones, so the
pinches hold the cloth where it settled, and the run starts at rest.
"""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np

from .control import Control
from .model import Model, build_model
from .scene import SceneWarning

SETTLE_STEP_S = 0.05
SETTLE_MOVE_M = 1e-5  # settled: a step of SETTLE_STEP_S moves no point further than this
SETTLE_MAX_STEPS = 200
# The last few settles, by what they depend on (:func:`_settle_key`): runs that differ only in the pull or
# the integrator (a parameter sweep, the extremes' corners) settle once. A settle at 50 x 50 takes minutes.
_SETTLED: dict[str, tuple[np.ndarray, object]] = {}
_SETTLED_KEEP = 4


def _settle_key(scene: dict) -> str:
    """What the settle depends on: the scene less the pull's motion and the integrator's knobs (the
    settle holds the pinches where they start and solves with newton, to its own tolerance)."""
    s = copy.deepcopy(scene)
    for k in ("height_m", "speed_m_s", "delay_s"):
        s.get("pull", {}).pop(k, None)
    solver = s.get("solver", {})
    s["solver"] = {"newton_max_iterations": solver.get("newton_max_iterations"),  # the settle's own tolerance
                   "newton_tolerance_m": min(float(solver.get("newton_tolerance_m", 1.0)), 0.1 * SETTLE_MOVE_M)}
    return json.dumps(s, sort_keys=True, default=str)


def settled(model: Model) -> tuple[Model, "object"]:
    """The model to run and its state at t = 0: for trapped air, settled over it (module doc)."""
    state = model.initial_state()
    if model.initial_air_m3 <= 0 or not model.has("air") or not state.pocket_sealed.any():
        return model, state
    key = _settle_key(model.scene)
    if key in _SETTLED:
        x, state = _SETTLED[key]
        return build_model(model.scene, x_start=x), copy.deepcopy(state)
    model, state = _settle(model, state)
    while len(_SETTLED) >= _SETTLED_KEEP:
        _SETTLED.pop(next(iter(_SETTLED)))
    _SETTLED[key] = (state.x.copy(), copy.deepcopy(state))
    return model, state


def _settle(model: Model, state) -> tuple[Model, "object"]:
    """Backward Euler steps from ``state`` until the cloth is at rest over its air (module doc)."""
    from .solvers.newton import NewtonEuler

    solver = NewtonEuler(model)
    solver.tol_m = min(solver.tol_m, 0.1 * SETTLE_MOVE_M)  # each settling step solved well inside the criterion
    hold = Control(pull_height_m=0.0, pull_speed_m_s=1.0)
    for _ in range(SETTLE_MAX_STEPS):
        hold.pull_height_m = float(np.mean(state.pinch_height_m)) if len(state.pinch_height_m) else 0.0
        x0 = state.x.copy()
        solver.step(state, state, hold, SETTLE_STEP_S)
        move = float(np.abs(state.x - x0).max())
        if move < SETTLE_MOVE_M:
            break
    else:
        warnings.warn(SceneWarning(
            f"the cloth over air.initial_volume_cm3 = {model.initial_air_m3 * 1e6:g} did not settle in "
            f"{SETTLE_MAX_STEPS} steps of {SETTLE_STEP_S:g} s (its last moved {move * 1e3:.3g} mm): it starts "
            "not quite at rest"), stacklevel=3)
    # The settled cloth at rest at t = 0, its air as it was (K, not P_o times the settled volume: the
    # settle pressed it by the cloth's weight).
    state.t_s, state.steps = 0.0, 0
    state.v[:] = 0.0
    state.pinch_force_n = np.zeros_like(state.pinch_force_n)
    state.pressure_force_work_j = state.air_work_j = state.friction_ratio_max = 0.0
    state.air_trapped_pa_m3 = state.air_entered_pa_m3 = state.air_vented_pa_m3 = 0.0
    state.solver_failures = 0
    return build_model(model.scene, x_start=state.x), state
