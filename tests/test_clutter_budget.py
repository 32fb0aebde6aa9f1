"""Clutter counts against the object-parts budget as objects do: its rings
and pieces are bounded before anything is built, a config whose clutter takes
the scene over the budget is refused in one line naming ``clutter``, and the
bound holds for what the clutter builds."""

from __future__ import annotations

import copy

import pytest

from mine_o3d.config import ConfigError, parse_config
from mine_o3d.config.checks import MAX_OBJECT_PARTS, TRIANGLES_PER_PART, clutter_parts, object_parts
from mine_o3d.scene.build import build_scene

from .helpers import TINY


def with_clutter(*entries, **top) -> dict:
    d = copy.deepcopy(TINY)
    d.update(clutter=list(entries), **top)
    return d


def refused(data) -> str:
    with pytest.raises(ConfigError) as info:
        parse_config(data)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_clutter_alone_over_the_budget_is_refused():
    msg = refused(with_clutter({"kind": "rock_bolts", "count": 5000}))
    assert msg.startswith("<config>: clutter: the clutter would have up to 1.1e+06 parts (rails and sleepers, cables "
                          "and hangers, duct rings, bolt panels, grates) per variation, the objects "), msg
    assert msg.endswith(f": together over the budget of {MAX_OBJECT_PARTS}; lower the clutter counts or shorten their "
                        "length"), msg


def test_objects_and_clutter_each_under_the_budget_are_refused_together():
    pipes = {"class": "pipe", "count": 1000, "size": {"length": [10.0, 30.0]}}
    objects = with_clutter(objects=[pipes])
    clutter = with_clutter({"kind": "rock_bolts", "count": 4000})
    both = with_clutter({"kind": "rock_bolts", "count": 4000}, objects=[pipes])
    cfg_o, cfg_c = parse_config(objects), parse_config(clutter)  # each alone is accepted
    length = 36.6  # TINY's centreline, about
    assert object_parts(cfg_o, length) < MAX_OBJECT_PARTS and clutter_parts(cfg_c, length) < MAX_OBJECT_PARTS
    assert "clutter: the clutter would have up to 8.8e+05 parts" in refused(both)


def test_the_run_triangle_budget_counts_the_clutter():
    ok = with_clutter(variations=2000)
    parse_config(ok)
    msg = refused(with_clutter({"kind": "rock_bolts", "count": 100}, variations=2000))
    assert msg.startswith("<config>: variations: 2000 variations × "), msg


def test_count_zero_clutter_costs_nothing():
    cfg = parse_config(with_clutter({"kind": "rails", "count": 0, "length": [1e5, 1e5]}))
    assert clutter_parts(cfg, 1e5) == 0


@pytest.mark.parametrize("kind", ["rails", "cables", "duct", "rock_bolts", "grate"])
@pytest.mark.parametrize("length", [8.0, 25.0, 60.0])
def test_the_bound_holds_for_what_the_clutter_builds(kind, length):
    """Built at its longest, a piece has at most TRIANGLES_PER_PART triangles per part counted (the run budget's
    own measure), in a straight empty tunnel a little longer than the run."""
    d = with_clutter({"kind": kind, "count": 2, "length": [length, length]}, objects=[])
    d["tunnel"]["centreline"] = [[0, 0, 0], [length + 5, 0, 0]]
    cfg = parse_config(d)
    pieces = [o for o in build_scene(cfg).objects if o.class_name == "clutter"]
    assert len(pieces) == 2
    if kind in ("rails", "cables", "duct"):
        assert all(o.attributes["to"] - o.attributes["from"] == pytest.approx(length) for o in pieces)
    built = sum(len(o.mesh.triangles) for o in pieces)
    assert built <= TRIANGLES_PER_PART * clutter_parts(cfg, length + 5), (built, clutter_parts(cfg, length + 5))
