"""Every [min, max] range key of the config and catalogue models refuses a
reversed range through the real loader. The keys are found by walking the
models, so a range key added later is tried without touching this file, and a
pair of numbers that is not of the shared range type fails the walk."""

from __future__ import annotations

import copy
import types
import typing

import pytest
import yaml
from annotated_types import MaxLen, MinLen
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from mine_o3d.config import load_config
from mine_o3d.config.base import RangeBounds
from mine_o3d.config.models import Config
from mine_o3d.core.errors import ConfigError
from mine_o3d.library.catalogue import AssetEntry, Catalogue

from .helpers import TINY

# Keys a list entry must have before its other keys are checked (per model), so each tried entry is valid
# but for the one reversed range.
REQUIRED = {"ClutterEntry": {"kind": "rails"}, "ClassEntry": {"name": "thing", "color": [1, 2, 3]},
            "AssetObject": {"class": "thing"}, "AssetEntry": {"name": "thing", "file": "thing.obj", "class": "thing"}}


def _metadata(annotation, outer: list) -> tuple[typing.Any, list]:
    """(the type inside Annotated layers, every metadata object on the way, FieldInfo's included)."""
    meta = list(outer)
    while typing.get_origin(annotation) is typing.Annotated:
        annotation, *more = typing.get_args(annotation)
        for m in more:
            meta += [m, *m.metadata] if isinstance(m, FieldInfo) else [m]
    return annotation, meta


def _is_number(annotation) -> bool:
    return _metadata(annotation, [])[0] in (float, int)


def _walk(model: type[BaseModel], path: tuple) -> typing.Iterator[tuple[tuple, RangeBounds | None]]:
    """(path, bounds) of every pair of numbers under ``model``: path is ((key, model | index), ...) from the
    root, bounds the RangeBounds its type carries (None: a pair outside the shared range type)."""
    for name, field in model.model_fields.items():
        yield from _in(field.annotation, field.metadata, path + ((field.alias or name, model),))


def _in(annotation, outer: list, path: tuple):
    annotation, meta = _metadata(annotation, outer)
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        for a in args:
            if a is not type(None):
                yield from _in(a, meta if len(args) == 2 else [], path)
    elif isinstance(annotation, type) and issubclass(annotation, BaseModel):
        yield from _walk(annotation, path)
    elif origin is list:
        item = args[0]
        pair = any(isinstance(m, MinLen) and m.min_length == 2 for m in meta) and \
            any(isinstance(m, MaxLen) and m.max_length == 2 for m in meta)
        if _is_number(item) and pair:
            yield path, next((m for m in meta if isinstance(m, RangeBounds)), None)
        elif not _is_number(item):
            yield from _in(item, [], path + (0,))


def _tree(path: tuple, value) -> dict:
    """The nested YAML mapping that sets ``path`` (as from _walk) to ``value``; list entries get the keys their
    model requires and, for an objects[i] entry, its class."""
    key, model = path[0]
    if len(path) == 1:
        return {key: value}
    if path[1] == 0:
        entry_model = path[2][1]
        entry = copy.deepcopy(REQUIRED.get(entry_model.__name__, {}))
        if "cls" in entry_model.model_fields and "class" not in entry:
            entry["class"] = typing.get_args(entry_model.model_fields["cls"].annotation)[0]
        return {key: [_merge(entry, _tree(path[2:], value))]}
    return {key: _tree(path[1:], value)}


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(out.get(k), dict) and isinstance(v, dict) else v
    return out


def _dotted(path: tuple) -> str:
    out = ""
    for part in path:
        out += "[0]" if part == 0 else ("." if out else "") + part[0]
    return out


def _reversed(bounds: RangeBounds) -> tuple[list[float], list[float]]:
    assert bounds is not None, "a pair of numbers outside bounded_range"
    lo, hi = bounds.lo + 0.25 * (bounds.hi - bounds.lo), bounds.lo + 0.75 * (bounds.hi - bounds.lo)
    return [lo, hi], [hi, lo]


NOT_RANGES = {"camera.grid"}  # [columns, rows] of the ray grid: a size, not a range
CONFIG_KEYS = [(p, b) for p, b in _walk(Config, ()) if _dotted(p) not in NOT_RANGES]
CATALOGUE_KEYS = list(_walk(Catalogue, ()))


def test_the_walk_finds_every_range_key_and_each_is_of_the_shared_type():
    found = {_dotted(p) for p, _ in CONFIG_KEYS + CATALOGUE_KEYS}
    for key in ("objects[0].size.diameter", "objects[0].placement.station", "clutter[0].length",
                "lighting.lamp_kelvin", "randomise.paint_value", "tunnel.rock.shotcrete.section_m",
                "lidar.vertical_fov_deg", "assets[0].size", "assets[0].scale", "assets[0].plausible"):
        assert key in found, key
    assert NOT_RANGES <= {_dotted(p) for p, _ in _walk(Config, ())}
    assert len(CONFIG_KEYS) >= 40 and len(CATALOGUE_KEYS) == 3
    untyped = [_dotted(p) for p, b in CONFIG_KEYS + CATALOGUE_KEYS if b is None]
    assert not untyped, f"pairs of numbers outside bounded_range (no reversed-range check): {untyped}"


@pytest.mark.parametrize("path,bounds", CONFIG_KEYS, ids=[_dotted(p) for p, _ in CONFIG_KEYS])
def test_a_reversed_config_range_is_refused_naming_the_file_and_key(tmp_path, path, bounds):
    ordered, backwards = _reversed(bounds)
    base = {"version": 1, "tunnel": copy.deepcopy(TINY["tunnel"]), "classes": [REQUIRED["ClassEntry"]]}
    Config.model_validate(_merge(base, _tree(path, ordered)))  # in order, the same value is a valid key
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(_merge(base, _tree(path, backwards))), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(p)
    assert str(info.value) == (f"{p}: {_dotted(path)}: value error, range must be [min, max] with min <= max, got "
                               f"{backwards}; swap the two values")


@pytest.mark.parametrize("path,bounds", CATALOGUE_KEYS, ids=[_dotted(p) for p, _ in CATALOGUE_KEYS])
def test_a_reversed_catalogue_range_is_refused_naming_the_catalogue_and_key(tmp_path, path, bounds):
    ordered, backwards = _reversed(bounds)
    AssetEntry.model_validate(_tree(path, ordered)["assets"][0])
    cat = tmp_path / "cat.yaml"
    cat.write_text(yaml.safe_dump(_merge({"version": 1}, _tree(path, backwards))), encoding="utf-8")
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump({"version": 1, "tunnel": TINY["tunnel"], "catalogues": ["cat.yaml"]}),
                 encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(p)
    assert str(info.value) == (f"{cat}: {_dotted(path)}: value error, range must be [min, max] with min <= max, "
                               f"got {backwards}; swap the two values (catalogue named by {p}: catalogues[0])")
