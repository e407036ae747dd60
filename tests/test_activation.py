"""Activation ramps: C¹ cosine steps, scheduling, interruption without a jump."""

from __future__ import annotations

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
