"""No-fly zones and the area as smooth NLP constraints that are exact on every segment.

For the step ``p_i -> p_{i+1}`` of length ``l``:

* **circle** (centre c, radius r): ``|p - c|^2 >= r'^2 + l^2 / 4`` at both ends, with
  ``r' = r + eps``. The chord's closest point to c is at least ``sqrt(d^2 - l^2 / 4)`` from
  it when both ends are at distance >= d, so the whole chord stays outside (this is implied
  by the form ``d >= r + l^2 / (8 r)``: ``(r + l^2/(8r))^2 >= r^2 + l^2/4``). At a fixed end
  point near the circle (the start or end on its border) the step's row is the half-plane
  ``(p_1 - p_0) . (p_0 - c) >= 0`` instead: the chord leaves along or away from the tangent.
* **convex polygon** ``{y : A y <= b}`` (unit rows): the dual (separating hyperplane) form of
  Zhang, Liniger and Borrelli (IEEE TCST 2021): a multiplier ``lam >= 0`` per edge and step
  with ``|A^T lam| <= 1`` and ``lam . (A p - b) >= eps`` at both ends of the step; the line
  ``(A^T lam) . y = b . lam`` then separates the segment from the polygon by ``eps``. At a
  fixed end point the row's bound is 0 (it may lie on the border). A non-convex polygon is
  split into convex parts (:attr:`uavap.model.airspace.Polygon.convex_parts`).
* **area**: a convex area is ``A p <= b - eps`` at every free waypoint (linear; a segment
  between two points of a convex set stays in it). A non-convex area is its convex hull
  (linear rows) with the pockets ``hull - area`` as polygon zones.

``eps = 1e-6`` altitudes keeps IPOPT's iterates, which meet constraints only to its
tolerance, strictly admissible; the returned plan is checked exactly and, if needed,
blended towards an admissible seed (:func:`uavap.solvers.airspace_plans.blend_to_admissible`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from uavap.model.airspace import convex_obstacles
from uavap.model.scenario import Scenario

#: Safety distance of the NLP's airspace rows, in altitudes.
EPS = 1e-6


class AirspaceRows:
    """The airspace rows of the NLP on ``n`` intervals (coordinates ``(p - origin) / h``).

    Attributes
    ----------
    n_lambda : int
        Number of extra decision variables (the polygon multipliers), all ``>= 0``.
    n_rows : int
        Number of rows, all of the form ``g >= lbg``.
    """

    def __init__(self, scenario: Scenario, n: int, origin: np.ndarray, length: float) -> None:
        self.n = int(n)
        self.origin = np.asarray(origin, dtype=float)
        self.length = float(length)
        circles, parts, hull = convex_obstacles(scenario)
        scale = self.length
        self.circles = [((np.asarray(c.center) - self.origin) / scale, c.radius / scale + EPS)
                        for c in circles]
        self.parts = []
        for part in parts:
            a, b = part.half_planes
            self.parts.append((a, (b - a @ self.origin) / scale))
        self.hull = None
        if hull is not None:
            a, b = hull.half_planes
            self.hull = (a, (b - a @ self.origin) / scale)
        start = (scenario.start - self.origin) / scale
        end = (scenario.end - self.origin) / scale
        # Fixed ends near a circle take the half-plane row for their step (the generic row
        # would cap that step's length at 2 sqrt(d^2 - r'^2): below one altitude here).
        # Independent of the horizon and the speed, which a built NLP may change.
        self.near_start = [float(np.sum((start - c) ** 2)) - r * r < 0.25
                           for c, r in self.circles]
        self.near_end = [float(np.sum((end - c) ** 2)) - r * r < 0.25
                         for c, r in self.circles]
        self.n_lambda = self.n * sum(a.shape[0] for a, _ in self.parts)
        self._lbg: list[np.ndarray] = []

    def rows(self, path: Any, lam: Any) -> Any:
        """The rows (a column) for ``path`` (2 x (n+1), scaled) and multipliers ``lam``."""
        n = self.n
        out = []
        lbg: list[np.ndarray] = []
        steps = path[:, 1:] - path[:, :-1]
        quarter = ca.sum1(steps**2) / 4.0  # 1 x n
        for k, (c, r) in enumerate(self.circles):
            centre = ca.DM(c)
            d2 = ca.sum1((path - centre) ** 2)  # 1 x (n+1)
            rows = []
            for i in range(n):
                fixed_a = i == 0 and self.near_start[k]
                fixed_b = i == n - 1 and self.near_end[k]
                if fixed_a and fixed_b:
                    continue  # one fixed step: nothing to decide
                if fixed_a:  # leave the start along or away from the tangent
                    rows.append(ca.dot(steps[:, i], path[:, i] - centre))
                elif fixed_b:  # reach the end along or against the tangent
                    rows.append(ca.dot(-steps[:, i], path[:, i + 1] - centre))
                else:
                    rows.append(d2[0, i] - quarter[0, i] - r * r)
                    rows.append(d2[0, i + 1] - quarter[0, i] - r * r)
            if rows:
                out.append(ca.vertcat(*rows))
                lbg.append(np.zeros(len(rows)))
        offset = 0
        for a, b in self.parts:
            m = a.shape[0]
            block = ca.reshape(lam[offset: offset + m * n], m, n)
            offset += m * n
            signed = ca.mtimes(ca.DM(a), path) - ca.repmat(ca.DM(b), 1, n + 1)  # m x (n+1)
            rows_a = ca.transpose(ca.sum1(signed[:, :n] * block))
            rows_b = ca.transpose(ca.sum1(signed[:, 1:] * block))
            normal = ca.mtimes(ca.DM(a.T), block)  # 2 x n
            rows_norm = ca.transpose(1.0 - ca.sum1(normal**2))
            out.extend([rows_a, rows_b, rows_norm])
            low_a = np.full(n, EPS)
            low_b = np.full(n, EPS)
            low_a[0] = 0.0  # the start may lie on the border
            low_b[-1] = 0.0  # so may the end
            lbg.extend([low_a, low_b, np.zeros(n)])
        if self.hull is not None and n > 1:
            a, b = self.hull
            inner = ca.mtimes(ca.DM(a), path[:, 1:n])  # m x (n-1)
            slack = ca.repmat(ca.DM(b), 1, n - 1) - inner
            out.append(ca.reshape(slack, -1, 1))
            lbg.append(np.full(a.shape[0] * (n - 1), EPS))
        self._lbg = lbg
        return ca.vertcat(*out) if out else ca.DM.zeros(0, 1)

    @property
    def lbg(self) -> np.ndarray:
        """Lower bounds of the rows (upper bounds are +inf)."""
        return np.concatenate(self._lbg) if self._lbg else np.zeros(0)

    def push_out(self, points: np.ndarray, step: float) -> np.ndarray:
        """``points`` (absolute), free waypoints moved radially out of every circle.

        Far enough for the circle rows (steps up to ``step`` long): IPOPT starts inside.
        """
        out = np.array(points, dtype=float, copy=True)
        scaled = (out - self.origin) / self.length
        s = step / self.length
        for c, r in self.circles:
            need = np.sqrt(r * r + s * s / 4.0) * (1.0 + 1e-6)
            offset = scaled[1:-1] - c
            dist = np.hypot(offset[:, 0], offset[:, 1])
            low = (dist < need) & (dist > 0)
            offset[low] *= (need / dist[low])[:, None]
            scaled[1:-1] = c + offset
        return scaled * self.length + self.origin

    def lambda_start(self, points: np.ndarray) -> np.ndarray:
        """Multipliers for ``points`` (N+1, 2, absolute): the most separating edge per step."""
        scaled = (np.asarray(points, dtype=float) - self.origin) / self.length
        mids = (scaled[1:] + scaled[:-1]) / 2.0
        out = []
        for a, b in self.parts:
            signed = mids @ a.T - b[None, :]  # n x m
            block = np.zeros((a.shape[0], self.n))
            block[np.argmax(signed, axis=1), np.arange(self.n)] = 1.0
            out.append(block.reshape(-1, order="F"))
        return np.concatenate(out) if out else np.zeros(0)


__all__ = ["EPS", "AirspaceRows"]
