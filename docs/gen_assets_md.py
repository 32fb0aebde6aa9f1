"""Regenerate docs/assets.md from the catalogue models: ``python docs/gen_assets_md.py``.

The tables come from mine_o3d/library/catalogue.py's fields (the same table
code as docs/config.md); the prose around them says how the keys act together.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from mine_o3d.library import ACCEPTS, PARAMETRIC
from mine_o3d.library.catalogue import MESH_SUFFIXES, UNITS, AssetEntry, Catalogue

HERE = Path(__file__).resolve().parent
OUT = HERE / "assets.md"


def _config_generator():
    spec = importlib.util.spec_from_file_location("gen_config_md", HERE / "gen_config_md.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def document() -> str:
    accepts = "; ".join(f"`{rule}` classes take {', '.join(f'`{r}`' for r in rules) or 'no files'}"
                        for rule, rules in ACCEPTS.items())
    lines = [
        "# Asset catalogue reference",
        "",
        "An asset catalogue is a YAML file listing mesh files and how each is scaled, turned and placed.",
        "`assets/catalogue.yaml` (the project's own assets, made by `assets/make_assets.py`) is always read;",
        "a trajectory adds catalogues with `catalogues: [my/catalogue.yaml]` (relative to its own folder).",
        "An installed mine_o3d (a wheel) carries `assets/` as `mine_o3d/assets/` and reads it from there.",
        "Generated from `mine_o3d/library/catalogue.py` by `docs/gen_assets_md.py`.",
        "",
        "## How an asset is read",
        "",
        f"- Formats: {', '.join(MESH_SUFFIXES)} (Open3D's model reader). Open3D samples a texture",
        "  as sRGB (linearised) and the dataset's view writes the shaded linear value unencoded: under the",
        "  flat light of the texture test (`FLAT_LIGHT`, unlit) a texel `c` renders as `255 · linear(c)`.",
        "- Materials: a file that names materials of its own (a glTF's primitives name `materials`, an OBJ's",
        "  `mtllib` defines `newmtl`) or has a texture is drawn in them, each part in its material's base",
        "  colour times its base-colour texture, with its roughness and metalness (glTF and GLB: the file's;",
        "  other formats, or an entry that sets `roughness` / `metallic`: the entry's, for every material);",
        "  `randomise` repaints every material alike. A texture the file names that cannot be read is one",
        "  warning line on stderr (naming the file and the texture; `unreadable_textures` in `dataset.json`)",
        "  and its material is drawn in its base colour. Other files (PLY, STL, OFF, a bare OBJ) are painted",
        "  like the class's parametric equipment, the paint box-projected in metres where the file has no UVs.",
        f"- Units: {', '.join(f'`{u}` = {f:g} m' for u, f in UNITS.items())}. After conversion the longest extent",
        "  must lie in `plausible`, or the file is refused with its measured size and every unit that would",
        "  make it plausible, nearest first to the entry's `size` (else to the size range of the built-in class",
        "  whose entry uses it, else to the middle of `plausible`).",
        "- Axes: `up` becomes world up; `front` faces away from the wall (the walkway) or, for `on_pipe`,",
        "  runs along the pipe. The anchor (`anchor`) becomes the origin the placement rule positions.",
        "- Checks: unreadable and empty files, NaN/Inf vertices and out-of-range indices are refused;",
        "  degenerate (repeated corner or zero-area) and duplicate triangles and unreferenced vertices are",
        "  removed; a mesh over `max_triangles` is decimated by quadric decimation (the largest distance from",
        "  an input vertex to the result is recorded as `decimation_error_m` in the object's attributes; a",
        "  textured mesh keeps its texture: each corner of the result takes its UV from the nearest input",
        "  triangle, exact where the input's UVs are linear across the surface) or, with",
        "  `over_budget: refuse`, refused naming the budget.",
        "- Collisions use the bounding box of the placed mesh in its own frame, so meshes need not be",
        "  watertight.",
        "- Paths: `file` (and a trajectory's `catalogues`) are relative; after resolving symlinks they must",
        "  lie inside `assets/`, the catalogue's folder or the trajectory file's folder. Absolute paths and",
        "  `..` escapes are refused; so are a glTF's buffer and image URIs that leave the glTF's folder",
        "  (`data:` URIs are fine) and an OBJ's `mtllib` files and their image maps (`map_Kd` and the",
        "  like) that leave the OBJ's folder. Reading an asset parses it; nothing in it is executed.",
        "- Files are read by Open3D in a reader process of its own (started once per mine_o3d process,",
        "  replaced after a file it cannot read cleanly): a malformed file Open3D's reader crashes on (a PLY",
        "  face naming a vertex that does not exist is a segmentation fault) is one error line like any other.",
        "- Every error names the mesh file, the catalogue and its `assets[j]` entry (and the trajectory key",
        "  that uses it); the run exits with status 2 before anything is written.",
        "",
        "## Using assets from a trajectory",
        "",
        f"An `objects[i]` entry draws each object's asset from `assets: {{name: weight}}`; `{PARAMETRIC}` names",
        "a built-in class's own builder. Without `assets` a built-in class uses only its builder (the",
        "scene is unchanged) and a class added under `classes:` draws every catalogue asset of that class",
        f"with equal weight. An asset's `placement` must suit its class: {accepts}.",
        "",
    ]
    gen = _config_generator()
    return "\n".join(lines + gen.tables(Catalogue, "(catalogue file)") + gen.tables(AssetEntry, "assets[i]"))


if __name__ == "__main__":
    OUT.write_text(document(), encoding="utf-8")
    print(f"wrote {OUT}")
