"""The one class table.

Category ids follow COCO: they start at 1 and 0 means "nothing". Things are the
six equipment classes; stuff are the tunnel surfaces. The same table feeds the
class maps, the COCO instance and panoptic categories and the mesh export.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class ClassInfo:
    id: int
    name: str
    isthing: bool
    color: tuple[int, int, int]  # RGB, 0-255, for panoptic categories and overlays


CLASSES: tuple[ClassInfo, ...] = (
    ClassInfo(1, "pipe", True, (230, 159, 0)),
    ClassInfo(2, "valve", True, (213, 94, 0)),
    ClassInfo(3, "ladder", True, (240, 228, 66)),
    ClassInfo(4, "induction_motor", True, (0, 114, 178)),
    ClassInfo(5, "heat_exchanger", True, (0, 158, 115)),
    ClassInfo(6, "centrifugal_pump", True, (204, 121, 167)),
    ClassInfo(7, "floor", False, (110, 90, 70)),
    ClassInfo(8, "wall", False, (128, 128, 128)),
    ClassInfo(9, "roof", False, (90, 100, 120)),
)

# read-only views: the class table is fixed
BY_NAME: MappingProxyType[str, ClassInfo] = MappingProxyType({c.name: c for c in CLASSES})
BY_ID: MappingProxyType[int, ClassInfo] = MappingProxyType({c.id: c for c in CLASSES})
THING_NAMES: tuple[str, ...] = tuple(c.name for c in CLASSES if c.isthing)
STUFF_NAMES: tuple[str, ...] = tuple(c.name for c in CLASSES if not c.isthing)


def coco_categories() -> list[dict]:
    """Categories for instances.json (things only, as COCO instance segmentation)."""
    return [
        {"id": c.id, "name": c.name, "supercategory": "equipment"}
        for c in CLASSES
        if c.isthing
    ]


def panoptic_categories() -> list[dict]:
    """Categories for panoptic.json (things and stuff)."""
    return [
        {
            "id": c.id,
            "name": c.name,
            "supercategory": "equipment" if c.isthing else "tunnel",
            "isthing": int(c.isthing),
            "color": list(c.color),
        }
        for c in CLASSES
    ]
