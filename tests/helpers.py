"""What the tests share besides fixtures: TINY, the tiny but complete config
(all six classes, short tunnel) with ``tiny_config``, the pipeline's ``run``,
and analytic scenes and poses with answers you can work out by hand (shared
with bench/stability.py so that both measure the same cases).

Every test that renders uses TINY's image size: Open3D allows one offscreen
renderer per process, and its size is fixed when it starts.

Every scene is a few axis-aligned boxes in front of a camera at the origin
looking along +x with +z up (``looking_along_x``). In the OpenCV camera frame
(x right, y down, z forward) that camera sees world +y on the left and world +z
at the top, so a point (X, Y, Z) projects to u = cx − f·Y/X, v = cy − f·Z/X,
and its z-depth is X.
"""

from __future__ import annotations

import copy
import struct
from pathlib import Path

import numpy as np

from mine_o3d.core.types import Scene, SceneObject
from mine_o3d.run.pipeline import run  # noqa: F401 - the library entry point; tests that make a dataset import it here
from mine_o3d.scene.primitives import box

TINY = {
    "version": 1,
    "seed": 3,
    "variations": 1,
    "camera": {"width": 128, "height": 96, "hfov_deg": 90, "max_depth_m": 60, "depth_scale": 1000},
    "tunnel": {
        "centreline": [[0, 0, 0], [12, 0, 0], [24, 3, 0.5], [34, 8, 1.0]],
        "profile": {"shape": "arched", "width": 5.0, "height": 4.5, "wall_height": 3.0},
        "sample_spacing": 0.25,
    },
    "objects": [
        {"class": "pipe", "count": 2, "size": {"length": [10, 20]}},
        {"class": "valve", "count": 2},
        {"class": "ladder", "count": 1},
        {"class": "induction_motor", "count": 1},
        {"class": "heat_exchanger", "count": 1},
        {"class": "centrifugal_pump", "count": 1},
    ],
    "trajectory": {"frames": 6, "fps": 1.0, "speed_mps": 1.2, "start_station": 1.0},
}


def tree_bytes(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` by relative path, but dataset.json (it holds the seconds per stage)."""
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(Path(root).rglob("*")) if p.is_file() and p.name != "dataset.json"}


def tiny_config(frames: int, **trajectory) -> dict:
    """A fresh copy of TINY walking ``frames`` frames (other trajectory keys as given)."""
    cfg = copy.deepcopy(TINY)
    cfg["trajectory"].update(frames=frames, **trajectory)
    return cfg


def stl_box(size) -> bytes:
    """A binary STL of an axis-aligned box of ``size`` (file units), standing on z = 0."""
    m = box(tuple(s / 2 for s in size))
    v = m.vertices + [0.0, 0.0, size[2] / 2]
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0) for a, b, c in m.triangles)
    return b"\0" * 80 + struct.pack("<I", len(m.triangles)) + body


# columns of the camera-to-world rotation: camera x right = world −y,
# camera y down = world −z, camera z forward = world +x
ROTATION_LOOKING_ALONG_X = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

# Centrelines that have broken spline frames elsewhere: repeated and
# near-repeated points, straight lines, vertical shafts, two points, a helix,
# and 10 km of tunnel far from any origin.
CENTRELINES = {
    "duplicates": [[0, 0, 0], [0, 0, 0], [10, 0, 0], [10, 0, 1e-7], [20, 5, 0]],
    "collinear": [[0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0], [40, 0, 0]],
    "vertical_shaft": [[0, 0, 0], [0, 0, -20], [0, 0, -40], [0, 0, -60]],
    "shaft_from_drive": [[0, 0, 0], [20, 0, 0], [28, 0, -6], [30, 0, -20], [30, 0, -40]],
    "two_points": [[0, 0, 0], [7, 3, 1]],
    "helix": [[15 * np.cos(a), 15 * np.sin(a), 5 * a / (2 * np.pi)] for a in np.linspace(0, 4 * np.pi, 17)],
    "ten_km": [[k * 1000.0, 300.0 * np.sin(k), 2.0 * k] for k in range(11)],
}

# a 180° turn whose radius (≈ 2.6 m) is about half the 5 m profile's width
HAIRPIN = [[0, 0, 0], [20, 0, 0], [22.6, 2.6, 0], [20, 5.2, 0], [0, 5.2, 0]]


def looking_along_x(position=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) world_from_camera of a camera at ``position`` looking along +x, z up."""
    pose = np.eye(4)
    pose[:3, :3] = ROTATION_LOOKING_ALONG_X
    pose[:3, 3] = np.asarray(position, dtype=np.float64)
    return pose


def box_scene(shift=(0.0, 0.0, 0.0), local_frame: bool = True) -> Scene:
    """A wall (id 4, heat exchanger) whose front face is the plane x = 5 facing
    the camera, and a small cube (id 5, valve) whose front face is x = 2.75,
    y ∈ [0.75, 1.25], z ∈ [0.25, 0.75]; both moved by ``shift``.

    ``local_frame=False`` puts the scene's local origin at the world origin, as
    a naïve float32 raycast far from the origin would."""
    shift = np.asarray(shift, dtype=np.float64)
    m = np.eye(4)
    m[:3, 3] = shift
    wall = box((0.5, 8.0, 6.0), (5.5, 0.0, 0.0))
    small = box((0.25, 0.25, 0.25), (3.0, 1.0, 0.5))
    objects = (
        SceneObject(4, "heat_exchanger", "wall", wall.transformed(m)),
        SceneObject(5, "valve", "small", small.transformed(m)),
    )
    origin = np.round(shift) if local_frame else np.zeros(3)
    return Scene("boxes", objects, origin, None, None, 0, 0)


def wall_scene() -> Scene:
    """One wall (id 4, valve) 400 m wide and high whose front face is the plane
    x = 5: from the origin, looking along +x, every ray within 88° of the
    optical axis hits it at z-depth 5."""
    wall = box((0.5, 200.0, 200.0), (5.5, 0.0, 0.0))
    return Scene("wall", (SceneObject(4, "valve", "wall", wall),), np.zeros(3), None, None, 0, 0)


def frame_orthonormality_error(samples) -> float:
    """Largest |F Fᵀ − I| over the (tangent, normal, binormal) frames of
    centreline ``samples``: 0 for exactly orthonormal frames."""
    f = np.stack([samples.tangent, samples.normal, samples.binormal], axis=1)  # (n, 3, 3), rows
    return float(np.abs(f @ f.transpose(0, 2, 1) - np.eye(3)).max())


def frame_determinants(samples) -> np.ndarray:
    """(n,) determinants of the frames of ``samples``: +1 for right-handed ones."""
    return np.linalg.det(np.stack([samples.tangent, samples.normal, samples.binormal], axis=1))


def with_twin_floor(scene: Scene) -> Scene:
    """``scene`` and a second floor (the next instance id) exactly on top of its floor, its triangles in the
    opposite order: every ray that reaches the floor hits both at the same t, an exact tie that Embree gives
    to whichever triangle its BVH visits first (as at a coplanar overlap or the line where two surfaces cross)."""
    import dataclasses

    floor = next(o for o in scene.objects if o.class_name == "floor")
    twin_mesh = dataclasses.replace(floor.mesh, triangles=floor.mesh.triangles[::-1].copy())
    twin = SceneObject(max(o.id for o in scene.objects) + 1, "floor", "floor_twin", twin_mesh)
    return dataclasses.replace(scene, objects=(*scene.objects, twin))


def twin_floor_walk(frames: int = 10) -> dict:
    """TINY at 64×48 with a 3 m view range and 1 m culling stretches, walking 0.8 m per frame: the raycasting
    window moves on every few frames."""
    cfg = tiny_config(frames, fps=1.5)
    cfg["camera"].update(width=64, height=48, max_depth_m=3.0)
    cfg["tunnel"]["cull_segment_m"] = 1.0
    return cfg


class Interrupted:
    """A backend that makes the first ``n`` frames of each variation (rendering RGB if ``rgb``), then is
    interrupted: the staging folder a Ctrl-C leaves, for ``--resume`` tests."""

    processes = 1
    keeps_builds = True  # it makes its frames with the local backend, in this process

    def __init__(self, n: int, rgb: bool = False):
        self.n, self.rgb = n, rgb

    def check(self, cfg):
        pass

    def make(self, job, todo, on_frames, built=None):
        from mine_o3d.run.backends import local

        yield from local.create(1, rgb=self.rgb).make(job, [(v, fs[: self.n]) for v, fs in todo], on_frames, built)
        raise KeyboardInterrupt



def script_module(path: Path):
    """A script of the repository (docs/gen_*.py, assets/make_assets.py) loaded as a module, to call its
    functions."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(Path(path).stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
