"""Surface normals: ``normals/<frame>.npy`` (float32 world-frame unit face
normals, 0 where nothing is hit) at the grid's size (``outputs.normals``)."""

from __future__ import annotations

import hashlib
import io

import numpy as np

from ..dataset.writers.png import write_bytes
from .base import Frame, Product


def write_npy(path, array: np.ndarray) -> str:
    """``np.save`` to ``path``; returns the sha256 of the bytes written."""
    buf = io.BytesIO()
    np.save(buf, array)
    write_bytes(path, buf.getvalue())
    return hashlib.sha256(buf.getvalue()).hexdigest()


class Normals(Product):
    name = "normals"
    key = "outputs.normals"
    doc = "`scenes/<s>/normals/<frame>.npy` world-frame unit face normals (float32), 0 where nothing is hit"
    needs = frozenset({"normals"})
    order = 30

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.normals

    def folders(self) -> tuple[str, ...]:
        return (f"{self.info.scene_dir()}/normals",)

    def write(self, frame: Frame) -> dict[str, str]:
        rel = f"{self.info.scene_dir()}/normals/{frame.stem}.npy"
        return {rel: write_npy(self.info.tmp / rel, frame.maps["normals"])}


PRODUCT = Normals
