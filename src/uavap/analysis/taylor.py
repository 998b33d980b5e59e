"""Second-order bounds of the sum-rate C over a disk, for the cell and box bounds.

Around a centre c, user k's weighted rate ``w_k R_k = w_k phi_k(h^2 + |s - u_k|^2)`` has the
gradient ``2 w_k phi'(z) (c - u_k)`` and a Hessian whose largest eigenvalue over the disk
``|s - c| <= rho`` is at most ``M_k = w_k (4 r_max^2 phi''_max + 2 phi'(z_max))`` (``r`` the
distance to the user, ``z = h^2 + r^2``; ``phi' < 0 < phi''``, and ``phi''`` is largest at
the smallest ``z``). So over the disk ``C <= C(c) + |grad C(c)| rho + max(M, 0) rho^2 / 2``
with ``M = sum_k M_k``: tight to second order where C is flat (near a maximum), where the
separable bound ``sum_k w_k f_k(dist(u_k, set))`` is only first order.

``M_k`` needs ``z^b`` (``b = alpha / 2``) at both ends of the disk's distance range. Where
the centre's ``z_c^b`` is known and ``1 <= b <= 2`` (``2 <= alpha <= 4``),
:func:`power_bounds` bounds them by Taylor's polynomial about ``z_c`` instead of two more
powers: with ``u = z / z_c - 1``, ``(1 + u)^b = 1 + b u + b (b - 1) (1 + xi)^(b - 2) u^2 / 2``
for some ``xi`` between 0 and ``u``, and ``(1 + xi)^(b - 2)`` is at most 1 for ``u >= 0`` and
at least 1 for ``u <= 0``; so ``1 + b u + b (b - 1) u^2 / 2`` bounds ``z^b / z_c^b`` from
above on the far side and from below on the near side (the error is third order in the
disk's radius: on the relaxed lattice's cells the bounds moved by 1e-7 on average).
"""

from __future__ import annotations

import math

import numpy as np

from uavap.model.scenario import Scenario

_SAFETY = 1e-12
_MARGIN = 1e-10
_POLY_ROUNDING = 1e-14  # relative to the polynomial's terms (and z^b's own rounding)


def centre_terms(scenario: Scenario, diff: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per user at each centre: (distance, ``w_k R_k(c)``, ``w_k grad R_k(c)``).

    ``diff``: centres minus users, shape (P, K, 2); returns (P, K), (P, K), (P, K, 2).
    """
    gamma = scenario.snr_gains
    weights = scenario.weights
    b = scenario.channel.path_loss_exponent / 2.0
    ln2 = math.log(2.0)
    to_centre = np.hypot(diff[..., 0], diff[..., 1])
    z = scenario.uav.altitude**2 + to_centre**2
    zb = z**b
    value_k = np.log1p(gamma / zb) / ln2 * weights
    slope_k = -(b / ln2) * gamma / (z * (zb + gamma))  # phi'(z)
    grad_k = (2.0 * slope_k * weights)[..., None] * diff
    return to_centre, value_k, grad_k


def power_bounds(scenario: Scenario, z: np.ndarray, zb: np.ndarray, z_near: np.ndarray,
                 z_far: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A lower bound of ``z_near^b`` and an upper bound of ``z_far^b`` (``b = alpha / 2``).

    ``z_near <= z <= z_far`` and ``zb = z^b`` (broadcastable). By Taylor's polynomial about
    ``z`` (module docstring) where ``1 <= b <= 2``; the powers themselves otherwise.
    """
    b = scenario.channel.path_loss_exponent / 2.0
    if not 1.0 <= b <= 2.0:
        return z_near**b, z_far**b
    half_b = b * (b - 1.0) / 2.0

    def polynomial(u: np.ndarray, sign: float) -> np.ndarray:
        # Rounded outward by a few ulps of its terms: near u = -1 the sum cancels.
        size = 1.0 + np.abs(u) * (b + half_b * np.abs(u))
        return zb * (1.0 + u * (b + half_b * u) + sign * _POLY_ROUNDING * size)

    far = polynomial(z_far / z - 1.0, 1.0)
    # z_near >= h^2: the power there is a lower bound too (rounded down).
    floor = (scenario.uav.altitude**2) ** b * (1 - _SAFETY)
    near = np.maximum(polynomial(z_near / z - 1.0, -1.0), floor)
    return near, far


def hessian_bounds(scenario: Scenario, r_min: np.ndarray, r_max: np.ndarray,
                   centre: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Unweighted bounds of each rate's largest Hessian eigenvalue for distances in a range.

    Where the distance to user k lies in ``[r_min, r_max]``, the largest eigenvalue of
    ``Hess R_k`` is at most ``4 r_max^2 phi''_max + 2 phi'(z_max)``.

    ``Hess R_k = 4 phi''(z) d d^T + 2 phi'(z) I``; ``phi' < 0`` increases with z, and
    ``phi''`` is at most its increasing numerator at ``z_max`` over its increasing
    denominator at ``z_min``. ``r_min``, ``r_max``: (..., K). ``centre``: ``(z, z^b)`` at a
    distance within the range: the powers at its ends are then bounded from it
    (:func:`power_bounds`; a bound at least as large).
    """
    gamma = scenario.snr_gains
    h2 = scenario.uav.altitude**2
    b = scenario.channel.path_loss_exponent / 2.0
    ln2 = math.log(2.0)
    z_min, z_max = h2 + r_min**2, h2 + r_max**2
    if centre is None:
        zb_max, zb_min = z_max**b, z_min**b
    else:
        zb_min, zb_max = power_bounds(scenario, centre[0], centre[1], z_min, z_max)
    # Divided twice, not by the square: (z_min (zb_min + gamma))^2 overflowed to inf (and
    # phi''_max to 0) once gamma z_min passed 1e154, which check_scale allows.
    near = z_min * (zb_min + gamma)
    second_max = (b / ln2) * gamma * (((b + 1.0) * zb_max + gamma) / near) / near
    slope_max = -(b / ln2) * gamma / (z_max * (zb_max + gamma))
    return 4.0 * r_max**2 * second_max + 2.0 * slope_max


def curvature_terms(scenario: Scenario, to_centre: np.ndarray, rho: float | np.ndarray
                    ) -> np.ndarray:
    """``M_k``, rounded up: bounds of user k's Hessian's largest eigenvalue over the disk."""
    r_min = np.maximum(to_centre * (1 - _SAFETY) - rho, 0.0)
    r_max = (to_centre + rho) * (1 + _SAFETY)
    curvature_k = hessian_bounds(scenario, r_min, r_max) * scenario.weights
    return curvature_k + np.abs(curvature_k) * _MARGIN


def curvature_sum(scenario: Scenario, to_centre: np.ndarray, z: np.ndarray, zb: np.ndarray,
                  rho: float) -> np.ndarray:
    """``M = sum_k M_k`` over disks of radius ``rho``, rounded up: (P,) from (P, K).

    :func:`curvature_terms` summed, with the powers bounded from the centres' ``z``, ``zb``
    (:func:`power_bounds`) and the sums as matrix-vector products.
    """
    r_min = np.maximum(to_centre * (1 - _SAFETY) - rho, 0.0)
    r_max = (to_centre + rho) * (1 + _SAFETY)
    unweighted = hessian_bounds(scenario, r_min, r_max, centre=(z, zb))
    weights = scenario.weights  # >= 0: sum_k |w_k H_k| = |H| @ w
    return unweighted @ weights + (np.abs(unweighted) @ weights) * _MARGIN


def taylor_bound(value: np.ndarray, grad_norm: np.ndarray, curvature: np.ndarray,
                 rho: float | np.ndarray, linear: np.ndarray | None = None) -> np.ndarray:
    """``C(c) + |grad C(c)| rho + max(M, 0) rho^2 / 2`` from the summed terms, rounded outward.

    ``value``, ``grad_norm`` (``|grad C(c)|``) and ``curvature``: (P,). ``linear``: a bound
    of ``grad C(c) . (s - c)`` over the set (at most ``|grad C(c)| rho``: the set's support
    function in the gradient's direction) in place of ``|grad C(c)| rho``.
    """
    first = grad_norm * rho if linear is None else linear
    bound = (value * (1 + _MARGIN) + first * (1 + _MARGIN)
             + np.maximum(curvature, 0.0) * rho**2 / 2.0)
    return bound * (1 + _MARGIN) + 1e-12 * np.abs(value)


def _centre_bounds(scenario: Scenario, centres: np.ndarray, rho: np.ndarray,
                   half: np.ndarray | None = None) -> np.ndarray:
    """:func:`taylor_bound` over the disks of radius ``rho`` around ``centres``: (P,).

    ``half``: the sets are the squares of that half-side (``rho`` their circumscribed
    disks' radii), whose linear term is their support function ``half (|gx| + |gy|)``.
    """
    diff = centres[:, None, :] - scenario.user_positions[None]
    to_centre, value_k, grad_k = centre_terms(scenario, diff)
    rho = np.asarray(rho, dtype=float) * (1 + _SAFETY)
    curvature_k = curvature_terms(scenario, to_centre, rho[:, None])
    grad = grad_k.sum(axis=1)
    linear = None if half is None else (
        half * (np.abs(grad[:, 0]) + np.abs(grad[:, 1])) * (1 + _SAFETY))
    return taylor_bound(value_k.sum(axis=1), np.hypot(grad[:, 0], grad[:, 1]),
                        curvature_k.sum(axis=1), rho, linear)


def taylor_disk_bounds(scenario: Scenario, centres: np.ndarray, rho: np.ndarray
                       ) -> np.ndarray:
    """Upper bounds of C over the disks ``|s - centre| <= rho`` (per centre), shape (P,)."""
    return _centre_bounds(scenario, centres, rho)


def taylor_box_bounds(scenario: Scenario, centres: np.ndarray, half: np.ndarray
                      ) -> np.ndarray:
    """Upper bounds of C over the squares of half-side ``half`` around ``centres``: (P,).

    :func:`taylor_disk_bounds` over the circumscribed disk, with the linear term over the
    square itself (its support function ``half (|gx| + |gy|)``, at most the disk's).
    """
    half = np.asarray(half, dtype=float)
    return _centre_bounds(scenario, centres, half * np.sqrt(2.0), half)


__all__ = ["centre_terms", "curvature_sum", "curvature_terms", "hessian_bounds", "power_bounds",
           "taylor_bound", "taylor_box_bounds", "taylor_disk_bounds"]
