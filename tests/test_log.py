"""RunLog files: the .npz loads back exactly, the CSV has one row per tick and named columns."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from taskstack.errors import DataError
from taskstack.log import RunLog


def _log() -> RunLog:
    rng = np.random.default_rng(0)
    t = np.arange(5) * 0.002
    late = np.array([0.0, 0.0, 0.5, 1.0, np.nan])
    return RunLog(
        t,
        rng.normal(size=(5, 2)),
        rng.normal(size=(5, 2)),
        rng.normal(size=(5, 2)),
        joint_names=("a", "b"),
        levels={"pose:tool0": "main", "late": "top"},
        activation={"pose:tool0": np.ones(5), "late": late},
        error={"pose:tool0": rng.normal(size=(5, 3))},
        x={"pose:tool0": rng.normal(size=(5, 3))},
        x_desired={"pose:tool0": rng.normal(size=(5, 3))},
        x_units={"pose:tool0": ("m", "m", "m")},
        subsets=np.array([1, 1, 4, 12, 1]),
        approximated=np.array([0, 0, 0, 2, 0]),
    )


def test_npz_round_trip(tmp_path):
    log = _log()
    back = RunLog.load(log.save_npz(tmp_path / "sub" / "log.npz"))
    for field in ("time", "q", "dq", "tau"):
        np.testing.assert_array_equal(getattr(back, field), getattr(log, field))
    assert back.joint_names == ("a", "b") and back.task_names == ("pose:tool0", "late")
    assert back.levels == log.levels and back.x_units == log.x_units
    np.testing.assert_array_equal(back.activation["late"], log.activation["late"])  # NaN kept
    np.testing.assert_array_equal(back.subsets, log.subsets)  # the engine's work per tick
    np.testing.assert_array_equal(back.approximated, log.approximated)
    for kind in ("error", "x", "x_desired"):
        np.testing.assert_array_equal(
            getattr(back, kind)["pose:tool0"], getattr(log, kind)["pose:tool0"]
        )
    data = np.load(tmp_path / "sub" / "log.npz")  # plain numpy reads it too
    assert data["q"].shape == (5, 2)


def test_csv(tmp_path):
    log = _log()
    with log.save_csv(tmp_path / "log.csv").open() as stream:
        rows = list(csv.reader(stream))
    header = rows[0]
    assert (
        header[:3] == ["time", "q:a", "q:b"]
        and "h:late" in header
        and "x_desired:pose:tool0:2" in header
    )
    assert len(rows) == 6 and all(len(r) == len(header) for r in rows)
    assert float(rows[3][header.index("h:late")]) == 0.5
    assert rows[5][header.index("h:late")] == "nan"


def test_steps_and_missing_file(tmp_path):
    log = _log()
    np.testing.assert_allclose(log.torque_steps(), np.abs(np.diff(log.tau, axis=0)).max(axis=1))
    with pytest.raises(DataError, match="no run log"):
        RunLog.load(tmp_path / "none.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(DataError, match="is not a run log"):
        RunLog.load(tmp_path / "text.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(2))
    with pytest.raises(DataError, match="lacks"):
        RunLog.load(tmp_path / "other.npz")
