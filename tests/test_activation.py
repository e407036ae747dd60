"""Activation ramps: C¹ cosine steps, scheduling, interruption without a jump."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from taskstack.activation import (
    Ramp,
    SingularFilter,
    cosine_step,
    distance_activation,
    joint_limit_activation,
)
from taskstack.errors import ActivationError, ValueRangeError


def test_cosine_step_values_slope_and_c1():
    s = np.linspace(-0.5, 1.5, 4001)
    h = np.array([cosine_step(x) for x in s])
    assert (
        cosine_step(0.0) == 0.0
        and cosine_step(1.0) == 1.0
        and cosine_step(0.5) == pytest.approx(0.5)
    )
    slope = np.diff(h) / np.diff(s)
    assert np.all(slope >= -1e-12)
    assert slope.max() == pytest.approx(math.pi / 2, rel=1e-4)
    # C¹: the slope is continuous (no jump larger than the step times the max curvature π²/2)
    assert np.abs(np.diff(slope)).max() < (math.pi**2 / 2) * (s[1] - s[0]) * 1.01


def test_ramp_starts_when_begun_and_reaches_target():
    ramp = Ramp(1.0, 0.5)
    assert ramp.value(5.0) == 0.0 and ramp.start is None and not ramp.finished(5.0)  # a pure query
    ramp.begin(2.0)
    ramp.begin(3.0)  # no effect once started
    assert ramp.value(2.0) == 0.0 and ramp.start == 2.0
    assert ramp.value(2.25) == pytest.approx(0.5)
    assert ramp.value(2.5) == 1.0 and ramp.finished(2.5) and not ramp.finished(2.49)


def test_scheduled_ramp_and_interruption_is_continuous():
    rise = Ramp(1.0, 1.0, start=1.0)
    assert rise.value(0.5) == 0.0  # before its start
    fall = Ramp(0.0, 1.0, h_from=1.0, start=1.3, previous=rise)
    h_at = rise.value(1.3)
    assert 0 < h_at < 1
    assert fall.value(1.3) == pytest.approx(h_at)
    assert fall.value(1.8) == pytest.approx(h_at / 2)
    assert fall.value(2.3) == 0.0


def test_zero_duration_switches_at_once():
    ramp = Ramp(1.0, 0.0, start=1.0)
    assert ramp.value(0.999) == 0.0 and ramp.value(1.0) == 1.0


def test_ramp_validation():
    with pytest.raises(ValueRangeError, match="duration must be >= 0"):
        Ramp(1.0, -1.0)
    with pytest.raises(ActivationError, match=r"\[0, 1\]"):
        Ramp(2.0, 1.0)


def test_scheduled_removal_after_scheduled_insertion():
    """Insert at 1.0 over 0.4 s, remove at 2.0 over 0.4 s, both scheduled up front."""
    rise = Ramp(1.0, 0.4, start=1.0)
    fall = Ramp(0.0, 0.4, h_from=1.0, start=2.0, previous=rise)
    times = [0.0, 0.9, 1.2, 1.4, 1.9, 2.2, 2.4]
    assert [fall.value(t) for t in times] == pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0, 0.5, 0.0])


def test_joint_limit_activation_paper_values():
    """Spec §4 with the paper's numbers: limits ±0.78 rad, β = 0.15 rad."""
    h = lambda q: joint_limit_activation(q, -0.78, 0.78, 0.15)  # noqa: E731
    for side in (-1.0, 1.0):
        assert h(side * 0.78) == 1.0 and h(side * 0.9) == 1.0
        assert h(side * 0.63) == 0.0 and h(0.0) == 0.0
        assert h(side * 0.705) == pytest.approx(0.5)
    q = np.linspace(-0.9, 0.9, 36001)
    values = np.array([h(x) for x in q])
    slope = np.diff(values) / np.diff(q)
    assert np.all(slope[q[1:] <= 0] <= 1e-12) and np.all(slope[q[:-1] >= 0] >= -1e-12)  # monotone
    assert np.abs(slope).max() == pytest.approx(np.pi / (2 * 0.15), rel=1e-3)
    assert np.abs(np.diff(slope)).max() < (np.pi / 0.15) ** 2 / 2 * (q[1] - q[0]) * 1.01  # C¹


def test_distance_activation():
    h = lambda d: distance_activation(d, 0.05, 0.1)  # noqa: E731
    assert h(0.0) == 1.0 and h(0.05) == 1.0 and h(0.1) == pytest.approx(0.5) and h(0.15) == 0.0
    d = np.linspace(0.0, 0.2, 2001)
    assert np.all(np.diff([h(x) for x in d]) <= 1e-12)


def test_singular_filter_activation():
    sf = SingularFilter(sigma_high=0.02, sigma_low=0.01)
    np.testing.assert_allclose(
        sf.activation(np.array([0.0, 0.01, 0.015, 0.02, 1.0])), [0, 0, 0.5, 1, 1]
    )


def test_direction_coupling_marginals_and_independence():
    """The coupling keeps each direction's marginal h(σ_i); far apart in σ it is the independent
    product of spec §3; at one σ the directions switch together; in between it is continuous."""
    band = SingularFilter(sigma_high=2.0, sigma_low=1.0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        sigma = np.sort(rng.uniform(1.0, 2.0, size=rng.integers(1, 5)))
        law = band.coupling(sigma)
        assert law.weights.sum() == pytest.approx(1.0) and np.all(law.weights >= 0.0)
        np.testing.assert_allclose(law.weights @ law.patterns, band.activation(sigma), atol=1e-12)
        assert law.patterns[-1].all()
    sigma = np.array([1.1, 1.4, 1.8])  # gaps ≥ 0.1 · band: independent
    law = band.coupling(sigma)
    h = band.activation(sigma)
    expected = {
        tuple(p): math.prod(hi if on else 1 - hi for hi, on in zip(h, p, strict=True))
        for p in itertools.product((False, True), repeat=3)
    }
    assert {tuple(p): w for p, w in zip(law.patterns, law.weights, strict=True)} == pytest.approx(
        expected
    )
    together = band.coupling(np.array([1.3, 1.3]))
    assert together.patterns.tolist() == [[False, False], [True, True]]
    # Patterns that separate two close directions weigh |h_i − h_j| + O((gap / width)²), width
    # = 0.1 · band: proportional to the gap.
    for gap in (1e-3, 1e-6):
        sigma = np.array([1.5, 1.5 + gap])
        h = band.activation(sigma)
        split = band.coupling(sigma).weights[1:-1].sum()  # patterns (off, on) and (on, off)
        assert split <= abs(h[1] - h[0]) + 2.5 * (gap / 0.1) ** 2 + 1e-15
    # Continuous in σ across the bond's width.
    sweep = [band.coupling(np.array([1.4, 1.4 + g])) for g in np.linspace(0.0, 0.12, 241)]
    every = list(itertools.product((False, True), repeat=2))
    laws = [dict(zip(map(tuple, c.patterns), c.weights, strict=True)) for c in sweep]
    weights = np.array([[law.get(p, 0.0) for p in every] for law in laws])
    assert np.abs(np.diff(weights, axis=0)).max() < 0.02


def test_direction_coupling_work_bound():
    """``independent`` bonds every direction beyond the first ones: the rest share one U."""
    band = SingularFilter(sigma_high=2.0, sigma_low=1.0)
    law = band.coupling(np.array([1.1, 1.3, 1.5, 1.7, 1.9]), independent=2)
    assert len(law.patterns) == 4 * 4  # 2 independent × (3 + 1 ordered atoms)
    h = band.activation(np.array([1.1, 1.3, 1.5, 1.7, 1.9]))
    np.testing.assert_allclose(law.weights @ law.patterns, h, atol=1e-12)
    assert len(band.coupling(np.array([1.1, 1.3, 1.5]), independent=0).patterns) == 4
    assert band.coupling(np.array([])).patterns.shape == (1, 0)
