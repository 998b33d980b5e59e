"""Second-order bounds of the sum-rate C over a disk, for the cell and box bounds.

Around a centre c, user k's weighted rate ``w_k R_k = w_k phi_k(h^2 + |s - u_k|^2)`` has the
gradient ``2 w_k phi'(z) (c - u_k)`` and a Hessian whose largest eigenvalue over the disk
``|s - c| <= rho`` is at most ``M_k = w_k (4 r_max^2 phi''_max + 2 phi'(z_max))`` (``r`` the
distance to the user, ``z = h^2 + r^2``; ``phi' < 0 < phi''``, and ``phi''`` is largest at
the smallest ``z``). So over the disk ``C <= C(c) + |grad C(c)| rho + max(M, 0) rho^2 / 2``
with ``M = sum_k M_k``: tight to second order where C is flat (near a maximum), where the
separable bound ``sum_k w_k f_k(dist(u_k, set))`` is only first order.
"""

from __future__ import annotations

import math

import numpy as np

from uavap.model.scenario import Scenario

_SAFETY = 1e-12
_MARGIN = 1e-10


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


def hessian_bounds(scenario: Scenario, r_min: np.ndarray, r_max: np.ndarray) -> np.ndarray:
    """Unweighted bounds of each rate's largest Hessian eigenvalue for distances in a range.

    Where the distance to user k lies in ``[r_min, r_max]``, the largest eigenvalue of
    ``Hess R_k`` is at most ``4 r_max^2 phi''_max + 2 phi'(z_max)``.

    ``Hess R_k = 4 phi''(z) d d^T + 2 phi'(z) I``; ``phi' < 0`` increases with z, and
    ``phi''`` is at most its increasing numerator at ``z_max`` over its increasing
    denominator at ``z_min``. ``r_min``, ``r_max``: (..., K).
    """
    gamma = scenario.snr_gains
    h2 = scenario.uav.altitude**2
    b = scenario.channel.path_loss_exponent / 2.0
    ln2 = math.log(2.0)
    z_min, z_max = h2 + r_min**2, h2 + r_max**2
    zb_max, zb_min = z_max**b, z_min**b
    second_max = (b / ln2) * gamma * ((b + 1.0) * zb_max + gamma) / (
        z_min * (zb_min + gamma)) ** 2
    slope_max = -(b / ln2) * gamma / (z_max * (zb_max + gamma))
    return 4.0 * r_max**2 * second_max + 2.0 * slope_max


def curvature_terms(scenario: Scenario, to_centre: np.ndarray, rho: float | np.ndarray
                    ) -> np.ndarray:
    """``M_k``, rounded up: bounds of user k's Hessian's largest eigenvalue over the disk."""
    r_min = np.maximum(to_centre * (1 - _SAFETY) - rho, 0.0)
    r_max = (to_centre + rho) * (1 + _SAFETY)
    curvature_k = hessian_bounds(scenario, r_min, r_max) * scenario.weights
    return curvature_k + np.abs(curvature_k) * _MARGIN


def taylor_sum(value: np.ndarray, grad: np.ndarray, curvature: np.ndarray,
               rho: float | np.ndarray) -> np.ndarray:
    """The bound ``C(c) + |grad C(c)| rho + max(M, 0) rho^2 / 2`` from the summed terms.

    ``value`` (P,), ``grad`` (P, 2), ``curvature`` (P,), rounded outward.
    """
    bound = (value * (1 + _MARGIN) + np.hypot(grad[:, 0], grad[:, 1]) * (1 + _MARGIN) * rho
             + np.maximum(curvature, 0.0) * rho**2 / 2.0)
    return bound * (1 + _MARGIN) + 1e-12 * np.abs(value)


def taylor_disk_bounds(scenario: Scenario, centres: np.ndarray, rho: np.ndarray
                       ) -> np.ndarray:
    """Upper bounds of C over the disks ``|s - centre| <= rho`` (per centre), shape (P,)."""
    diff = centres[:, None, :] - scenario.user_positions[None]
    to_centre, value_k, grad_k = centre_terms(scenario, diff)
    rho = np.asarray(rho, dtype=float) * (1 + _SAFETY)
    curvature_k = curvature_terms(scenario, to_centre, rho[:, None])
    return taylor_sum(value_k.sum(axis=1), grad_k.sum(axis=1), curvature_k.sum(axis=1), rho)


__all__ = ["centre_terms", "curvature_terms", "hessian_bounds", "taylor_disk_bounds",
           "taylor_sum"]
