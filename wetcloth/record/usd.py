"""The cloth's animated mesh as USD (a .usdc crate file): points time-sampled at 60 codes per second."""

from __future__ import annotations

import os
import tempfile

import numpy as np

from ..simulation import FRAME_S


def time_codes(t_rel_s) -> list[float]:
    """USD time codes (60 per second) for frames at ``t_rel_s`` seconds after the start.

    A row is taken at the first solver step on or after each 1/60 s, so its time is up to one
    step past the frame: it gets the frame's whole number, which a 3-D package plays without
    interpolating. A time further from a whole frame (a last, partial frame) keeps its exact code.
    """
    codes: list[float] = []
    for t in t_rel_s:
        exact = float(t) / FRAME_S
        whole = float(round(exact))
        code = whole if abs(exact - whole) < 0.25 else exact
        codes.append(code if not codes or code > codes[-1] else exact)
    return codes


def animated_mesh_bytes(triangles, time_codes, points, dp_pa, *, norm) -> bytes:
    """The cloth as a USD crate file (.usdc): one Mesh whose points are time-sampled, 60 codes per second.

    Each sample also carries ``primvars:pressureDifferencePa`` (P - P_o on the cloth per point, suction
    negative: :func:`wetcloth.colour.pressure_on_cloth_pa`) and a ``displayColor`` in the frames' colour map
    and scale, so a 3-D package shows the suction without a shader.
    Written in a private temporary folder and returned as bytes: the caller writes the final file.
    """
    from pxr import Sdf, Usd, UsdGeom, Vt

    from .. import render

    cmap = render._cmap()
    tris = np.asarray(triangles, np.int32)
    with tempfile.TemporaryDirectory(prefix="wetcloth-usd-") as tmp:
        path = os.path.join(tmp, "mesh.usdc")
        stage = Usd.Stage.CreateNew(path)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(1.0 / FRAME_S)
        stage.SetFramesPerSecond(1.0 / FRAME_S)
        stage.SetStartTimeCode(float(time_codes[0]))
        stage.SetEndTimeCode(float(time_codes[-1]))
        root = UsdGeom.Xform.Define(stage, "/wetcloth")
        stage.SetDefaultPrim(root.GetPrim())
        mesh = UsdGeom.Mesh.Define(stage, "/wetcloth/cloth")
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(tris)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.ravel()))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(True)
        pts_attr, ext_attr = mesh.CreatePointsAttr(), mesh.CreateExtentAttr()
        primvars = UsdGeom.PrimvarsAPI(mesh)
        dp_var = primvars.CreatePrimvar("pressureDifferencePa", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        colour_var = mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
        for tc, x, dp in zip(time_codes, points, dp_pa):
            x = np.nan_to_num(np.asarray(x, np.float32))
            code = Usd.TimeCode(float(tc))
            pts_attr.Set(Vt.Vec3fArray.FromNumpy(x), code)
            ext_attr.Set(Vt.Vec3fArray.FromNumpy(np.array([x.min(axis=0), x.max(axis=0)], np.float32)), code)
            dp = np.asarray(dp, np.float32)
            dp_var.Set(Vt.FloatArray.FromNumpy(dp), code)
            colour_var.Set(Vt.Vec3fArray.FromNumpy(cmap(norm(dp / 1000.0))[:, :3].astype(np.float32)), code)
        stage.GetRootLayer().Save()
        del stage
        with open(path, "rb") as f:
            return f.read()
