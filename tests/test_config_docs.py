"""docs/config.md documents every config key, and is what the generator writes."""

import ast
from pathlib import Path

from pydantic import BaseModel

from mine_o3d.config import CLASS_MODELS, Config

from .helpers import script_module

ROOT = Path(__file__).resolve().parents[1]


def all_models():
    seen, todo = [], [Config, *CLASS_MODELS.values()]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.append(m)
        for f in m.model_fields.values():
            if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
                todo.append(f.annotation)
    return seen


def generator():
    return script_module(ROOT / "docs" / "gen_config_md.py")


def test_every_field_has_a_description():
    blank = [f"{m.__name__}.{n}" for m in all_models() for n, f in m.model_fields.items()
             if not (f.description or "").strip()]
    assert not blank, f"fields without a description: {blank}"


def test_config_md_has_no_blank_meaning():
    rows = [r for r in (ROOT / "docs" / "config.md").read_text(encoding="utf-8").splitlines() if r.startswith("| `")]
    assert len(rows) >= 127
    blank = [r for r in rows if not r.rstrip().rstrip("|").split("|")[-1].strip()]
    assert not blank, blank


def test_config_md_is_generated_and_current():
    assert (ROOT / "docs" / "config.md").read_text(encoding="utf-8") == generator().document()


def test_generator_uses_public_names_only():
    tree = ast.parse((ROOT / "docs" / "gen_config_md.py").read_text(encoding="utf-8"))
    private = [a.attr for a in ast.walk(tree)
               if isinstance(a, ast.Attribute) and a.attr.startswith("_") and not a.attr.startswith("__")]
    private += [n.name for i in ast.walk(tree) if isinstance(i, ast.ImportFrom)
                for n in i.names if n.name.startswith("_")]
    assert not private, private
