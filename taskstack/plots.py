"""Figures of a run, as PNG files (matplotlib, no display needed), and an HTML page of them.

* ``joints.png``: every joint angle with its limits (and, where a joint-limit block was active,
  the inner edge of its buffer), and the activations h below: the tracking tasks in one panel,
  each constraint group (joint limits, collision pairs) in its own, only its blocks that were
  ever active;
* ``tasks.png``: per tracking task and unit, its coordinates (x, y, z; rx, ry, rz; joint names)
  solid and their desired values dashed (a moved task's leaving copy, ``"<task>@<level>"``, has
  the task's coordinates: drawn once; both activations are in ``joints.png``); per constraint
  group, the value each active block guards (a distance, a joint angle) with the buffer's edge
  dashed;
* ``torques.png``: joint torques with their effort limits;
* ``singular.png`` (levels with a SingularFilter): σ of each direction and its activation h(σ);
* ``report.html`` (:func:`write_report`): the run's summary and every figure on one page.

Every figure shares its time axis; legends sit outside the panels, at most LEGEND_ENTRIES a
panel (the most active blocks first, the rest counted).
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from taskstack.dynamics import ModelInfo
from taskstack.errors import MissingDependencyError
from taskstack.log import RunLog

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Lines a panel's legend names; more are drawn but counted ("+ k more").
LEGEND_ENTRIES = 8
#: Width of a figure, and height of one panel, inches.
WIDTH, PANEL = 9.5, 1.45


def _pyplot() -> ModuleType:  # matplotlib.pyplot
    try:
        import matplotlib
    except ImportError:
        raise MissingDependencyError(
            "plots need matplotlib: pip install 'taskstack[plot]'"
        ) from None
    matplotlib.use("Agg")  # files only; never opens a window
    import matplotlib.pyplot as plt

    return plt


def plot_run(log: RunLog, model: ModelInfo, out_dir: str | Path, title: str = "") -> list[Path]:
    """Write the figures of ``log`` into ``out_dir`` (see the module docstring); their paths
    (none for a log without ticks)."""
    if len(log.time) == 0:
        return []
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [_joints(plt, log, model, out / "joints.png", title)]
    tasks = _tasks(plt, log, out / "tasks.png", title)
    if tasks is not None:
        paths.append(tasks)
    if log.singular_values:
        paths.append(_singular(plt, log, out / "singular.png", title))
    paths.append(_torques(plt, log, model, out / "torques.png", title))
    return paths


def write_report(folder: str | Path, heading: str, summary: str, figures: Sequence[Path]) -> Path:
    """``report.html`` in ``folder``: ``heading``, the run's ``summary`` (its metrics table) and
    every figure (relative links: the folder can be moved)."""
    folder = Path(folder)
    images = "\n".join(
        f'<figure><img src="{html.escape(p.name)}" alt="{html.escape(p.stem)}">'
        f"<figcaption>{html.escape(p.stem)}</figcaption></figure>"
        for p in figures
    )
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(heading)}</title>
<style>body {{ font-family: sans-serif; margin: 2em auto; max-width: 70em; }}
pre {{ background: #f4f4f4; padding: 1em; overflow-x: auto; }}
img {{ max-width: 100%; }} figure {{ margin: 2em 0; }}</style></head>
<body><h1>{html.escape(heading)}</h1>
<pre>{html.escape(summary)}</pre>
{images}
<p>Data: <a href="log.npz">log.npz</a>, <a href="log.csv">log.csv</a>,
<a href="metrics.json">metrics.json</a>.</p>
</body></html>
"""
    path = folder / "report.html"
    path.write_text(page, encoding="utf-8")
    return path


# -- the figures ----------------------------------------------------------------------------------
def _groups(log: RunLog) -> tuple[list[str], dict[str, list[str]]]:
    """The tracking tasks, and the constraint blocks by group (the name's part before ":")."""
    tracking: list[str] = []
    groups: dict[str, list[str]] = {}
    for name in log.task_names:
        if log.kinds.get(name, "tracking") == "tracking":
            tracking.append(name)
        else:
            groups.setdefault(name.split(":", 1)[0], []).append(name)
    return tracking, groups


def _active(log: RunLog, names: Sequence[str]) -> list[str]:
    """The blocks of ``names`` that were ever active, most active first."""
    peak = {n: float(np.nanmax(log.activation[n], initial=0.0)) for n in names}
    return sorted((n for n in names if peak[n] > 0.0), key=lambda n: -peak[n])


def _legend(ax: Axes, shown: int, total: int) -> None:
    """A legend outside the panel, right; ``total − shown`` lines counted, not named."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    if total > shown:
        from matplotlib.lines import Line2D

        labels = [*labels, f"+ {total - shown} more"]
        handles = [*handles, Line2D([], [], alpha=0.0)]
    ax.legend(
        handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False
    )


def _figure(plt: ModuleType, panels: int, title: str, what: str) -> tuple[Figure, np.ndarray]:
    """A column of ``panels`` panels sharing their time axis, titled "title: what"."""
    fig, axes = plt.subplots(
        max(panels, 1), 1, figsize=(WIDTH, PANEL * max(panels, 1) + 0.8), sharex=True,
        squeeze=False, layout="constrained",
    )  # fmt: skip
    fig.suptitle(f"{title}: {what}" if title else what)
    return fig, axes[:, 0]


def _joints(plt: ModuleType, log: RunLog, model: ModelInfo, path: Path, title: str) -> Path:
    n = len(log.joint_names)
    tracking, groups = _groups(log)
    edges = _limit_edges(log, groups)
    fig, axes = _figure(plt, n + 1 + len(groups), title, "joint angles and activations")
    for j, joint in enumerate(log.joint_names):
        ax = axes[j]
        ax.plot(log.time, log.q[:, j], color="C0", linewidth=1.2)
        low, high = float(np.nanmin(log.q[:, j])), float(np.nanmax(log.q[:, j]))
        for limit in (model.position_lower[j], model.position_upper[j]):
            if np.isfinite(limit) and min(abs(limit - low), abs(limit - high)) < 0.5:
                ax.axhline(limit, color="k", linestyle="--", linewidth=0.8)
                low, high = min(low, limit), max(high, limit)
        for edge in edges.get(joint, ()):
            ax.plot(log.time, edge, color="C3", linestyle=":", linewidth=0.9)
        pad = 0.1 * max(high - low, 0.05)
        ax.set_ylim(low - pad, high + pad)
        ax.set_ylabel(f"{joint}\n[rad]", fontsize=8)
    _activation_panel(axes[n], log, tracking, "tasks")
    for ax, (group, names) in zip(axes[n + 1 :], groups.items(), strict=True):
        _activation_panel(ax, log, _active(log, names), group, total=len(names))
    axes[-1].set_xlabel("time [s]  (joints: dashed the limits, dotted a buffer's inner edge)")
    return _save(fig, plt, path)


def _limit_edges(log: RunLog, groups: dict[str, list[str]]) -> dict[str, list[np.ndarray]]:
    """Per joint, the inner buffer edges (x_desired) of its position-limit blocks, where active."""
    edges: dict[str, list[np.ndarray]] = {}
    for names in groups.values():
        for name in names:
            joint = name.split(":", 1)[-1]
            if log.kinds.get(name) == "position_limit" and name in log.x_desired:
                h = np.nan_to_num(log.activation[name])
                edge = np.where(h > 0.0, log.x_desired[name][:, 0], np.nan)
                if np.isfinite(edge).any():
                    edges.setdefault(joint, []).append(edge)
    return edges


def _activation_panel(
    ax: Axes, log: RunLog, names: Sequence[str], label: str, total: int | None = None
) -> None:
    """The activations of ``names`` (a constraint group's: its ``total`` blocks, the active ones
    given, named without the group's prefix)."""
    for k, name in enumerate(names):
        shown = name.split(":", 1)[-1] if total is not None else name
        ax.plot(
            log.time, log.activation[name], color=f"C{k % 10}", linewidth=1.1,
            label=shown if k < LEGEND_ENTRIES else None, linestyle="-" if k < 10 else "--",
        )  # fmt: skip
    ax.set_ylim(-0.05, 1.05)
    text = f"h: {label}" if total is None else f"h: {label}\n({len(names)} of {total} active)"
    ax.set_ylabel(text, fontsize=8)
    _legend(ax, min(len(names), LEGEND_ENTRIES), len(names))


def _tasks(plt: ModuleType, log: RunLog, path: Path, title: str) -> Path | None:
    tracking, groups = _groups(log)
    panels = []  # (task, unit, coordinate indices)
    # a moved task's copy leaving a level ("<task>@<level>") has the task's own coordinates
    copies = {n for n in tracking if "@" in n and n.rsplit("@", 1)[0] in log.x}
    for name in (n for n in tracking if n in log.x and n not in copies):
        units = log.x_units.get(name) or ("",) * log.x[name].shape[1]
        for unit in dict.fromkeys(units):
            panels.append((name, unit, [i for i, u in enumerate(units) if u == unit]))
    constraint = {g: _active(log, [n for n in names if n in log.x]) for g, names in groups.items()}
    constraint = {g: names for g, names in constraint.items() if names}
    if not panels and not constraint:
        return None
    fig, axes = _figure(plt, len(panels) + len(constraint), title, "task coordinates")
    for ax, (name, unit, indices) in zip(axes, panels, strict=False):
        labels = _coordinate_labels(name, unit, len(indices), log)
        for color, (i, label) in enumerate(zip(indices, labels, strict=True)):
            ax.plot(log.time, log.x[name][:, i], color=f"C{color}", label=label)
            if name in log.x_desired:
                ax.plot(log.time, log.x_desired[name][:, i], "--", color=f"C{color}", linewidth=0.9)
        ax.set_ylabel(f"{name}\n[{unit}]" if unit else name, fontsize=8)
        _legend(ax, len(indices), len(indices))
    for ax, (group, names) in zip(axes[len(panels) :], constraint.items(), strict=True):
        unit = (log.x_units.get(names[0]) or ("",))[0]
        for k, name in enumerate(names):
            h = np.nan_to_num(log.activation[name])
            entry = name.split(":", 1)[-1] if k < LEGEND_ENTRIES else None
            ax.plot(log.time, log.x[name][:, 0], color=f"C{k % 10}", linewidth=1.1, label=entry)
            if name in log.x_desired:
                edge = np.where(h > 0.0, log.x_desired[name][:, 0], np.nan)
                ax.plot(log.time, edge, ":", color=f"C{k % 10}", linewidth=0.9)
        ax.set_ylabel(f"{group}\n[{unit}]" if unit else group, fontsize=8)
        _legend(ax, min(len(names), LEGEND_ENTRIES), len(names))
    axes[-1].set_xlabel(
        "time [s]  (solid: actual; dashed: desired; dotted: a constraint's buffer edge, while active)"
    )
    return _save(fig, plt, path)


def _coordinate_labels(name: str, unit: str, count: int, log: RunLog) -> list[str]:
    """Names of a panel's coordinates: x, y, z (m), rx, ry, rz (rad, a frame task: named pose,
    position or orientation), the joints (one per joint, another task), else x[i]."""
    frame_task = name.split(":", 1)[0] in ("pose", "position", "orientation")
    if count == 3 and unit == "m":
        return ["x", "y", "z"]
    if count == 3 and unit == "rad" and frame_task:
        return ["rx", "ry", "rz"]
    if count == len(log.joint_names) and not frame_task:
        return list(log.joint_names)
    return [f"x[{i}]" for i in range(count)]


def _singular(plt: ModuleType, log: RunLog, path: Path, title: str) -> Path:
    levels = list(log.singular_values)
    fig, axes = _figure(plt, 2 * len(levels), title, "singular directions: σ and activation")
    for row, level in enumerate(levels):
        sigma, h = log.singular_values[level], log.singular_activation[level]
        top, bottom = axes[2 * row], axes[2 * row + 1]
        for i in range(sigma.shape[1]):
            top.semilogy(log.time, sigma[:, i], color=f"C{i % 10}", label=f"σ{i + 1}")
            bottom.plot(log.time, h[:, i], color=f"C{i % 10}", label=f"h(σ{i + 1})")
        top.set_ylabel(f"{level}\nσ [1/kg]", fontsize=8)
        bottom.set_ylabel(f"{level}\nh(σ)", fontsize=8)
        bottom.set_ylim(-0.05, 1.05)
        shown = min(sigma.shape[1], LEGEND_ENTRIES)
        _legend(top, shown, sigma.shape[1])
    axes[-1].set_xlabel("time [s]  (σ numbered in ascending order at each tick)")
    return _save(fig, plt, path)


def _torques(plt: ModuleType, log: RunLog, model: ModelInfo, path: Path, title: str) -> Path:
    n = len(log.joint_names)
    fig, axes = _figure(plt, n, title, "joint torques")
    for j, joint in enumerate(log.joint_names):
        axes[j].plot(log.time, log.tau[:, j], color="C2")
        limit = model.effort_limit[j]
        if np.isfinite(limit) and np.abs(log.tau[:, j]).max() > 0.5 * limit:
            axes[j].axhline(limit, color="k", linestyle="--", linewidth=0.8)
            axes[j].axhline(-limit, color="k", linestyle="--", linewidth=0.8)
        axes[j].set_ylabel(f"{joint}\n[N·m]", fontsize=8)
    axes[-1].set_xlabel("time [s]  (dashed: the effort limits, where the torque comes near)")
    return _save(fig, plt, path)


def _save(fig: Figure, plt: ModuleType, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
