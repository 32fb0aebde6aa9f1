"""The walkway kept clear along the walk: ``trajectory.walkway_half_width_m``
plus the head sway either side of the walk's line, up to eye height + bob +
0.25 m. Its default leaves the run's identity and every placement as they
were; a wider one keeps the floor equipment out of it; a placement that fails
on it is told its size and key."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from mine_o3d.config import parse_config, resolved_dict
from mine_o3d.core.errors import PlacementError
from mine_o3d.run.pipeline import config_key
from mine_o3d.scene.build import build_scene

from .helpers import TINY

STRAIGHT = [[0, 0, 0], [30, 0, 0]]  # along +x: the walk's line is y = lateral_offset
FLOOR = ("ladder", "induction_motor", "heat_exchanger", "centrifugal_pump")


def config(**trajectory) -> dict:
    d = copy.deepcopy(TINY)
    d["tunnel"]["centreline"] = STRAIGHT
    d["trajectory"].update(trajectory)
    return d


def test_the_default_walkway_keeps_the_identity_and_the_scene():
    default, explicit = parse_config(config()), parse_config(config(walkway_half_width_m=0.35))
    assert "walkway_half_width_m" not in resolved_dict(default)["trajectory"]  # dataset.json as before the key
    assert config_key(default) == config_key(explicit)
    assert resolved_dict(parse_config(config(walkway_half_width_m=0.5)))["trajectory"]["walkway_half_width_m"] == 0.5
    a, b = build_scene(default), build_scene(explicit)
    assert [o.name for o in a.objects] == [o.name for o in b.objects]
    assert all(np.array_equal(x.mesh.vertices, y.mesh.vertices) for x, y in zip(a.objects, b.objects))


def nearest(scene, offset: float, top: float) -> dict[str, float]:
    """Each floor object's least distance across the tunnel from the walk's line, below ``top``."""
    out = {}
    for o in scene.objects:
        if o.class_name in FLOOR:
            v = o.mesh.vertices
            out[o.name] = float(np.abs(v[v[:, 2] < top - 1e-6, 1] - offset).min())
    return out


@pytest.mark.parametrize("half,offset", [(0.35, 0.0), (1.5, 0.0), (1.0, -0.5)])
def test_floor_equipment_stays_out_of_the_walkway(half, offset):
    cfg = parse_config(config(walkway_half_width_m=half, lateral_offset=offset))
    reach = half + cfg.trajectory.step.bob_lateral_m
    top = cfg.trajectory.eye_height + cfg.trajectory.step.bob_vertical_m + 0.25  # the walkway's height
    got = nearest(build_scene(cfg), offset, top)
    assert len(got) == 4 and min(got.values()) >= reach - 1e-6, (got, reach)
    if half != 0.35:  # the default walkway would have let one in: the key is what kept it out
        before = nearest(build_scene(parse_config(config(lateral_offset=offset))), offset, top)
        assert min(before.values()) < reach, before


def test_a_placement_failing_on_the_walkway_names_its_width_and_key():
    d = config(walkway_half_width_m=2.0)
    with pytest.raises(PlacementError) as info:
        build_scene(parse_config(d))
    msg = str(info.value)
    assert "failed the rule 'no overlap with the walkway' (±2.015 m either side of the walk's line and 1.92 m high: " \
           "trajectory.walkway_half_width_m 2 + step.bob_lateral_m 0.015); lower count, widen placement.station, " \
           "shrink size or narrow the walkway" in msg, msg
    d = config(step={"bob_lateral_m": 0.02})
    d["objects"] = [{"class": "induction_motor", "count": 1, "size": {"length": [1.0, 1.0], "diameter": [2.0, 2.0]}}]
    with pytest.raises(PlacementError) as info:
        build_scene(parse_config(d))
    assert str(info.value).startswith("objects[0] #1: could not place a induction_motor in 200 tries; ")
    assert "'no overlap with the walkway' (±0.37 m either side of the walk's line and 1.92 m high: " \
           "trajectory.walkway_half_width_m 0.35 + step.bob_lateral_m 0.02)" in str(info.value), str(info.value)


def test_other_rules_keep_their_line():
    d = config()
    d["objects"] = [{"class": "heat_exchanger", "count": 1, "size": {"length": [40.0, 40.0]}}]
    with pytest.raises(PlacementError) as info:
        build_scene(parse_config(d))
    assert str(info.value).endswith("failed the rule 'stays inside the tunnel'; lower count, widen placement.station "
                                    "or shrink size"), str(info.value)
