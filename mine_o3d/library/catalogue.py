"""The asset catalogue: one YAML file listing mesh files and how to use them
(docs/assets.md is generated from these models), and the rule that confines
every path a catalogue or trajectory names to the folders it may read.

A catalogue is data: it is read with the bounded safe YAML reader, its paths
are resolved (symlinks included) and must stay inside ``assets/``, the
catalogue's own folder or the trajectory file's folder; nothing it names is
ever executed.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..config.base import bounded_range
from ..config.objects import dotted_key
from ..config.reading import read_yaml
from ..core.errors import ConfigError


def _bundled_assets() -> Path:
    """The project's own assets: inside the installed package (a wheel carries them as mine_o3d/assets/,
    see setup.py), else the checkout's top-level assets/ folder."""
    package = Path(__file__).resolve().parents[1]
    return package / "assets" if (package / "assets").is_dir() else package.parent / "assets"


ASSETS_DIR = _bundled_assets()
BUNDLED_CATALOGUE = ASSETS_DIR / "catalogue.yaml"
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".gltf", ".glb")
UNITS = MappingProxyType({"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254})
Axis = Literal["+x", "-x", "+y", "-y", "+z", "-z"]
Name = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,47}$")]
Range = bounded_range(0.0, 1e4, lo_open=True)  # [min, max], each above 0 and at most 10 km


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False, populate_by_name=True)


class AssetEntry(_Strict):
    """One mesh file of the catalogue and how it is scaled, turned and placed."""

    name: Name = Field(description="catalogue name of the asset (lower case, digits, _), unique across catalogues")
    file: str = Field(description="mesh file relative to the catalogue's folder: OBJ, STL, PLY, OFF, glTF or GLB")
    cls: Name = Field(alias="class", description="class the asset belongs to (a built-in class or one a trajectory "
                                                 "adds)")
    units: Literal["m", "cm", "mm", "inch"] = Field("m", description="length unit of the file's coordinates")
    up: Axis = Field("+z", description="file axis that points up (world +z once placed)")
    front: Axis = Field("-y", description="file axis the equipment's front faces (away from the wall it stands "
                                          "beside; along the pipe for on_pipe)")
    anchor: Literal["floor", "wall", "pipe_axis", "roof", "centre"] = Field(
        "floor", description="point placed by the rule: lowest point (floor), back face (wall), the file's origin on "
                             "the pipe axis (pipe_axis), highest point (roof) or the bounding-box centre (centre)")
    placement: Literal["floor", "wall", "on_pipe", "roof", "free"] = Field(
        "floor", description="placement rule: on the floor beside a wall, on a wall, on a pipe, hung from the roof, "
                             "or free on the floor across the opening")
    size: Range | None = Field(None, description="[min, max] longest extent once placed, metres; null = the file's "
                                                 "size × scale")
    scale: Range = Field([1.0, 1.0], description="[min, max] factor on the converted size (unitless), drawn per object")
    plausible: Range = Field([0.02, 30.0], description="[min, max] longest extent after unit conversion, metres; "
                                                       "outside it the file is refused (wrong units)")
    clearance: float = Field(0.05, ge=0, le=5, description="minimum gap to other solids, metres")
    max_triangles: int = Field(500_000, ge=4, le=50_000_000, description="triangle budget (count): a larger mesh is "
                                                                         "decimated or refused")
    over_budget: Literal["decimate", "refuse"] = Field("decimate", description="what a mesh over max_triangles gets: "
                                                                               "quadric decimation to the budget, or "
                                                                               "an error")
    roughness: float = Field(0.6, ge=0, le=1, description="PBR roughness (0–1) of its file's materials (a glTF "
                                                          "or GLB keeps its own unless this is given)")
    metallic: float = Field(0.2, ge=0, le=1, description="PBR metalness (0–1) of its file's materials (a glTF or "
                                                         "GLB keeps its own unless this is given)")


class Catalogue(_Strict):
    """An asset catalogue file."""

    version: Literal[1] = Field(description="catalogue format version; this mine_o3d reads 1")
    assets: list[AssetEntry] = Field([], description="the assets, each a mesh file (see assets[i])")


def confined(path_text: str, roots: tuple[Path, ...], what: str) -> Path:
    """``path_text`` (relative) resolved against the first root, refused unless the resolved path (symlinks
    followed) lies inside one of ``roots``. ``what`` names the file and key for the message."""
    p = Path(path_text)
    if p.is_absolute() or path_text.startswith("~"):
        raise ConfigError(f"{what}: {path_text!r} is an absolute path; give it relative to {roots[0]}")
    resolved = (roots[0] / p).resolve()
    allowed = list(dict.fromkeys(r.resolve() for r in roots))  # each folder once, in order
    if not any(resolved == r or r in resolved.parents for r in allowed):
        raise ConfigError(f"{what}: {path_text!r} resolves to {resolved}, outside the folders assets may come from "
                          f"({', '.join(str(r) for r in allowed)}); move the file inside one of them")
    return resolved


def read_catalogue(path: Path, key: str) -> Catalogue:
    """Read and validate one catalogue file; errors name the file and the dotted key."""
    data = read_yaml(path)
    try:
        return Catalogue.model_validate(data)
    except ValidationError as err:
        e = err.errors()[0]
        raise ConfigError(f"{path}: {dotted_key(tuple(e['loc']))}: {e['msg'][0].lower() + e['msg'][1:]} "
                          f"(catalogue named by {key})") from None
