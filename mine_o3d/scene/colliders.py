"""Oriented-box colliders of everything placed, in a spatial hash, and the
separating-axis test between boxes.

A candidate is tested only against the boxes whose bounding spheres share a
grid cell with its own (grown by the clearance), so placing N objects costs
O(N) tests however long the tunnel, and the answer is the one the all-pairs
test gives: any pair of boxes closer than their radii plus the clearance share
a cell, and candidates are examined in insertion order.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..core.types import OBB

WALKWAY = -1  # owner id of the walkway colliders
CELL_M = 2.0  # grid cell edge, metres: about a piece of equipment; a box is filed in every cell its sphere covers


class ColliderSet:
    """All placed oriented boxes: arrays that grow by doubling, and a grid of cell → box indices."""

    def __init__(self) -> None:
        self.n = 0
        self._c = np.zeros((64, 3))
        self._ax = np.zeros((64, 3, 3))
        self._h = np.zeros((64, 3))
        self._r = np.zeros(64)
        self._own = np.zeros(64, dtype=np.int64)
        self._grid: dict[tuple[int, int, int], list[int]] = {}
        self.labels: dict[int, str] = {WALKWAY: "walkway"}
        self.notes: dict[int, str] = {}  # owner → what a placement that fails on it is told (the walkway's size)

    @property
    def owners(self) -> np.ndarray:
        return self._own[: self.n]

    def _grow(self, need: int) -> None:
        cap = len(self._c)
        while cap < need:
            cap *= 2
        if cap != len(self._c):
            for name in ("_c", "_ax", "_h", "_r", "_own"):
                old = getattr(self, name)
                new = np.zeros((cap,) + old.shape[1:], old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)

    @staticmethod
    def _cells(center: np.ndarray, radius: float):
        lo = np.floor((center - radius) / CELL_M).astype(np.int64)
        hi = np.floor((center + radius) / CELL_M).astype(np.int64)
        return itertools.product(*(range(a, b + 1) for a, b in zip(lo, hi)))

    def add(self, obbs, owner: int, label: str, note: str = "") -> None:
        if not obbs:
            return
        if note:
            self.notes[owner] = note
        self._grow(self.n + len(obbs))
        for o in obbs:
            k = self.n
            self._c[k], self._ax[k], self._h[k], self._own[k] = o.center, o.axes, o.half, owner
            self._r[k] = np.linalg.norm(np.asarray(o.half)[None], axis=1)[0]  # as the all-pairs test did
            for cell in self._cells(o.center, self._r[k]):
                self._grid.setdefault(cell, []).append(k)
            self.n += 1
        self.labels[owner] = label

    def _near(self, o: OBB, reach: float) -> np.ndarray:
        found: set[int] = set()
        for cell in self._cells(o.center, reach):
            found.update(self._grid.get(cell, ()))
        return np.array(sorted(found), dtype=np.int64)

    def first_hit(self, obbs, clearance: float, ignore: tuple[int, ...] = ()) -> int | None:
        """Owner id of a placed solid that one of ``obbs`` comes within ``clearance`` of, or None."""
        if self.n == 0:
            return None
        for o in obbs:
            ra = float(np.linalg.norm(o.half))
            idx = self._near(o, ra + clearance)
            if len(idx) == 0:
                continue
            idx = idx[~np.isin(self._own[idx], ignore)] if ignore else idx
            near = np.linalg.norm(self._c[idx] - o.center, axis=1) <= self._r[idx] + ra + clearance
            idx = idx[near]
            if len(idx) == 0:
                continue
            hit = obb_overlap(o, self._c[idx], self._ax[idx], self._h[idx], clearance)
            if hit.any():
                return int(self._own[idx][np.argmax(hit)])
        return None


def obb_overlap(a: OBB, cb: np.ndarray, bx: np.ndarray, hb: np.ndarray, clearance: float = 0.0) -> np.ndarray:
    """Separating-axis test of one box against m boxes; (m,) bool, True = the
    boxes come closer than ``clearance``.

    cb : (m, 3) centres; bx : (m, 3, 3) unit axes as columns; hb : (m, 3) half extents.
    """
    m = len(cb)
    a_rows = a.axes.T  # (3, 3): row i is box A's i-th axis
    b_rows = bx.transpose(0, 2, 1)  # (m, 3, 3)
    cross = np.cross(a_rows[None, :, None, :], b_rows[:, None, :, :]).reshape(m, 9, 3)
    axes = np.concatenate([np.broadcast_to(a_rows, (m, 3, 3)), b_rows, cross], axis=1)  # (m, 15, 3)
    norm = np.linalg.norm(axes, axis=2)
    valid = norm > 1e-9
    axes = axes / np.where(valid, norm, 1.0)[:, :, None]
    dist = np.abs(np.einsum("mkj,mj->mk", axes, cb - a.center))
    ra = np.abs(axes @ a.axes) @ a.half  # (m, 15)
    rb = np.einsum("mki,mi->mk", np.abs(np.einsum("mkj,mji->mki", axes, bx)), hb)
    separated = valid & (dist > ra + rb + clearance)
    return ~separated.any(axis=1)
