"""docs/architecture.md's module map and the products table of it and of
docs/dataset-format.md are generated from the code and current."""

from __future__ import annotations

from pathlib import Path

from .helpers import script_module

ROOT = Path(__file__).resolve().parents[1]


def generator():
    return script_module(ROOT / "docs" / "gen_architecture_md.py")


def test_the_generated_blocks_are_current():
    for path, text in generator().documents().items():
        assert path.read_text(encoding="utf-8") == text, f"{path.name} is stale: run python docs/gen_architecture_md.py"


def test_every_module_and_product_is_in_the_docs():
    arch = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    fmt = (ROOT / "docs" / "dataset-format.md").read_text(encoding="utf-8")
    for m in (ROOT / "mine_o3d").rglob("*.py"):
        parts = m.relative_to(ROOT / "mine_o3d").parts
        if len(parts) > 1 and parts[1:] != ("__init__.py",):
            assert f"### `{parts[0]}/`" in arch and f"| `{Path(*parts[1:]).as_posix()}` |" in arch, m
    from mine_o3d.products import builtin

    for p in builtin():
        assert f"| `{p.name}` " in fmt and f"| `{p.name}` " in arch


def test_every_module_says_what_it_is():
    blank = [m for m in (ROOT / "mine_o3d").rglob("*.py") if not generator().first_line(m)]
    assert blank == []
