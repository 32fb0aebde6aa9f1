"""A mesh file whose size is implausible in its declared units is refused
with every unit that would make it plausible, the one nearest the expected
size first: the catalogue entry's ``size``, else the size range of the
built-in class that uses it, else the middle of ``plausible``."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from mine_o3d.config import ConfigError, load_config

from .helpers import TINY, stl_box


def write_stl(path, size) -> None:
    path.write_bytes(stl_box(size))


def refusal(tmp_path, size, entry: dict, objects: list, classes: list) -> str:
    """The one-line refusal of a trajectory placing ``objects`` from a catalogue of one STL ``entry``."""
    write_stl(tmp_path / "part.stl", size)
    (tmp_path / "cat.yaml").write_text(yaml.safe_dump({"version": 1, "assets": [dict(
        {"name": "part", "file": "part.stl", "units": "m"}, **entry)]}), encoding="utf-8")
    cfg = copy.deepcopy(TINY)
    cfg.update(catalogues=["cat.yaml"], classes=classes, objects=objects)
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(p)
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path / 'part.stl'}: {tmp_path / 'cat.yaml'} assets[0] (part): ") and "\n" not in msg
    return msg


GAUGE = {"name": "gauge", "color": [1, 2, 3]}


def test_a_millimetre_stl_read_as_metres_suggests_mm_nearest_the_entry_size(tmp_path):
    msg = refusal(tmp_path, (82.0, 40.0, 30.0), {"class": "gauge", "size": [0.06, 0.1]},
                  [{"class": "gauge", "count": 1}], [GAUGE])
    assert msg.endswith("measures 82 m across after reading it in m, outside the plausible [0.02, 30] m; the file is "
                        "likely in mm (then 0.082 m, nearest its size [0.06, 0.1] m): set units: mm; also plausible: "
                        "cm (0.82 m), inch (2.08 m)"), msg


def test_without_a_size_the_middle_of_the_plausible_range_orders_the_units(tmp_path):
    msg = refusal(tmp_path, (82.0, 40.0, 30.0), {"class": "gauge"}, [{"class": "gauge", "count": 1}], [GAUGE])
    assert msg.endswith("; the file is likely in cm (then 0.82 m, nearest the middle of the plausible range): set "
                        "units: cm; also plausible: inch (2.08 m), mm (0.082 m)"), msg


def test_a_ladder_drawn_in_inches_suggests_inch_nearest_the_ladder_size_range(tmp_path):
    """100 units tall: 2.54 m in inches, inside the ladder entry's height range [2.2, 3] m; 1 m in cm is nearer
    the plausible range's middle, so the class's range is what puts inch first."""
    entry = {"class": "ladder", "placement": "floor", "anchor": "floor"}
    msg = refusal(tmp_path, (40.0, 8.0, 100.0), entry, [{"class": "ladder", "count": 1, "assets": {"part": 1}}], [])
    assert msg.endswith("measures 100 m across after reading it in m, outside the plausible [0.02, 30] m; the file "
                        "is likely in inch (then 2.54 m, nearest the ladder size objects[0].size.height [2.2, 3] m): "
                        "set units: inch; also plausible: cm (1 m), mm (0.1 m)"), msg


def test_only_the_plausible_units_are_listed(tmp_path):
    msg = refusal(tmp_path, (5000.0, 800.0, 1200.0), {"class": "gauge"}, [{"class": "gauge", "count": 1}], [GAUGE])
    assert msg.endswith("the file is likely in mm (then 5 m, nearest the middle of the plausible range): set units: "
                        "mm"), msg  # cm (50 m) and inch (127 m) are not plausible
    msg = refusal(tmp_path, (1e6, 1.0, 1.0), {"class": "gauge"}, [{"class": "gauge", "count": 1}], [GAUGE])
    assert msg.endswith("outside the plausible [0.02, 30] m; fix units or the plausible range"), msg


def test_the_stl_of_the_first_test_loads_in_millimetres(tmp_path):
    """The suggestion is right: with ``units: mm`` the same file loads at 82 mm."""
    write_stl(tmp_path / "part.stl", (82.0, 40.0, 30.0))
    (tmp_path / "cat.yaml").write_text(yaml.safe_dump({"version": 1, "assets": [
        {"name": "part", "file": "part.stl", "class": "gauge", "units": "mm"}]}), encoding="utf-8")
    cfg = copy.deepcopy(TINY)
    cfg.update(catalogues=["cat.yaml"], classes=[GAUGE], objects=[{"class": "gauge", "count": 1}])
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    mesh = load_config(p).library.assets["part"].mesh
    assert np.allclose(np.ptp(mesh.vertices, axis=0).max(), 0.082)
