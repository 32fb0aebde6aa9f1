"""Every bad input in tests/bad_inputs.py ends in one stderr line that says
what is wrong, exit status 2, and nothing written."""

import pytest

from tests.bad_inputs import CASES, run_case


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
