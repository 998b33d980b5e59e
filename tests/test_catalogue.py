"""Every reference case of ``tests/catalogue.py`` through ``uavap.solve``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from catalogue import CASES, CATALOGUE, case, hover_rate, leg_bits, one_user, solve_case
from conftest import make_scenario


@pytest.mark.parametrize("name", list(CASES))
def test_reference_case(name):
    reference = case(name)
    result = solve_case(name)
    assert result.success, (result.status, result.message)
    assert result.method == reference.method
    assert result.throughput == reference.approx(), reference.source
    for key, value in reference.stats.items():
        assert result.stats[key] == pytest.approx(value, rel=reference.rel_tol, abs=0.0), key


def test_catalogue_is_well_formed():
    for reference in CATALOGUE:
        assert reference.source and 0.0 < reference.rel_tol <= 1e-7, reference.name
        assert math.isfinite(reference.value) and reference.value > 0.0, reference.name
        if reference.source.startswith("closed form"):
            assert reference.rel_tol <= 1e-12, reference.name
        else:
            assert reference.source.startswith("measured"), reference.name
        with pytest.raises(TypeError):
            reference.options["n_intervals"] = 1  # read-only


def test_leg_closed_form_matches_adaptive_quadrature():
    # The closed form of catalogue.leg_bits against scipy's quad on the rate formula itself.
    rng = np.random.default_rng(3)
    scenario = make_scenario(rng.uniform(-4, 4, (4, 2)), weights=rng.uniform(0.2, 2, 4),
                             powers=rng.uniform(0.5, 20, 4), altitude=0.7, horizon=9.0)
    for _ in range(5):
        p, q = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
        duration = float(rng.uniform(8.0, 20.0))

        def rate(t, p=p, q=q, duration=duration):
            return hover_rate(scenario, tuple(p + (q - p) * t / duration))

        numeric, _ = quad(rate, 0.0, duration, epsabs=0.0, epsrel=1e-13, limit=200)
        exact = leg_bits(scenario, tuple(p), tuple(q), duration)
        assert exact == pytest.approx(numeric, rel=1e-11)
    # A zero-length leg is a hover.
    s = one_user()
    assert leg_bits(s, (1.0, 2.0), (1.0, 2.0), 3.0) == 3.0 * hover_rate(s, (1.0, 2.0))
