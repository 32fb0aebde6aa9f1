"""The public API: the names `import mine_o3d` promises to users.

A change that exports, renames or drops a public name updates PUBLIC_NAMES
below in the same commit (one line a module), so that the API never changes
by accident."""

import importlib
import re
from pathlib import Path

import pytest

import mine_o3d

PUBLIC_NAMES = {
    "__version__",
    "Config", "load_config", "parse_config",  # mine_o3d.config
    "MineO3DError", "ConfigError", "GeometryError", "PlacementError", "OutputError",
    "RunStopped",  # mine_o3d.core.errors
    "Variation", "build_variation", "intrinsics_of",  # mine_o3d.scene.variation
}


def test_all_is_exactly_the_pinned_public_names():
    assert len(mine_o3d.__all__) == len(set(mine_o3d.__all__)), "a name is listed twice in mine_o3d.__all__"
    assert set(mine_o3d.__all__) == PUBLIC_NAMES


def test_every_public_name_is_importable():
    namespace: dict = {}
    exec("from mine_o3d import *", namespace)  # what a user's star import gets
    assert set(namespace) - {"__builtins__"} == PUBLIC_NAMES


@pytest.mark.parametrize("name", sorted(PUBLIC_NAMES - {"__version__"}))
def test_public_names_are_defined_in_mine_o3d(name):
    obj = getattr(mine_o3d, name)
    # defined in one of our modules, not re-exported from a dependency
    assert obj.__module__.startswith("mine_o3d.")
    assert getattr(importlib.import_module(obj.__module__), name) is obj


def test_version_is_the_one_in_pyproject():
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8")
    assert re.search(r'^version = "([^"]+)"$', text, re.M).group(1) == mine_o3d.__version__
