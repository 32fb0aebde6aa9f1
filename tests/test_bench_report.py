"""bench/report.py: each bench replaces only its own block of docs/performance.md."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import report  # noqa: E402


def test_creates_the_page_and_the_block(tmp_path):
    page = tmp_path / "docs" / "performance.md"
    report.update_section("png", "| a |\n|---|\n| 1 |", page)
    text = page.read_text()
    assert text.startswith("# Performance\n")
    assert "<!-- bench:png -->\n| a |\n|---|\n| 1 |\n<!-- /bench:png -->\n" in text


def test_replaces_only_its_block_and_keeps_the_prose(tmp_path):
    page = tmp_path / "performance.md"
    page.write_text("# P\n\nintro\n\n<!-- bench:a -->\nold a\n<!-- /bench:a -->\n\nmiddle\n\n"
                    "<!-- bench:b -->\nold b\n<!-- /bench:b -->\n\nend\n")
    report.update_section("a", "new a", page)
    report.update_section("c", "new c", page)
    assert page.read_text() == ("# P\n\nintro\n\n<!-- bench:a -->\nnew a\n<!-- /bench:a -->\n\nmiddle\n\n"
                                "<!-- bench:b -->\nold b\n<!-- /bench:b -->\n\nend\n\n"
                                "<!-- bench:c -->\nnew c\n<!-- /bench:c -->\n")
    assert [p.name for p in tmp_path.iterdir()] == ["performance.md"]  # no temporary file left


def test_an_unclosed_block_is_refused_and_the_page_left_alone(tmp_path):
    page = tmp_path / "performance.md"
    page.write_text("<!-- bench:a -->\nold\n")
    with pytest.raises(ValueError, match="no closing"):
        report.update_section("a", "new", page)
    assert page.read_text() == "<!-- bench:a -->\nold\n"


def test_provenance_names_command_machine_open3d_and_date(monkeypatch):
    import open3d

    monkeypatch.setattr(sys, "argv", [str(ROOT / "bench" / "png.py"), "--quick"])
    line = report.provenance()
    assert line.startswith("`python bench/png.py --quick` — ")
    assert f"Open3D {open3d.__version__}" in line
    assert re.search(r"\d+ cores \(", line) and re.search(r"\d{4}-\d{2}-\d{2}$", line)


def test_the_committed_page_has_every_bench_block_closed():
    text = (ROOT / "docs" / "performance.md").read_text()
    for name in ("labels", "png", "scale-lengths", "scale-workers", "scale-rss"):
        assert text.count(f"<!-- bench:{name} -->") == 1 and text.count(f"<!-- /bench:{name} -->") == 1, name
