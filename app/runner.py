"""The simulation thread: one :class:`wetcloth.Simulation`, stepped up to real time, fed by a control channel.

Only this thread calls the library. GUI events arrive through
:class:`~wetcloth_app.control.ControlChannel` and are applied between two
solver steps; what the browser shows leaves as immutable :class:`Frame`
snapshots (copies), published at a bounded rate, so a frame is never a
half-updated state. A solver failure (an exception, a non-finite state)
pauses the run and is reported in the frame's message; the thread survives.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from wetcloth import Simulation, SceneError, build_model, list_scenes, load_scene
from wetcloth.scene import SCHEMA
from wetcloth.colour import PressureScale, pressure_on_cloth_pa, scene_scale
from wetcloth.render import object_surface
from wetcloth.scene import parse_override
from wetcloth.simulation import warm_up
from wetcloth.solvers import SOLVERS

from .control import ControlChannel, ControlError, Setting
from .colour import MODES, PRESSURE_SCALES, gap_scale_mm
from .profile import ProfileLine

FRAME_S = 1.0 / 60.0  # the Step button advances this much simulated time
PINCH_MODES = ("none", "one point", "two points")
OBJECTS = ("none", "plane", "sphere", "box", "mesh")
DEFAULT_MESH = "bowl_bump.obj"  # in assets/meshes: what the object choice "mesh" loads
TWO_POINTS = [[0.35, 0.5], [0.65, 0.5]]  # the two_pinch scene's pinches
MAX_LAG_S = 0.1  # behind real time by more than this: run in slow motion rather than catch up

# The resolutions offered; the app starts at DEFAULT_RESOLUTION unless --set cloth.resolution
# says otherwise.
RESOLUTIONS = (10, 12, 16, 20, 25, 30, 40, 50)
# Wall seconds per simulated second of the default scene (one_pinch, pulled as in the app), per
# integrator at its defaults and resolution, measured headless with
# `python -m wetcloth_app.measure_cost` on the 2-core development machine (newton: 1.5 s simulated
# on the quiet machine; xpbd: mean of two runs of 0.3 s on the quiet machine; implicit and
# symplectic with the machine shared, so on the slow side). The app's
# default resolution is chosen from it (realtime_resolution): re-measure it, and the default follows.
MEASURED_COST_S_PER_S: dict[str, dict[int, float]] = {
    "newton": {10: 0.21, 12: 0.28, 16: 0.31, 20: 0.48, 25: 0.59, 30: 1.51, 40: 3.20, 50: 7.46},
    "xpbd": {10: 0.52, 12: 0.75, 16: 1.39, 20: 2.18, 25: 3.20, 30: 4.70, 40: 8.16, 50: 12.88},
    "implicit": {10: 5.4, 12: 4.7, 16: 9.5, 20: 17.1},
    "symplectic": {10: 24.9, 12: 31.5, 16: 50.7, 20: 72.0},
}
# The share of real time the simulation thread may take and still play in real time with a
# browser on the same two cores: the streamer, the GLB encoding and a software-WebGL browser take
# the rest. Measured in headless Chromium (tests/browser_measure.py): xpbd at resolution 12
# (0.75 s per s headless) plays at 1.00x real time, at 16 (1.39) in slow motion.
REALTIME_BUDGET = 0.8
DEFAULT_INTEGRATOR = SCHEMA["solver"]["integrator"].default  # the scenes' integrator
FALLBACK_RESOLUTION = 12  # an integrator with no measured cost


def realtime_resolution(costs: dict[int, float] | None, budget: float = REALTIME_BUDGET) -> int:
    """The finest resolution whose measured cost fits ``budget`` wall s per simulated s (the coarsest
    measured one if none does; FALLBACK_RESOLUTION without a table)."""
    if not costs:
        return FALLBACK_RESOLUTION
    fits = [r for r, c in costs.items() if c <= budget]
    return max(fits) if fits else min(costs)


DEFAULT_RESOLUTION = realtime_resolution(MEASURED_COST_S_PER_S.get(DEFAULT_INTEGRATOR))
START_DELAY_S = 1.0  # after the first browser connects: time for it to draw the cloth before the pull starts


def settings(scenes: tuple[str, ...], integrators: tuple[str, ...]) -> dict[str, Setting]:
    """Every control the GUI offers, with its range, as the channel validates it."""
    return {
        "scene": Setting("Scene", "choice", "restart", choices=scenes),
        "object": Setting("Object", "choice", "restart", choices=OBJECTS),
        "wetness": Setting("Wetness", "float", "rebuild", 0.0, 1.0),
        "air_volume_cm3": Setting("Air volume (cm³)", "float", "restart", 0.0, 2000.0),
        "pull_height_cm": Setting("Pull height (cm)", "float", "live", 0.0, 30.0),
        "pinch_mode": Setting("Pinch mode", "choice", "restart", choices=PINCH_MODES),
        "integrator": Setting("Integrator", "choice", "rebuild", choices=integrators),
        "resolution": Setting("Resolution", "int", "restart", 3, 100),
        "colouring": Setting("Colouring", "choice", "display", choices=MODES),
        "pressure_scale": Setting("Pressure scale", "choice", "display", choices=PRESSURE_SCALES),
        "follow_camera": Setting("Camera follows the cloth", "bool", "display"),
        "playing": Setting("Playing", "bool", "live"),
        "click_places_pinch": Setting("Click on the cloth places a pinch", "bool", "display"),
    }


@dataclass(frozen=True)
class Frame:
    """One consistent snapshot of the simulation, for the browser (arrays are private copies)."""

    serial: int
    model_serial: int  # changes when the model is rebuilt (object, pinches, topology)
    vertices: np.ndarray  # (N, 3) m, always finite
    faces: np.ndarray  # (T, 3)
    uv: np.ndarray  # (N, 2) cloth coordinates of the vertices
    pressure_pa: np.ndarray  # (N,) P - P_o on the cloth, Pa (wetcloth.colour: suction negative, 0 off sealed pockets)
    gap_mm: np.ndarray  # (N,) gap between each point and the object, mm (0 with no object or not shown)
    touching: np.ndarray  # (N,) bool
    pinch_positions: np.ndarray  # (P, 3) m
    summary: dict
    steps_per_s: float
    realtime_factor: float
    playing: bool
    message: str
    up: np.ndarray  # (3,) the object's up direction
    eu: np.ndarray  # (3,) cloth u direction at the start
    ev: np.ndarray  # (3,) cloth v direction at the start
    size_m: float
    object_mesh: tuple[np.ndarray, np.ndarray] | None  # what to draw for the object (vertices, faces)
    n: int  # points per side
    scene_scale: PressureScale  # the pressure colour scale the scene fixes for this run
    gap_max_mm: float  # the gap height's colour scale, fixed from the pull height at the last build
    profile_cm: tuple  # (distance, cloth height, object's surface height or None), cm, along the section line
    atmospheric_pa: float = 101325.0  # P_o
    waiting: bool = False  # held at t = 0 until a browser connects


def object_mesh(model) -> tuple[np.ndarray, np.ndarray] | None:
    """Triangles that draw the model's object, set back from its surface so the cloth on it hides it
    (wetcloth.render.object_surface, as the figures draw it)."""
    return object_surface(model)


def _values_from_scene(scene: dict) -> dict[str, Any]:
    n_points = len(scene["pull"]["points"])
    return {
        "object": scene["object"]["kind"],
        "wetness": scene["cloth"]["wetness"],
        "air_volume_cm3": min(scene["air"]["initial_volume_cm3"], 2000.0),
        "pull_height_cm": min(scene["pull"]["height_m"] * 100.0, 30.0),
        "pinch_mode": PINCH_MODES[min(n_points, 2)],
    }


class SimulationRunner:
    """Owns the simulation and the thread that steps it.

    ``scene`` and ``overrides`` (a list of ``KEY=VALUE`` strings or a dict, as
    :func:`wetcloth.load_scene` takes them) give the first scene; a bad one
    raises :class:`wetcloth.SceneError` here, before any thread starts.
    ``realtime=False`` steps as fast as it can (tests). ``waiting=True`` holds the run at t = 0
    until :meth:`release` (the app releases it when the first browser has connected, so the
    pull is seen from its start); events are applied and frames published meanwhile.
    """

    def __init__(self, scene: str | None = None, overrides: list[str] | dict | None = None, *,
                 realtime: bool = True, frame_hz: float = 30.0, playing: bool = True, waiting: bool = False):
        self.realtime = realtime
        self.frame_interval_s = 1.0 / frame_hz
        self.first_scene = scene or "one_pinch"
        given = load_scene(self.first_scene, overrides)  # validates the command line's --set
        raw = load_scene(self.first_scene, [])
        # Keep exactly the overridden keys (as validated values) for the first scene.
        if isinstance(overrides, dict):
            names = [tuple(k.split(".")) for k in overrides]
        else:
            names = [parse_override(text)[:2] for text in overrides or []]
        self.base_overrides = {f"{s}.{k}": given[s][k] for s, k in names}
        scenes = tuple(list_scenes())
        if self.first_scene not in scenes:
            scenes = scenes + (self.first_scene,)  # a scene given as a file path
        # The finest resolution that plays in real time with the scene's integrator (its measured cost).
        resolution = (given["cloth"]["resolution"] if "cloth.resolution" in self.base_overrides
                      else realtime_resolution(MEASURED_COST_S_PER_S.get(given["solver"]["integrator"])))
        values = {
            "scene": self.first_scene,
            "integrator": given["solver"]["integrator"],
            "resolution": resolution,
            "colouring": MODES[0],
            "pressure_scale": PRESSURE_SCALES[0],
            "follow_camera": True,
            "playing": playing,
            "click_places_pinch": True,
            **_values_from_scene(given),
        }
        self.channel = ControlChannel(settings(scenes, tuple(SOLVERS)), values)
        self.applied = self.channel.values()  # what the simulation runs with (this thread's copy)
        self.points = [list(p) for p in given["pull"]["points"]]
        self._file_kind = raw["object"]["kind"]
        self.message = ""
        self.waiting = waiting
        self._model_serial = 0
        self._serial = 0
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._history: deque = deque(maxlen=3000)  # (t_s, gap_cm3, P - P_o of the pocket in kPa)
        self._rate: deque = deque(maxlen=200)  # (wall_s, t_s, steps) at each publish
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.step_hook: Callable[[Simulation], None] | None = None  # tests: called after every step
        self.sim = self._build(self._overrides())
        # Compile the integrators' kernels here, before any thread starts: numba's first compile
        # (about 9 s after an install; cached on disk after) holds the interpreter, and would
        # otherwise stall the server's first page and Ctrl-C.
        warm_up()
        self._after_build()
        self._publish()

    # --- public, any thread ---

    def start(self) -> "SimulationRunner":
        self._thread = threading.Thread(target=self._loop, name="wetcloth-simulation", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        self.channel.command("wake")
        if self._thread is not None:
            self._thread.join(timeout_s)

    def release(self) -> None:
        """End the wait at t = 0 (from any thread): the run starts playing from its start."""
        self.channel.command("release")

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def latest(self) -> Frame:
        with self._lock:
            return self._frame

    def history(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time (s), gap volume (cm³) and the pocket's P - P_o (kPa) since the last restart."""
        with self._lock:
            h = np.array(self._history, float).reshape(-1, 3)
        return h[:, 0], h[:, 1], h[:, 2]

    # --- building ---

    def _overrides(self, scene_change: bool = False) -> dict:
        v = self.applied
        o = dict(self.base_overrides) if v["scene"] == self.first_scene else {}
        o["cloth.resolution"] = int(v["resolution"])
        o["solver.integrator"] = v["integrator"]
        if scene_change:
            return o
        if v["object"] != o.get("object.kind", self._file_kind):
            o = {k: x for k, x in o.items() if not k.startswith("object.")}
        if v["object"] != self._file_kind:
            o["object.kind"] = v["object"]
            if v["object"] == "mesh":
                o["object.path"] = DEFAULT_MESH
        o["cloth.wetness"] = float(v["wetness"])
        # Air cannot be trapped without an object to trap it against.
        o["air.initial_volume_cm3"] = float(v["air_volume_cm3"]) if v["object"] != "none" else 0.0
        o["pull.height_m"] = float(v["pull_height_cm"]) / 100.0
        o["pull.points"] = [list(p) for p in self.points]
        return o

    def _build(self, overrides: dict) -> Simulation:
        sim = Simulation(build_model(load_scene(self.applied["scene"], overrides)))
        sim.control.pull_height_m = float(self.applied["pull_height_cm"]) / 100.0
        return sim

    def _after_build(self) -> None:
        self._model_serial += 1
        with self._lock:
            if self.sim.state.t_s == 0.0 or (self._history and self._history[-1][0] > self.sim.state.t_s):
                self._history.clear()  # a restart; a rebuild that keeps the state keeps its curve
            self._rate.clear()
        self._anchor = (time.perf_counter(), self.sim.state.t_s)
        m = self.sim.model
        self._object_mesh = object_mesh(m)
        _, self._eu, self._ev = m.collider.frame(m.size_m)
        self._scene_scale = scene_scale(m)
        self._gap_max_mm = gap_scale_mm(float(self.applied["pull_height_cm"]) / 100.0)
        self._profile = ProfileLine(m)

    def _compatible(self, old, new) -> bool:
        """Can the running state carry over to ``new`` (same points, pinches and effects)?"""
        a, b = old.model, new.model
        return (a.n_points == b.n_points and len(a.pinches) == len(b.pinches)
                and all(np.array_equal(p.indices, q.indices) for p, q in zip(a.pinches, b.pinches))
                and set(a.effects) == set(b.effects) and np.array_equal(a.pinned, b.pinned))

    # --- the thread ---

    def _loop(self) -> None:
        next_publish = 0.0
        while not self._stop.is_set():
            try:
                events = self.channel.drain()
                if events:
                    self._apply(events)
                    next_publish = 0.0
                now = time.perf_counter()
                if self.applied["playing"] and not self.waiting:
                    lag = self._anchor[1] + (now - self._anchor[0]) - self.sim.state.t_s
                    if not self.realtime or lag > 0:
                        self._step_once()
                        if lag > MAX_LAG_S:  # cannot keep up: slow motion, not a burst later
                            self._anchor = (now, self.sim.state.t_s)
                    else:
                        self.channel.wait(min(-lag, max(next_publish - now, 0.0), 0.01))
                else:
                    self.channel.wait(max(min(next_publish - now, 0.05), 0.0) if next_publish else 0.05)
                now = time.perf_counter()
                if now >= next_publish:
                    self._publish()
                    next_publish = now + self.frame_interval_s
            except Exception as e:  # noqa: BLE001 -- the thread must survive anything a step raises
                self._fail(f"{type(e).__name__}: {e}")
                traceback.print_exc()

    def _fail(self, message: str) -> None:
        self.message = f"Paused: {message}. Reset, or change a setting, to go on."
        self.applied["playing"] = False
        self.channel.sync({"playing": False})
        try:
            self._publish()
        except Exception:  # noqa: BLE001
            pass

    def _step_once(self) -> None:
        with np.errstate(all="ignore"):
            self.sim.step()
        if self.step_hook is not None:
            self.step_hook(self.sim)
        if not self.sim.finite:
            self._fail(f"the state became non-finite at t = {self.sim.state.t_s:.4f} s "
                       f"({self.applied['integrator']}, resolution {self.applied['resolution']})")

    def _apply(self, events) -> None:
        """Apply a batch of events; at most one rebuild for the whole batch."""
        rebuild = None  # None, "carry", "restart", "scene"
        order = {None: 0, "carry": 1, "restart": 2, "scene": 3}

        def need(kind):
            nonlocal rebuild
            if order[kind] > order[rebuild]:
                rebuild = kind

        previous = dict(self.applied)
        previous_points = [list(p) for p in self.points]
        steps = 0
        for e in events:
            if e.kind == "set":
                self.applied[e.name] = e.value
                how = self.channel.settings[e.name].applies
                if e.name == "scene":
                    need("scene")
                elif e.name == "pinch_mode":
                    self.points = self._points_for_mode(e.value)
                    need("restart")
                elif how == "rebuild":
                    need("carry")
                elif how == "restart":
                    need("restart")
                elif e.name == "pull_height_cm":
                    self.sim.control.pull_height_m = float(e.value) / 100.0
                elif e.name == "playing" and e.value:
                    self._anchor = (time.perf_counter(), self.sim.state.t_s)
                    if not self.sim.finite:
                        need("restart")
            elif e.name == "release":
                if self.waiting:
                    self.waiting = False
                    self._anchor = (time.perf_counter(), self.sim.state.t_s)
            elif e.name == "reset":
                need("restart")
            elif e.name == "step":
                steps += 1
            elif e.name == "place_pinch":
                self._place_pinch(e.value)
                need("restart")
            elif e.name == "move_pinch":
                index, uv = e.value
                if 0 <= index < len(self.points):
                    self.points[index] = [min(max(float(uv[0]), 0.0), 1.0), min(max(float(uv[1]), 0.0), 1.0)]
                    need("restart")
            elif e.name == "call":
                e.value(self)  # a function to run in this thread, between steps (the Record button)
        if rebuild is not None:
            self._rebuild(rebuild, previous, previous_points)
        for _ in range(steps):
            if not self.sim.finite:
                break
            t_end = self.sim.state.t_s + FRAME_S - 1e-12
            while self.sim.finite and self.sim.state.t_s < t_end:
                self._step_once()

    def _points_for_mode(self, mode: str) -> list[list[float]]:
        if mode == "none":
            return []
        if mode == "one point":
            return [self.points[0]] if self.points else [[0.5, 0.5]]
        return [list(p) for p in self.points] if len(self.points) == 2 else [list(p) for p in TWO_POINTS]

    def _place_pinch(self, uv) -> None:
        uv = [min(max(float(uv[0]), 0.0), 1.0), min(max(float(uv[1]), 0.0), 1.0)]
        mode = self.applied["pinch_mode"]
        if mode == "two points":
            self.points = (self.points + [uv])[-2:]
            if len(self.points) < 2:
                self.points = [list(TWO_POINTS[0]) if uv[0] > 0.5 else list(TWO_POINTS[1]), uv]
        else:
            self.points = [uv]
            if mode == "none":
                self.applied["pinch_mode"] = "one point"
                self.channel.sync({"pinch_mode": "one point"})

    def _rebuild(self, kind: str, previous: dict, previous_points: list) -> None:
        old = self.sim
        try:
            if kind == "scene":
                raw = load_scene(self.applied["scene"], [])
                scene = load_scene(self.applied["scene"], self._overrides(scene_change=True))
                self._file_kind = raw["object"]["kind"]
                values = _values_from_scene(scene)
                self.applied.update(values)
                self.points = [list(p) for p in scene["pull"]["points"]]
                self.channel.sync(values)
                sim = self._build(self._overrides())
            else:
                sim = self._build(self._overrides())
        except (SceneError, ValueError) as e:
            # A combination the scene refuses (a pinch overlapping another, ...): undo it.
            self.applied = previous
            self.points = previous_points
            self.channel.sync({k: v for k, v in previous.items()})
            self.message = f"Not applied: {e}"
            return
        self.message = ""
        if kind == "carry" and old.finite:
            if self._compatible(old, sim):
                sim.state.assign(old.state)
                sim.wall_s = old.wall_s
            else:
                self.message = "Restarted from the start shape: the change alters the cloth's effects"
        self.sim = sim
        self._after_build()

    def _publish(self) -> None:
        sim = self.sim
        if not sim.finite:
            # Keep showing the last finite frame, with the message: nothing non-finite leaves.
            with self._lock:
                if self._frame is not None:
                    self._serial += 1
                    self._frame = replace(self._frame, serial=self._serial, message=self.message,
                                          playing=bool(self.applied["playing"]), steps_per_s=0.0,
                                          realtime_factor=0.0)
            return
        m, s = sim.model, sim.state
        x = s.x.copy()
        pressure_pa = pressure_on_cloth_pa(m, s)
        dist_m, cloth_h_m = self._profile.cloth(x)
        surface_h_m = self._profile.surface_at(dist_m)
        profile_cm = (dist_m * 100.0, cloth_h_m * 100.0, None if surface_h_m is None else surface_h_m * 100.0)
        if m.collider.kind != "none" and self.applied["colouring"] == "gap height":  # only when shown
            gap_mm = np.asarray(m.collider.query(x)[0], float) * 1000.0
        else:
            gap_mm = np.zeros(len(x))
        summary = sim.summary()
        now = time.perf_counter()
        with self._lock:
            self._rate.append((now, s.t_s, s.steps))
            while len(self._rate) > 2 and now - self._rate[0][0] > 1.0:
                self._rate.popleft()
            w0, t0, n0 = self._rate[0]
            dt_wall = now - w0
            playing = bool(self.applied["playing"]) and not self.waiting
            sps = (s.steps - n0) / dt_wall if dt_wall > 0.2 and playing else 0.0
            rtf = (s.t_s - t0) / dt_wall if dt_wall > 0.2 and playing else 0.0
            if not self._history or s.t_s > self._history[-1][0]:
                self._history.append((s.t_s, summary["gap_volume_cm3"],
                                      (summary["pocket_pressure_pa"] - m.atmospheric_pressure_pa) / 1000.0))
            self._serial += 1
            self._frame = Frame(
                serial=self._serial, model_serial=self._model_serial, vertices=x,
                faces=np.asarray(m.triangles), uv=np.asarray(m.uv), pressure_pa=np.nan_to_num(pressure_pa),
                gap_mm=np.nan_to_num(np.maximum(gap_mm, 0.0)), touching=s.touching.copy(),
                pinch_positions=np.array([x[p.indices].mean(axis=0) for p in m.pinches]).reshape(-1, 3),
                summary=summary, steps_per_s=sps, realtime_factor=rtf, playing=playing,
                message=self.message, up=np.asarray(m.up, float), eu=np.asarray(self._eu, float),
                ev=np.asarray(self._ev, float), size_m=m.size_m, object_mesh=self._object_mesh, n=m.n,
                scene_scale=self._scene_scale, gap_max_mm=self._gap_max_mm, profile_cm=profile_cm, waiting=self.waiting,
                atmospheric_pa=float(m.atmospheric_pressure_pa),
            )


__all__ = ["SimulationRunner", "Frame", "ControlError", "settings", "RESOLUTIONS", "DEFAULT_RESOLUTION",
           "MEASURED_COST_S_PER_S", "REALTIME_BUDGET", "realtime_resolution",
           "PINCH_MODES", "OBJECTS", "FRAME_S"]
