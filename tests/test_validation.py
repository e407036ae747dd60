"""taskstack.validation: the public input checks (normalised values, messages that name the
argument, what was expected and what was given)."""

from __future__ import annotations

import numpy as np
import pytest

from taskstack.errors import (
    NonFiniteError,
    ShapeError,
    TaskError,
    UnknownJointError,
    ValueRangeError,
)
from taskstack.validation import (
    as_activation,
    as_array,
    as_gain,
    as_in_interval,
    as_joint_names,
    as_positive,
    per_joint,
)


def test_as_array_shapes_and_finiteness():
    given = np.zeros(3)
    assert as_array("x", given, (3,)) is given  # the control loop's case: no copy
    np.testing.assert_array_equal(as_array("x", [[1, 2]], (None, 2)), [[1.0, 2.0]])
    assert as_array("x", [[1, 2, 3]]).shape == (1, 3)  # any shape
    with pytest.raises(ShapeError, match=r"x must have shape \(3,\), got \(2,\)"):
        as_array("x", [1.0, 2.0], (3,))
    with pytest.raises(ShapeError, match=r"x must be a numeric array of shape \(any, 2\)"):
        as_array("x", "ab", (None, 2))
    with pytest.raises(NonFiniteError, match="x holds non-finite values"):
        as_array("x", [np.nan])


def test_scalars_in_range():
    assert as_positive("eta", 2) == 2.0 and as_positive("gap", 0, allow_zero=True) == 0.0
    with pytest.raises(ValueRangeError, match=r"eta must be > 0, got 0\.0"):
        as_positive("eta", 0)
    with pytest.raises(ShapeError, match=r"eta must be a number, got \[1, 2\]"):
        as_positive("eta", [1, 2])
    assert as_in_interval("r", 0.5, 0.0, 1.0) == 0.5
    assert as_in_interval("r", 1.0, 0.0, 1.0, closed=(False, True)) == 1.0
    with pytest.raises(ValueRangeError, match=r"r must lie in \(0, 1\), got 1.0"):
        as_in_interval("r", 1.0, 0.0, 1.0)
    with pytest.raises(NonFiniteError):
        as_in_interval("r", float("inf"), 0.0, 1.0)
    assert as_activation("h", 1) == 1.0


def test_gains_scalar_or_per_coordinate():
    np.testing.assert_array_equal(as_gain("kp", 400, 3), [400.0] * 3)
    np.testing.assert_array_equal(as_gain("kp", [1, 2, 3], 3), [1.0, 2.0, 3.0])
    assert as_gain("kp", 1.0, 2).flags.writeable
    with pytest.raises(ValueRangeError, match="kp must be >= 0"):
        as_gain("kp", -1.0, 3)
    with pytest.raises(ShapeError, match=r"kp must have shape \(3,\), got \(2,\)"):
        as_gain("kp", [1.0, 2.0], 3)


def test_joint_names_and_per_joint_values(dynamics):
    model = dynamics.model
    assert as_joint_names(None) is None
    assert as_joint_names(["base_yaw", "wrist_pitch"]) == ("base_yaw", "wrist_pitch")
    with pytest.raises(TaskError, match=r"got the string 'base_yaw' \(write \['base_yaw'\]\)"):
        as_joint_names("base_yaw")
    for bad in ([], ["a", "a"], [1]):
        with pytest.raises(TaskError, match="non-empty sequence of distinct joint names"):
            as_joint_names(bad)  # type: ignore[arg-type]
    default = np.arange(6.0)
    np.testing.assert_array_equal(per_joint("buffer", None, model, default), default)
    np.testing.assert_array_equal(per_joint("buffer", 0.1, model, default), [0.1] * 6)
    mapped = per_joint("buffer", {"wrist_pitch": 9.0}, model, default)
    np.testing.assert_array_equal(mapped, [0, 1, 2, 3, 9, 5])
    with pytest.raises(ShapeError, match="a sequence of 6 values in the order"):
        per_joint("buffer", [0.1, 0.2], model, default)
    with pytest.raises(UnknownJointError, match="valid joints: 'base_yaw'"):
        per_joint("buffer", {"nope": 1.0}, model, default)
