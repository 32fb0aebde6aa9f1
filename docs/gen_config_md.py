"""Regenerate docs/config.md from the config models: ``python docs/gen_config_md.py``.

Every table row comes from a model field: its YAML key, type, default and the
field's description (tests/test_config_docs.py fails on a blank one).
"""

from __future__ import annotations

import types
import typing
from pathlib import Path

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from mine_o3d.config import (
    CLASS_MODELS,
    MAX_OBJECT_PARTS,
    MAX_RAYS_PER_FRAME,
    MAX_ROCK_TRIANGLES_PER_M,
    MAX_RUN_PIXELS,
    MAX_RUN_TRIANGLES,
    MAX_SWEEP_RINGS,
    MAX_TUNNEL_TRIANGLES,
    MAX_YAML_BYTES,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    AssetObject,
    ClassEntry,
    ClutterEntry,
    Config,
)

OUT = Path(__file__).resolve().parent / "config.md"


def submodel(annotation) -> type[BaseModel] | None:
    """The model a field holds directly (``camera: CameraConfig``, or ``lidar: LidarConfig | None``), or None."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    optional = typing.get_origin(annotation) in (typing.Union, types.UnionType) and len(args) == 1
    if optional and isinstance(args[0], type) and issubclass(args[0], BaseModel):
        return args[0]
    return None


def type_name(annotation) -> str:
    """A reader's name for a field's type."""
    model = submodel(annotation)
    if model is not None:
        return "mapping" if model is annotation else "mapping or null"
    text = str(annotation)
    if typing.get_origin(annotation) is typing.Literal:
        return " \\| ".join(repr(x) for x in typing.get_args(annotation))
    if "PipeObject" in text:
        return "list of objects"
    if "AssetEntry" in text:
        return "list of assets"
    if "ClutterEntry" in text:
        return "list of clutter entries"
    if "ClassEntry" in text:
        return "list of classes"
    if "dict[" in text:
        return "{name: weight} or null"
    if "list[str]" in text:
        return "list of paths"
    if "MinLen(min_length=4), MaxLen(max_length=4)" in text:
        return "4×4 rows or null"
    if "Literal[16, 32, 64, 128]" in text:
        return "16 \\| 32 \\| 64 \\| 128 or null"
    if "max_length=1024" in text:
        return "list of degrees or null"
    if "ge=-90" in text:
        return "[lowest, highest] or null"
    if "list[typing.Annotated[list[typing.Annotated[float" in text:
        return "list of [r, g, b]"
    if "le=255" in text:
        return "[r, g, b]"
    if "min_length=3" in text:
        return "list of [x, y, z]"
    if "min_length=5" in text:
        return "[k1, k2, p1, p2, k3] or null"
    if "list[float]" in text or "list[typing.Annotated[float" in text:
        return "[min, max] or null" if "None" in text else "[min, max]"
    if "list[" in text:
        return "[cols, rows] or null"
    if "None" in text:
        return f"{typing.get_args(annotation)[0].__name__} or null"
    return annotation.__name__


def default_text(field) -> str:
    if field.default is PydanticUndefined:
        return "required"
    if isinstance(field.default, BaseModel):
        return "(table below)"
    return "null" if field.default is None else str(field.default)


def table(model: type[BaseModel], title: str) -> tuple[list[str], list[tuple[type[BaseModel], str]]]:
    """The lines of one model's table, and the sub-models it holds with their dotted keys."""
    lines = [f"## `{title}`", ""]
    if model.__doc__:
        lines += [" ".join(model.__doc__.split()), ""]
    lines += ["| key | type | default | meaning |", "|---|---|---|---|"]
    nested = []
    prefix = "" if title == "(top level)" else title + "."
    for name, field in model.model_fields.items():
        key = field.alias or name
        lines.append(f"| `{key}` | `{type_name(field.annotation)}` | `{default_text(field)}` | "
                     f"{field.description or ''} |")
        if submodel(field.annotation) is not None:
            nested.append((submodel(field.annotation), prefix + key))
    return lines + [""], nested


def tables(model: type[BaseModel], title: str) -> list[str]:
    """The tables of ``model`` and of every model it holds, depth first."""
    lines, pending = [], [(model, title)]
    while pending:
        sub, t = pending.pop(0)
        body, nested = table(sub, t)
        lines += body
        pending = nested + pending
    return lines


def document() -> str:
    lines = [
        "# Config reference",
        "",
        "Every key of a trajectory YAML, with its default. Unknown keys, wrong types, out-of-range and",
        "non-finite numbers (`.nan`, `.inf`) are errors. Ranges are `[min, max]`.",
        "Generated from `mine_o3d/config/models.py` by `docs/gen_config_md.py`.",
        "",
        "## Limits",
        "",
        "Checked before anything is built or written (one line naming the key, exit status 2):",
        "",
        f"- a trajectory file is at most {MAX_YAML_BYTES} bytes, nests at most {MAX_YAML_DEPTH} levels, expands",
        f"  to at most {MAX_YAML_NODES} nodes through its aliases and has no duplicate key;",
        f"- a tunnel has at most {MAX_SWEEP_RINGS} sweep rings (centreline length / `tunnel.sample_spacing`)",
        f"  and about {MAX_TUNNEL_TRIANGLES} triangles; with `tunnel.rock` on, the rock surface has at most",
        f"  {MAX_ROCK_TRIANGLES_PER_M} triangles per metre of tunnel (2 × profile points × rings per metre at",
        "  `tunnel.rock.spacing_m`);",
        f"- a frame casts at most {MAX_RAYS_PER_FRAME} rays (grid × supersample²);",
        f"- a run writes at most {MAX_RUN_PIXELS:.0e} pixels (frames × variations × the larger of grid and image);",
        f"- a scene variation has at most {MAX_OBJECT_PARTS} object parts (pipe rings, flanges and brackets, ladder",
        "  rungs, one per other object; and the clutter's: the rings and sleepers, hangers or straps of a run,",
        f"  a rock-bolt panel's wires and bolts, a grate's bars), and a run builds at most {MAX_RUN_TRIANGLES:.0e}",
        "  triangles (variations × (tunnel triangles + 40 per object part));",
        "- `outputs.coco` needs an image file for `images[*].file_name` (rgb, panoptic, labels or depth on), and",
        "  with rgb and panoptic off the grid must be the image size (the label or depth map is named);",
        "- `lighting.lamp_spacing_m` has a maximum of at least 2 m.",
        "",
    ]
    pending = [(Config, "(top level)")]
    while pending:
        model, title = pending.pop(0)
        body, nested = table(model, title)
        lines += body
        pending = nested + pending
    lines += ["## `objects[i]` by class", ""]
    models = [(f"objects[i] (class: {n})", m) for n, m in CLASS_MODELS.items()]
    models += [("objects[i] (a class added under classes:)", AssetObject), ("classes[i]", ClassEntry),
               ("clutter[i]", ClutterEntry)]
    for title, model in models:
        pending = [(model, title)]
        while pending:
            sub, title = pending.pop(0)
            body, nested = table(sub, title)
            lines += body
            pending = nested + pending
    return "\n".join(lines)


if __name__ == "__main__":
    OUT.write_text(document(), encoding="utf-8")
    print(f"wrote {OUT}")
