"""The viser front: GUI handles wired to the control channel, and a streamer that draws the latest frame.

Threads: viser's own (its event loop and a pool for callbacks), the
simulation thread (:class:`~wetcloth_app.runner.SimulationRunner`) and one
streamer here that sends at most ``frame_hz`` frames a second. Callbacks only
validate and queue; the streamer only reads immutable frames. GUI handles are
the server's, so every connected tab shows the same values.
"""

from __future__ import annotations

import contextlib
import io
import math
import sys
import threading
import time
import traceback
import warnings

import numpy as np

from wetcloth.colour import legend_line
from wetcloth.render import OBJECT_RGB
from wetcloth.render import colorbar_image as pressure_colorbar

from .colour import MODES, PRESSURE_SCALES, colorbar_image, pressure_scale, vertex_colors
from .control import ControlError
from .glb import incidence, mesh_glb
from .picking import ray_hit_uv
from .runner import (MEASURED_COST_S_PER_S, REALTIME_BUDGET, RESOLUTIONS, START_DELAY_S, SimulationRunner,
                     realtime_resolution)

PLOT_HZ = 4.0  # the uPlot charts are redrawn this often
PLOT_POINTS = 600  # at most this many samples sent per redraw
PINCH_RGB = (0.85, 0.1, 0.1)
SLOW_BELOW = 0.9  # the panel says the real-time factor below this share of real time ...
SLOW_UNTIL = 0.95  # ... and until it is back above this one
FOLLOW_S = 0.5  # the camera that follows the cloth looks again this often
DEFAULT_VIEW = np.array([0.20, -0.27, 0.19])  # from the cloth's centre towards the camera, at the start


def _import_viser():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import viser
    return viser


class App:
    """A viser server around one running simulation.

    ``App(scene, overrides)`` raises :class:`wetcloth.SceneError` for a bad scene
    or override before anything listens. ``host`` defaults to loopback. With
    ``wait_for_browser`` (the default) the run waits at t = 0 until the first
    browser has connected and had START_DELAY_S to draw the cloth, so the pull is
    seen from its start.
    """

    def __init__(self, scene: str | None = None, overrides=None, *, host: str = "127.0.0.1", port: int = 8080,
                 frame_hz: float = 30.0, realtime: bool = True, playing: bool = True, record_button: bool = True,
                 wait_for_browser: bool = True):
        self.runner = SimulationRunner(scene, overrides, realtime=realtime, playing=playing, waiting=wait_for_browser)
        self.channel = self.runner.channel
        viser = _import_viser()
        self._viser = viser
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner; serve() prints the URL
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        # No share button: viser's share link tunnels the app to the internet.
        self.server.gui.configure_theme(show_share_button=False, control_width="medium")
        self.host = host
        self.frame_hz = frame_hz
        self.frames_sent = 0  # mesh frames streamed (the measured frame rate counts these)
        self._stop = threading.Event()
        self._handles: dict[str, tuple] = {}
        self._synced: dict[str, object] = {}  # the channel's value each handle last showed
        self._quiet = threading.local()
        self._drag: dict[int, tuple] = {}
        self._model_serial = -1
        self._incidence = None
        self._bar_key = None  # what the colour bar image shows now
        self._slow = False
        self._last_follow = 0.0
        self._followed = None  # (centre, radius) the following camera last framed
        self._views: dict[int, tuple] = {}  # per client: the view direction we last set, and when
        self._last_profile = 0.0
        self._last_serial = -1
        self._last_version = -1
        self._last_plot = 0.0
        self._record = None
        if record_button:
            try:
                from .record import add_record_button  # needs wetcloth.record (issue 9)

                self._record = add_record_button
            except ImportError:
                pass
        self._pinch_nodes: list = []
        self._setup_gui()
        self._setup_scene()
        self.server.on_client_connect(self._client_connected)
        self.runner.start()
        self._streamer = threading.Thread(target=self._stream, name="wetcloth-streamer", daemon=True)
        self._streamer.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.host if self.host not in ("0.0.0.0", "::", "") else "127.0.0.1"
        return f"http://{host}:{self.port}"

    def stop(self) -> None:
        self._stop.set()
        timer = getattr(self, "_release_timer", None)
        if timer is not None:
            timer.cancel()
        self.runner.stop()
        self._streamer.join(5.0)
        self.server.stop()

    # --- 3D scene ---

    def _setup_scene(self) -> None:
        s = self.server
        s.scene.set_up_direction("+z")
        # No shadow maps: in software WebGL (headless Chromium, machines without a GPU) they cost
        # most of each frame (measured: a table receiving shadows held the browser at 1 frame/s).
        s.scene.configure_default_lights(enabled=True, cast_shadow=False)
        s.scene.configure_environment_map(hdri=None)  # image-based lighting: also most of a software frame
        # A soft fill from all round, so a fold turned from the lights is grey, not black.
        s.scene.add_light_hemisphere("/fill", sky_color=(255, 255, 255), ground_color=(120, 120, 120), intensity=0.6)
        frame = self.runner.latest()
        centre, radius = cloth_view(frame)
        position, look_at = camera_pose(centre, radius, DEFAULT_VIEW, math.radians(75.0), 1.4)
        s.initial_camera.position = tuple(position)
        s.initial_camera.look_at = tuple(look_at)
        # Each new GLB is a new material; when the browser disposes of the last one using a
        # shader program it frees the program, and the next frame compiles it again (hundreds of
        # ms in software WebGL: measured 1 frame/s at 25 GLB updates/s). A degenerate triangle
        # with the same material, never replaced, keeps the program alive (12 frames/s).
        self._shader_keeper = s.scene.add_glb(
            "/cloth_shader_keeper", mesh_glb(np.tile(frame.vertices[:1], (3, 1)), np.array([[0, 1, 2]]),
                                             np.full((3, 3), 0.5)), cast_shadow=False, receive_shadow=False)
        self.cloth = s.scene.add_glb("/cloth", self._cloth_glb(frame), cast_shadow=False, receive_shadow=False)

        @self.cloth.on_click
        def _(event) -> None:
            if not self.channel.get("click_places_pinch"):
                return
            f = self.runner.latest()
            uv = ray_hit_uv(f.vertices, f.faces, f.uv, event.ray_origin, event.ray_direction)
            if uv is not None:
                self.channel.command("place_pinch", uv)

        self.object_node = None

    def _cloth_glb(self, f) -> bytes:
        if self._incidence is None or self._incidence.shape != (len(f.vertices), len(f.faces)):
            self._incidence = incidence(f.faces, len(f.vertices))
        mode = self.channel.get("colouring")
        scale = pressure_scale(self.channel.get("pressure_scale"), f.scene_scale)  # fixed for the run
        rgb = vertex_colors(mode, pressure_pa=f.pressure_pa, scale=scale, gap_mm=f.gap_mm, gap_max_mm=f.gap_max_mm,
                            touching=f.touching, n=len(f.vertices))
        self._legend_for(mode, scale, f.gap_max_mm)
        return mesh_glb(f.vertices, f.faces, rgb, vertex_faces=self._incidence)

    def _redraw_model(self, f) -> None:
        """A new model: the object, the pinch markers and their drag handles."""
        s = self.server
        if self.object_node is not None:
            self.object_node.remove()
            self.object_node = None
        if f.object_mesh is not None:
            v, t = f.object_mesh
            self.object_node = s.scene.add_mesh_simple("/object", np.asarray(v, np.float32), np.asarray(t, np.uint32),
                                                       color=OBJECT_RGB, side="double", flat_shading=False,
                                                       cast_shadow=False, receive_shadow=False)
        for node in self._pinch_nodes:
            node.remove()
        self._pinch_nodes = []
        self._drag.clear()
        for i, p in enumerate(f.pinch_positions):
            marker = s.scene.add_icosphere(f"/pinch_{i}", radius=0.006, color=PINCH_RGB, position=tuple(p),
                                           cast_shadow=False, receive_shadow=False)
            handle = s.scene.add_transform_controls(f"/pinch_handle_{i}", scale=0.07, disable_rotations=True,
                                                    position=tuple(p), depth_test=False)
            self._wire_handle(i, handle)
            self._pinch_nodes += [marker, handle]

    def _wire_handle(self, i: int, handle) -> None:
        """Drag up and down: the pull height, live. Drag across: the pinch moves there (a restart)."""

        @handle.on_update
        async def _(event) -> None:  # async: viser then keeps the start/update/end order (no awaits here)
            phase = getattr(event, "phase", "update")
            if phase == "start":
                self._drag[i] = (np.array(handle.position, float), self.channel.get("pull_height_cm"),
                                 self.runner.latest())
                return
            start = self._drag.get(i)
            if start is None:
                return
            p0, h0, f = start
            d = np.array(handle.position, float) - p0
            if phase != "end":
                try:
                    self.channel.set("pull_height_cm", h0 + float(d @ f.up) * 100.0)
                except ControlError:
                    pass
                return
            self._drag.pop(i, None)
            d -= (d @ f.up) * f.up
            spacing = f.size_m / max(f.n - 1, 1)
            pts = self.runner.points
            if np.linalg.norm(d) > 0.5 * spacing and i < len(pts):
                # The pinch grabs the cloth where the handle was dropped: its cloth
                # coordinates shifted by the drag across the object.
                u = pts[i][0] + float(d @ f.eu) / f.size_m
                v = pts[i][1] + float(d @ f.ev) / f.size_m
                self.channel.command("move_pinch", (i, (u, v)))

    # --- GUI ---

    def _setup_gui(self) -> None:
        g = self.server.gui
        v = self.channel.values()
        g.add_markdown("**wetcloth**: pull a wet cloth off the table. Drag the red pinch's arrows, "
                       "or move *Pull height*; click the cloth to move the pinch there.")
        self.status = g.add_markdown("")
        self.run_buttons = g.add_button_group("Run", ("Play", "Pause", "Step", "Reset"),
                                              hint="Step: 1/60 s, paused. Reset: back to the start shape (t = 0)")

        @self.run_buttons.on_click
        def _(event) -> None:
            self.run_command(event.target.value)

        with g.add_folder("Readouts"):
            self.readouts = {
                "t": g.add_number("Simulated time (s)", 0.0, step=0.001, disabled=True),
                "rtf": g.add_number("Real-time factor", 0.0, step=0.01, disabled=True, visible=False),
                "sps": g.add_number("Steps per second", 0, step=1, disabled=True, visible=False),
                "gap": g.add_number("Gap volume (cm³)", 0.0, step=0.01, disabled=True),
                "p": g.add_number("Pocket pressure P − P_o (kPa)", 0.0, step=0.01, disabled=True),
                "f": g.add_number("Pull force (N)", 0.0, step=0.001, disabled=True),
                "h": g.add_number("Pinch height (cm)", 0.0, step=0.01, disabled=True),
            }
            self.plot = g.add_uplot(
                data=(np.zeros(2), np.zeros(2), np.zeros(2)),
                series=(
                    {"label": "t (s)"},
                    {"label": "Gap volume (cm³)", "stroke": "#1f77b4", "width": 2, "scale": "cm3"},
                    {"label": "Pocket P − P_o (kPa)", "stroke": "#d62728", "width": 2, "scale": "kPa"},
                ),
                scales={"x": {"time": False, "auto": True}, "cm3": {"auto": True}, "kPa": {"auto": True}},
                axes=({"label": "simulated time (s)"}, {"scale": "cm3", "label": "cm³"},
                      {"scale": "kPa", "side": 1, "label": "kPa"}),
                title="Gap volume and pocket pressure", aspect=1.7,
            )
        with g.add_folder("Colouring"):
            self._bind("colouring", g.add_dropdown("Colouring", MODES, initial_value=v["colouring"]))
            self._bind("pressure_scale", g.add_dropdown("Pressure scale", PRESSURE_SCALES,
                                                        initial_value=v["pressure_scale"],
                                                        hint="Fixed for the run: the scene's, or one of these"))
            self.colorbar = g.add_image(colorbar_image(), label=None)
            self.legend = g.add_markdown("")
        with g.add_folder("Profile through the pinch"):
            f = self.runner.latest()
            dist, cloth, surface = f.profile_cm
            self.profile = g.add_uplot(
                data=(dist, cloth, surface if surface is not None else np.zeros_like(dist)),
                series=(
                    {"label": "distance (cm)"},
                    {"label": "cloth (cm)", "stroke": "#2166ac", "width": 2, "scale": "cm"},
                    {"label": "object (cm)", "stroke": "#9c7a4a", "width": 2, "dash": [6, 4], "scale": "cm"},
                ),
                scales={"x": {"time": False, "auto": True}, "cm": {"auto": True}},
                axes=({"label": "distance from the pinch (cm)"}, {"scale": "cm", "label": "height (cm)"}),
                title="Side view through the pinch", aspect=1.7,
            )
        with g.add_folder("Camera"):
            frame_button = g.add_button("Frame the cloth", hint="Point the camera at the whole cloth and its pinches")
            frame_button.on_click(lambda event: self.frame_the_cloth([event.client] if event.client else None))
            self._bind("follow_camera", g.add_checkbox("Camera follows the cloth", v["follow_camera"],
                                                       hint="Re-frame when the cloth moves out of the view"))
        with g.add_folder("Pull"):
            self._bind("pull_height_cm", g.add_slider("Pull height (cm)", min=0.0, max=30.0, step=0.5,
                                                      initial_value=v["pull_height_cm"]))
            self._bind("pinch_mode", g.add_dropdown("Pinch mode", self.channel.settings["pinch_mode"].choices,
                                                    initial_value=v["pinch_mode"]))
            self._bind("click_places_pinch", g.add_checkbox("Click on the cloth places a pinch",
                                                            v["click_places_pinch"]))
        with g.add_folder("Cloth and air"):
            self._bind("wetness", g.add_slider("Wetness", min=0.0, max=1.0, step=0.05, initial_value=v["wetness"]))
            self._bind("air_volume_cm3", g.add_slider("Air volume (cm³)", min=0.0, max=2000.0, step=10.0,
                                                      initial_value=v["air_volume_cm3"],
                                                      hint="Air trapped at the start: changing it restarts the scene"))
        with g.add_folder("Scene"):
            self._bind("scene", g.add_dropdown("Scene", self.channel.settings["scene"].choices,
                                               initial_value=v["scene"]))
            self._bind("object", g.add_dropdown("Object", self.channel.settings["object"].choices,
                                                initial_value=v["object"]))
        with g.add_folder("Solver"):
            self._bind("integrator", g.add_dropdown("Integrator", self.channel.settings["integrator"].choices,
                                                    initial_value=v["integrator"]))
            options = tuple(str(r) for r in sorted(set(RESOLUTIONS) | {int(v["resolution"])}))
            self._bind("resolution", g.add_dropdown("Resolution", options, initial_value=str(v["resolution"]),
                                                    hint="Points per side; a change restarts the scene"),
                       to_value=int, to_gui=str)
            self.cost_note = g.add_markdown("")
        self.record_controls = self._record(self, g) if self._record is not None else None

    def run_command(self, name: str) -> None:
        """What the Run buttons do: Play, Pause, Step (1/60 s, then paused) or Reset (back to t = 0)."""
        if name == "Play":
            self.channel.set("playing", True)
        elif name == "Pause":
            self.channel.set("playing", False)
        elif name == "Step":
            self.channel.set("playing", False)
            self.channel.command("step")
        elif name == "Reset":
            self.channel.command("reset")
        else:
            self._note = f"Run = {name!r} is not allowed: expected Play, Pause, Step or Reset"

    def _bind(self, name: str, handle, to_value=lambda x: x, to_gui=lambda x: x) -> None:
        """Wire a GUI input to a control: validate, queue, and write back a clamped or refused value."""
        self._handles[name] = (handle, to_gui)
        self._synced[name] = self.channel.get(name)

        @handle.on_update
        def _(event) -> None:
            if getattr(self._quiet, "active", False):
                return  # our own write (below, or _sync_controls): not a user's change
            try:
                value = self.channel.set(name, to_value(handle.value))
            except (ControlError, ValueError, TypeError) as e:
                self._note = str(e)
                value = self.channel.get(name)
            if to_gui(value) != handle.value:
                self._set_quietly(handle, to_gui(value))

    def _set_quietly(self, handle, value) -> None:
        """Set a GUI value from the server without it counting as a user's change.

        viser runs the handle's callbacks synchronously in this thread, so a
        thread-local flag tells them apart.
        """
        self._quiet.active = True
        try:
            handle.value = value
        finally:
            self._quiet.active = False

    _note = ""
    _legend_text = None

    def _legend_for(self, mode: str, scale, gap_max_mm: float) -> None:
        if mode == MODES[0]:
            text = legend_line(scale)
            bar = ("pressure", scale)
        elif mode == "gap height":
            text = (f"Gap between cloth and object: **0 mm** (dark) to **{gap_max_mm:g} mm** (yellow), fixed from "
                    "the pull height when the scene was built.")
            bar = ("gap",)
        elif mode == "contact / lifted":
            text, bar = "Blue: touching the object. Orange: lifted.", None
        else:
            text, bar = "No colouring.", None
        if bar != self._bar_key:
            self._bar_key = bar
            if bar is not None:
                self.colorbar.image = pressure_colorbar(scale, 320, 64) if bar[0] == "pressure" else colorbar_image()
            self.colorbar.visible = bar is not None
        if text != self._legend_text:
            self._legend_text = text
            self.legend.content = text

    # --- camera ---

    def frame_the_cloth(self, clients=None) -> None:
        """Point each client's camera (default: all) at the cloth, from where it looks now, at a distance that
        holds the whole cloth and its pinches."""
        f = self.runner.latest()
        centre, radius = cloth_view(f)
        self._followed = (centre, radius)
        for client in (clients if clients is not None else list(self.server.get_clients().values())):
            cam = client.camera
            mine = self._views.get(client.client_id)
            try:
                fov, aspect = float(cam.fov), float(cam.aspect)
                # The direction the user looks from, unless the camera has not reported since we last moved it
                # (its position and look-at may then be half updated).
                if mine is not None and float(cam.update_timestamp) <= mine[1] + 0.3:
                    view = mine[0]
                else:
                    view = np.asarray(cam.position, float) - np.asarray(cam.look_at, float)
            except Exception:  # noqa: BLE001 -- a client whose camera has not reported yet
                view, fov, aspect = DEFAULT_VIEW, math.radians(75.0), 1.4
            position, look_at = camera_pose(centre, radius, view, fov, aspect)
            with client.atomic():
                cam.position = tuple(position)
                cam.look_at = tuple(look_at)  # after the position: setting it moves look_at too
            self._views[client.client_id] = (position - look_at, time.time())

    def _follow(self, f) -> None:
        """The following camera: re-frame when the cloth has moved or grown well out of the last framing."""
        now = time.perf_counter()
        if now - self._last_follow < FOLLOW_S or not self.channel.get("follow_camera"):
            return
        self._last_follow = now
        centre, radius = cloth_view(f)
        if self._followed is not None:
            c0, r0 = self._followed
            if np.linalg.norm(centre - c0) < 0.2 * r0 and 0.8 * r0 < radius < 1.25 * r0:
                return
        self.frame_the_cloth()

    def _client_connected(self, client) -> None:
        if self.runner.waiting and not getattr(self, "_release_timer", None):
            # The first browser: give it a moment to draw the start shape, then start the run.
            self._release_timer = threading.Timer(START_DELAY_S, self.runner.release)
            self._release_timer.daemon = True
            self._release_timer.start()

    # --- streaming ---

    def _stream(self) -> None:
        period = 1.0 / self.frame_hz
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                self._push()
            except Exception:  # noqa: BLE001 -- a bad frame must not end the stream
                traceback.print_exc(file=sys.stderr)
            self._stop.wait(max(period - (time.perf_counter() - t0), 0.001))

    def _push(self) -> None:
        f = self.runner.latest()
        version = self.channel.version
        if version != self._last_version:
            self._last_version = version
            self._sync_controls()
        if f is None or (f.serial == self._last_serial and not self._dirty()):
            return
        if not self.server.get_clients() and f.model_serial == self._model_serial:
            return  # nobody watching: no frames (a tab that connects gets the next one)
        new_frame = f.serial != self._last_serial
        self._last_serial = f.serial
        model_changed = f.model_serial != self._model_serial
        glb = self._cloth_glb(f)
        with self.server.atomic():
            if model_changed:
                self._redraw_model(f)
                self._model_serial = f.model_serial
            self.cloth.glb_data = glb
            for i, p in enumerate(f.pinch_positions):
                if 2 * i + 1 < len(self._pinch_nodes):
                    marker, handle = self._pinch_nodes[2 * i], self._pinch_nodes[2 * i + 1]
                    marker.position = tuple(p)
                    if i not in self._drag:
                        handle.position = tuple(p)
            self._show_readouts(f)
        if new_frame:
            self.frames_sent += 1
        if new_frame:
            self._follow(f)
        now = time.perf_counter()
        if now - self._last_plot > 1.0 / PLOT_HZ:
            self._last_plot = now
            t, gap, p = self.runner.history()
            if len(t) >= 2:
                k = max(1, len(t) // PLOT_POINTS)
                self.plot.data = (t[::k], gap[::k], p[::k])
            dist, cloth, surface = f.profile_cm
            self.profile.data = (dist, cloth, surface if surface is not None else np.zeros_like(dist))

    _colouring_seen = None

    def _dirty(self) -> bool:
        mode = (self.channel.get("colouring"), self.channel.get("pressure_scale"))
        if mode != self._colouring_seen:
            self._colouring_seen = mode
            return True
        return False

    def _show_readouts(self, f) -> None:
        s = f.summary
        r = self.readouts

        def put(key, value, digits):
            value = round(float(value), digits) if value is not None and np.isfinite(value) else 0.0
            if r[key].value != value:
                r[key].value = value

        put("t", s["t_s"], 3)
        put("gap", s["gap_volume_cm3"], 2)
        put("p", (s["pocket_pressure_pa"] - f.atmospheric_pa) / 1000.0, 2)
        put("f", s["pull_force_n"], 3)
        put("h", s["pull_height_m"] * 100.0, 2)
        # The real-time factor only when it matters: the run plays in slow motion.
        if f.playing and f.realtime_factor > 0:
            self._slow = f.realtime_factor < (SLOW_UNTIL if self._slow else SLOW_BELOW)
        elif not f.playing:
            self._slow = False
        for key in ("rtf", "sps"):
            if r[key].visible != self._slow:
                r[key].visible = self._slow
        if self._slow:
            put("rtf", f.realtime_factor, 2)
            put("sps", round(f.steps_per_s), 0)
        if f.message or self._note:
            text = f.message or self._note
        elif f.waiting:
            text = "Starting: the pull begins once this page has drawn the cloth."
        elif not f.playing:
            text = "Paused: press Play."
        elif self._slow:
            integrator = self.channel.get("integrator")
            fits = realtime_resolution(MEASURED_COST_S_PER_S.get(integrator))
            resolution = int(self.channel.get("resolution"))
            why = (f"resolution {fits} is the finest that plays in real time with {integrator} on two cores"
                   if resolution > fits else "this machine is busier or slower than the one the cost table was "
                   "measured on")
            text = f"Slow motion: {f.realtime_factor:.2f} × real time ({why})."
        else:
            text = "Playing in real time."
        if self.status.content != text:
            self.status.content = text

    def _cost_text(self, integrator: str) -> str:
        costs = MEASURED_COST_S_PER_S.get(integrator)
        if not costs:
            return f"No measured cost for {integrator}: the panel says when it plays in slow motion."
        cells = ", ".join(f"{r}: {c:.2g}" for r, c in sorted(costs.items()))
        return (f"Real time up to resolution **{realtime_resolution(costs)}** with {integrator} on two cores with "
                f"the browser (a cost up to {REALTIME_BUDGET:g}). Wall seconds per simulated second, measured "
                f"headless: {cells}.")

    def _sync_controls(self) -> None:
        """Show values the simulation decided (a new scene's, a refused change undone) in every tab."""
        values = self.channel.values()
        text = self._cost_text(values["integrator"])
        if self.cost_note.content != text:
            self.cost_note.content = text
        for name, (handle, to_gui) in self._handles.items():
            # Only controls whose value changed since last shown: a handle a user has just moved
            # (its callback not yet run) keeps the user's value rather than the channel's old one.
            if values[name] == self._synced.get(name):
                continue
            self._synced[name] = values[name]
            want = to_gui(values[name])
            if handle.value != want:
                self._set_quietly(handle, want)


def cloth_view(f) -> tuple[np.ndarray, float]:
    """Centre and radius (m) of a sphere holding the frame's cloth and pinches (at least 5 cm)."""
    pts = np.concatenate([f.vertices, f.pinch_positions.reshape(-1, 3)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return 0.5 * (lo + hi), max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)


def camera_pose(centre, radius: float, view, fov_rad: float, aspect: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and look-at that show a sphere of ``radius`` about ``centre``, looking along -``view``,
    with a vertical field of view ``fov_rad`` and a view ``aspect`` (width / height) wide."""
    view = np.asarray(view, float)
    if not (np.isfinite(view).all() and np.linalg.norm(view) > 1e-9):
        view = DEFAULT_VIEW
    view = view / np.linalg.norm(view)
    fov = fov_rad if math.isfinite(fov_rad) and 0.1 < fov_rad < 3.0 else math.radians(75.0)
    aspect = aspect if math.isfinite(aspect) and 0.1 < aspect < 10.0 else 1.0
    half = min(0.5 * fov, math.atan(math.tan(0.5 * fov) * aspect))  # the narrower of the two
    distance = 1.1 * radius / math.sin(half)
    return np.asarray(centre, float) + distance * view, np.asarray(centre, float)


def host_warning(host: str) -> str | None:
    """The warning printed when the app listens beyond loopback (None on loopback)."""
    if host in ("127.0.0.1", "localhost", "::1"):
        return None
    return (f"wetcloth app: warning: listening on {host}: the app is reachable from the network, by anyone who "
            "can reach this machine (use the default --host 127.0.0.1 to keep it local)")


def serve(scene: str | None = None, overrides=None, *, host: str = "127.0.0.1", port: int = 8080) -> int:
    """Start the app, print its URL, and serve until Ctrl-C. Returns the exit status."""
    from wetcloth.cli import UserError

    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise UserError(f"--port {port!r} is not allowed: expected an integer in [0, 65535]")
    warning = host_warning(host)
    if warning:
        print(warning, file=sys.stderr)
    try:
        app = App(scene, overrides, host=host, port=port)
    except OSError as e:
        raise UserError(f"--host {host} --port {port}: cannot listen there ({e.strerror or e})") from None
    print(f"wetcloth app: serving at {app.url}  (the run starts when a browser opens it; Ctrl-C stops)",
          flush=True)
    try:
        while app.runner.alive:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("wetcloth app: stopping", file=sys.stderr)
    finally:
        app.stop()
    return 0
