"""Build hook (the project's metadata is in pyproject.toml): a wheel carries the top-level ``assets/``
folder, the bundled catalogue and its mesh and texture files, as ``mine_o3d/assets/``, where
mine_o3d.library.catalogue finds it once installed (a checkout reads ``assets/`` itself)."""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

# what the catalogue names (its generator, assets/make_assets.py, stays in the checkout)
ASSET_FILES = ("catalogue.yaml", "*.obj", "*.stl", "*.ply", "*.off", "*.gltf", "*.glb", "*.bin", "*.png")


class BuildWithAssets(build_py):
    """build_py, then assets/ copied into the built package (not for editable installs: those read the
    checkout's assets/)."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        here = Path(__file__).resolve().parent / "assets"
        out = Path(self.build_lib) / "mine_o3d" / "assets"
        self.mkpath(str(out))
        for pattern in ASSET_FILES:
            for f in sorted(here.glob(pattern)):
                self.copy_file(str(f), str(out / f.name))


setup(cmdclass={"build_py": BuildWithAssets})
