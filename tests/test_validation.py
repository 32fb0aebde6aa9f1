"""bench/validation.py's datasets: the kilian2024 preset is Kilian et al.'s dataset (329 RGB frames of 256×256,
six built-in classes, nothing else) and every variant the experiments walk is a valid config."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from mine_o3d.config import load_config, parse_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import validation  # noqa: E402


def test_kilian2024_is_the_sources_dataset():
    cfg = load_config(ROOT / "trajectories" / "kilian2024.yaml")
    assert cfg.variations * cfg.trajectory.frames == 329 and cfg.variations > 1
    assert (cfg.camera.width, cfg.camera.height) == (256, 256) and list(cfg.camera.grid) == [256, 256]
    assert cfg.outputs.rgb and cfg.outputs.coco and cfg.outputs.panoptic
    assert cfg.builtin_classes == "all" and not cfg.classes
    assert {o.cls for o in cfg.objects} == set(validation.CLASSES)


def test_variant_sets_and_deletes_dotted_keys():
    base = {"a": {"b": 1, "c": 2}, "d": 3}
    v = validation.variant(base, {"a.b": 5, "a.c": None, "e.f": 6})
    assert v == {"a": {"b": 5}, "d": 3, "e": {"f": 6}} and base == {"a": {"b": 1, "c": 2}, "d": 3}


@pytest.mark.parametrize("name", ["plain", "noclutter", "x10", *validation.test_sets(validation.preset())])
def test_every_variant_the_experiments_walk_is_valid(name):
    base = validation.preset()
    changes = {"plain": validation.PLAIN, "noclutter": {"clutter": []}, "x10": {"variations": 70}}.get(name)
    if changes is None:
        changes = {**validation.TEST_FRAMES, **validation.test_sets(base)[name]}
    cfg = parse_config(validation.variant(base, changes), name)
    assert (cfg.camera.width, cfg.camera.height) == (256, 256)
    if name == "plain":
        assert not cfg.clutter and cfg.tunnel.rock.amplitude_m == 0 and cfg.lighting.dim_probability == 0
    if name == "rectangular profile":
        assert cfg.tunnel.profile.shape == "rectangular"
    if name in validation.test_sets(base):
        assert cfg.variations * cfg.trajectory.frames == 48 and cfg.seed not in (base["seed"],)
