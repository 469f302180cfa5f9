"""Lighter copies of the visual meshes for the ``"fast"`` render quality.

ROBEL's visual meshes are CAD exports with up to 8,400 triangles each, about 160,000 in all,
and at 32x32 their triangles, not their pixels, are what a software renderer pays for. The
fast quality draws each visual-only geom with a copy of its mesh simplified by vertex
clustering on a grid of ``cell`` (default 1 mm, below a tenth of a pixel at the fingertips):
every vertex moves to the mean of the vertices in its cell, and triangles that collapse are
dropped. Only geoms that take no part in physics are switched (no contact, outside the
model's inertia groups), so physics is unchanged; tested, together with the picture staying
within 1/255 of the full-mesh render on average.

Simplified meshes are cached beside the fixed assets, keyed by the source file's hash and the
cell size, and written atomically.
"""

from __future__ import annotations

import hashlib
import os
import struct
import tempfile
from pathlib import Path

import numpy as np

DEFAULT_CELL = 1.0  # in the STL's units: ROBEL's meshes are in millimetres
LOD_SUFFIX = "_lod"
_RECORD = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


def read_stl(path: Path) -> np.ndarray:
    """Triangles of a binary STL file, ``(n, 3, 3)`` float64."""
    raw = Path(path).read_bytes()
    if len(raw) < 84:
        raise ValueError(f"{path} is too short to be a binary STL file")
    (count,) = struct.unpack("<I", raw[80:84])
    if len(raw) != 84 + count * _RECORD.itemsize:
        raise ValueError(f"{path} is not a binary STL file (size does not match its header)")
    return np.frombuffer(raw, dtype=_RECORD, count=count, offset=84)["vertices"].astype(float)


def write_stl(path: Path, triangles: np.ndarray) -> None:
    records = np.zeros(len(triangles), dtype=_RECORD)
    records["vertices"] = triangles
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    records["normal"] = normals / np.maximum(lengths, 1e-12)
    header = b"vacm lod".ljust(80, b"\0") + struct.pack("<I", len(triangles))
    path.write_bytes(header + records.tobytes())


def cluster_vertices(triangles: np.ndarray, cell: float) -> np.ndarray:
    """Vertex-clustering simplification of a triangle soup on a grid of ``cell``."""
    vertices = triangles.reshape(-1, 3)
    _, cluster = np.unique(np.floor(vertices / cell).astype(np.int64), axis=0, return_inverse=True)
    cluster = cluster.reshape(-1)
    counts = np.bincount(cluster)
    centres = np.zeros((len(counts), 3))
    np.add.at(centres, cluster, vertices)
    centres /= counts[:, None]
    faces = cluster.reshape(-1, 3)
    distinct = (
        (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    )
    faces = faces[distinct]
    # Clustering makes duplicates of one triangle; keep the first of each, in order.
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return centres[faces[np.sort(first)]]


def simplified_mesh(source: Path, cell: float, cache: Path) -> Path:
    """Path of the cached simplified copy of ``source``; made on first use."""
    digest = hashlib.sha256(Path(source).read_bytes()).hexdigest()[:16]
    target = cache / f"{Path(source).stem}-{digest}-cell{cell:g}.stl"
    if target.is_file():
        return target
    cache.mkdir(parents=True, exist_ok=True)
    handle, staging = tempfile.mkstemp(prefix=".lod-", suffix=".stl", dir=cache)
    os.close(handle)
    try:
        write_stl(Path(staging), cluster_vertices(read_stl(source), cell))
        os.replace(staging, target)
    finally:
        if os.path.exists(staging):
            os.unlink(staging)
    return target


def use_simplified_visual_meshes(spec, scene: Path, cell: float, cache: Path) -> list[str]:
    """Points every visual-only mesh geom of ``spec`` at a simplified copy of its mesh.

    The original meshes stay for the geoms that collide or carry inertia (ROBEL's ghost
    overlay claw uses the same meshes in an inertia group). Returns the meshes replaced.
    """
    import mujoco

    low, high = spec.compiler.inertiagrouprange
    mesh_dir = scene.parent / spec.compiler.meshdir
    replaced: dict[str, str] = {}
    for geom in spec.geoms:
        visual_only = (
            geom.type == mujoco.mjtGeom.mjGEOM_MESH
            and geom.contype == 0
            and geom.conaffinity == 0
            and not low <= geom.group <= high
        )
        if not visual_only:
            continue
        if geom.meshname not in replaced:
            mesh = spec.mesh(geom.meshname)
            copy = simplified_mesh((mesh_dir / mesh.file).resolve(), cell, cache)
            lod = spec.add_mesh(name=geom.meshname + LOD_SUFFIX, file=str(copy))
            lod.scale = mesh.scale
            # Clustering can open a closed surface; a shell has an inertia either way, and
            # this geom's inertia counts nowhere.
            lod.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            replaced[geom.meshname] = lod.name
        geom.meshname = replaced[geom.meshname]
    return sorted(replaced)
