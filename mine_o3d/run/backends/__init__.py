"""Where units of work run. Each backend is one module of this package that
defines ``create(workers, *, rgb) -> Backend`` (see :mod:`.base`); the run and
the CLI find them by name, so a new backend is one new file here."""

from __future__ import annotations

import importlib
import pkgutil

from ...core.errors import OutputError
from .base import Backend, Job, Unit, split_units

__all__ = ["Backend", "Job", "Unit", "create", "names", "split_units"]


def names() -> list[str]:
    """The backends there are: every module of this package but ``base`` and private ones."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name != "base" and not m.name.startswith("_"))


def create(name: str, workers, *, rgb: bool) -> Backend:
    """The backend ``name`` for ``workers`` (an int ≥ 1 or ``"auto"``)."""
    if name not in names():
        raise OutputError(f"backend must be one of {', '.join(names())}; got {name!r}")
    return importlib.import_module(f"{__name__}.{name}").create(workers, rgb=rgb)
