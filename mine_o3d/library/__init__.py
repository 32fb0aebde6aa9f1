"""Asset files for a run: the catalogues a config may use, and the meshes its
object entries draw from, loaded and checked once when the config is loaded
(so a bad asset is an error before anything is written).

``assets/catalogue.yaml`` is always available; a trajectory adds catalogues
of its own with ``catalogues:``. Only assets named by an entry with
``count > 0`` are read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from ..core.errors import ConfigError
from .catalogue import ASSETS_DIR, BUNDLED_CATALOGUE, AssetEntry, confined, read_catalogue
from .meshfile import LoadedAsset, load_asset

PARAMETRIC = "parametric"  # the name of a built-in class's own builder in an entry's ``assets`` weights
# The asset placement rules each class rule accepts (pipes are parametric only).
ACCEPTS = MappingProxyType({"pipe_run": (), "on_pipe": ("on_pipe",), "ladder": ("floor",), "floor": ("floor",),
                            "wall": ("wall",), "roof": ("roof",), "free": ("free", "floor")})


@dataclass(frozen=True)
class AssetLibrary:
    """The loaded assets a config's entries use, by catalogue name. Equal when the same files were loaded."""

    assets: MappingProxyType = field(compare=False)
    key: tuple = ()  # (name, file, sha256) of every loaded asset

    def manifest(self) -> list[dict]:
        """What ``dataset.json`` records of each loaded asset: its file, its bytes' digest, its repairs."""
        return [{"name": n, "file": a.file, "class": a.entry.cls, **a.report} for n, a in sorted(self.assets.items())]


@dataclass(frozen=True)
class _Listed:
    entry: AssetEntry
    path: Path  # resolved mesh file
    where: str  # "FILE: CATALOGUE assets[j] (name)"


def _catalogues(cfg, base: Path | None, cfg_path: str) -> dict[str, _Listed]:
    """Every catalogue entry the config can see, by name (duplicates refused)."""
    files = [(BUNDLED_CATALOGUE, "assets/catalogue.yaml")]
    roots = (base,) if base is not None else ()
    for i, text in enumerate(cfg.catalogues):
        key = f"{cfg_path}: catalogues[{i}]"
        if base is None:
            raise ConfigError(f"{key}: a config given as data has no folder to resolve {text!r} against; load it "
                              "from a file")
        files.append((confined(text, roots + (ASSETS_DIR,), key), key))
    listed: dict[str, _Listed] = {}
    for path, key in files:
        if not path.is_file() and path == BUNDLED_CATALOGUE:
            continue
        cat = read_catalogue(path, key)
        for j, entry in enumerate(cat.assets):
            where_key = f"{path}: assets[{j}]"
            if entry.name in listed:
                raise ConfigError(f"{where_key}.name: {entry.name!r} is already listed by {listed[entry.name].where}; "
                                  "rename one")
            mesh = confined(entry.file, (path.parent, ASSETS_DIR) + roots, f"{where_key}.file")
            listed[entry.name] = _Listed(entry, mesh, f"{mesh}: {path} assets[{j}] ({entry.name})")
    return listed


def entry_weights(entry, listed: dict[str, _Listed]) -> dict[str, float] | None:
    """An object entry's asset weights: as given, or (a class with no builder) every catalogue asset of the
    class, equally; None = the class's parametric builder only."""
    if entry.assets is not None:
        return dict(entry.assets)
    if getattr(entry, "is_builtin", True):
        return None
    return {n: 1.0 for n in sorted(listed) if listed[n].entry.cls == entry.cls}


def _check_use(key: str, name: str, entry, listed: dict[str, _Listed], rule: str, builtin: bool) -> None:
    if name == PARAMETRIC:
        if not builtin:
            raise ConfigError(f"{key}: {entry.cls!r} has no parametric builder; name catalogue assets")
        return
    if name not in listed:
        raise ConfigError(f"{key}: no asset {name!r} in the catalogues; known: {', '.join(sorted(listed)) or 'none'}")
    a = listed[name].entry
    if a.cls != entry.cls:
        raise ConfigError(f"{key}: asset {name!r} is a {a.cls}, not a {entry.cls}; choose an asset of this class")
    if a.placement not in ACCEPTS[rule]:
        raise ConfigError(f"{key}: asset {name!r} is placed by the {a.placement!r} rule, and a {entry.cls} entry "
                          f"takes {' or '.join(ACCEPTS[rule]) or 'no asset files (parametric only)'}")


def class_size(entry, i: int) -> tuple[list[float], str] | None:
    """The size range an objects[i] entry of a built-in class draws its objects from (the one of its size keys
    that reaches furthest: a ladder's height, a motor's length) and its key; None for an added class."""
    size = getattr(entry, "size", None)
    if size is None:
        return None
    key, r = max(size.model_dump().items(), key=lambda kv: kv[1][1])
    return r, f"the {entry.cls} size objects[{i}].size.{key} [{r[0]:g}, {r[1]:g}] m"


def load_library(cfg, base: Path | None, cfg_path: str, table) -> AssetLibrary:
    """Load every asset that an entry with ``count > 0`` may draw; errors name the file and the key."""
    listed = _catalogues(cfg, base, cfg_path)
    loaded: dict[str, LoadedAsset] = {}
    for i, entry in enumerate(cfg.objects):
        weights = entry_weights(entry, listed)
        if entry.count == 0 or weights is None:
            continue
        info = table.by_name[entry.cls]
        if not weights:
            raise ConfigError(f"{cfg_path}: objects[{i}].assets: no catalogue asset has class {entry.cls!r}; add one "
                              "to a catalogue or name assets")
        for name in weights:
            _check_use(f"{cfg_path}: objects[{i}].assets.{name}", name, entry, listed, info.rule,
                       info.builder is not None)
            if name != PARAMETRIC and name not in loaded:
                it = listed[name]
                loaded[name] = load_asset(it.path, it.entry, it.where, class_size(entry, i))
    key = tuple((n, a.file, a.report["sha256"]) for n, a in sorted(loaded.items()))
    return AssetLibrary(MappingProxyType(loaded), key)
