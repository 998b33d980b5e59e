"""Rates and the weighted sum-rate C(s), with analytic gradient and Hessian.

For user k at u_k, with z_k = h^2 + |s - u_k|^2, gamma_k = P_k / sigma^2, b = alpha/2:

    SNR_k = gamma_k z_k^(-b),   R_k = log2(1 + SNR_k),   C(s) = sum_k w_k R_k.

Writing phi_k(z) = log2(1 + gamma_k z^(-b)),

    phi'(z)  = -(b / ln 2) * gamma / (z^(b+1) + gamma z)
    phi''(z) =  (b / ln 2) * gamma ((b+1) z^b + gamma) / (z^(b+1) + gamma z)^2

so grad R_k = 2 phi'(z_k) (s - u_k) and Hess R_k = 4 phi''(z_k) d d^T + 2 phi'(z_k) I.
Every function accepts points of shape (..., 2) and works in chunks so that K = 10,000
users and many points never build an array of more than a few million entries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np

from uavap.model.scenario import Scenario

_LN2 = math.log(2.0)
_CHUNK_ENTRIES = 1 << 17  # points x users per block (cache-sized: 1 << 21 ran 1.5-2x slower)


def _as_points(points: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    arr = np.asarray(points, dtype=float)
    if arr.shape[-1:] != (2,):
        raise ValueError(f"points must have shape (..., 2), got {arr.shape}")
    return arr.reshape(-1, 2), arr.shape[:-1]


def _blocks(n_points: int, n_users: int) -> Iterator[slice]:
    step = max(1, _CHUNK_ENTRIES // max(n_users, 1))
    for lo in range(0, n_points, step):
        yield slice(lo, min(lo + step, n_points))


def _distance_terms(scenario: Scenario, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (d, z): offsets s - u_k of shape (M, K, 2) and z_k of shape (M, K)."""
    offsets = flat[:, None, :] - scenario.user_positions[None, :, :]
    z = scenario.uav.altitude**2 + np.einsum("mkj,mkj->mk", offsets, offsets)
    return offsets, z


def snr(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """Per-user SNR at UAV ground positions ``points`` (..., 2); returns (..., K)."""
    flat, lead = _as_points(points)
    half = scenario.channel.path_loss_exponent / 2.0
    out = np.empty((flat.shape[0], scenario.n_users))
    for block in _blocks(flat.shape[0], scenario.n_users):
        _, z = _distance_terms(scenario, flat[block])
        out[block] = scenario.snr_gains * z**-half
    return out.reshape((*lead, scenario.n_users))


def rates(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """Per-user rates R_k in bit/s/Hz at ``points`` (..., 2); returns (..., K)."""
    return np.log1p(snr(scenario, points)) / _LN2


def _reduce(
    scenario: Scenario, points: np.ndarray, per_block: Callable[[np.ndarray], np.ndarray], tail
) -> np.ndarray:
    flat, lead = _as_points(points)
    out = np.empty((flat.shape[0], *tail))
    for block in _blocks(flat.shape[0], scenario.n_users):
        out[block] = per_block(flat[block])
    return out.reshape((*lead, *tail))


def sum_rate(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """Weighted sum-rate C(s) at ``points`` (..., 2); returns (...)."""
    half = scenario.channel.path_loss_exponent / 2.0

    def block(flat: np.ndarray) -> np.ndarray:
        _, z = _distance_terms(scenario, flat)
        return np.log1p(scenario.snr_gains * z**-half) @ scenario.weights / _LN2

    return _reduce(scenario, points, block, ())


def sum_rate_grid(scenario: Scenario, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """C on the grid of points ``(xs[j], ys[i])``; returns shape ``(len(ys), len(xs))``.

    Same values as :func:`sum_rate` on the meshgrid (to rounding: the users are summed one
    at a time instead of by a matrix product), faster on grids: the squared distances are
    separable, ``h^2 + (y_i - uy)^2 + (x_j - ux)^2``, so no (points, users) arrays are made.
    """
    xs = np.asarray(xs, dtype=float).reshape(-1)
    ys = np.asarray(ys, dtype=float).reshape(-1)
    half = scenario.channel.path_loss_exponent / 2.0
    h2 = scenario.uav.altitude**2
    out = np.zeros((ys.size, xs.size))
    term = np.empty_like(out)
    for (ux, uy), gain, weight in zip(
        scenario.user_positions, scenario.snr_gains, scenario.weights, strict=True
    ):
        if weight == 0.0:
            continue
        np.add((h2 + (ys - uy) ** 2)[:, None], ((xs - ux) ** 2)[None, :], out=term)
        if half == 1.0:
            np.divide(gain, term, out=term)
        else:
            np.power(term, -half, out=term)
            term *= gain
        np.log1p(term, out=term)
        term *= weight / _LN2
        out += term
    return out


def _phi_derivatives(scenario: Scenario, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    half = scenario.channel.path_loss_exponent / 2.0
    gamma = scenario.snr_gains
    zb = z**half
    denom = zb * z + gamma * z
    first = -(half / _LN2) * gamma / denom
    second = (half / _LN2) * gamma * ((half + 1.0) * zb + gamma) / denom**2
    return first, second


def sum_rate_gradient(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """Gradient of C at ``points`` (..., 2); returns (..., 2)."""

    def block(flat: np.ndarray) -> np.ndarray:
        offsets, z = _distance_terms(scenario, flat)
        first, _ = _phi_derivatives(scenario, z)
        return 2.0 * np.einsum("mk,mkj->mj", first * scenario.weights, offsets)

    return _reduce(scenario, points, block, (2,))


def sum_rate_hessian(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """Hessian of C at ``points`` (..., 2); returns (..., 2, 2)."""

    def block(flat: np.ndarray) -> np.ndarray:
        offsets, z = _distance_terms(scenario, flat)
        first, second = _phi_derivatives(scenario, z)
        w = scenario.weights
        outer = 4.0 * np.einsum("mk,mki,mkj->mij", second * w, offsets, offsets)
        diag = 2.0 * (first @ w)
        outer[:, 0, 0] += diag
        outer[:, 1, 1] += diag
        return outer

    return _reduce(scenario, points, block, (2, 2))


def user_rate_profile(scenario: Scenario, distance: np.ndarray) -> np.ndarray:
    """Rate of each user as a function of ground distance: f_k(r), shape (..., K).

    ``f_k`` is decreasing in r; upper bounds use ``sum_k w_k f_k(dist(u_k, region))``.
    """
    r = np.asarray(distance, dtype=float)
    z = scenario.uav.altitude**2 + r**2
    half = scenario.channel.path_loss_exponent / 2.0
    return np.log1p(scenario.snr_gains * z**-half) / _LN2
