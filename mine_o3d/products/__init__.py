"""Frame products: everything a frame or a scene can produce, one module each.

Every module of this package but ``base`` and private ones defines
``PRODUCT``, a :class:`~mine_o3d.products.base.Product`; the run finds them
by name, so a new output is one new file here (docs/architecture.md)."""

from __future__ import annotations

import importlib
import pkgutil

from .base import LABEL_MAPS, RGB_MAPS, SHARED_MAPS, Frame, Product, SceneInfo

__all__ = ["LABEL_MAPS", "RGB_MAPS", "SHARED_MAPS", "Frame", "Product", "SceneInfo", "builtin", "needs_of",
           "products_for", "reference", "resolve"]


def builtin() -> tuple[type[Product], ...]:
    """Every product of this package, in writing order."""
    names = sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name != "base" and not m.name.startswith("_"))
    return _ordered(importlib.import_module(f"{__name__}.{n}").PRODUCT for n in names)


def _ordered(products) -> tuple[type[Product], ...]:
    return tuple(sorted(products, key=lambda p: (p.order, p.name)))


def products_for(cfg, extra: tuple[type[Product], ...] = ()) -> tuple[type[Product], ...]:
    """The products ``cfg`` turns on (the built-in ones and ``extra``), in writing order."""
    return _ordered(p for p in (*builtin(), *extra) if p.enabled(cfg))


def needs_of(products) -> frozenset:
    """The shared maps ``products`` read (what the frame loop must cast or render)."""
    return frozenset().union(*(p.needs for p in products))


def reference(product: type[Product]) -> str:
    """``module:qualname`` of a product class, to name it to another process."""
    return f"{product.__module__}:{product.__qualname__}"


def resolve(refs: tuple[str, ...]) -> tuple[type[Product], ...]:
    """The product classes ``refs`` (from :func:`reference`) name."""
    out = []
    for ref in refs:
        module, _, qualname = ref.partition(":")
        obj = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        out.append(obj)
    return tuple(out)
