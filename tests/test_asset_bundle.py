"""The bundled assets: the catalogue loads every file and texture, the files
are what assets/make_assets.py makes, docs/assets.md is current, and a wheel
carries them and finds them installed."""

from __future__ import annotations

import copy
import os

import numpy as np
import pytest
import yaml

from mine_o3d.library.catalogue import ASSETS_DIR, BUNDLED_CATALOGUE, read_catalogue

from .asset_files import make_assets_module
from .helpers import TINY, script_module


def test_bundled_catalogue_loads_every_asset_and_its_texture():
    from mine_o3d.library.meshfile import load_asset

    cat = read_catalogue(BUNDLED_CATALOGUE, "assets/catalogue.yaml")
    formats = {e.file.rsplit(".", 1)[1] for e in cat.assets}
    assert {"obj", "ply", "stl", "off", "gltf"} <= formats
    for e in cat.assets:
        a = load_asset(ASSETS_DIR / e.file, e, e.name)
        assert len(a.mesh.triangles) > 100 and np.isfinite(a.mesh.vertices).all()
        assert (a.texture is not None) == (e.file.endswith(".gltf"))


def test_bundled_assets_are_what_the_generator_makes(tmp_path):
    mod = make_assets_module()
    mod.HERE = tmp_path
    mod.main()
    for f in tmp_path.iterdir():
        assert f.read_bytes() == (ASSETS_DIR / f.name).read_bytes(), f.name


def test_assets_md_is_generated_and_current():
    root = ASSETS_DIR.parent
    mod = script_module(root / "docs" / "gen_assets_md.py")
    text = (root / "docs" / "assets.md").read_text(encoding="utf-8")
    assert text == mod.document()
    rows = [r for r in text.splitlines() if r.startswith("| `")]
    assert len(rows) >= 17 and all(r.rstrip().rstrip("|").split("|")[-1].strip() for r in rows)


@pytest.mark.slow
def test_a_wheel_carries_the_bundled_assets_and_finds_them_installed(tmp_path):
    """``pip wheel`` of the project holds assets/ as mine_o3d/assets/; unpacked (a pure-Python wheel's
    install) and imported from there, the catalogue and its files are read from the package."""
    import shutil
    import subprocess
    import sys
    import zipfile

    root = ASSETS_DIR.parent
    src = tmp_path / "src"  # a copy: pip builds in the source tree
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy2(root / name, src / name)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(root / "mine_o3d", src / "mine_o3d", ignore=skip)
    shutil.copytree(root / "assets", src / "assets", ignore=skip)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", ".", "-w",
                    str(tmp_path / "dist")], cwd=src, check=True, capture_output=True)
    wheel = next((tmp_path / "dist").glob("mine_o3d-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    bundled = {e.file for e in read_catalogue(BUNDLED_CATALOGUE, "k").assets} | {"catalogue.yaml",
                                                                                   "transformer.bin",
                                                                                   "transformer_albedo.png"}
    assert {f"mine_o3d/assets/{f}" for f in bundled} <= names
    assert "mine_o3d/library/_child.py" in names and not any(n.startswith("assets/") for n in names)
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(dict(copy.deepcopy(TINY), objects=[
        {"class": "centrifugal_pump", "count": 1, "assets": {"split_case_pump": 1}},
        {"class": "valve", "count": 0}])))
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import mine_o3d; from mine_o3d.library.catalogue import "
            "ASSETS_DIR; from mine_o3d.config import load_config; c = load_config(sys.argv[2]); "
            "print(mine_o3d.__file__, ASSETS_DIR, c.library.assets['split_case_pump'].report['triangles'])")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", code, str(site), str(tmp_path / "t.yaml")], cwd=tmp_path, env=env,
                         check=True, capture_output=True, text=True).stdout.split()
    assert out[0] == str(site / "mine_o3d" / "__init__.py") and out[1] == str(site / "mine_o3d" / "assets")
    assert int(out[2]) > 100
