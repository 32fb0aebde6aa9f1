"""The semantic map: the fused surface with each vertex's voted category id and
that class's colour, as a binary PLY.

Vertices carry ``x, y, z`` (double, world frame, as fused.ply), ``red, green,
blue`` (the class colours of mine_o3d/core/classes.py; dark grey where no vote fell)
and ``class_id`` (int, 0 = no vote). ``open3d.t.io.read_point_cloud`` keeps
``class_id`` as a point attribute; ``open3d.io.read_triangle_mesh`` reads the
coloured mesh.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.classes import BY_ID
from ..core.errors import OutputError

UNVOTED_COLOR = (40, 40, 40)
VERTEX = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                   ("class_id", "<i4")])
FACE = np.dtype([("count", "u1"), ("vertex_indices", "<i4", (3,))])


def class_colors(class_id: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 RGB of each category id (UNVOTED_COLOR for 0 and ids the built-in table lacks)."""
    ids = np.asarray(class_id, dtype=np.int64)
    table = np.tile(np.array(UNVOTED_COLOR, np.uint8), (max(int(ids.max(initial=0)), max(BY_ID)) + 1, 1))
    for cid, info in BY_ID.items():
        table[cid] = info.color
    return table[ids]


def ply_header(vertices: int, faces: int) -> bytes:
    """The header of :func:`write_semantic_ply`'s file."""
    props = "".join(f"property {kind} {name}\n" for name, kind in (
        ("x", "double"), ("y", "double"), ("z", "double"), ("red", "uchar"), ("green", "uchar"), ("blue", "uchar"),
        ("class_id", "int")))
    return (f"ply\nformat binary_little_endian 1.0\ncomment mine_o3d semantic map: voted category id per vertex\n"
            f"element vertex {vertices}\n{props}element face {faces}\nproperty list uchar int vertex_indices\n"
            "end_header\n").encode("ascii")


def write_semantic_ply(path: Path, vertices: np.ndarray, triangles: np.ndarray, class_id: np.ndarray) -> None:
    """``vertices`` (n, 3) world-frame metres, ``triangles`` (m, 3) indices, ``class_id`` (n,) voted ids."""
    v = np.empty(len(vertices), VERTEX)
    for i, axis in enumerate("xyz"):
        v[axis] = vertices[:, i]
    rgb = class_colors(class_id)
    for i, channel in enumerate(("red", "green", "blue")):
        v[channel] = rgb[:, i]
    v["class_id"] = class_id
    f = np.empty(len(triangles), FACE)
    f["count"] = 3
    f["vertex_indices"] = triangles
    try:
        with open(path, "wb") as out:
            out.write(ply_header(len(v), len(f)))
            out.write(v.data)
            out.write(f.data)
    except OSError as err:
        raise OutputError(f"{path}: the semantic map could not be written ({err.strerror or err})") from None
