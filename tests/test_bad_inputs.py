"""Every bad input in tests/bad_inputs.py ends in one stderr line that says
what is wrong, exit status 2, and nothing written; docs/reliability.md
tabulates the same cases."""

import os
import re
from pathlib import Path

import pytest

from tests.bad_inputs import CASES, run_case

ROOT = Path(__file__).resolve().parents[1]


def test_case_ids_are_unique_and_many():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))
    assert len(ids) >= 60


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, tmp_path):
    got = run_case(case, tmp_path)
    lines = got.stderr.strip().splitlines()
    assert got.code == case.code, got.stderr
    assert "Traceback" not in got.stderr
    assert len(lines) == 1, got.stderr
    assert case.message in lines[0], lines[0]
    assert not got.changed, f"written or changed: {got.changed}"


def test_cases_about_cwd_and_home_run_inside_their_directory(tmp_path):
    """``.``, ``..`` and ``~`` resolve inside the case's directory, and the process is as before afterwards."""
    by_id = {c.id: c for c in CASES}
    assert all(by_id[i].sandboxed for i in ("out-home", "out-cwd", "out-parent-of-cwd", "view-out-home"))
    cwd, home = os.getcwd(), os.environ.get("HOME")
    for case, where in (("out-cwd", "here"), ("out-home", "home"), ("out-parent-of-cwd", "")):
        tmp = tmp_path / case
        tmp.mkdir()
        got = run_case(by_id[case], tmp)
        assert got.stderr.startswith(f"error: {(tmp / where).resolve()}: is the "), got.stderr
        assert (tmp / "here" / "keep.txt").is_file() and (tmp / "home" / "keep.txt").is_file()
    assert (os.getcwd(), os.environ.get("HOME")) == (cwd, home)


def test_reliability_doc_lists_every_case():
    """docs/reliability.md is bench/reliability.py's output for the current CASES (without re-running them)."""
    doc = (ROOT / "docs" / "reliability.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| [^|]+ \| `([^`]+)` \|", doc, flags=re.M)
    assert rows == [c.id for c in CASES], "regenerate it: python bench/reliability.py"
    assert f"from the {len(CASES)} cases" in doc
    assert "(not as expected)" not in doc
