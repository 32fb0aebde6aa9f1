"""Errors raised by mine_o3d, all under one base class.

Every message is one sentence that names the thing that is wrong (a file, a
dotted config key, a control point) and, where there is one, the fix.
"""


class MineO3DError(Exception):
    """Base class of every error mine_o3d raises on purpose."""


class ConfigError(MineO3DError):
    """The trajectory/scene YAML is missing, malformed or out of range."""


class GeometryError(MineO3DError):
    """A geometric request cannot be honoured (e.g. a bend tighter than the profile)."""


class PlacementError(MineO3DError):
    """A placement rule could not be satisfied within its bounded number of tries."""


class OutputError(MineO3DError):
    """The output directory or a value to be written is unacceptable."""


class RunStopped(OutputError):
    """A run stopped part-way for a reason outside its input (a helper process
    died): the frames made so far are kept for ``--resume``."""


class PredictionError(MineO3DError):
    """A predictions file (COCO results) is malformed or does not fit the dataset it is scored on."""
