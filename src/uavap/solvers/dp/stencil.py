"""Stencils of the lattice DP: the moves of one step and the tables the DP derives from them.

A stencil is ``"paper"`` (hover or one of the 8 neighbours, our reading of the paper's
Fig. 5) or ``("disk", r)`` / ``"disk:r"`` (every lattice displacement of length <= r grid
steps, hover included). :func:`stencil_moves` lists the moves; ``_Stencil`` adds what the
DP needs of them: the reach in x and y, the row widths ``w(dy)`` and the move-index table
(the decomposed kernel relies on row-convexity), the facets of the moves' convex hull
(they bound the reachable bands) and the longest move (it sets the step duration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavap.errors import ValidationError

MAX_DISK_RADIUS = 100


def _parse_stencil(stencil: Any) -> tuple[str, float]:
    """Canonical ``("paper", 1.0)`` or ``("disk", r)``; raises ValidationError(stencil)."""
    raw = stencil
    if isinstance(stencil, str):
        text = stencil.strip().lower()
        if text == "paper":
            return ("paper", 1.0)
        if text.startswith("disk:"):
            try:
                stencil = ("disk", float(text[5:]))
            except ValueError:
                raise ValidationError(
                    "stencil", "must be 'paper', 'disk:R' or ('disk', R) with a number R", raw
                ) from None
        else:
            raise ValidationError(
                "stencil", "must be 'paper', 'disk:R' or ('disk', R) (unknown stencil)", raw
            )
    if isinstance(stencil, (tuple, list)) and len(stencil) == 2 and stencil[0] == "disk":
        r = stencil[1]
        if isinstance(r, bool) or not isinstance(r, (int, float, np.integer, np.floating)):
            raise ValidationError("stencil", "disk radius must be a number", raw)
        try:
            r = float(r)
        except OverflowError:  # an integer too large for a float
            r = math.inf
        if not math.isfinite(r) or r < 1.0:
            raise ValidationError(
                "stencil", "disk radius must be >= 1 (in grid steps; < 1 leaves only hover)", raw
            )
        if r > MAX_DISK_RADIUS:
            raise ValidationError("stencil", f"disk radius must be <= {MAX_DISK_RADIUS}", raw)
        return ("disk", r)
    raise ValidationError("stencil", "must be 'paper', 'disk:R' or ('disk', R)", raw)


def _stencil_label(kind: str, radius: float) -> str:
    """The stencil's name in messages and stats: ``"paper"`` or ``"disk:R"``."""
    return "paper" if kind == "paper" else f"disk:{radius:g}"


def stencil_moves(stencil: str | tuple = "paper") -> np.ndarray:
    """Integer lattice displacements allowed in one DP step.

    Parameters
    ----------
    stencil : str or tuple
        ``"paper"`` (hover plus the 8 neighbours, our reading of the paper's Fig. 5),
        ``("disk", r)`` or ``"disk:r"`` (every displacement of length <= r grid steps).

    Returns
    -------
    ndarray, shape (M, 2), int64
        Displacements (dx, dy) in grid steps; row 0 is hover (0, 0), then by length and
        angle. Row k is the move with back-pointer index k.
    """
    kind, radius = _parse_stencil(stencil)
    if kind == "paper":
        grid = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    else:
        reach = math.floor(radius + 1e-9)
        limit = radius * radius * (1 + 1e-12)
        grid = [
            (dx, dy)
            for dy in range(-reach, reach + 1)
            for dx in range(-reach, reach + 1)
            if dx * dx + dy * dy <= limit
        ]
    grid.sort(key=lambda m: (m[0] ** 2 + m[1] ** 2, math.atan2(m[1], m[0]) % (2 * math.pi)))
    return np.array(grid, dtype=np.int64).reshape(-1, 2)


def _hull_facets(moves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Facets of conv(moves) as integer half-planes ``normals @ x <= offsets``."""
    pts = sorted({(int(x), int(y)) for x, y in moves})

    def cross(o: tuple[int, int], a: tuple[int, int], b: tuple[int, int]) -> int:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[int, int]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[int, int]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]  # counter-clockwise
    normals, offsets = [], []
    for a, b in zip(hull, hull[1:] + hull[:1], strict=True):
        n = (b[1] - a[1], a[0] - b[0])  # outward for a CCW polygon
        g = math.gcd(*n)
        n = (n[0] // g, n[1] // g)
        normals.append(n)
        offsets.append(n[0] * a[0] + n[1] * a[1])
    return np.array(normals, dtype=np.int64), np.array(offsets, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class _Stencil:
    """A parsed stencil with its moves and the tables the DP kernels and bands need."""

    label: str
    moves: np.ndarray  # (M, 2) int64
    reach_x: int  # max |dx|
    reach_y: int  # max |dy|
    widths: np.ndarray  # widths[dy + reach_y] = max |dx| allowed at that dy
    table: np.ndarray  # (2 Ry + 1, 2 Rx + 1) -> move index
    normals: np.ndarray  # (F, 2)
    offsets: np.ndarray  # (F,)
    longest: float  # longest move, grid steps

    @classmethod
    def build(cls, stencil: Any) -> _Stencil:
        """Parse ``stencil`` (as :func:`stencil_moves`) and derive the tables."""
        kind, radius = _parse_stencil(stencil)
        moves = stencil_moves((kind, radius) if kind == "disk" else "paper")
        rx, ry = int(np.abs(moves[:, 0]).max()), int(np.abs(moves[:, 1]).max())
        table = np.full((2 * ry + 1, 2 * rx + 1), -1, dtype=np.int64)
        table[moves[:, 1] + ry, moves[:, 0] + rx] = np.arange(len(moves))
        widths = np.array(
            [int(np.abs(moves[moves[:, 1] == dy, 0]).max()) for dy in range(-ry, ry + 1)]
        )
        # Row-convexity (|dx| <= w(dy) exactly the moves) is what the decomposed kernel needs.
        for dy in range(-ry, ry + 1):
            row = table[dy + ry]
            w = widths[dy + ry]
            if not (np.all(row[rx - w : rx + w + 1] >= 0) and np.sum(row >= 0) == 2 * w + 1):
                raise AssertionError("stencil is not row-convex")  # pragma: no cover
        normals, offsets = _hull_facets(moves)
        longest = float(np.sqrt((moves**2).sum(axis=1)).max())
        return cls(
            _stencil_label(kind, radius), moves, rx, ry, widths, table, normals, offsets, longest
        )

    @property
    def n_moves(self) -> int:
        """Number of moves M (hover included)."""
        return int(self.moves.shape[0])

    @property
    def index_dtype(self) -> np.dtype:
        """Back-pointer dtype: uint8 up to 256 moves, else uint16."""
        return np.dtype(np.uint8) if self.n_moves <= 256 else np.dtype(np.uint16)
