"""RunLog files: the .npz loads back exactly, the CSV has one row per tick and named columns."""

from __future__ import annotations

import contextlib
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


def test_the_robots_own_state_round_trips_and_is_what_robot_state_gives(tmp_path):
    """q_true, dq_true (recorded where the controller saw another state) load back; without them
    robot_state() is q, dq; with arrays of the wrong shape the file is refused."""
    import dataclasses

    log = _log()
    assert log.q_true.size == 0 and log.robot_state().q is log.q
    true = dataclasses.replace(log, q_true=log.q + 1.0, dq_true=log.dq - 1.0)
    back = RunLog.load(true.save_npz(tmp_path / "true.npz"))
    np.testing.assert_array_equal(back.robot_state().q, log.q + 1.0)
    np.testing.assert_array_equal(back.robot_state().dq, log.dq - 1.0)
    np.testing.assert_array_equal(back.q, log.q)  # what the controller saw, kept apart
    assert RunLog.load(log.save_npz(tmp_path / "seen.npz")).q_true.size == 0
    with true.save_csv(tmp_path / "true.csv").open(newline="") as stream:  # with the robot's
        header = next(csv.reader(stream))
    assert "q_true:a" in header and "dq_true:b" in header
    bad = dataclasses.replace(log, q_true=log.q[:3], dq_true=log.dq[:3])
    with pytest.raises(DataError, match=r"true/q has shape \(3, 2\), expected \(5, 2\)"):
        RunLog.load(bad.save_npz(tmp_path / "bad.npz"))


def test_the_recorder_takes_the_robots_state_at_every_tick_or_none():
    from taskstack.errors import TaskError
    from taskstack.log import LogRecorder

    recorder = LogRecorder(("a", "b"))
    for k in range(3):
        recorder.append(0.002 * k, np.zeros(2), np.zeros(2), np.zeros(2), {},
                        true_state=(np.full(2, k), np.ones(2)))  # fmt: skip
    log = recorder.log()  # a partial log as well: the ticks so far
    np.testing.assert_array_equal(log.robot_state().q[:, 0], [0, 1, 2])
    with pytest.raises(TaskError, match="tick 3 lacks it"):
        recorder.append(0.006, np.zeros(2), np.zeros(2), np.zeros(2), {})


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


# -- LogRecorder: a log that grows with the run ----------------------------------------------------
class _Row:
    """A task's record at one tick, as the recorder reads it."""

    def __init__(self, level: str, h: float, error=None, x=None, x_desired=None, units=()):
        self.level, self.activation, self.x_units = level, h, units
        self.error, self.x, self.x_desired = error, x, x_desired


def test_recorder_grows_from_one_chunk_and_keeps_every_tick():
    from taskstack.log import LogRecorder

    recorder = LogRecorder(("a", "b"), capacity=4)
    ticks = 37  # several doublings past the first 4
    for k in range(ticks):
        rows = {"pose": _Row("main", 1.0, error=np.full(3, k), units=("m", "m", "m"))}
        if k >= 10:  # a task that appears later: NaN before
            rows["late"] = _Row("top", 0.5, x=np.array([k, -k]))
        directions = tuple((0.1 * i + k, 0.5) for i in range(1 + k // 20))  # widens at k = 20
        recorder.append(
            0.002 * k, np.full(2, k), np.zeros(2), np.full(2, -k), rows, 1 + k, k % 2,
            [("f", directions)],
        )  # fmt: skip
        assert len(recorder) == k + 1
    assert recorder._columns.capacity == 64  # 4 → 8 → 16 → 32 → 64: never the whole run ahead
    log = recorder.log()
    assert log.time.shape == (ticks,) and log.q.shape == (ticks, 2)
    np.testing.assert_array_equal(log.q[:, 0], np.arange(ticks))
    np.testing.assert_array_equal(log.error["pose"][:, 0], np.arange(ticks))
    assert (
        np.isnan(log.activation["late"][:10]).all() and (log.activation["late"][10:] == 0.5).all()
    )
    np.testing.assert_array_equal(log.x["late"][10:, 1], -np.arange(10, ticks))
    assert log.singular_values["f"].shape == (ticks, 2)
    assert np.isnan(log.singular_values["f"][:20, 1]).all()
    np.testing.assert_allclose(log.singular_values["f"][20:, 1], 0.1 + np.arange(20, ticks))
    np.testing.assert_array_equal(log.subsets, 1 + np.arange(ticks))
    assert log.subsets.dtype.kind == "i" and log.levels == {"pose": "main", "late": "top"}
    assert log.x_units == {"pose": ("m", "m", "m")}


def test_recorder_refuses_one_name_for_two_sizes_and_logs_nothing_yet():
    from taskstack.errors import TaskError
    from taskstack.log import LogRecorder

    recorder = LogRecorder(("a",))
    empty = recorder.log()
    assert empty.time.shape == (0,) and empty.q.shape == (0, 1)
    recorder.append(0.0, np.zeros(1), np.zeros(1), np.zeros(1), {"t": _Row("l", 1.0, x=np.ones(2))})
    with pytest.raises(TaskError, match="different x sizes"):
        recorder.append(
            0.1, np.zeros(1), np.zeros(1), np.zeros(1), {"t": _Row("l", 1.0, x=np.ones(3))}
        )


# -- RunLog.load: every bad file is a DataError that says what is wrong ---------------------------
def _saved(tmp_path, **changes):
    """A valid log's arrays with some replaced (None: removed), saved as one npz."""
    path = _log().save_npz(tmp_path / "good.npz")
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    for key, value in changes.items():
        key = key.replace("__", "/")
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    out = tmp_path / "changed.npz"
    np.savez(out, **arrays)
    return out


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.write_bytes(b"PK\x03\x04" + b"\x00" * 40) and p, "is not a run log"),
        (lambda p: p.write_bytes(bytes(range(256)) * 4) and p, "is not a run log"),
        (lambda p: (np.save(p.with_suffix(".npy"), np.zeros(3)), p.with_suffix(".npy"))[1],
         "holds one array"),
    ],
    ids=["zip header only", "random bytes", "a plain .npy"],
)  # fmt: skip
def test_load_refuses_what_is_not_a_zip_of_arrays(tmp_path, make, message):
    path = make(tmp_path / "bad.npz")
    with pytest.raises(DataError, match=message) as info:
        RunLog.load(path)
    assert "allow_pickle" not in str(info.value)


def test_load_refuses_a_truncated_file(tmp_path):
    good = _log().save_npz(tmp_path / "log.npz").read_bytes()
    for cut in (len(good) // 2, len(good) - 30, 100):
        path = tmp_path / f"cut{cut}.npz"
        path.write_bytes(good[:cut])
        with pytest.raises(DataError, match="is not a run log"):
            RunLog.load(path)


def test_load_refuses_pickled_objects_without_advising_pickle(tmp_path):
    path = _saved(tmp_path, joint_names=np.array([{"a": 1}, None], dtype=object))
    with pytest.raises(DataError, match="Python objects") as info:
        RunLog.load(path)
    assert "allow_pickle" not in str(info.value)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"q": np.zeros((4, 2))}, r"q has shape \(4, 2\), expected \(5, 2\)"),
        ({"tau": np.zeros((5, 3))}, r"tau has shape \(5, 3\), expected \(5, 2\)"),
        ({"activation__late": np.zeros(3)}, "activation/late has 3 rows, expected 5"),
        ({"error__pose:tool0": np.zeros((6, 3))}, "error/pose:tool0 has 6 rows"),
        ({"engine__subsets": np.zeros(2)}, "engine/subsets has 2 rows"),
        ({"time": np.zeros((5, 1))}, r"time has shape \(5, 1\)"),
        ({"activation__late": None}, r"no activation for the tasks \['late'\]"),
        ({"task_levels": np.array(["main"])}, "2 task names but 1 task levels"),
        ({"tau": None}, r"lacks \['tau'\]"),
    ],
    ids=["q rows", "tau columns", "activation rows", "error rows", "engine rows", "time 2-D",
         "activation missing", "levels missing", "tau missing"],
)  # fmt: skip
def test_load_refuses_inconsistent_arrays(tmp_path, changes, message):
    with pytest.raises(DataError, match=message):
        RunLog.load(_saved(tmp_path, **changes))


def test_load_gives_data_error_for_any_bit_flip(tmp_path):
    """Random single-bit corruptions of a saved log: it loads, or DataError — never another
    exception (compression method, encryption flag, CRC, sizes, array headers)."""
    good = bytearray(_log().save_npz(tmp_path / "log.npz").read_bytes())
    rng = np.random.default_rng(0)
    path = tmp_path / "flipped.npz"
    for _ in range(400):
        data = bytearray(good)
        offset = int(rng.integers(len(data)))
        data[offset] ^= 1 << int(rng.integers(8))
        path.write_bytes(bytes(data))
        with contextlib.suppress(DataError):
            RunLog.load(path)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"task_names": np.array("pose:tool0")}, "task_names has shape"),
        ({"time": np.array(["a"] * 5)}, "time holds <U1 values, not real numbers"),
        ({"activation__late": np.zeros((5, 2))}, r"activation/late has shape \(5, 2\)"),
        ({"error__pose:tool0": np.zeros(5)}, r"error/pose:tool0 has shape \(5,\)"),
        ({"q": np.zeros((5, 2), dtype=complex)}, "q holds complex128 values"),
        ({"limits__over_limit": np.zeros((5, 3), dtype=bool)}, r"over_limit has shape \(5, 3\)"),
    ],
    ids=["0-d names", "text time", "2-D activation", "1-D error", "complex q", "limits width"],
)
def test_load_refuses_arrays_of_the_wrong_kind(tmp_path, changes, message):
    with pytest.raises(DataError, match=message):
        RunLog.load(_saved(tmp_path, **changes))


def test_recorder_logs_are_read_only_snapshots():
    from taskstack.log import LogRecorder

    recorder = LogRecorder(("a",), capacity=8)
    row = {"t": _Row("l", 1.0, x=np.ones(1))}
    recorder.append(0.0, np.zeros(1), np.zeros(1), np.ones(1), row)
    early = recorder.log()
    with pytest.raises(ValueError, match="read-only"):
        early.tau[0, 0] = 99.0
    recorder.append(0.1, np.zeros(1), np.zeros(1), np.full(1, 2.0), row)
    assert early.tau.shape == (1, 1) and recorder.log().tau[1, 0] == 2.0
