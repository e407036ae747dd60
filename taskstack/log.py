"""The record of a closed-loop run, and its files: ``.npz`` (loads back with numpy) and ``.csv``.

One row per control tick. Per task: activation h (0 while scheduled, NaN once the task has left
the stack), error (target − actual), coordinates x and desired x_d (NaN where not evaluated).

npz keys: ``time`` (T,), ``q``, ``dq``, ``tau`` (T, n), ``joint_names`` (n,), ``task_names`` (K,),
``task_levels`` (K,), and per task ``activation/<task>`` (T,), ``error/<task>``, ``x/<task>``,
``x_desired/<task>`` (T, m), ``x_units/<task>`` (m,), and per filtered level
``singular_values/<level>``, ``singular_activation/<level>`` (T, d), and the engine's work per tick
``engine/subsets`` and ``engine/approximated`` (T,). CSV columns: ``time``, ``q:<joint>``,
``dq:<joint>``, ``tau:<joint>``, ``h:<task>``, ``error:<task>:<i>``, ``x:<task>:<i>``,
``x_desired:<task>:<i>``.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taskstack.errors import DataError

__all__ = ["RunLog"]

_PER_TASK = ("error", "x", "x_desired")


@dataclass(frozen=True)
class RunLog:
    """Every tick of a closed-loop run (T ticks, n joints), SI units.

    Attributes:
        time: (T,), s, the time at which each torque was computed.
        q, dq: (T, n), rad and rad/s, the measured state the controller saw.
        tau: (T, n), N·m.
        joint_names: (n,) names of the columns of q, dq, tau.
        levels: task name → name of its level.
        activation: task name → (T,) activation h.
        error: task name → (T, m) error (target − actual).
        x, x_desired: task name → (T, k) coordinates and their desired values.
        x_units: task name → unit of each coordinate ("m", "rad", ...; empty if unknown).
        singular_values, singular_activation: level name → (T, d): for each level with a
            SingularFilter, σ_i of its directions (ascending, NaN-padded to the level's rows) and
            their activations h(σ_i) (spec §6).
        subsets: (T,) ordinary hierarchical solves the engine made at each tick (empty if not
            recorded).
        approximated: (T,) transitions combined by the ordered coupling at each tick because the
            work bound was reached (0: exact IDVA; empty if not recorded).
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
    singular_values: dict[str, np.ndarray] = field(default_factory=dict)
    singular_activation: dict[str, np.ndarray] = field(default_factory=dict)
    subsets: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    approximated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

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
        for level, values in self.singular_values.items():
            arrays[f"singular_values/{level}"] = values
            arrays[f"singular_activation/{level}"] = self.singular_activation[level]
        arrays["engine/subsets"] = np.asarray(self.subsets)
        arrays["engine/approximated"] = np.asarray(self.approximated)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **arrays)
        return path

    def save_csv(self, path: str | Path) -> Path:
        """Write the log as CSV, one row per tick (columns in the module docstring)."""
        path = Path(path)
        header = ["time"]
        columns = [self.time[:, None]]
        for kind, values in (("q", self.q), ("dq", self.dq), ("tau", self.tau)):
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
        """Read a log written by :meth:`save_npz`."""
        path = Path(path)
        if not path.is_file():
            raise DataError(f"no run log at {path}")
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DataError(f"{path} is not a run log written by RunLog.save_npz: {exc}") from None
        missing = {"time", "q", "dq", "tau", "joint_names", "task_names"} - set(data.files)
        if missing:
            data.close()
            raise DataError(f"{path} is not a taskstack run log: it lacks {sorted(missing)}")
        with data:
            names = [str(n) for n in data["task_names"]]
            per_task = {
                kind: {n: data[f"{kind}/{n}"] for n in names if f"{kind}/{n}" in data.files}
                for kind in _PER_TASK
            }
            return cls(
                time=data["time"],
                q=data["q"],
                dq=data["dq"],
                tau=data["tau"],
                joint_names=tuple(str(j) for j in data["joint_names"]),
                levels=dict(zip(names, (str(lv) for lv in data["task_levels"]), strict=True)),
                activation={n: data[f"activation/{n}"] for n in names},
                x_units={
                    n: tuple(str(u) for u in data[f"x_units/{n}"])
                    for n in names
                    if f"x_units/{n}" in data.files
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
                **{
                    name: data[f"engine/{name}"]
                    for name in ("subsets", "approximated")
                    if f"engine/{name}" in data.files
                },
                **per_task,
            )
