"""Shared fixtures: a tiny but complete config (all six classes, short tunnel)
and the dataset it makes, built once for the whole test session.

Every test that renders uses TINY's image size: Open3D allows one offscreen
renderer per process, and its size is fixed when it starts."""

from __future__ import annotations

import copy
import shutil

import pytest
import yaml

from mine_o3d.config import parse_config
from mine_o3d.pipeline import run  # the library entry point; tests that make a dataset import it from here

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


def tiny_config(frames: int, **trajectory) -> dict:
    """A fresh copy of TINY walking ``frames`` frames (other trajectory keys as given)."""
    cfg = copy.deepcopy(TINY)
    cfg["trajectory"].update(frames=frames, **trajectory)
    return cfg


@pytest.fixture
def tiny_dict():
    return copy.deepcopy(TINY)


@pytest.fixture
def write_cfg(tmp_path):
    def _write(data, name="tiny.yaml"):
        p = tmp_path / name
        p.write_text(yaml.safe_dump(data), encoding="utf-8")
        return p

    return _write


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """The dataset of TINY (6 frames, labels and depth, COCO, panoptic, meshes).

    Shared read-only by every test that only reads a dataset: a test that
    writes into one asks for ``tiny_dataset_copy`` instead."""
    out = tmp_path_factory.mktemp("tiny") / "out"
    run(parse_config(copy.deepcopy(TINY)), out)
    return out


@pytest.fixture
def tiny_dataset_copy(tiny_dataset, tmp_path):
    """A private copy of ``tiny_dataset`` that the test may change."""
    return shutil.copytree(tiny_dataset, tmp_path / "out")
