"""A small binary glTF (GLB) writer: one triangle mesh with per-vertex colours.

viser's ``add_mesh_simple`` takes one colour per mesh; per-vertex colours reach
the browser only through glTF (``scene.add_glb``). trimesh's exporter is slower
and writes no material, so a cloth seen from below would be invisible. This
writes positions, smooth vertex normals, ``COLOR_0`` (linear RGBA, unsigned
bytes, normalised) and the triangle indices, with one double-sided material.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import scipy.sparse as sp

_FLOAT, _UBYTE, _UINT = 5126, 5121, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def incidence(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(N, T) sparse matrix with a 1 where vertex i is a corner of triangle t (built once per mesh)."""
    f = np.asarray(faces, np.int64)
    rows = f.ravel()
    cols = np.repeat(np.arange(len(f)), 3)
    return sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, len(f)))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, vertex_faces: sp.csr_matrix | None = None) -> np.ndarray:
    """Area-weighted vertex normals (unit; zero-length ones become +z).

    ``vertex_faces`` is :func:`incidence` of the faces, passed in when the same
    topology is encoded every frame.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # length = 2 x area
    n = (vertex_faces if vertex_faces is not None else incidence(f, len(v))) @ fn
    length = np.linalg.norm(n, axis=1)
    bad = ~(length > 1e-20)
    n[bad] = (0.0, 0.0, 1.0)
    length[bad] = 1.0
    return n / length[:, None]


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB display values in [0, 1] to linear light (IEC 61966-2-1)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _pad(b: bytes, fill: bytes) -> bytes:
    return b + fill * (-len(b) % 4)


def mesh_glb(vertices: np.ndarray, faces: np.ndarray, colors_rgb: np.ndarray,
             roughness: float = 0.85, vertex_faces: sp.csr_matrix | None = None) -> bytes:
    """GLB bytes of one mesh.

    ``vertices`` (N, 3) float, metres; ``faces`` (T, 3) int; ``colors_rgb`` (N, 3)
    sRGB display colours, as uint8 or as floats in [0, 1] (written linear, as glTF wants); ``vertex_faces`` optionally :func:`incidence`
    of the faces (saves rebuilding it every frame). Raises ValueError on non-finite vertices
    (nothing non-finite is ever sent to the browser) or mismatched shapes.
    """
    pos = np.ascontiguousarray(vertices, np.float32)
    if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) == 0:
        raise ValueError(f"vertices must be (N, 3) with N > 0, got {pos.shape}")
    if not np.isfinite(pos).all():
        raise ValueError("vertices hold non-finite values")
    idx = np.ascontiguousarray(faces, np.uint32).reshape(-1)
    if idx.size == 0 or idx.size % 3 or int(idx.max()) >= len(pos):
        raise ValueError("faces must be (T, 3) indices into the vertices")
    col = np.asarray(colors_rgb)
    if col.shape != (len(pos), 3):
        raise ValueError(f"colors must be (N, 3) = {(len(pos), 3)}, got {col.shape}")
    if col.dtype == np.uint8:
        col = col / 255.0
    col = np.clip(np.nan_to_num(np.asarray(col, np.float64), nan=0.0), 0.0, 1.0)
    col = (srgb_to_linear(col) * 255.0 + 0.5).astype(np.uint8)  # glTF vertex colours are linear
    # COLOR_0 as normalised unsigned bytes must be VEC4-aligned: pad to RGBA.
    rgba = np.empty((len(pos), 4), np.uint8)
    rgba[:, :3] = col
    rgba[:, 3] = 255
    nrm = vertex_normals(pos, idx.reshape(-1, 3), vertex_faces).astype(np.float32)

    chunks = [pos.tobytes(), nrm.tobytes(), rgba.tobytes(), idx.tobytes()]
    offsets, blob = [], b""
    for c in chunks:
        offsets.append(len(blob))
        blob += _pad(c, b"\x00")
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    n, m = len(pos), idx.size
    doc = {
        "asset": {"version": "2.0", "generator": "wetcloth_app.glb"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2},
            "indices": 3, "material": 0, "mode": 4}]}],
        "materials": [{
            "doubleSided": True,
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                                     "metallicFactor": 0.0, "roughnessFactor": float(roughness)}}],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": offsets[0], "byteLength": len(chunks[0]), "target": _ARRAY_BUFFER},
            {"buffer": 0, "byteOffset": offsets[1], "byteLength": len(chunks[1]), "target": _ARRAY_BUFFER},
            {"buffer": 0, "byteOffset": offsets[2], "byteLength": len(chunks[2]), "target": _ARRAY_BUFFER},
            {"buffer": 0, "byteOffset": offsets[3], "byteLength": len(chunks[3]), "target": _ELEMENT_ARRAY_BUFFER},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": _FLOAT, "count": n, "type": "VEC3",
             "min": [float(a) for a in lo], "max": [float(a) for a in hi]},
            {"bufferView": 1, "componentType": _FLOAT, "count": n, "type": "VEC3"},
            {"bufferView": 2, "componentType": _UBYTE, "normalized": True, "count": n, "type": "VEC4"},
            {"bufferView": 3, "componentType": _UINT, "count": m, "type": "SCALAR",
             "min": [int(idx.min())], "max": [int(idx.max())]},
        ],
    }
    js = _pad(json.dumps(doc, separators=(",", ":")).encode(), b" ")
    total = 12 + 8 + len(js) + 8 + len(blob)
    return b"".join([
        struct.pack("<4sII", b"glTF", 2, total),
        struct.pack("<I4s", len(js), b"JSON"), js,
        struct.pack("<I4s", len(blob), b"BIN\x00"), blob,
    ])
