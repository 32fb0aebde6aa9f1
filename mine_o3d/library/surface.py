"""An asset file's own materials: each material's colour, texture, roughness
and metalness as the file gives them (Open3D's model reader keeps a material
index per part), and which triangles each covers.

A file has materials of its own when it names them (a glTF's primitives name
``materials``; an OBJ's ``mtllib`` defines ``newmtl``) or when one of them has
a texture; other files (PLY, STL, OFF, a bare OBJ) are painted like the
class's parametric equipment. Roughness and metalness are the file's for glTF
and GLB (PBR formats) and the catalogue entry's for others; an entry that
sets ``roughness`` or ``metallic`` sets it for every material of the file.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import numpy as np

from ..core.o3d_convert import projected_uvs
from ..core.types import Mesh

PBR_SUFFIXES = (".gltf", ".glb")
_WARNED = "MINE_O3D_TEXTURE_WARNINGS"  # lines already said by this run (inherited by the processes it starts)


@dataclass(frozen=True)
class Paint:
    """One material of a file: albedo (h, w, 3) uint8 sRGB (its texture times its base colour, or a 1×1
    image of the base colour), roughness and metallic (0–1)."""

    albedo: np.ndarray
    roughness: float
    metallic: float


@dataclass(frozen=True)
class Surface:
    """A file's materials and each triangle's index into them (the asset mesh's triangle order)."""

    paints: tuple[Paint, ...]
    triangle_paint: np.ndarray  # (m,) int64


def _to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _to_srgb8(lin: np.ndarray) -> np.ndarray:
    lin = np.clip(np.asarray(lin, np.float64), 0.0, 1.0)
    c = np.where(lin <= 0.0031308, lin * 12.92, 1.055 * lin ** (1 / 2.4) - 0.055)
    return (c * 255.0 + 0.5).astype(np.uint8)


def _albedo(base: np.ndarray, texture: np.ndarray | None) -> np.ndarray:
    """The texture times the (linear) base colour, in sRGB; the base colour alone without a texture."""
    rgb = np.asarray(base, np.float64)[:3]
    if texture is None:
        return _to_srgb8(rgb).reshape(1, 1, 3)
    if np.all(rgb == 1.0):
        return texture
    return _to_srgb8(_to_linear(texture) * rgb)


def paints(arrays: dict, entry, suffix: str) -> tuple[Paint, ...]:
    """The file's materials (the reader's arrays) as Paints, roughness and metalness by the module's rule."""
    pbr, given = suffix.lower() in PBR_SUFFIXES, entry.model_fields_set
    out = []
    for k, base in enumerate(arrays["base_color"]):
        r = entry.roughness if "roughness" in given or not pbr else float(arrays["roughness"][k])
        m = entry.metallic if "metallic" in given or not pbr else float(arrays["metallic"][k])
        out.append(Paint(_albedo(base, arrays.get(f"texture{k}")), float(r), float(m)))
    return tuple(out)


def complete_uvs(arrays: dict, scale: float) -> np.ndarray | None:
    """(3m, 2) per-corner UVs of the file: its own, and for parts that have none the box projection (in
    metres: ``scale`` converts the file's units); None when no part has UVs."""
    if "uv" not in arrays:
        return None
    uv = arrays["uv"].reshape(-1, 3, 2).copy()
    bare = ~arrays["uv_given"]
    if bare.any():
        mesh = Mesh(arrays["vertices"] * scale, arrays["triangles"])
        uv[bare] = projected_uvs(mesh, mesh.triangles[bare]).reshape(-1, 3, 2)
    return uv.reshape(-1, 2)


def transfer_paints(v: np.ndarray, t: np.ndarray, paint: np.ndarray, dv: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """(len(dt),) paint index of each triangle of a decimated mesh (dv, dt): that of the input triangle
    (v, t) nearest to its centroid."""
    import open3d as o3d

    shift = (v.min(0) + v.max(0)) / 2  # float32 queries near the origin
    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(o3d.core.Tensor((v - shift).astype(np.float32)), o3d.core.Tensor(t.astype(np.uint32)))
    centroids = dv[dt].mean(1) - shift
    near = rs.compute_closest_points(o3d.core.Tensor(centroids.astype(np.float32)))["primitive_ids"].numpy()
    return paint[near.astype(np.int64)]


def warn_unreadable(where: str, names: dict, unreadable: list[str]) -> list[str]:
    """Say (one line on stderr, once per run) each texture a file names that cannot be read; returns the
    names. ``names``: resolved path → the name as the file writes it."""
    said = [names.get(p, os.path.basename(p)) for p in unreadable]
    before = os.environ.get(_WARNED, "").split("\n")
    for name in said:
        line = (f"warning: {where}: texture {name!r} cannot be read (missing or not an image); its material is "
                "drawn in its base colour")
        if line not in before:
            print(line, file=sys.stderr, flush=True)
            before.append(line)
    os.environ[_WARNED] = "\n".join(before)
    return said
