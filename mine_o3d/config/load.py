"""YAML file or plain dict → validated Config, with one-line errors that name
the file and the dotted key, e.g. ``objects[2].placement.side``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from ..core.errors import ConfigError
from .base import SUPPORTED_VERSION
from .checks import cross_checks
from .models import Config
from .objects import CLASS_MODELS, OBJECT_TAGS, dotted_key
from .reading import quote, read_yaml


def _model_in(annotation: Any) -> type[BaseModel] | None:
    """The first model class inside an annotation (``X | None``, ``list[X]``, unions)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def allowed_keys(loc: tuple) -> list[str] | None:
    """Keys valid beside the last part of ``loc`` (for unknown-key messages)."""
    model: type[BaseModel] | None = Config
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        if part in OBJECT_TAGS:  # the class tag of an objects[i] entry
            model = OBJECT_TAGS[part]
            continue
        field = model.model_fields.get(part) if model is not None else None
        model = _model_in(field.annotation) if field is not None else None
    if model is None:
        return None
    return sorted(f.alias or n for n, f in model.model_fields.items())


def format_validation_error(path: str, err: ValidationError) -> str:
    errors = err.errors()
    e = errors[0]
    key = dotted_key(tuple(e["loc"]))
    if e["type"] == "extra_forbidden":
        allowed = allowed_keys(tuple(e["loc"]))
        msg = "unknown key" + (f"; expected one of: {', '.join(allowed)}" if allowed else "")
    elif e["type"] == "missing":
        msg = "required key is missing"
    else:
        msg = e["msg"][0].lower() + e["msg"][1:]
        if e["type"] not in ("union_tag_invalid", "value_error"):  # a value error's message quotes the value
            msg += f"; got {quote(e.get('input'))}"
    more = f" (+{len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})" if len(errors) > 1 else ""
    return f"{path}: {key}: {msg}{more}"


def parse_config(data: Any, path: str = "<config>") -> Config:
    """Validate a plain dict (as from ``yaml.safe_load``) into a frozen Config."""
    if data is None:
        raise ConfigError(f"{path}: (top level): the file is empty; start from trajectories/tunnel.yaml")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: (top level): expected a mapping of keys, got {type(data).__name__}")
    if "version" not in data:
        raise ConfigError(f"{path}: version: required key is missing; add 'version: {SUPPORTED_VERSION}' at the top")
    if data["version"] != SUPPORTED_VERSION or isinstance(data["version"], bool):
        raise ConfigError(f"{path}: version: this mine_o3d reads version {SUPPORTED_VERSION}; got "
                          f"{quote(data['version'])}")
    _known_classes(data, path)
    try:
        cfg = Config.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(path, err)) from None
    cross_checks(cfg, path)
    _load_assets(cfg, path)
    return cfg


def _known_classes(data: dict, path: str) -> None:
    """Every objects[i].class is built in or listed under classes: (before the entry's keys are checked
    against a model it does not have)."""
    objects, classes = data.get("objects"), data.get("classes")
    if not isinstance(objects, list):
        return
    added = [c.get("name") for c in classes if isinstance(c, dict)] if isinstance(classes, list) else []
    for i, entry in enumerate(objects):
        name = entry.get("class") if isinstance(entry, dict) else None
        if isinstance(name, str) and name not in CLASS_MODELS and name not in added:
            known = ", ".join(list(CLASS_MODELS) + [str(a) for a in added])
            raise ConfigError(f"{path}: objects[{i}].class: unknown class {quote(name)}; use one of {known}, or add "
                              "it under classes:")


def _load_assets(cfg: Config, path: str) -> None:
    """Read the assets the entries use (once, here: a bad file fails before anything is written)."""
    from ..core.classes import class_table
    from ..library import load_library

    p = Path(path)
    base = p.resolve().parent if p.is_file() else None
    cfg._library = load_library(cfg, base, path, class_table(cfg))


def apply_overrides(data: Any, overrides: dict, path: str) -> None:
    """Set ``{dotted.key: value}`` in the raw data (the CLI's --frames/--seed)."""
    if not isinstance(data, dict):
        return
    for dotted, value in overrides.items():
        node = data
        *parents, leaf = dotted.split(".")
        for k in parents:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{path}: {dotted}: cannot override inside a non-mapping ({k} is not a mapping of "
                                  "keys)")
        node[leaf] = value


def load_config(path: str | Path, overrides: dict | None = None) -> Config:
    """Read and validate a trajectory YAML file.

    overrides : {dotted.key: value} applied to the raw data before validation
    (the CLI's --frames/--seed), so they get the same checks as the file.
    """
    p = Path(path)
    data = read_yaml(p)
    if overrides:
        apply_overrides(data, overrides, str(p))
    return parse_config(data, str(p))


def resolved_dict(cfg: Config) -> dict:
    """The config with every default filled in, as written to the manifest (``lidar`` and ``imu`` only when
    set, ``render`` only with outputs.rgb: a config without them keeps the identity and the manifest it had
    before the keys existed)."""
    data = cfg.model_dump(mode="json", by_alias=True)
    for key in ("lidar", "imu"):
        if data.get(key) is None:
            data.pop(key, None)
    if not cfg.outputs.rgb:  # the engine makes only RGB: a run without it keeps its identity
        data.pop("render", None)
    return data
