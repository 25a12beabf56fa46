"""MeshCollider: exact signed distance and normals of watertight triangle meshes."""

import numpy as np
import pytest
import trimesh

from wetcloth.colliders import make_collider
from wetcloth.mesh_collider import MeshCollider
from wetcloth.scene import MESHES_DIR, SceneError

RNG_SEED = 20240611


def _points_in_shell(rng, n, r_lo_m, r_hi_m):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None] * rng.uniform(r_lo_m, r_hi_m, n)[:, None]


def _brute_force_dist(mesh, x):
    """Distance to the nearest of all triangles, by trimesh's own closest-point routine."""
    n_tri = len(mesh.faces)
    tris = np.tile(mesh.triangles, (len(x), 1, 1))
    pts = np.repeat(x, n_tri, axis=0)
    closest = trimesh.triangles.closest_point(tris, pts)
    return np.linalg.norm(closest - pts, axis=1).reshape(len(x), n_tri).min(axis=1)


def _winding_number(mesh, x):
    """Generalised winding number (sum of signed solid angles / 4 pi): 1 inside, 0 outside."""
    a, b, c = (mesh.triangles[None, :, i, :] - x[:, None, :] for i in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
    det = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
    den = la * lb * lc + (a * b).sum(2) * lc + (b * c).sum(2) * la + (c * a).sum(2) * lb
    return (2.0 * np.arctan2(det, den)).sum(axis=1) / (4.0 * np.pi)


def test_icosphere_distance_and_normals_bounded_by_chord_error():
    """Icosphere (subdivisions 4, r = 0.1 m), random points with 0.05 <= |x| <= 0.2 m.

    Law: every vertex lies on the sphere and every face plane is at least
    r_plane = min_f n_f . a_f from the centre, so the surface lies in the shell
    r_plane <= |p| <= r. For |x| outside that shell this gives
    |x| - r <= d <= |x| - r_plane (tolerance 1e-12 m for rounding); the shell
    is r - r_plane ~ 1.1e-4 m thick. Normals: the closest point c is within
    the shell and no farther than the surface crossing on the ray through x,
    which bounds c's offset from the ray; for points more than 1 cm off the
    surface the normal's angle to the radial direction is at most
    asin(sqrt(dr (2|x| - r - r_plane)) / (|x| - r)) outside and
    asin(sqrt(2 r e) / (r_plane - |x|)) with e = (r^2 - r_plane^2) / (2 |x|)
    inside (2.7 to 31 degrees here, loosest just inside). The test asserts
    that bound, and as a regression guard that the largest angle is under 5
    degrees and the mean under 1 degree.
    """
    r_m = 0.1
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=r_m)
    r_plane_m = float(np.min(np.einsum("fi,fi->f", mesh.face_normals, mesh.triangles[:, 0])))
    assert 0.0 < r_m - r_plane_m < 2e-4
    collider = MeshCollider(mesh)

    x = _points_in_shell(np.random.default_rng(RNG_SEED), 4000, 0.05, 0.2)
    rho = np.linalg.norm(x, axis=1)
    x, rho = x[(rho < r_plane_m) | (rho > r_m)], rho[(rho < r_plane_m) | (rho > r_m)]
    d, n = collider.query(x)
    assert np.all(d >= rho - r_m - 1e-12)
    assert np.all(d <= rho - r_plane_m + 1e-12)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)

    out = rho > r_m + 0.01
    ins = rho < r_m - 0.01
    sin_bound = np.full(len(x), np.nan)
    dr = r_m - r_plane_m
    sin_bound[out] = np.sqrt(dr * (2 * rho[out] - r_m - r_plane_m)) / (rho[out] - r_m)
    e = (r_m**2 - r_plane_m**2) / (2 * rho[ins])
    sin_bound[ins] = np.sqrt(2 * r_m * e) / (r_plane_m - rho[ins])
    far = out | ins
    angle = np.arccos(np.clip((n[far] * x[far]).sum(1) / rho[far], -1.0, 1.0))
    assert np.all(angle <= np.arcsin(np.minimum(sin_bound[far], 1.0)) + 1e-9)
    assert np.degrees(angle.max()) < 5.0 and np.degrees(angle.mean()) < 1.0


def _box_sdf(p, half_m):
    """Analytic signed distance of the box |p_i| <= half_i and its gradient (in box coordinates)."""
    q = np.abs(p) - half_m
    outside = np.maximum(q, 0.0)
    out_len = np.linalg.norm(outside, axis=1)
    d = out_len + np.minimum(q.max(axis=1), 0.0)
    sign = np.where(p >= 0, 1.0, -1.0)
    grad = np.zeros_like(p)
    is_out = out_len > 0
    grad[is_out] = outside[is_out] * sign[is_out] / out_len[is_out, None]
    axis = q[~is_out].argmax(axis=1)
    grad[np.flatnonzero(~is_out), axis] = sign[~is_out][np.arange(len(axis)), axis]
    return d, grad


def test_rotated_box_matches_analytic_sdf():
    """A box mesh (0.3 x 0.2 x 0.1 m, rotated and moved), random points inside and out.

    Law: d equals the analytic box SDF |max(q, 0)| + min(max_i q_i, 0),
    q = |p| - half (p in box coordinates), within 1e-9 m; n equals its
    gradient within 1e-9 (points within 1e-6 m of a tie between two faces
    are left out, where the gradient jumps).
    """
    half_m = np.array([0.15, 0.1, 0.05])
    rot = trimesh.transformations.random_rotation_matrix(np.random.default_rng(RNG_SEED).random(3))
    rot[:3, 3] = [0.2, -0.1, 0.05]
    collider = MeshCollider(trimesh.creation.box(extents=2 * half_m, transform=rot))

    rng = np.random.default_rng(RNG_SEED + 1)
    p = rng.uniform(-0.3, 0.3, size=(3000, 3))
    p[:1000] *= half_m / 0.3  # a third of the points inside
    x = p @ rot[:3, :3].T + rot[:3, 3]
    d, n = collider.query(x)
    d_ref, grad_ref = _box_sdf(p, half_m)
    assert (d < 0).sum() >= 1000
    assert np.max(np.abs(d - d_ref)) < 1e-9

    q = np.sort(np.abs(p) - half_m, axis=1)
    clear = (d_ref > 1e-6) | (q[:, 2] - q[:, 1] > 1e-6)
    n_box = n @ rot[:3, :3]  # normals in box coordinates
    assert np.max(np.abs(n_box[clear] - grad_ref[clear])) < 1e-9


@pytest.mark.parametrize("name", ["bowl_bump.obj", "torus"])
def test_nearest_triangle_is_exact_and_sign_matches_winding_number(name):
    """Shipped bump and a torus (not convex), points from on the surface to 0.3 m away.

    Law: |d| equals the brute-force minimum over all triangles of trimesh's
    closest-point distance within 1e-12 m (the search never misses the
    nearest triangle), and d < 0 exactly where the generalised winding number
    is 1 (to 1e-6), for points at least 1e-6 m off the surface.
    """
    if name == "torus":
        mesh = trimesh.creation.torus(major_radius=0.1, minor_radius=0.03)
    else:
        mesh = trimesh.load(MESHES_DIR / name, force="mesh")
    collider = MeshCollider(mesh)
    rng = np.random.default_rng(RNG_SEED + 2)
    lo, hi = mesh.bounds
    x = rng.uniform(lo - 0.3, hi + 0.3, size=(400, 3))
    x = np.concatenate([x, mesh.sample(100, seed=RNG_SEED) + rng.normal(scale=1e-3, size=(100, 3))])

    d, n = collider.query(x)
    assert np.max(np.abs(np.abs(d) - _brute_force_dist(mesh, x))) < 1e-12
    w = _winding_number(mesh, x)
    assert np.all((np.abs(w) < 1e-6) | (np.abs(w - 1) < 1e-6))
    off = np.abs(d) > 1e-6
    assert np.array_equal(d[off] < 0, w[off] > 0.5)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)


def test_normal_is_the_gradient_of_the_distance():
    """Torus, points 1 mm to 5 cm off the surface.

    Law: n = grad d, checked by central differences with step 1e-7 m to
    1e-5 (away from the medial axis, where d is smooth); also
    d(x - d n) = 0 to 1e-12 m (x - d n is the closest surface point).
    """
    mesh = trimesh.creation.torus(major_radius=0.1, minor_radius=0.03)
    collider = MeshCollider(mesh)
    rng = np.random.default_rng(RNG_SEED + 3)
    s = mesh.sample(300, seed=RNG_SEED)
    _, s_normal = collider.query(s)
    x = s + s_normal * rng.uniform(0.001, 0.05, size=(300, 1)) * rng.choice([-0.4, 1.0], size=(300, 1))
    d, n = collider.query(x)
    assert np.all(np.abs(d) >= 1e-4)
    h = 1e-7
    grad = np.stack(
        [(collider.query(x + h * e)[0] - collider.query(x - h * e)[0]) / (2 * h) for e in np.eye(3)], axis=1
    )
    assert np.max(np.abs(grad - n)) < 1e-5
    assert np.max(np.abs(collider.query(x - d[:, None] * n)[0])) < 1e-12


def test_sign_near_sharp_edges_and_corners():
    """Wedge (shipped prism, sharp ridge and corners), points 1e-7 to 1e-3 m off its vertices and edges.

    Law: the pseudonormal sign is exact at edges and vertices: d < 0 for
    points pushed inside along the inward bisector, d > 0 outside, and |d|
    is at most the push distance (tolerance 1e-12 m).
    """
    collider = MeshCollider.from_file("wedge.stl")
    mesh = collider.mesh
    centre = mesh.centroid
    edges = mesh.vertices[mesh.edges_unique]
    pts = np.concatenate([mesh.vertices, edges.mean(axis=1)])
    inward = centre - pts
    inward /= np.linalg.norm(inward, axis=1)[:, None]
    for push_m in (1e-7, 1e-5, 1e-3):
        d_in, _ = collider.query(pts + push_m * inward)
        d_out, _ = collider.query(pts - push_m * inward)
        assert np.all(d_in < 0) and np.all(d_out > 0)
        assert np.all(np.abs(d_in) <= push_m + 1e-12) and np.all(np.abs(d_out) <= push_m + 1e-12)


def test_far_and_empty_queries():
    """Points 1 to 10 m away from the bump, and an empty query.

    Law: for a point at distance R from the mesh's bounding box centre,
    R - radius_bound <= d <= R + radius_bound, radius_bound the largest
    vertex distance from that centre; an empty (0, 3) query gives (0,) and
    (0, 3) arrays.
    """
    collider = MeshCollider.from_file("bowl_bump.obj")
    centre = collider.mesh.bounds.mean(axis=0)
    bound = np.linalg.norm(collider.mesh.vertices - centre, axis=1).max()
    x = centre + _points_in_shell(np.random.default_rng(RNG_SEED + 4), 500, 1.0, 10.0)
    d, _ = collider.query(x)
    far = np.linalg.norm(x - centre, axis=1)
    assert np.all((d >= far - bound) & (d <= far + bound))
    d, n = collider.query(np.zeros((0, 3)))
    assert d.shape == (0,) and n.shape == (0, 3)


def test_rejects_open_empty_and_non_finite_meshes():
    """Invalid meshes raise SceneError with a message saying what is wrong.

    Law: a box with one face removed is not watertight (the message says so
    and counts 3 boundary edges); a mesh with no faces is empty; a NaN vertex
    is non-finite.
    """
    box = trimesh.creation.box()
    open_box = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)
    with pytest.raises(SceneError, match=r"not watertight.*3 boundary edges"):
        MeshCollider(open_box)
    with pytest.raises(SceneError, match="empty"):
        MeshCollider(trimesh.Trimesh())
    bad = trimesh.Trimesh(box.vertices.copy(), box.faces, process=False)
    bad.vertices[0, 0] = np.nan
    with pytest.raises(SceneError, match="non-finite"):
        MeshCollider(bad)


def test_from_file_errors_name_the_path(tmp_path):
    """File problems raise SceneError naming object.path and where it looked.

    Law: a missing file names the value and both places looked (the scene
    directory and assets/meshes); an unreadable format, a file with no
    triangles, an open mesh and a non-positive scale each raise SceneError
    naming object.path or object.scale.
    """
    with pytest.raises(SceneError, match=r"object\.path = 'nowhere\.stl'.*not found") as err:
        MeshCollider.from_file("nowhere.stl", scene_dir=tmp_path)
    assert str(tmp_path) in str(err.value) and str(MESHES_DIR) in str(err.value)
    (tmp_path / "mesh.unknownformat").write_text("1 2 3\n")
    with pytest.raises(SceneError, match=r"object\.path = 'mesh\.unknownformat'.*cannot read"):
        MeshCollider.from_file("mesh.unknownformat", scene_dir=tmp_path)
    (tmp_path / "junk.stl").write_text("not an stl file")
    with pytest.raises(SceneError, match=r"object\.path = 'junk\.stl'.*empty"):
        MeshCollider.from_file("junk.stl", scene_dir=tmp_path)
    box = trimesh.creation.box()
    trimesh.Trimesh(box.vertices, box.faces[1:]).export(tmp_path / "open.stl")
    with pytest.raises(SceneError, match=r"object\.path = '[^']*open\.stl'.*not watertight"):
        MeshCollider.from_file(str(tmp_path / "open.stl"))
    with pytest.raises(SceneError, match=r"object\.scale"):
        MeshCollider.from_file("wedge.stl", scale=0.0)


def test_from_file_resolves_scales_and_centres(tmp_path):
    """Path resolution, scale and centring.

    Law: a relative path is looked up in scene_dir before assets/meshes, and
    an absolute path is used as is; after loading, the extents are the file's
    times scale (to 1e-12 m) and the bounding-box centre is center_m (to
    1e-12 m).
    """
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    sphere.export(tmp_path / "wedge.stl")  # same name as the shipped wedge: the scene's own wins
    local = MeshCollider.from_file("wedge.stl", scale=0.05, center_m=(0.1, 0.2, 0.3), scene_dir=tmp_path)
    assert len(local.mesh.faces) == len(sphere.faces)
    assert np.allclose(local.mesh.extents, 0.05 * sphere.extents, atol=1e-12)
    assert np.allclose(local.mesh.bounds.mean(axis=0), [0.1, 0.2, 0.3], atol=1e-12)
    absolute = MeshCollider.from_file(str(MESHES_DIR / "wedge.stl"), scene_dir=tmp_path)
    assert len(absolute.mesh.faces) == 8


@pytest.mark.parametrize(
    "name, scale, top_m",
    [("bowl_bump.obj", 1.0, 0.04), ("bowl_bump.obj", 2.0, 0.08), ("wedge.stl", 1.0, 0.03)],
)
def test_shipped_meshes_and_frame(name, scale, top_m):
    """The shipped meshes load through make_collider and frame() returns their top.

    Law: with center_m = (0.05, -0.02, 0), frame() gives origin = (cx, cy,
    zmax) of the bounding box (bump: half-height 0.04 m times scale; wedge:
    0.06 m high, so 0.03 m above its centre), to 1e-6 m (the STL stores
    float32), with axes x and y; the origin is on or just above the surface
    (0 <= d <= 1e-3 m, the bump's top being a vertex or a face near it).
    """
    obj = {"kind": "mesh", "path": name, "scale": scale, "center_m": [0.05, -0.02, 0.0]}
    collider = make_collider(obj, scene_dir=".")
    assert isinstance(collider, MeshCollider) and collider.kind == "mesh"
    origin, eu, ev = collider.frame(0.3)
    assert np.allclose(origin, [0.05, -0.02, top_m], atol=1e-6)
    assert np.array_equal(eu, [1.0, 0.0, 0.0]) and np.array_equal(ev, [0.0, 1.0, 0.0])
    d, n = collider.query(origin[None])
    assert 0.0 <= d[0] <= 1e-3
    assert n[0, 2] > 0.99
    assert (MESHES_DIR / name).stat().st_size < 300_000
