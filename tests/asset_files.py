"""Asset files written by the asset tests: an OBJ from a mesh, a catalogue
with a trajectory that uses it, and the bundled assets' generator."""

from __future__ import annotations

import copy

import numpy as np
import yaml

from mine_o3d.library.catalogue import ASSETS_DIR

from .helpers import TINY, script_module

STRAIGHT = [[0, 0, 0], [10, 0, 0], [20, 0, 0]]

ROOT_TRAJ = ASSETS_DIR.parent / "trajectories"


def write_obj(path, mesh, scale=1.0, rows=None, nan_vertex=False):
    v = (mesh.vertices @ (np.eye(3) if rows is None else rows).T) * scale
    lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
    if nan_vertex:
        lines[0] = "v nan 0 0"
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles]
    path.write_text("\n".join(lines) + "\n")


def setup(tmp_path, entries, objects, classes=(), centreline=STRAIGHT, name="t.yaml"):
    """A catalogue of ``entries`` and a trajectory using it, in tmp_path; returns the trajectory's path."""
    (tmp_path / "cat.yaml").write_text(yaml.safe_dump({"version": 1, "assets": entries}))
    cfg = copy.deepcopy(TINY)
    cfg["tunnel"]["centreline"] = centreline
    cfg["catalogues"] = ["cat.yaml"]
    cfg["classes"] = list(classes)
    cfg["objects"] = objects
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg))
    return p


def crate_entry(**kw):
    return dict({"name": "crate", "file": "crate.obj", "class": "crate", "units": "mm", "up": "+z"}, **kw)

CRATE_CLASS = {"name": "crate", "color": [10, 200, 30]}


def dense_sphere(tmp_path):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius=300.0, resolution=60)  # mm; 14160 triangles
    v, t = np.asarray(m.vertices), np.asarray(m.triangles)
    tris = np.vstack([t, t[:5], [[0, 0, 1]]])  # five duplicate triangles and a degenerate one
    (tmp_path / "crate.obj").write_text("\n".join([f"v {a} {b} {c}" for a, b, c in v]
                                                  + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in tris]) + "\n")
    return len(t)


def make_assets_module():
    """assets/make_assets.py, the bundled assets' generator, as a module."""
    return script_module(ASSETS_DIR / "make_assets.py")


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
