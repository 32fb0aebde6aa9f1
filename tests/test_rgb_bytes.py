"""RGB repeats byte for byte from one process to the next, imported meshes
without UVs included: Open3D's renderer reads UVs for every mesh it draws and,
for a mesh without them, reads memory nobody wrote (the texture was sampled at
values that changed from run to run). Each walk runs in a process of its own,
as two runs of ``python -m mine_o3d.walk`` do."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from .helpers import TINY

ROOT = Path(__file__).resolve().parents[1]


def _walk_with_assets() -> dict:
    """TINY's tunnel with bundled meshes that have no UVs: OBJ pumps in view, PLY valves on the pipes."""
    cfg = copy.deepcopy(TINY)
    cfg["objects"] = [
        {"class": "pipe", "count": 2, "size": {"length": [12, 20]}},
        {"class": "valve", "count": 2, "assets": {"butterfly_valve": 1}},
        {"class": "centrifugal_pump", "count": 2, "assets": {"split_case_pump": 1}, "placement": {"station": [3, 7]}},
    ]
    cfg["trajectory"].update(frames=2, fps=2.0)
    cfg["outputs"] = {"rgb": True, "jpeg_quality": 0, "coco": False, "panoptic": False, "meshes": False}
    return cfg


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != "dataset.json"}  # it holds the seconds


@pytest.mark.slow  # two processes that each import Open3D twice (the run and its asset reader): ~10-25 s
def test_two_runs_with_imported_meshes_give_the_same_rgb_bytes(tmp_path):
    """Two walks at once, each a ``python -m mine_o3d.walk`` of its own: every file the same bytes; the
    imported pumps (every pump here is the UV-less OBJ) cover a good share of every picture."""
    traj = tmp_path / "walk.yaml"
    traj.write_text(yaml.safe_dump(_walk_with_assets()), encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    runs = [subprocess.Popen([sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(traj), "--out",
                              str(tmp_path / name), "--no-progress", "--no-stats"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env) for name in ("one", "two")]
    for proc in runs:
        _, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, err[-2000:]
    one, two = _tree(tmp_path / "one"), _tree(tmp_path / "two")
    rgb = sorted(k for k in one if "/rgb/" in k)
    assert len(rgb) == 2 and one.keys() == two.keys()
    differ = [k for k in one if one[k] != two[k]]
    assert differ == [], differ
    classes = json.loads((tmp_path / "one" / "dataset.json").read_text(encoding="utf-8"))["classes"]
    pump = next(c["id"] for c in classes if c["name"] == "centrifugal_pump")
    for k in rgb:
        cls = cv2.imdecode(np.frombuffer(one[k.replace("/rgb/", "/classes/")], np.uint8), cv2.IMREAD_UNCHANGED)
        assert (cls == pump).mean() > 0.05, k


def test_a_mesh_without_uvs_is_given_box_projected_ones_the_same_for_every_part():
    """Open3D gets UVs for every mesh the renderer draws: a box without UVs gets each face's own two
    coordinates in metres from the box's corner, and a part of it the UVs of the same triangles whole."""
    from mine_o3d.core.o3d_convert import legacy_mesh
    from mine_o3d.core.types import Mesh
    from mine_o3d.scene.primitives import box

    b = box((0.5, 1.0, 1.5), (10.0, 20.0, 30.0))
    bare = Mesh(b.vertices, b.triangles)
    uv = np.asarray(legacy_mesh(bare, np.array([10.0, 20.0, 30.0]), uvs=True).triangle_uvs).reshape(-1, 3, 2)
    corners = bare.vertices[bare.triangles] - bare.vertices.min(0)  # (12, 3, 3)
    for tri, axis in zip(range(12), np.repeat([0, 0, 1, 1, 2, 2], 2)):
        keep = [(axis + 1) % 3, (axis + 2) % 3]  # the next two axes, in turn
        assert {tuple(r) for r in uv[tri]} == {tuple(r) for r in corners[tri][:, keep]}  # the face's own plane
    part = np.asarray(legacy_mesh(bare, triangles=np.array([3, 7]), uvs=True).triangle_uvs).reshape(-1, 3, 2)
    assert np.array_equal(part, uv[[3, 7]])
    assert uv.min() == 0.0 and np.isclose(uv.max(), 3.0)
