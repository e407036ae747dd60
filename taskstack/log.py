"""The record of a closed-loop run, and its files: ``.npz`` (loads back with numpy) and ``.csv``.

One row per control tick. Per task: activation h (0 while scheduled, NaN once the task has left
the stack), error (target − actual), coordinates x and desired x_d (NaN where not evaluated).

npz keys: ``time`` (T,), ``q``, ``dq``, ``tau`` (T, n), ``joint_names`` (n,), ``task_names`` (K,),
``task_levels`` (K,), and per task ``activation/<task>`` (T,), ``error/<task>``, ``x/<task>``,
``x_desired/<task>`` (T, m), ``x_units/<task>`` (m,), ``kind/<task>`` (its kind, if not
"tracking"), and per filtered level
``singular_values/<level>``, ``singular_activation/<level>`` (T, d), and the engine's work per tick
``engine/subsets`` and ``engine/approximated`` (T,), ``limits/over_limit`` (T, n), and where
the controller saw another state than the robot's (noise, delay) ``true/q``, ``true/dq`` (T, n).
CSV columns: ``time``, ``q:<joint>``, ``dq:<joint>``, ``tau:<joint>`` (then ``q_true:<joint>``,
``dq_true:<joint>`` where recorded), ``h:<task>``, ``error:<task>:<i>``, ``x:<task>:<i>``,
``x_desired:<task>:<i>``. The task columns are what the controller saw.
"""

from __future__ import annotations

import csv
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Protocol, TypedDict

import numpy as np

from taskstack.errors import DataError, TaskError

_PER_TASK = ("error", "x", "x_desired")


class _Recorded(TypedDict, total=False):
    """The RunLog fields a log file may lack (written before they were recorded)."""

    subsets: np.ndarray
    approximated: np.ndarray
    over_limit: np.ndarray
    q_true: np.ndarray
    dq_true: np.ndarray


class JointTrajectory(NamedTuple):
    """Joint angles and velocities of every tick, (T, n), rad and rad/s."""

    q: np.ndarray
    dq: np.ndarray


@dataclass(frozen=True)
class RunLog:
    """Every tick of a closed-loop run (T ticks, n joints), SI units.

    Attributes:
        time: (T,), s, the time at which each torque was computed.
        q, dq: (T, n), rad and rad/s, the measured state the controller saw.
        tau: (T, n), N·m.
        joint_names: (n,) names of the columns of q, dq, tau.
        levels: task name → name of its level (at the last tick it was recorded: a moved task's new one).
        activation: task name → (T,) activation h.
        error: task name → (T, m) error (target − actual).
        x, x_desired: task name → (T, k) coordinates and their desired values.
        x_units: task name → unit of each coordinate ("m", "rad", ...; empty if unknown).
        kinds: task name → its task's ``kind`` ("tracking", "position_limit", "velocity_limit",
            "distance"; what taskstack.metrics reports of it).
        singular_values, singular_activation: level name → (T, d): for each level with a
            SingularFilter, σ_i of its directions (ascending, NaN-padded to the level's rows) and
            their activations h(σ_i) (spec §6).
        subsets: (T,) ordinary hierarchical solves the engine made at each tick (empty if not
            recorded).
        approximated: (T,) transitions combined by the ordered coupling at each tick because the
            work bound was reached (0: exact IDVA; empty if not recorded).
        over_limit: (T, n) bool, the joints whose torque limit the stack's torque exceeded at
            each tick, before any enforcement (empty if not recorded).
        q_true, dq_true: (T, n), rad and rad/s, the simulated robot's own state at each tick,
            recorded where the controller saw another one (noise, delay: Faults); empty
            otherwise, when ``q``, ``dq`` are that state. :meth:`robot_state` gives whichever.
    """

    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    joint_names: tuple[str, ...] = ()
    levels: dict[str, str] = field(default_factory=dict)
    activation: dict[str, np.ndarray] = field(default_factory=dict)
    error: dict[str, np.ndarray] = field(default_factory=dict)
    x: dict[str, np.ndarray] = field(default_factory=dict)
    x_desired: dict[str, np.ndarray] = field(default_factory=dict)
    x_units: dict[str, tuple[str, ...]] = field(default_factory=dict)
    kinds: dict[str, str] = field(default_factory=dict)
    singular_values: dict[str, np.ndarray] = field(default_factory=dict)
    singular_activation: dict[str, np.ndarray] = field(default_factory=dict)
    subsets: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    approximated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    over_limit: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    q_true: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    dq_true: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def robot_state(self) -> JointTrajectory:
        """What the robot itself did, (T, n) rad and rad/s: ``q_true``, ``dq_true`` where they
        were recorded, else ``q``, ``dq`` (the controller saw the true state)."""
        if self.q_true.size:
            return JointTrajectory(self.q_true, self.dq_true)
        return JointTrajectory(self.q, self.dq)

    @property
    def task_names(self) -> tuple[str, ...]:
        """Every task that was in the stack during the run, by first appearance."""
        return tuple(self.activation)

    def torque_steps(self) -> np.ndarray:
        """max_j |τ_j(k+1) − τ_j(k)| per tick (T − 1,), N·m."""
        return np.max(np.abs(np.diff(self.tau, axis=0)), axis=1)

    def max_torque_step(self) -> float:
        """Largest change of any joint torque between consecutive ticks, N·m."""
        return float(self.torque_steps().max()) if len(self.time) > 1 else 0.0

    # -- files ----------------------------------------------------------------------------------
    def save_npz(self, path: str | Path) -> Path:
        """Write the log as a compressed ``.npz``; returns the path. ``RunLog.load`` reads it."""
        path = Path(path)
        arrays: dict[str, np.ndarray] = {
            "time": self.time,
            "q": self.q,
            "dq": self.dq,
            "tau": self.tau,
            "joint_names": np.array(self.joint_names, dtype=str),
            "task_names": np.array(self.task_names, dtype=str),
            "task_levels": np.array([self.levels.get(n, "") for n in self.task_names], dtype=str),
        }
        for name in self.task_names:
            arrays[f"activation/{name}"] = self.activation[name]
            for kind in _PER_TASK:
                values = getattr(self, kind)
                if name in values:
                    arrays[f"{kind}/{name}"] = values[name]
            if self.x_units.get(name):
                arrays[f"x_units/{name}"] = np.array(self.x_units[name], dtype=str)
            if self.kinds.get(name, "tracking") != "tracking":
                arrays[f"kind/{name}"] = np.array(self.kinds[name], dtype=str)
        for level, values in self.singular_values.items():
            arrays[f"singular_values/{level}"] = values
            arrays[f"singular_activation/{level}"] = self.singular_activation[level]
        arrays["engine/subsets"] = np.asarray(self.subsets)
        arrays["engine/approximated"] = np.asarray(self.approximated)
        arrays["limits/over_limit"] = np.asarray(self.over_limit, dtype=bool)
        if self.q_true.size:
            arrays["true/q"], arrays["true/dq"] = self.q_true, self.dq_true
        path.parent.mkdir(parents=True, exist_ok=True)
        # numpy's stub lets **kwds fill allow_pickle (numpy >= 2.1); no key here is that name
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
        return path

    def save_csv(self, path: str | Path) -> Path:
        """Write the log as CSV, one row per tick (columns in the module docstring)."""
        path = Path(path)
        header = ["time"]
        columns = [self.time[:, None]]
        joints = [("q", self.q), ("dq", self.dq), ("tau", self.tau)]
        if self.q_true.size:  # the robot's own state, where the controller saw another
            joints += [("q_true", self.q_true), ("dq_true", self.dq_true)]
        for kind, values in joints:
            header += [f"{kind}:{joint}" for joint in self.joint_names]
            columns.append(values)
        for name in self.task_names:
            header.append(f"h:{name}")
            columns.append(self.activation[name][:, None])
            for kind in _PER_TASK:
                values = getattr(self, kind).get(name)
                if values is not None:
                    header += [f"{kind}:{name}:{i}" for i in range(values.shape[1])]
                    columns.append(values)
        table = np.hstack(columns)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(header)
            writer.writerows([f"{v:.9g}" for v in row] for row in table)
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Read a log written by :meth:`save_npz`.

        Raises:
            DataError: no file, or a file that is not a complete, consistent run log (corrupt,
                truncated, another program's, arrays of inconsistent lengths).
        """
        path = Path(path)
        if not path.is_file():
            raise DataError(f"no run log at {path}")
        what = f"{path} is not a run log written by RunLog.save_npz"
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, RuntimeError,
                NotImplementedError) as exc:  # fmt: skip
            raise DataError(f"{what}: {_reason(exc)}") from None
        if not isinstance(data, np.lib.npyio.NpzFile):  # a plain .npy array
            raise DataError(f"{what}: it holds one array, not the arrays of a run log")
        with data:
            missing = {"time", "q", "dq", "tau", "joint_names", "task_names"} - set(data.files)
            if missing:
                raise DataError(f"{what}: it lacks {sorted(missing)}")
            try:
                log = cls._from_arrays(data)
            except (KeyError, ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile,
                    zlib.error, RuntimeError, NotImplementedError) as exc:  # fmt: skip
                raise DataError(f"{what}: {_reason(exc)}") from None
        log._check_consistent(what)
        return log

    @classmethod
    def _from_arrays(cls, data: np.lib.npyio.NpzFile) -> RunLog:
        for key in ("task_names", "joint_names"):
            if data[key].ndim != 1:
                raise ValueError(f"{key} has shape {data[key].shape}, expected a list of names")
        names = [str(n) for n in data["task_names"]]
        levels = [str(lv) for lv in data["task_levels"]] if "task_levels" in data.files else []
        if len(levels) != len(names):
            raise ValueError(f"{len(names)} task names but {len(levels)} task levels")
        per_task = {
            kind: {n: data[f"{kind}/{n}"] for n in names if f"{kind}/{n}" in data.files}
            for kind in _PER_TASK
        }
        missing = [n for n in names if f"activation/{n}" not in data.files]
        if missing:
            raise ValueError(f"no activation for the tasks {missing}")
        recorded: _Recorded = {}  # what older logs lack: the defaults then
        if "engine/subsets" in data.files:
            recorded["subsets"] = data["engine/subsets"]
        if "engine/approximated" in data.files:
            recorded["approximated"] = data["engine/approximated"]
        if "limits/over_limit" in data.files:
            recorded["over_limit"] = data["limits/over_limit"]
        if "true/q" in data.files or "true/dq" in data.files:
            if not ("true/q" in data.files and "true/dq" in data.files):
                raise ValueError("it holds one of true/q and true/dq without the other")
            recorded["q_true"], recorded["dq_true"] = data["true/q"], data["true/dq"]
        return cls(
            time=data["time"],
            q=data["q"],
            dq=data["dq"],
            tau=data["tau"],
            joint_names=tuple(str(j) for j in data["joint_names"]),
            levels=dict(zip(names, levels, strict=True)),
            activation={n: data[f"activation/{n}"] for n in names},
            x_units={
                n: tuple(str(u) for u in data[f"x_units/{n}"])
                for n in names
                if f"x_units/{n}" in data.files
            },
            kinds={
                n: str(data[f"kind/{n}"]) if f"kind/{n}" in data.files else "tracking"
                for n in names
            },
            singular_values={
                key.split("/", 1)[1]: data[key]
                for key in data.files
                if key.startswith("singular_values/")
            },
            singular_activation={
                key.split("/", 1)[1]: data[key]
                for key in data.files
                if key.startswith("singular_activation/")
            },
            error=per_task["error"],
            x=per_task["x"],
            x_desired=per_task["x_desired"],
            **recorded,
        )

    def _check_consistent(self, what: str) -> None:
        """Every per-tick array has T rows, every joint array n columns; else DataError."""
        ticks, n = len(self.time), len(self.joint_names)
        problems = []
        if self.time.ndim != 1:
            problems.append(f"time has shape {self.time.shape}, expected (T,)")
        numeric = {"time": self.time, "q": self.q, "dq": self.dq, "tau": self.tau}
        numeric |= {f"activation/{k}": v for k, v in self.activation.items()}
        for kind in _PER_TASK:
            numeric |= {f"{kind}/{k}": v for k, v in getattr(self, kind).items()}
        for key, value in numeric.items():
            if value.dtype.kind not in "fiu":
                problems.append(f"{key} holds {value.dtype} values, not real numbers")
        for key, value in self.activation.items():
            if value.ndim != 1:
                problems.append(f"activation/{key} has shape {value.shape}, expected (T,)")
        for kind in _PER_TASK:
            for key, value in getattr(self, kind).items():
                if value.ndim != 2:
                    problems.append(f"{kind}/{key} has shape {value.shape}, expected (T, m)")
        if self.over_limit.size and self.over_limit.shape != (ticks, n):
            problems.append(
                f"limits/over_limit has shape {self.over_limit.shape}, expected ({ticks}, {n})"
            )
        if self.q_true.size or self.dq_true.size:
            for key in ("q_true", "dq_true"):
                if getattr(self, key).shape != (ticks, n):
                    problems.append(
                        f"true/{key[:-5]} has shape {getattr(self, key).shape}, "
                        f"expected ({ticks}, {n})"
                    )
        for key in ("q", "dq", "tau"):
            if getattr(self, key).shape != (ticks, n):
                problems.append(
                    f"{key} has shape {getattr(self, key).shape}, expected ({ticks}, {n})"
                )
        columns: list[tuple[str, np.ndarray]] = [
            (f"activation/{k}", v) for k, v in self.activation.items()
        ]
        for kind in _PER_TASK:
            columns += [(f"{kind}/{k}", v) for k, v in getattr(self, kind).items()]
        for kind in ("singular_values", "singular_activation"):
            columns += [(f"{kind}/{k}", v) for k, v in getattr(self, kind).items()]
        for key in ("subsets", "approximated"):
            value = getattr(self, key)
            if len(value):
                columns.append((f"engine/{key}", value))
        if self.over_limit.size:
            columns.append(("limits/over_limit", self.over_limit))
        for key, value in columns:
            if value.ndim == 0 or len(value) != ticks:
                problems.append(
                    f"{key} has {len(value) if value.ndim else 0} rows, expected {ticks}"
                )
        if problems:
            raise DataError(f"{what}: its arrays are inconsistent: " + "; ".join(problems))


def _reason(exc: BaseException) -> str:
    """``exc``'s message without numpy's advice to load pickles (never wanted here)."""
    text = str(exc) or type(exc).__name__
    if "allow_pickle" in text:
        return "it holds Python objects (pickled arrays), which a run log never does"
    return text


class TaskRow(Protocol):
    """What the recorder reads of one task at one tick (a controller's ``TaskRecord``); read-only,
    as a NamedTuple's fields are."""

    @property
    def level(self) -> str: ...
    @property
    def activation(self) -> float: ...
    @property
    def error(self) -> np.ndarray | None: ...
    @property
    def x(self) -> np.ndarray | None: ...
    @property
    def x_desired(self) -> np.ndarray | None: ...
    @property
    def x_units(self) -> tuple[str, ...]: ...
    @property
    def kind(self) -> str: ...


class _Columns:
    """Arrays with one row per tick that grow (doubling) as ticks are added, NaN where unset."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.arrays: dict[str, np.ndarray] = {}

    def get(self, key: str, width: int | None = None) -> np.ndarray:
        """The column ``key``, (capacity,) or (capacity, width), made (NaN) on first use."""
        array = self.arrays.get(key)
        if array is None:
            shape = (self.capacity,) if width is None else (self.capacity, width)
            array = self.arrays[key] = np.full(shape, np.nan)
        return array

    def widen(self, key: str, width: int) -> np.ndarray:
        """The 2-D column ``key`` with at least ``width`` columns (new ones NaN)."""
        array = self.get(key, width)
        if array.shape[1] < width:
            wider = np.full((self.capacity, width), np.nan)
            wider[:, : array.shape[1]] = array
            array = self.arrays[key] = wider
        return array

    def grow(self, needed: int) -> None:
        """Room for ``needed`` rows in every column (at least doubling)."""
        if needed <= self.capacity:
            return
        capacity = max(needed, 2 * self.capacity)
        for key, array in self.arrays.items():
            grown = np.full((capacity, *array.shape[1:]), np.nan)
            grown[: self.capacity] = array
            self.arrays[key] = grown
        self.capacity = capacity


class LogRecorder:
    """Builds a :class:`RunLog` tick by tick, in memory that grows with the run (it never
    allocates for ticks that have not run), so that a run that stops early still has the log of
    every tick it made: :meth:`log` at any time.

        recorder = LogRecorder(joint_names)
        recorder.append(t, q, dq, tau, record.tasks, subsets, approximated, singular)
        recorder.log()   # the RunLog of the ticks so far
    """

    #: Ticks allocated at first; the columns double when full.
    CHUNK = 1024

    def __init__(self, joint_names: Iterable[str], capacity: int = CHUNK) -> None:
        self.joint_names = tuple(joint_names)
        self._n = len(self.joint_names)
        self._columns = _Columns(max(1, int(capacity)))
        self._ticks = 0
        self._levels: dict[str, str] = {}
        self._units: dict[str, tuple[str, ...]] = {}
        self._kinds: dict[str, str] = {}
        self._widths: dict[str, int] = {}  # per-task column widths, checked every tick
        self._tasks: list[str] = []
        self._singular: list[str] = []
        self._true_state = False  # whether the ticks carry the robot's own state

    def __len__(self) -> int:
        return self._ticks

    def append(
        self,
        time: float,
        q: np.ndarray,
        dq: np.ndarray,
        tau: np.ndarray,
        tasks: Mapping[str, TaskRow],
        subsets: int = 0,
        approximated: int = 0,
        singular: Iterable[tuple[str, tuple[tuple[float, float], ...]]] = (),
        over_limit: Iterable[int] = (),
        true_state: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """One tick: the state the controller saw (time s, q rad, q̇ rad/s), its torque (N·m),
        its task records, the engine's work, (level name, (σ, h) directions) per filtered level,
        the indices of the joints over their torque limit, and the robot's own (q, q̇) where the
        controller saw another (give it at every tick of the run or at none)."""
        k = self._ticks
        columns = self._columns
        columns.grow(k + 1)
        n = self._n
        columns.get("time")[k] = time
        columns.get("q", n)[k] = q
        columns.get("dq", n)[k] = dq
        columns.get("tau", n)[k] = tau
        columns.get("engine/subsets")[k] = subsets
        columns.get("engine/approximated")[k] = approximated
        if (true_state is not None) != self._true_state and k > 0:
            raise TaskError(
                "LogRecorder.append: the robot's own state (true_state) is given at every tick "
                f"of a run or at none; tick {k} " + ("lacks it" if self._true_state else "has it")
            )
        self._true_state = true_state is not None
        if true_state is not None:
            columns.get("true/q", n)[k], columns.get("true/dq", n)[k] = true_state
        over = columns.get("limits/over_limit", n)
        over[k] = 0.0
        for j in over_limit:
            over[k, j] = 1.0
        for name, task in tasks.items():
            if name not in self._levels:
                self._tasks.append(name)
            self._levels[name] = task.level  # the latest: a moved task's new level
            if task.x_units and name not in self._units:
                self._units[name] = task.x_units
            self._kinds.setdefault(name, getattr(task, "kind", "tracking"))
            columns.get(f"activation/{name}")[k] = task.activation
            for kind in _PER_TASK:
                value = getattr(task, kind)
                if value is None:
                    continue
                key = f"{kind}/{name}"
                width = self._widths.setdefault(key, len(value))
                if width != len(value):
                    raise TaskError(
                        f"task name {name!r} was used by tasks of different {kind} sizes "
                        f"({width} and {len(value)}) in one run; give them distinct names"
                    )
                columns.get(key, width)[k] = value
        for level, directions in singular:
            if level not in self._singular:
                self._singular.append(level)
            width = max(len(directions), 1)  # widened as more directions appear, NaN before
            sigma = columns.widen(f"singular_values/{level}", width)
            h = columns.widen(f"singular_activation/{level}", sigma.shape[1])
            for i, (s, a) in enumerate(directions):
                sigma[k, i], h[k, i] = s, a
        self._ticks = k + 1

    def log(self) -> RunLog:
        """The RunLog of every tick appended so far (read-only views of the recorder's
        arrays: later ticks do not change it)."""
        T = self._ticks
        arrays = {}
        for key, array in self._columns.arrays.items():
            view = array[:T]
            view.setflags(write=False)
            arrays[key] = view

        def column(key: str, width: int | None = None) -> np.ndarray:
            if key in arrays:
                return arrays[key]
            return np.zeros((T,) if width is None else (T, width))

        per_task = {
            kind: {
                name: arrays[f"{kind}/{name}"] for name in self._tasks if f"{kind}/{name}" in arrays
            }
            for kind in _PER_TASK
        }
        return RunLog(
            column("time"),
            column("q", self._n),
            column("dq", self._n),
            column("tau", self._n),
            joint_names=self.joint_names,
            levels=dict(self._levels),
            activation={
                name: arrays.get(f"activation/{name}", np.full(T, np.nan)) for name in self._tasks
            },
            x_units=dict(self._units),
            kinds={name: self._kinds.get(name, "tracking") for name in self._tasks},
            singular_values={
                lv: arrays[f"singular_values/{lv}"]
                for lv in self._singular
                if f"singular_values/{lv}" in arrays
            },
            singular_activation={
                lv: arrays[f"singular_activation/{lv}"]
                for lv in self._singular
                if f"singular_activation/{lv}" in arrays
            },
            subsets=column("engine/subsets").astype(int),
            approximated=column("engine/approximated").astype(int),
            over_limit=column("limits/over_limit", self._n) > 0.0,
            q_true=arrays.get("true/q", np.zeros((0, 0))),
            dq_true=arrays.get("true/dq", np.zeros((0, 0))),
            **per_task,
        )
