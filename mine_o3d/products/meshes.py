"""Scene geometry: ``meshes/<id>_<name>.ply`` per instance in world
coordinates and ``meshes/instances.json`` (``outputs.meshes``)."""

from __future__ import annotations

from pathlib import Path

from ..dataset.writers.files import write_json
from ..dataset.writers.meshes import write_meshes
from .base import Product


class Meshes(Product):
    name = "meshes"
    key = "outputs.meshes"
    doc = "`scenes/<s>/meshes/<id>_<name>.ply` per instance (world frame), `meshes/instances.json`"
    order = 90

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.meshes

    def scene_files(self, tmp: Path, variation) -> list[str]:
        scene, rel = variation.scene, f"{self.info.scene_dir()}/meshes"
        index = write_meshes(Path(tmp) / rel, scene)
        write_json(Path(tmp) / rel / "instances.json", {"local_origin": scene.local_origin.tolist(),
                                                         "instances": index}, indent=2)
        return [f"{rel}/instances.json"] + [f"{self.info.scene_dir()}/{e['file']}" for e in index]


PRODUCT = Meshes
