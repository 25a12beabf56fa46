"""Objects the cloth lies on: :func:`make_collider` builds the one a scene's ``[object]`` table describes.

The shapes are in :mod:`wetcloth.shapes` (the :class:`Collider` interface, plane, sphere, box; importable
from here too) and :mod:`wetcloth.mesh_collider` (a triangle mesh), which both sit below this module.
"""

from __future__ import annotations

from .scene import SceneError
from .shapes import Box, Collider, NoCollider, Plane, Sphere


def make_collider(obj: dict, scene_dir: str = ".") -> Collider:
    """Build the collider that a scene's [object] table describes."""
    kind = obj["kind"]
    if kind == "none":
        return NoCollider()
    if kind == "plane":
        return Plane(obj["tilt_deg"])
    if kind == "sphere":
        return Sphere(obj["center_m"], obj["radius_m"])
    if kind == "box":
        return Box(obj["center_m"], obj["size_m"])
    if kind == "mesh":
        from .mesh_collider import MeshCollider  # imported when a scene asks for it: trimesh is slow to import

        return MeshCollider.from_file(obj["path"], scale=obj["scale"], center_m=obj["center_m"], scene_dir=scene_dir)
    raise SceneError(f"object.kind = {kind!r} is not allowed")


__all__ = ["Collider", "NoCollider", "Plane", "Sphere", "Box", "make_collider"]
