"""The class registry: one entry per class, and the table a run uses.

Each entry says everything the pipeline needs of a class: its category id
(COCO: from 1, 0 is "nothing"), thing or stuff, colour, placement rule, where
its geometry comes from (a parametric builder, asset files from the catalogue,
or both) and its paints. The six built-in equipment classes and the three
tunnel surfaces are the entries of :data:`BUILTIN`; a trajectory adds classes
of its own (and the unlabelled ``clutter`` class) with :func:`class_table`, so
adding a class touches one place. Tables are frozen: nothing changes them
after they are made.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

# Placement rules a class or asset can follow (mine_o3d.scene.placement has one candidate function per rule).
RULES = ("pipe_run", "on_pipe", "ladder", "floor", "wall", "roof", "free", "surface")
# Where an entry of each rule is placed in the build order: pipes first (valves need them), floor items
# before wall items, items on pipes last; ties keep the config order.
RULE_ORDER = MappingProxyType({"pipe_run": 0, "floor": 3, "ladder": 4, "wall": 5, "roof": 5, "free": 5,
                               "on_pipe": 6, "surface": 9})
CLUTTER = "clutter"


@dataclass(frozen=True)
class ClassInfo:
    id: int
    name: str
    isthing: bool
    color: tuple[int, int, int]  # RGB, 0-255, for panoptic categories and overlays
    rule: str = "surface"  # the placement rule of its parametric builder (RULES)
    builder: str | None = None  # name of the parametric builder in mine_o3d.scene.assets; None = asset files only
    paints: tuple[tuple[float, float, float], ...] = ()  # sRGB 0-1 paint colours, one drawn per object
    order: int = 9  # build order (RULE_ORDER for added classes)
    supercategory: str = "equipment"
    labelled: bool = True  # False: clutter, in the label maps but never a COCO instance

    def manifest(self) -> dict:
        return {"id": self.id, "name": self.name, "isthing": self.isthing, "color": list(self.color)}


CLASSES: tuple[ClassInfo, ...] = (
    ClassInfo(1, "pipe", True, (230, 159, 0), "pipe_run", "pipe", order=0, paints=(
        (0.15, 0.35, 0.15), (0.55, 0.45, 0.10), (0.12, 0.22, 0.45), (0.45, 0.45, 0.45))),
    ClassInfo(2, "valve", True, (213, 94, 0), "on_pipe", "valve", order=6, paints=(
        (0.55, 0.08, 0.06), (0.15, 0.15, 0.55), (0.10, 0.10, 0.10))),
    ClassInfo(3, "ladder", True, (240, 228, 66), "ladder", "ladder", order=4, paints=(
        (0.75, 0.62, 0.10), (0.62, 0.62, 0.60))),
    ClassInfo(4, "induction_motor", True, (0, 114, 178), "floor", "induction_motor", order=3, paints=(
        (0.10, 0.25, 0.50), (0.35, 0.40, 0.42), (0.15, 0.35, 0.20))),
    ClassInfo(5, "heat_exchanger", True, (0, 158, 115), "floor", "heat_exchanger", order=1, paints=(
        (0.55, 0.56, 0.55), (0.25, 0.40, 0.30), (0.70, 0.68, 0.60))),
    ClassInfo(6, "centrifugal_pump", True, (204, 121, 167), "floor", "centrifugal_pump", order=2, paints=(
        (0.12, 0.20, 0.55), (0.55, 0.10, 0.08), (0.25, 0.45, 0.30))),
    ClassInfo(7, "floor", False, (110, 90, 70), supercategory="tunnel"),
    ClassInfo(8, "wall", False, (128, 128, 128), supercategory="tunnel"),
    ClassInfo(9, "roof", False, (90, 100, 120), supercategory="tunnel"),
)
# Paints of classes a trajectory adds (one drawn per object, as for the built-in classes).
DEFAULT_PAINTS = ((0.55, 0.55, 0.52), (0.20, 0.30, 0.45), (0.60, 0.45, 0.10), (0.25, 0.35, 0.25))
CLUTTER_PAINTS = ((0.30, 0.28, 0.26), (0.45, 0.40, 0.33), (0.15, 0.15, 0.15), (0.50, 0.35, 0.20))
CLUTTER_COLOR = (60, 60, 60)


@dataclass(frozen=True)
class ClassTable:
    """An ordered set of classes with read-only lookups by name and id."""

    classes: tuple[ClassInfo, ...]
    by_name: MappingProxyType = field(init=False, repr=False, compare=False)
    by_id: MappingProxyType = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_name", MappingProxyType({c.name: c for c in self.classes}))
        object.__setattr__(self, "by_id", MappingProxyType({c.id: c for c in self.classes}))

    @property
    def thing_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.classes if c.isthing)

    def coco_categories(self) -> list[dict]:
        """Categories for instances.json (things only, as COCO instance segmentation)."""
        return [{"id": c.id, "name": c.name, "supercategory": c.supercategory} for c in self.classes if c.isthing]

    def panoptic_categories(self) -> list[dict]:
        """Categories for panoptic.json (things and stuff; clutter is void there, so not a category)."""
        return [{"id": c.id, "name": c.name, "supercategory": c.supercategory, "isthing": int(c.isthing),
                 "color": list(c.color)} for c in self.classes if c.labelled]

    def manifest(self) -> list[dict]:
        return [c.manifest() for c in self.classes]


BUILTIN = ClassTable(CLASSES)
# read-only views of the built-in classes
BY_NAME: MappingProxyType[str, ClassInfo] = BUILTIN.by_name
BY_ID: MappingProxyType[int, ClassInfo] = BUILTIN.by_id
THING_NAMES: tuple[str, ...] = BUILTIN.thing_names
STUFF_NAMES: tuple[str, ...] = tuple(c.name for c in CLASSES if not c.isthing)


def class_table(cfg) -> ClassTable:
    """The classes of a validated Config: the built-in ones it lists (``builtin_classes``; their ids and the
    stuff surfaces' never move), then the ``classes:`` it adds (ids from 10 in config order), then ``clutter``
    (a stuff class) when the config places any."""
    chosen = getattr(cfg, "builtin_classes", "all")
    builtin = CLASSES if chosen == "all" else tuple(c for c in CLASSES if not c.isthing or
                                                     (chosen != "none" and c.name in chosen))
    extra = []
    next_id = max(c.id for c in CLASSES) + 1
    for entry in getattr(cfg, "classes", ()):
        extra.append(ClassInfo(next_id, entry.name, True, tuple(entry.color), entry.placement, None,
                               tuple(tuple(p) for p in entry.paints) or DEFAULT_PAINTS, RULE_ORDER[entry.placement],
                               entry.supercategory))
        next_id += 1
    if any(c.count > 0 for c in getattr(cfg, "clutter", ())):
        extra.append(ClassInfo(next_id, CLUTTER, False, CLUTTER_COLOR, "surface", None, CLUTTER_PAINTS,
                               RULE_ORDER["surface"], "tunnel", labelled=False))
    return BUILTIN if not extra and builtin == CLASSES else ClassTable(builtin + tuple(extra))


def table_from_manifest(classes: list[dict]) -> ClassTable:
    """The class table a dataset was written with (``dataset.json`` → ``classes``)."""
    known = BUILTIN.by_name
    return ClassTable(tuple(
        known[c["name"]] if c["name"] in known else
        ClassInfo(int(c["id"]), str(c["name"]), bool(c["isthing"]), tuple(int(x) for x in c["color"]),
                  labelled=c["name"] != CLUTTER)
        for c in classes))


def coco_categories() -> list[dict]:
    """Categories of the built-in classes for instances.json."""
    return BUILTIN.coco_categories()


def panoptic_categories() -> list[dict]:
    """Categories of the built-in classes for panoptic.json."""
    return BUILTIN.panoptic_categories()
