"""``wetcloth bench peer``: the same cloth in Bullet (through ``pybullet``), timed A/B in the same run.

The Bullet cloth is built from the wetcloth scene's own model: the same grid
(written as an OBJ with the same vertex order and triangles), the same size,
points and total mass, the same friction, on a plane, and the same points
pinched and lifted at the same speed to the same height. Bullet's soft body
(``btSoftBody``, DIRECT mode) is position based: its links are constraints
of stiffness kLST in [0, 1] (used at 1, its stiffest), relaxed by a few
iterations per step, not springs in N/m, so "comparable stiffness" means its
stiffest cloth; the largest spring stretch each engine reaches shows how
stiff each really is. (Bullet's newer deformable world does take a spring
constant in N/m, but integrates the springs explicitly: at this cloth's
1000 N/m it blows up at 1/60 and at 1/240 s; see the README.)

Both engines run the same simulated time at each step size, split into
chunks that alternate between them (A/B interleaved), so a load change on
the machine hits both alike. Reported: each engine's wall seconds per
simulated second, their ratio (wetcloth / Bullet: below 1, wetcloth is
faster), and each one's largest spring stretch at the end.
"""

from __future__ import annotations

import math
import os
import tempfile
import time

import numpy as np

from ..scene import SceneError
from ..simulation import Simulation
from .common import BenchError, Output, default_integrator, integrators, is_default, positive_float, pyplot, save_figure

INSTALL_HINT = 'pybullet is not installed; install the optional extra: pip install -e ".[peers]" (or pip install pybullet)'


def _pybullet():
    import sys

    if sys.modules.get("pybullet") is not None:
        return sys.modules["pybullet"]
    # pybullet prints its build time on stdout from C when imported: keep it out of the tables and JSON lines
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            try:
                import pybullet
            except ImportError:
                raise BenchError(INSTALL_HINT) from None
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return pybullet


def write_obj(path: str, x: np.ndarray, triangles: np.ndarray) -> None:
    with open(path, "w") as f:
        f.write("".join(f"v {p[0]:.9g} {p[1]:.9g} {p[2]:.9g}\n" for p in x))
        f.write("".join(f"f {t[0] + 1} {t[1] + 1} {t[2] + 1}\n" for t in triangles))


def max_stretch(x: np.ndarray, springs: np.ndarray, rest_m: np.ndarray) -> float:
    d = x[springs[:, 1]] - x[springs[:, 0]]
    return float((np.linalg.norm(d, axis=1) / rest_m - 1.0).max())


class BulletCloth:
    """The wetcloth model's cloth as a Bullet soft body on a plane, its pinches anchored to a moving body."""

    def __init__(self, model, dt_s: float, workdir: str):
        p = self.p = _pybullet()
        self.model = model
        self.dt_s = dt_s
        self.client = p.connect(p.DIRECT)
        cid = self.client
        p.setGravity(*np.asarray(model.gravity_m_s2, float), physicsClientId=cid)
        p.setTimeStep(dt_s, physicsClientId=cid)
        ground = p.createCollisionShape(p.GEOM_BOX, halfExtents=[10, 10, 0.05], physicsClientId=cid)
        self.ground = p.createMultiBody(0, ground, basePosition=[0, 0, -0.05], useMaximalCoordinates=True,
                                        physicsClientId=cid)
        if np.abs(np.asarray(model.up) - [0, 0, 1]).max() > 1e-9 or model.collider.__class__.__name__ != "Plane":
            raise BenchError("bench peer needs a scene on a level plane (object.kind = 'plane', tilt_deg = 0)")
        x0 = np.asarray(model.x_start, float)
        obj = os.path.join(workdir, f"cloth_{model.n}.obj")
        write_obj(obj, x0, np.asarray(model.triangles))
        mass = float(np.asarray(model.mass_kg).sum())
        self.body = p.loadSoftBody(obj, basePosition=[0, 0, 0], mass=mass, useMassSpring=1, useBendingSprings=1,
                                   springElasticStiffness=float(model.scene["cloth"]["stretch_stiffness_n_m"]),
                                   springDampingStiffness=0.1, springBendingStiffness=0.01, useSelfCollision=0,
                                   frictionCoeff=float(model.friction_kinetic), useFaceContact=0,
                                   collisionMargin=0.002, physicsClientId=cid)
        nodes = self.positions()
        if nodes.shape != x0.shape:
            raise RuntimeError(f"Bullet made {len(nodes)} nodes of the {len(x0)}-point grid")
        # Bullet keeps the OBJ's vertex order (checked): node i is wetcloth point i.
        if np.abs(nodes - x0).max() > 1e-5:
            raise RuntimeError("Bullet reordered the grid's vertices")
        self.pinch_bodies = []
        sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=1e-3, physicsClientId=cid)
        for pinch in model.pinches:
            centre = x0[pinch.indices].mean(axis=0)
            body = p.createMultiBody(0, sphere, basePosition=centre.tolist(), useMaximalCoordinates=True,
                                     physicsClientId=cid)
            p.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=cid)
            for i in pinch.indices:
                p.createSoftBodyAnchor(self.body, int(i), body, -1, physicsClientId=cid)
            self.pinch_bodies.append((body, centre, pinch))
        self.t_s = 0.0
        self.height = np.array([p.start_height_m for p in model.pinches], float)

    def positions(self) -> np.ndarray:
        p = self.p
        _, verts = p.getMeshData(self.body, -1, flags=p.MESH_DATA_SIMULATION_MESH, physicsClientId=self.client)
        return np.asarray(verts, float)

    def advance(self, seconds: float, control) -> None:
        p, cid, dt = self.p, self.client, self.dt_s
        for _ in range(int(math.floor(seconds / dt + 1e-9))):
            # the same pinch kinematics as wetcloth: towards the target at the bounded speed, after the delay
            if self.t_s + dt > self.model.pull_delay_s:
                move = control.pull_speed_m_s * dt
                gap = control.pull_height_m - self.height
                step = np.clip(gap, -move, move)
                self.height = self.height + step
            else:
                step = np.zeros_like(self.height)
            for k, (body, centre, pinch) in enumerate(self.pinch_bodies):
                lift = self.height[k] - pinch.start_height_m
                pos = centre + lift * np.asarray(pinch.direction)
                p.resetBasePositionAndOrientation(body, pos.tolist(), [0, 0, 0, 1], physicsClientId=cid)
                p.resetBaseVelocity(body, (np.asarray(pinch.direction) * step[k] / dt).tolist(), [0, 0, 0],
                                    physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
            self.t_s += dt

    def close(self) -> None:
        self.p.disconnect(physicsClientId=self.client)


def compare(scene: str, resolution: int, dt_s: float, seconds: float, rounds: int, integrator: str, workdir: str) -> dict:
    over = {"cloth.resolution": resolution, "solver.integrator": integrator, "solver.dt_s": dt_s}
    sim = Simulation.from_scene(scene, over)
    bullet = BulletCloth(sim.model, dt_s, workdir)
    chunk = seconds / rounds
    wall = {"wetcloth": 0.0, "bullet": 0.0}
    try:
        with np.errstate(all="ignore"):
            for k in range(rounds):
                target = (k + 1) * chunk
                # alternate which engine goes first, so neither always runs on a just-warmed cache
                order = ("wetcloth", "bullet") if k % 2 == 0 else ("bullet", "wetcloth")
                for engine in order:
                    t0 = time.perf_counter()
                    if engine == "wetcloth":
                        sim.advance(target - sim.state.t_s + 1e-12, record=False)
                    else:
                        bullet.advance(target - bullet.t_s + 1e-12, sim.control)
                    wall[engine] += time.perf_counter() - t0
        xb = bullet.positions()
    finally:
        bullet.close()
    m = sim.model
    springs, rest = np.asarray(m.springs), np.asarray(m.rest_length_m)
    w_s, b_s = wall["wetcloth"] / sim.state.t_s, wall["bullet"] / bullet.t_s
    return {
        "table": "peer", "scene": scene, "n": resolution, "n_points": m.n_points, "dt_s": dt_s,
        "integrator": integrator, "is_default": is_default(integrator), "sim_s": sim.state.t_s,
        "wetcloth_s_per_sim_s": w_s, "bullet_s_per_sim_s": b_s, "ratio_wetcloth_over_bullet": w_s / b_s,
        "wetcloth_max_stretch_pct": max_stretch(sim.state.x, springs, rest) * 100 if sim.finite else None,
        "bullet_max_stretch_pct": max_stretch(xb, springs, rest) * 100 if np.isfinite(xb).all() else None,
        "wetcloth_pinch_height_m": float(sim.state.pinch_height_m.mean()),
        "bullet_pinch_height_m": float(xb[np.concatenate([p.indices for p in m.pinches])][:, 2].mean()),
        "wetcloth_finite": sim.finite, "bullet_finite": bool(np.isfinite(xb).all()),
        "mass_kg": float(np.asarray(m.mass_kg).sum()),
    }


def run(args) -> int:
    if not 2 <= args.resolution <= 500:
        raise BenchError(f"--resolution {args.resolution} is not allowed: expected an integer in [2, 500]")
    seconds = positive_float("--seconds", args.seconds, 1000.0)
    steps = args.steps or [1 / 60, 1 / 240]
    for dt in steps:
        if not (math.isfinite(dt) and 0 < dt <= 0.1):
            raise BenchError(f"--steps {dt!r} is not allowed: expected time steps in (0, 0.1] s")
    if not 1 <= args.rounds <= 1000:
        raise BenchError(f"--rounds {args.rounds} is not allowed: expected an integer in [1, 1000]")
    names = integrators(args.integrators) if args.integrators else [default_integrator()]
    _pybullet()  # without it: how to get it, before anything runs
    out = Output("peer", args.json, args.out, args.plot)
    out.note(f"bench peer: scene {args.scene} at {args.resolution}x{args.resolution}, {seconds} s per engine and step, "
             f"{args.rounds} interleaved chunks; wetcloth integrators {', '.join(names)}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="wetcloth-peer-") as workdir:
        for name in names:
            # compile and load what the integrator needs (numba kernels) before it is timed
            Simulation.from_scene(args.scene, {"solver.integrator": name, "cloth.resolution": 6}).step()
            for dt in steps:
                try:
                    row = compare(args.scene, args.resolution, dt, seconds, args.rounds, name, workdir)
                except SceneError as e:
                    row = {"table": "peer", "scene": args.scene, "n_points": args.resolution**2, "dt_s": dt,
                           "integrator": name, "status": "skipped", "note": str(e)}
                rows.append(row)
                out.row(row)
    header = ["points", "step (s)", "wetcloth integrator", "wetcloth s / sim s", "Bullet s / sim s",
              "ratio wetcloth / Bullet", "wetcloth max stretch (%)", "Bullet max stretch (%)", "pinch height (m) w / B"]
    body = []
    for r in rows:
        if r.get("status") == "skipped":
            body.append([r["n_points"], _step(r["dt_s"]), r["integrator"], None, None, None, None, None, r["note"]])
            continue
        body.append([r["n_points"], _step(r["dt_s"]), r["integrator"], r["wetcloth_s_per_sim_s"], r["bullet_s_per_sim_s"],
                     r["ratio_wetcloth_over_bullet"], r["wetcloth_max_stretch_pct"], r["bullet_max_stretch_pct"],
                     f"{r['wetcloth_pinch_height_m']:.3f} / {r['bullet_pinch_height_m']:.3f}"])
    out.table(f"wetcloth against Bullet (pybullet soft body), scene `{args.scene}`, {seconds} s each, A/B interleaved",
              header, body, note="Same grid, size, mass, friction, plane and pinch; Bullet's cloth is position based "
                                 "(kLST = 1, its stiffest). The ratio below 1: wetcloth is faster.")
    if out.plot_path is not None:
        _plot(rows, out.plot_path)
    out.finish()
    return 0


def _step(dt: float) -> str:
    inv = 1.0 / dt
    return f"1/{inv:.0f}" if abs(inv - round(inv)) < 1e-6 else f"{dt:g}"


def _plot(rows, path) -> None:
    plt = pyplot()
    ok = [r for r in rows if r.get("status") != "skipped"]
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    labels = [f"{r['integrator']}\n{_step(r['dt_s'])} s" for r in ok]
    xs = np.arange(len(ok))
    ax.bar(xs - 0.2, [r["wetcloth_s_per_sim_s"] for r in ok], 0.4, label="wetcloth")
    ax.bar(xs + 0.2, [r["bullet_s_per_sim_s"] for r in ok], 0.4, label="Bullet (pybullet)")
    ax.axhline(1.0, color="grey", ls=":", lw=0.8)
    ax.set_xticks(xs, labels)
    ax.set_ylabel("wall s per simulated s (1 = real time)")
    ax.set_yscale("log")
    ax.set_title(f"bench peer: {ok[0]['n_points'] if ok else ''} points")
    ax.legend(fontsize=8)
    save_figure(fig, path)
