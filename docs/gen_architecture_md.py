"""Regenerate the generated blocks of docs/architecture.md (the module map)
and docs/dataset-format.md (the products): ``python docs/gen_architecture_md.py``.

Every line comes from the code: a module's first docstring line, a product's
name, config key, needs and doc line (tests/test_architecture_docs.py fails
when a block is stale).
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mine_o3d.products import builtin  # noqa: E402

ARCHITECTURE = ROOT / "docs" / "architecture.md"
DATASET_FORMAT = ROOT / "docs" / "dataset-format.md"


def first_line(path: Path) -> str:
    """The first sentence-line of a module's docstring (empty when it has none)."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    return " ".join(doc.split("\n\n")[0].split()).replace("|", "\\|")


def module_map() -> str:
    """One table per package of mine_o3d: each module and what its docstring says it is."""
    pkg = ROOT / "mine_o3d"
    out = ["| package | what it is |", "|---|---|"]
    top = sorted(p for p in pkg.iterdir() if p.is_dir() and (p / "__init__.py").is_file())
    out += [f"| `{p.name}/` | {first_line(p / '__init__.py')} |" for p in top]
    shims = sorted(p.stem for p in pkg.glob("*.py") if p.name != "__init__.py")
    out += ["", "Top level: `__init__.py` (the public API, imported lazily) and the command shims "
            + ", ".join(f"`{s}.py`" for s in shims) + " (`python -m mine_o3d.<tool>` → `cli/<tool>.py`).", ""]
    for p in top:
        out += [f"### `{p.name}/`", "", "| module | what it is |", "|---|---|"]
        for m in sorted(p.rglob("*.py")):
            if m.name == "__init__.py" and m.parent == p:
                continue
            rel = m.relative_to(p).as_posix()
            out.append(f"| `{rel}` | {first_line(m)} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def product_table() -> str:
    out = ["| product | turned on by | reads | writes |", "|---|---|---|---|"]
    for p in builtin():
        needs = ", ".join(sorted(p.needs)) or "—"
        key = f"`{p.key}`" if p.key else "always"
        out.append(f"| `{p.name}` ({p.__module__.rsplit('.', 1)[-1]}.py) | {key} | {needs} | {p.doc} |")
    return "\n".join(out) + "\n"


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the block between ``<!-- gen:NAME -->`` and ``<!-- /gen:NAME -->`` replaced by ``body``."""
    pattern = re.compile(rf"(<!-- gen:{name} -->\n).*?(<!-- /gen:{name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"no <!-- gen:{name} --> block to replace")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text)


def documents() -> dict[Path, str]:
    """What the two files should hold."""
    arch = replace_block(ARCHITECTURE.read_text(encoding="utf-8"), "modules", module_map())
    arch = replace_block(arch, "products", product_table())
    fmt = replace_block(DATASET_FORMAT.read_text(encoding="utf-8"), "products", product_table())
    return {ARCHITECTURE: arch, DATASET_FORMAT: fmt}


if __name__ == "__main__":
    for path, text in documents().items():
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT)}")
