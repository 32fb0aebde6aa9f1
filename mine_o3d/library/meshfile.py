"""One asset file → a checked, repaired mesh in the object frame, in metres.

Open3D reads the file (it parses, nothing is executed); then every check is
ours, so a bad file fails in one line naming the file and the catalogue key:
an unreadable or empty mesh, NaN/Inf vertices and an implausible size after
unit conversion are refused; degenerate and duplicate triangles and
unreferenced vertices are removed; a mesh over its triangle budget is
decimated (quadric decimation, the geometric error measured) or refused.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..core.errors import ConfigError
from ..core.types import Mesh
from .catalogue import MESH_SUFFIXES, UNITS, AssetEntry, confined
from .reader import reader
from .surface import Surface, complete_uvs, paints, transfer_paints, warn_unreadable

_AXES = MappingProxyType({"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1),
                          "-z": (0, 0, -1)})


@dataclass(frozen=True)
class LoadedAsset:
    """A catalogue entry's mesh, in metres, turned into the object frame (x along the tunnel or the pipe, +y
    toward the wall, z up) and shifted so that its anchor is the origin; ``texture`` holds the file's own
    materials (mine_o3d.library.surface), None when it has none."""

    name: str
    entry: AssetEntry
    file: str  # as the catalogue names it (messages, mesh attributes)
    mesh: Mesh
    texture: Surface | None = field(default=None, repr=False)  # the file's own materials (library.surface)
    report: dict = field(default_factory=dict)  # repairs and decimation (its error in metres)


def _read(path: Path, where: str) -> tuple[dict, dict, bool]:
    """(arrays, named textures, whether the file names materials): every mesh in the file merged with its
    materials (see mine_o3d.library._child), read by Open3D's model reader (assimp: every format, glTF
    materials) in the reader process (mine_o3d.library.reader); the image files the file names (resolved path
    → the name as written), each checked by Open3D's image reader there."""
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ConfigError(f"{where}: '{path.suffix}' is not a mesh format mine_o3d reads; use one of "
                          f"{', '.join(MESH_SUFFIXES)}")
    if not path.is_file():
        raise ConfigError(f"{where}: no such file; put the mesh there or fix the catalogue's file key")
    names, own = {}, False
    if path.suffix.lower() in (".gltf", ".glb"):
        names, own = _check_references(path, where)
    elif path.suffix.lower() == ".obj":
        names, own = _check_obj_references(path, where)
    arrays, said, unreadable = reader().read(path, where, textures=list(names))
    if arrays is None:
        raise ConfigError(f"{where}: no triangles could be read (an empty or unreadable file"
                          f"{': ' + said if said else ''}); export it again as a triangle mesh")
    arrays["unreadable"] = warn_unreadable(where, names, unreadable)
    return arrays, names, own


def _check_references(path: Path, where: str) -> tuple[dict, bool]:
    """A glTF's buffers and images are embedded (``data:``) or files in the glTF's own folder: no absolute
    path, no ``..`` out of it, no symlink out of it. Returns (its image files: resolved path → URI, whether
    a primitive names a material)."""
    import json
    import struct
    from urllib.parse import unquote

    raw = path.read_bytes()
    try:
        if path.suffix.lower() == ".glb":  # 12-byte header, then the JSON chunk (length, type, bytes)
            length, kind = struct.unpack_from("<II", raw, 12)
            raw = raw[20:20 + length] if kind == 0x4E4F534A else b"{}"
        doc = json.loads(raw.decode("utf-8"))
    except (struct.error, UnicodeDecodeError, ValueError):
        return {}, False  # not readable as glTF: the reader says so
    if not isinstance(doc, dict):
        return {}, False
    images = {}
    for key in ("buffers", "images"):
        for x in doc.get(key) or []:
            uri = x.get("uri") if isinstance(x, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                resolved = confined(unquote(uri), (path.parent,), f"{where}: uri {uri!r}")
                if key == "images":
                    images[str(resolved)] = uri
    prims = [q for m in doc.get("meshes") or [] if isinstance(m, dict) for q in m.get("primitives") or []]
    return images, any(isinstance(q, dict) and "material" in q for q in prims)


# MTL statements naming an image file (the file name is the statement's last word, after its options)
_MTL_MAPS = frozenset({"map_ka", "map_kd", "map_ks", "map_ke", "map_ns", "map_d", "map_bump", "bump", "disp", "decal",
                       "refl", "norm", "map_pr", "map_pm", "map_ps", "map_kn"})


def _statements(path: Path, keys: frozenset) -> list[tuple[str, list[str]]]:
    """(keyword, words) of the lines of a text file whose first word (lower case) is in ``keys``."""
    out = []
    with open(path, "rb") as fh:
        for raw in fh:
            words = raw.decode("utf-8", "replace").split()
            if words and words[0].lower() in keys:
                out.append((words[0].lower(), words[1:]))
    return out


def _check_obj_references(path: Path, where: str) -> tuple[dict, bool]:
    """An OBJ's material libraries (``mtllib``) and their image maps (``map_Kd`` and the like) are files in
    the OBJ's own folder or below it: no absolute path, no ``..`` out of it, no symlink out of it. Returns
    (its image maps: resolved path → the name as written, whether a library defines a material)."""
    images, own = {}, False
    for _, names in _statements(path, frozenset({"mtllib"})):
        for name in names:
            mtl = confined(name, (path.parent,), f"{where}: mtllib {name!r}")
            if not mtl.is_file():
                continue  # assimp reads the mesh without it: no material, no texture
            for key, words in _statements(mtl, _MTL_MAPS | {"newmtl"}):
                own = own or key == "newmtl"
                if words and key != "newmtl":
                    images[str(confined(words[-1], (path.parent,), f"{where}: {mtl.name}: {key} {words[-1]!r}"))] \
                        = words[-1]
    return images, own


def repair(v: np.ndarray, t: np.ndarray, uv: np.ndarray | None, paint: np.ndarray | None = None):
    """Drop degenerate (repeated corner or zero area) and duplicate triangles, then unreferenced vertices;
    per-corner UVs and per-triangle paint indices follow their triangles. Returns (vertices, triangles, uvs,
    paint indices, counts removed)."""
    area2 = np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)
    scale = max(float(np.ptp(v, axis=0).max()), 1e-300)
    good = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2]) & (area2 > 1e-12 * scale * scale)
    degenerate = int((~good).sum())
    keep = np.flatnonzero(good)
    _, first = np.unique(np.sort(t[keep], axis=1), axis=0, return_index=True)
    unique = keep[np.sort(first)]
    duplicate = len(keep) - len(unique)
    t = t[unique]
    uv = None if uv is None else uv.reshape(-1, 3, 2)[unique].reshape(-1, 2)
    paint = None if paint is None else paint[unique]
    used, inverse = np.unique(t, return_inverse=True)
    counts = {"degenerate_triangles": degenerate, "duplicate_triangles": duplicate,
              "unreferenced_vertices": int(len(v) - len(used))}
    return v[used], inverse.reshape(-1, 3).astype(np.int64), uv, paint, counts


def decimate(v: np.ndarray, t: np.ndarray, budget: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Quadric decimation to ``budget`` triangles; the third value is the geometric error: the largest
    distance (metres of the input) from an input vertex to the decimated surface."""
    import open3d as o3d

    from ..core.o3d_convert import legacy_mesh

    m = legacy_mesh(Mesh(v, t))
    m.remove_duplicated_vertices()  # a triangle soup (STL) decimates only once its corners are shared
    d = m.simplify_quadric_decimation(int(budget))
    dv, dt = np.asarray(d.vertices, np.float64), np.asarray(d.triangles, np.int64)
    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(o3d.core.Tensor(dv.astype(np.float32)), o3d.core.Tensor(dt.astype(np.uint32)))
    probe = v[:: max(1, len(v) // 200_000)].astype(np.float32)
    err = float(rs.compute_distance(o3d.core.Tensor(probe)).numpy().max()) if len(dt) else float("inf")
    return dv, dt, err


def transfer_uvs(v: np.ndarray, t: np.ndarray, uv: np.ndarray, dv: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """(3·len(dt), 2) per-corner UVs of a decimated mesh (dv, dt) from the input's (v, t; uv per corner of t).

    Each corner takes its UV from the input triangle nearest to a point 1 % of the way from the corner to its
    triangle's centroid (so that a corner on a UV seam takes its own triangle's side), by the corner's
    barycentric coordinates in that triangle's plane: exact wherever the input's UVs are linear across the
    surface. A corner far outside the triangle found (weights beyond ±2) takes the UV of the nearest point."""
    import open3d as o3d

    shift = (v.min(0) + v.max(0)) / 2  # float32 queries near the origin
    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(o3d.core.Tensor((v - shift).astype(np.float32)), o3d.core.Tensor(t.astype(np.uint32)))
    corners = dv[dt]  # (k, 3, 3)
    probe = corners + 0.01 * (corners.mean(1, keepdims=True) - corners)
    ans = rs.compute_closest_points(o3d.core.Tensor((probe.reshape(-1, 3) - shift).astype(np.float32)))
    tri = ans["primitive_ids"].numpy().astype(np.int64)
    near = ans["primitive_uvs"].numpy().astype(np.float64)
    a, b, c = (v[t[tri, k]] for k in range(3))
    e0, e1, e2 = b - a, c - a, corners.reshape(-1, 3) - a
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    d20, d21 = (e2 * e0).sum(1), (e2 * e1).sum(1)
    den = d00 * d11 - d01 * d01
    safe = np.where(den > 0, den, 1.0)
    wb, wc = (d11 * d20 - d01 * d21) / safe, (d00 * d21 - d01 * d20) / safe
    w = np.stack([1 - wb - wc, wb, wc], 1)
    wild = (den <= 0) | (np.abs(w).max(1) > 2) | ~np.isfinite(w).all(1)
    w[wild] = np.stack([1 - near[wild].sum(1), near[wild, 0], near[wild, 1]], 1)
    return (w[:, :, None] * uv.reshape(-1, 3, 2)[tri]).sum(1)


def frame_rotation(entry: AssetEntry, where: str) -> np.ndarray:
    """File axes → object frame: ``up`` → +z, ``front`` → −y (+x along the pipe for on_pipe)."""
    up, front = np.array(_AXES[entry.up], float), np.array(_AXES[entry.front], float)
    if abs(up @ front) > 0.5:
        raise ConfigError(f"{where}: up ({entry.up}) and front ({entry.front}) must be different axes")
    rows = np.stack([front, np.cross(up, front), up]) if entry.placement == "on_pipe" else \
        np.stack([np.cross(-front, up), -front, up])
    return rows  # object = rows @ file


def _log_distance(size: float, lo: float, hi: float) -> tuple[float, float]:
    """How far ``size`` lies from [lo, hi] on a log scale (0 inside), then from the range's log middle."""
    outside = max(np.log(lo / size), np.log(size / hi), 0.0)
    return float(outside), float(abs(np.log(size / np.sqrt(lo * hi))))


def _plausible(extent: float, entry: AssetEntry, where: str, expect: tuple[list[float], str] | None) -> None:
    """Refuse a size outside ``plausible``, listing every unit that would make it plausible, nearest first to the
    entry's ``size``, else to ``expect`` (the class's size range and its key), else to the plausible range's
    middle."""
    lo, hi = entry.plausible
    if lo <= extent <= hi:
        return
    raw = extent / UNITS[entry.units]
    if entry.size is not None:
        (a, b), said = entry.size, f"its size [{entry.size[0]:g}, {entry.size[1]:g}] m"
    elif expect is not None:
        (a, b), said = expect
    else:
        (a, b), said = (lo, hi), "the middle of the plausible range"
    likely = sorted((u for u, f in UNITS.items() if u != entry.units and lo <= raw * f <= hi),
                    key=lambda u: _log_distance(raw * UNITS[u], a, b))
    if likely:
        best, *more = likely
        hint = f"; the file is likely in {best} (then {raw * UNITS[best]:.3g} m, nearest {said}): set units: {best}"
        hint += f"; also plausible: {', '.join(f'{u} ({raw * UNITS[u]:.3g} m)' for u in more)}" if more else ""
    else:
        hint = "; fix units or the plausible range"
    raise ConfigError(f"{where}: measures {extent:.4g} m across after reading it in {entry.units}, outside the "
                      f"plausible [{lo:g}, {hi:g}] m{hint}")


def _anchor_shift(v: np.ndarray, anchor: str) -> np.ndarray:
    lo, hi = v.min(0), v.max(0)
    c = (lo + hi) / 2
    return {"floor": np.array([c[0], c[1], lo[2]]), "wall": np.array([c[0], hi[1], c[2]]),
            "roof": np.array([c[0], c[1], hi[2]]), "centre": c, "pipe_axis": np.zeros(3)}[anchor]


def load_asset(path: Path, entry: AssetEntry, where: str, expect: tuple[list[float], str] | None = None) -> LoadedAsset:
    """Read, check, repair, convert and anchor one asset file (``where`` names the file and catalogue key;
    ``expect``, the size range of the class that uses it and its key, orders the units a wrong size suggests)."""
    arrays, names, own = _read(path, where)
    v, t, paint = arrays["vertices"], arrays["triangles"], arrays["material"]
    own = own or any(k.startswith("texture") for k in arrays)  # a texture makes the file's materials its look
    uv = complete_uvs(arrays, UNITS[entry.units]) if own else None
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise ConfigError(f"{where}: {int(bad.sum())} vertices are NaN or Inf (first: vertex {int(np.argmax(bad))}); "
                          "fix the export")
    if t.min() < 0 or t.max() >= len(v):
        raise ConfigError(f"{where}: triangles index vertices that do not exist; export it again")
    v, t, uv, paint, report = repair(v, t, uv, paint)
    if len(t) == 0:
        raise ConfigError(f"{where}: every triangle is degenerate (zero area); the mesh is empty")
    if len(t) > entry.max_triangles:
        if entry.over_budget == "refuse":
            raise ConfigError(f"{where}: {len(t)} triangles exceed max_triangles = {entry.max_triangles}; decimate "
                              "it, raise the budget or set over_budget: decimate")
        n0 = len(t)
        dv, dt, err = decimate(v, t, entry.max_triangles)
        if len(dt) == 0 or not np.isfinite(err):
            raise ConfigError(f"{where}: quadric decimation to {entry.max_triangles} triangles left no surface; "
                              "raise max_triangles or set over_budget: refuse and simplify it yourself")
        uv = None if uv is None else transfer_uvs(v, t, uv, dv, dt)  # Open3D's decimation drops UVs
        paint = transfer_paints(v, t, paint, dv, dt)
        v, t = dv, dt
        report.update(decimated_from=n0, decimated_to=int(len(t)), decimation_error_m=err * UNITS[entry.units])
    v = v * UNITS[entry.units]
    _plausible(float(np.ptp(v, axis=0).max()), entry, where, expect)
    v = v @ frame_rotation(entry, where).T
    v = v - _anchor_shift(v, entry.anchor)
    if uv is not None:  # one vertex per corner: Mesh keeps UVs per vertex
        v, t = v[t].reshape(-1, 3), np.arange(3 * len(t), dtype=np.int64).reshape(-1, 3)
    report["triangles"] = int(len(t))
    report["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()  # the run's identity includes the file
    if arrays["unreadable"]:
        report["unreadable_textures"] = arrays["unreadable"]
    surface = Surface(paints(arrays, entry, path.suffix), paint) if own else None
    return LoadedAsset(entry.name, entry, entry.file, Mesh(v, t, uv), surface, report)
