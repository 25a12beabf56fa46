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
import sys
import threading
import time
import traceback
import warnings

import numpy as np

from .colour import MODES, colorbar_image, nice_ceiling, vertex_colors
from .control import ControlError
from .glb import incidence, mesh_glb
from .picking import ray_hit_uv
from .runner import MEASURED_COST_S_PER_S, RESOLUTIONS, SimulationRunner

PLOT_HZ = 4.0  # the uPlot chart is redrawn this often
PLOT_POINTS = 600  # at most this many samples sent per redraw
OBJECT_RGB = (0.72, 0.74, 0.76)
PINCH_RGB = (0.85, 0.1, 0.1)


def _import_viser():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import viser
    return viser


class App:
    """A viser server around one running simulation.

    ``App(scene, overrides)`` raises :class:`wetcloth.SceneError` for a bad scene
    or override before anything listens. ``host`` defaults to loopback.
    """

    def __init__(self, scene: str | None = None, overrides=None, *, host: str = "127.0.0.1", port: int = 8080,
                 frame_hz: float = 30.0, realtime: bool = True, playing: bool = True, record_button: bool = True):
        self.runner = SimulationRunner(scene, overrides, realtime=realtime, playing=playing)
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
        self._scale = {}  # colour scale per mode, grows with what was seen since the last rebuild
        self._incidence = None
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
        s.initial_camera.position = (0.20, -0.27, 0.19)
        s.initial_camera.look_at = (0.0, 0.0, 0.02)
        frame = self.runner.latest()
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
        values = {"pressure difference": f.dp_kpa, "gap height": f.gap_mm}.get(mode)
        scale = (0.0, 1.0)
        if values is not None:
            # From 0 (or below, for a pocket above atmospheric pressure) to the largest value seen
            # since the last rebuild, rounded to a readable number: the legend does not flicker.
            lo0, hi0 = self._scale.get(mode, (0.0, 1.0 if mode == "pressure difference" else 5.0))  # kPa, mm
            lo = min(lo0, -nice_ceiling(-float(np.min(values))) if np.min(values) < 0 else 0.0)
            hi = max(hi0, nice_ceiling(float(np.max(values))) if np.max(values) > 0 else 0.0)
            scale = self._scale[mode] = (lo, hi)
        rgb = vertex_colors(mode, values, f.touching, scale, len(f.vertices))
        self._legend_for(mode, scale)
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
        uplot = self._viser.uplot
        v = self.channel.values()
        g.add_markdown("**wetcloth**: pull a wet cloth off the table. Drag the red pinch's arrows, "
                       "or move *Pull height*; click the cloth to move the pinch there.")
        self.status = g.add_markdown("")
        with g.add_folder("Readouts"):
            self.readouts = {
                "t": g.add_number("Simulated time (s)", 0.0, step=0.001, disabled=True),
                "sps": g.add_number("Steps per second", 0, step=1, disabled=True),
                "rtf": g.add_number("Real-time factor", 0.0, step=0.01, disabled=True),
                "gap": g.add_number("Gap volume (cm³)", 0.0, step=0.01, disabled=True),
                "p": g.add_number("Pocket pressure (kPa)", 101.33, step=0.01, disabled=True),
                "f": g.add_number("Pull force (N)", 0.0, step=0.001, disabled=True),
                "h": g.add_number("Pinch height (cm)", 0.0, step=0.01, disabled=True),
            }
            self.plot = g.add_uplot(
                data=(np.zeros(2), np.zeros(2), np.full(2, 101.325)),
                series=(
                    {"label": "t (s)"},
                    {"label": "Gap volume (cm³)", "stroke": "#1f77b4", "width": 2, "scale": "cm3"},
                    {"label": "Pocket pressure (kPa)", "stroke": "#d62728", "width": 2, "scale": "kPa"},
                ),
                scales={"x": {"time": False, "auto": True}, "cm3": {"auto": True}, "kPa": {"auto": True}},
                axes=({"label": "simulated time (s)"}, {"scale": "cm3", "label": "cm³"},
                      {"scale": "kPa", "side": 1, "label": "kPa"}),
                title="Gap volume and pocket pressure", aspect=1.4,
            )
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
            play, pause = g.add_button("Play"), g.add_button("Pause")
            step, reset = g.add_button("Step"), g.add_button("Reset")
            play.on_click(lambda _: self.channel.set("playing", True))
            pause.on_click(lambda _: self.channel.set("playing", False))

            def do_step(_):
                self.channel.set("playing", False)
                self.channel.command("step")

            step.on_click(do_step)
            reset.on_click(lambda _: self.channel.command("reset"))
        with g.add_folder("Colouring"):
            self._bind("colouring", g.add_dropdown("Colouring", MODES, initial_value=v["colouring"]))
            self.colorbar = g.add_image(colorbar_image(), label=None)
            self.legend = g.add_markdown("")
        self.record_controls = self._record(self, g) if self._record is not None else None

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

    def _legend_for(self, mode: str, scale: tuple[float, float]) -> None:
        lo, hi = scale
        if mode == "pressure difference":
            text = (f"Pressure difference P_o − P_pocket across the cloth: **{lo:g} kPa** (dark) to "
                    f"**{hi:g} kPa** (yellow); zero off sealed pockets"
                    + (", below zero where a pocket is above atmospheric pressure." if lo < 0 else "."))
        elif mode == "gap height":
            text = f"Gap between cloth and object: **{lo:g} mm** (dark) to **{hi:g} mm** (yellow)."
        elif mode == "contact / lifted":
            text = "Blue: touching the object. Orange: lifted."
        else:
            text = "No colouring."
        if text != self._legend_text:
            self._legend_text = text
            self.legend.content = text
            self.colorbar.visible = mode in ("pressure difference", "gap height")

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
        if model_changed:
            self._scale = {}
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
        now = time.perf_counter()
        if now - self._last_plot > 1.0 / PLOT_HZ:
            self._last_plot = now
            t, gap, p = self.runner.history()
            if len(t) >= 2:
                k = max(1, len(t) // PLOT_POINTS)
                self.plot.data = (t[::k], gap[::k], p[::k])

    _colouring_seen = None

    def _dirty(self) -> bool:
        mode = self.channel.get("colouring")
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
        put("sps", round(f.steps_per_s), 0)
        put("rtf", f.realtime_factor, 2)
        put("gap", s["gap_volume_cm3"], 2)
        put("p", s["pocket_pressure_pa"] / 1000.0, 2)
        put("f", s["pull_force_n"], 3)
        put("h", s["pull_height_m"] * 100.0, 2)
        if f.message or self._note:
            text = f.message or self._note
        elif not f.playing:
            text = "Paused."
        elif f.realtime_factor and f.realtime_factor < 0.95:
            text = (f"Slow motion: {f.realtime_factor:.2f} × real time (the solver cannot keep up at this "
                    "resolution; pick a smaller one or a faster integrator).")
        else:
            text = "Running in real time."
        if self.status.content != text:
            self.status.content = text

    def _cost_text(self, integrator: str) -> str:
        costs = MEASURED_COST_S_PER_S.get(integrator)
        if not costs:
            return f"No measured cost for {integrator}: watch the real-time factor."
        cells = ", ".join(f"{r}: {c:.2g}" for r, c in sorted(costs.items()))
        return (f"Wall seconds per simulated second with {integrator} (measured on two cores; below 1 runs "
                f"in real time): {cells}")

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
    print(f"wetcloth app: serving at {app.url}  (Ctrl-C stops)", flush=True)
    try:
        while app.runner.alive:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("wetcloth app: stopping", file=sys.stderr)
    finally:
        app.stop()
    return 0
