"""Shared fixtures: TINY as a dict, a YAML writer, and TINY's dataset, built
once for the whole test session (TINY itself lives in tests/helpers.py, which
tests import; this module holds fixtures only)."""

from __future__ import annotations

import copy
import shutil

import pytest
import yaml

from mine_o3d.config import parse_config

from .helpers import TINY, run


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """Under pytest-xdist's ``--dist loadgroup`` (``make test``: two worker processes) a module's tests stay in
    one worker, so its module fixtures are built once; a test marked ``xdist_group("ray")`` (it starts a local
    Ray cluster) runs in the one worker that runs them all, since a second cluster started beside a running
    one would join it."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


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
